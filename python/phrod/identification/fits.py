"""Identification from measurements with SciPy's ``least_squares`` (thesis §5.4-5.5).

Each fit reports, besides the parameters, what the data can and cannot tell: the sensitivity
matrix at the optimum (the Jacobian of the residuals in the logarithms of the parameters), its
singular values, rank and condition number, the parameters' standard errors and correlations,
and a per-parameter verdict ``identifiable`` (its relative standard error below
``IDENTIFIABLE_RELATIVE_ERROR``). A parameter the data cannot determine is flagged, not returned
as a confident number. Simulations come from the C++ core; this module only fits.

Two experiments: the piezo tube's voltage step (``fit_piezo``, Table 7) and the optical fibre's
free decay after a release (``fit_fiber``: damping entries of the port-Hamiltonian rod, Table
6); ``synthesize_piezo_step`` and ``synthesize_fiber_release`` make synthetic records of both.
"""

from __future__ import annotations

import copy
import time as _time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np
from scipy.optimize import least_squares

from .. import _core
from ..analysis.linear_release import LinearReleaseModel
from ..checks import MAX_SEED, check_integer, check_number, check_samples, describe_rate
from ..model.phs_rod import simulate_release
from ..records import Record, nrmse, trim_record
from ..robot import Robot, robot_or_preset

__all__ = [
    "FIBER_PARAMETERS",
    "IDENTIFIABLE_RELATIVE_ERROR",
    "PARAMETER_UNITS",
    "PIEZO_PARAMETERS",
    "FitResult",
    "fiber_damping",
    "fit_comment",
    "fit_fiber",
    "fit_log_parameters",
    "fit_piezo",
    "fitted_robot",
    "simulate_fiber_record",
    "simulate_piezo_record",
    "synthesize_fiber_release",
    "synthesize_piezo_step",
    "tip_force_for_deflection",
    "tube_stroke",
    "verdicts",
]

#: A parameter counts as identifiable when its standard error is below this fraction of it.
IDENTIFIABLE_RELATIVE_ERROR = 0.1

#: Singular values below this fraction of the largest count as zero (unresolved directions).
RANK_TOLERANCE = 1e-6

#: SI units of every parameter a fit may report.
PARAMETER_UNITS = {
    "stiffness": "N/m", "damping": "N s/m", "force_factor": "V/N", "mass": "kg",
    "bse_x": "N s/m^2", "bse_y": "N s/m^2", "bse_z": "N s/m^2",
    "bbt_x": "N s", "bbt_y": "N s", "bbt_z": "N s",
    "beta": "1/V^n", "gamma": "1/V^n",
}

PIEZO_PARAMETERS = ("stiffness", "damping", "force_factor", "mass")

#: The fibre's damping entries a fit may free: diagonals of Bse (N s/m^2) and Bbt (N s), the
#: velocity damping per unit length of the port-Hamiltonian rod (thesis Table 6).
FIBER_PARAMETERS = ("bse_x", "bse_y", "bse_z", "bbt_x", "bbt_y", "bbt_z")


@dataclass
class FitResult:
    """Outcome of a fit (SI units).

    Attributes:
        parameters: name to fitted value.
        standard_errors: name to standard error (inf when the data do not determine it).
        identifiable: name to verdict.
        correlations: correlation matrix of the fitted parameters, in ``names`` order.
        names: the fitted parameters' names.
        singular_values: of the sensitivity matrix d residual / d log(parameter).
        rank: numerical rank of that matrix (singular values above 1e-6 of the largest).
        condition_number: largest over smallest singular value.
        nrmse: record source to normalised RMS error (fit and validation records).
        nuisance: nuisance parameters estimated alongside (offsets, initial deflections).
        evaluations: model evaluations by the optimiser (not counting its finite differences).
        simulations: every simulation run (optimiser, its Jacobians, the sensitivity, scoring).
        wall_time_s: the whole fit; simulation_time_s: the part spent simulating.
        fitted: record source to the simulated signal at the optimum, m.
    """

    parameters: Dict[str, float]
    standard_errors: Dict[str, float]
    identifiable: Dict[str, bool]
    correlations: np.ndarray
    names: List[str]
    singular_values: np.ndarray
    rank: int
    condition_number: float
    nrmse: Dict[str, float]
    nuisance: Dict[str, float] = field(default_factory=dict)
    evaluations: int = 0
    simulations: int = 0
    wall_time_s: float = 0.0
    simulation_time_s: float = 0.0
    fitted: Dict[str, np.ndarray] = field(default_factory=dict)
    #: With the linearised fast path (fit_fiber(linear=True)): per record, the largest
    #: difference between the linear and the nonlinear model's fitted signal at the optimum,
    #: over the record's range (the fast path's error, measured once).
    linear_model_error: Dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict:
        """JSON-ready dictionary with the keys of the ``phrod identify`` command."""
        return {
            "parameters": self.parameters,
            "standard_errors": self.standard_errors,
            "identifiable": self.identifiable,
            "nrmse": self.nrmse,
            "nuisance": self.nuisance,
            "rank": self.rank,
            "condition_number": self.condition_number,
            "correlations": {a: {b: float(self.correlations[i, j])
                                 for j, b in enumerate(self.names)}
                             for i, a in enumerate(self.names)},
            "evaluations": self.evaluations,
            "simulations": self.simulations,
            "wall_time_s": self.wall_time_s,
            "simulation_time_s": self.simulation_time_s,
            **({"linear_model_error": self.linear_model_error} if self.linear_model_error
               else {}),
        }


