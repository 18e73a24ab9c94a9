"""Start-up pays only for what it uses: `hrcmap --help` and an analysis-only sweep import
neither the certificate stack (cvxpy), MuJoCo, matplotlib nor the otg/penducobot kinds,
nor xarray, pandas or dask (the sweep writes its store through zarr; issue 13).

Each case runs the CLI in a fresh interpreter and lists ``sys.modules`` at exit, and in
each worker process that computed a chunk (the local executor forks them).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import xarray as xr

ROOT = Path(__file__).resolve().parents[1]

#: Modules an analysis-only run must not import (top-level packages or hrcmap modules).
FORBIDDEN = ("cvxpy", "clarabel", "mujoco", "matplotlib", "control",
             "hrcmap.kinds.otg", "hrcmap.kinds.penducobot", "hrcmap.sim.otg",
             "hrcmap.sim.penducobot", "hrcmap.analysis._lmi", "hrcmap.reports",
             "hrcmap.validation", "xarray", "pandas", "dask", "distributed")

_PROBE = textwrap.dedent("""
    import gc, json, os, sys
    from hrcmap.cli import main

    def logged(*args):  # a worker's modules once its chunk is written
        n = real(*args)
        with open(os.path.join(os.environ["PROBE_DIR"], f"worker-{os.getpid()}.json"),
                  "w") as fh:
            json.dump(sorted(sys.modules), fh)
        return n

    if sys.argv[1:2] == ["sweep"]:  # (--help must not import the sweep machinery)
        from hrcmap.sweeps import _run

        real, _run.run_chunk = _run.run_chunk, logged
    try:
        main(sys.argv[1:])
    except SystemExit as exc:
        code = exc.code
    else:
        code = 0
    print("MODULES=" + json.dumps(sorted(sys.modules)))
    print("CODE=" + json.dumps(code))
    print("FROZEN=" + json.dumps(gc.get_freeze_count()))
""")


def _imported(*args: str, cwd: Path) -> tuple[list[str], object, str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]),
        "JAX_COMPILATION_CACHE_DIR": str(cwd / "jax-cache"),  # not the user's cache
        "PROBE_DIR": str(cwd)}
    proc = subprocess.run([sys.executable, "-c", _PROBE, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)
    lines = proc.stdout.splitlines()
    mods = json.loads(next(ln for ln in lines if ln.startswith("MODULES="))[8:])
    code = json.loads(next(ln for ln in lines if ln.startswith("CODE="))[5:])
    return mods, code, proc.stdout + proc.stderr


def _forbidden(mods: list[str]) -> list[str]:
    return sorted(m for m in mods for f in FORBIDDEN if m == f or m.startswith(f + "."))


def test_help_imports_nothing_heavy(tmp_path):
    mods, code, out = _imported("--help", cwd=tmp_path)
    assert code == 0, out
    assert "Usage" in out
    assert _forbidden(mods) == []
    # --help does not even need the numerical stack.
    assert not [m for m in mods if m.split(".")[0] in ("jax", "xarray", "zarr", "dask")]


def test_analysis_sweep_imports_nothing_heavy(tmp_path):
    cfg = tmp_path / "a.toml"
    cfg.write_text(textwrap.dedent("""
        [model]
        K_Hp = 10.0
        K_Hd = 50.0
        K_Hf = 10.0
        K_HR = 30.0
        [sweep.K_Rp]
        start = 0.0
        stop = 10.0
        num = 7
        [sweep.K_Rf]
        start = -5.0
        stop = 10.0
        num = 5
    """))
    mods, code, out = _imported("sweep", str(cfg), "--out", str(tmp_path / "run"), "--quiet",
                                cwd=tmp_path)
    assert code == 0, out
    assert _forbidden(mods) == []
    workers = [json.loads(p.read_text()) for p in tmp_path.glob("worker-*.json")]
    assert workers  # the chunks ran in forked workers, whose modules count too
    for wmods in workers:
        assert "hrcmap.analysis._stability" in wmods  # the sweep really ran the analysis
        assert _forbidden(wmods) == []
    ds = xr.open_zarr(tmp_path / "run" / "sweep.zarr", consolidated=False)
    assert ds["stable"].shape == (7, 5)
    assert np.isfinite(ds["spectral_abscissa"].values).all()
    # the CLI counts the variables through zarr, as xarray lists them
    assert f"7 x 5 points (K_Rp, K_Rf), {len(ds.data_vars)} variables" in out
    # its own process froze the imports' objects (cli.freeze_imports: a faster exit)
    assert int(next(ln for ln in out.splitlines() if ln.startswith("FROZEN="))[7:]) > 10_000


def test_a_sweep_in_another_process_freezes_nothing(tmp_path):
    """``cli`` called in a test or notebook must not make that process's objects permanent."""
    import gc

    from click.testing import CliRunner

    from hrcmap.cli import cli

    before = gc.get_freeze_count()
    res = CliRunner().invoke(cli, ["sweep", "--example", "zhao2023-fig4", "--out",
                                   str(tmp_path / "run"), "--quiet", "--set",
                                   "sweep.K_Rp.num=3", "--set", "sweep.K_Rf.num=3"])
    assert res.exit_code == 0, res.output
    assert gc.get_freeze_count() == before


