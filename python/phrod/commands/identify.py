"""``phrod identify``: fit model parameters to measured records (thesis §5.4-5.5)."""

from __future__ import annotations

import argparse
import json
import math

from .. import identification
from ..identification.plots import plot_fit
from ..io import atomic_write_text
from ..records import read_record, trim_record
from .common import add_robot_arguments, load_robot, record_outputs


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "identify",
        help="fit parameters to measured records",
        description="Fit model parameters to records (CSV: t_s, a displacement column whose "
        "name carries axis and unit such as tip_x_um or position_um, and voltage_V for a step). "
        "Reports standard errors and flags parameters the data cannot determine.",
    )
    targets = parser.add_subparsers(dest="target", required=True, metavar="TARGET")
    piezo = targets.add_parser("piezo", help="the tube's K, b and force factor from a step",
                               description="Fit the PT230.94 tube's stiffness, damping and "
                               "force factor (mass fixed at 1 g unless --free-mass) to a voltage "
                               "step response.")
    piezo.add_argument("--data", required=True, metavar="FILE", help="step record (CSV)")
    piezo.add_argument("--validate", nargs="*", default=[], metavar="FILE",
                       help="held-out step records to score")
    piezo.add_argument("--free-mass", action="store_true",
                       help="fit the mass too (a step then determines only K/M, b/M and M * "
                       "force factor: expect it flagged)")
    add_robot_arguments(piezo)
    piezo.add_argument("--out", metavar="FILE", help="write the robot with the fitted "
                       "parameters (a robot file; their standard errors in its top comment)")
    piezo.add_argument("--json", action="store_true", help="print one JSON object")
    piezo.add_argument("--plot", metavar="FILE", help="measured against fitted, and residuals")
    piezo.set_defaults(handler=run_piezo)
    fiber = targets.add_parser("fiber", help="the fibre's damping from a free decay of its tip",
                               description="Fit the optical fibre's damping entries (diagonals "
                               "of Bse and Bbt, port-Hamiltonian rod) to a free decay of the tip "
                               "that starts at the release; the initial deflection and the "
                               "sensor offset are estimated from each record.")
    fiber.add_argument("--data", required=True, metavar="FILE", help="decay record (CSV)")
    fiber.add_argument("--validate", nargs="*", default=[], metavar="FILE",
                       help="held-out decay records to score (e.g. other voltages)")
    fiber.add_argument("--params", default=",".join(identification.FIBER_PARAMETERS),
                       help="comma-separated damping entries to fit (default all six: "
                       + ",".join(identification.FIBER_PARAMETERS) + ")")
    fiber.add_argument("--elements", type=int, default=None,
                       help="rod grid size n (default: the robot's, 20)")
    add_robot_arguments(fiber)
    fiber.add_argument("--out", metavar="FILE", help="write the robot with the fitted damping "
                       "(a robot file; the standard errors in its top comment)")
    fiber.add_argument("--release-time", type=float, default=None, metavar="S",
                       help="drop the samples before this time, s (default: the record starts "
                       "at the release)")
    fiber.add_argument("--json", action="store_true", help="print one JSON object")
    fiber.add_argument("--plot", metavar="FILE", help="measured against fitted, and residuals")
    fiber.set_defaults(handler=run_fiber)


def _finite_or_none(mapping):
    return {key: (value if math.isfinite(value) else None) for key, value in mapping.items()}


def run_piezo(args: argparse.Namespace) -> int:
    robot = load_robot(args)
    record = read_record(args.data)
    held_out = [read_record(path) for path in args.validate]
    result = identification.fit_piezo(record, free_mass=args.free_mass, validate=held_out,
                                      robot=robot)
    return _report(args, result, record, held_out, "piezo", "PT230.94 step response fit",
                   robot)


def run_fiber(args: argparse.Namespace) -> int:
    names = [name.strip() for name in args.params.split(",") if name.strip()]
    robot = load_robot(args)
    if args.elements is None:
        args.elements = robot.rod.elements
    record = read_record(args.data)
    held_out = [read_record(path) for path in args.validate]
    result = identification.fit_fiber(record, params=names, elements=args.elements,
                                      validate=held_out, release_time=args.release_time,
                                      robot=robot)
    if args.release_time is not None:
        record = trim_record(record, args.release_time)
    return _report(args, result, record, held_out, "fiber",
                   "Optical fibre free decay fit (thesis Figs. 20/21)", robot)


def _write_fitted(args, result, robot, target: str) -> None:
    fitted = identification.fitted_robot(robot, result)
    title = (f"phrod identify {target}: {robot.name or robot.source} fitted to {args.data} "
             f"(read it with --robot {args.out})")
    atomic_write_text(args.out, identification.fit_comment(result, title) + "\n"
                      + fitted.to_toml())
    integrator = ({"model": "phs", "integrator": "midpoint", "elements": args.elements}
                  if target == "fiber" else {"model": "tube, exact step response"})
    record_outputs(args, robot, [args.out], integrator=integrator,
                   extra={"fit": _json_safe(result.summary())})


def _report(args, result, record, held_out, target: str, title: str, robot) -> int:
    if args.out:
        _write_fitted(args, result, robot, target)
    summary = result.summary()
    if args.out:
        summary["out"] = args.out
    summary["standard_errors"] = _finite_or_none(summary["standard_errors"])
    summary["condition_number"] = (summary["condition_number"]
                                   if math.isfinite(summary["condition_number"]) else None)
    if args.plot:
        plot_fit(result, [record, *held_out], args.plot, title=title)
        summary["plot"] = args.plot
    if args.json:
        print(json.dumps(_json_safe(summary), allow_nan=False, default=_nan_to_none))
    else:
        print(f"phrod identify {target}: {record.source} ({len(record.time)} samples)")
        for name, value in result.parameters.items():
            error = result.standard_errors[name]
            verdict = "identifiable" if result.identifiable[name] else "NOT identifiable"
            unit = identification.PARAMETER_UNITS.get(name, "")
            print(f"  {name:13s} {value:.6g} +- {error:.3g} {unit}  ({verdict})")
        print(f"  rank {result.rank} of {len(result.names)}, "
              f"condition {result.condition_number:.3g}")
        for source, score in result.nrmse.items():
            print(f"  NRMSE {score:.3e}  {source}")
        print(f"  {result.simulations} simulations, {result.wall_time_s:.2f} s "
              f"({result.simulation_time_s:.2f} s simulating)")
        if args.out:
            print(f"  fitted robot -> {args.out}")
    return 0


def _nan_to_none(value):
    return None


def _json_safe(value):
    """NaN and infinite floats (undetermined errors and correlations) become null."""
    if isinstance(value, dict):
        return {key: _json_safe(item) for key, item in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