def uncertainty(jacobian_log: np.ndarray, residuals: np.ndarray, values: np.ndarray,
                floor: float = 0.0):
    """Standard errors, correlations, singular values and rank from the sensitivity matrix.

    ``jacobian_log`` is d residual / d log(parameter), shape (N, P); the covariance of the log
    parameters is s^2 (J'J)^+ with s^2 = |r|^2 / (N - P), through the SVD so that a singular
    direction gives an infinite error rather than a number. Singular values at or below
    ``RANK_TOLERANCE`` times the largest, or at or below ``floor``, count as zero.
    """
    samples, count = jacobian_log.shape
    dof = max(samples - count, 1)
    variance = float(residuals @ residuals) / dof
    _, singular, right = np.linalg.svd(jacobian_log, full_matrices=False)
    threshold = singular[0] * RANK_TOLERANCE if singular.size and singular[0] > 0 else 0.0
    threshold = max(threshold, floor)
    rank = int(np.sum(singular > threshold))
    with np.errstate(divide="ignore"):
        inverse_squares = np.where(singular > threshold, 1.0 / singular**2, np.inf)
    # Covariance of log-parameters; an unresolved direction makes its parameters' variances inf.
    covariance = np.zeros((count, count))
    for k in range(count):
        if np.isinf(inverse_squares[k]):
            direction = np.abs(right[k]) > 1e-3
            covariance[np.ix_(direction, direction)] = np.inf
        else:
            covariance += variance * inverse_squares[k] * np.outer(right[k], right[k])
    log_errors = np.sqrt(np.diag(covariance))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlations = covariance / np.outer(log_errors, log_errors)
    correlations[~np.isfinite(correlations)] = np.nan
    np.fill_diagonal(correlations, 1.0)
    standard_errors = np.abs(values) * log_errors  # first order: d theta = theta d log theta
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
    return standard_errors, log_errors, correlations, singular, rank, condition


def sensitivity(residuals: Callable, point: np.ndarray, count: int,
                step: float = 1e-5) -> np.ndarray:
    """d residual / d z for the first ``count`` entries of z (log-parameters) by central
    differences: truncation error O(step^2) = 1e-10, far below the 1e-6 rank threshold, where
    the optimiser's one-sided Jacobian (error ~1e-8 / step) could hide a null direction."""
    columns = []
    for k in range(count):
        forward, backward = point.copy(), point.copy()
        forward[k] += step
        backward[k] -= step
        columns.append((residuals(forward) - residuals(backward)) / (2.0 * step))
    return np.column_stack(columns)


def _fit(names: Sequence[str], initial: Dict[str, float], residual_of: Callable,
         nuisance_initial: np.ndarray, nuisance_names: Sequence[str], *,
         sensitivity_step: float = 1e-5, **solver_options) -> tuple:
    """Levenberg-Marquardt-type trust-region fit in log-parameters plus linear nuisances.

    ``solver_options`` override the ``least_squares`` defaults used here (tolerances 1e-12,
    ``max_nfev`` 400, ``x_scale`` "jac", ``diff_step`` None); ``sensitivity_step`` is the
    central-difference step in log-parameters of the sensitivity matrix at the optimum."""
    count = len(names)
    start = np.concatenate([np.log([initial[name] for name in names]), nuisance_initial])

    def residuals(z: np.ndarray) -> np.ndarray:
        values = dict(zip(names, np.exp(z[:count])))
        return residual_of(values, z[count:])

    options = {"xtol": 1e-12, "ftol": 1e-12, "gtol": 1e-12, "max_nfev": 400, "x_scale": "jac",
               **solver_options}
    solution = least_squares(residuals, start, method="trf", jac="2-point", **options)
    values = np.exp(solution.x[:count])
    errors, _, correlations, singular, rank, condition = uncertainty(
        sensitivity(residuals, solution.x, count, step=sensitivity_step), solution.fun, values)
    return solution, values, errors, correlations, singular, rank, condition


def fit_log_parameters(names: Sequence[str], initial: Dict[str, float], residual_of: Callable,
                       **solver_options) -> tuple:
    """The fit of ``names`` in their logarithms from ``initial`` (no nuisance parameters;
    ``residual_of(values, nuisance)`` as for the fits here): (least_squares solution, values,
    standard errors, correlations, singular values, rank, condition number)."""
    return _fit(names, initial, residual_of, np.zeros(0), (), **solver_options)


