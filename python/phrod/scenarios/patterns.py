"""Scan patterns for imaging (issue 18): the spiral (constant angular or constant linear
velocity, with the smooth end), the Lissajous figure and the raster, each a desired tip path
sampled on a time grid, with the field it covers, its repeat period and frame rate, and the
checks against the robot it runs on (the stroke at the voltage limit, the amplifier's slew
rate, the loop's first bending mode). SI inside.

A pattern's frame runs over [lead_in, lead_in + duration]: the spiral starts at the origin
(its ease ramps its speed from zero); the Lissajous figure and the raster ramp their amplitude
up over ``lead_in`` (raised cosine) so the tip starts at rest, then scan the frame at full
amplitude. Only the frame's samples make the image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Optional

import numpy as np

from .. import _core
from ..robot import Robot, robot_or_preset
from .resonant import resonant_path
from .scan import eased_progress, spiral_options

__all__ = ["PATTERNS", "ScanPattern", "check_pattern", "lissajous_pattern", "make_pattern",
           "raster_pattern", "spiral_pattern"]

#: The patterns ``make_pattern`` builds.
PATTERNS = ("spiral", "lissajous", "raster", "resonant")
#: A pattern may not ask for frequencies above this multiple of the loop's first bending mode.
MAX_FREQUENCY_OVER_FIRST_MODE = 3.0
#: The ramp before a Lissajous or raster frame, s.
DEFAULT_LEAD_IN = 0.2


@dataclass
class ScanPattern:
    """A desired tip path: ``times`` (T,) s and ``positions`` (T, 2) m over lead-in and frame;
    the frame's window (s); the field it covers (``shape`` "disc" or "square" of half-size
    ``radius`` m); the repeat period (s, None if the figure does not close within the frame);
    the highest frequency it asks of the tip (Hz)."""

    name: str
    times: np.ndarray
    positions: np.ndarray
    frame: tuple
    radius: float
    shape: str
    highest_frequency_hz: float
    repeat_period_s: Optional[float] = None
    description: str = ""
    lines_across: float = 64.0  # lines the pattern lays across its field (for the pixel grid)

    @property
    def duration(self) -> float:
        return self.frame[1] - self.frame[0]

    @property
    def suggested_pixels(self) -> int:
        """Pixels across the field at about the pattern's line spacing (two per line: the
        reconstruction then has few holes), within 16..512."""
        return int(min(512, max(16, round(self.lines_across))))

    @property
    def frame_rate_hz(self) -> float:
        return 1.0 / self.duration

    def in_frame(self, times: np.ndarray) -> np.ndarray:
        times = np.asarray(times)
        return (times >= self.frame[0]) & (times <= self.frame[1])

    def mask(self, pixels: int) -> np.ndarray:
        """The pixels (pixels, pixels) over [-radius, radius]^2 that the pattern covers."""
        centres = (np.arange(pixels) + 0.5) / pixels * 2 * self.radius - self.radius
        x, y = np.meshgrid(centres, centres[::-1])
        if self.shape == "disc":
            return np.hypot(x, y) <= self.radius
        return np.ones((pixels, pixels), dtype=bool)

    def trajectory(self) -> _core.Trajectory:
        return _core.Trajectory.from_samples(self.times, self.positions,
                                             _core.Interpolation.CUBIC)


def _positive(name: str, value: float, unit: str) -> float:
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value} {unit} is invalid: must be finite and > 0")
    return float(value)


def _grid(total: float, sample_rate_hz: float) -> np.ndarray:
    _positive("sample_rate_hz", sample_rate_hz, "Hz")
    count = round(total * sample_rate_hz) + 1
    if count > 20_000_000:
        raise ValueError(f"the pattern needs {count} samples at {sample_rate_hz:g} Hz: more "
                         "than 2e7 (shorten it)")
    return np.linspace(0.0, total, count)


def spiral_pattern(*, radius: float = 8e-6, turns: float = 10.0, duration: float = 1.0,
                   timing: str = "angular", ease: float = 0.1, sample_rate_hz: float = 1e4,
                   settle: float = 0.1) -> ScanPattern:
    """An Archimedean spiral from the origin out to ``radius`` in ``turns`` turns over the
    frame (constant angular velocity, or constant linear velocity with ``timing="linear"``),
    eased at both ends over ``ease`` of the frame (the C++ spiral, time-warped as the scans'
    ``ease``)."""
    _positive("radius", radius, "m")
    _positive("turns", turns, "")
    _positive("duration", duration, "s")
    if not 0.0 <= ease < 0.5:
        raise ValueError(f"ease = {ease} is invalid: must lie in [0, 0.5)")
    points = max(100, math.ceil(40 * turns))
    spiral = _core.Trajectory.spiral(spiral_options((0.0, radius), points=points, turns=turns,
                                                    duration=duration, timing=timing))
    times = _grid(duration + settle, sample_rate_hz)
    progress = np.clip(times, 0.0, duration) / duration
    warped = eased_progress(progress, ease) * duration if ease > 0 else progress * duration
    positions = np.asarray(spiral.positions(warped))
    # The highest angular rate: turns / duration, raised by the ease's peak speed (1 / (1 -
    # ease)); with constant linear velocity the inner turns are faster, bounded by the grid.
    highest = turns / duration / (1.0 - ease)
    if timing == "linear":
        rates = np.abs(np.diff(np.unwrap(np.arctan2(positions[:, 1], positions[:, 0]))))
        highest = max(highest, float(np.max(rates)) * sample_rate_hz / (2 * math.pi))
    return ScanPattern("spiral", times, positions, (0.0, duration), float(radius), "disc",
                       highest, None, f"spiral, {turns:g} turns to {radius * 1e6:g} µm, "
                       f"{timing} timing, ease {ease:g}", 4.0 * turns)


def _ramp(times: np.ndarray, lead_in: float) -> np.ndarray:
    if lead_in <= 0:
        return np.ones_like(times)
    x = np.clip(times / lead_in, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def _frame_envelope(times: np.ndarray, lead_in: float, duration: float,
                    settle: float) -> np.ndarray:
    """The amplitude envelope of a frame: a raised-cosine ramp up over ``lead_in``, 1 over the
    frame's ``duration``, a ramp back down to rest over ``settle``."""
    end = lead_in + duration
    return _ramp(times, lead_in) * np.where(times <= end, 1.0,
                                            _ramp(end + settle - times, settle))


