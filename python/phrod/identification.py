"""Identification from measurements with SciPy's ``least_squares`` (thesis §5.4-5.5).

Each fit reports, besides the parameters, what the data can and cannot tell: the sensitivity
matrix at the optimum (the Jacobian of the residuals in the logarithms of the parameters), its
singular values, rank and condition number, the parameters' standard errors and correlations,
and a per-parameter verdict ``identifiable`` (its relative standard error below
``IDENTIFIABLE_RELATIVE_ERROR``). A parameter the data cannot determine is flagged, not returned
as a confident number. Simulations come from the C++ core; this module only fits.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np
from scipy.optimize import least_squares

from . import _core
from .records import Record, nrmse

__all__ = [
    "FitResult",
    "IDENTIFIABLE_RELATIVE_ERROR",
    "PIEZO_PARAMETERS",
    "fit_piezo",
    "simulate_piezo_record",
    "synthesize_piezo_step",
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
}

PIEZO_PARAMETERS = ("stiffness", "damping", "force_factor", "mass")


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
        evaluations: model evaluations by the optimiser.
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
    wall_time_s: float = 0.0
    simulation_time_s: float = 0.0
    fitted: Dict[str, np.ndarray] = field(default_factory=dict)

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
            "wall_time_s": self.wall_time_s,
            "simulation_time_s": self.simulation_time_s,
        }


def uncertainty(jacobian_log: np.ndarray, residuals: np.ndarray, values: np.ndarray):
    """Standard errors, correlations, singular values and rank from the sensitivity matrix.

    ``jacobian_log`` is d residual / d log(parameter), shape (N, P); the covariance of the log
    parameters is s^2 (J'J)^+ with s^2 = |r|^2 / (N - P), through the SVD so that a singular
    direction gives an infinite error rather than a number.
    """
    samples, count = jacobian_log.shape
    dof = max(samples - count, 1)
    variance = float(residuals @ residuals) / dof
    _, singular, right = np.linalg.svd(jacobian_log, full_matrices=False)
    threshold = singular[0] * RANK_TOLERANCE if singular.size and singular[0] > 0 else 0.0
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
         nuisance_initial: np.ndarray, nuisance_names: Sequence[str]) -> tuple:
    """Levenberg-Marquardt-type trust-region fit in log-parameters plus linear nuisances."""
    count = len(names)
    start = np.concatenate([np.log([initial[name] for name in names]), nuisance_initial])

    def residuals(z: np.ndarray) -> np.ndarray:
        values = dict(zip(names, np.exp(z[:count])))
        return residual_of(values, z[count:])

    solution = least_squares(residuals, start, method="trf", x_scale="jac", jac="2-point",
                             xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=400)
    values = np.exp(solution.x[:count])
    errors, _, correlations, singular, rank, condition = uncertainty(
        sensitivity(residuals, solution.x, count), solution.fun, values)
    return solution, values, errors, correlations, singular, rank, condition


def simulate_piezo_record(params: _core.PiezoParams, record: Record) -> np.ndarray:
    """The tube's displacement (m) for the record's voltage, from rest at the first sample."""
    if record.voltage is None:
        raise ValueError(f"{record.source}: a piezo step record needs a voltage_V column")
    tube = _core.PiezoTube(params)
    return np.asarray(tube.voltage_response(record.time - record.time[0], record.voltage))


def fit_piezo(record: Record, *, free_mass: bool = False,
              initial: Optional[_core.PiezoParams] = None,
              validate: Sequence[Record] = ()) -> FitResult:
    """Fit K, b and the force factor (and M when ``free_mass``) to a voltage step response.

    The sensor's zero offset is a nuisance parameter. With the mass free, a step response
    determines only K/M, b/M and M * force factor, so one direction is unidentifiable and is
    reported as such (rank 3 of 4).
    """
    initial = initial or _core.PiezoParams.pt230_94()
    names = ["stiffness", "damping", "force_factor"] + (["mass"] if free_mass else [])
    start = {name: getattr(initial, name) for name in PIEZO_PARAMETERS}
    simulation_seconds = [0.0]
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
        parameters={name: float(value) for name, value in zip(names, values)},
        standard_errors={name: float(error) for name, error in zip(names, errors)},
        identifiable={name: bool(np.isfinite(error) and error < IDENTIFIABLE_RELATIVE_ERROR *
                                 abs(value))
                      for name, value, error in zip(names, values, errors)},
        correlations=correlations,
        names=list(names),
        singular_values=singular,
        rank=rank,
        condition_number=condition,
        nrmse=scores,
        nuisance={"offset_m": offset},
        evaluations=int(solution.nfev),
        wall_time_s=_time.perf_counter() - started,
        simulation_time_s=simulation_seconds[0],
        fitted=fitted,
    )


def synthesize_piezo_step(params: Optional[_core.PiezoParams] = None, *, voltage: float = 200.0,
                          duration: float = 0.2, step_time: float = 0.01,
                          sample_rate_hz: float = 10_000.0, noise_std: float = 20e-9,
                          seed: int = 0, axis: str = "x") -> Record:
    """A voltage step record from known parameters with white sensor noise (std in m; default
    20 nm, a Keyence LC-2420-class sensor)."""
    if not (duration > 0 and np.isfinite(duration)):
        raise ValueError(f"duration = {duration} s is invalid: must be finite and > 0")
    if not (sample_rate_hz > 0 and np.isfinite(sample_rate_hz)):
        raise ValueError(f"sample_rate_hz = {sample_rate_hz} is invalid: must be finite and > 0")
    if not (noise_std >= 0 and np.isfinite(noise_std)):
        raise ValueError(f"noise_std = {noise_std} m is invalid: must be finite and >= 0")
    if not (0 <= step_time < duration):
        raise ValueError(f"step_time = {step_time} s is invalid: must lie in [0, duration)")
    params = params or _core.PiezoParams.pt230_94()
    samples = int(round(duration * sample_rate_hz)) + 1
    times = np.linspace(0.0, duration, samples)
    volts = np.where(times >= step_time, voltage, 0.0)
    clean = Record(time=times, displacement=np.zeros(samples), voltage=volts, axis=axis,
                   column=f"actuator_{axis}_um", source="synthetic piezo step")
    clean.displacement = simulate_piezo_record(params, clean)
    noise = np.random.default_rng(seed).normal(0.0, noise_std, samples)
    return Record(time=times, displacement=clean.displacement + noise, voltage=volts, axis=axis,
                  column=clean.column, source=f"synthetic piezo step {voltage:g} V")
