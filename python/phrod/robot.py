"""A robot file: one TOML file that describes a whole robot, read, checked and written back.

A robot is the rod (the fibre), the actuator (the piezo tube and its amplifier), the sensors,
the controller and optionally a scan. The file holds SI values with the unit in every key's
name (``length_m``, ``youngs_modulus_pa``); the schema is the section classes below: each
field's metadata holds its meaning, unit and valid range, and both the validation and the
commented file that :meth:`Robot.to_toml` writes are read from it, so they cannot drift apart.

Every problem with a file raises :class:`RobotFileError` with one line ``FILE: KEY: reason``
(the value and the valid range in the reason); the C++ core's own checks (the ``validate()`` of
RodParams, PiezoParams, SensorModel, AmplifierModel) run last and are re-raised the same way.
This module imports nothing of phrod but the compiled core and the controllers' registry.
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import math
import numbers
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from .checks import check_dense_states, check_integer
from .controllers import CONTROLLERS, MODAL_GAIN, controller_named, embedded_config, make_loop
from .io import atomic_write_text

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

__all__ = [
    "PRESETS",
    "PRESET_FOLDER",
    "SCHEMA_VERSION",
    "ActuatorSection",
    "AmplifierSection",
    "ControllerSection",
    "CreepSection",
    "HysteresisSection",
    "Robot",
    "RobotFileError",
    "RodSection",
    "ScanSection",
    "SensorSection",
    "bending_eigenvalues",
    "static_tip_compliance",
]

#: The value of the top-level ``phrod_robot`` key this module reads and writes.
SCHEMA_VERSION = 1
#: The robot files shipped with phrod (python/phrod/robots/NAME.toml), by preset name.
PRESETS = {"fiber": "fiber.toml", "fibre": "fiber.toml", "steel": "steel.toml"}
PRESET_FOLDER = Path(__file__).resolve().parent / "robots"
#: The actuator preset of ``--actuator nonlinear``: a PT230-class tube's hysteresis, creep and
#: amplifier dynamics (docs/model.md, "Actuator nonlinearities").
ACTUATOR_PRESETS = {"nonlinear": "pt230_nonlinear.toml"}
#: The tables of [actuator] an actuator file (``--actuator FILE``) may hold.
ACTUATOR_FILE_TABLES = ("hysteresis", "creep", "bouc_wen", "dielectric_relaxation", "amplifier",
                        "coupling")
#: The optional [actuator] tables of the tube's map, in the order written.
TUBE_MAP_TABLES = ("hysteresis", "creep", "bouc_wen", "dielectric_relaxation")
#: Comments in a written file wrap at this column.
COMMENT_WIDTH = 96


#: The presets once read (a Robot is immutable).
_PRESET_CACHE: dict = {}


def robot_or_preset(robot: Optional[Robot], preset: str = "fiber") -> Robot:
    """``robot``, or the preset ``preset`` when None (the library's default: the fibre)."""
    return Robot.preset(preset) if robot is None else robot


class RobotFileError(ValueError):
    """A robot file that cannot be used: one line, ``FILE: KEY: reason``."""


# ---------------------------------------------------------------------------------------------
# The schema: valid ranges and the fields' metadata.


@dataclass(frozen=True)
class Interval:
    """The numbers a key admits: finite, between ``lower`` and ``upper`` (None: unbounded);
    :meth:`describe` says it as a message does ("> 0", "in (-1, 0.5]", "" when unbounded)."""

    lower: Optional[float] = None
    upper: Optional[float] = None
    lower_open: bool = False
    upper_open: bool = False

    def admits(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        if self.lower is not None and (value <= self.lower if self.lower_open
                                       else value < self.lower):
            return False
        return self.upper is None or (value < self.upper if self.upper_open
                                      else value <= self.upper)

    def describe(self) -> str:
        lower, upper = _bound(self.lower), _bound(self.upper)
        if self.lower is not None and self.upper is not None:
            return (f"in {'(' if self.lower_open else '['}{lower}, "
                    f"{upper}{')' if self.upper_open else ']'}")
        if self.lower is not None:
            return f"{'>' if self.lower_open else '>='} {lower}"
        if self.upper is not None:
            return f"{'<' if self.upper_open else '<='} {upper}"
        return ""


def _bound(value: Optional[float]) -> str:
    # Whole bounds (counts, seeds) in full, others short: "4294967294", "0.001", "0.5".
    if value is None:
        return ""
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e16 else f"{value:g}"


POSITIVE = Interval(lower=0.0, lower_open=True)
NON_NEGATIVE = Interval(lower=0.0)
FINITE = Interval()

# The kinds of value a key holds; each is written and read in one way.
NUMBER, INTEGER, TEXT, BOOLEAN, VECTOR, DAMPING, LIST = (
    "number", "integer", "string", "boolean", "vector", "damping", "list")

REQUIRED = dataclasses.MISSING


def key(meaning: str, kind: str = NUMBER, *, unit: str = "", default=REQUIRED,
        interval: Interval = FINITE, size: int = 0, default_text: str = "",
        choices: Tuple[str, ...] = ()):
    """A field of a section: ``meaning`` (the comment written above it), its ``kind``, its
    ``unit`` (SI, as in the key's name), its default (REQUIRED: none), the ``interval`` every
    number in it must lie in, the length of a vector (the largest length of a list), and the
    text that describes a default computed from other keys (for keys whose default is None)."""
    metadata = dict(meaning=meaning, kind=kind, unit=unit, interval=interval, size=size,
                    default_text=default_text, choices=choices)
    return field(default=default, metadata=metadata)


ZERO_DAMPING = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class RodSection:
    """[rod]: the Cosserat rod (the fibre), clamped at the tube along +z, solid circular
    section. Geometry and material are required; the rest defaults to the C++ RodParams."""

    length_m: float = key("L: length from the clamp at the tube to the free tip",
                          unit="m", interval=POSITIVE)
    radius_m: float = key("r: radius of the solid circular section (< length_m)",
                          unit="m", interval=POSITIVE)
    youngs_modulus_pa: float = key("E: Young's modulus", unit="Pa", interval=POSITIVE)
    poisson_ratio: float = key("nu: Poisson's ratio (gives G = E / (2 (1 + nu)))",
                               interval=Interval(-1.0, 0.5, lower_open=True))
    density_kg_per_m3: float = key("rho: density", unit="kg/m^3", interval=POSITIVE)
    shear_modulus_pa: Optional[float] = key(
        "G: shear modulus, overrides the one from poisson_ratio", unit="Pa", default=None,
        interval=POSITIVE, default_text="E / (2 (1 + nu))")
    shear_correction: Optional[float] = key(
        "kappa: shear correction factor of the section", default=None,
        interval=Interval(1e-3, 10.0), default_text="Cowper's 6 (1 + nu) / (7 + 6 nu)")
    rest_strain: Tuple[float, float, float] = key(
        "v*: rest shear/extension strain, local frame (the third entry, the rest stretch, > 0)",
        VECTOR, size=3, default=(0.0, 0.0, 1.0))
    rest_curvature_per_m: Tuple[float, float, float] = key(
        "u*: rest curvature (precurvature and twist), local frame", VECTOR, unit="1/m",
        size=3, default=(0.0, 0.0, 0.0))
    damping_shear_extension_n_s_per_m2: Tuple[Tuple[float, ...], ...] = key(
        "Bse: velocity damping per unit length on the linear velocity q (thesis Table 6); "
        "3 diagonal entries or a 3x3 symmetric positive semi-definite matrix", DAMPING,
        unit="N s/m^2", default=ZERO_DAMPING)
    damping_bending_torsion_n_s: Tuple[Tuple[float, ...], ...] = key(
        "Bbt: velocity damping per unit length on the angular velocity w (thesis Table 6); "
        "3 diagonal entries or a 3x3 symmetric positive semi-definite matrix", DAMPING,
        unit="N s", default=ZERO_DAMPING)
    elements: int = key("n: elements of the port-Hamiltonian grid (12 n states)", INTEGER,
                        default=20, interval=Interval(1, 10000))


@dataclass(frozen=True)
class AmplifierSection:
    """[actuator.amplifier]: the voltage amplifier (A400DI): V_out = gain * command, clipped;
    optionally with a first-order bandwidth and a slew-rate limit (the simulated rig's)."""

    gain: float = key("voltage gain", unit="V/V", default=20.0, interval=POSITIVE)
    output_min_v: float = key("lowest output voltage", unit="V", default=-200.0)
    output_max_v: float = key("highest output voltage (> output_min_v)", unit="V", default=200.0)
    bandwidth_hz: Optional[float] = key("first-order (-3 dB) bandwidth", unit="Hz",
                                        default=None, interval=POSITIVE,
                                        default_text="none (no lag)")
    slew_rate_v_per_s: Optional[float] = key("slew-rate limit of the output", unit="V/s",
                                             default=None, interval=POSITIVE,
                                             default_text="none (no limit)")


@dataclass(frozen=True)
class HysteresisSection:
    """[actuator.hysteresis] (optional): the tube's rate-independent hysteresis, a
    Prandtl-Ishlinskii operator (weighted play operators) from the electrode voltage to the
    effective voltage whose force drives the tube (docs/model.md). Absent: none."""

    thresholds_v: Tuple[float, ...] = key(
        "play thresholds r_i: the first 0, strictly increasing, 1 to 16 of them", LIST,
        unit="V", size=16, interval=NON_NEGATIVE)
    weights: Tuple[float, ...] = key(
        "play weights w_i, one per threshold: w_0 > 0 and every partial sum w_0 + ... + w_j "
        "> 0 (the operator is then invertible)", LIST, size=16)


@dataclass(frozen=True)
class CreepSection:
    """[actuator.creep] (optional): the tube's creep in series with the hysteresis, a linear
    operator 1 + sum_k c_k / (1 + s tau_k), and the effective voltage's gain g (docs/model.md).
    Absent: none."""

    weights: Tuple[float, ...] = key("c_k: the relaxation terms' weights, 1 to 8 of them "
                                     "(1 + sum c_k > 0)", LIST, size=8)
    time_constants_s: Tuple[float, ...] = key("tau_k: their time constants, one per weight",
                                              LIST, unit="s", size=8, interval=POSITIVE)
    gain: float = key("g: the effective voltage's gain (the logarithmic-law fit's: the stroke "
                      "equals the linear tube's at the law's reference time)", default=1.0,
                      interval=POSITIVE)


@dataclass(frozen=True)
class BoucWenSection:
    """[actuator.bouc_wen] (optional): a Bouc-Wen hysteresis element beside the PI operator,
    dh/dt = a dV/dt - beta |dV/dt| |h|^(n-1) h - gamma dV/dt |h|^n, V_eff = PI[V] - h (a
    rate-independent hysteresis: its path, not its speed, matters; docs/model.md). The simulated
    rig's tube only: the compensation and the continuous loop refuse it. Absent: none."""

    a: float = key("A: dh/dV at h = 0 (0: off)", interval=Interval(0.0, 10.0))
    beta: float = key("beta (> 0 when a > 0, >= |gamma|)", unit="1/V^n", interval=NON_NEGATIVE)
    gamma: float = key("gamma, in (-beta, beta]", unit="1/V^n", default=0.0)
    exponent: float = key("n: the exponent", default=1.0, interval=Interval(1.0, 8.0))


@dataclass(frozen=True)
class DielectricRelaxationSection:
    """[actuator.dielectric_relaxation] (optional): the tube's rate-dependent part, a
    Debye-type relaxation: a fraction of the response builds up with a time constant,
    V_eff -= fraction (V - z), dz/dt = (V - z) / tau (docs/model.md). The simulated rig's tube
    only: the compensation and the continuous loop refuse it. Absent: none."""

    fraction: float = key("c: the part of the response that relaxes, in [0, 1) (0: off)",
                          interval=Interval(0.0, 1.0, upper_open=True))
    time_constant_s: float = key("tau: its time constant", unit="s", interval=POSITIVE)


@dataclass(frozen=True)
class CouplingSection:
    """[actuator.coupling] (optional): the tube's x-y coupling, d = R(theta) C diag(g) v from the
    two electrode inputs v to the displacement d in the sensors' axes (unequal gains per axis,
    cross-coupling of the electrodes, a rotation of the sensors against the bending
    directions; docs/model.md). Used by the two-axis rig (``--axes xy``). Absent: none."""

    axis_gains: Tuple[float, float] = key("g_x, g_y: each electrode pair's gain", VECTOR,
                                          size=2, default=(1.0, 1.0), interval=POSITIVE)
    matrix: Tuple[float, float, float, float] = key(
        "C row-major [C_xx, C_xy, C_yx, C_yy]: the coupling of the electrodes to the bending "
        "directions (invertible; identity: none)", VECTOR, size=4,
        default=(1.0, 0.0, 0.0, 1.0))
    sensor_rotation_rad: float = key("theta: the sensors' axes rotated against the bending "
                                     "directions", unit="rad", default=0.0,
                                     interval=Interval(-math.pi, math.pi))


@dataclass(frozen=True)
class ActuatorSection:
    """[actuator]: the piezo tube (PT230.94), one lateral axis as a mass-spring-damper (thesis
    eq. 36-41); defaults: Table 7 in SI (the force factor 0.7557 V/µN is 7.557e5 V/N)."""

    mass_kg: float = key("M: moving mass of the tube", unit="kg", default=1.0e-3,
                         interval=POSITIVE)
    stiffness_n_per_m: float = key("K: stiffness", unit="N/m", default=27.5713,
                                   interval=POSITIVE)
    damping_n_s_per_m: float = key("b: viscous damping", unit="N s/m", default=0.2821,
                                   interval=NON_NEGATIVE)
    force_factor_v_per_n: float = key("voltage per newton of actuator force", unit="V/N",
                                      default=755700.0, interval=POSITIVE)
    voltage_limit_v: float = key("+- limit of the tube's voltage (the controller clips to it)",
                                 unit="V", default=200.0, interval=POSITIVE)
    amplifier: AmplifierSection = field(default_factory=AmplifierSection)
    hysteresis: Optional[HysteresisSection] = None
    creep: Optional[CreepSection] = None
    bouc_wen: Optional[BoucWenSection] = None
    dielectric_relaxation: Optional[DielectricRelaxationSection] = None
    coupling: Optional[CouplingSection] = None

    @property
    def is_nonlinear(self) -> bool:
        """True when the tube has hysteresis, creep, a Bouc-Wen element or a relaxation (the
        simulated rig models them)."""
        return (self.hysteresis is not None or self.creep is not None
                or self.has_rate_dependent_part)

    @property
    def has_rate_dependent_part(self) -> bool:
        """True with [actuator.bouc_wen] or [actuator.dielectric_relaxation]: parts the
        simulated rig models and neither the compensation nor the continuous loop does."""
        return self.bouc_wen is not None or self.dielectric_relaxation is not None

    @property
    def is_coupled(self) -> bool:
        """True when the tube has an [actuator.coupling] table (the two-axis rig models it)."""
        return self.coupling is not None


@dataclass(frozen=True)
class SensorSection:
    """[sensors]: the laser displacement sensors of the tip and of the tube (Keyence LC-2420
    class), sampled at the control rate; defaults: the C++ SensorModel and the rig's rate."""

    sample_rate_hz: float = key("conversions per second (the control rate)", unit="Hz",
                                default=10000.0, interval=POSITIVE)
    noise_std_m: float = key("standard deviation of the white noise", unit="m", default=2e-08,
                             interval=NON_NEGATIVE)
    quantum_m: float = key("resolution (0: none)", unit="m", default=1e-08,
                           interval=NON_NEGATIVE)
    latency_periods: int = key("delay in whole sample periods", INTEGER, default=1,
                               interval=Interval(0, 15))
    range_min_m: float = key("lowest valid reading", unit="m", default=-0.0002)
    range_max_m: float = key("highest valid reading (> range_min_m)", unit="m", default=0.0002)
    seed: int = key("noise seed of the tip sensor (the tube's sensor uses seed + 1)", INTEGER,
                    default=1, interval=Interval(0, 2**32 - 2))


@dataclass(frozen=True)
class ControllerSection:
    """[controller]: the control law (a name of phrod.controllers.CONTROLLERS) and its gains,
    per lateral axis; gains left out are the law's defaults."""

    law: str = key("the control law", TEXT, default="ida-pbc",
                   choices=tuple(sorted(CONTROLLERS)))
    kt_n_per_m: Optional[float] = key("Kt: tip stiffness gain of eq. (61)", unit="N/m",
                                      default=None, interval=POSITIVE,
                                      default_text="the law's (phrod.controllers)")
    bt_n_s_per_m: Optional[float] = key("bt: damping gain of eq. (61)", unit="N s/m",
                                        default=None, interval=NON_NEGATIVE,
                                        default_text="the law's (phrod.controllers)")
    modal_gain_per_s: float = key("g: the observer law's modal damping gain", unit="1/s",
                                  default=MODAL_GAIN, interval=NON_NEGATIVE)
    compensate_actuator: bool = key(
        "invert the tube's hysteresis and creep ([actuator.hysteresis], [actuator.creep]) in "
        "the embedded controller (the rig's)", BOOLEAN, default=False)
    decouple_axes: bool = key(
        "invert the tube's x-y coupling ([actuator.coupling]) in the two-axis embedded "
        "controller (the two-axis rig's)", BOOLEAN, default=False)

    def __post_init__(self):
        # The law's own gains fill in the ones left out (the law is checked before this).
        law = CONTROLLERS.get(self.law)
        if law is not None:
            if self.kt_n_per_m is None:
                object.__setattr__(self, "kt_n_per_m", float(law.gains[0]))
            if self.bt_n_s_per_m is None:
                object.__setattr__(self, "bt_n_s_per_m", float(law.gains[1]))


@dataclass(frozen=True)
class ScanSection:
    """[scan] (optional): the Archimedean spiral of thesis §6.2 from the origin to
    final_point_m; defaults: the thesis's (to [0, 10] µm, 100 points, 3 turns, 30 s)."""

    final_point_m: Tuple[float, float] = key("the spiral's last point (x, y), not the origin",
                                             VECTOR, unit="m", size=2, default=(0.0, 1e-05))
    points: int = key("points of the spiral", INTEGER, default=100,
                      interval=Interval(2, 100000000))
    turns: float = key("turns of the spiral", default=3.0, interval=POSITIVE)
    duration_s: float = key("time to run through the spiral", unit="s", default=30.0,
                            interval=POSITIVE)
    ease: float = key("fraction of the duration over which the speed ramps up and down "
                      "(0: the thesis's abrupt timing)", default=0.0,
                      interval=Interval(0.0, 0.5, upper_open=True))
    feedforward: bool = key("shape the reference by inverting the linearised loop", BOOLEAN,
                            default=False)


TOP_LEVEL_KEYS = ("phrod_robot", "name", "description", "rod", "actuator", "sensors",
                  "controller", "scan")


# ---------------------------------------------------------------------------------------------
# Reading: one value, one section, one file.


def _read_text(path: Path, source: str) -> str:
    """The text of a TOML file (a UTF-8 byte-order mark dropped); RobotFileError naming the
    file when it cannot be read or is not UTF-8 text."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise _fail(source, "", f"cannot be read: {error.strerror or error}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise _fail(source, "", f"cannot be read: not UTF-8 text (byte 0x{data[error.start]:02x} "
                                f"at offset {error.start}): a robot file is TOML text") from None


def _fail(source: str, where: str, reason: str) -> RobotFileError:
    return RobotFileError(f"{source}: {where}: {reason}" if where else f"{source}: {reason}")


def _kind_name(value) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a float"
    return f"a {type(value).__name__}"  # TOML's dates and times


def _expected(what: str, interval: Interval, unit: str = "") -> str:
    """'a finite number > 0 m', 'an integer in [0, 15]', 'a finite number'."""
    return " ".join(part for part in (what, interval.describe(), unit) if part)


def _number(value, where: str, source: str, interval: Interval, unit: str) -> float:
    # TOML's booleans would pass as numbers in Python: a boolean is refused, an integer taken.
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(source, where, f"{value!r} is {_kind_name(value)}, not a number "
                                   f"(expected {_expected('a finite number', interval, unit)})")
    number = float(value)
    if not interval.admits(number):
        raise _fail(source, where, f"{number!r}{' ' + unit if unit else ''} is invalid: it "
                                   f"must be {_expected('a finite number', interval)}")
    return number


def _integer(value, where: str, source: str, interval: Interval) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(source, where, f"{value!r} is {_kind_name(value)}, not an integer "
                                   f"(expected {_expected('an integer', interval)})")
    if not interval.admits(value):
        raise _fail(source, where, f"{value!r} is invalid: it must be "
                                   f"{_expected('an integer', interval)}")
    return int(value)


def _vector(value, where: str, source: str, size: int, interval: Interval, unit: str):
    if not isinstance(value, list) or len(value) != size:
        raise _fail(source, where, f"{value!r} is invalid: it must be an array of {size} "
                                   f"numbers{' in ' + unit if unit else ''}")
    return tuple(_number(entry, f"{where}[{index}]", source, interval, unit)
                 for index, entry in enumerate(value))


def _list(value, where: str, source: str, size: int, interval: Interval, unit: str):
    if not isinstance(value, list) or not 1 <= len(value) <= size:
        raise _fail(source, where, f"{value!r} is invalid: it must be an array of 1 to {size} "
                                   f"numbers{' in ' + unit if unit else ''}")
    return tuple(_number(entry, f"{where}[{index}]", source, interval, unit)
                 for index, entry in enumerate(value))


def _damping(value, where: str, source: str, unit: str):
    """3 diagonal entries or 3 rows of 3: the 3x3 matrix as a tuple of rows."""
    if isinstance(value, list) and len(value) == 3 and all(isinstance(r, list) for r in value):
        return tuple(_vector(row, f"{where}[{index}]", source, 3, FINITE, unit)
                     for index, row in enumerate(value))
    if isinstance(value, list) and len(value) == 3:
        diagonal = _vector(value, where, source, 3, NON_NEGATIVE, unit)
        return tuple(tuple(diagonal[i] if i == j else 0.0 for j in range(3)) for i in range(3))
    raise _fail(source, where, f"{value!r} is invalid: it must be 3 diagonal entries or a 3x3 "
                               f"matrix (3 arrays of 3 numbers) in {unit}")


def _value(raw, spec: dict, where: str, source: str):
    kind, interval, unit = spec["kind"], spec["interval"], spec["unit"]
    if kind == NUMBER:
        return _number(raw, where, source, interval, unit)
    if kind == INTEGER:
        return _integer(raw, where, source, interval)
    if kind == VECTOR:
        return _vector(raw, where, source, spec["size"], interval, unit)
    if kind == LIST:
        return _list(raw, where, source, spec["size"], interval, unit)
    if kind == DAMPING:
        return _damping(raw, where, source, unit)
    if kind == BOOLEAN:
        if not isinstance(raw, bool):
            raise _fail(source, where, f"{raw!r} is {_kind_name(raw)}, not a boolean "
                                       "(expected true or false)")
        return raw
    if not isinstance(raw, str):
        raise _fail(source, where, f"{raw!r} is {_kind_name(raw)}, not a string")
    if spec["choices"] and raw not in spec["choices"]:
        raise _fail(source, where, f"{raw!r} is invalid: use one of {list(spec['choices'])}"
                                   f"{_suggestion(raw, spec['choices'])}")
    return raw


def _suggestion(name: str, valid) -> str:
    close = difflib.get_close_matches(name, list(valid), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _refuse_unknown(table: dict, valid, prefix: str, source: str) -> None:
    for name in table:
        dotted = f"{prefix}.{name}" if prefix else name
        if name not in valid:
            raise _fail(source, dotted, "unknown key" + (_suggestion(name, valid) or
                                                         f"; valid keys: {', '.join(valid)}"))


def _table(data: dict, name: str, source: str, prefix: str = "") -> dict:
    dotted = f"{prefix}.{name}" if prefix else name
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise _fail(source, dotted, f"{table!r} is {_kind_name(table)}: it must be a table "
                                    f"([{dotted}])")
    return table


def _section(cls, table: dict, prefix: str, source: str, subtables=()):
    """The section ``cls`` read from its ``table`` (keys checked, defaults filled in)."""
    fields = [f for f in dataclasses.fields(cls) if f.name not in subtables]
    _refuse_unknown(table, [f.name for f in fields] + list(subtables), prefix, source)
    values = {}
    for spec_field in fields:
        where = f"{prefix}.{spec_field.name}"
        if spec_field.name in table:
            values[spec_field.name] = _value(table[spec_field.name], spec_field.metadata,
                                             where, source)
        elif spec_field.default is REQUIRED:
            raise _fail(source, where, f"missing: this key is required ({_comment(spec_field)})")
    return values


#: The C++ core's field names (in its validate() messages) to the file's keys.
CORE_FIELD_KEYS = {
    "RodParams.length": "rod.length_m", "RodParams.radius": "rod.radius_m",
    "RodParams.youngs_modulus": "rod.youngs_modulus_pa",
    "RodParams.poisson_ratio": "rod.poisson_ratio",
    "RodParams.shear_modulus": "rod.shear_modulus_pa", "RodParams.density": "rod.density_kg_per_m3",
    "RodParams.shear_correction": "rod.shear_correction", "RodParams.v_star": "rod.rest_strain",
    "RodParams.u_star": "rod.rest_curvature_per_m",
    "RodParams.Bse": "rod.damping_shear_extension_n_s_per_m2",
    "RodParams.Bbt": "rod.damping_bending_torsion_n_s",
    "PiezoParams.mass": "actuator.mass_kg", "PiezoParams.stiffness": "actuator.stiffness_n_per_m",
    "PiezoParams.damping": "actuator.damping_n_s_per_m",
    "PiezoParams.force_factor": "actuator.force_factor_v_per_n",
    "SensorModel.noise_std": "sensors.noise_std_m", "SensorModel.quantum": "sensors.quantum_m",
    "SensorModel.latency_periods": "sensors.latency_periods",
    "SensorModel.range_min": "sensors.range_min_m", "SensorModel.range_max": "sensors.range_max_m",
    "AmplifierModel.gain": "actuator.amplifier.gain",
    "AmplifierModel.output_min": "actuator.amplifier.output_min_v",
    "AmplifierModel.output_max": "actuator.amplifier.output_max_v",
    "AmplifierModel.bandwidth": "actuator.amplifier.bandwidth_hz",
    "AmplifierModel.slew_rate": "actuator.amplifier.slew_rate_v_per_s",
    "PrandtlIshlinskiiParams.thresholds": "actuator.hysteresis.thresholds_v",
    "PrandtlIshlinskiiParams.weights": "actuator.hysteresis.weights",
    "PrandtlIshlinskiiParams:": "actuator.hysteresis",
    "CreepParams.weights": "actuator.creep.weights",
    "CreepParams.weights:": "actuator.creep.weights",
    "CreepParams.time_constants": "actuator.creep.time_constants_s",
    "CreepParams:": "actuator.creep",
    "TubeNonlinearityParams.gain": "actuator.creep.gain",
    "BoucWenParams.a": "actuator.bouc_wen.a",
    "BoucWenParams.beta": "actuator.bouc_wen.beta",
    "BoucWenParams.gamma": "actuator.bouc_wen.gamma",
    "BoucWenParams.exponent": "actuator.bouc_wen.exponent",
    "DielectricRelaxationParams.fraction": "actuator.dielectric_relaxation.fraction",
    "DielectricRelaxationParams.time_constant": "actuator.dielectric_relaxation.time_constant_s",
    "AxisCoupling.axis_gains": "actuator.coupling.axis_gains",
    "AxisCoupling.coupling": "actuator.coupling.matrix",
    "AxisCoupling.sensor_rotation": "actuator.coupling.sensor_rotation_rad",
}


def _check_relations(robot: Robot, source: str) -> None:
    """The checks that involve two keys, then the C++ core's own."""
    rod, actuator, sensors = robot.rod, robot.actuator, robot.sensors
    if not rod.radius_m < rod.length_m:
        raise _fail(source, "rod.radius_m", f"{rod.radius_m!r} m is invalid: it must be smaller "
                                            f"than rod.length_m = {rod.length_m!r} m")
    if not rod.rest_strain[2] > 0:
        raise _fail(source, "rod.rest_strain", f"{list(rod.rest_strain)!r} is invalid: the "
                                               "third entry (the rest stretch) must be > 0")
    amplifier = actuator.amplifier
    if not amplifier.output_max_v > amplifier.output_min_v:
        raise _fail(source, "actuator.amplifier.output_max_v",
                    f"{amplifier.output_max_v!r} V is invalid: it must be > output_min_v = "
                    f"{amplifier.output_min_v!r} V")
    if not sensors.range_max_m > sensors.range_min_m:
        raise _fail(source, "sensors.range_max_m", f"{sensors.range_max_m!r} m is invalid: it "
                                                   f"must be > range_min_m = "
                                                   f"{sensors.range_min_m!r} m")
    for name, section, counts in (("hysteresis", actuator.hysteresis, ("thresholds_v", "weights")),
                                  ("creep", actuator.creep, ("weights", "time_constants_s"))):
        if section is not None and len(getattr(section, counts[0])) != len(
                getattr(section, counts[1])):
            raise _fail(source, f"actuator.{name}.{counts[1]}",
                        f"has {len(getattr(section, counts[1]))} entries and {counts[0]} "
                        f"{len(getattr(section, counts[0]))}: give one per entry")
    if robot.controller.compensate_actuator and not actuator.is_nonlinear:
        raise _fail(source, "controller.compensate_actuator",
                    "true is invalid without [actuator.hysteresis] or [actuator.creep]: there "
                    "is nothing to compensate")
    if robot.controller.decouple_axes and not actuator.is_coupled:
        raise _fail(source, "controller.decouple_axes",
                    "true is invalid without [actuator.coupling]: there is nothing to decouple")
    if robot.scan is not None and not any(robot.scan.final_point_m):
        raise _fail(source, "scan.final_point_m", "[0.0, 0.0] is invalid: the spiral must end "
                                                  "away from the origin")
    for section, build in (("rod", robot.rod_params), ("actuator", robot.piezo_params),
                           ("sensors", robot.sensor_model),
                           ("actuator.amplifier", robot.amplifier_model),
                           ("actuator", robot.tube_nonlinearity),
                           ("actuator.coupling", robot.axis_coupling)):
        try:
            build()
        except ValueError as error:
            # The core names its own field ("RodParams.Bbt is invalid: ..."): the file's key
            # is put in front of it.
            message = str(error)
            core_name = message.split(" ", 1)[0].split("[", 1)[0]
            raise _fail(source, CORE_FIELD_KEYS.get(core_name, section), message) from None


# ---------------------------------------------------------------------------------------------
# Writing: TOML values and the commented file.


def _toml_string(text: str) -> str:
    escapes = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r"}
    return '"' + "".join(escapes.get(c, c) if c in escapes or (c >= " " and c != "\x7f")
                         else f"\\u{ord(c):04x}" for c in text) + '"'


def _toml_value(value, kind: str) -> str:
    if kind == DAMPING:
        matrix = np.asarray(value)
        if np.array_equal(matrix, np.diag(np.diag(matrix))):
            return _toml_value(tuple(float(x) for x in np.diag(matrix)), VECTOR)
        return "[" + ", ".join(_toml_value(row, VECTOR) for row in value) + "]"
    if kind in (VECTOR, LIST):
        return "[" + ", ".join(repr(float(x)) for x in value) + "]"
    if kind == BOOLEAN:
        return "true" if value else "false"
    if kind == INTEGER:
        return str(int(value))
    if kind == TEXT:
        return _toml_string(value)
    return repr(float(value))  # repr round-trips a double exactly


def _comment(spec_field) -> str:
    meta = spec_field.metadata
    text = meta["meaning"]
    text += f", {meta['unit']}" if meta["unit"] else ""
    if meta["choices"]:
        text += f"; one of {', '.join(meta['choices'])}"
    if spec_field.default is REQUIRED:
        return text + "; required"
    if meta["default_text"]:
        return text + f"; default: {meta['default_text']}"
    default = spec_field.default
    if dataclasses.is_dataclass(default) or default is None:
        return text
    return text + f"; default {_toml_value(default, meta['kind'])}"


def _comment_lines(text: str) -> list:
    return ["# " + line for line in textwrap.wrap(text, width=COMMENT_WIDTH)]


def _section_lines(header: str, section, commented: bool = False) -> list:
    """``[header]`` and, per field, its comment and ``key = value`` (a field whose value is
    None, or all of an absent section, commented out)."""
    lines = ["", *_comment_lines(inspect.cleandoc(type(section).__doc__)),
             ("# " if commented else "") + f"[{header}]"]
    for spec_field in dataclasses.fields(section):
        value = getattr(section, spec_field.name)
        if dataclasses.is_dataclass(value) or "meaning" not in spec_field.metadata:
            continue  # a sub-table, written as its own section
        lines += _comment_lines(_comment(spec_field))
        if value is None:
            lines.append(f"# {spec_field.name} =")
        else:
            lines.append(("# " if commented else "") + f"{spec_field.name} = "
                         f"{_toml_value(value, spec_field.metadata['kind'])}")
    return lines


def _absent_section_lines(header: str, cls) -> list:
    """An optional section left out: its comment, header and keys, all commented out."""
    lines = ["", *_comment_lines(inspect.cleandoc(cls.__doc__)), f"# [{header}]"]
    for spec_field in dataclasses.fields(cls):
        lines += _comment_lines(_comment(spec_field))
        lines.append(f"# {spec_field.name} =")
    return lines


# ---------------------------------------------------------------------------------------------
# The robot.


PathLike = Union[str, Path]


@dataclass(frozen=True)
class Robot:
    """A robot: its rod, actuator, sensors, controller and (optional) scan, all SI.

    Load one with :meth:`load` (a file or a preset name) or :meth:`preset`, write it with
    :meth:`save`; the C++ parameter objects come from :meth:`rod_params`,
    :meth:`piezo_params`, :meth:`sensor_model` and :meth:`amplifier_model`.
    """

    rod: RodSection
    actuator: ActuatorSection = field(default_factory=ActuatorSection)
    sensors: SensorSection = field(default_factory=SensorSection)
    controller: ControllerSection = field(default_factory=ControllerSection)
    scan: Optional[ScanSection] = None
    name: str = ""
    description: str = ""
    #: Where the robot was read from (a path or "preset NAME"); not part of its identity.
    source: str = field(default="", compare=False)

    # -- reading ------------------------------------------------------------------------------

    @classmethod
    def load(cls, path_or_preset: PathLike) -> Robot:
        """The robot in a file, or a preset by name ("fiber", "steel": a preset name always
        means the preset; write ./fiber for a file of that name). Raises RobotFileError."""
        if isinstance(path_or_preset, str) and path_or_preset in PRESETS:
            return cls.preset(path_or_preset)
        path = Path(path_or_preset)
        return cls.from_toml(_read_text(path, str(path)), source=str(path))

    @classmethod
    def preset(cls, name: str) -> Robot:
        """A robot shipped with phrod: "fiber" (thesis Tables 5-7) or "steel" (Tables 3/4)."""
        if name in _PRESET_CACHE:
            return _PRESET_CACHE[name]
        if name not in PRESETS:
            raise RobotFileError(f"robot preset {name!r} is unknown: use one of "
                                 f"{sorted(set(PRESETS) - {'fibre'})}{_suggestion(name, PRESETS)}")
        robot = cls.load(PRESET_FOLDER / PRESETS[name])
        robot = dataclasses.replace(robot, source=f"preset {name}")
        _PRESET_CACHE[name] = robot
        return robot

    @classmethod
    def from_toml(cls, text: str, *, source: str = "<string>") -> Robot:
        """The robot described by TOML ``text``; ``source`` names it in error messages."""
        if not isinstance(text, str):
            raise _fail(source, "", f"{text!r} is {_kind_name(text)}, not TOML text")
        try:
            data = tomllib.loads(text.lstrip("\ufeff"))
        except RecursionError:
            raise _fail(source, "", "invalid TOML: its arrays or tables nest too deep") from None
        except tomllib.TOMLDecodeError as error:
            message = str(error)
            line = getattr(error, "lineno", None)
            if line is None and "line " in message:
                line = message.rsplit("line ", 1)[1].split(",")[0].rstrip(")")
            raise _fail(source, f"line {line}" if line else "", f"invalid TOML: {message}"
                        ) from None
        return cls.from_dict(data, source=source)

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "<dict>") -> Robot:
        """The robot described by ``data`` (a parsed file: nested dicts of plain values)."""
        _refuse_unknown(data, TOP_LEVEL_KEYS, "", source)
        version = data.get("phrod_robot", SCHEMA_VERSION)
        if isinstance(version, bool) or version != SCHEMA_VERSION:
            raise _fail(source, "phrod_robot", f"{version!r} is invalid: this phrod reads robot "
                                               f"files of version {SCHEMA_VERSION}")
        texts = {}
        for name in ("name", "description"):
            value = data.get(name, "")
            if not isinstance(value, str):
                raise _fail(source, name, f"{value!r} is {_kind_name(value)}, not a string")
            texts[name] = value
        if "rod" not in data:
            raise _fail(source, "rod", "missing: the [rod] table is required")
        actuator_table = _table(data, "actuator", source)
        amplifier = AmplifierSection(**_section(
            AmplifierSection, _table(actuator_table, "amplifier", source, "actuator"),
            "actuator.amplifier", source))
        optional = {}
        for name, section_class in (("hysteresis", HysteresisSection),
                                    ("creep", CreepSection), ("bouc_wen", BoucWenSection),
                                    ("dielectric_relaxation", DielectricRelaxationSection),
                                    ("coupling", CouplingSection)):
            if name in actuator_table:
                optional[name] = section_class(**_section(
                    section_class, _table(actuator_table, name, source, "actuator"),
                    f"actuator.{name}", source))
        actuator = ActuatorSection(amplifier=amplifier, **optional, **_section(
            ActuatorSection, actuator_table, "actuator", source,
            subtables=("amplifier", *TUBE_MAP_TABLES, "coupling")))
        robot = cls(
            rod=RodSection(**_section(RodSection, _table(data, "rod", source), "rod", source)),
            actuator=actuator,
            sensors=SensorSection(**_section(SensorSection, _table(data, "sensors", source),
                                             "sensors", source)),
            controller=ControllerSection(**_section(
                ControllerSection, _table(data, "controller", source), "controller", source)),
            scan=(ScanSection(**_section(ScanSection, _table(data, "scan", source), "scan",
                                         source)) if "scan" in data else None),
            source=source, **texts)
        _check_relations(robot, source)
        return robot

    def updated(self, changes: dict) -> Robot:
        """A copy with ``changes`` (nested like the file, e.g. {"rod": {"length_m": 0.03}})
        applied and checked as a file would be (for fitted parameters)."""
        merged = self.as_dict()
        for name, value in changes.items():
            if isinstance(value, dict) and isinstance(merged.get(name), dict):
                for inner, inner_value in value.items():
                    if isinstance(inner_value, dict) and isinstance(merged[name].get(inner),
                                                                    dict):
                        merged[name][inner].update(inner_value)
                    else:
                        merged[name][inner] = inner_value
            else:
                merged[name] = value
        return Robot.from_dict(merged, source=self.source or "<updated>")

    # -- writing ------------------------------------------------------------------------------

    def as_dict(self) -> dict:
        """The robot as the nested dict a file parses to (None keys left out; JSON-ready)."""

        def plain(section) -> dict:
            out = {}
            for spec_field in dataclasses.fields(section):
                value = getattr(section, spec_field.name)
                if value is None:
                    continue
                if dataclasses.is_dataclass(value):
                    out[spec_field.name] = plain(value)
                elif isinstance(value, tuple):
                    out[spec_field.name] = [list(row) if isinstance(row, tuple) else row
                                            for row in value]
                else:
                    out[spec_field.name] = value
            return out

        data = {"phrod_robot": SCHEMA_VERSION, "name": self.name,
                "description": self.description, "rod": plain(self.rod),
                "actuator": plain(self.actuator), "sensors": plain(self.sensors),
                "controller": plain(self.controller)}
        if self.scan is not None:
            data["scan"] = plain(self.scan)
        return data

    def to_toml(self) -> str:
        """The robot as a complete robot file: every key written, each with its meaning, unit
        and default in a comment (an absent [scan] and the keys left to their computed default
        are written commented out)."""
        lines = _comment_lines(
            "A phrod robot file: the rod, the actuator, the sensors, the controller and "
            "optionally a scan. SI units throughout; each key's name ends in its unit. Read it "
            "with phrod.Robot.load(path) or --robot PATH. Keys left out take the defaults "
            "stated in the comments. The tube's hysteresis and creep are the optional tables "
            "[actuator.hysteresis] and [actuator.creep].")
        lines += ["", "# The schema's version.", f"phrod_robot = {SCHEMA_VERSION}",
                  "# A short name for reports.", f"name = {_toml_string(self.name)}",
                  "# Free text.", f"description = {_toml_string(self.description)}"]
        lines += _section_lines("rod", self.rod)
        lines += _section_lines("actuator", self.actuator)
        lines += _section_lines("actuator.amplifier", self.actuator.amplifier)
        for name, section_class in (("hysteresis", HysteresisSection),
                                    ("creep", CreepSection), ("bouc_wen", BoucWenSection),
                                    ("dielectric_relaxation", DielectricRelaxationSection),
                                    ("coupling", CouplingSection)):
            section = getattr(self.actuator, name)
            if section is not None:
                lines += _section_lines(f"actuator.{name}", section)
            else:
                lines += _absent_section_lines(f"actuator.{name}", section_class)
        lines += _section_lines("sensors", self.sensors)
        lines += _section_lines("controller", self.controller)
        lines += _section_lines("scan", self.scan or ScanSection(), commented=self.scan is None)
        return "\n".join(lines) + "\n"

    def save(self, path: PathLike) -> Path:
        """Write :meth:`to_toml` to ``path`` atomically (complete or not at all)."""
        return atomic_write_text(path, self.to_toml())

    # -- the C++ core's objects ---------------------------------------------------------------

    def rod_params(self) -> _core.RodParams:
        rod = self.rod
        return _core.RodParams(
            length=rod.length_m, radius=rod.radius_m, youngs_modulus=rod.youngs_modulus_pa,
            poisson_ratio=rod.poisson_ratio, shear_modulus=rod.shear_modulus_pa,
            density=rod.density_kg_per_m3, shear_correction=rod.shear_correction,
            v_star=np.array(rod.rest_strain), u_star=np.array(rod.rest_curvature_per_m),
            Bse=np.array(rod.damping_shear_extension_n_s_per_m2),
            Bbt=np.array(rod.damping_bending_torsion_n_s))

    def piezo_params(self) -> _core.PiezoParams:
        tube = self.actuator
        return _core.PiezoParams(mass=tube.mass_kg, stiffness=tube.stiffness_n_per_m,
                                 damping=tube.damping_n_s_per_m,
                                 force_factor=tube.force_factor_v_per_n)

    def controller_gains(self) -> Tuple[float, float]:
        """(Kt N/m, bt N s/m), the same on both axes."""
        return (self.controller.kt_n_per_m, self.controller.bt_n_s_per_m)

    def sensor_model(self, which: str = "tip") -> _core.SensorModel:
        """The laser sensor of the ``"tip"`` or of the ``"actuator"`` (its noise seed + 1, as
        the rig does, so that the two noises are independent)."""
        if which not in ("tip", "actuator"):
            raise ValueError(f"which = {which!r} is invalid: use 'tip' or 'actuator'")
        sensors = self.sensors
        return _core.SensorModel(noise_std=sensors.noise_std_m, quantum=sensors.quantum_m,
                                 latency_periods=sensors.latency_periods,
                                 range_min=sensors.range_min_m, range_max=sensors.range_max_m,
                                 seed=sensors.seed + (which == "actuator"))

    def amplifier_model(self) -> _core.AmplifierModel:
        amplifier = self.actuator.amplifier
        infinite = float("inf")
        return _core.AmplifierModel(
            gain=amplifier.gain, output_min=amplifier.output_min_v,
            output_max=amplifier.output_max_v,
            bandwidth=infinite if amplifier.bandwidth_hz is None else amplifier.bandwidth_hz,
            slew_rate=(infinite if amplifier.slew_rate_v_per_s is None
                       else amplifier.slew_rate_v_per_s))

    def tube_nonlinearity(self) -> _core.TubeNonlinearityParams:
        """The tube's voltage -> effective-voltage map (hysteresis, creep, gain, and the
        optional Bouc-Wen element and dielectric relaxation); the identity (the thesis's linear
        tube) when the robot has none of those tables."""
        hysteresis, creep = self.actuator.hysteresis, self.actuator.creep
        bouc_wen, relaxation = self.actuator.bouc_wen, self.actuator.dielectric_relaxation
        return _core.TubeNonlinearityParams(
            hysteresis=(_core.PrandtlIshlinskiiParams() if hysteresis is None else
                        _core.PrandtlIshlinskiiParams(list(hysteresis.thresholds_v),
                                                      list(hysteresis.weights))),
            creep=(_core.CreepParams() if creep is None else
                   _core.CreepParams(list(creep.weights), list(creep.time_constants_s))),
            gain=1.0 if creep is None else creep.gain,
            bouc_wen=(_core.BoucWenParams() if bouc_wen is None else _core.BoucWenParams(
                a=bouc_wen.a, beta=bouc_wen.beta, gamma=bouc_wen.gamma,
                exponent=bouc_wen.exponent)),
            relaxation=(_core.DielectricRelaxationParams() if relaxation is None else
                        _core.DielectricRelaxationParams(
                            fraction=relaxation.fraction,
                            time_constant=relaxation.time_constant_s)))

    def compensation_map(self) -> _core.TubeNonlinearityParams:
        """The part of the tube's map a compensation inverts: tube_nonlinearity() without the
        Bouc-Wen element and the dielectric relaxation (no exact inverse of them is modelled:
        a compensation of their tube inverts its PI operator, creep and gain only)."""
        full = self.tube_nonlinearity()
        return _core.TubeNonlinearityParams(hysteresis=full.hysteresis, creep=full.creep,
                                            gain=full.gain)

    def axis_coupling(self) -> _core.AxisCoupling:
        """The tube's x-y coupling ([actuator.coupling]); the identity when the robot has none."""
        coupling = self.actuator.coupling
        if coupling is None:
            return _core.AxisCoupling()
        return _core.AxisCoupling(axis_gains=np.array(coupling.axis_gains),
                                  coupling=np.array(coupling.matrix).reshape(2, 2),
                                  sensor_rotation=coupling.sensor_rotation_rad)

    def loop_actuator(self, compensation_model: Optional[_core.TubeNonlinearityParams] = None
                      ) -> Optional[_core.LoopActuatorOptions]:
        """The real tube in the simulation loop (C++ LoopActuatorOptions: this robot's tube map,
        its amplifier's bandwidth, and, with ``controller.compensate_actuator`` or a
        ``compensation_model``, the map the controller inverts: that model, default the tube's
        own); None for the thesis's linear tube (no table and no bandwidth). The slew-rate and
        output limits act on the sampled rig only (docs/model.md)."""
        bandwidth = self.actuator.amplifier.bandwidth_hz
        compensate = self.controller.compensate_actuator or compensation_model is not None
        if not self.actuator.is_nonlinear and bandwidth is None and not compensate:
            return None
        return _core.LoopActuatorOptions(
            tube=self.tube_nonlinearity(),
            amplifier_bandwidth=float("inf") if bandwidth is None else bandwidth,
            compensation=(compensation_model or self.compensation_map()) if compensate else None)

    def with_compensation(self) -> Robot:
        """A copy whose controller compensates the tube (``controller.compensate_actuator``
        true; RobotFileError when the tube has no hysteresis or creep to compensate)."""
        merged = self.as_dict()
        merged["controller"]["compensate_actuator"] = True
        return Robot.from_dict(merged, source=f"{self.source or '<robot>'} + --compensate")

    def with_actuator(self, actuator: PathLike, *,
                      tables: Optional[Sequence[str]] = None) -> Robot:
        """A copy whose tube takes the tables of an actuator file (``--actuator FILE``: a TOML
        file with [actuator.hysteresis], [actuator.creep], [actuator.amplifier] and/or
        [actuator.coupling], e.g. a robot file) or of the preset ``"nonlinear"`` (a PT230-class
        tube, docs/model.md). Tables the file has replace the robot's; keys of
        [actuator.amplifier] are merged. ``tables`` takes only the named ones (e.g.
        ``("coupling",)``: the preset's x-y coupling on an otherwise linear tube); each must be
        in the file."""
        if tables is not None:
            unknown = [name for name in tables if name not in ACTUATOR_FILE_TABLES]
            if unknown or not tables:
                raise ValueError(f"tables = {tuple(tables)!r} is invalid: give one or more of "
                                 + ", ".join(ACTUATOR_FILE_TABLES))
        if isinstance(actuator, str) and actuator in ACTUATOR_PRESETS:
            path, source = PRESET_FOLDER / ACTUATOR_PRESETS[actuator], f"actuator {actuator}"
        else:
            path, source = Path(actuator), str(actuator)
        try:
            data = tomllib.loads(_read_text(path, source))
        except RecursionError:
            raise _fail(source, "", "invalid TOML: its arrays or tables nest too deep") from None
        except tomllib.TOMLDecodeError as error:
            raise _fail(source, "", f"invalid TOML: {error}") from None
        table = _table(data, "actuator", source)
        wanted = ACTUATOR_FILE_TABLES if tables is None else tuple(tables)
        chosen = {name: table[name] for name in wanted if name in table}
        if tables is not None and len(chosen) < len(set(wanted)):
            missing = [name for name in wanted if name not in table]
            raise _fail(source, "actuator", "has no table "
                        + ", ".join(f"[actuator.{name}]" for name in missing))
        if not chosen:
            raise _fail(source, "actuator", "has none of the tables "
                        + ", ".join(f"[actuator.{name}]" for name in ACTUATOR_FILE_TABLES))
        merged = self.as_dict()
        for name, value in chosen.items():
            if not isinstance(value, dict):
                raise _fail(source, f"actuator.{name}", f"{value!r} is {_kind_name(value)}: it "
                                                        f"must be a table ([actuator.{name}])")
            if name == "amplifier":
                merged["actuator"]["amplifier"].update(value)
            else:
                merged["actuator"][name] = value
        if tables is not None:
            source += " (" + ", ".join(chosen) + ")"
        robot = Robot.from_dict(merged, source=f"{self.source or '<robot>'} + {source}")
        return robot

    # -- the loops built on this robot (orchestration: the physics is the core's) -------------

    def gains_for(self, controller: str, gains=None) -> Tuple[float, float]:
        """(Kt, bt) for ``controller``: ``gains`` when given, else the robot's when the robot's
        law is ``controller``, else the law's defaults (phrod.controllers)."""
        if gains is not None:
            return (float(gains[0]), float(gains[1]))
        if controller == self.controller.law:
            return self.controller_gains()
        return tuple(float(value) for value in controller_named(controller).gains)

    def make_loop(self, kt: float, bt: float, *, elements: Optional[int] = None,
                  feedback: str = "tip", plant_rod: Optional[_core.RodParams] = None,
                  plant_piezo: Optional[_core.PiezoParams] = None,
                  modal_gain: Optional[float] = None,
                  observer_model: Optional[_core.ReducedModel] = None,
                  observer_noise: Optional[_core.ObserverNoise] = None,
                  actuator: bool = False,
                  compensation_model: Optional[_core.TubeNonlinearityParams] = None
                  ) -> _core.ClosedLoop:
        """phrod.controllers.make_loop on this robot: the plant is the robot's rod on its tube
        unless ``plant_rod``/``plant_piezo`` say the true plant differs; the controller
        believes in the robot's tube and, with the observer law, in the reduced model of the
        robot's rod on its tube. ``elements``: default the robot's ``rod.elements``;
        ``modal_gain``: default the robot's ``controller.modal_gain_per_s``. ``actuator``: the
        plant's tube is the robot's real one (loop_actuator, with ``compensation_model``;
        default False: the linear tube, the model the reference shaping and the observer use)."""
        elements = self.rod.elements if elements is None else elements
        overridden = plant_rod is not None or plant_piezo is not None
        if feedback == "observer" and observer_model is None and overridden:
            observer_model = self.observer_model(elements)
        return make_loop(kt, bt, elements=elements, feedback=feedback,
                         rod=plant_rod or self.rod_params(),
                         piezo=plant_piezo or self.piezo_params(),
                         controller_piezo=self.piezo_params() if plant_piezo is not None
                         else None,
                         modal_gain=(self.controller.modal_gain_per_s if modal_gain is None
                                     else modal_gain), observer_model=observer_model,
                         observer_noise=observer_noise,
                         actuator=self.loop_actuator(compensation_model) if actuator else None)

    def observer_model(self, elements: Optional[int] = None) -> _core.ReducedModel:
        """The reduced model (x axis) the observer law believes in: the robot's rod on its
        tube (phrod.controllers.nominal_observer_model for the fibre preset)."""
        loop = self.make_loop(1.0, 1.0, elements=elements, feedback="actuator")
        return _core.reduce_plant(loop).model

    def embedded_config(self, controller: Optional[str] = None, gains=None, *,
                        sample_rate_hz: Optional[float] = None,
                        latency_periods: Optional[int] = None, elements: Optional[int] = None,
                        modal_gain: Optional[float] = None,
                        compensate: Optional[bool] = None,
                        model: Optional[_core.ReducedModel] = None
                        ) -> _core.EmbeddedControllerConfig:
        """phrod.controllers.embedded_config on this robot: its law, gains, sensors' rate,
        latency and range, its tube (K, b, force factor, voltage limit, amplifier gain), modal
        gain, (observer law) the observer's model of this robot, and with
        ``compensate`` (default: ``controller.compensate_actuator``) the inverse of this
        robot's tube nonlinearity (the controller believes the robot's [actuator.hysteresis]
        and [actuator.creep]). ``model``: the observer's reduced model when the caller has it
        (default: reduced here, robot.observer_model)."""
        controller = controller or self.controller.law
        elements = self.rod.elements if elements is None else elements
        rate = self.sensors.sample_rate_hz if sample_rate_hz is None else sample_rate_hz
        latency = self.sensors.latency_periods if latency_periods is None else latency_periods
        gain = self.controller.modal_gain_per_s if modal_gain is None else modal_gain
        config = embedded_config(controller, self.gains_for(controller, gains),
                                 sample_rate_hz=rate, latency_periods=latency,
                                 elements=elements, modal_gain=gain,
                                 model=((model or self.observer_model(elements))
                                        if controller_named(controller).has_observer else None))
        # The controller believes this robot's tube (its K and b cancel in eq. 61, its force
        # factor makes the voltage), amplifier, voltage limit and sensor range; until issue 19's
        # review it kept Table 7's, so a robot file's (or a model update's) tube was ignored by
        # the rig's controller, the sampled-data analysis and the desk.
        tube, sensors = self.actuator, self.sensors
        config.stiffness = tube.stiffness_n_per_m
        config.damping = tube.damping_n_s_per_m
        config.force_factor = tube.force_factor_v_per_n
        config.voltage_min, config.voltage_max = -tube.voltage_limit_v, tube.voltage_limit_v
        config.amplifier_gain = tube.amplifier.gain
        config.sensor_min, config.sensor_max = sensors.range_min_m, sensors.range_max_m
        compensate = self.controller.compensate_actuator if compensate is None else compensate
        if compensate:
            if not self.actuator.is_nonlinear:
                raise ValueError("compensate = True is invalid: the robot's tube has neither "
                                 "[actuator.hysteresis] nor [actuator.creep] to compensate")
            config.compensation = self.compensation_map()
        return config

    def first_mode_band_hz(self) -> Tuple[float, float]:
        """Where a loop on this robot has its first bending mode, Hz: the fibre's band, 10 to
        100 Hz, scaled by this rod's first bending frequency over the fibre's (exactly
        (10, 100) for the fibre)."""
        ratio = _first_bending_hz(self) / _first_bending_hz(Robot.preset("fiber"))
        return (10.0 * ratio, 100.0 * ratio)

    # -- derived quantities -------------------------------------------------------------------

    def derived(self) -> dict:
        """What follows from the robot's parameters, SI with the unit in each name:

        ``first_frequency_hz``, ``second_frequency_hz``: the two lowest distinct bending
        frequencies of the rod alone, clamped at the tube, tip free, undamped (the
        port-Hamiltonian grid of ``rod.elements`` elements, linearised at rest);
        ``first_damping_ratio``: of the first mode with the rod's damping (of its lighter-damped
        plane); ``static_tip_compliance_m_per_n``: lateral tip deflection
        per newton of lateral tip force (the statics solver at a small force);
        ``tube_static_gain_um_per_v`` = 1 / (force factor K) and ``stroke_um_at_voltage_limit``
        (the tube's static stroke at the voltage limit), µm; ``tube_frequency_hz`` =
        sqrt(K / M) / 2 pi; ``rod_mass_kg``; ``bending_stiffness_n_m2`` = E I.
        """
        rod = self.rod_params()
        undamped = self.rod_params()
        undamped.Bse = np.zeros((3, 3))
        undamped.Bbt = np.zeros((3, 3))
        # The two planes of a round section share each frequency: distinct ones are kept.
        frequencies = []
        for value in bending_eigenvalues(undamped, self.rod.elements):
            frequency = float(abs(value)) / (2 * math.pi)
            if not frequencies or frequency > frequencies[-1] * (1 + 1e-6):
                frequencies.append(frequency)
        if len(frequencies) < 2:
            raise ValueError(f"rod.elements = {self.rod.elements} resolves fewer than two "
                             "bending modes: use more elements")
        # The damping may differ between the planes: the lighter-damped one is reported. The
        # rod is passive, so a negative ratio is rounding (about -1e-13 when undamped).
        damped = bending_eigenvalues(rod, self.rod.elements)[:2]
        damping_ratio = max(0.0, float(np.min(-damped.real / np.abs(damped))))
        tube = self.actuator
        static_gain = 1.0 / (tube.force_factor_v_per_n * tube.stiffness_n_per_m)  # m/V
        return {
            "first_frequency_hz": frequencies[0],
            "second_frequency_hz": frequencies[1],
            "first_damping_ratio": damping_ratio,
            "static_tip_compliance_m_per_n": static_tip_compliance(rod),
            "tube_static_gain_um_per_v": static_gain * 1e6,
            "stroke_um_at_voltage_limit": tube.voltage_limit_v * static_gain * 1e6,
            "tube_frequency_hz": math.sqrt(tube.stiffness_n_per_m / tube.mass_kg) / (2 * math.pi),
            "rod_mass_kg": rod.mass_per_length * rod.length,
            "bending_stiffness_n_m2": float(rod.Kbt[0, 0]),
        }


def _first_bending_hz(robot: Robot) -> float:
    """The lowest bending frequency of the robot's rod alone, Hz (its own damping)."""
    return float(abs(bending_eigenvalues(robot.rod_params(), robot.rod.elements)[0])
                 / (2 * math.pi))


def bending_eigenvalues(rod: _core.RodParams, elements: int) -> np.ndarray:
    """The eigenvalues lambda (Im > 0, by increasing |lambda|) of the bending modes of the rod
    clamped at its base, tip free, linearised at rest (the port-Hamiltonian grid of
    ``elements`` elements): the modes whose energy lies mostly in the lateral components (x, y:
    shear, lateral momentum, bending curvature, bending angular momentum) rather than the axial
    ones (extension, torsion). |lambda| / 2 pi is the frequency, Hz; -Re lambda / |lambda| the
    damping ratio.

    The Jacobian is scaled by the square root of the energy's Hessian (a similarity) first: its
    entries span many decades, and in the scaled states an eigenvector's squared entries are its
    energy's distribution."""
    elements = check_integer("elements", elements, low=1, high=10000)
    check_dense_states(12 * elements, f"the rod (n = {elements})")
    phs = _core.PhsRod(rod, elements=elements)
    jacobian = phs.jacobian(np.zeros(phs.state_size), np.zeros(12)).toarray()
    scale = np.sqrt(phs.efforts(np.ones(phs.state_size)))
    eigenvalues, eigenvectors = np.linalg.eig(scale[:, None] * jacobian / scale[None, :])
    energy = np.abs(eigenvectors) ** 2
    lateral = np.arange(phs.state_size) % 3 != 2  # component c of x[12 (k - 1) + 3 b + c]
    share = energy[lateral].sum(axis=0) / energy.sum(axis=0)
    bending = eigenvalues[(eigenvalues.imag > 0) & (share > 0.5)]
    return bending[np.argsort(np.abs(bending))]


def static_tip_compliance(rod: _core.RodParams) -> float:
    """Lateral (x) tip deflection per newton of lateral tip force, m/N: the statics solver's
    tip under a force that bends the rod by 1e-4 of its length (Euler-Bernoulli estimate), so
    the geometric nonlinearity, of relative order (deflection / L)^2, stays near 1e-8. The tip
    under no load is subtracted (a precurved rod's tip is not on the axis)."""
    stiffness = rod.Kbt[0, 0]
    force = 1e-4 * 3.0 * stiffness / rod.length**2
    solver = _core.StaticsSolver(rod, _core.StaticsOptions(points=201))
    rest = np.asarray(solver.solve(_core.StaticsLoads(), _core.BasePose()).tip_position)
    loads = _core.StaticsLoads(tip_force=np.array([force, 0.0, 0.0]))
    solver.reset_warm_start()
    bent = np.asarray(solver.solve(loads, _core.BasePose()).tip_position)
    return float((bent[0] - rest[0]) / force)
