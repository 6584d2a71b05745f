"""``phrod robot``: scaffold a robot file, or show a robot and what follows from it."""

from __future__ import annotations

import argparse
import json
import math

from ..robot import Robot

PRESET_NAMES = ("fiber", "steel")


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "robot", help="robot files: scaffold one, show one with its derived quantities",
        description="A robot file (TOML, SI, the unit in every key's name) describes the rod, "
        "the tube and its amplifier, the sensors, the controller and optionally a scan; every "
        "command reads one with --robot FILE.")
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    init = actions.add_parser("init", help="print a complete, commented robot file",
                              description="Print a shipped robot as a complete robot file on "
                              "stdout (every key, its meaning, unit and default in a comment): "
                              "phrod robot init --from fiber > mine.toml")
    init.add_argument("--from", dest="preset", choices=PRESET_NAMES, default="fiber",
                      help="the shipped robot to start from (default fiber)")
    init.set_defaults(handler=run_init)
    show = actions.add_parser("show", help="a robot and its derived quantities",
                              description="Print a robot (default: the fibre preset) and its "
                              "derived quantities: first bending frequencies of the rod alone "
                              "(clamped at the tube), static tip compliance, the tube's static "
                              "gain and stroke at the voltage limit.")
    show.add_argument("file", nargs="?", default="fiber", metavar="FILE",
                      help="robot file, or a preset name (fiber, steel; default fiber)")
    show.add_argument("--json", action="store_true",
                      help="one JSON object: the robot's sections and, at the top level, "
                      "first_frequency_hz, static_tip_compliance_m_per_n, "
                      "stroke_um_at_voltage_limit and the other derived quantities")
    show.set_defaults(handler=run_show)


def run_init(args: argparse.Namespace) -> int:
    print(Robot.preset(args.preset).to_toml(), end="")
    return 0


def run_show(args: argparse.Namespace) -> int:
    robot = Robot.load(args.file)
    derived = robot.derived()
    if args.json:
        print(json.dumps({"source": robot.source, **robot.as_dict(), **derived},
                         allow_nan=False))
        return 0
    rod, tube = robot.rod, robot.actuator
    print(f"phrod robot: {robot.name or '(unnamed)'} ({robot.source})")
    if robot.description:
        print(f"  {robot.description}")
    print(f"  rod        L = {rod.length_m:g} m, r = {rod.radius_m:g} m, "
          f"E = {rod.youngs_modulus_pa:g} Pa, rho = {rod.density_kg_per_m3:g} kg/m^3, "
          f"n = {rod.elements}")
    print(f"  tube       M = {tube.mass_kg:g} kg, K = {tube.stiffness_n_per_m:g} N/m, "
          f"b = {tube.damping_n_s_per_m:g} N s/m, force factor {tube.force_factor_v_per_n:g} "
          f"V/N, limit +-{tube.voltage_limit_v:g} V")
    print(f"  sensors    {robot.sensors.sample_rate_hz:g} Hz, noise "
          f"{robot.sensors.noise_std_m:g} m, latency {robot.sensors.latency_periods}")
    control = robot.controller
    print(f"  controller {control.law}, Kt = {control.kt_n_per_m:g} N/m, "
          f"bt = {control.bt_n_s_per_m:g} N s/m")
    for key, value in derived.items():
        text = f"{value:.6g}" if isinstance(value, float) and math.isfinite(value) else value
        print(f"  {key:32s} {text}")
    return 0
