"""Report documents: a small document model, its HTML and PDF writers, the report of one
run (``hrcmap report RUN_DIR``) and the adapters that add optional results.

**Model.** A :class:`Document` is a title, a few ``meta`` lines and :class:`Section` s; a
section holds paragraphs (optionally labelled, e.g. "The paper" / "hrcmap finds"),
:class:`~hrcmap.reports._figures.ReportFigure` s, :class:`Table` s and preformatted text.

**HTML** (:func:`write_html`): one self-contained file from the Jinja2 template
``templates/report.html.j2`` (autoescaped); figures are inlined as base64 PNG ``data:``
URIs, the style sheet is inline, nothing refers to the network.

**PDF** (:func:`write_pdf`): matplotlib's ``PdfPages``, no browser. The pages are planned
first (:func:`pdf_plan`): a title page (meta and contents), text pages (tables,
preformatted text and the paragraphs of sections without figures) and one page per figure
with its caption and, on a section's first figure page, the section's paragraphs beside
it; text that does not fit goes on a continuation page right after. The page count is
``len(pdf_plan(doc))``.

**Optional results** (adapters; each returns nothing when its input is absent):

- certificates: per-point variables ``certified``, ``decay_rate`` (and
  ``max_stable_period``, the sampled-data limit) in ``sweep.zarr``, and the family
  records of ``certificates.json`` (in RUN_DIR or ``RUN_DIR/certificates/``);
- validation: ``validation.json`` (in RUN_DIR or ``RUN_DIR/validation/``), the records
  of :func:`hrcmap.validation._validate.validate_run`.

More can be added by appending a function ``(context) -> list[Section]`` to
:data:`SECTION_PROVIDERS` and ``(context) -> list[CheckRow]`` to :data:`CROSS_CHECKS`.
"""

from __future__ import annotations

import base64
import dataclasses
import datetime
import json
import math
import textwrap
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import InputError
from .._io import atomic_path, write_text_atomic
from ._figures import (
    EQ26_CONVENTION,
    ReportFigure,
    certified_figure,
    force_figure,
    plane,
    stability_figure,
    theta_figure,
    variable_figure,
)
from ._maps import _matplotlib

__all__ = [
    "Table", "Section", "Document", "CheckRow", "RunContext", "FORMATS",
    "write_html", "write_pdf", "pdf_plan", "write_document",
    "load_certificates", "load_validation", "run_document", "write_report",
    "SECTION_PROVIDERS", "CROSS_CHECKS", "cross_check_table", "require_complete",
]

FORMATS = ("html", "pdf")


@dataclasses.dataclass
class Table:
    """A table: ``columns`` (header strings) and ``rows`` (lists of cell strings)."""

    title: str
    columns: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclasses.dataclass
class Section:
    """A section: ``paragraphs`` is a list of ``(label, text)`` (label may be empty)."""

    title: str
    paragraphs: list[tuple[str, str]] = dataclasses.field(default_factory=list)
    figures: list[ReportFigure] = dataclasses.field(default_factory=list)
    tables: list[Table] = dataclasses.field(default_factory=list)
    preformatted: str | None = None


@dataclasses.dataclass
class Document:
    """A whole report: title, subtitle, ``meta`` (``(key, value)`` lines), sections."""

    title: str
    subtitle: str
    meta: list[tuple[str, str]]
    sections: list[Section]
    #: The run's dataset, for the interactive maps' hover (None: static figures only).
    dataset: Any = None

    @property
    def figures(self) -> list[ReportFigure]:
        """Every figure, in document order."""
        return [f for s in self.sections for f in s.figures]

    def close(self) -> None:
        """Release every matplotlib figure."""
        for f in self.figures:
            f.close()


# =============================================================================== HTML


def _template():
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("hrcmap.reports", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2", "html.j2"], default=True),
        trim_blocks=True, lstrip_blocks=True, undefined=jinja2.StrictUndefined)
    return env.get_template("report.html.j2")


def write_html(doc: Document, path: str | Path) -> Path:
    """Write `doc` as one self-contained HTML file (figures inlined as base64 PNG).

    **Arguments:** `doc`: a :class:`Document`; `path`: the ``.html`` file to write.
    **Returns:** the path.
    """
    from ._interactive import bokeh_available, interactive_maps

    path = Path(path)
    head, divs = interactive_maps(doc.figures, doc.dataset)
    note = ("" if bokeh_available() or doc.dataset is None else
            "Bokeh is not installed: the maps are static images (pip install bokeh).")
    numbers = {}
    for i, f in enumerate(doc.figures, start=1):
        numbers[f.key] = i
    sections = []
    for s in doc.sections:
        sections.append({
            "title": s.title, "paragraphs": s.paragraphs, "tables": s.tables,
            "preformatted": s.preformatted,
            "figures": [{"key": f.key, "number": numbers[f.key], "title": f.title,
                         "caption": f.caption, "bokeh": divs.get(f.key),
                         "src": "data:image/png;base64,"
                                + base64.b64encode(f.png()).decode("ascii")}
                        for f in s.figures]})
    html = _template().render(title=doc.title, subtitle=doc.subtitle, meta=doc.meta,
                              sections=sections, bokeh_head=head, note=note)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, html)  # never through a link planted at the target
    return path