def verdicts(names, values, errors) -> dict:
    """The per-parameter fields of a FitResult: values, standard errors and the verdict."""
    return {
        "parameters": {name: float(value) for name, value in zip(names, values)},
        "standard_errors": {name: float(error) for name, error in zip(names, errors)},
        "identifiable": {name: bool(np.isfinite(error) and
                                    error < IDENTIFIABLE_RELATIVE_ERROR * abs(value))
                         for name, value, error in zip(names, values, errors)},
    }


def simulate_piezo_record(params: _core.PiezoParams, record: Record) -> np.ndarray:
    """The tube's displacement (m) for the record's voltage, from rest at the first sample."""
    if record.voltage is None:
        raise ValueError(f"{record.source}: a piezo step record needs a voltage_V column")
    tube = _core.PiezoTube(params)
    return np.asarray(tube.voltage_response(record.time - record.time[0], record.voltage))


def fit_piezo(record: Record, *, free_mass: bool = False,
              initial: Optional[_core.PiezoParams] = None,
              validate: Sequence[Record] = (), robot: Optional[Robot] = None) -> FitResult:
    """Fit K, b and the force factor (and M when ``free_mass``) to a voltage step response,
    starting from ``initial`` (default: the tube of ``robot``, default the fibre preset's).

    The sensor's zero offset is a nuisance parameter. With the mass free, a step response
    determines only K/M, b/M and M * force factor, so one direction is unidentifiable and is
    reported as such (rank 3 of 4).
    """
    initial = initial or robot_or_preset(robot).piezo_params()
    names = ["stiffness", "damping", "force_factor"] + (["mass"] if free_mass else [])
    start = {name: getattr(initial, name) for name in PIEZO_PARAMETERS}
    simulation_seconds = [0.0, 0]  # time spent simulating, simulations run by the fit
    started = _time.perf_counter()
    scale = float(np.ptp(record.displacement)) or 1.0

    def residual_of(values, nuisance):
        merged = {**start, **values}
        try:
            params = _core.PiezoParams(**merged)
        except ValueError:
            return np.full(record.time.shape, 1e6)
        tick = _time.perf_counter()
        simulated = simulate_piezo_record(params, record)
        simulation_seconds[0] += _time.perf_counter() - tick
        simulation_seconds[1] += 1
        return (simulated + nuisance[0] - record.displacement) / scale

    offset_guess = np.array([float(record.displacement[0])])
    solution, values, errors, correlations, singular, rank, condition = _fit(
        names, start, residual_of, offset_guess, ["offset"])
    fitted_params = _core.PiezoParams(**{**start, **dict(zip(names, values))})
    offset = float(solution.x[len(names)])
    fitted = {record.source: simulate_piezo_record(fitted_params, record) + offset}
    scores = {record.source: nrmse(record.displacement, fitted[record.source])}
    for other in validate:
        other_fit = simulate_piezo_record(fitted_params, other)
        other_fit = other_fit + (np.mean(other.displacement - other_fit))
        fitted[other.source] = other_fit
        scores[other.source] = nrmse(other.displacement, other_fit)
    return FitResult(
        **verdicts(names, values, errors),
        correlations=correlations,
        names=list(names),
        singular_values=singular,
        rank=rank,
        condition_number=condition,
        nrmse=scores,
        nuisance={"offset_m": offset},
        evaluations=int(solution.nfev),
        simulations=int(simulation_seconds[1]) + 1 + len(validate),
        wall_time_s=_time.perf_counter() - started,
        simulation_time_s=simulation_seconds[0],
        fitted=fitted,
    )


#: Memory of one sample of a synthetic record: time, displacement, voltage and the noise,
#: doubles in a few copies, and its CSV line (about 60 characters) while it is written.
SYNTHETIC_BYTES_PER_SAMPLE = 6 * 8 + 2 * 60


def check_synthetic_sampling(duration: float, sample_rate_hz: float, noise_std: float,
                              seed: int = 0) -> int:
    """ValueError naming the first invalid one of a synthetic record's duration (s), sample rate
    (Hz), noise standard deviation (m) and seed; refuses a record that would not fit
    (phrod.checks.check_samples). Returns the number of samples."""
    if not (duration > 0 and np.isfinite(duration)):
        raise ValueError(f"duration = {duration} s is invalid: must be finite and > 0")
    if not (sample_rate_hz > 0 and np.isfinite(sample_rate_hz)):
        raise ValueError(f"sample_rate_hz = {sample_rate_hz} is invalid: must be finite and > 0")
    if not (noise_std >= 0 and np.isfinite(noise_std)):
        raise ValueError(f"noise_std = {noise_std} m is invalid: must be finite and >= 0")
    check_integer("seed", seed, low=0, high=MAX_SEED)
    return check_samples(f"duration = {duration:g} s at {describe_rate(sample_rate_hz)}",
                         round(duration * sample_rate_hz) + 1,
                         bytes_per_sample=SYNTHETIC_BYTES_PER_SAMPLE)


