"""``phrod synth``: synthetic records from known parameters, to test identification with."""

from __future__ import annotations

import argparse

from .. import identification
from ..records import write_record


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
    piezo.add_argument("--rate-hz", type=float, default=10_000.0, help="sampling, Hz")
    piezo.add_argument("--noise-um", type=float, default=0.02,
                       help="sensor noise std, µm (default 0.02: a Keyence LC-2420)")
    piezo.add_argument("--seed", type=int, default=0)
    piezo.add_argument("--out", required=True, metavar="FILE")
    piezo.set_defaults(handler=run_piezo)


def run_piezo(args: argparse.Namespace) -> int:
    record = identification.synthesize_piezo_step(
        voltage=args.voltage, duration=args.duration, step_time=args.step_time,
        sample_rate_hz=args.rate_hz, noise_std=args.noise_um * 1e-6, seed=args.seed)
    write_record(args.out, record, unit="um", name="actuator")
    print(f"phrod synth piezo: {len(record.time)} samples -> {args.out}")
    return 0
