"""``phrod identify``: fit model parameters to measured records (thesis §5.4-5.5)."""

from __future__ import annotations

import argparse
import json
import math

from .. import identification
from ..identification.coupling import fit_axis_coupling
from ..identification.plots import plot_fit
from ..io import atomic_write_text
from ..records import read_record, trim_record
from .common import add_robot_arguments, figure_file, load_robot, output_file, record_outputs

#: ``phrod identify piezo --model``: the linear step fit and the nonlinear tube maps.
MODELS = ("linear", *identification.HYSTERESIS_MODELS, identification.BOUC_WEN_MODEL)


def _bounded_int(flag: str, low: int, high: int):
    """An argparse type: an integer in low..high, else the flag's error."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} {text!r} is invalid: not an "
                                             "integer") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{flag} {value} is invalid: must lie in "
                                             f"{low}..{high}")
        return value

    return parse


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "identify",
        help="fit parameters to measured records",
        description="Fit model parameters to records (CSV: t_s, a displacement column whose "
        "name carries axis and unit such as tip_x_um or position_um, and voltage_V for a step). "
        "Reports standard errors and flags parameters the data cannot determine.",
    )
    targets = parser.add_subparsers(dest="target", required=True, metavar="TARGET")
    piezo = targets.add_parser(
        "piezo", help="the tube's K, b and force factor from a step, or its hysteresis and creep",
        description="--model linear (the default): fit the PT230.94 tube's stiffness, damping "
        "and force factor (mass fixed at 1 g unless --free-mass) to a voltage step response. "
        "--model hysteresis / hysteresis+creep: fit the weights of the tube's "
        "Prandtl-Ishlinskii operator (and creep terms) in front of the robot's linear tube to "
        "voltage and stroke records (triangles at several amplitudes and rates, and a step held "
        "for seconds for the creep), jointly; each record's offset and drift are estimated. "
        "--model bouc-wen: fit the map w0 V - h[V], h a Bouc-Wen element (a, beta, gamma; "
        "the exponent held), to the same records.")
    piezo.add_argument("--model", choices=MODELS, default="linear",
                       help="linear: today's step fit; hysteresis: g PI[V]; hysteresis+creep: "
                       "g C[PI[V]]; bouc-wen: w0 V - h[V] (default linear)")
    piezo.add_argument("--data", required=True, nargs="+", action="extend", metavar="FILE",
                       help="record (CSV with voltage_V): one step for --model linear; one or "
                       "more (repeat --data or list them) for the nonlinear models")
    piezo.add_argument("--validate", nargs="*", default=[], metavar="FILE",
                       help="held-out records to score (their nrmse under 'validation')")
    piezo.add_argument("--free-mass", action="store_true",
                       help="fit the mass too (a step then determines only K/M, b/M and M * "
                       "force factor: expect it flagged; --model linear only)")
    plays, terms = identification.PLAY_COUNT_RANGE, identification.CREEP_TERM_RANGE
    piezo.add_argument("--plays", type=_bounded_int("--plays", *plays), default=8, metavar="N",
                       help=f"play operators of the hysteresis model, {plays[0]}..{plays[1]}, "
                       "thresholds uniform on [0, max |V|) (default 8)")
    piezo.add_argument("--creep-terms", type=_bounded_int("--creep-terms", *terms),
                       default=None, metavar="N", help="creep terms of --model "
                       f"hysteresis+creep, {terms[0]}..{terms[1]}, time constants log-spaced over "
                       "--creep-time-range (default: one per decade)")
    piezo.add_argument("--creep-time-range", type=float, nargs=2, default=None,
                       metavar=("T_MIN", "T_MAX"), help="s (default: 0.01 s to the longest "
                       "record's duration: slower terms are unobservable)")
    piezo.add_argument("--bouc-wen-exponent", type=float, default=None, metavar="N",
                       help="the Bouc-Wen element's exponent n, held, in [1, 8] (--model "
                       "bouc-wen; default 1)")
    piezo.add_argument("--no-drift", action="store_true", help="the sensor does not drift: "
                       "no linear drift per record (default: estimated)")
    add_robot_arguments(piezo)
    piezo.add_argument("--out", type=output_file, metavar="FILE",
                       help="write the robot with the fitted "
                       "parameters (a robot file; their standard errors in its top comment; "
                       "the nonlinear models write [actuator.hysteresis] and [actuator.creep], "
                       "bouc-wen [actuator.hysteresis] and [actuator.bouc_wen])")
    piezo.add_argument("--json", action="store_true", help="print one JSON object")
    piezo.add_argument("--plot", type=figure_file, metavar="FILE",
                       help="measured against fitted, and residuals")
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
    fiber.add_argument("--out", type=output_file, metavar="FILE",
                       help="write the robot with the fitted damping "
                       "(a robot file; the standard errors in its top comment)")
    fiber.add_argument("--release-time", type=float, default=None, metavar="S",
                       help="drop the samples before this time, s (default: the record starts "
                       "at the release)")
    fiber.add_argument("--linear", action="store_true",
                       help="the fast path: fit with the release linearised about rest (the "
                       "midpoint rule's map in modal form); the nonlinear model's difference at "
                       "the optimum is reported as linear_model_error (fraction of the range)")
    fiber.add_argument("--json", action="store_true", help="print one JSON object")
    fiber.add_argument("--plot", type=figure_file, metavar="FILE",
                       help="measured against fitted, and residuals")
    fiber.set_defaults(handler=run_fiber)
    _register_coupling(targets)


def _register_coupling(targets) -> None:
    coupling = targets.add_parser(
        "coupling", help="the tube's x-y coupling from a one-electrode-at-a-time sweep",
        description="Fit the tube's axis gains g_x, g_y and cross-couplings C_xy, C_yx "
        "(d = R(theta) C diag(g) v, docs/model.md) to records of both sensors under a sweep "
        "that drives one electrode at a time (CSV: t_s, voltage_x_V, voltage_y_V, "
        "actuator_x_um, actuator_y_um; `phrod synth coupling` writes one). The sensors' "
        "rotation theta is held (--sensor-rotation-rad): the data determine only the four "
        "entries of R C diag(g); --fit-rotation shows that verdict.")
    coupling.add_argument("--data", required=True, nargs="+", action="extend", metavar="FILE",
                          help="coupling records (CSV)")
    coupling.add_argument("--sensors", choices=("actuator", "tip"), default="actuator",
                          help="the tube's sensors (default) or the tip's")
    coupling.add_argument("--sensor-rotation-rad", type=float, default=0.0, metavar="RAD",
                          help="theta held in the fit, rad (default 0)")
    coupling.add_argument("--fit-rotation", action="store_true",
                          help="fit theta too (it is not identifiable: the verdict says so)")
    add_robot_arguments(coupling)
    coupling.add_argument("--actuator", metavar="nonlinear|FILE", default=None,
                          help="the tube's believed hysteresis and creep per electrode (as for "
                          "the other commands; default: the robot's)")
    coupling.add_argument("--out", type=output_file, metavar="FILE",
                          help="write the fitted [actuator.coupling] as an actuator file")
    coupling.add_argument("--json", action="store_true", help="print one JSON object")
    coupling.set_defaults(handler=run_coupling)


def run_coupling(args: argparse.Namespace) -> int:
    robot = load_robot(args)
    result = fit_axis_coupling(args.data, robot=robot, sensors=args.sensors,
                               sensor_rotation_rad=args.sensor_rotation_rad,
                               fit_rotation=args.fit_rotation)
    summary = _json_safe(result.summary())
    if args.out:
        table = result.actuator_table()
        lines = ["# phrod identify coupling: the tube's x-y coupling fitted to "
                 + ", ".join(result.records_used),
                 "[actuator.coupling]",
                 f"axis_gains = [{table['axis_gains'][0]!r}, {table['axis_gains'][1]!r}]",
                 "matrix = [" + ", ".join(repr(float(v)) for v in table["matrix"]) + "]",
                 f"sensor_rotation_rad = {table['sensor_rotation_rad']!r}"]
        atomic_write_text(args.out, "\n".join(lines) + "\n")
        summary["out"] = args.out
    record_outputs(args, robot, [args.out] if args.out else [],
                   integrator={"model": "two-axis tube, quasi-static coupling"})
    if args.json:
        print(json.dumps(summary, allow_nan=False, default=_nan_to_none))
        return 0
    print("phrod identify coupling: " + ", ".join(result.records_used))
    for name, value in result.parameters.items():
        verdict = "identifiable" if result.identifiable[name] else "NOT identifiable"
        print(f"  {name:20s} {value:.6g} +- {result.standard_errors[name]:.3g}  ({verdict})")
    print(f"  rank {result.rank} of {len(result.names)}, "
          f"condition {result.condition_number:.3g}")
    for source, score in result.nrmse.items():
        print(f"  NRMSE {score:.3e}  {source}")
    return 0


def _finite_or_none(mapping):
    return {key: (value if math.isfinite(value) else None) for key, value in mapping.items()}


def run_piezo(args: argparse.Namespace) -> int:
    if args.model != "linear":
        return _run_piezo_hysteresis(args)
    if args.bouc_wen_exponent is not None:
        raise ValueError("--bouc-wen-exponent is for --model bouc-wen: --model linear has no "
                         "Bouc-Wen element")
    if len(args.data) != 1:
        raise ValueError(f"--model linear fits one step record: give one --data FILE (got "
                         f"{len(args.data)})")
    robot = load_robot(args)
    record = read_record(args.data[0])
    held_out = [read_record(path) for path in args.validate]
    result = identification.fit_piezo(record, free_mass=args.free_mass, validate=held_out,
                                      robot=robot)
    return _report(args, result, [record], held_out, "piezo", "PT230.94 step response fit",
                   robot)


def _run_piezo_hysteresis(args: argparse.Namespace) -> int:
    if args.bouc_wen_exponent is not None and args.model != identification.BOUC_WEN_MODEL:
        raise ValueError(f"--bouc-wen-exponent is for --model bouc-wen: --model {args.model} "
                         "has no Bouc-Wen element")
    exponent = args.bouc_wen_exponent
    if exponent is not None and not (math.isfinite(exponent) and 1.0 <= exponent <= 8.0):
        raise ValueError(f"--bouc-wen-exponent {exponent} is invalid: must lie in [1, 8]")
    if args.free_mass:
        raise ValueError(f"--free-mass is for --model linear: --model {args.model} holds the "
                         "robot's linear tube (mass, stiffness, damping, force factor) fixed")
    robot = load_robot(args)
    records = [read_record(path) for path in args.data]
    held_out = [read_record(path) for path in args.validate]
    if args.model == identification.BOUC_WEN_MODEL:
        exponent = 1.0 if args.bouc_wen_exponent is None else args.bouc_wen_exponent
        result = identification.fit_piezo_bouc_wen(
            records, robot=robot, exponent=exponent, drift=not args.no_drift,
            validate=held_out)
        return _report(args, result, records, held_out, "piezo",
                       f"PT230.94 {args.model} fit (V_eff = w0 V - h)", robot)
    result = identification.fit_piezo_hysteresis(
        records, model=args.model, robot=robot, play_count=args.plays,
        creep_terms=args.creep_terms, creep_time_range=args.creep_time_range,
        drift=not args.no_drift, validate=held_out)
    return _report(args, result, records, held_out, "piezo",
                   f"PT230.94 {args.model} fit (Prandtl-Ishlinskii)", robot)


def run_fiber(args: argparse.Namespace) -> int:
    names = [name.strip() for name in args.params.split(",") if name.strip()]
    robot = load_robot(args)
    if args.elements is None:
        args.elements = robot.rod.elements
    record = read_record(args.data)
    held_out = [read_record(path) for path in args.validate]
    result = identification.fit_fiber(record, params=names, elements=args.elements,
                                      validate=held_out, release_time=args.release_time,
                                      robot=robot, linear=args.linear)
    if args.release_time is not None:
        record = trim_record(record, args.release_time)
    return _report(args, result, [record], held_out, "fiber",
                   "Optical fibre free decay fit (thesis Figs. 20/21)", robot)


def _data_text(args) -> str:
    return ", ".join(args.data) if isinstance(args.data, list) else str(args.data)


def _write_fitted(args, result, robot, target: str) -> None:
    title = (f"phrod identify {target}: {robot.name or robot.source} fitted to "
             f"{_data_text(args)} (read it with --robot {args.out})")
    if isinstance(result, (identification.HysteresisFitResult,
                           identification.BoucWenFitResult)):
        try:
            fitted = identification.fitted_tube_robot(robot, result)
        except ValueError as error:
            raise ValueError(f"--out with --model {args.model} is refused: the robot file "
                             f"cannot hold the fitted [actuator.hysteresis] / [actuator.creep] "
                             f"tables ({error})") from error
        comment = identification.hysteresis_fit_comment(result, title)
        integrator = {"model": f"tube, exact step response behind the {result.model} map"}
    else:
        fitted = identification.fitted_robot(robot, result)
        comment = identification.fit_comment(result, title)
        integrator = ({"model": "phs", "integrator": "midpoint", "elements": args.elements}
                      if target == "fiber" else {"model": "tube, exact step response"})
    atomic_write_text(args.out, comment + "\n" + fitted.to_toml())
    record_outputs(args, robot, [args.out], integrator=integrator,
                   extra={"fit": _json_safe(result.summary())})


def _report(args, result, records, held_out, target: str, title: str, robot) -> int:
    if args.out:
        _write_fitted(args, result, robot, target)
    summary = result.summary()
    # The held-out records' scores on their own (also in nrmse beside the fit's).
    summary.setdefault("validation", {item.source: result.nrmse[item.source]
                                      for item in held_out})
    if args.out:
        summary["out"] = args.out
    summary["standard_errors"] = _finite_or_none(summary["standard_errors"])
    summary["condition_number"] = (summary["condition_number"]
                                   if math.isfinite(summary["condition_number"]) else None)
    if args.plot:
        plot_fit(result, [*records, *held_out], args.plot, title=title)
        summary["plot"] = args.plot
    if args.json:
        print(json.dumps(_json_safe(summary), allow_nan=False, default=_nan_to_none))
    else:
        print(f"phrod identify {target}: " + ", ".join(
            f"{item.source} ({len(item.time)} samples)" for item in records))
        for name, value in result.parameters.items():
            error = result.standard_errors[name]
            verdict = "identifiable" if result.identifiable[name] else "NOT identifiable"
            unit = identification.PARAMETER_UNITS.get(name, "")
            print(f"  {name:13s} {value:.6g} +- {error:.3g} {unit}  ({verdict})")
        print(f"  rank {result.rank} of {len(result.names)}, "
              f"condition {result.condition_number:.3g}")
        for source, score in result.nrmse.items():
            role = " (validation)" if source in summary["validation"] else ""
            print(f"  NRMSE {score:.3e}  {source}{role}")
        print(f"  {result.simulations} simulations, {result.wall_time_s:.2f} s "
              f"({result.simulation_time_s:.2f} s simulating)")
        for source, error in result.linear_model_error.items():
            print(f"  linearised model vs nonlinear at the optimum: {error:.2e} of the range "
                  f"({source})")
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
