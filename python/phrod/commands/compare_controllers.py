"""``phrod compare-controllers``: the spiral's tracking error against its duration, per variant."""

from __future__ import annotations

import argparse
import json
import math

from ..controllers import CONTROLLERS
from ..scenarios import comparison
from ..scenarios.patterns import PATTERNS
from .common import add_robot_arguments, figure_file, load_robot


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "compare-controllers", help="tracking error of the spiral vs duration, every controller",
        description="Run the thesis spiral (100 points, 3 turns, 10 µm) at several durations "
        "with every scanning variant (eq. 61 with tip or tube feedback, with or without "
        "reference shaping), each at its default stable gains.")
    add_robot_arguments(parser)
    parser.add_argument("--durations", nargs="+", type=float, default=[1.0, 3.0, 10.0, 30.0],
                        help="spiral durations, s")
    parser.add_argument("--elements", type=int, default=10, help="rod elements (default 10)")
    parser.add_argument("--json", action="store_true", help="print one JSON array of rows")
    parser.add_argument("--plot", type=figure_file, metavar="FILE",
                        help="error against duration figure (with --images: the images)")
    images = parser.add_argument_group(
        "images", "--images compares what each law images instead (phrod image's metrics)")
    images.add_argument("--images", action="store_true",
                        help="image a target with every law and pattern (one frame each)")
    images.add_argument("--controllers", nargs="+", choices=list(CONTROLLERS),
                        default=list(CONTROLLERS), help="laws to compare (default all)")
    images.add_argument("--patterns", nargs="+", choices=list(PATTERNS), default=list(PATTERNS),
                        help="scan patterns (default all)")
    images.add_argument("--target", default="usaf",
                        help="usaf, star, grid or an image file (default usaf)")
    images.add_argument("--frame-duration", type=float, default=1.0,
                        help="one frame, s (default 1)")
    parser.set_defaults(handler=run)


def _run_images(args: argparse.Namespace, robot) -> int:
    if not (math.isfinite(args.frame_duration) and args.frame_duration > 0):
        raise ValueError(f"--frame-duration = {args.frame_duration} is invalid: must be a "
                         "finite number of seconds > 0")
    rows = comparison.compare_images(args.controllers, args.patterns,
                                     duration=args.frame_duration, target=args.target,
                                     progress=not args.json, robot=robot)
    if args.plot:
        comparison.plot_image_comparison(rows, args.plot)
    table = [{key: value for key, value in row.items() if key != "run"} for row in rows]
    if args.json:
        print(json.dumps(table))
        return 0
    print(f"{'controller':12s} {'pattern':10s} {'ssim':>7s} {'psnr_db':>8s} "
          f"{'distortion_rms_um':>18s} {'fill_factor':>11s} {'mtf50_cycles_per_um':>20s}")
    for row in table:
        mtf = row["mtf50_cycles_per_um"]
        print(f"{row['controller']:12s} {row['pattern']:10s} {row['ssim']:7.4f} "
              f"{row['psnr_db']:8.2f} {row['distortion_rms_um']:18.4f} "
              f"{row['fill_factor']:11.3f} {'-' if mtf is None else f'{mtf:.3f}':>20s}")
    if args.plot:
        print(f"figure -> {args.plot}")
    return 0


def run(args: argparse.Namespace) -> int:
    if any(not duration > 0 for duration in args.durations):
        raise ValueError(f"--durations = {args.durations} is invalid: every duration must be > 0")
    robot = load_robot(args)
    if args.images:
        return _run_images(args, robot)
    rows = comparison.compare_controllers(args.durations, elements=args.elements,
                                          progress=not args.json, robot=robot)
    if args.plot:
        comparison.plot_comparison(rows, args.plot)
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"{'controller':24s} {'duration_s':>10s} {'max_error_um':>13s} "
              f"{'rms_error_um':>13s} {'stable':>7s}")
        for row in rows:
            print(f"{row['controller']:24s} {row['duration_s']:10.3g} {row['max_error_um']:13.4f} "
                  f"{row['rms_error_um']:13.4f} {row['stable']!s:>7s}")
        if args.plot:
            print(f"figure -> {args.plot}")
    return 0