def _check_tube_voltage(voltage: float, robot: Optional[Robot]) -> float:
    """``voltage`` (V on the tube) when finite and within the tube's limit (the robot's
    actuator.voltage_limit_v, 200 V for the fibre's PT230.94): beyond it the tube's linear
    model (eqs. 36-41) is not the tube's (it depolarises)."""
    voltage = check_number("voltage", voltage, "V")
    limit = robot_or_preset(robot).actuator.voltage_limit_v
    if abs(voltage) > limit:
        raise ValueError(f"voltage = {voltage:g} V is invalid: beyond the tube's limit of "
                         f"+-{limit:g} V (the robot's actuator.voltage_limit_v)")
    return voltage


def synthesize_piezo_step(params: Optional[_core.PiezoParams] = None, *, voltage: float = 200.0,
                          duration: float = 0.2, step_time: float = 0.01,
                          sample_rate_hz: float = 10_000.0, noise_std: float = 20e-9,
                          seed: int = 0, axis: str = "x",
                          robot: Optional[Robot] = None) -> Record:
    """A voltage step record from known parameters (default: the tube of ``robot``, default
    the fibre preset's) with white sensor noise (std in m; default 20 nm, a Keyence
    LC-2420-class sensor)."""
    check_synthetic_sampling(duration, sample_rate_hz, noise_std, seed)
    voltage = _check_tube_voltage(voltage, robot)
    if not (0 <= step_time < duration):
        raise ValueError(f"step_time = {step_time} s is invalid: must lie in [0, duration)")
    if params is not None and not isinstance(params, _core.PiezoParams):
        raise ValueError(f"params = {params!r} is invalid: it must be a phrod.PiezoParams")
    params = params or robot_or_preset(robot).piezo_params()
    samples = round(duration * sample_rate_hz) + 1
    times = np.linspace(0.0, duration, samples)
    volts = np.where(times >= step_time, voltage, 0.0)
    clean = Record(time=times, displacement=np.zeros(samples), voltage=volts, axis=axis,
                   column=f"actuator_{axis}_um", source="synthetic piezo step")
    clean.displacement = simulate_piezo_record(params, clean)
    noise = np.random.default_rng(int(seed)).normal(0.0, noise_std, samples)
    return Record(time=times, displacement=clean.displacement + noise, voltage=volts, axis=axis,
                  column=clean.column, source=f"synthetic piezo step {voltage:g} V")


# --------------------------------------------------------------------------------------------
# The optical fibre: damping from a free decay of the tip (thesis §5.4, Figs. 20-23, Table 6).
# --------------------------------------------------------------------------------------------

_AXIS_INDEX = {"x": 0, "y": 1}

#: The fibre fit keeps each log-parameter within this distance of its start (a factor e^12,
#: about 1.6e5, either way): a bound that only a parameter the data do not determine can reach.
_LOG_RANGE = 12.0

#: The fibre fit stops when an iteration lowers chi^2 = |r|^2 / s^2 (s^2 = |r|^2 / N) by less
#: than this: ftol = this / N. A parameter moves by well under one standard error for such a
#: change, while a sloppy direction (bse_x against bbt_y) would otherwise be walked for tens
#: of iterations of statistically meaningless cost reductions.
_CHI_SQUARE_STOP = 0.1


def fiber_damping(rod: _core.RodParams) -> Dict[str, float]:
    """The diagonal damping entries of ``rod`` under the names of ``FIBER_PARAMETERS``."""
    bse, bbt = np.asarray(rod.Bse, dtype=float), np.asarray(rod.Bbt, dtype=float)
    values = {f"bse_{c}": float(bse[i, i]) for i, c in enumerate("xyz")}
    values.update({f"bbt_{c}": float(bbt[i, i]) for i, c in enumerate("xyz")})
    return values


def _with_damping(rod: _core.RodParams, values: Dict[str, float]) -> _core.RodParams:
    """A copy of ``rod`` with the named diagonal damping entries replaced (ValueError if the
    result is not a valid rod)."""
    bse, bbt = np.array(rod.Bse, dtype=float), np.array(rod.Bbt, dtype=float)
    for name, value in values.items():
        matrix = bse if name.startswith("bse") else bbt
        index = "xyz".index(name[-1])
        matrix[index, index] = value
    changed = copy.copy(rod)
    changed.Bse = bse
    changed.Bbt = bbt
    return changed


def tube_stroke(voltage: float, piezo: Optional[_core.PiezoParams] = None) -> float:
    """Static stroke (m) of the PT230.94 tube at ``voltage`` (V): V / force_factor / K.

    With Table 7 this is 9.6 µm at 200 V, so 60, 80 and 100 V give 2.88, 3.84 and 4.80 µm."""
    if not np.isfinite(voltage):
        raise ValueError(f"voltage = {voltage} V is invalid: must be finite")
    piezo = piezo or _core.PiezoParams.pt230_94()
    return float(voltage) / piezo.force_factor / piezo.stiffness