# =============================================================================== PDF

_PAGE = (8.27, 11.69)  # A4 portrait, inches
_MARGIN = 0.6
_STYLES = {  # font size (pt), line height (in), wrap width (characters), family, weight
    "h1": (17, 0.34, 60, "DejaVu Sans", "bold"),
    "h2": (12.5, 0.26, 80, "DejaVu Sans", "bold"),
    "h3": (10, 0.2, 95, "DejaVu Sans", "bold"),
    "body": (9, 0.165, 100, "DejaVu Sans", "normal"),
    "label": (9, 0.165, 96, "DejaVu Sans", "bold"),
    "mono": (7.5, 0.13, 112, "DejaVu Sans Mono", "normal"),
    "gap": (6, 0.09, 1, "DejaVu Sans", "normal"),
}
_TEXT_TOP = _PAGE[1] - _MARGIN
_TEXT_BOTTOM = _MARGIN
_FIG_RECT = (0.05, 0.40, 0.90, 0.52)  # figure area on a figure page (figure fractions)


def _wrap(style: str, text: str) -> list[tuple[str, str]]:
    width = _STYLES[style][2]
    out = []
    for para in str(text).split("\n"):
        lines = textwrap.wrap(para, width=width, break_long_words=True,
                              break_on_hyphens=False) or [""]
        out += [(style, line) for line in lines]
    return out


def _table_lines(t: Table) -> list[tuple[str, str]]:
    lines = _wrap("h3", t.title) if t.title else []
    cols = len(t.columns)
    cells = [list(t.columns)] + [[str(c) for c in r] + [""] * (cols - len(r)) for r in t.rows]
    # Widths from the body and the header's longest word (headers wrap first).
    width = [max([len(r[i]) for r in cells[1:]]
                 + [max(len(w) for w in (cells[0][i].split() or [""]))]) for i in range(cols)]
    budget = _STYLES["mono"][2] - 2 * (cols - 1)
    while sum(width) > budget and max(width) > 8:
        width[int(np.argmax(width))] -= 1

    def fmt(r):
        # Cells wider than their column wrap onto further lines (nothing is cut).
        parts = [textwrap.wrap(c, width=w, break_long_words=True) or [""]
                 for c, w in zip(r, width, strict=True)]
        rows = max(len(p) for p in parts)
        return [("mono", "  ".join((p[k] if k < len(p) else "").ljust(w)
                                   for p, w in zip(parts, width, strict=True)).rstrip())
                for k in range(rows)]

    lines += fmt(cells[0])
    lines.append(("mono", "  ".join("-" * w for w in width)))
    for r in cells[1:]:
        lines += fmt(r)
    if t.caption:
        lines += _wrap("body", t.caption)
    lines.append(("gap", ""))
    return lines


def _para_lines(paragraphs) -> list[tuple[str, str]]:
    lines = []
    for label, text in paragraphs:
        if label:
            lines += _wrap("label", label)
        lines += _wrap("body", text)
        lines.append(("gap", ""))
    return lines


def _height(lines) -> float:
    return sum(_STYLES[s][1] for s, _ in lines)


def _paginate(lines, capacity: float) -> list[list[tuple[str, str]]]:
    pages, cur, h = [], [], 0.0
    for ln in lines:
        lh = _STYLES[ln[0]][1]
        if cur and h + lh > capacity:
            pages.append(cur)
            cur, h = [], 0.0
        if not cur and ln[0] == "gap":
            continue
        cur.append(ln)
        h += lh
    if cur:
        pages.append(cur)
    return pages


def pdf_plan(doc: Document) -> list[dict]:
    """The PDF's pages, in order.

    **Arguments:** `doc`: a :class:`Document`.

    **Returns:** a list of dicts with ``kind`` (``title``, ``text``, ``figure``), ``lines``
    (styled text lines) and for figure pages ``figure`` and ``number``; its length is the
    page count of :func:`write_pdf`.
    """
    cap_full = _TEXT_TOP - _TEXT_BOTTOM
    title = [("h1", ln) for _, ln in _wrap("h1", doc.title)]
    title += _wrap("body", doc.subtitle) + [("gap", "")]
    title += [("mono", f"{k}: {v}") for k, v in doc.meta] + [("gap", "")]
    title += [("h2", "Contents")]
    n = 0
    for i, s in enumerate(doc.sections, start=1):
        title.append(("body", f"{i}. {s.title}"))
        for f in s.figures:
            n += 1
            title.append(("body", f"     Figure {n}. {f.title}"))
    pages = [{"kind": "title", "lines": p} for p in _paginate(title, cap_full)]
    pages[1:] = [{"kind": "text", "lines": p["lines"]} for p in pages[1:]]
    n = 0
    below = _FIG_RECT[1] * _PAGE[1] - _TEXT_BOTTOM - 0.1
    for i, s in enumerate(doc.sections, start=1):
        head = [("h2", f"{i}. {s.title}")]
        text = []
        if not s.figures:
            text += _para_lines(s.paragraphs)
        if s.preformatted:
            text += [("mono", ln) for ln in _wrap_mono(s.preformatted)] + [("gap", "")]
        for t in s.tables:
            text += _table_lines(t)
        if text:
            _flow(pages, head + text, cap_full, below)
        for k, f in enumerate(s.figures):
            n += 1
            lines = _wrap("label", f"Figure {n}. {f.title}") + _wrap("body", f.caption)
            lines.append(("gap", ""))
            if k == 0:
                lines += _para_lines(s.paragraphs)
            chunks = _paginate(lines, below)
            pages.append({"kind": "figure", "figure": f, "number": n, "section": head,
                          "lines": chunks[0]})
            rest = [ln for c in chunks[1:] for ln in c]
            if rest:
                _flow(pages, rest, cap_full, below)
    return pages


