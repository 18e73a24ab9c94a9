"""``hrcmap otg``: run the event-controlled trajectory generator [J14] on a force.

``simulate --force FILE.csv|sine --out DIR`` writes ``otg.csv`` (phases, speed, velocity,
position, acceleration per sample), ``otg.png`` and ``summary.json`` (thresholds and the
list of phase transitions).

A force file is a CSV with a header: a time column ``t`` [s], uniformly sampled and
increasing, and either ``Fx`` (with an optional ``Fy``) or ``F`` (a 1-D push along x) [N].
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import click
import numpy as np

from .._errors import InputError

__all__ = ["command", "read_force_csv", "check_out_dir", "make_out_dir"]

_OWN = frozenset({"otg.csv", "otg.png", "summary.json"})


def check_out_dir(out, own: frozenset, command_name: str, field: str = "--out") -> None:
    """Refuse an output folder `out` that this command must not write into, before anything
    is computed or written.

    **Arguments:** `out` the folder; `own` the names of the files the command writes;
    `command_name` (e.g. ``"otg simulate"``), recorded as ``command`` in its summary.json;
    `field` the option named in the error.

    **Raises:** InputError naming `field` when `out` or one of its parents is a regular
    file or a dangling symbolic link, or when `out` is a non-empty folder that is not an
    earlier output of the same command (only files of `own`, and a summary.json whose
    ``command`` is `command_name`), e.g. a sweep's RUN_DIR.
    """
    out = Path(out)
    for q in [*reversed(out.parents), out]:
        if not os.path.lexists(q):
            break  # nothing below a missing folder exists either
        if not q.exists():
            raise InputError(field, f"{q} is a dangling symbolic link")
        if not q.is_dir():
            raise InputError(field, f"{q} exists and is not a folder" if q == out
                             else f"{out} lies beneath the file {q}")
    if not out.is_dir():
        return
    entries = sorted(p.name for p in out.iterdir())
    if not entries:
        return
    foreign = [e for e in entries if e not in own]
    ours = False
    if not foreign:
        try:
            ours = json.loads((out / "summary.json").read_text()).get("command") == command_name
        except (OSError, ValueError, AttributeError):
            ours = False
    if not ours:
        shown = ", ".join((foreign or entries)[:5]) + (" ..." if len(foreign or entries) > 5
                                                       else "")
        raise InputError(field, f"{out} is not empty and not an earlier '{command_name}' "
                                f"output (it holds {shown}); choose a new or empty folder")


def make_out_dir(out: Path, field: str = "--out") -> None:
    """Create `out` (and its parents) after :func:`check_out_dir`; an OS refusal (no
    permission, read-only disk) becomes InputError naming `field`."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(field, f"cannot create {out}: {exc.strerror or exc}") from None


def read_force_csv(path) -> tuple[float, np.ndarray]:
    """Read the force file at `path` (module docstring). **Returns:** ``(dt, F)``, F (n, 2).

    **Raises:** InputError naming ``--force`` on a missing file, missing or non-numeric
    columns, a force beyond :data:`hrcmap.sim.otg.MAX_FORCE` (file and row named), fewer
    than two samples, or a non-uniform time column.
    """
    import pandas as pd

    from ..sim import otg

    field = "--force"
    path = Path(path)
    if not path.is_file():
        raise InputError(field, f"no such file {str(path)!r} (give a CSV file or 'sine')")
    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(field, f"{path.name} is not a readable CSV: {exc}") from None
    df.columns = [str(c).strip() for c in df.columns]
    if "t" not in df.columns:
        raise InputError(field, f"{path.name} has no 't' column (columns: {list(df.columns)})")
    if "Fx" in df.columns:
        names = ["Fx", "Fy"] if "Fy" in df.columns else ["Fx"]
    elif "F" in df.columns:
        names = ["F"]
    else:
        raise InputError(field, f"{path.name} needs a force column 'Fx' (and optional 'Fy') "
                                f"or 'F'; columns: {list(df.columns)}")
    cols = {}
    for name in ["t", *names]:
        v = pd.to_numeric(df[name], errors="coerce").to_numpy(dtype=float)
        bad = np.nonzero(~np.isfinite(v))[0]
        if bad.size:
            raise InputError(field, f"column '{name}' of {path.name} has a non-numeric or "
                                    f"missing value in data row {bad[0] + 1}: "
                                    f"{df[name].iloc[bad[0]]!r}")
        big = np.nonzero(np.abs(v) > otg.MAX_FORCE)[0] if name != "t" else []
        if len(big):
            raise InputError(field, f"column '{name}' of {path.name} has {v[big[0]]:g} N in "
                                    f"data row {big[0] + 1}: beyond {otg.MAX_FORCE:g} N the "
                                    f"magnitude |F| is not representable")
        cols[name] = v
    t = cols["t"]
    if t.size < 2:
        raise InputError(field, f"{path.name} needs at least two samples")
    d = np.diff(t)
    dt = float(np.median(d))
    if dt <= 0 or np.any(np.abs(d - dt) > 1e-6 * dt + 1e-12):
        raise InputError(field, f"column 't' of {path.name} must increase in equal steps "
                                f"(found steps from {d.min():g} to {d.max():g} s)")
    Fy = cols.get("Fy", np.zeros_like(t))
    return dt, np.stack([cols[names[0]], Fy], axis=-1)