def _check_axis(axis: str) -> int:
    if axis not in _AXIS_INDEX:
        raise ValueError(f"axis = {axis!r} is invalid: must be 'x' or 'y'")
    return _AXIS_INDEX[axis]


def _tip_compliance(rod: _core.RodParams, axis: str, elements: int,
                    gravity: Sequence[float]) -> float:
    """d(tip displacement along axis)/d(tip force along axis), m/N, of the discretised rod's
    initial (static) state, by a difference of two static states 1e-7 N apart."""
    index = _check_axis(axis)
    probe = 1e-7
    positions = []
    for force in (0.0, probe):
        tip = np.zeros(3)
        tip[index] = force
        result = simulate_release(rod, tip, 1e-4, gravity=gravity, elements=elements,
                                  integrator="midpoint", output_dt=1e-4)
        positions.append(float(result.tip_position[0, index]))
    return (positions[1] - positions[0]) / probe


def tip_force_for_deflection(deflection: float, *, rod: Optional[_core.RodParams] = None,
                             axis: str = "x", elements: int = 20,
                             gravity: Sequence[float] = (0.0, 0.0, 0.0)) -> float:
    """The tip force (N, along ``axis``) that holds the rod's tip at ``deflection`` (m).

    Linear in the deflection: at the fibre's micrometre deflections (L = 50 mm) the geometric
    nonlinearity is of order (deflection / L)^2 < 1e-6."""
    if not np.isfinite(deflection):
        raise ValueError(f"deflection = {deflection} m is invalid: must be finite")
    rod = rod or _core.RodParams.fiber()
    return float(deflection) / _tip_compliance(rod, axis, elements, gravity)


def simulate_fiber_record(rod: _core.RodParams, record: Record, tip_force: float, *,
                          elements: int = 20, integrator: str = "midpoint", rtol: float = 1e-6,
                          gravity: Sequence[float] = (0.0, 0.0, 0.0),
                          linear_model: Optional[LinearReleaseModel] = None) -> np.ndarray:
    """Tip displacement (m) along the record's axis at the record's times after the release of
    ``tip_force`` (N, along that axis) at the record's first sample.

    Simulated with output at the record's sampling when it is uniform (otherwise at its
    smallest interval or 1e-4 s, whichever is smaller) and linearly interpolated onto its
    times. ``linear_model``: the release linearised about rest (analysis.linear_release, built
    for this tip force) instead of the nonlinear rod: the implicit midpoint rule's own map on
    the same output grid (the fast path of fit_fiber(linear=True))."""
    index = _check_axis(record.axis)
    times = record.time - record.time[0]
    duration = float(times[-1])
    steps = np.diff(times)
    uniform = np.allclose(steps, duration / len(steps), rtol=1e-6, atol=0.0)
    # Non-uniform sampling: output every 1e-4 s (the midpoint rule's step) or finer, so the
    # linear interpolation error stays below (2 pi f dt)^2 / 8 ~ 4e-5 of the amplitude at 30 Hz.
    output_dt = (duration / len(steps) if uniform else
                 max(min(float(steps.min()), 1e-4), duration / 2e5))
    if linear_model is not None:
        result = linear_model.simulate(rod, duration, output_dt, axes=(index,))
        return np.interp(times, result.time, result.tip_position[:, index])
    tip = np.zeros(3)
    tip[index] = tip_force
    result = simulate_release(rod, tip, duration, gravity=gravity, elements=elements,
                              integrator=integrator, rtol=rtol, output_dt=output_dt)
    if result.time[-1] < duration * (1.0 - 1e-9):
        raise RuntimeError(f"{record.source}: the simulation ended at {result.time[-1]:g} s, "
                           f"before the record's end {duration:g} s")
    return np.interp(times, result.time, result.tip_position[:, index])


def _initial_deflection_guess(record: Record) -> float:
    """The record's first sample about its mean: the initial deflection up to the offset.

    A free decay starts at its largest deviation (about half the record's range from its
    mean); a first sample within a quarter of the range of the mean means the record does not
    start at the release."""
    guess = float(record.displacement[0] - np.mean(record.displacement))
    span = float(np.ptp(record.displacement))
    if span == 0.0 or not abs(guess) > 0.25 * span:
        raise ValueError(f"{record.source}: the first sample lies {abs(guess):.3g} m from the "
                         f"mean, within a quarter of the range {span:.3g} m: the record does "
                         "not start at a release from a deflection (give release_time)")
    return guess