def _flow(pages: list[dict], lines, cap_full: float, below: float) -> None:
    """Append text `lines` after `pages`, filling the last page first (a text page, or the
    space under a figure) when at least its first few lines fit, so that a short section
    never gets a near-empty page of its own."""
    last = pages[-1] if pages else None
    room = 0.0
    if last is not None and last["kind"] in ("title", "text"):
        room = cap_full - _height(last["lines"]) - _STYLES["gap"][1]
    elif last is not None and last["kind"] == "figure":
        room = below - _height(last["lines"]) - _STYLES["gap"][1]
    if room >= _height(lines[:4]):
        k, h = 0, 0.0
        while k < len(lines) and h + _STYLES[lines[k][0]][1] <= room:
            h += _STYLES[lines[k][0]][1]
            k += 1
        last["lines"] = last["lines"] + [("gap", "")] + list(lines[:k])
        lines = lines[k:]
    pages += [{"kind": "text", "lines": p} for p in _paginate(lines, cap_full)]


def _wrap_mono(text: str) -> list[str]:
    width = _STYLES["mono"][2]
    out = []
    for line in text.splitlines():
        out += textwrap.wrap(line, width=width, drop_whitespace=False,
                             replace_whitespace=False) or [""]
    return out


def _draw_lines(fig, lines, top: float) -> None:
    y = top
    for style, text in lines:
        size, lh, _, family, weight = _STYLES[style]
        y -= lh
        if text:
            fig.text(_MARGIN / _PAGE[0], y / _PAGE[1], text, fontsize=size, family=family,
                     weight=weight, va="bottom", ha="left")


def write_pdf(doc: Document, path: str | Path) -> Path:
    """Write `doc` as a PDF (matplotlib ``PdfPages``; the pages of :func:`pdf_plan`).

    **Arguments:** `doc`: a :class:`Document`; `path`: the ``.pdf`` file to write.
    **Returns:** the path.
    """
    import matplotlib
    from matplotlib.backends.backend_pdf import PdfPages

    plt = _matplotlib()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plan = pdf_plan(doc)
    with (atomic_path(path) as tmp, matplotlib.rc_context({"pdf.fonttype": 42}),
          PdfPages(tmp) as pdf):
        info = pdf.infodict()
        info["Title"] = doc.title
        info["Creator"] = "hrcmap"
        for page in plan:
            if page["kind"] != "figure":
                fig = plt.figure(figsize=_PAGE)
                _draw_lines(fig, page["lines"], _TEXT_TOP)
                pdf.savefig(fig)
                plt.close(fig)
                continue
            f = page["figure"]
            fig = f.figure
            f.png()  # keep the HTML's rendering of the original size
            size = fig.get_size_inches().copy()
            engine = fig.get_layout_engine()
            rect = getattr(engine, "_params", {}).get("rect", (0, 0, 1, 1))
            added = []
            try:
                fig.set_size_inches(_PAGE)
                if engine is not None and hasattr(engine, "set"):
                    engine.set(rect=_FIG_RECT)
                head_y = (_TEXT_TOP - 0.25) / _PAGE[1]
                added.append(fig.text(_MARGIN / _PAGE[0], head_y, page["section"][0][1],
                                      fontsize=_STYLES["h2"][0], weight="bold"))
                y0 = _FIG_RECT[1] * _PAGE[1] - 0.05
                before = list(fig.texts)
                _draw_lines(fig, page["lines"], y0)
                added += [t for t in fig.texts if t not in before]
                pdf.savefig(fig)
            finally:
                for t in added:
                    t.remove()
                fig.set_size_inches(size)
                if engine is not None and hasattr(engine, "set"):
                    engine.set(rect=rect)
    return path


def write_document(doc: Document, out_dir: str | Path, formats: Sequence[str] = FORMATS,
                   stem: str = "report") -> dict[str, Path]:
    """Write `doc` as ``OUT/STEM.html`` and/or ``OUT/STEM.pdf``.

    **Arguments:** `doc`: a :class:`Document`; `out_dir`: the folder (OUT); `formats`:
    ``"html"``, ``"pdf"`` (a list or a comma-separated string); `stem`: the file name
    without suffix. **Returns:** the written paths by format.
    """
    formats = check_formats(formats)
    out_dir = Path(out_dir)
    for f in doc.figures:
        f.png()
    paths = {}
    if "html" in formats:
        paths["html"] = write_html(doc, out_dir / f"{stem}.html")
    if "pdf" in formats:
        paths["pdf"] = write_pdf(doc, out_dir / f"{stem}.pdf")
    return paths


