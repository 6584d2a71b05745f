"""Evaluation: the 1 s spiral on the two-axis simulated rig (x and y through the tube's x-y
coupling), without and with the decoupling in the embedded controller (issue 15).

Prints, for each law (eq. 61, collocated, observer), the Euclidean x-y error of the true tip
against the spiral during the 1 s scan (ease 0.1, reference shaping), max / RMS in µm, for:
the uncoupled linear tube; the PT230-class coupling alone (2-3 % cross-coupling, 4 % gain
mismatch, 0.5 degree sensor rotation; the tube otherwise linear) without and with decoupling;
and the whole PT230-class tube of ``--actuator nonlinear`` (hysteresis, creep, amplifier,
coupling) with the hysteresis/creep compensation, without and with decoupling. Then the wall
time and real-time factor of one run.

    python benchmarks/two_axis_rig.py            # ~1 min on 2 cores
    python benchmarks/two_axis_rig.py --voltage-limit 260   # no saturation
    python benchmarks/two_axis_rig.py --smoke    # the collocated row only
"""

from __future__ import annotations

import argparse
import time

from phrod import Robot
from phrod.scenarios import rig_xy


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true")
    parser.add_argument("--voltage-limit", type=float, default=None, metavar="V",
                        help="the tube's and amplifier's +- limit (default the robot's 200 V; "
                        "the 10 µm spiral needs 208 V static per axis)")
    args = parser.parse_args(argv)
    linear = Robot.preset("fiber")
    coupled = linear.with_actuator("nonlinear", tables=("coupling",))
    nonlinear = linear.with_actuator("nonlinear")
    laws = ("collocated",) if args.smoke else ("ida-pbc", "collocated", "observer")
    cases = (("uncoupled, linear", linear, False, False),
             ("coupling", coupled, False, False),
             ("coupling + decoupling", coupled, True, False),
             ("nonlinear + compensation", nonlinear, False, True),
             ("nonlinear + compensation + decoupling", nonlinear, True, True))
    print("1 s spiral on the two-axis simulated rig, fibre (n = 20) on the tube; |true tip - "
          "path| during the scan, max / RMS µm; * the voltage limit was reached; limit "
          f"{args.voltage_limit or linear.actuator.voltage_limit_v:g} V")
    print(f"{'law':11s} " + " ".join(f"{name:>38s}" for name, *_ in cases))
    started = time.perf_counter()
    timing = None
    for law in laws:
        cells = []
        for _, robot, decouple, compensate in cases:
            run = rig_xy.run_rig_xy("spiral", robot=robot, controller=law, decouple=decouple,
                                    compensate=compensate, voltage_limit=args.voltage_limit)
            metrics = rig_xy.rig_xy_metrics(run)
            timing = timing or (run.wall_time_s, run.realtime_factor, metrics["ticks"])
            cells.append(f"{metrics['max_error_um']:8.4f} / {metrics['rms_error_um']:8.4f}"
                         + ("*" if metrics["saturated"] else " "))
        print(f"{law:11s} " + " ".join(f"{cell:>38s}" for cell in cells))
    wall, factor, ticks = timing
    print(f"one run: {ticks} ticks of two planes in {wall:.2f} s (real-time factor "
          f"{factor:.2f}); all: {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
