"""hrcmap: where a human-robot collaboration impedance controller is stable, how hard it
pushes, and why.

Subpackages: :mod:`hrcmap.sim` (models and integrators), :mod:`hrcmap.analysis`
(stability, equilibria, certificates), :mod:`hrcmap.sweeps` (grids, execution, storage),
:mod:`hrcmap.reports` (figures and documents), and the thin :mod:`hrcmap.cli`.
"""

import time
from importlib.metadata import PackageNotFoundError, version

#: When this process imported hrcmap: a source file changed later may differ from the
#: code running here, so the stored kernels are not used (hrcmap._aot).
_IMPORTED_AT = time.time()

from ._errors import InputError  # noqa: E402 - after the time it was imported at

try:
    __version__ = version("hrcmap")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0+unknown"

__all__ = ["InputError", "__version__"]