def check_formats(formats) -> tuple[str, ...]:
    """Validate a list (or comma-separated string) of output formats."""
    if isinstance(formats, str):
        formats = [f.strip() for f in formats.split(",") if f.strip()]
    formats = tuple(dict.fromkeys(str(f).lower() for f in formats))
    if not formats:
        raise InputError("--format", "give at least one of html, pdf")
    for f in formats:
        if f not in FORMATS:
            raise InputError("--format", f"unknown format '{f}'; choose from html, pdf "
                                         "(comma-separated)")
    return formats


# =============================================================================== adapters


def _read_json(paths) -> Any:
    for p in paths:
        if p.is_file():
            try:
                return json.loads(p.read_text())
            except json.JSONDecodeError as exc:
                raise InputError(str(p), f"is not valid JSON: {exc}") from None
    return None


def _dir(run_dir):
    """A run folder as a :class:`~pathlib.Path`, or a remote location for a URL
    (``s3://...``, :mod:`hrcmap.sweeps._location`)."""
    from ..sweeps._location import location

    loc = location(run_dir)
    return loc.path if loc.is_local else loc


def load_certificates(run_dir: str | Path) -> list[dict] | None:
    """The records of ``certificates.json``, or None when there is none.

    **Arguments:** `run_dir`: looked in as ``run_dir/certificates.json`` and
    ``run_dir/certificates/certificates.json``. **Returns:** a list of dicts.
    """
    run_dir = _dir(run_dir)
    recs = _read_json([run_dir / "certificates.json",
                       run_dir / "certificates" / "certificates.json"])
    if recs is None:
        return None
    if isinstance(recs, dict):  # tolerate {"families": [...]} or a single record
        recs = recs.get("families", recs.get("records", [recs]))
    return [r for r in recs if isinstance(r, dict)]


def load_validation(run_dir: str | Path) -> list[dict] | None:
    """The records of ``validation.json``, or None when there is none.

    **Arguments:** `run_dir`: looked in as ``run_dir/validation.json`` and
    ``run_dir/validation/validation.json``. **Returns:** a list of dicts.
    """
    run_dir = _dir(run_dir)
    recs = _read_json([run_dir / "validation.json", run_dir / "validation" / "validation.json"])
    if recs is None:
        return None
    if isinstance(recs, dict):
        recs = recs.get("records", [recs])
    return [r for r in recs if isinstance(r, dict)]


def _validation_dir(run_dir: Path, validation) -> Path | None:
    """The folder holding the run's ``validation.json``: `validation` if given (checked),
    else the run or its ``validation/`` subfolder, else None."""
    if validation is not None:
        v = Path(validation)
        if not (v / "validation.json").is_file():
            raise InputError("--validation", f"{v} has no validation.json (the output "
                                             "folder of hrcmap validate)")
        return v
    if not isinstance(run_dir, Path):  # a run on object storage: validate writes locally
        return None
    for v in (run_dir, run_dir / "validation"):
        if (v / "validation.json").is_file():
            return v
    return None


@dataclasses.dataclass
class RunContext:
    """What a section provider sees: the run directory, its dataset (loaded), the
    manifest, and the optional results (None when absent)."""

    run_dir: Path
    ds: Any
    manifest: dict
    certificates: list[dict] | None
    validation: list[dict] | None
    #: Where the validation's ``validation.json`` and per-point PNGs are (None: none).
    validation_dir: Path | None = None

    @property
    def swept(self) -> list[str]:
        return [d for d in self.ds.dims if self.ds.sizes[d] > 1]


@dataclasses.dataclass
class CheckRow:
    """One cross-check: what is compared, over how many items, how many agree."""

    check: str
    compared: int
    agree: int
    note: str = ""

    def cells(self) -> list[str]:
        pct = f"{self.agree / self.compared:.1%}" if self.compared else "n/a"
        return [self.check, str(self.compared), str(self.agree), pct, self.note]


def _num(v, digits=4) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isnan(f):
        return "—"
    return f"{f:.{digits}g}"


def _certificate_sections(ctx: RunContext) -> list[Section]:
    from ..analysis._lmi_families import box_text, status_text

    ds = ctx.ds
    out = []
    if "certified" in ds and ctx.swept:
        figs = [certified_figure(ds)]
        for var in ("decay_rate", "max_stable_period"):
            if var in ds and np.isfinite(np.asarray(ds[var].values, dtype=float)).any():
                figs.append(variable_figure(ds, var))
        paras = [("", "Per-point LMI certificates (docs/model.md §3, family 1): a matrix P ≻ 0 "
                      "with AᵀP + PA ⪯ −2αP, re-checked numerically. Not certified means "
                      "no certificate was found, never that the point is unstable.")]
        if "max_stable_period" in ds:
            paras.append(("Sampled-data limit", "max_stable_period is the largest "
                          "candidate sample period h up to which every candidate has a "
                          "verified discrete-time certificate."))
        out.append(Section("Certificates (per point)", paras, figs))
    if ctx.certificates:
        rows = []
        for r in ctx.certificates:
            note = r.get("notes") or ""
            if isinstance(note, list):
                note = "; ".join(map(str, note))
            box = box_text(r)  # a robust box search: what was asked, what was certified
            note = f"{box}; {note}" if box else note
            rows.append([str(r.get("name", "")), str(r.get("kind", "")),
                         status_text(r), _num(r.get("decay_rate")),
                         _num(r.get("dwell_time")), _num(r.get("period")),
                         str(note)[:80 + len(box)]])
        out.append(Section("Certificate families", [
            ("", "Families of certificates.json (hrcmap certify): per mode, robust over a "
                 "box of human parameters, under switching (common P or dwell time), "
                 "sampled data. Status is the verified result; not_certified is no "
                 "verdict on stability.")],
            tables=[Table("certificates.json", ["family", "kind", "status", "decay (1/s)",
                                                "dwell (s)", "period (s)", "notes"], rows)]))
    return out


