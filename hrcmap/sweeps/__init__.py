"""Sweeps: grids over any parameter, chunked execution, Zarr storage, resume.

Public API:

- :func:`load_config`, :func:`parse_config`, :class:`SweepConfig`, :func:`example_text`.
- :func:`run_sweep`: run or resume a sweep into a run directory (local or Dask).
- :func:`open_run`: the stored dataset of a run (xarray, lazily loaded); :class:`Run`, the
  run format's owner (manifest, parsed config, completeness, checksums, point values),
  and :func:`check_run`, which verifies a run.
- :data:`KINDS`: the model kinds a sweep can run.
- :func:`augment_run`, :func:`certify_run`: add per-point variables to a finished run.
"""

from ..kinds import KINDS
from ._augment import augment_run, certify_run
from ._config import EXAMPLES, SweepConfig, apply_set, example_text, load_config, parse_config
from ._run import ChunkPlan, plan_chunks, run_chunk, run_sweep
from ._runs import Run, RunError, check_run, open_run

__all__ = [
    "augment_run", "certify_run", "EXAMPLES", "SweepConfig", "apply_set", "example_text",
    "load_config", "parse_config",
    "KINDS", "ChunkPlan", "plan_chunks", "run_chunk", "run_sweep", "open_run",
    "Run", "RunError", "check_run",
]
