"""``phrod identify``: fit model parameters to measured records (thesis §5.4-5.5)."""

from __future__ import annotations

import argparse
import json
import math

from .. import identification
from ..records import read_record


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
    piezo.add_argument("--json", action="store_true", help="print one JSON object")
    piezo.add_argument("--plot", metavar="FILE", help="measured against fitted, and residuals")
    piezo.set_defaults(handler=run_piezo)


def _finite_or_none(mapping):
    return {key: (value if math.isfinite(value) else None) for key, value in mapping.items()}


def run_piezo(args: argparse.Namespace) -> int:
    record = read_record(args.data)
    held_out = [read_record(path) for path in args.validate]
    result = identification.fit_piezo(record, free_mass=args.free_mass, validate=held_out)
    summary = result.summary()
    summary["standard_errors"] = _finite_or_none(summary["standard_errors"])
    summary["condition_number"] = (summary["condition_number"]
                                   if math.isfinite(summary["condition_number"]) else None)
    if args.plot:
        from ..identification_plots import plot_fit

        plot_fit(result, [record, *held_out], args.plot, title="PT230.94 step response fit")
        summary["plot"] = args.plot
    if args.json:
        print(json.dumps(summary, allow_nan=False, default=_nan_to_none))
    else:
        print(f"phrod identify piezo: {record.source} ({len(record.time)} samples)")
        for name, value in result.parameters.items():
            error = result.standard_errors[name]
            verdict = "identifiable" if result.identifiable[name] else "NOT identifiable"
            unit = identification.PARAMETER_UNITS.get(name, "")
            print(f"  {name:13s} {value:.6g} +- {error:.3g} {unit}  ({verdict})")
        print(f"  rank {result.rank} of {len(result.names)}, condition {result.condition_number:.3g}")
        for source, score in result.nrmse.items():
            print(f"  NRMSE {score:.3e}  {source}")
    return 0


def _nan_to_none(value):
    return None