def _validation_sections(ctx: RunContext) -> list[Section]:
    if not ctx.validation:
        return []
    rows = []
    for r in ctx.validation:
        red, mj = r.get("reduced", {}) or {}, r.get("mujoco", {}) or {}
        pt = r.get("point") or {}
        where = ", ".join(f"{k}={_num(v, 3)}" for k, v in pt.items()) if pt else ""
        rows.append([str(r.get("label", "")), str(r.get("robot", "ur5-light")), where,
                     _num(red.get("stable")),
                     _num(mj.get("stable")), _num(red.get("force_eq")),
                     _num(mj.get("force_eq")), _num(red.get("growth_rate")),
                     _num(mj.get("growth_rate")), _num(r.get("agree"))])
    figs = _validation_figures(ctx)
    n_ok = sum(bool(r.get("agree")) for r in ctx.validation)
    robots = ", ".join(sorted({str(r.get("robot", "ur5-light")) for r in ctx.validation}))
    return [Section("Validation in MuJoCo", [
        ("", f"Chosen points re-run on a UR5 model ({robots}) in MuJoCo with its full rigid-body "
             f"dynamics and a simulated hand (docs/model.md §4); {n_ok} of {len(ctx.validation)} "
             f"agree with the reduced model (same verdict, and the equilibrium force or "
             f"growth rate within the validation tolerances).")],
        tables=[Table("validation.json", ["point", "robot", "where", "stable (red.)",
                                          "stable (MuJoCo)", "F_eq red. (N)",
                                          "F_eq MuJoCo (N)", "growth red. (1/s)",
                                          "growth MuJoCo (1/s)", "agree"], rows)],
        figures=figs)]


def _validation_figures(ctx: RunContext) -> list[ReportFigure]:
    """The per-point plots of ``hrcmap validate`` (``point_<i>.png``, each record's
    ``plot``) as figures: the PNG shown as is, in the HTML and on a PDF page."""
    if ctx.validation_dir is None:
        return []

    plt, figs = _matplotlib(), []
    for i, r in enumerate(ctx.validation):
        png = ctx.validation_dir / str(r.get("plot", f"point_{i}.png"))
        if not png.is_file():
            continue
        img = plt.imread(png)
        fig = plt.figure(figsize=(img.shape[1] / 100, img.shape[0] / 100))
        fig.add_axes((0, 0, 1, 1)).imshow(img)
        fig.axes[0].set_axis_off()
        figs.append(ReportFigure(
            f"validation_{i}", f"MuJoCo validation, {r.get('label', f'point {i}')}",
            "Trajectories of the reduced model and of the UR5 in MuJoCo at this point "
            "(hrcmap validate).", fig, {"png": str(png)}))
    return figs


#: Functions ``(RunContext) -> list[Section]`` adding optional sections to a run report.
SECTION_PROVIDERS: list[Callable[[RunContext], list[Section]]] = [
    _certificate_sections, _validation_sections]


