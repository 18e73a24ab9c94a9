"""``hrcmap penducobot``: LQR design and push simulations of the penducobot [J14].

``lqr`` prints the gain of one design (``--json`` for machines); ``simulate`` runs the
paper's sine-push experiment on the nonlinear and the linearised plant and writes
``trajectory.csv`` (pandas), ``trajectory.png`` and ``summary.json`` to ``--out``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import click

from .._errors import InputError

__all__ = ["command", "parse_floats"]

_OWN = frozenset({"trajectory.csv", "trajectory.png", "summary.json"})
#: The API's field names -> this command's options.
_OPTIONS = {"Q": "--q", "R": "--r", "theta0": "--theta0-deg", "frame": "--frame"}


def parse_floats(text: str, field: str, n: int | None = None) -> list[float]:
    """`text` such as ``"1,1e-11,1e-8,0.1"`` -> floats (exactly `n` of them when given);
    InputError naming `field` otherwise."""
    parts = [s.strip() for s in str(text).split(",")]
    try:
        vals = [float(s) for s in parts]
    except ValueError:
        raise InputError(field, f"expected comma-separated numbers, got {text!r}") from None
    if n is not None and len(vals) != n:
        raise InputError(field, f"expected {n} comma-separated numbers, got {len(vals)}")
    return vals


def _check_theta0(theta0_deg: float) -> None:
    if not math.isfinite(theta0_deg):
        raise InputError("--theta0-deg", f"must be a finite angle in degrees, got {theta0_deg}")


def _params(g, f_O, f_A):
    from ..sim.penducobot import PenducobotParams, validate_params

    return validate_params(PenducobotParams(f_O=f_O, f_A=f_A, g=g))


@click.group("penducobot")
def command():
    """The penducobot of [J14]: LQR design and closed-loop push simulations."""


@command.command("lqr")
@click.option("--q", "--Q", "Q", default="1,1e-11,1e-8,0.1", show_default=True,
              help="diagonal of Q, four comma-separated weights in the frame's state order "
                   "(default: the paper's weighting 1)")
@click.option("--r", "--R", "R", default=1e-9, show_default=True, type=float,
              help="torque weight")
@click.option("--frame", type=click.Choice(["stated", "paper"]), default="stated",
              show_default=True,
              help="stated: Q on (theta, phi, theta_dot, phi_dot), the paper's text; paper: "
                   "Q on (theta, theta+alpha, theta_dot, theta_dot+alpha_dot), what its "
                   "printed gains imply")
@click.option("--g", "g", default=9.81, show_default=True, type=float,
              help="gravity [m/s^2] (the paper's figures: 9.8)")
@click.option("--theta0-deg", default=-45.0, show_default=True, type=float,
              help="arm angle of the design equilibrium (pendulum hanging) [deg]")
@click.option("--f-o", "--f-O", "f_O", default=0.8, show_default=True, type=float,
              help="viscous friction at O [N m s/rad]")
@click.option("--f-a", "--f-A", "f_A", default=0.8, show_default=True, type=float,
              help="viscous friction at A [N m s/rad]")
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def lqr_cmd(Q, R, frame, g, theta0_deg, f_O, f_A, as_json):
    """LQR gain u = -K x at a hanging equilibrium, with the closed-loop eigenvalues."""
    _check_theta0(theta0_deg)
    from ..sim import penducobot as pb

    q = parse_floats(Q, "--q", 4)
    p = _params(g, f_O, f_A)
    try:
        d = pb.lqr(q, R, frame, p, math.radians(theta0_deg))
    except InputError as exc:  # name the option the user typed
        raise InputError(_OPTIONS.get(exc.field, exc.field), exc.message) from None
    out = d.to_dict()
    out["controllability_condition"] = pb.controllability_condition(p)
    if as_json:
        click.echo(json.dumps(out))
        return
    click.echo(f"frame {d.frame}  g {d.g:.6g}  theta0 {theta0_deg:.6g} deg  "
               f"controllable {d.controllable}")
    for name, k in zip(d.state, d.K, strict=True):
        click.echo(f"  K[{name}] = {k:.6g}")
    click.echo("  as J14 prints it (feedback on its stated coordinates): "
               + ", ".join(f"K[{n}] = {k:.6g}"
                           for n, k in zip(pb.STATE_AS_PRINTED, d.K_as_printed, strict=True)))
    for e in d.eigenvalues:
        click.echo(f"  closed-loop eigenvalue {e.real:.6g} {e.imag:+.6g}j")


@command.command("simulate")
@click.option("--push", type=click.Choice(["sine"]), default="sine", show_default=True,
              help="the push")
@click.option("--weights", default="1", show_default=True, type=click.Choice(["1", "2"]),
              help="the paper's LQR weighting: 1 (balances theta and phi) or 2 (favours theta)")
@click.option("--out", "out", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="directory for trajectory.csv, trajectory.png and summary.json")
@click.option("--frame", type=click.Choice(["stated", "paper"]), default="stated",
              show_default=True, help="LQR frame")
@click.option("--g", "g", default=9.81, show_default=True, type=float, help="gravity [m/s^2]")
@click.option("--theta0-deg", default=-45.0, show_default=True, type=float,
              help="start and design angle of the arm [deg]")
@click.option("--duration", default=20.0, show_default=True, type=float, help="[s]")
@click.option("--dt", default=1e-3, show_default=True, type=float, help="RK4 step [s]")
@click.option("--amplitude", default=10.0, show_default=True, type=float,
              help="sine push amplitude [N]")
@click.option("--period", default=10.0, show_default=True, type=float,
              help="sine push period [s]")
@click.option("--v0", "--V0", "V0", default=0.2, show_default=True, type=float,
              help="OTG cruise speed of the joint [rad/s]")
@click.option("--push-torque", is_flag=True,
              help="also apply the hand's torque L*F_h to the arm")
def simulate_cmd(push, weights, out, frame, g, theta0_deg, duration, dt, amplitude, period,
                 V0, push_torque):
    """Closed loop (OTG + feed-forward + LQR) under a sine push, nonlinear and linear."""
    weights = int(weights)
    from .otg import check_out_dir, make_out_dir

    check_out_dir(out, _OWN, "penducobot simulate")
    _check_theta0(theta0_deg)
    import pandas as pd

    from ..sim import otg
    from ..sim import penducobot as pb

    p = _params(g, 0.8, 0.8)
    res = pb.simulate_push(weights, push, frame, p, otg.OTGParams(V0=V0),
                           math.radians(theta0_deg), duration, dt, amplitude, period,
                           push_torque)
    nl, li = res["nonlinear"], res["linear"]
    cols = {"t": res["t"], "F_h": res["force"], "phase": nl["phase"],
            "theta_d": nl["theta_d"], "theta_dot_d": nl["theta_dot_d"],
            "theta_ddot_d": nl["theta_ddot_d"], "phi_d": nl["phi_d"]}
    keys = ("theta", "phi", "theta_dot", "phi_dot", "tau", "tau_ff", "u_fb", "e_theta", "e_phi")
    for tag, tr in (("nl", nl), ("lin", li)):
        cols.update({f"{k}_{tag}": tr[k] for k in keys})
    make_out_dir(out)
    pd.DataFrame(cols).to_csv(out / "trajectory.csv", index=False)
    summary = {"command": "penducobot simulate", "design": res["design"].to_dict(),
               "weights": weights, "push": push,
               "amplitude": amplitude, "period": period, "V0": V0, "dt": dt,
               "duration": duration, "push_torque": push_torque,
               "metrics": {plant: {k: (v.tolist() if k == "final_state" else v)
                                   for k, v in res[plant]["metrics"].items()}
                           for plant in ("nonlinear", "linear")}}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _plot(res, out / "trajectory.png", weights)
    m = res["nonlinear"]["metrics"]
    click.echo(f"wrote {out / 'trajectory.csv'}, trajectory.png, summary.json; nonlinear: "
               f"peak |e_theta| {m['theta_err_peak']:.3g} rad, peak |e_phi| "
               f"{m['phi_err_peak']:.3g} rad, peak |tau| {m['torque_peak']:.4g} N m")


def _plot(res, path, weights):
    import numpy as np
    from matplotlib.figure import Figure

    t = res["t"]
    fig = Figure(figsize=(8, 8), layout="constrained")
    ax = fig.subplots(4, 1, sharex=True)
    ax[0].plot(t, res["force"], color="k")
    ax[0].set_ylabel("F_h [N]")
    for tag, tr, ls in (("nonlinear", res["nonlinear"], "-"), ("linear", res["linear"], "--")):
        ax[1].plot(t, np.degrees(tr["theta"]), ls, label=f"theta ({tag})")
        ax[2].plot(t, np.degrees(tr["phi"]), ls, label=f"phi ({tag})")
        ax[3].plot(t, tr["tau"], ls, label=f"tau ({tag})")
    ax[1].plot(t, np.degrees(res["nonlinear"]["theta_d"]), ":k", label="theta_d")
    ax[2].plot(t, np.degrees(res["nonlinear"]["phi_d"]), ":k", label="phi_d")
    for a, lab in zip(ax[1:], ("theta [deg]", "phi [deg]", "tau [N m]"), strict=True):
        a.set_ylabel(lab)
        a.legend(fontsize=7, loc="upper right")
    ax[3].set_xlabel("t [s]")
    d = res["design"]
    fig.suptitle(f"penducobot, weighting {weights}, frame {d.frame}, g = {d.g}")
    fig.savefig(path, dpi=100)