def fit_fiber(record: Record, *, params: Sequence[str] = FIBER_PARAMETERS, elements: int = 20,
              validate: Sequence[Record] = (), rod: Optional[_core.RodParams] = None,
              initial: Optional[Dict[str, float]] = None, integrator: str = "midpoint",
              rtol: float = 1e-6, gravity: Sequence[float] = (0.0, 0.0, 0.0),
              release_time: Optional[float] = None, max_nfev: int = 20,
              robot: Optional[Robot] = None, linear: bool = False) -> FitResult:
    """Fit the fibre's damping entries ``params`` to a free decay of its tip (thesis §5.4).

    The experiment is the port-Hamiltonian rod's release (``phs_rod.simulate_release``, the
    fibre preset unless ``rod`` is given) from a static tip deflection along the record's
    lateral axis. Per record two nuisance parameters enter linearly and are profiled out at
    every trial (variable projection): the initial deflection a and the sensor offset c, with
    model a s(t) + c, s the simulated decay normalised to s(0) = 1. The simulation holds the
    tip force that produces the record's own initial deflection (its first sample about its
    mean), so the record needs nothing but to start at the release; the reported tip force is
    a over the rod's tip compliance. Validation records are scored with the fitted damping and
    their own nuisances.

    Args:
        record: the decay to fit; it starts at the release (or give ``release_time``, s).
        params: damping entries to fit (``FIBER_PARAMETERS`` names); the others stay at the
            rod's values.
        elements: n of the rod's grid (20 by default, as the thesis).
        validate: held-out records (e.g. the other voltages) to score.
        initial: damping entries (SI) replacing the rod's before the fit: the starting values
            of fitted entries, the fixed values of the others; default the rod's (Table 6). The
            optimiser works in log-parameters with unit scaling (not SciPy's Jacobian
            scaling, which turns an almost-zero sensitivity into a huge step) and keeps each
            within a factor e^12 of its start.
        integrator: "midpoint" by default: its fixed step makes the decay a smooth function of
            the damping, so finite-difference sensitivities are clean (CVODE's adaptive steps
            put noise of order rtol / step into them).
        max_nfev: optimiser function evaluations at most; each Jacobian costs one more
            simulation per parameter that the screen keeps. Before the optimiser, a one-sided
            screen (1 + len(params) simulations) keeps at their start the parameters that do
            not move the signal; after it, the central-difference sensitivity over all
            ``params`` (2 len(params) simulations) gives the errors, rank and correlations.
            The optimiser stops when an iteration lowers chi^2 by less than 0.1.
        linear: the fast path (issue 22): every simulation of the fit by the release
            linearised about rest (analysis.linear_release: the midpoint rule's map in modal form,
            the midpoint integrator only, no gravity); at the optimum each record is simulated
            once by the nonlinear rod too and the largest difference, over the record's range,
            is reported in ``linear_model_error``.

    Returns:
        FitResult; ``nuisance`` holds initial_deflection_m, tip_force_N and offset_m (validation
        records' with the file name in brackets).

    Raises:
        ValueError: unknown or repeated parameter names, a non-positive starting value, bad
            records; RuntimeError: a simulation failed.
    """
    names = list(params)
    if not names:
        raise ValueError("params is empty: name at least one of " + ", ".join(FIBER_PARAMETERS))
    unknown = [name for name in names if name not in FIBER_PARAMETERS]
    if unknown:
        raise ValueError(f"unknown fibre parameter(s) {unknown}: valid names are "
                         + ", ".join(FIBER_PARAMETERS))
    if len(set(names)) != len(names):
        raise ValueError(f"params = {names} names a parameter twice")
    rod = rod or robot_or_preset(robot).rod_params()
    initial = dict(initial or {})
    unknown = [name for name in initial if name not in FIBER_PARAMETERS]
    if unknown:
        raise ValueError(f"initial names unknown fibre parameter(s) {unknown}: valid names are "
                         + ", ".join(FIBER_PARAMETERS))
    for name, value in initial.items():
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"initial {name} = {value} {PARAMETER_UNITS[name]} is invalid: "
                             "damping must be finite and >= 0")
    rod = _with_damping(rod, initial)
    start = fiber_damping(rod)
    for name in names:
        if not (np.isfinite(start[name]) and start[name] > 0):
            raise ValueError(f"starting value {name} = {start[name]} {PARAMETER_UNITS[name]} is "
                             "invalid: a fitted damping entry must start finite and > 0")
    log_start = np.log([start[name] for name in names])
    started = _time.perf_counter()
    records = [record, *validate]
    if release_time is not None:
        records[0] = trim_record(record, release_time)
    compliance = {axis: _tip_compliance(rod, axis, elements, gravity)
                  for axis in {item.axis for item in records}}
    forces = [_initial_deflection_guess(item) / compliance[item.axis] for item in records]
    counters = {"seconds": 0.0, "runs": 0}
    if linear and integrator != "midpoint":
        raise ValueError(f"integrator = {integrator!r} is invalid with linear = True: the "
                         "linearised release is the midpoint rule's map (use 'midpoint')")
    linear_models = []
    if linear:
        for k, item in enumerate(records):
            tip = np.zeros(3)
            tip[_check_axis(item.axis)] = forces[k]
            linear_models.append(LinearReleaseModel(rod, tip, elements=elements,
                                                    gravity=gravity))

    def shape(damped_rod, k, nonlinear=False):
        tick = _time.perf_counter()
        decay = simulate_fiber_record(
            damped_rod, records[k], forces[k], elements=elements, integrator=integrator,
            rtol=rtol, gravity=gravity,
            linear_model=linear_models[k] if linear_models and not nonlinear else None)
        counters["seconds"] += _time.perf_counter() - tick
        counters["runs"] += 1
        return decay / decay[0]

    def project(decay, k):
        design = np.column_stack([decay, np.ones_like(decay)])
        coefficients, *_ = np.linalg.lstsq(design, records[k].displacement, rcond=None)
        return coefficients, design @ coefficients

    scale = float(np.ptp(records[0].displacement)) or 1.0

    def residual_of(values, _nuisance):
        try:
            damped_rod = _with_damping(rod, values)
        except ValueError:
            return np.full(records[0].time.shape, 1e6)
        _, model = project(shape(damped_rod, 0), 0)
        return (model - records[0].displacement) / scale

    def residuals(z):  # z: log-parameters of all ``names``
        return residual_of(dict(zip(names, np.exp(z))), None)

    # Screen: a parameter whose one-sided sensitivity at the start is below the rank tolerance
    # (of the largest, or of the signal itself: RMS change below 1e-6 of the range per unit
    # log-parameter) does not move this signal at all (torsion damping in a planar decay); it
    # stays at its start value instead of wandering the optimiser off, and comes out flagged.
    base = residuals(log_start)
    screen = np.zeros(len(names))
    for k in range(len(names)):
        shifted = log_start.copy()
        shifted[k] += 1e-4
        screen[k] = np.linalg.norm(residuals(shifted) - base) / 1e-4
    active = ((screen > RANK_TOLERANCE * screen.max()) &
              (screen > RANK_TOLERANCE * np.sqrt(len(base))))  # the same floor as the rank

    def active_residuals(z_active):
        z = log_start.copy()
        z[active] = z_active
        return residuals(z)

    optimum = log_start.copy()
    evaluations = 0
    if np.any(active):
        solution = least_squares(active_residuals, log_start[active], method="trf",
                                 jac="2-point", diff_step=1e-5, x_scale=1.0, xtol=1e-8,
                                 gtol=1e-10, ftol=_CHI_SQUARE_STOP / len(base),
                                 max_nfev=max_nfev,
                                 bounds=(log_start[active] - _LOG_RANGE,
                                         log_start[active] + _LOG_RANGE))
        optimum[active] = solution.x
        evaluations = int(solution.nfev)
    values = np.exp(optimum)
    errors, _, correlations, singular, rank, condition = uncertainty(
        sensitivity(residuals, optimum, len(names), step=1e-4), residuals(optimum), values,
        floor=RANK_TOLERANCE * np.sqrt(len(base)))
    fitted_rod = _with_damping(rod, dict(zip(names, values)))
    fitted, scores, nuisance, linear_error = {}, {}, {}, {}
    for k, item in enumerate(records):
        decay = shape(fitted_rod, k)
        (amplitude, offset), model = project(decay, k)
        fitted[item.source] = model
        scores[item.source] = nrmse(item.displacement, model)
        if linear_models:
            span = float(np.ptp(item.displacement)) or 1.0
            nonlinear = shape(fitted_rod, k, nonlinear=True)
            linear_error[item.source] = float(np.max(np.abs(amplitude * (decay - nonlinear)))
                                              / span)
        suffix = "" if k == 0 else f" [{item.source}]"
        nuisance[f"initial_deflection_m{suffix}"] = float(amplitude)
        nuisance[f"tip_force_N{suffix}"] = float(amplitude / compliance[item.axis])
        nuisance[f"offset_m{suffix}"] = float(offset)
    return FitResult(
        **verdicts(names, values, errors),
        correlations=correlations,
        names=names,
        singular_values=singular,
        rank=rank,
        condition_number=condition,
        nrmse=scores,
        nuisance=nuisance,
        evaluations=evaluations,
        simulations=counters["runs"],
        wall_time_s=_time.perf_counter() - started,
        simulation_time_s=counters["seconds"],
        fitted=fitted,
        linear_model_error=linear_error,
    )


