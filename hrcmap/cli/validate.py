"""``hrcmap validate``: chosen sweep points, or the assembly example, on a UR5 in MuJoCo.

    hrcmap validate RUN_DIR [--points auto|K_Rp=..,K_Rf=..;...] [--controller osc|velocity]
                    [--rate 500|1000] [--mass-scale S] [--noise N] [--bias N]
                    [--grip-damping B] [--robot ur5-description|ur5-light] [--no-render]
                    [--workers N] --out DIR
    hrcmap validate --example ur5-assembly [--rate 500|1000] [--robot ...] --out DIR

``--robot`` picks the MuJoCo UR5: ``ur5-description`` (the ROS-Industrial URDF of
``example-robot-data``, the ``ur5`` extra; the default where it is installed) or
``ur5-light`` (hrcmap's DH model, always available). Asking for the description without
the extra is one line naming it (exit 2).

RUN_DIR must be a complete sweep run of kind ``coupled`` or ``admittance`` (other kinds
are refused with one line). An ``admittance`` run is validated with its own law at the
control rate, on the computed-torque inner loop: ``--controller osc`` (the default) means
that, ``--controller velocity`` is refused with one line. The points' values are the
sweep's (scenario and ``[model]`` included). Bad input raises
:class:`hrcmap.InputError`, which the ``hrcmap`` group prints as one line and turns into
exit code 2; every check (run, points, output folder) comes before anything is
created, and every output replaces its file atomically (never written through a link).
"""

from __future__ import annotations

import json
import math

import click

from .._errors import InputError
from ._runpath import RunPath

__all__ = ["command"]


@click.command("validate")
@click.argument("run_dir", required=False, type=RunPath(file_okay=False))
@click.option("--points", default="auto", show_default=True,
              help="'auto' or 'NAME=V,NAME=V;NAME=V,...' (every swept parameter, in range).")
@click.option("--controller", type=click.Choice(["osc", "velocity"]), default="osc",
              show_default=True,
              help="osc (computed torque, Z23 eq. 2) or velocity (speed law, model.md §1.6); "
                   "an admittance run: its own law on the osc inner loop (velocity refused).")
@click.option("--rate", default=None,
              help="control rate in Hz (500, 1000); default 1000, 500 for --example.")
@click.option("--mass-scale", default=1.0, show_default=True, type=float,
              help="scale the controller's link masses (a deliberately wrong model).")
@click.option("--noise", default=0.0, show_default=True, type=float,
              help="force-sensor noise standard deviation (N).")
@click.option("--bias", default=0.0, show_default=True, type=float,
              help="force-sensor bias after the tare (N, every axis).")
@click.option("--grip-damping", default=0.0, show_default=True, type=float,
              help="damping b_HR of the hand's grip (N s/m).")
@click.option("--robot", default=None, type=click.Choice(["ur5-description", "ur5-light"]),
              help="the MuJoCo UR5: ur5-description (the community URDF, extra 'ur5'; the "
                   "default where installed) or ur5-light (hrcmap's DH model).")
@click.option("--example", default=None, help="run a named example instead: ur5-assembly.")
@click.option("--no-render", is_flag=True, help="skip the rendered frame.")
@click.option("--workers", default=None, type=int,
              help="points simulated at once, each in a process of its own (default: the "
                   "cores this process may run on).")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="output directory.")
def command(run_dir, points, controller, rate, mass_scale, noise, bias, grip_damping, robot,
            example, no_render, workers, out_dir):
    """Validate sweep points (or run an example) on a simulated UR5 in MuJoCo."""
    try:
        import mujoco  # noqa: F401
    except ImportError:  # pragma: no cover - depends on the environment
        raise InputError("validate", "needs MuJoCo: pip install 'hrcmap[mujoco]'") from None
    from ..validation._controllers import check_controller, check_rate
    from ..validation._ur5_description import check_robot, default_robot

    robot = check_robot(robot if robot is not None else default_robot())

    check_controller(controller)
    rate = check_rate(rate if rate is not None else (500 if example else 1000))
    for name, val, lo in (("mass-scale", mass_scale, 0.0), ("noise", noise, -1e-300),
                          ("grip-damping", grip_damping, -1e-300), ("bias", bias, -math.inf)):
        if not math.isfinite(val) or val <= lo:  # NaN, infinite or out of range
            raise InputError(name, "must be finite" if lo == -math.inf else
                             f"must be {'positive' if lo == 0 else 'non-negative'} and finite, "
                             f"got {val}")
    if example is not None:
        from ..validation._assembly import EXAMPLES, run_assembly

        if example not in EXAMPLES:
            raise InputError("example", f"unknown example '{example}'; choose one of "
                                        f"{', '.join(EXAMPLES)}")
        if run_dir is not None:
            raise InputError("RUN_DIR", "give either RUN_DIR or --example, not both")
        res = run_assembly(out_dir, rate=rate, progress=lambda s: click.echo(s, err=True),
                           robot=robot)
        for r in res:
            click.echo(f"{r['task']}: completed={r['completed']} time={r['time_s']:.2f} s "
                       f"peak force={r['peak_force_N']:.1f} N")
        return
    if run_dir is None:
        raise InputError("RUN_DIR", "give a sweep run directory (or --example ur5-assembly)")
    from ..sweeps._runs import location, run_lock
    from ..validation._validate import validate_run

    if not location(run_dir).is_dir():
        raise InputError("RUN_DIR", f"{run_dir} is not a folder holding an hrcmap run")
    with run_lock(run_dir, exclusive=False, create=False):  # no writer meanwhile
        recs = validate_run(run_dir, out_dir, points=points, controller=controller, rate=rate,
                            mass_scale=mass_scale, noise_std=noise, bias=bias, b_HR=grip_damping,
                            render=not no_render, progress=lambda s: click.echo(s, err=True),
                            robot=robot, workers=workers)
    for r in recs:
        red, mj = r["reduced"], r["mujoco"]
        point = {k: float(f"{v:.6g}") for k, v in r["point"].items()}  # grid values, short
        click.echo(json.dumps({"label": r["label"], "point": point,
                               "reduced_stable": red["stable"], "mujoco_stable": mj["stable"],
                               "agree": r["agree"]}))
    click.echo(f"{sum(r['agree'] for r in recs)}/{len(recs)} points agree on {robot}; "
               f"wrote {out_dir}/validation.json")
