"""What every command shares: the robot it runs on (``--robot FILE`` or ``--rod PRESET``) and
the provenance written next to each result file.

The provenance rule (one for every format): a command that writes a result file (``--csv``,
``--out``, ``--summary``, ``--log``) also writes ``<file>.provenance.json`` beside it, after
the file itself and atomically: the robot (``Robot.as_dict()``), where it came from, the
phrod version, the command line, the working folder, the integrator settings where there are
any, the UTC time, and the Python, numpy and platform versions (phrod.records.provenance_of).

The output rule (one for every command): a result file's flag has ``type=output_file`` (or
``figure_file``, which also checks the figure's format); the command line checks every such
path with phrod.io.check_writable before the command runs (:func:`check_outputs`): a folder,
a read-only file or an unwritable folder ends in ``phrod CMD: error: cannot write PATH:
reason``, exit 1, before any work; missing parent folders are created.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional

from ..checks import describe_seconds, estimated_seconds
from ..io import check_writable
from ..records import write_provenance
from ..robot import PRESET_FOLDER, PRESETS, Robot

__all__ = ["LONG_RUN_SECONDS", "OutputFile", "add_actuator_arguments", "add_output_arguments",
           "add_robot_arguments",
           "announce_work", "check_outputs", "compensation_model", "figure_file", "load_robot",
           "output_file", "record_outputs", "robot_file_argument"]

#: A run estimated to take longer than this (s) is announced on stderr before it starts.
LONG_RUN_SECONDS = 60.0


class OutputFile(str):
    """A command-line value that names a result file: checked by :func:`check_outputs`."""


def output_file(text: str) -> OutputFile:
    """argparse type of a result file's flag (--csv, --out, --log, --summary)."""
    return OutputFile(text)


def figure_file(text: str) -> OutputFile:
    """argparse type of a figure's flag (--plot, --map): a result file whose suffix matplotlib
    can write (none: PNG); a usage error (exit 2) otherwise."""
    suffix = Path(text).suffix[1:].lower()
    if suffix:
        from matplotlib.backend_bases import FigureCanvasBase

        formats = FigureCanvasBase.get_supported_filetypes()
        if suffix not in formats:
            raise argparse.ArgumentTypeError(
                f"{text!r}: a figure cannot be written as .{suffix}: use one of "
                f"{', '.join('.' + name for name in sorted(formats))}")
    return OutputFile(text)


def add_output_arguments(parser: argparse.ArgumentParser, *, json: bool = True,
                         summary: Optional[str] = None, plot: Optional[str] = None,
                         csv: Optional[str] = None) -> None:
    """The result flags, spelled and typed one way in every command: ``--json`` (print one
    JSON object), and, for each of ``summary``, ``plot`` and ``csv`` given, that flag with the
    text as its help (``--plot`` a figure_file, the others output_file)."""
    if json:
        parser.add_argument("--json", action="store_true", help="print one JSON object")
    if summary is not None:
        parser.add_argument("--summary", type=output_file, metavar="FILE", help=summary)
    if plot is not None:
        parser.add_argument("--plot", type=figure_file, metavar="FILE", help=plot)
    if csv is not None:
        parser.add_argument("--csv", type=output_file, metavar="FILE", help=csv)


def check_outputs(args: argparse.Namespace) -> None:
    """Check every result file of the command line (the OutputFile values of ``args``) before
    the run: phrod.io.check_writable (OutputError, exit 1) and their missing folders created;
    two flags naming one file are a usage error (ValueError)."""
    seen = {}
    for name, value in sorted(vars(args).items()):
        if not isinstance(value, OutputFile):
            continue
        flag = "--" + name.replace("_", "-")
        where = str(Path(value).absolute())
        if where in seen:
            raise ValueError(f"{seen[where]} and {flag} both name {value}: give each its own "
                             "file")
        seen[where] = flag
        check_writable(value)
    for where in seen:  # every path checked first, then the missing folders made
        check_writable(where, create=True)

ROD_PRESETS = ("fiber", "steel")


