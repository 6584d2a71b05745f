"""The properties the fuzz tests check (issue 21, "make it permanent"), shared by the
Hypothesis tests (test_fuzz.py) and by a seeded corpus that runs without Hypothesis
(test_hardening_cli.py):

* every file reader (phrod.records.read_record and load, phrod.Robot.from_toml and load, an
  actuator file through Robot.with_actuator) returns its result or raises ValueError (a
  RobotFileError for robot files) naming the file: never another exception;
* the command line, given any argv, exits 0, 1 or 2 with ``phrod CMD: error: ...`` (or
  argparse's usage error), or reaches the simulation it asked for: never a traceback. The
  compiled simulations are replaced by stubs that stop at their door (Reached), so the
  parsing and every check before a run are exercised and nothing long runs.
"""

from __future__ import annotations

import contextlib
import io as text_io
import random
from pathlib import Path

from phrod import Robot, _core, records, sweep
from phrod.cli import build_parser, main

#: Cells a record CSV may hold: headers, numbers of every kind, separators and junk.
CELLS = ["t_s", "tip_x_um", "position_m", "voltage_V", "time_s", "x", "0", "1e-3", "-1", "0.5",
         "nan", "inf", "-inf", "1e309", "", " ", "#", "# note", "abc", '"', '"1,5"', "\ufeff",
         "0x10", "1_0", "١", "\0", "\t", "1e-320", "-0", "+2"]
#: TOML values for a key of a robot or actuator file.
TOML_VALUES = ["0", "-1", "1", "0.5", "1e309", "nan", "inf", "-inf", "true", '"x"', "[]",
               "[1, 2]", "[0.0, 0.0, 1.0]", "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]", "{}",
               "1979-05-27", "1e-300", "99999999999999999999", "2.5", "[1e309]", '"fiber"',
               "[[1, 2], [3]]", "0.001", "200.0", "-200.0", "[0.1, 0.2, 0.3]", "10000"]
#: Values given to command-line options.
ARG_VALUES = ["0", "1", "-1", "2", "0.5", "1e300", "-1e300", "nan", "-nan", "inf", "-inf", "1e9",
              "abc", "", "fiber", "steel", "out.csv", "fig.png", "x.txt", "sub/dir/f.png",
              "1:10:3", "-1:10:2", "1:10:1", "0:0:0", "--", "-", "ida-pbc", "observer", "tip",
              "step", "zv", "linear", "4", "1e-9", "\ufeff", "é", "1,2"]


class Reached(BaseException):
    """A stubbed simulation was called: the command passed every check before its run."""


def _reached(*args, **kwargs):
    raise Reached


#: The compiled entry points that do a run's work; the fuzz replaces them with _reached.
HEAVY = ["simulate_closed_loop", "run_fiber_rig", "run_rigid_fiber_rig", "run_open_loop_rig",
         "simulate_phs_release", "simulate_cosserat_release", "CosseratDynamics", "ClosedLoop",
         "StaticsSolver", "PhsRod", "reduce_plant", "LiveRig"]  # LiveRig: phrod desk serves


@contextlib.contextmanager
def stubbed_runs(monkeypatch):
    """The heavy work stubbed (HEAVY, and the sweep engine's runner)."""
    for name in HEAVY:
        monkeypatch.setattr(_core, name, _reached)
    monkeypatch.setattr(sweep, "run_sweep", _reached)
    yield


def _expect_value_error(function, *arguments, source: str):
    try:
        return function(*arguments)
    except ValueError as error:
        assert source in str(error), f"{error!r} does not name {source}"
        return None


def check_record_bytes(data: bytes, folder: Path) -> None:
    """read_record and load of a file holding ``data``: a result or a ValueError naming it."""
    path = folder / "record.csv"
    path.write_bytes(data)
    record = _expect_value_error(records.read_record, path, source=str(path))
    if record is not None:
        assert record.time.size >= records.MIN_SAMPLES
    _expect_value_error(records.load, path, source=str(path))


def record_text(rows, bom: bool = False) -> bytes:
    """A CSV file from rows of cells (UTF-8, optionally with a byte-order mark)."""
    text = "\n".join(",".join(row) for row in rows)
    return (b"\xef\xbb\xbf" if bom else b"") + text.encode("utf-8")


def check_robot_text(text: str) -> None:
    """Robot.from_toml: a Robot or a RobotFileError naming the source."""
    _expect_value_error(lambda: Robot.from_toml(text, source="<fuzz>"), source="<fuzz>")