def _checks_core(ctx: RunContext) -> list[CheckRow]:
    ds = ctx.ds
    rows = []
    st = np.asarray(ds["stable"].values, dtype=bool).ravel()
    cr = np.asarray(ds["criterion_stable"].values, dtype=bool).ravel()
    rows.append(CheckRow("eigenvalues ⇒ paper criterion (exactly stable points)",
                         int(st.sum()), int((st & cr).sum()),
                         "det S > 0 is necessary: must be 100 %"))
    rows.append(CheckRow("paper criterion ⇒ eigenvalues (criterion-stable points)",
                         int(cr.sum()), int((st & cr).sum()),
                         "the rest is unstable with det S > 0: the criterion is not "
                         "sufficient"))
    if "diverged" in ds:
        dv = np.asarray(ds["diverged"].values, dtype=bool).ravel()
        rows.append(CheckRow("eigenvalues vs simulation: stable points stay bounded",
                             int(st.sum()), int((st & ~dv).sum()),
                             "a stable point must not diverge"))
        sa = np.asarray(ds["spectral_abscissa"].values, dtype=float).ravel()
        un = ~st & (sa > 0)
        rows.append(CheckRow("eigenvalues vs simulation: unstable points diverged",
                             int(un.sum()), int((un & dv).sum()),
                             "within the simulated duration (slow growth may not reach "
                             "the bound): informative"))
        scen = _scenario_of(ds)
        if "force_final" in ds and scen == "step":
            ff = np.asarray(ds["force_final"].values, dtype=float).ravel()
            fe = np.asarray(ds["force_eq"].values, dtype=float).ravel()
            dur = _simulate_table(ds).get("duration", math.inf)
            ts = np.asarray(ds["settling_time"].values, dtype=float).ravel()
            sel = st & np.isfinite(ff) & np.isfinite(fe) & (ts < 0.5 * dur)
            ok = np.abs(ff - fe) <= 0.02 * np.abs(fe) + 1e-3
            rows.append(CheckRow("equilibrium force vs simulated final force",
                                 int(sel.sum()), int((sel & ok).sum()),
                                 "stable points settled before half the duration; "
                                 "|ΔF| ≤ 2 % + 1 mN"))
    if "certified" in ds:
        ce = np.asarray(ds["certified"].values, dtype=bool).ravel()
        rows.append(CheckRow("certificates ⇒ eigenvalues (certified points)",
                             int(ce.sum()), int((ce & st).sum()),
                             "a certified point must be exactly stable: 100 %"))
        if "decay_rate" in ds:
            dr = np.asarray(ds["decay_rate"].values, dtype=float).ravel()
            sa = np.asarray(ds["spectral_abscissa"].values, dtype=float).ravel()
            sel = ce & np.isfinite(dr)
            ok = dr <= -sa + 1e-9 * (1 + np.abs(sa))
            rows.append(CheckRow("certified decay rate ≤ −max Re λ", int(sel.sum()),
                                 int((sel & ok).sum()), "a Lyapunov decay rate cannot beat "
                                                         "the slowest eigenvalue"))
        rows.append(CheckRow("eigenvalues ⇒ certificates (exactly stable points)",
                             int(st.sum()), int((st & ce).sum()),
                             "conservatism of the certificate: informative"))
    if ctx.certificates:
        n = len(ctx.certificates)
        k = sum(r.get("status") == "certified" for r in ctx.certificates)
        rows.append(CheckRow("certificate families certified", n, k,
                             "certificates.json; see the families table"))
    if ctx.validation:
        v = ctx.validation
        rows.append(CheckRow("eigenvalues vs MuJoCo (validated points)", len(v),
                             sum(bool(r.get("agree")) for r in v),
                             "verdict, and force or growth rate within tolerance"))
    return rows


#: Functions ``(RunContext) -> list[CheckRow]`` contributing to the cross-check table.
CROSS_CHECKS: list[Callable[[RunContext], list[CheckRow]]] = [_checks_core]


def cross_check_table(ctx: RunContext) -> Table:
    """The cross-check table of a run.

    **Arguments:** `ctx`: the :class:`RunContext`. **Returns:** a :class:`Table` with the
    rows of every function of :data:`CROSS_CHECKS`.
    """
    rows = [r for fn in CROSS_CHECKS for r in fn(ctx)]
    return Table("Cross-checks", ["check", "compared", "agree", "agreement", "note"],
                 [r.cells() for r in rows],
                 "Each row compares two independent computations over the points where "
                 "both apply.")


def _simulate_table(ds) -> dict:
    try:
        return dict(tomllib.loads(ds.attrs.get("config_toml", "")).get("simulate", {}))
    except tomllib.TOMLDecodeError:
        return {}


def _scenario_of(ds) -> str | None:
    sim = _simulate_table(ds)
    return sim.get("scenario", "step") if sim else None


def _summary_table(ds) -> Table:
    b = np.asarray(ds["boundary"].values).ravel()
    m = np.asarray(ds["mode"].values).ravel()
    st = np.asarray(ds["stable"].values, dtype=bool).ravel()
    rows = []
    for mode, name in [(1, "I"), (2, "II"), (3, "III"), (4, "IV"), (0, "undefined")]:
        sel = m == mode
        if sel.any():
            rows.append([f"Mode {name}" if mode else name, str(int(sel.sum())),
                         f"{st[sel].mean():.1%}", f"{(b[sel] == 1).mean():.1%}",
                         f"{(b[sel] == 2).mean():.1%}"])
    rows.append(["all", str(len(b)), f"{st.mean():.1%}", f"{(b == 1).mean():.1%}",
                 f"{(b == 2).mean():.1%}"])
    return Table("Stability by mode", ["mode", "points", "stable", "unstable, det S ≤ 0",
                                       "unstable, det S > 0"],
                 rows, "Fractions of the grid points of each mode (mode from θ = "
                       "atan2(K_Rp, K_Rf) and ε, docs/model.md §1.1); det S > 0 is the paper's "
                       "criterion, wrong in the last column.")


