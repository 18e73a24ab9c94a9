"""Reports: figures and documents from stored runs.

Public API: :func:`plot_map`, :func:`map_figure`.
"""

from ._maps import map_figure, plot_map

__all__ = ["map_figure", "plot_map"]