def add_robot_arguments(parser: argparse.ArgumentParser, default: str = "fiber") -> None:
    """``--robot FILE`` and ``--rod PRESET``, mutually exclusive (default: the ``default``
    preset, a shipped robot file)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--robot", metavar="FILE", default=None,
                       help="robot file (TOML, see `phrod robot init`): the rod, tube, sensors "
                       "and controller; explicit flags override its values")
    group.add_argument("--rod", choices=ROD_PRESETS, default=None,
                       help=f"a shipped robot file (python/phrod/robots/NAME.toml; default "
                       f"{default}: thesis Tables {'5-7' if default == 'fiber' else '3/4'})")
    parser.set_defaults(robot_default=default)


def add_actuator_arguments(parser: argparse.ArgumentParser, compensation: bool = True) -> None:
    """``--actuator nonlinear|FILE`` (the tube's hysteresis, creep and amplifier dynamics from
    an actuator file, or the PT230-class preset) and, with ``compensation``, ``--compensate``
    and ``--compensation-model FILE`` (the tube map the controller inverts, an actuator file
    such as `phrod identify piezo --out`; default: the plant's own)."""
    parser.add_argument("--actuator", metavar="nonlinear|FILE", default=None,
                        help="the tube's nonlinear parts: 'nonlinear' (a PT230-class tube: "
                        "13 %% hysteresis, 1.5 %% creep per decade, amplifier bandwidth and slew "
                        "rate; docs/model.md) or an actuator file with [actuator.hysteresis], "
                        "[actuator.creep], [actuator.amplifier] tables (default: the robot's)")
    if compensation:
        parser.add_argument("--compensate", action="store_true", default=None,
                            help="invert the tube's hysteresis and creep in front of the tube")
        parser.add_argument("--compensation-model", metavar="FILE", default=None,
                            help="the tube map to invert (an actuator or robot file, e.g. an "
                            "identified one; implies --compensate; default: the plant's own)")


def apply_compensation(args: argparse.Namespace, robot: Robot) -> Robot:
    """The robot with ``--compensate`` or ``--compensation-model`` switched on in its
    controller (``controller.compensate_actuator``; RobotFileError when its tube has nothing to
    compensate); unchanged without them."""
    if getattr(args, "compensate", None) or getattr(args, "compensation_model", None):
        if not robot.actuator.is_nonlinear:
            raise ValueError("--compensate needs a nonlinear tube to invert: give --actuator "
                             "nonlinear|FILE or a robot with [actuator.hysteresis]/"
                             "[actuator.creep]")
        return robot.with_compensation()
    return robot


def compensation_model(args: argparse.Namespace, robot: Robot):
    """The TubeNonlinearityParams of ``--compensation-model`` (None when not given)."""
    path = getattr(args, "compensation_model", None)
    if not path:
        return None
    return robot.with_actuator(path).compensation_map()


def load_robot(args: argparse.Namespace) -> Robot:
    """The robot the command runs on; RobotFileError (a ValueError, exit 2) when its file is
    invalid. Sets ``args.rod`` to the robot's name for reports (``args.rod_given``: the
    ``--rod`` given, if any)."""
    if not hasattr(args, "rod_given"):
        args.rod_given = getattr(args, "rod", None)
    if getattr(args, "robot", None):
        robot = Robot.load(Path(args.robot))
    else:
        robot = Robot.preset(getattr(args, "rod", None) or args.robot_default)
    if getattr(args, "rod", None) is None:
        args.rod = robot.name or str(args.robot)
    if getattr(args, "actuator", None):
        robot = robot.with_actuator(args.actuator)
    return robot


def robot_file_argument(args: argparse.Namespace) -> Optional[str]:
    """The robot's file as a path a worker process can read (sweeps): ``--robot`` itself, the
    preset's shipped file for ``--rod``, None when neither was given (the default preset)."""
    if getattr(args, "robot", None):
        return str(Path(args.robot).resolve())
    rod = getattr(args, "rod_given", None)
    if rod:
        return str(PRESET_FOLDER / PRESETS[rod])
    return None


def record_outputs(args: argparse.Namespace, robot: Robot, paths, *,
                   integrator: Optional[dict] = None, extra: Optional[dict] = None) -> None:
    """Write the provenance sidecar of every result file in ``paths`` (None entries skipped)."""
    paths = [str(path) for path in paths if path]
    argv = list(getattr(args, "argv", None) or [])
    for path in paths:
        write_provenance(path, robot=robot.as_dict(), robot_source=robot.source, argv=argv,
                         outputs=paths, integrator=integrator, extra=extra)


def announce_work(args: argparse.Namespace, kind: str, units: float, what: str, *,
                  elements: Optional[int] = None) -> float:
    """Estimate the wall time of ``units`` of ``kind`` work (phrod.checks.estimated_seconds)
    and, when it exceeds LONG_RUN_SECONDS, say so on stderr before the run starts (``what``:
    the work, e.g. "1e+05 s of rig at 10 kHz"). Returns the estimate, s."""
    seconds = estimated_seconds(kind, units, elements=elements)
    if seconds >= LONG_RUN_SECONDS:
        print(f"phrod {args.command}: {what}: about {describe_seconds(seconds)} of computing "
              "(a rough estimate from measured costs); Ctrl-C stops it", file=sys.stderr)
    return seconds
