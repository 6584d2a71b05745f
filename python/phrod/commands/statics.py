"""``phrod statics``: the static equilibrium of a rod under tip and distributed loads."""

from __future__ import annotations

import argparse
import json

import numpy as np

from ..model.statics import plot_centreline, solve_statics
from .common import add_output_arguments, add_robot_arguments, load_robot


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "statics",
        help="static equilibrium by the shooting method",
        description="Static equilibrium of a clamped Cosserat rod (thesis eq. 17 with zero time "
        "derivatives), solved by shooting with Newton's method. Loads in N, N m, m/s^2; the rod "
        "is clamped at the origin along +z.",
    )
    add_robot_arguments(parser, default="steel")
    parser.add_argument("--tip-force", nargs=3, type=float, metavar=("FX", "FY", "FZ"),
                        default=[0.0, 0.0, 0.0], help="tip force, N")
    parser.add_argument("--tip-moment", nargs=3, type=float, metavar=("MX", "MY", "MZ"),
                        default=[0.0, 0.0, 0.0], help="tip moment, N m")
    parser.add_argument("--gravity", nargs=3, type=float, metavar=("GX", "GY", "GZ"),
                        default=[0.0, 0.0, 0.0], help="gravitational acceleration, m/s^2")
    parser.add_argument("--points", type=int, default=100,
                        help="grid points along the rod, both ends included (default 100)")
    add_output_arguments(parser, plot="write the centreline figure (.png/.pdf)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    rod = load_robot(args).rod_params()
    solution = solve_statics(
        rod,
        tip_force=args.tip_force,
        tip_moment=args.tip_moment,
        gravity=args.gravity,
        points=args.points,
    )
    tip = np.asarray(solution.tip_position)
    summary = {
        "rod": args.rod,
        "points": args.points,
        "tip_position": tip.tolist(),
        "base_force": np.asarray(solution.base_force).tolist(),
        "base_moment": np.asarray(solution.base_moment).tolist(),
        "iterations": solution.iterations,
        "load_steps": solution.load_steps,
        "residual": solution.residual,
    }
    if args.plot:
        force = ", ".join(f"{value:g}" for value in args.tip_force)
        plot_centreline(solution, args.plot,
                        title=f"{args.rod} rod, L = {rod.length:g} m, tip force [{force}] N")
        summary["plot"] = args.plot
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"phrod statics: {args.rod} rod (L = {rod.length:g} m), {args.points} points")
        print(f"  tip position      [{tip[0]:+.6e}, {tip[1]:+.6e}, {tip[2]:+.6e}] m")
        force = np.array2string(np.asarray(solution.base_force), precision=6)
        moment = np.array2string(np.asarray(solution.base_moment), precision=6)
        print(f"  base force n(0)   {force} N")
        print(f"  base moment m(0)  {moment} N m")
        print(f"  Newton iterations {solution.iterations} (load steps {solution.load_steps}), "
              f"scaled residual {solution.residual:.2e}")
        if args.plot:
            print(f"  figure            {args.plot}")
    return 0