def synthesize_fiber_release(rod: Optional[_core.RodParams] = None, *,
                             voltage: Optional[float] = None, tip_force: Optional[float] = None,
                             noise_std: float = 20e-9, sample_rate_hz: float = 10_000.0,
                             duration: float = 1.5, seed: int = 0, axis: str = "x",
                             elements: int = 20, integrator: str = "midpoint",
                             piezo: Optional[_core.PiezoParams] = None,
                             robot: Optional[Robot] = None) -> Record:
    """A free decay of the fibre's tip from known parameters (default the fibre preset, Table 6
    damping) with white sensor noise (std in m; default 20 nm, a Keyence LC-2420).

    The release starts from a static tip deflection set either by ``voltage`` (V on the tube,
    after the 20x amplifier: the thesis used 60, 80, 100 V): deflection = the tube's static
    stroke V / force_factor / K (4.8 µm at 100 V), held by the tip force that produces it; or
    by ``tip_force`` (N along ``axis``; the thesis's Fig. 22 uses -1.6396e-6 N). The record
    starts at the release (t = 0) and has the column ``tip_<axis>_um`` when written.
    ``robot``: the rod and tube when ``rod``/``piezo`` are not given (default: the fibre).
    """
    if (voltage is None) == (tip_force is None):
        raise ValueError("give exactly one of voltage (V) and tip_force (N)")
    check_synthetic_sampling(duration, sample_rate_hz, noise_std, seed)
    _check_axis(axis)
    robot = robot_or_preset(robot)
    rod = rod or robot.rod_params()
    piezo = piezo or robot.piezo_params()
    if voltage is not None:
        if not (np.isfinite(voltage) and voltage != 0):
            raise ValueError(f"voltage = {voltage} V is invalid: must be finite and nonzero")
        _check_tube_voltage(voltage, robot)
        force = tip_force_for_deflection(tube_stroke(voltage, piezo), rod=rod, axis=axis,
                                         elements=elements)
        label = f"{voltage:g} V"
    else:
        if not (np.isfinite(tip_force) and tip_force != 0):
            raise ValueError(f"tip_force = {tip_force} N is invalid: must be finite and nonzero")
        force = float(tip_force)
        label = f"{tip_force * 1e6:g} uN"
    samples = round(duration * sample_rate_hz) + 1
    if samples < 10:
        raise ValueError(f"duration * sample_rate_hz = {duration * sample_rate_hz:g} gives "
                         f"{samples} samples: need at least 10")
    times = np.arange(samples) / sample_rate_hz
    clean = Record(time=times, displacement=np.zeros(samples), axis=axis,
                   column=f"tip_{axis}_um", source="synthetic fibre release")
    signal = simulate_fiber_record(rod, clean, force, elements=elements, integrator=integrator)
    noise = np.random.default_rng(int(seed)).normal(0.0, noise_std, samples)
    return Record(time=times, displacement=signal + noise, axis=axis, column=clean.column,
                  source=f"synthetic fibre release {label}")