@click.group("otg")
def command():
    """The event-controlled online trajectory generator of [J14]."""


@command.command("simulate")
@click.option("--force", "force", required=True,
              help="a CSV file (columns t and Fx[,Fy] or F) or 'sine' for a synthetic push")
@click.option("--out", "out", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="directory for otg.csv, otg.png and summary.json")
@click.option("--f-th-up", default=4.475, show_default=True, type=float,
              help="rise threshold on |F| [N]")
@click.option("--f-th-down", default=None, type=float,
              help="fall threshold on |F| [N], <= --f-th-up (default: equal, no hysteresis)")
@click.option("--eps-r", default=0.6, show_default=True, type=float, help="rise duration [s]")
@click.option("--eps-f", default=0.3, show_default=True, type=float, help="fall duration [s]")
@click.option("--v0", "--V0", "V0", default=0.2, show_default=True, type=float, help="cruise speed")
@click.option("--noise", default=0.0, show_default=True, type=float,
              help="add white Gaussian noise of this std per component [N]")
@click.option("--seed", default=0, show_default=True, type=int, help="noise seed")
@click.option("--duration", default=20.0, show_default=True, type=float,
              help="sine: length [s]")
@click.option("--dt", default=1e-3, show_default=True, type=float, help="sine: sample time [s]")
@click.option("--amplitude", default=10.0, show_default=True, type=float,
              help="sine: amplitude [N]")
@click.option("--period", default=10.0, show_default=True, type=float, help="sine: period [s]")
@click.option("--direction-deg", default=0.0, show_default=True, type=float,
              help="sine: direction of the push in the plane [deg]")
def simulate_cmd(force, out, f_th_up, f_th_down, eps_r, eps_f, V0, noise, seed, duration, dt,
                 amplitude, period, direction_deg):
    """Phases and generated velocity of the automaton for a recorded or synthetic force."""
    import pandas as pd

    from ..sim import otg

    check_out_dir(out, _OWN, "otg simulate")
    prm = otg.OTGParams(f_th_up, f_th_up if f_th_down is None else f_th_down, eps_r, eps_f, V0)
    otg.validate_params(prm)
    if force == "sine":
        _, F = otg.sine_force(duration, dt, amplitude, period, direction_deg)
    else:
        dt, F = read_force_csv(force)
    if not (np.isfinite(noise) and 0 <= noise <= otg.MAX_FORCE):
        raise InputError("--noise", f"must be >= 0 and at most {otg.MAX_FORCE:g} N")
    if seed < 0:
        raise InputError("--seed", f"must be >= 0, got {seed}")
    if noise > 0:
        F = F + noise * np.random.default_rng(seed).standard_normal(F.shape)
    r = otg.simulate(F, dt, prm)
    make_out_dir(out)
    df = pd.DataFrame({
        "t": r["t"], "Fx": F[:, 0], "Fy": F[:, 1], "F_mag": np.linalg.norm(F, axis=1),
        "phase": r["phase"], "phase_name": np.array(otg.PHASES)[r["phase"]],
        "speed": r["speed"], "vx": r["velocity"][:, 0], "vy": r["velocity"][:, 1],
        "x": r["position"][:, 0], "y": r["position"][:, 1],
        "ax": r["acceleration"][:, 0], "ay": r["acceleration"][:, 1]})
    df.to_csv(out / "otg.csv", index=False)
    events = otg.transition_times(r["phase"], dt)
    summary = {"command": "otg simulate", "force": force, "dt": dt, "n": int(F.shape[0]),
               "params": prm._asdict(),
               "noise": noise, "seed": seed, "transitions": len(events),
               "events": [{"t": e[0], "from": e[1], "to": e[2]} for e in events],
               "final_position": r["position"][-1].tolist()}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _plot(r, F, prm, out / "otg.png")
    click.echo(f"wrote {out / 'otg.csv'}, otg.png, summary.json; {len(events)} transitions")


def _plot(r, F, prm, path):
    from matplotlib.figure import Figure

    from ..sim import otg

    t = r["t"]
    fig = Figure(figsize=(8, 6), layout="constrained")
    ax = fig.subplots(3, 1, sharex=True)
    ax[0].plot(t, np.linalg.norm(F, axis=1), color="k", lw=0.8, label="|F|")
    ax[0].axhline(prm.f_th_up, color="tab:red", ls="--", label="f_th_up")
    if prm.f_th_down != prm.f_th_up:
        ax[0].axhline(prm.f_th_down, color="tab:blue", ls="--", label="f_th_down")
    ax[0].set_ylabel("|F| [N]")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].step(t, r["phase"], where="post")
    ax[1].set_yticks(range(4), otg.PHASES)
    ax[2].plot(t, r["speed"], label="speed")
    ax[2].plot(t, r["velocity"][:, 0], "--", label="v_x")
    ax[2].plot(t, r["velocity"][:, 1], ":", label="v_y")
    ax[2].set_ylabel("velocity")
    ax[2].set_xlabel("t [s]")
    ax[2].legend(fontsize=7, loc="upper right")
    fig.savefig(path, dpi=100)
