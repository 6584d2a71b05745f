"""Frequency-response identification on the simulated rig (issue 16): a periodic multisine of
tube voltage, open loop, read by the tip and tube sensors; the frequency response per excited
line with its standard error and coherence; a fit of the first bending mode (frequency, damping
ratio) and of the tube's static gain to it. SI inside (rad/s in the python-control objects);
Hz and µm only at the edges.

The experiment: one period of ``period_s`` of a multisine (equal amplitude lines on the
frequency grid 1 / period_s, Schroeder phases for a low crest factor) repeated
``transient_periods + periods`` times; the first periods are dropped (the fibre's mode decays
in 1 / (zeta omega), about 0.3 s), the DFT of every later period gives one estimate per line,
and their scatter the standard error. The input is the amplifier's output recorded per tick;
the outputs the sensor readings, which lag the true positions by the sensors' latency. The
response is that of the sampled system, exactly: the voltage is held over each period (zero-
order hold) and the readings are samples, so it is compared with the ZOH discretisation of a
model (phrod.analysis.state_space.discretize) and fitted by a z-domain model whose poles are
exp(lambda T) of the continuous ones (the ZOH maps poles exactly).
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Dict, Optional, Sequence

import numpy as np
from scipy.optimize import least_squares

from .. import _core
from ..analysis.state_space import linearize
from ..checks import MAX_SEED, check_integer, check_number, check_samples, describe_rate
from ..controllers import check_elements
from ..io import save_figure
from ..robot import Robot, robot_or_preset
from .fits import sensitivity, uncertainty

__all__ = [
    "FrequencyResponse",
    "ModeFit",
    "fit_first_mode",
    "measure_frequency_response",
    "multisine",
    "plant_first_mode",
    "plot_frequency_response",
    "rotated_rod",
]

#: The lines excited by default, Hz: 1 to 150 Hz every 1 Hz (the first bending mode of the
#: fibre near 30 Hz, its second near 190 Hz above the band).
DEFAULT_BAND_HZ = (1.0, 150.0)
#: The default voltage amplitude of each line on the tube, V.
DEFAULT_LINE_AMPLITUDE_V = 2.0
#: A multisine must keep its peak tube voltage below this fraction of the voltage limit.
LINEAR_RANGE_FRACTION = 0.5


def _check_axis(axis: str) -> str:
    if axis not in ("x", "y"):
        raise ValueError(f"axis = {axis!r} is invalid: use 'x' or 'y'")
    return axis


def rotated_rod(rod: _core.RodParams) -> _core.RodParams:
    """The rod turned by -90 degrees about its axis: its x axis is the original's y axis (the
    simulated rig drives x only; the y axis of a rod whose damping differs between the planes
    is the x axis of the turned rod). Damping matrices R B R^T, rest strain and curvature R v,
    with R mapping (x, y, z) to (y, -x, z); the section is round (its stiffness the same in
    both planes, as every robot file's solid circular section)."""
    rotation = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    turned = copy.copy(rod)
    turned.Bse = rotation @ np.asarray(rod.Bse) @ rotation.T
    turned.Bbt = rotation @ np.asarray(rod.Bbt) @ rotation.T
    turned.v_star = rotation @ np.asarray(rod.v_star)
    turned.u_star = rotation @ np.asarray(rod.u_star)
    return turned


def multisine(frequencies_hz: np.ndarray, amplitude: float, period_s: float,
              sample_rate_hz: float) -> np.ndarray:
    """One period of sum_k amplitude cos(2 pi f_k t + phi_k) on the sample grid, Schroeder
    phases phi_k = -pi k (k - 1) / K (crest factor about 1.7 instead of sqrt(2 K))."""
    count = round(period_s * sample_rate_hz)
    times = np.arange(count) / sample_rate_hz
    k = np.arange(1, len(frequencies_hz) + 1)
    phases = -np.pi * k * (k - 1) / len(frequencies_hz)
    return amplitude * np.cos(2 * np.pi * np.outer(times, frequencies_hz) + phases).sum(axis=1)


@dataclass
class FrequencyResponse:
    """A measured frequency response of the sampled rig from the tube voltage (V) to the tube
    and tip sensor readings (m): complex per line, with its standard error (the scatter of the
    per-period estimates over sqrt(periods)) and coherence. ``latency_periods``: the sensors'
    delay, part of the response (remove it with ``without_latency``)."""

    frequencies_hz: np.ndarray
    tip: np.ndarray
    tube: np.ndarray
    tip_standard_error: np.ndarray
    tube_standard_error: np.ndarray
    tip_coherence: np.ndarray
    tube_coherence: np.ndarray
    sample_period: float
    latency_periods: int
    axis: str = "x"
    periods: int = 0
    line_amplitude_v: float = 0.0
    peak_voltage_v: float = 0.0
    peak_tip_m: float = 0.0
    wall_time_s: float = 0.0
    extra: Dict[str, float] = field(default_factory=dict)

    @property
    def omega(self) -> np.ndarray:
        """The lines, rad/s."""
        return 2 * np.pi * self.frequencies_hz

    def without_latency(self, values: np.ndarray) -> np.ndarray:
        """``values`` times z^latency: the response of the sampled plant itself."""
        return values * np.exp(1j * self.omega * self.sample_period * self.latency_periods)

    def frd(self, output: str = "tip"):
        """python-control FrequencyResponseData (omega in rad/s, dt the sample period) of the
        ``output`` ("tip" or "tube") per tube volt, m/V, latency included."""
        import control

        if output not in ("tip", "tube"):
            raise ValueError(f"output = {output!r} is invalid: use 'tip' or 'tube'")
        data = self.tip if output == "tip" else self.tube
        return control.frd(data, self.omega, dt=self.sample_period,
                           name=f"tube voltage to {output} sensor ({self.axis})")


def measure_frequency_response(plant: Optional[Robot] = None, *, robot: Optional[Robot] = None,
                               axis: str = "x", band_hz: Sequence[float] = DEFAULT_BAND_HZ,
                               line_amplitude_v: float = DEFAULT_LINE_AMPLITUDE_V,
                               period_s: float = 1.0, periods: int = 4,
                               transient_periods: int = 2, elements: Optional[int] = None,
                               noise_um: Optional[float] = None, seed: Optional[int] = None,
                               rigid: bool = False) -> FrequencyResponse:
    """The multisine experiment on the simulated rig around ``plant`` (default: the fibre
    preset; its rod, tube, tube nonlinearity and amplifier), read by the sensors of ``robot``
    (default: the plant; rate, noise, quantisation, latency, seed). ``axis`` "y" drives the
    rod turned by 90 degrees (rotated_rod). ``rigid``: the tube alone (a massless rigid fibre,
    advanced exactly): a known linear system for tests."""
    plant = robot_or_preset(plant)
    robot = plant if robot is None else robot
    _check_axis(axis)
    low, high = (check_number("band_hz[0]", band_hz[0], "Hz", low=0.0, low_open=True),
                 check_number("band_hz[1]", band_hz[1], "Hz", low=0.0, low_open=True))
    period_s = check_number("period_s", period_s, "s", low=0.0, low_open=True, high=100.0)
    periods = check_integer("periods", periods, low=2, high=1000)
    transient_periods = check_integer("transient_periods", transient_periods, low=0, high=1000)
    line_amplitude_v = check_number("line_amplitude_v", line_amplitude_v, "V", low=0.0,
                                    low_open=True)
    elements = check_elements(plant.rod.elements if elements is None else elements)
    rate = robot.sensors.sample_rate_hz
    resolution = 1.0 / period_s
    first = max(1, int(np.ceil(low / resolution - 1e-9)))
    last = int(np.floor(high / resolution + 1e-9))
    if last < first:
        raise ValueError(f"band_hz = ({low:g}, {high:g}) is invalid: it holds no line of the "
                         f"{resolution:g} Hz grid of period_s = {period_s:g} s")
    if high >= rate / 2:
        raise ValueError(f"band_hz[1] = {high:g} Hz is invalid: must be below the Nyquist "
                         f"frequency {rate / 2:g} Hz of {describe_rate(rate)}")
    samples_per_period = round(period_s * rate)
    if abs(samples_per_period - period_s * rate) > 1e-6 * samples_per_period:
        raise ValueError(f"period_s = {period_s:g} s is invalid: must be a whole number of "
                         f"sample periods at {describe_rate(rate)}")
    total_periods = periods + transient_periods
    check_samples(f"{total_periods} periods of {period_s:g} s at {describe_rate(rate)}",
                  total_periods * samples_per_period, bytes_per_sample=8 * 8)
    lines = np.arange(first, last + 1)
    frequencies = lines * resolution
    one_period = multisine(frequencies, line_amplitude_v, period_s, rate)
    peak = float(np.max(np.abs(one_period)))
    limit = plant.actuator.voltage_limit_v
    if peak > LINEAR_RANGE_FRACTION * limit:
        raise ValueError(f"line_amplitude_v = {line_amplitude_v:g} V is invalid: the multisine "
                         f"of {len(lines)} lines peaks at {peak:.4g} V, beyond "
                         f"{LINEAR_RANGE_FRACTION:g} of the tube's voltage limit {limit:g} V "
                         "(the linear range): lower it or the band")
    voltage = np.tile(one_period, total_periods)
    amplifier = plant.amplifier_model()
    sensors = []
    for k, which in enumerate(("tip", "actuator")):
        sensor = robot.sensor_model(which)
        if noise_um is not None:
            sensor.noise_std = check_number("noise_um", noise_um, "µm", low=0.0) * 1e-6
        if seed is not None:
            sensor.seed = check_integer("seed", seed, low=0, high=MAX_SEED - 1) + k
        sensors.append(sensor)
    rod = plant.rod_params() if axis == "x" else rotated_rod(plant.rod_params())
    started = time.perf_counter()
    record = _core.run_open_loop_rig(
        plant="rigid" if rigid else "fiber", piezo=plant.piezo_params(), rod=rod,
        elements=elements, commands=voltage / amplifier.gain, sample_period=1.0 / rate,
        tip_sensor=sensors[0], actuator_sensor=sensors[1], amplifier=amplifier,
        tube=plant.tube_nonlinearity())
    wall = time.perf_counter() - started
    kept = slice(transient_periods * samples_per_period, None)
    applied = np.asarray(record["voltage_V"])[kept].reshape(periods, samples_per_period)
    results = {}
    for name, key in (("tip", "tip_m"), ("tube", "actuator_m")):
        signal = np.asarray(record[key])
        if not np.all(np.isfinite(signal)):
            raise ValueError(f"the {name} sensor's record has invalid readings (out of its "
                             "range): lower line_amplitude_v")
        output = signal[kept].reshape(periods, samples_per_period)
        inputs = np.fft.rfft(applied, axis=1)[:, lines]
        outputs = np.fft.rfft(output, axis=1)[:, lines]
        estimates = outputs / inputs
        mean = estimates.mean(axis=0)
        spread = np.sqrt(np.sum(np.abs(estimates - mean) ** 2, axis=0) / (periods - 1))
        cross = np.abs(np.sum(outputs * np.conj(inputs), axis=0)) ** 2
        power = np.sum(np.abs(outputs) ** 2, axis=0) * np.sum(np.abs(inputs) ** 2, axis=0)
        results[name] = (mean, spread / np.sqrt(periods), cross / power)
    tip_record = np.asarray(record["tip_m"])[kept]
    return FrequencyResponse(frequencies, results["tip"][0], results["tube"][0],
                             results["tip"][1], results["tube"][1], results["tip"][2],
                             results["tube"][2], 1.0 / rate,
                             int(sensors[0].latency_periods), axis, periods,
                             float(line_amplitude_v), peak, float(np.max(np.abs(tip_record))),
                             wall)


# -- the first bending mode -------------------------------------------------------------------

@dataclass
class ModeFit:
    """The first bending mode and the tube's static gain fitted to a FrequencyResponse."""

    frequency_hz: float
    frequency_standard_error_hz: float
    damping_ratio: float
    damping_ratio_standard_error: float
    static_gain_m_per_v: float
    static_gain_standard_error: float
    tube_pole_hz: float
    tube_damping_ratio: float
    band_hz: tuple
    nrmse: float
    rank: int

    def summary(self) -> dict:
        return {"first_mode_hz": self.frequency_hz,
                "first_mode_hz_standard_error": self.frequency_standard_error_hz,
                "first_mode_damping_ratio": self.damping_ratio,
                "first_mode_damping_ratio_standard_error": self.damping_ratio_standard_error,
                "static_gain_um_per_v": self.static_gain_m_per_v * 1e6,
                "static_gain_um_per_v_standard_error": self.static_gain_standard_error * 1e6,
                "tube_pole_hz": self.tube_pole_hz, "tube_damping_ratio": self.tube_damping_ratio,
                "fit_band_hz": list(self.band_hz), "fit_nrmse": self.nrmse,
                "fit_rank": self.rank}


def _pair(frequency_hz: float, damping: float) -> np.ndarray:
    """The continuous pole pair of a mode, 1/s."""
    omega = 2 * np.pi * frequency_hz
    real = -damping * omega
    imaginary = omega * np.sqrt(max(1.0 - damping**2, 0.0) + 0j)
    return np.array([real + 1j * imaginary, real - 1j * imaginary])


def _quadratic_roots(linear: float, constant: float) -> np.ndarray:
    """Roots of s^2 + linear s + constant (a real pair or a complex pair)."""
    return np.roots([1.0, linear, constant]).astype(complex)


def _basis(z: np.ndarray, poles_z: np.ndarray) -> np.ndarray:
    """Columns z^3 / D, z^2 / D, z / D, 1 / D and 1 at the points z for the denominator D with
    the z-plane poles ``poles_z`` (4 of them, in conjugate pairs): a real-coefficient, biproper
    model of order 4 (the constant: the quasi-static part of the modes above the band)."""
    denominator = np.prod(z[:, None] - poles_z[None, :], axis=1)
    powers = np.stack([z**3, z**2, z, np.ones_like(z)], axis=1) / denominator[:, None]
    return np.column_stack([powers, np.ones_like(z)])


def _solve_linear(basis: np.ndarray, data: np.ndarray, weights: np.ndarray):
    """Weighted real least squares of complex data on real coefficients: (coefficients,
    weighted residual vector (2F,), the matrix)."""
    matrix = np.vstack([(basis * weights[:, None]).real, (basis * weights[:, None]).imag])
    target = np.concatenate([(data * weights).real, (data * weights).imag])
    coefficients, *_ = np.linalg.lstsq(matrix, target, rcond=None)
    return coefficients, matrix @ coefficients - target, matrix


def fit_first_mode(response: FrequencyResponse, *, guess_hz: Optional[float] = None,
                   tube_guess: Optional[tuple] = None,
                   band_hz: Optional[Sequence[float]] = None) -> ModeFit:
    """The first bending mode (frequency |lambda| / 2 pi, damping ratio -Re lambda / |lambda|)
    and the tube's static gain (tube position per tube volt at 0 Hz) fitted to ``response``.

    The tip's response, latency removed, is fitted over ``band_hz`` (default: the lines up to
    2.5 times the mode) by a real-rational z-domain model of order 4, N(z) / ((z - p)(z - p*)
    (z - q1)(z - q2)) + c, p = exp(lambda T) (the mode) and q1, q2 the exp of the roots of
    s^2 + a1 s + a0 (the tube, a real or complex pair); the numerator and c enter linearly
    (variable projection), lambda, a1, a0 by least squares in their logarithms, weighted by
    the standard errors; the standard errors of the frequency and the damping ratio follow from
    the sensitivity (phrod.identification.fits.uncertainty). The tube's static gain: 1 / G_tube
    fitted by (1 + c1 s + c2 s^2) / g on the lines below 0.4 times the mode. ``guess_hz``: a
    starting frequency for the mode, tried besides the peak of |tip / tube| (the better fit is
    kept); ``tube_guess``: (frequency Hz, damping ratio) of the tube's pair to start from
    (default (26, 0.85): the PT230.94's)."""
    frequencies = response.frequencies_hz
    tip = response.without_latency(response.tip)
    tube = response.without_latency(response.tube)
    # Starting frequencies: the peak of |tip / tube| (the fibre's transmissibility) and the
    # guess given; the fit with the lower cost is kept.
    peak_hz = float(frequencies[np.argmax(np.abs(tip / tube))])
    guesses = [peak_hz]
    if guess_hz is not None:
        guesses.append(check_number("guess_hz", guess_hz, "Hz", low=0.0, low_open=True))
    if band_hz is None:
        band_hz = (frequencies[0], 2.5 * max(guesses))
    chosen = (frequencies >= band_hz[0]) & (frequencies <= band_hz[1])
    if np.count_nonzero(chosen) < 12:
        raise ValueError(f"band_hz = {tuple(band_hz)} is invalid: it holds "
                         f"{np.count_nonzero(chosen)} measured lines, the fit needs at least 12")
    period = response.sample_period
    z = np.exp(1j * response.omega[chosen] * period)
    data = tip[chosen]
    error = np.maximum(response.tip_standard_error[chosen], 1e-9 * np.abs(data))
    weights = 1.0 / error
    tube_hz, tube_damping = tube_guess or (26.0, 0.85)
    omega_tube = 2 * np.pi * tube_hz

    def poles_of(parameters):
        frequency, damping, linear, constant = np.exp(parameters)
        continuous = np.concatenate([_pair(frequency, damping),
                                     _quadratic_roots(linear, constant)])
        return np.exp(continuous * period)

    def residuals(parameters):
        _, residual, _ = _solve_linear(_basis(z, poles_of(parameters)), data, weights)
        return residual

    best = None
    # A few starting dampings: the residual is multimodal in the damping ratio far from it.
    for start_hz in guesses:
        for damping0 in (0.005, 0.02, 0.08):
            start = np.log([start_hz, damping0, 2 * tube_damping * omega_tube, omega_tube**2])
            solution = least_squares(residuals, start, method="trf", x_scale=1.0, xtol=1e-12,
                                     ftol=1e-12, gtol=1e-12, max_nfev=2000)
            if best is None or solution.cost < best.cost:
                best = solution
    values = np.exp(best.x)
    jacobian = sensitivity(residuals, best.x, 4)
    errors, _, _, _, rank, _ = uncertainty(jacobian, best.fun, values)
    poles = poles_of(best.x)
    coefficients, _, _ = _solve_linear(_basis(z, poles), data, weights)
    model = _basis(z, poles) @ coefficients
    nrmse = float(np.sqrt(np.mean(np.abs(model - data) ** 2)) / np.sqrt(np.mean(np.abs(data)**2)))
    # The tube's static gain: below the mode the tube's own second order dominates (the
    # fibre's pole-zero pair near the mode hardly shows there), so 1 / G = (1 + c1 s + c2 s^2)
    # / g is fitted, linear in (1 / g, c1 / g, c2 / g), on the lines below 0.4 times the mode
    # (at least 3), weighted by sigma(1 / G) = sigma_G / |G|^2; g = 1 / its constant term.
    low = frequencies <= max(0.4 * values[0], frequencies[min(2, frequencies.size - 1)])
    s = 1j * response.omega[low]
    inverse = 1.0 / tube[low]
    inverse_weights = np.abs(tube[low]) ** 2 / np.maximum(response.tube_standard_error[low],
                                                         1e-9 * np.abs(tube[low]))
    basis = np.column_stack([np.ones_like(s), s, s**2])
    terms, residual, matrix = _solve_linear(basis, inverse, inverse_weights)
    gain = float(1.0 / terms[0])
    dof = max(matrix.shape[0] - matrix.shape[1], 1)
    covariance = (float(residual @ residual) / dof) * np.linalg.pinv(matrix.T @ matrix)
    gain_error = float(np.sqrt(max(covariance[0, 0], 0.0)) * gain**2)
    return ModeFit(float(values[0]), float(errors[0]), float(values[1]), float(errors[1]),
                   gain, gain_error, float(np.sqrt(values[3]) / (2 * np.pi)),
                   float(values[2] / (2 * np.sqrt(values[3]))),
                   (float(band_hz[0]), float(band_hz[1])), nrmse, rank)


def plant_first_mode(robot: Robot, elements: int, axis: str = "x") -> tuple:
    """(frequency Hz, damping ratio) of the first bending mode of ``robot``'s open-loop plant
    as its model predicts: the least-damped eigenvalue in the robot's first-mode band among the
    modes the axis's voltage drives and its tip sensor sees (largest modal residue)."""
    _check_axis(axis)
    model = linearize(robot, elements=elements, inputs=[f"voltage_{axis}"],
                      outputs=[f"tip_{axis}"])
    values, vectors = np.linalg.eig(model.A)
    residues = np.abs((model.C @ vectors)[0] * np.linalg.solve(vectors, model.B)[:, 0])
    low, high = robot.first_mode_band_hz()
    band = ((np.abs(values) > 2 * np.pi * low) & (np.abs(values) < 2 * np.pi * high) &
            (values.imag > 0) & (residues > 1e-6 * residues.max()))
    candidates = values[band]
    damping = -candidates.real / np.abs(candidates)
    mode = candidates[np.argmin(damping)]
    return float(abs(mode) / (2 * np.pi)), float(-mode.real / abs(mode))


def plot_frequency_response(response: FrequencyResponse, path, *, models=None,
                            title: str = "") -> None:
    """Bode figure (Hz): the measured tip and tube responses (with +-2 standard errors) and
    each model of ``models`` (label -> (tip, tube) at the response's lines)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True, constrained_layout=True)
    frequencies = response.frequencies_hz
    for column, (name, values, errors) in enumerate(
            (("tip", response.tip, response.tip_standard_error),
             ("tube", response.tube, response.tube_standard_error))):
        magnitude, phase = axes[0, column], axes[1, column]
        magnitude.errorbar(frequencies, np.abs(values) * 1e6, yerr=2 * errors * 1e6, fmt=".",
                           color="k", markersize=3, label="measured (+-2 SE)")
        phase.plot(frequencies, np.degrees(np.unwrap(np.angle(values))), ".", color="k",
                   markersize=3, label="measured")
        for index, (label, pair) in enumerate((models or {}).items()):
            model = pair[column]
            magnitude.plot(frequencies, np.abs(model) * 1e6, "-", color=f"C{index}",
                           label=label)
            phase.plot(frequencies, np.degrees(np.unwrap(np.angle(model))), "-",
                       color=f"C{index}", label=label)
        magnitude.set_yscale("log")
        magnitude.set_xscale("log")
        magnitude.set_ylabel(f"|{name} / tube voltage| (µm/V)")
        magnitude.set_title(f"tube voltage to {name} sensor ({response.axis} axis)")
        phase.set_ylabel("phase (deg)")
        phase.set_xlabel("frequency (Hz)")
        for axis in (magnitude, phase):
            axis.grid(True, which="both", alpha=0.3)
            axis.legend(fontsize=8)
    figure.suptitle(title or "frequency response on the simulated rig: measurement and models")
    save_figure(figure, path)
    plt.close(figure)
