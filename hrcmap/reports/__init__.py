"""Reports: figures and documents from stored runs.

Public API:

- :func:`plot_map`, :func:`map_figure`: one variable of a run as a map (``hrcmap plot``).
- :func:`write_report`: ``hrcmap report RUN_DIR``: RUN_DIR/report.html (self-contained)
  and RUN_DIR/report.pdf; :func:`run_document` builds the :class:`Document` itself.
- :func:`reproduce`, :func:`reproduce_zhao2023`, :data:`PAPERS`: ``hrcmap reproduce``.
- :class:`Document`, :class:`Section`, :class:`Table`, :class:`ReportFigure`,
  :func:`write_document`, :func:`write_html`, :func:`write_pdf`, :func:`pdf_plan`: the
  document model and its writers, for custom reports.
- :func:`stability_figure`, :func:`force_figure`, :func:`theta_figure`,
  :func:`variable_figure`, :func:`certified_figure`, :func:`timeseries_figure`: figures
  that return the data they plot.
- :func:`load_certificates`, :func:`load_validation`, :data:`SECTION_PROVIDERS`,
  :data:`CROSS_CHECKS`: optional results and how a report picks them up.
"""

from ._document import (
    CROSS_CHECKS,
    FORMATS,
    SECTION_PROVIDERS,
    CheckRow,
    Document,
    RunContext,
    Section,
    Table,
    load_certificates,
    load_validation,
    pdf_plan,
    run_document,
    write_document,
    write_html,
    write_pdf,
    write_report,
)
from ._figures import (
    ReportFigure,
    certified_figure,
    force_figure,
    stability_figure,
    theta_figure,
    timeseries_figure,
    variable_figure,
)
from ._maps import map_figure, plot_map
from ._reproduce import PAPERS, reproduce, reproduce_zhao2023

__all__ = [
    "map_figure", "plot_map",
    "write_report", "run_document", "reproduce", "reproduce_zhao2023", "PAPERS",
    "Document", "Section", "Table", "ReportFigure", "CheckRow", "RunContext", "FORMATS",
    "write_document", "write_html", "write_pdf", "pdf_plan",
    "stability_figure", "force_figure", "theta_figure", "variable_figure",
    "certified_figure", "timeseries_figure",
    "load_certificates", "load_validation", "SECTION_PROVIDERS", "CROSS_CHECKS",
]
