"""``hrcmap certify``: LMI certificates of stability (model.md §3; issue 3).

    hrcmap certify CONFIG.toml --out DIR         families of a [certify] table
    hrcmap certify --example zhao2023-modes --out DIR
    hrcmap certify RUN_DIR                       per-point variables into a sweep store

Writes ``DIR/certificates.json`` (a JSON list, one record per family) only after every
family has been parsed and computed: bad input exits with 2 and writes nothing.
"""

from __future__ import annotations

import json
import os
import tempfile
import tomllib
from pathlib import Path

import click

from .._errors import InputError
from ._runpath import RunPath

__all__ = ["command"]


def _load_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except UnicodeDecodeError as exc:
        raise InputError("SOURCE", f"{path} is not UTF-8 text (byte {exc.start}); save the "
                                   "TOML file as UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError("SOURCE", f"{path} is not valid TOML: {exc}") from None
    except OSError as exc:
        raise InputError("SOURCE", f"cannot read {path}: {exc.strerror}") from None


def _write_atomic(out: Path, records: list) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    target = out / "certificates.json"
    fd, tmp = tempfile.mkstemp(prefix=".certificates.", suffix=".json", dir=out)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(records, fh, indent=1, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def _certify_run_dir(run_dir: Path, periods, law: str, quiet: bool) -> None:
    """Add ``certified``, ``decay_rate`` (and ``max_stable_period``) to RUN_DIR/sweep.zarr."""
    from ..sweeps import certify_run

    ds = certify_run(run_dir, periods=periods, law=law, progress=not quiet)
    if not quiet:
        stable = ds["stable"].values
        cert = ds["certified"].values
        frac = cert[stable].mean() if stable.any() else float("nan")
        click.echo(f"certified {int(cert.sum())} of {int(stable.sum())} stable points "
                   f"({frac:.1%}); certified-but-unstable: {int((cert & ~stable).sum())}")


def _parse_periods(text: str | None):
    if text is None:
        return None
    try:
        vals = sorted(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise InputError("--periods", "must be comma-separated numbers of seconds") from None
    if not vals or any(not (v > 0) or v != v or v == float("inf") for v in vals):
        raise InputError("--periods", "must be positive finite periods in seconds")
    import numpy as np

    return np.asarray(vals)


def _summary(rec: dict) -> str:
    from ..analysis._lmi_families import box_text, status_text

    parts = [f"{rec['name']:<32} {rec['kind']:<9} {status_text(rec):<13}"]
    if rec.get("decay_rate") is not None:
        parts.append(f"decay {rec['decay_rate']:.4g}/s")
    if rec.get("dwell_time") is not None:
        parts.append(f"dwell {rec['dwell_time']:.4g} s")
    d = rec.get("details") or {}
    if d.get("interval"):
        parts.append(f"theta in [{d['interval'][0]:.4f}, {d['interval'][1]:.4f}] "
                     f"(exact {d['theta_exact']:.4f}, paper {d['theta_c']:.4f})")
    if d.get("box_requested"):
        parts.append(box_text(rec))
    if rec.get("period") is not None:
        hbar = d.get("max_stable_period")
        parts.append(f"h {rec['period']:.4g} s, max stable h "
                     + (f"{hbar:.4g} s" if hbar is not None else "none"))
    parts.append(f"({rec['wall_time_s']:.2f} s)")
    return "  ".join(parts)


@click.command("certify")
@click.argument("source", required=False, type=RunPath())
@click.option("--out", "out", type=click.Path(path_type=Path), default=None,
              help="Directory for certificates.json (required with CONFIG or --example).")
@click.option("--example", "example", default=None, metavar="NAME",
              help="Run a built-in configuration instead of CONFIG (zhao2023-modes).")
@click.option("--periods", default=None, metavar="H1,H2,...",
              help="RUN_DIR only: candidate sample periods (s) for max_stable_period.")
@click.option("--law", type=click.Choice(["acceleration", "velocity"]), default="acceleration",
              show_default=True, help="RUN_DIR only: control law of the sampled model.")
@click.option("--quiet", is_flag=True, help="Print nothing but errors.")
def command(source, out, example, periods, law, quiet):
    """LMI certificates: per mode, robust over a human box, under switching, sampled.

    SOURCE is a CONFIG.toml with [model] and [certify.NAME] tables, or a RUN_DIR holding a
    sweep.zarr. "not_certified" means no certificate of that kind was found, never that
    the system is unstable.
    """
    from ..analysis._lmi_families import example_config, parse_config, run_config

    if example is not None and source is not None:
        raise InputError("--example", "give either CONFIG/RUN_DIR or --example, not both")
    if example is None and source is None:
        raise InputError("SOURCE", "give CONFIG.toml, RUN_DIR or --example NAME")
    from ..sweeps._location import is_url, location

    if source is not None and (is_url(source) or location(source).is_dir()):
        if out is not None:
            raise InputError("--out", "RUN_DIR is updated in place; --out is not used")
        _certify_run_dir(source, _parse_periods(periods), law, quiet)
        return
    config = example_config(example) if example is not None else _load_toml(source)
    if out is None:
        raise InputError("--out", "missing: where to write certificates.json")
    if out.exists() and not out.is_dir():
        raise InputError("--out", f"{out} exists and is not a directory")
    parse_config(config)  # validate everything before any work
    echo = (lambda rec: None) if quiet else (lambda rec: click.echo(_summary(rec)))
    records = run_config(config, progress=echo)
    target = _write_atomic(out, records)
    if not quiet:
        n_ok = sum(r["status"] == "certified" for r in records)
        n_sc = sum(r["status"] == "certified_scaled" for r in records)
        click.echo(f"{n_ok}/{len(records)} families certified"
                   + (f", {n_sc} only on a smaller box (certified_scaled)" if n_sc else "")
                   + f"; wrote {target}")