def _repeat_period(fx: float, fy: float) -> Optional[float]:
    """1 / gcd(fx, fy) for frequencies that are rational with small denominators (Hz)."""
    a, b = Fraction(fx).limit_denominator(1000), Fraction(fy).limit_denominator(1000)
    if abs(float(a) - fx) > 1e-9 * fx or abs(float(b) - fy) > 1e-9 * fy:
        return None
    common = Fraction(math.gcd(a.numerator * b.denominator, b.numerator * a.denominator),
                      a.denominator * b.denominator)
    return float(1 / common)


def lissajous_pattern(*, radius: float = 8e-6, frequency_x_hz: float = 10.0,
                      frequency_y_hz: float = 11.0, phase: float = math.pi / 2,
                      duration: float = 1.0, lead_in: float = DEFAULT_LEAD_IN,
                      sample_rate_hz: float = 1e4, settle: float = 0.1) -> ScanPattern:
    """x = R sin(2 pi f_x t + phase), y = R sin(2 pi f_y t), the frame after a ``lead_in`` s
    amplitude ramp. Its repeat period is 1 / gcd(f_x, f_y) (1 s for 10 and 11 Hz)."""
    _positive("radius", radius, "m")
    _positive("frequency_x_hz", frequency_x_hz, "Hz")
    _positive("frequency_y_hz", frequency_y_hz, "Hz")
    _positive("duration", duration, "s")
    if not (np.isfinite(phase) and np.isfinite(lead_in) and lead_in >= 0):
        raise ValueError("phase must be finite and lead_in finite and >= 0")
    times = _grid(lead_in + duration + settle, sample_rate_hz)
    envelope = _frame_envelope(times, lead_in, duration, settle)
    phase_time = times - lead_in
    positions = radius * envelope[:, None] * np.column_stack([
        np.sin(2 * np.pi * frequency_x_hz * phase_time + phase),
        np.sin(2 * np.pi * frequency_y_hz * phase_time)])
    return ScanPattern("lissajous", times, positions, (lead_in, lead_in + duration),
                       float(radius), "square", max(frequency_x_hz, frequency_y_hz),
                       _repeat_period(frequency_x_hz, frequency_y_hz),
                       f"Lissajous {frequency_x_hz:g} / {frequency_y_hz:g} Hz, {radius * 1e6:g} µm",
                       4.0 * max(frequency_x_hz, frequency_y_hz) * duration)


