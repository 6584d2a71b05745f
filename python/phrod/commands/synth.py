"""``phrod synth``: synthetic records from known parameters, to test identification with."""

from __future__ import annotations

import argparse

from .. import identification
from ..records import write_record
from .common import add_robot_arguments, load_robot, record_outputs


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "synth", help="write synthetic records",
        description="Write a synthetic record (CSV, displacement in µm) from the thesis's "
        "parameters with white sensor noise.")
    targets = parser.add_subparsers(dest="target", required=True, metavar="TARGET")
    piezo = targets.add_parser("piezo", help="a voltage step response of the tube (Table 7)")
    piezo.add_argument("--voltage", type=float, default=200.0, help="step, V (default 200)")
    piezo.add_argument("--duration", type=float, default=0.2, help="s (default 0.2)")
    piezo.add_argument("--step-time", type=float, default=0.01, help="s (default 0.01)")
    piezo.add_argument("--rate-hz", type=float, default=None,
                       help="sampling, Hz (default: the robot's sensors, 10000)")
    piezo.add_argument("--noise-um", type=float, default=None,
                       help="sensor noise std, µm (default: the robot's, 0.02: a Keyence "
                       "LC-2420)")
    add_robot_arguments(piezo)
    piezo.add_argument("--seed", type=int, default=0)
    piezo.add_argument("--out", required=True, metavar="FILE")
    piezo.set_defaults(handler=run_piezo)
    fiber = targets.add_parser(
        "fiber", help="a free decay of the fibre's tip (Table 6 damping)",
        description="Release of the optical fibre (port-Hamiltonian rod, fibre preset) from a "
        "static tip deflection: set by a tube voltage (deflection = the tube's static stroke "
        "V / force_factor / K, 4.8 µm at 100 V) or by a tip force (Fig. 22: -1.6396 µN).")
    source = fiber.add_mutually_exclusive_group(required=True)
    source.add_argument("--voltage", type=float, help="tube voltage after the amplifier, V "
                        "(the thesis: 60, 80, 100)")
    source.add_argument("--tip-force-uN", type=float, help="held tip force, µN")
    fiber.add_argument("--duration", type=float, default=1.5, help="s (default 1.5)")
    fiber.add_argument("--rate-hz", type=float, default=None,
                       help="sampling, Hz (default: the robot's sensors, 10000)")
    fiber.add_argument("--noise-um", type=float, default=None,
                       help="sensor noise std, µm (default: the robot's, 0.02: a Keyence "
                       "LC-2420)")
    add_robot_arguments(fiber)
    fiber.add_argument("--axis", choices=("x", "y"), default="x")
    fiber.add_argument("--elements", type=int, default=None,
                       help="rod grid size n (default: the robot's, 20)")
    fiber.add_argument("--seed", type=int, default=0)
    fiber.add_argument("--out", required=True, metavar="FILE")
    fiber.set_defaults(handler=run_fiber)


def _sampling(args, robot):
    rate = robot.sensors.sample_rate_hz if args.rate_hz is None else args.rate_hz
    noise = robot.sensors.noise_std_m if args.noise_um is None else args.noise_um * 1e-6
    return rate, noise


def run_piezo(args: argparse.Namespace) -> int:
    robot = load_robot(args)
    rate, noise = _sampling(args, robot)
    record = identification.synthesize_piezo_step(
        voltage=args.voltage, duration=args.duration, step_time=args.step_time,
        sample_rate_hz=rate, noise_std=noise, seed=args.seed, robot=robot)
    write_record(args.out, record, unit="um", name="actuator")
    record_outputs(args, robot, [args.out], integrator={"model": "tube, exact step response"})
    print(f"phrod synth piezo: {len(record.time)} samples -> {args.out}")
    return 0


def run_fiber(args: argparse.Namespace) -> int:
    robot = load_robot(args)
    rate, noise = _sampling(args, robot)
    elements = robot.rod.elements if args.elements is None else args.elements
    record = identification.synthesize_fiber_release(
        voltage=args.voltage,
        tip_force=None if args.tip_force_uN is None else args.tip_force_uN * 1e-6,
        duration=args.duration, sample_rate_hz=rate, noise_std=noise,
        seed=args.seed, axis=args.axis, elements=elements, robot=robot)
    write_record(args.out, record, unit="um", name="tip")
    record_outputs(args, robot, [args.out],
                   integrator={"model": "phs", "integrator": "midpoint", "elements": elements})
    print(f"phrod synth fiber: {len(record.time)} samples -> {args.out}")
    return 0
