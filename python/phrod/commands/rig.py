"""``phrod rig``: the thesis's rig experiments on the simulated rig (§6.3, x axis)."""

from __future__ import annotations

import argparse
import json

from ..controllers import CONTROLLERS, DEFAULT_GAINS, THESIS_RIG_GAINS
from ..scenarios import rig
from .common import add_robot_arguments, load_robot, record_outputs


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "rig", help="the rig experiments (Figs. 32-34) on the simulated rig",
        description="Run the embedded controller at 10 kHz on the simulated rig (laser sensors "
        "with noise, quantisation and latency; 20x amplifier with limits) around the "
        "port-Hamiltonian fibre on the tube, x axis only.")
    kinds = parser.add_subparsers(dest="kind", required=True, metavar="SCENARIO")
    for name, text in (("step", "a 4 µm setpoint (Fig. 32)"),
                       ("push", "a 6 µm setpoint with a push to about -21 µm (Fig. 33)"),
                       ("track", "a time-varying trajectory (Fig. 34)"),
                       ("spiral", ("the x component of the thesis spiral (default 1 s), "
                                   "smooth end and reference shaping"))):
        sub = kinds.add_parser(name, help=text)
        add_robot_arguments(sub)
        sub.add_argument("--controller", choices=sorted(CONTROLLERS), default=None,
                         help="the embedded step's law (default: the robot's, ida-pbc for the "
                         "fibre; default gains: the robot's for its law, else ida-pbc "
                         f"{DEFAULT_GAINS[0]:g} {DEFAULT_GAINS[1]:g}; collocated, observer 50 1)")
        group = sub.add_mutually_exclusive_group()
        group.add_argument("--gains", nargs=2, type=float, metavar=("KT", "BT"),
                           default=None, help="Kt (N/m), bt (N s/m)")
        group.add_argument("--thesis-gains", action="store_const", dest="gains",
                           const=list(THESIS_RIG_GAINS), help="§6.3: Kt = 500, bt = 1")
        sub.add_argument("--duration", type=float, default=None, help="s")
        sub.add_argument("--elements", type=int, default=None,
                         help="rod elements (default: the robot's, 20)")
        sub.add_argument("--noise-um", type=float, default=None,
                         help="sensor noise std, µm (default: the robot's, 0.02)")
        sub.add_argument("--target-um", type=float, default=None, help="setpoint, µm")
        if name == "push":
            sub.add_argument("--push-force-un", type=float, default=-0.6,
                             help="push, µN (default -0.6: the tip to about -21 µm)")
        if name == "track":
            sub.add_argument("--amplitude-um", type=float, default=4.0)
            sub.add_argument("--frequency-hz", type=float, default=0.1)
        if name == "spiral":
            sub.add_argument("--ease", type=float, default=0.1,
                             help="smooth start/end fraction (0: the thesis's timing)")
            sub.add_argument("--no-feedforward", action="store_true")
            sub.add_argument("--voltage-limit", type=float, default=None,
                             help="tube and amplifier limit, +-V (default: the robot's, 200)")
        sub.add_argument("--log", metavar="FILE", help="keep the sample log (CSV)")
        sub.add_argument("--json", action="store_true")
        sub.add_argument("--plot", metavar="FILE")
        sub.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    robot = load_robot(args)
    args.controller = args.controller or robot.controller.law
    if args.elements is None:
        args.elements = robot.rod.elements
    extra = {}
    if args.kind == "push":
        extra["push_force_un"] = args.push_force_un
    if args.kind == "track":
        extra.update(amplitude_um=args.amplitude_um, frequency_hz=args.frequency_hz)
    if args.kind == "spiral":
        extra.update(ease=args.ease, feedforward=not args.no_feedforward,
                     voltage_limit=args.voltage_limit)
    result = rig.run_rig(args.kind, duration=args.duration,
                         gains=tuple(args.gains) if args.gains else None,
                         elements=args.elements, noise_um=args.noise_um,
                         target_um=args.target_um, log_path=args.log,
                         controller=args.controller, robot=robot, **extra)
    record_outputs(args, robot, [args.log],
                   integrator={"integrator": "implicit midpoint between ticks",
                               "sample_rate_hz": robot.sensors.sample_rate_hz,
                               "elements": args.elements})
    metrics = rig.rig_metrics(result)
    summary = {"robot": robot.name, "scenario": args.kind, "controller": result.controller,
               "gains": {"Kt": result.gains[0], "bt": result.gains[1]}, **metrics}
    if args.plot:
        rig.plot_rig(result, args.plot)
        summary["plot"] = args.plot
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"phrod rig {args.kind}: {result.controller}, Kt = {result.gains[0]:g} N/m, "
              f"bt = {result.gains[1]:g} N s/m")
        for key, value in metrics.items():
            text = f"{value:.4g}" if isinstance(value, float) else f"{value}"
            print(f"  {key:18s} {text}")
    return 0