def run_document(run_dir: str | Path, validation: str | Path | None = None) -> Document:
    """The report of one sweep run: configuration and versions, stability map (exact and
    paper-criterion boundaries, mode regions, criterion-wrong cells highlighted), spectral
    abscissa, equilibrium force, simulated maps when present, the optional sections of
    :data:`SECTION_PROVIDERS` and the cross-check table. A run of a kind without the
    stability-report capability (``otg``, ``penducobot``, ...) gets its configuration and
    versions, a table and maps of its stored variables.

    **Arguments:** `run_dir`: a complete sweep run (:func:`require_complete`);
    `validation`: the output folder of ``hrcmap validate`` (default: looked for in the run,
    :func:`load_validation`). **Returns:** the :class:`Document` (call its ``close()`` when
    done with the figures).
    """
    from .. import __version__
    from ..analysis import critical_theta
    from ..sweeps import Run

    run_dir = _dir(run_dir)
    run = Run.open(run_dir)
    manifest, model, kind = run.manifest, run.cfg.model, run.kind
    ds = run.dataset().load()
    full = model.can("stability_report")
    vdir = _validation_dir(run_dir, validation)
    ctx = RunContext(run_dir, ds, manifest, load_certificates(run_dir),
                     load_validation(vdir) if vdir else None, vdir)
    swept = ctx.swept
    meta = [("run", str(run_dir)), ("generated", datetime.datetime.now().isoformat(
                timespec="seconds")), ("hrcmap", __version__),
            ("swept", ", ".join(f"{d} ({ds.sizes[d]})" for d in ds.dims)),
            ("points", str(int(np.prod([ds.sizes[d] for d in ds.dims])))),
            ("config sha256", str(ds.attrs.get("config_hash", "?"))[:16] + "…")]
    run_rows = [["model kind", str(ds.attrs.get("kind", "coupled"))],
                ["environment", str(ds.attrs.get("environment", "none"))],
                ["scenario", str(_scenario_of(ds) or "none (analysis only)")
                 if full else "—"],
                ["complete", _num(manifest.get("complete"))],
                ["wall time (s)", _num(manifest.get("wall_time_s"))],
                ["points per second", _num(manifest.get("points_per_second"))],
                ["chunks", str(manifest.get("chunks", "?"))]]
    versions = manifest.get("versions", {"hrcmap": ds.attrs.get("hrcmap_version", "?")})
    sections = [Section(
        "Configuration and versions",
        [("", "The run as stored: its configuration (TOML), the package versions that "
              "computed it, and its execution.")],
        tables=[Table("Run", ["item", "value"], run_rows),
                Table("Versions", ["package", "version"],
                      [[k, str(v)] for k, v in versions.items()])],
        preformatted=ds.attrs.get("config_toml", "(no configuration stored)"))]
    if not full:  # a kind without the coupled model's maps: its stored variables
        if model.can("linear"):
            from ._admittance import admittance_sections

            for provider in (admittance_sections,):  # each decides from the run's data
                sections += provider(run, ds)
        sections += _kind_sections(ds, kind)
        return Document(f"hrcmap report: {run_dir.name}",
                        f"The stored variables of one '{kind}' sweep.", meta, sections,
                        dataset=ds)
    sections.append(Section("Summary", [("", _summary_text(ds))],
                            tables=[_summary_table(ds)]))
    if swept:
        p2, dims, _ = plane(ds)
        figs = [stability_figure(ds)]
        figs.append(variable_figure(ds, "spectral_abscissa"))
        sections.append(Section("Stability", [
            ("Sign convention", EQ26_CONVENTION),
            ("", "The exact verdict (all eigenvalues of A in the open left half-plane) "
                 "against the paper's criterion det S > 0 (Z23 eq. 26). The criterion is "
                 "necessary, not sufficient: where it says stable and the exact test does "
                 "not, the exact boundary is crossed by a complex pair of eigenvalues "
                 "(Hurwitz Δ3 = 0) before det S = 0; deeper in, the growth may be real.")],
            figs))
        if dims == ["theta_mod"]:
            fixed = _point_values(run_dir, ds)  # as the sweep used them (scenario included)
            thc = float(critical_theta(fixed["K_Hp"], fixed["K_Hf"], fixed["K_HR"]))
            ffig = theta_figure(ds, key="force_map", theta_c=thc)
        else:
            ffig = force_figure(ds)
        sections.append(Section("Equilibrium force", [
            ("", "The interaction force at rest, F_eq = −K_HR (x_R,eq + x_H,eq) (Z23 eqs. "
                 "28–30); blank where there is no stable equilibrium.")], [ffig]))
        sim_figs = []
        if "force_peak" in ds:
            sim_figs.append(force_figure(ds, "force_peak", key="map_force_peak",
                                         title="Simulated peak interaction force"))
        for var in ("settling_time", "switches", "diverged"):
            if var in ds:
                v = np.asarray(ds[var].values, dtype=float)
                if np.isfinite(v).any() and (var != "switches" or np.nanmax(v) > 0):
                    sim_figs.append(variable_figure(ds, var))
        if sim_figs:
            sim = _simulate_table(ds)
            sections.append(Section("Simulation", [
                ("", f"Fixed-step simulation of scenario '{sim.get('scenario', 'step')}' "
                     f"for {sim.get('duration', '?')} s with dt = {sim.get('dt', '?')} s "
                     f"(integrator {sim.get('integrator', 'auto')}).")], sim_figs))
    for provider in SECTION_PROVIDERS:
        sections += provider(ctx)
    sections.append(Section("Cross-checks", [
        ("", "Agreement between the independent computations available for this run: "
             "eigenvalues (Routh–Hurwitz), the paper's criterion, simulation, certificates "
             "and the physics engine.")], tables=[cross_check_table(ctx)]))
    return Document(f"hrcmap report: {run_dir.name}",
                    "Stability, interaction force and cross-checks of one sweep "
                    "(docs/model.md §1–4).", meta, sections, dataset=ds)


def _point_values(run_dir, ds) -> dict[str, float]:
    """Every parameter's value at the run's first grid point, by the sweep's own merge
    (:meth:`hrcmap.sweeps.Run.point_values`); parameters not swept hold everywhere."""
    from ..sweeps import Run

    first = {d: np.atleast_1d(np.asarray(ds[d].values).ravel()[:1]) for d in ds.dims}
    vals = Run.open(run_dir, verify=False).point_values(first)
    return {k: float(np.asarray(v).ravel()[0]) for k, v in vals.items()}


