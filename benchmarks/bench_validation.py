"""Validation benchmark: real-time factor of both MuJoCo UR5s, and the beam insertion.

    .venv/bin/python benchmarks/bench_validation.py            # both robots (about 2 min)
    .venv/bin/python benchmarks/bench_validation.py --quick    # RTF only (about 20 s)
    .venv/bin/python benchmarks/bench_validation.py --json out.json

Real-time factor = simulated seconds / wall seconds of the whole loop (MuJoCo physics at
2 kHz, the Python controller and the simulated hand at the control rate), per robot:
``ur5-light`` (hrcmap's DH model) and ``ur5-description`` (the community URDF,
``pip install 'hrcmap[ur5]'``). Cases: each controller holding a point of Mode III with
the hand (:func:`hrcmap.validation.validate_point`, 3 s), and, unless ``--quick``, the
beam insertion at the paper's 0.08 mm clearance with the 2 mm chamfer and with sharp
edges (:func:`hrcmap.validation.beam_insertion`, up to 60 s simulated), which is the
measurement behind the README's insertion figures (completed, time, deepest contact
penetration, bottom-face offset from the hole's axis, final tilt, and the position error
the insertion starts with).
"""

from __future__ import annotations

import argparse
import json
import time

from hrcmap.validation import beam_insertion, validate_point
from hrcmap.validation._assembly import CHAMFER, CLEARANCE
from hrcmap.validation._ur5_description import ROBOTS, description_available

POINT = {"K_Rp": 10.0, "K_Rf": 10.0, "K_Hp": 40.0, "K_Hd": 20.0}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="real-time factors only")
    ap.add_argument("--json", default=None, help="also write the results to this file")
    args = ap.parse_args(argv)
    robots = [r for r in ROBOTS if r != "ur5-description" or description_available()]
    if "ur5-description" not in robots:
        print("ur5-description: not installed (pip install 'hrcmap[ur5]'); light only")
    out = {"rtf": [], "insertion": []}
    print(f"{'robot':16s} {'controller':10s} {'rate':>5s} {'sim s':>6s} {'RTF':>6s}  agree")
    for robot in robots:
        for controller, rate in (("osc", 1000), ("osc", 500), ("velocity", 500)):
            t0 = time.perf_counter()
            rec = validate_point(POINT, duration=3.0, controller=controller, rate=rate,
                                 robot=robot)
            wall = time.perf_counter() - t0
            rtf = rec["mujoco"]["real_time_factor"]
            out["rtf"].append({"robot": robot, "controller": controller, "rate": rate,
                               "sim_s": rec["mujoco"]["duration_s"], "rtf": rtf,
                               "wall_s": wall, "agree": rec["agree"]})
            print(f"{robot:16s} {controller:10s} {rate:5d} {rec['mujoco']['duration_s']:6.2f} "
                  f"{rtf:6.2f}  {rec['agree']}")
    if not args.quick:
        print(f"\nbeam insertion, clearance {CLEARANCE * 1e3:g} mm, velocity law 500 Hz")
        print(f"{'robot':16s} {'chamfer':>7s} {'done':>5s} {'sim s':>6s} {'RTF':>6s} "
              f"{'pen mm':>7s} {'offset mm':>16s} {'F_ins N':>7s} {'tilt mrad':>9s} "
              f"{'start error mm':>16s}")
        for robot in robots:
            for chamfer in (CHAMFER, 0.0):
                r = beam_insertion(CLEARANCE, rate=500, t_max=60.0, robot=robot,
                                   chamfer=chamfer)
                out["insertion"].append(r)
                off = ", ".join(f"{v:+.3f}" for v in r["beam_offset_in_hole_mm"])
                print(f"{robot:16s} {chamfer * 1e3:5.1f}mm {str(r['completed']):>5s} "
                      f"{r['time_s']:6.2f} {r['real_time_factor']:6.2f} "
                      f"{r['max_penetration_mm']:7.4f} {off:>16s} "
                      f"{r['peak_force_by_phase_N'].get('insert', float('nan')):7.2f} "
                      f"{r['tilt_mrad']:9.2f} "
                      f"{', '.join(f'{v:+.3f}' for v in r['insert_start_error_mm']):>16s}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2, default=float)
    return out


if __name__ == "__main__":
    main()
