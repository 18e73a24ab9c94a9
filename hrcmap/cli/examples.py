"""``hrcmap examples``: the built-in example configurations, and one of them written out
as a commented TOML template to start a study from.

Sweep examples (``hrcmap sweep --example NAME``) come from :data:`hrcmap.sweeps.EXAMPLES`;
certificate examples (``hrcmap certify --example NAME``) from the certificate families. The
template is the example itself (it parses to the same configuration) with a comment after
every key: the parameter's meaning and unit from the registry (:data:`hrcmap.sim.PARAMETERS`),
what each sweep and simulation key does.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import click

from .._errors import InputError, suggest

__all__ = ["command", "catalogue", "template_text"]

_SWEEP_KEY_DOCS = {
    "start": "first grid value", "stop": "last grid value", "num": "number of grid values",
    "log": "true: geometric grid (start, stop > 0) and a log axis on the maps",
    "values": "explicit grid values (instead of start/stop/num)",
}
_SIM_KEY_DOCS = {
    "duration": "simulated time per point (s)", "dt": "integration step (s)",
    "scenario": "built-in scenario (step, fig6_safety, fig7_workspace, fig9_peg, ...)",
    "integrator": "fixed-step integrator (auto, rk4, ...)",
    "decimate": "store every n-th step of the trajectory",
}


def catalogue() -> list[tuple[str, str, str]]:
    """The built-in examples.

    **Returns:** ``(name, command, description)`` for each, the description being the
    example's first comment line (sweeps) or its families (certificates).
    """
    from ..analysis._lmi_families import EXAMPLES as CERT_EXAMPLES
    from ..sweeps import EXAMPLES, example_text

    rows = []
    for name in EXAMPLES:
        lines = [ln[1:].strip() for ln in example_text(name).splitlines()
                 if ln.startswith("#")]
        desc = " ".join(lines[:2]) if lines else ""
        rows.append((name, "sweep", desc))
    for name, cfg in CERT_EXAMPLES.items():
        fams = cfg.get("certify", {})
        rows.append((name, "certify", f"{len(fams)} certificate families: "
                     + ", ".join(list(fams)[:4]) + (", ..." if len(fams) > 4 else "")))
    return rows


#: Keys that are not per-point registry parameters.
_OTHER_DOCS = {
    "K_nor": "gain magnitude: K_Rp = K_nor sin θ, K_Rf = K_nor cos θ (Z23 eqs. 6-14)",
    "theta_mod": "mode angle θ = atan2(K_Rp, K_Rf) [rad]",
    "environment": "environment: none, spring, wall",
}


def _key_comment(table: str, key: str) -> str:
    from ..sim._params import PARAMETERS

    if table.startswith("certify.") and key == "kind":
        return "certificate family: region, robust, switching, dwell, sampled"
    if table == "model" and key == "kind":
        return "model kind of the sweep (default coupled)"
    if table == "model" or table.startswith("certify"):
        spec = PARAMETERS.get(key) if key not in _OTHER_DOCS else None
        if spec is not None:
            unit = f" [{spec.unit}]" if spec.unit else ""
            return f"{spec.doc}{unit}"
        return _OTHER_DOCS.get(key, "")
    if table.startswith("sweep."):
        return _SWEEP_KEY_DOCS.get(key, "")
    if table == "simulate":
        return _SIM_KEY_DOCS.get(key, "")
    return ""


_KEY = re.compile(r"^\s*([A-Za-z0-9_\"'.\- ]+?)\s*=")


def _annotate(text: str) -> str:
    """Append a comment to each ``key = value`` line (values that span one line only)."""
    out, table = [], ""
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("[") and not s.startswith("[["):
            table = s.strip("[]").strip()
            if table.startswith("sweep."):
                from ..sim._params import PARAMETERS

                pname = table.split(".", 1)[1]
                spec = PARAMETERS.get(pname)
                if spec is not None:
                    unit = f" [{spec.unit}]" if spec.unit else ""
                    out.append(f"# swept: {spec.doc}{unit}")
                elif pname in _OTHER_DOCS:
                    out.append(f"# swept: {_OTHER_DOCS[pname]}")
            out.append(line)
            continue
        m = _KEY.match(line)
        if m and "#" not in line and not s.startswith("#"):
            doc = _key_comment(table, m.group(1).strip().strip('"'))
            if doc:
                line = f"{line:<28s} # {doc}"
        out.append(line)
    return "\n".join(out) + "\n"


def template_text(name: str) -> str:
    """A built-in example as a commented TOML template.

    **Arguments:** `name`: an example of :func:`catalogue`.

    **Returns:** the TOML text; it parses to the same configuration as the example.

    **Raises:** :class:`InputError` (field ``NAME``) for an unknown name.
    """
    from ..analysis._lmi_families import EXAMPLES as CERT_EXAMPLES
    from ..sweeps import EXAMPLES, example_text
    from ..sweeps._config import to_toml

    names = list(EXAMPLES) + list(CERT_EXAMPLES)
    if name not in names:
        raise InputError("NAME", f"unknown example '{name}'{suggest(name, names)}; "
                                 f"`hrcmap examples` lists them: {', '.join(names)}")
    if name in EXAMPLES:
        head = (f"# hrcmap example '{name}': a template to start from.\n"
                f"# Run it with `hrcmap sweep THIS_FILE.toml --out RUN_DIR`; change a value "
                f"on the command line with --set NAME=VALUE.\n")
        return head + _annotate(example_text(name))
    head = (f"# hrcmap certificate example '{name}': a template to start from.\n"
            f"# Run it with `hrcmap certify THIS_FILE.toml --out DIR`.\n")
    return head + _annotate(to_toml(CERT_EXAMPLES[name]))


@click.command("examples")
@click.argument("name", required=False)
@click.option("--out", type=click.Path(path_type=Path), default=None,
              help="write example NAME to this .toml file (a commented template)")
def command(name, out):
    """List the built-in examples; with NAME, print it (or write it with --out) as a
    commented TOML template to start from."""
    from .._io import check_output_dir, write_text_atomic

    if name is None:
        if out is not None:
            raise InputError("--out", "give the example's NAME to write, e.g. `hrcmap "
                                      "examples zhao2023-fig4 --out study.toml`")
        rows = catalogue()
        width = max(len(n) for n, _, _ in rows)
        for n, cmd, desc in rows:
            click.echo(f"{n:<{width}}  {cmd:<7}  {desc}")
        return
    text = template_text(name)
    tomllib.loads(text)  # the template must stay valid TOML
    if out is None:
        click.echo(text, nl=False)
        return
    if out.is_dir():
        raise InputError("--out", f"{out} is a folder; give a .toml file name")
    if out.suffix.lower() != ".toml":
        raise InputError("--out", f"{out} does not end in .toml")
    if not out.parent.is_dir():
        raise InputError("--out", f"{out.parent} is not a folder; create it first")
    check_output_dir(out.parent)
    write_text_atomic(out, text)
    click.echo(f"wrote {out}")
