"""``phrod replay``: rerun the command a record's provenance names and compare the numbers."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..cli import main as cli_main
from ..records import load, read_provenance
from ..robot import Robot

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

#: Numbers that measure the computer, not the result: never compared.
UNCOMPARED = ("wall", "realtime", "simulation_time_s", "case_id")


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "replay", help="rerun what produced a record and compare the numbers",
        description="Read RECORD's provenance (RECORD.provenance.json), rerun its command line "
        "on the robot recorded there (written to a temporary folder, so a changed robot file "
        "does not matter) with every result file redirected to that folder, and compare each "
        "result's numbers with the recorded ones. Exit 0 when every column agrees within the "
        "tolerance, 1 otherwise; prints the largest difference per column. Wall-clock "
        "columns (wall_time_s, realtime_factor) are not compared.")
    parser.add_argument("record", metavar="RECORD", help="a result file with a provenance")
    parser.add_argument("--tolerance", type=float, default=1e-9,
                        help="largest |difference| per column relative to the column's largest "
                        "|value| (default 1e-9)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(handler=run)


def _rewritten(argv, outputs, cwd: Path, scratch: Path, robot_file: Path) -> list:
    """``argv`` with the result files moved to ``scratch`` and the robot replaced by
    ``robot_file``."""
    moved = {str(Path(path).resolve()): str(scratch / Path(path).name) for path in outputs}
    result, skip = [], False
    for token in argv:
        if skip:
            skip = False
            continue
        name, equals, value = token.partition("=")
        if name in ("--robot", "--rod"):
            skip = not equals
            continue
        target = value if equals else token
        resolved = str((cwd / target).resolve()) if target and not target.startswith("-") \
            else None
        if resolved in moved:
            target = moved[resolved]
            token = f"{name}={target}" if equals else target
        result.append(token)
    return result + ["--robot", str(robot_file)]


def _numbers(path: Path) -> dict:
    """Column or key -> array of the numbers in a result file (CSV, JSON or a robot file)."""
    suffix = path.suffix.lower()
    if suffix in (".json", ".toml"):
        data = (json.loads(path.read_text(encoding="utf-8")) if suffix == ".json"
                else tomllib.loads(path.read_text(encoding="utf-8")))
        flat = {}

        def walk(prefix, value):
            if isinstance(value, dict):
                for key, item in value.items():
                    walk(f"{prefix}.{key}" if prefix else str(key), item)
            elif isinstance(value, list) and value and all(
                    isinstance(item, (int, float)) and not isinstance(item, bool)
                    for item in np.ravel(np.array(value, dtype=object))):
                flat[prefix] = np.asarray(value, dtype=float).ravel()
            elif isinstance(value, (int, float)) and not isinstance(value, bool):
                flat[prefix] = np.array([float(value)])

        walk("", data)
        return flat
    return dict(load(path).columns)


def _compare(recorded: Path, replayed: Path, tolerance: float) -> list:
    """One row per compared column: name, largest |difference|, relative to the column's
    largest |value|, and whether it agrees."""
    old, new = _numbers(recorded), _numbers(replayed)
    rows = []
    for name in sorted(set(old) | set(new)):
        if any(word in name for word in UNCOMPARED):
            continue
        if name not in old or name not in new or old[name].shape != new[name].shape:
            rows.append({"file": recorded.name, "column": name, "max_difference": None,
                         "relative": None, "agrees": False})
            continue
        a, b = old[name], new[name]
        # Equal values (infinities too: an unstable case's settling time) and NaN against NaN
        # agree.
        same = (a == b) | (np.isnan(a) & np.isnan(b))
        with np.errstate(invalid="ignore"):
            difference = np.where(same, 0.0, np.abs(a - b))
        difference = np.where(np.isnan(difference), math.inf, difference)
        largest = float(np.max(difference)) if difference.size else 0.0
        finite = np.abs(a[np.isfinite(a)])
        scale = float(np.max(finite)) if finite.size else 0.0
        relative = largest / scale if scale > 0 else (0.0 if largest == 0 else math.inf)
        rows.append({"file": recorded.name, "column": name, "max_difference": largest,
                     "relative": relative, "agrees": relative <= tolerance})
    return rows


def run(args: argparse.Namespace) -> int:
    if not (args.tolerance >= 0 and math.isfinite(args.tolerance)):
        raise ValueError(f"--tolerance = {args.tolerance} is invalid: must be finite and >= 0")
    record = Path(args.record)
    if not record.is_file():
        raise ValueError(f"{record}: no such record")
    provenance = read_provenance(record)
    if provenance is None:
        raise ValueError(f"{record}: has no provenance ({record.name}.provenance.json): "
                         "nothing says what produced it")
    argv = provenance.get("argv")
    if not argv or not provenance.get("robot"):
        raise ValueError(f"{record}: its provenance names no command line and robot "
                         "(an API call's record cannot be replayed)")
    outputs = provenance.get("outputs") or [str(record.resolve())]
    cwd = Path(provenance.get("cwd") or ".")
    if not cwd.is_dir():
        cwd = Path.cwd()
    with tempfile.TemporaryDirectory(prefix="phrod-replay-") as folder:
        scratch = Path(folder)
        robot_file = scratch / "replayed-robot.toml"
        Robot.from_dict(provenance["robot"], source=f"{record} provenance").save(robot_file)
        command = _rewritten(argv, outputs, cwd, scratch, robot_file)
        previous = Path.cwd()
        captured = io.StringIO()
        try:
            os.chdir(cwd)
            with contextlib.redirect_stdout(captured):
                code = cli_main(command)
        finally:
            os.chdir(previous)
        if code != 0:
            raise RuntimeError(f"replaying `phrod {' '.join(command)}` exited with {code}")
        rows = []
        for output in outputs:
            original = Path(output)
            if original.is_file():
                rows += _compare(original, scratch / original.name, args.tolerance)
    agrees = all(row["agrees"] for row in rows) and bool(rows)
    if args.json:
        print(json.dumps({"record": str(record), "command": ["phrod", *argv],
                          "tolerance": args.tolerance, "agrees": agrees, "columns": rows},
                         default=str))
    else:
        print(f"phrod replay: phrod {' '.join(argv)}")
        for row in rows:
            difference = ("missing or reshaped" if row["max_difference"] is None else
                          f"{row['max_difference']:.3e} (relative {row['relative']:.3e})")
            print(f"  {'ok  ' if row['agrees'] else 'DIFF'} {row['file']}: "
                  f"{row['column']:28s} largest difference {difference}")
        print(f"  {'agrees' if agrees else 'DIFFERS'} within {args.tolerance:g} (relative)")
    return 0 if agrees else 1