def _summary_text(ds) -> str:
    st = np.asarray(ds["stable"].values, dtype=bool)
    b = np.asarray(ds["boundary"].values)
    n = st.size
    return (f"{int(st.sum())} of {n} points ({st.mean():.1%}) are exactly stable; "
            f"{int((b == 1).sum())} are unstable with det S ≤ 0 (the paper's criterion "
            f"agrees) and {int((b == 2).sum())} unstable although det S > 0 (the criterion "
            f"calls them stable)" + _instability_text(ds, b == 2) + ".")


def _instability_text(ds, sel) -> str:
    if "instability" not in ds or not sel.any():  # runs written before the variable
        return ""
    k = np.asarray(ds["instability"].values)[sel]
    return (f"; of these {int((k == 2).sum())} grow by oscillation (a complex pair is "
            f"rightmost) and {int((k == 1).sum())} through a real eigenvalue")


def require_complete(run_dir: str | Path) -> dict:
    """Refuse a run folder that is not a complete, intact sweep run (the run layer's one
    check, :meth:`hrcmap.sweeps.Run.open`, used by every reader).

    **Arguments:** `run_dir`: the run folder (``hrcmap sweep --out``).

    **Returns:** its manifest (``manifest.json``, a dict with ``complete`` true).

    **Raises:** :class:`InputError` (field ``RUN_DIR``) when the folder is missing, when
    ``manifest.json`` is missing or damaged, when the run is not complete, or when the
    store is missing or a chunk fails its checksum.
    """
    from ..sweeps import Run

    return Run.open(run_dir).manifest


def _kind_sections(ds, kind: str) -> list[Section]:
    """Maps (one or two swept dimensions) or a table (none) of a non-coupled run's variables."""
    from ._figures import _params_text
    from ._maps import map_figure

    p2, dims, held = plane(ds)
    names = [v for v in ds.data_vars if np.issubdtype(ds[v].dtype, np.number)
             or ds[v].dtype == bool]
    rows = []
    for v in names:
        a = np.asarray(ds[v].values, dtype=float)
        fin = a[np.isfinite(a)]
        rows.append([v, str(ds[v].attrs.get("units", "")), _num(fin.min() if fin.size else None),
                     _num(np.median(fin) if fin.size else None),
                     _num(fin.max() if fin.size else None), str(a.size - fin.size),
                     str(ds[v].attrs.get("description", ""))])
    table = Table("Stored variables", ["variable", "unit", "min", "median", "max", "non-finite",
                                       "description"], rows,
                  "Over every grid point of the run.")
    figs = []
    if dims:
        for v in names:
            units = ds[v].attrs.get("units", "")
            figs.append(ReportFigure(
                f"map_{v}", v + (f" ({units})" if units and units != "1" else ""),
                f"{v}: {ds[v].attrs.get('description', v)}; over "
                + " × ".join(f"{d} ({p2.sizes[d]} values)" for d in dims)
                + f". Parameters: {_params_text(p2, held)}.",
                map_figure(p2, v), {"value": np.asarray(p2[v].values), "dims": dims}))
    return [Section(f"Results ({kind})", [
        ("", f"A '{kind}' sweep has no stability analysis of the coupled model: this report "
             "shows its stored variables as computed.")], figs, [table])]


def _write_remote(doc, loc, formats) -> dict:
    """Write `doc` into a local temporary folder, then each file to `loc` in one PUT."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="hrcmap-report-") as tmp:
        paths = write_document(doc, tmp, formats)
        for p in paths.values():
            (loc / p.name).upload(p)
        return {fmt: loc / p.name for fmt, p in paths.items()}


def write_report(run_dir: str | Path, formats: Sequence[str] | str = FORMATS,
                 validation: str | Path | None = None) -> dict[str, Path]:
    """``hrcmap report``: write RUN_DIR/report.html and/or RUN_DIR/report.pdf.

    Each file is written to a temporary file in RUN_DIR and renamed over the target
    (:mod:`hrcmap._io`), so a link planted at the target is replaced, never written through.

    **Arguments:** `run_dir` (a complete sweep run, :func:`require_complete`), `formats`
    (``"html"``, ``"pdf"``, a list or a comma-separated string), `validation` (the output
    folder of ``hrcmap validate``; default: looked for in the run). **Returns:** the
    written paths by format.
    """
    from ..sweeps._runs import run_lock

    formats = check_formats(formats)
    require_complete(run_dir)  # before the lock file is touched
    _validation_dir(_dir(run_dir), validation)  # checked before anything is written
    with run_lock(run_dir):  # the report is written into the run: one writer
        doc = run_document(run_dir, validation)
        try:
            where = _dir(run_dir)  # a file:// URL is its local folder
            if not isinstance(where, Path):  # object storage: render, then upload
                return _write_remote(doc, where, formats)
            return write_document(doc, where, formats)
        except OSError as exc:
            raise InputError("RUN_DIR", f"cannot write the report into {run_dir}: "
                                        f"{exc.strerror or exc}") from None
        finally:
            doc.close()