def raster_pattern(*, radius: float = 8e-6, lines: int = 32, duration: float = 1.0,
                   flyback: bool = False, lead_in: float = DEFAULT_LEAD_IN,
                   sample_rate_hz: float = 1e4, settle: float = 0.1) -> ScanPattern:
    """``lines`` lines over the square of half-size ``radius``, the slow axis y a ramp from
    -R to R over the frame. Without ``flyback`` the fast axis x is a sine, a line each way per
    period; with it, each period traces one line at constant speed over 75 % of the period and
    returns along a half cosine over the rest (the return is sampled too). The fast axis ramps
    up over ``lead_in``."""
    _positive("radius", radius, "m")
    _positive("duration", duration, "s")
    if not (isinstance(lines, (int, np.integer)) and 2 <= lines <= 10000):
        raise ValueError(f"lines = {lines!r} is invalid: must be an integer in 2..10000")
    line_rate = lines / duration if flyback else lines / (2.0 * duration)
    times = _grid(lead_in + duration + settle, sample_rate_hz)
    phase_time = times - lead_in
    slow = np.clip(phase_time / duration, 0.0, 1.0)
    envelope = _frame_envelope(times, lead_in, duration, settle)
    if flyback:
        cycle = np.mod(phase_time * line_rate, 1.0)
        trace = 0.75
        shape = np.where(cycle < trace, 2.0 * cycle / trace - 1.0,
                         np.cos(np.pi * (cycle - trace) / (1.0 - trace)))
        highest = line_rate / (2.0 * (1.0 - trace))  # the return's half cosine
    else:
        shape = np.sin(2 * np.pi * line_rate * phase_time - np.pi / 2)
        highest = line_rate
    x = radius * envelope * shape
    # The slow axis starts at -R, reached smoothly during the lead-in.
    y = radius * (2.0 * slow - 1.0) * np.where(times < lead_in, _ramp(times, lead_in), 1.0)
    return ScanPattern("raster", times, np.column_stack([x, y]), (lead_in, lead_in + duration),
                       float(radius), "square", highest, duration,
                       f"raster, {lines} lines, {'flyback' if flyback else 'bidirectional'}",
                       float(lines))