def test_lazy_registry_and_analysis_api():
    """The lazy registry and the lazy certificate names behave as the eager ones did."""
    import hrcmap.analysis as an
    from hrcmap.kinds import KINDS, Kind, get, register
    from hrcmap.kinds.base import Kind as BaseKind

    assert list(KINDS) == ["coupled", "admittance", "linear", "otg", "penducobot"]
    assert "penducobot" in KINDS and "nope" not in KINDS and len(KINDS) == 5
    assert get("coupled").name == "coupled" and isinstance(get("otg"), Kind)
    assert get("coupled") is KINDS["coupled"]  # one instance per kind

    class Tmp(BaseKind):
        name = "tmp-startup"

    try:
        register(Tmp())
        assert list(KINDS)[-1] == "tmp-startup" and isinstance(KINDS["tmp-startup"], Tmp)
    finally:
        del KINDS["tmp-startup"]
    assert "tmp-startup" not in KINDS
    from hrcmap.analysis._lmi import certify_points

    assert an.certify_points is certify_points
    assert set(an.__all__) <= set(dir(an)) | set(an._LAZY)


def test_a_cache_folder_of_the_users_own_keeps_the_kernels(tmp_path):
    """JAX caches only programs that took >= 1 s to compile unless told otherwise; the
    command line lowers that for its kernels also when the user names the cache folder,
    or every worker compiled them again on every run."""
    from helpers import SMALL_SWEEP

    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL_SWEEP)
    cache = tmp_path / "own-cache"
    env = {k: v for k, v in os.environ.items()
           if k != "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"}
    env["JAX_COMPILATION_CACHE_DIR"] = str(cache)
    subprocess.run([sys.executable, "-m", "hrcmap.cli", "sweep", str(cfg), "--out",
                    str(tmp_path / "run"), "--quiet"], cwd=ROOT, env=env, check=True,
                   capture_output=True)
    assert cache.is_dir() and any(cache.iterdir())


_KERNELS = textwrap.dedent("""
    import numpy as np
    from hrcmap.analysis import analyze
    from hrcmap.sim import CoupledParams, simulate

    g = np.linspace(1.0, 2.0, 9000)  # more points than one tile: the tiled root finder
    p = CoupledParams.create(K_Rp=g, K_Rf=g[::-1] - 1.5, K_Hp=g + 9.0)
    analyze(p)
    simulate(CoupledParams.create(K_Rp=g[:64], K_Rf=-g[:64], K_Hp=g[:64] + 9.0),
             duration=0.01, dt=0.001)
""")


def test_the_kernels_are_one_program_whatever_the_string_hashing(tmp_path):
    """The compilation cache is keyed by the lowered program: a kernel whose ops follow a
    set's order (string hashing, random per process unless PYTHONHASHSEED is set) was a
    different program in about half the processes, so a user's next run compiled it
    again (~1.2 s) instead of reading it back. The same of the stored kernels' keys
    (hrcmap._aot), whose static arguments hold sets: one file per kernel."""
    cache, aot = tmp_path / "cache", tmp_path / "aot"
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": str(cache),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", "HRCMAP_AOT": "0"}
    for seed in range(4):
        subprocess.run([sys.executable, "-c", _KERNELS], cwd=ROOT, check=True,
                       env={**env, "PYTHONHASHSEED": str(seed)}, capture_output=True)
        subprocess.run([sys.executable, "-c", _KERNELS], cwd=ROOT, check=True,
                       env={**env, "PYTHONHASHSEED": str(seed), "HRCMAP_AOT": "1",
                            "JAX_COMPILATION_CACHE_DIR": str(aot)}, capture_output=True)
    names = sorted(f.name.rsplit("-", 2)[0] for f in cache.iterdir()
                   if f.name.startswith(("jit__analyze_jit-", "jit__simulate_batch_impl-")))
    assert names == ["jit__analyze_jit", "jit__simulate_batch_impl"]
    assert len(list((aot / "hrcmap-aot").glob("*.bin"))) == 2


def test_a_fresh_process_compiles_only_the_kernels(tmp_path):
    """A sweep worker is a fresh process for JAX: each small program it compiles besides
    the kernels is paid in its first chunk. ``jnp.asarray`` compiled one per process for
    the chunk's arrays (~50 ms) and one for a scalar (~20 ms); ``jax.device_put`` copies
    without a program. What is left: the kernels, and the probe of the simulator's
    compile options (hrcmap._xla.cpu_compiler_options)."""
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": "", "JAX_LOG_COMPILES": "1"}
    done = subprocess.run([sys.executable, "-c", _KERNELS], cwd=ROOT, check=True, env=env,
                          capture_output=True, text=True)
    compiled = {line.split("Compiling ", 1)[1].split(" ", 1)[0]
                for line in done.stderr.splitlines() if "Compiling " in line}
    assert compiled == {"jit(_analyze_jit)", "jit(_simulate_batch_impl)", "jit(_probe)"}
