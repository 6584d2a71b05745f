"""Evaluation: images from the two-axis simulated rig (issue 18 with issue 15's tube).

Prints, for the 1 s spiral frame (10 turns, 8 µm radius) of the bar chart (0.5 µm spot, 1 %
detector noise) under each law on the two-axis simulated rig around the fibre (n = 20): SSIM,
PSNR, RMS distortion (µm and pixels), fill and the finest bar resolved, for the linear tube
(commanded and measured positions), the PT230-class hysteresis and creep without and with
compensation, the PT230-class x-y coupling alone without and with decoupling, and the whole
PT230-class tube compensated and decoupled. Commanded positions unless said.

    python benchmarks/image_rig.py            # ~2 min on 2 cores
    python benchmarks/image_rig.py --smoke    # the collocated law, linear tube only
"""

from __future__ import annotations

import argparse
import time

from phrod import Robot
from phrod.scenarios.image import run_image

HYSTERESIS_ONLY = ("hysteresis", "creep", "amplifier")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true")
    args = parser.parse_args(argv)
    linear = Robot.preset("fiber")
    full = linear.with_actuator("nonlinear")
    coupled = linear.with_actuator("nonlinear", tables=("coupling",))
    # The preset's tube without its coupling: its hysteresis, creep and amplifier tables.
    nonlinear = linear.with_actuator("nonlinear", tables=HYSTERESIS_ONLY)
    cases = [("linear tube", linear, {}),
             ("linear tube, measured positions", linear, {"positions": "measured"}),
             ("hysteresis + creep", nonlinear, {}),
             ("hysteresis + creep, compensated", nonlinear, {"compensate": True}),
             ("x-y coupling", coupled, {}),
             ("x-y coupling, decoupled", coupled, {"decouple": True}),
             ("PT230 tube, compensated + decoupled", full,
              {"compensate": True, "decouple": True})]
    laws = ("collocated",) if args.smoke else ("ida-pbc", "collocated", "observer")
    if args.smoke:
        cases = cases[:1]
    print("1 s spiral frame of the bar chart on the two-axis simulated rig (n = 20): SSIM, "
          "PSNR dB, distortion RMS µm (px), fill, finest bar µm; * saturated")
    started = time.perf_counter()
    for law in laws:
        for name, robot, options in cases:
            run = run_image(robot, pattern="spiral", controller=law, target="usaf",
                            duration=1.0, rig=True, **options)
            m = run.metrics
            bar = m.get("resolved_bar_width_um")
            print(f"{law:10s} {name:38s} {m['ssim']:.4f} {m['psnr_db']:6.1f} "
                  f"{m['distortion_rms_um']:.3f} ({m['distortion_rms_px']:.2f}) "
                  f"{m['fill_factor']:.2f} {'-' if bar is None else f'{bar:.2f}'}"
                  + (" *" if m["saturated"] else ""))
    print(f"all: {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