def resonant_pattern(*, frequency_hz: float, radius: float = 8e-6, duration: float = 1.0,
                     lead_in: float = DEFAULT_LEAD_IN, brake_periods: float = 5.0,
                     settle: float = 0.1, sample_rate_hz: float = 1e4) -> ScanPattern:
    """The resonant spiral of phrod.scenarios.resonant as a frame: a circle at the loop's first
    lateral mode ``frequency_hz`` (from its eigenvalues: the caller's, never typed in) whose
    radius ramps linearly from 0 to ``radius`` over ``duration`` s after ``lead_in`` s at rest,
    then brakes over ``brake_periods`` periods (raised cosine) and rests ``settle`` s. The frame
    is the outward ramp: f_r ``duration`` turns."""
    _positive("frequency_hz", frequency_hz, "Hz")
    _positive("radius", radius, "m")
    _positive("duration", duration, "s")
    _positive("brake_periods", brake_periods, "")
    if not (np.isfinite(lead_in) and lead_in >= 0 and np.isfinite(settle) and settle >= 0):
        raise ValueError(f"lead_in = {lead_in} s and settle = {settle} s are invalid: must be "
                         "finite and >= 0")
    brake_time = brake_periods / frequency_hz
    times = _grid(lead_in + duration + brake_time + settle, sample_rate_hz)
    positions, _, _ = resonant_path(times, frequency_hz=frequency_hz, radius=radius,
                                    scan_time=duration, brake_time=brake_time, start=lead_in)
    turns = frequency_hz * duration
    return ScanPattern("resonant", times, positions, (lead_in, lead_in + duration),
                       float(radius), "disc", float(frequency_hz), None,
                       f"resonant spiral at {frequency_hz:.4g} Hz, {turns:.3g} turns to "
                       f"{radius * 1e6:g} µm", 4.0 * turns)


def make_pattern(name: str, duration: float, sample_rate_hz: float, **options) -> ScanPattern:
    """The pattern ``name`` (one of PATTERNS) over a frame of ``duration`` s; ``options``: its
    builder's keywords (``resonant`` needs ``frequency_hz``)."""
    builders = {"spiral": spiral_pattern, "lissajous": lissajous_pattern,
                "raster": raster_pattern, "resonant": resonant_pattern}
    if name not in builders:
        raise ValueError(f"pattern {name!r} is invalid: use one of {', '.join(PATTERNS)}")
    return builders[name](duration=duration, sample_rate_hz=sample_rate_hz, **options)


def check_pattern(pattern: ScanPattern, robot: Optional[Robot] = None) -> dict:
    """What the pattern asks of the robot, refused with the numbers when the hardware cannot do
    it: the radius against the tube's static stroke at the voltage limit, the voltage rate
    against the amplifier's slew rate (quasi-static: force factor K |dp/dt|), and the highest
    frequency against MAX_FREQUENCY_OVER_FIRST_MODE times the first bending mode."""
    robot = robot_or_preset(robot)
    derived = robot.derived()
    stroke = derived["stroke_um_at_voltage_limit"] * 1e-6
    peak = float(np.max(np.abs(pattern.positions)))
    if peak > stroke:
        raise ValueError(f"the {pattern.name} pattern reaches {peak * 1e6:.3g} µm: beyond the "
                         f"tube's static stroke {stroke * 1e6:.3g} µm at its voltage limit "
                         f"{robot.actuator.voltage_limit_v:g} V (lower the radius)")
    dt = np.diff(pattern.times)
    speed = float(np.max(np.linalg.norm(np.diff(pattern.positions, axis=0), axis=1) / dt))
    tube = robot.actuator
    volt_rate = tube.force_factor_v_per_n * tube.stiffness_n_per_m * speed
    slew = robot.actuator.amplifier.slew_rate_v_per_s
    if slew is not None and volt_rate > slew:
        raise ValueError(f"the {pattern.name} pattern needs {volt_rate:.3g} V/s: beyond the "
                         f"amplifier's slew rate {slew:.3g} V/s (slow it down)")
    first = derived["first_frequency_hz"]
    if pattern.highest_frequency_hz > MAX_FREQUENCY_OVER_FIRST_MODE * first:
        raise ValueError(f"the {pattern.name} pattern asks for {pattern.highest_frequency_hz:.3g}"
                         f" Hz: beyond {MAX_FREQUENCY_OVER_FIRST_MODE:g} times the fibre's first "
                         f"bending mode ({first:.3g} Hz); the tip cannot follow (fewer turns or "
                         "lines, or a longer frame)")
    return {"peak_um": peak * 1e6, "stroke_um": stroke * 1e6, "peak_speed_um_per_s": speed * 1e6,
            "voltage_rate_v_per_s": volt_rate, "first_mode_hz": first,
            "highest_frequency_hz": pattern.highest_frequency_hz}