def check_robot_bytes(data: bytes, folder: Path) -> None:
    """Robot.load of a file holding ``data``: a Robot or a RobotFileError naming the file."""
    path = folder / "robot.toml"
    path.write_bytes(data)
    _expect_value_error(Robot.load, path, source=str(path))


def check_actuator_bytes(data: bytes, folder: Path) -> None:
    """Robot.with_actuator of a file holding ``data``: a Robot or a RobotFileError."""
    path = folder / "actuator.toml"
    path.write_bytes(data)
    _expect_value_error(Robot.preset("fiber").with_actuator, path, source=str(path))


FIBRE_LINES = Robot.preset("fiber").to_toml().splitlines()
VALUE_LINES = [k for k, line in enumerate(FIBRE_LINES)
               if "=" in line and not line.lstrip().startswith("#")]
ACTUATOR_TABLES = ("[actuator.hysteresis]", "[actuator.creep]", "[actuator.amplifier]",
                   "[actuator.bouc_wen]", "[actuator.dielectric_relaxation]")
ACTUATOR_KEYS = ("thresholds_v", "weights", "time_constants_s", "gain", "output_min_v",
                 "output_max_v", "bandwidth_hz", "slew_rate_v_per_s", "unknown_key", "a", "beta",
                 "gamma", "exponent", "fraction")


def mutated_fibre(changes) -> str:
    """The fibre's robot file with ``changes`` (pairs of (which value line, new value text);
    a new value None deletes the line)."""
    lines = list(FIBRE_LINES)
    for which, value in changes:
        index = VALUE_LINES[which % len(VALUE_LINES)]
        key = lines[index].split("=", 1)[0]
        lines[index] = "" if value is None else f"{key}= {value}"
    return "\n".join(lines) + "\n"


def actuator_text(entries) -> bytes:
    """An actuator file from (table, key, value) triples."""
    lines = []
    for table, key, value in entries:
        lines += [ACTUATOR_TABLES[table % len(ACTUATOR_TABLES)],
                  f"{ACTUATOR_KEYS[key % len(ACTUATOR_KEYS)]} = {value}"]
    return "\n".join(lines).encode("utf-8")


def leaf_commands():
    """[(the words of a command, {option: (how many values it takes, its choices)})] for
    every command of ``phrod``; a count of -1 stands for "any number"."""
    found = []

    def arity(action) -> int:
        if action.nargs is None:
            return 1
        return action.nargs if isinstance(action.nargs, int) else -1  # 0: a switch

    def walk(parser, words):
        children = [action for action in parser._actions
                    if action.__class__.__name__ == "_SubParsersAction"]
        if not children:
            options = {}
            for action in parser._actions:
                for option in action.option_strings:
                    if option not in ("-h", "--help"):
                        options[option] = (arity(action), list(action.choices or []))
            found.append((tuple(words), options))
            return
        for child in children:
            for name, sub in child.choices.items():
                walk(sub, [*words, name])

    walk(build_parser(), [])
    return found


COMMANDS = leaf_commands()


def check_argv(argv) -> None:
    """``phrod argv`` (with stubbed_runs in force): an exit code of 0, 1 or 2 with one error
    line, argparse's usage error, or Reached; never another exception."""
    stderr = text_io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(text_io.StringIO()):
        try:
            code = main(list(argv))
        except SystemExit as stop:
            assert stop.code in (0, 2), (argv, stop.code)
            if stop.code == 2:
                assert " error: " in stderr.getvalue(), (argv, stderr.getvalue())
            return
        except Reached:
            return
    text = stderr.getvalue()
    assert code in (0, 1, 2), (argv, code)
    assert "Traceback" not in text, (argv, text)
    if code:
        assert f"phrod {argv[0]}: error: " in text, (argv, text)


def option_values(rng: random.Random, count: int, choices) -> list:
    """Values for an option taking ``count`` (-1: any number), mostly of the right number
    and, where it has choices, mostly among them."""
    if rng.random() < 0.15:
        count = rng.randint(0, 3)  # the wrong number now and then
    elif count < 0:
        count = rng.randint(0, 3)
    pool = choices if choices and rng.random() < 0.8 else ARG_VALUES
    return [str(rng.choice(pool)) for _ in range(count)]


def random_argv(rng: random.Random):
    """A command and 0-5 of its options (or junk now and then), with values, drawn by
    ``rng``."""
    words, options = rng.choice(COMMANDS)
    argv = list(words)
    names = sorted(options)
    for _ in range(rng.randint(0, 5)):
        if not names or rng.random() < 0.05:
            argv += [rng.choice(["--nope", "-x", "junk"])]
            continue
        name = rng.choice(names)
        argv += [name, *option_values(rng, *options[name])]
    return argv