#: A fitted parameter's name to the robot file's (section, key) it replaces.
ROBOT_KEYS = {"stiffness": ("actuator", "stiffness_n_per_m"),
              "damping": ("actuator", "damping_n_s_per_m"),
              "force_factor": ("actuator", "force_factor_v_per_n"),
              "mass": ("actuator", "mass_kg")}
_DAMPING_KEYS = {"bse": "damping_shear_extension_n_s_per_m2",
                 "bbt": "damping_bending_torsion_n_s"}


def fitted_robot(robot: Robot, result: FitResult) -> Robot:
    """``robot`` with the fitted parameters of ``result`` in place of its own (the tube's K,
    b, force factor, M; the rod's damping diagonals), checked as a robot file is."""
    changes: Dict[str, dict] = {}
    matrices = {}
    for name, value in result.parameters.items():
        if name in ROBOT_KEYS:
            section, key = ROBOT_KEYS[name]
            changes.setdefault(section, {})[key] = float(value)
        elif name[:3] in _DAMPING_KEYS and name[-1] in "xyz":
            key = _DAMPING_KEYS[name[:3]]
            if key not in matrices:
                matrices[key] = [list(row) for row in getattr(robot.rod, key)]
            index = "xyz".index(name[-1])
            matrices[key][index][index] = float(value)
    if matrices:
        changes["rod"] = matrices
    return robot.updated(changes)


def fit_comment(result: FitResult, title: str) -> str:
    """Comment lines (``# ...``) for the top of a fitted robot file: each fitted parameter =
    value +- standard error, unit, identifiable or not, and the fit's rank and NRMSE."""
    lines = [f"# {title}", "# Fitted parameters (value +- standard error; SI):"]
    for name, value in result.parameters.items():
        error = result.standard_errors[name]
        verdict = "identifiable" if result.identifiable[name] else "NOT identifiable"
        where = ROBOT_KEYS.get(name)
        key = (f"{where[0]}.{where[1]}" if where else
               f"rod.{_DAMPING_KEYS.get(name[:3], name)}[{name[-1]}]")
        lines.append(f"#   {name} = {value:.9g} +- {error:.3g} {PARAMETER_UNITS.get(name, '')}"
                     f" ({verdict}) -> {key}")
    lines.append(f"#   rank {result.rank} of {len(result.names)}, condition "
                 f"{result.condition_number:.3g}")
    for source, score in result.nrmse.items():
        lines.append(f"#   NRMSE {score:.3e} on {source}")
    return "\n".join(lines) + "\n"
