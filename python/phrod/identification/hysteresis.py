"""Identification of the piezo tube's hysteresis and creep from voltage and stroke records
(issue 15): the weights of the tube's map V_eff = g C[Γ[V]] (``control/tube_nonlinearity.hpp``:
Γ a Prandtl-Ishlinskii operator, C a creep operator, g the axis's gain) in front of the linear
tube of eq. (41), whose force V_eff / force_factor moves the tube.

The model of a record (the voltage V_j held over each sample period [t_j, t_j+1), the tube
sensor's stroke d read ``latency_periods`` periods late):

    d_{j+L} = sum_i w_i ( R[y_i]_j + sum_k c_k R[zbar_ik]_j ) + offset + drift (t_j - t_s)
              (+ the tube's free response from an unknown state at t_s) + noise,

- y_i: the play of threshold r_i driven by V (``_core.play_outputs``); the thresholds are fixed,
  uniform on [0, threshold_max): r_i = i threshold_max / n;
- zbar_ik: the mean over each period of the creep state z' = (y_i - z) / tau_k driven by y_i
  (the exact held mean the rig applies: ``_core.tube_nonlinearity_response`` of a pure creep map
  with one unit term, minus its input); the tau_k are fixed, log-spaced over
  ``creep_time_range``;
- R: the tube's exact zero-order-hold response (``PiezoTube.voltage_response``) with the
  robot's mass, stiffness, damping and force factor, held fixed. R is linear, so it is applied
  to each play's column: the fit includes the tube's own dynamics (sqrt(K/M) = 166 rad/s,
  damping ratio 0.85 for the thesis's tube: even a 1 Hz triangle lags visibly).

Every simulated column comes from the C++ core; this module assembles them and solves least
squares. For fixed c the model is linear in w: the weights come from constrained linear least
squares (``scipy.optimize.lsq_linear``, bounded-variable): w_0 > 0 and, by default, w_i >= 0.
That is a restriction: the general invertible PI operator allows negative weights as long as
every partial sum w_0 + ... + w_j stays > 0 (``nonnegative_weights=False`` frees them and
checks the partial sums). The model is bilinear in (w, c); c is found by variable projection
(an outer ``least_squares`` over c, the inner bounded fit over w at every trial). The offset and
drift of each record are nuisances, projected out exactly per record; all the records' columns
are compressed once by a QR factorisation, so the solves cost nothing beyond it.

Gain: g multiplies every weight, and the weights also trade against the force factor, so g is
not identifiable separately: the fit holds g = 1 and the weights carry the axis's gain (their
sum is the loading curve's slope at full amplitude relative to the robot's force factor).

Initial state (``initial_state``):

- ``"unknown"`` (default; records may start mid-cycle): the plays' states at the first sample
  are unknown. A play of threshold r <= (max V - min V) / 2 forgets its state once the input
  has passed through both its global maximum and its global minimum (the wiping-out property;
  wider plays are then constant, which the offset absorbs), so the residual leaves out the
  samples before that instant t_s, and the tube's mechanical state at t_s is estimated (two
  free-response columns per record, built from the step response R[1] at t - t_s and
  t - t_s + T). A record must therefore pass through both extremes with at least
  ``MIN_WINDOW_SAMPLES`` samples after.
- ``"rest"``: the record starts with the tube at rest at its first voltage (plays, creep and the
  tube in equilibrium with V_0, held long before): every sample is used.

In both, the creep's state at the first sample is taken at rest (in equilibrium with the
first voltage): its memory (time constants up to 100 s) outlasts any record, and an unknown
creep state would be inseparable from the creep itself on a step record. A record for the
creep model should start after the voltage has been held (as a step record does); a record cut
out of a long run biases the creep weights.

Records: a ``voltage_V`` column, uniform sampling (a rig's or data logger's; steps within
1e-3 of their mean), at least ``MIN_WINDOW_SAMPLES`` samples after the wiping-out instant, and
a voltage that reverses for the hysteresis-only model (a step held for seconds informs only
the creep and is accepted by the creep model). Invalid sensor readings (NaN) are refused, not
dropped: dropping a row would also drop the voltage held over its period and shift the model's
input. Each record gets its own offset and drift (validation records too: they are scored with
the fitted weights and their own nuisances, nothing else refitted).

Uncertainty: the Jacobian of the residuals in (w, c) at the optimum (exact: the model is
bilinear), the residual variance over N - P - (nuisances) degrees of freedom, and
``fits.uncertainty`` in parameter space; ``identifiable`` is the rule of the other fits
(standard error < ``IDENTIFIABLE_RELATIVE_ERROR`` of the value), so a weight at its bound 0 is
never identifiable. For a weight at the bound the error is the unconstrained linearisation's.

Rates: the PI operator is rate-independent; the synthetic tube's only rate dependence is its
linear dynamics, which the model includes, so its nrmse should not grow with the rate
(``rate_dependence``). A real tube's extra rate dependence (dielectric losses) would show there.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from scipy.optimize import least_squares, lsq_linear

from .. import _core
from ..analysis.hysteresis import REVERSAL_DEADBAND, hysteresis_metrics, turning_points
from ..records import Record, nrmse
from ..robot import Robot, robot_or_preset
from .fits import PARAMETER_UNITS, FitResult, uncertainty, verdicts

__all__ = [
    "BOUC_WEN_MODEL",
    "CREEP_TERM_RANGE",
    "HYSTERESIS_MODELS",
    "INITIAL_STATES",
    "MIN_WINDOW_SAMPLES",
    "PLAY_COUNT_RANGE",
    "BoucWenFitResult",
    "HysteresisFitResult",
    "fit_piezo_bouc_wen",
    "fit_piezo_hysteresis",
    "fitted_tube_robot",
    "hysteresis_fit_comment",
    "hysteresis_metrics",
    "rate_dependence",
]

#: The nonlinear tube models ``fit_piezo_hysteresis`` fits.
HYSTERESIS_MODELS = ("hysteresis", "hysteresis+creep")
#: The Bouc-Wen tube model ``fit_piezo_bouc_wen`` fits (``identify piezo --model bouc-wen``).
BOUC_WEN_MODEL = "bouc-wen"
#: How a record's initial state is treated (see the module's docstring).
INITIAL_STATES = ("unknown", "rest")
#: Plays and creep terms the C++ operators hold (kMaxPlayOperators, kMaxCreepTerms).
PLAY_COUNT_RANGE = (1, 16)
CREEP_TERM_RANGE = (1, 8)
#: The fastest creep time constant of the default grid, s.
DEFAULT_FASTEST_CREEP = 0.01
#: Samples a record must keep after its wiping-out instant (the residual's window).
MIN_WINDOW_SAMPLES = 100
#: A record's extremes count as reached within this fraction of its voltage range (measured
#: voltages are noisy: their exact global extreme may be a late noise peak). A play's state is
#: then known to within this fraction of the range (1.7 nm of stroke on the thesis's tube).
EXTREME_TOLERANCE = 1e-4
#: The sample steps of a record must lie within this fraction of their mean.
SAMPLING_TOLERANCE = 1e-3
#: The lower bound on w_0 (w_0 > 0 is the operator's condition).
_SMALLEST_FIRST_WEIGHT = 1e-12


@dataclass
class HysteresisFitResult(FitResult):
    """A FitResult of ``fit_piezo_hysteresis`` with the fixed parts of the model.

    Attributes (besides FitResult's; ``parameters`` holds ``w0..w{n-1}`` and ``c0..c{K-1}``,
    dimensionless):
        model: "hysteresis" or "hysteresis+creep".
        thresholds: the plays' thresholds r_i, V (fixed, uniform on [0, threshold_max)).
        time_constants: the creep terms' tau_k, s (fixed, log-spaced; empty without creep).
        gain: g (held at 1: the weights carry it).
        latency_periods: the sensor's latency the model applied, periods.
        initial_state: "unknown" or "rest".
        nonnegative_weights: whether w_i >= 0 was imposed (i >= 1).
        drift: whether each record's drift was estimated.
        validation: validation record source to nrmse (also in ``nrmse``).
        records: source to facts of each record: role, frequency_hz (None without
            reversals), voltage_min_v, voltage_max_v, reversals, window_start_s (the first
            measured sample the residual uses), samples_used.
        piezo: the linear tube the model used (the robot's).
        fitted: source to the model on the record's samples (NaN outside the window), m.
    """

    model: str = "hysteresis"
    thresholds: np.ndarray = field(default_factory=lambda: np.zeros(1))
    time_constants: np.ndarray = field(default_factory=lambda: np.zeros(0))
    gain: float = 1.0
    latency_periods: int = 0
    initial_state: str = "unknown"
    nonnegative_weights: bool = True
    drift: bool = True
    validation: Dict[str, float] = field(default_factory=dict)
    records: Dict[str, dict] = field(default_factory=dict)
    piezo: Optional[_core.PiezoParams] = None

    @property
    def weights(self) -> np.ndarray:
        return np.array([self.parameters[f"w{i}"] for i in range(len(self.thresholds))])

    @property
    def creep_weights(self) -> np.ndarray:
        return np.array([self.parameters[f"c{k}"] for k in range(len(self.time_constants))])

    def tube_nonlinearity(self) -> _core.TubeNonlinearityParams:
        """The fitted map as the C++ core's TubeNonlinearityParams. ValueError (the core's,
        naming the field) when the fitted weights do not make a valid operator (a partial sum
        <= 0 with ``nonnegative_weights=False``, a creep static gain <= 0)."""
        hysteresis = _core.PrandtlIshlinskiiParams(list(map(float, self.thresholds)),
                                                   list(map(float, self.weights)))
        creep = (_core.CreepParams(list(map(float, self.creep_weights)),
                                   list(map(float, self.time_constants)))
                 if len(self.time_constants) else _core.CreepParams())
        return _core.TubeNonlinearityParams(hysteresis=hysteresis, creep=creep, gain=self.gain)

    def actuator_tables(self) -> dict:
        """The robot file's [actuator.hysteresis] (and, with creep, [actuator.creep]) tables
        of the fitted map."""
        tables = {"hysteresis": {"thresholds_v": [float(r) for r in self.thresholds],
                                 "weights": [float(w) for w in self.weights]}}
        if len(self.time_constants):
            tables["creep"] = {"weights": [float(c) for c in self.creep_weights],
                               "time_constants_s": [float(t) for t in self.time_constants],
                               "gain": float(self.gain)}
        return tables

    def summary(self) -> dict:
        data = super().summary()
        data.update({
            "model": self.model,
            "thresholds_v": [float(r) for r in self.thresholds],
            "time_constants_s": [float(t) for t in self.time_constants],
            "gain": float(self.gain),
            "latency_periods": int(self.latency_periods),
            "initial_state": self.initial_state,
            "nonnegative_weights": bool(self.nonnegative_weights),
            "drift": bool(self.drift),
            "validation": dict(self.validation),
            "records": {source: dict(info) for source, info in self.records.items()},
        })
        return data


@dataclass
class _Design:
    """One record's regression: the model's columns on the residual's window."""

    source: str
    rows: np.ndarray  # the measured samples used (indices into the record)
    measured: np.ndarray  # (N,), m
    plays: np.ndarray  # (N, n): R[y_i], m per unit weight
    creep: Optional[np.ndarray]  # (N, n, K): R[zbar_ik], or None
    nuisance: np.ndarray  # (N, m): offset, drift, [free tube response]
    nuisance_names: List[str]
    info: dict
    seconds: float  # spent in the C++ core
    runs: int  # C++ responses computed


def _check_count(name: str, value, bounds: Tuple[int, int]) -> int:
    low, high = bounds
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (
            low <= value <= high):
        raise ValueError(f"{name} = {value!r} is invalid: must be an integer in {low}..{high}")
    return int(value)


def _check_record(record: Record, model: str) -> Tuple[float, List[int]]:
    """ValueError naming the record's source and its problem; returns the sample period (s)
    and the voltage's reversals."""
    where = record.source
    if record.voltage is None:
        raise ValueError(f"{where}: no voltage_V column: a hysteresis fit needs the voltage on "
                         "the tube beside the stroke")
    for name, values in (("time", record.time), ("displacement", record.displacement),
                         ("voltage", record.voltage)):
        values = np.asarray(values, dtype=float)
        if values.ndim != 1 or values.shape != np.shape(record.time):
            raise ValueError(f"{where}: {name} has shape {values.shape}, expected "
                             f"{np.shape(record.time)}")
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ValueError(f"{where}: {name} sample {bad[0]} is {values[bad[0]]}: every value "
                             "must be finite (invalid sensor readings are refused, not dropped: "
                             "a dropped row would also drop the voltage held over its period)")
    steps = np.diff(record.time)
    if steps.size == 0 or np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0]) + 1 if steps.size else 0
        raise ValueError(f"{where}: time must increase strictly (sample {k} does not)")
    period = float(np.mean(steps))
    if np.max(np.abs(steps - period)) > SAMPLING_TOLERANCE * period:
        raise ValueError(f"{where}: the sampling is not uniform (steps from {steps.min():.6g} "
                         f"to {steps.max():.6g} s): the model holds the voltage over one "
                         "sample period")
    if not float(np.ptp(record.displacement)) > 0:
        raise ValueError(f"{where}: the displacement is constant ({record.displacement[0]:g} m):"
                         " the sensor saw no stroke")
    span = float(np.ptp(record.voltage))
    if not span > 0:
        raise ValueError(f"{where}: the voltage is constant ({record.voltage[0]:g} V): there "
                         "is no hysteresis to identify")
    reversals = turning_points(record.voltage, REVERSAL_DEADBAND * span)
    if model in ("hysteresis", BOUC_WEN_MODEL) and not reversals:
        raise ValueError(f"{where}: the voltage never reverses (fewer than one full cycle): "
                         "the plays' weights need the voltage to rise and fall; a step record "
                         "informs only the creep (model 'hysteresis+creep')")
    return period, reversals


def _wipe_out_index(voltage: np.ndarray) -> int:
    """The first sample by which the voltage has reached both its global maximum and minimum
    (within EXTREME_TOLERANCE of its range)."""
    tolerance = EXTREME_TOLERANCE * float(np.ptp(voltage))
    top = int(np.argmax(voltage >= voltage.max() - tolerance))
    bottom = int(np.argmax(voltage <= voltage.min() + tolerance))
    return max(top, bottom)


def _frequency(record: Record, reversals: List[int]) -> Optional[float]:
    """The fundamental frequency of a periodic voltage from its reversals (Hz), None without
    two of them."""
    if len(reversals) < 2:
        return None
    return float(1.0 / (2.0 * np.median(np.diff(record.time[reversals]))))


def _design(record: Record, *, model: str, thresholds: np.ndarray,
            time_constants: np.ndarray, piezo: _core.PiezoParams, latency: int,
            initial_state: str, drift: bool = True) -> _Design:
    """The regression columns of one record (see the module's docstring)."""
    period, reversals = _check_record(record, model)
    voltage = np.asarray(record.voltage, dtype=float)
    times = np.asarray(record.time, dtype=float) - float(record.time[0])
    count = len(times)
    first = _wipe_out_index(voltage) if initial_state == "unknown" else 0
    last = count - latency  # model samples [first, last): measured samples shifted by latency
    if last - first < MIN_WINDOW_SAMPLES:
        reached = ("passes through both its maximum and its minimum only at sample "
                   f"{first} of {count}" if initial_state == "unknown" else
                   f"has {count} samples")
        raise ValueError(f"{record.source}: the voltage {reached}, leaving {max(last - first, 0)}"
                         f" samples to fit (with a latency of {latency} periods): fewer than "
                         f"{MIN_WINDOW_SAMPLES}; a record must run at least one full cycle "
                         "(reversing) after reaching both extremes")
    tick = _time.perf_counter()
    tube = _core.PiezoTube(piezo)
    # The plays from rest at the first voltage, shifted to start at 0 (the tube and the creep
    # at rest with it: the constant R[V_0] goes into the offset).
    plays_in = np.asarray(_core.play_outputs([float(r) for r in thresholds], voltage,
                                             float(voltage[0]))) - voltage[0]
    runs = 1
    window = slice(first, last)
    plays = np.column_stack([np.asarray(tube.voltage_response(times, plays_in[:, i]))[window]
                             for i in range(len(thresholds))])
    runs += len(thresholds)
    creep = None
    if model == "hysteresis+creep":
        creep = np.empty((last - first, len(thresholds), len(time_constants)))
        for k, tau in enumerate(time_constants):
            unit = _core.TubeNonlinearityParams(creep=_core.CreepParams([1.0], [float(tau)]))
            for i in range(len(thresholds)):
                # The held mean of z_ik: the pure creep map's output minus its input.
                mean_state = (np.asarray(_core.tube_nonlinearity_response(
                    unit, period, plays_in[:, i])) - plays_in[:, i])
                creep[:, i, k] = np.asarray(tube.voltage_response(times, mean_state))[window]
                runs += 2
    since = times[window] - times[first]
    # The drift from the first measured sample used (at t_s + L T): offset_m is the offset
    # there.
    columns = [np.ones(last - first)] + ([since] if drift else [])
    names = ["offset_m"] + (["drift_m_per_s"] if drift else [])
    if initial_state == "unknown":
        # The tube's free response from an unknown state at t_s: spanned (with the offset) by
        # the unit step response at t - t_s and t - t_s + T, both decaying to 1 / (ff K).
        static = 1.0 / (piezo.force_factor * piezo.stiffness)
        step = np.asarray(tube.voltage_response(since, np.ones_like(since)))
        shifted = np.asarray(tube.voltage_response(np.concatenate([[0.0], since + period]),
                                                   np.ones(len(since) + 1)))[1:]
        columns += [1.0 - step / static, 1.0 - shifted / static]
        names += ["tube_free_response_a", "tube_free_response_b"]
        runs += 2
    seconds = _time.perf_counter() - tick
    rows = np.arange(first, last) + latency
    info = {"frequency_hz": _frequency(record, reversals),
            "voltage_min_v": float(voltage.min()), "voltage_max_v": float(voltage.max()),
            "reversals": len(reversals),
            "window_start_s": float(record.time[first + latency]),
            "samples_used": int(last - first)}
    return _Design(source=record.source, rows=rows,
                   measured=np.asarray(record.displacement, dtype=float)[rows], plays=plays,
                   creep=creep, nuisance=np.column_stack(columns), nuisance_names=names,
                   info=info, seconds=seconds, runs=runs)


def _regressors(design: _Design) -> np.ndarray:
    """[R[y_i] for i, then R[zbar_ik] for k (outer), i (inner)] of one record, (N, n(K+1))."""
    if design.creep is None:
        return design.plays
    samples, plays, terms = design.creep.shape
    return np.hstack([design.plays,
                      design.creep.transpose(0, 2, 1).reshape(samples, plays * terms)])


def _scored_records(designs, checks, fit_records, held_out, signal_of):
    """Each record's fitted signal on its full time grid (NaN where the design skipped rows),
    nrmse, offset/drift nuisances and role, for the fit's records and the held-out ones;
    ``signal_of(design, record)`` gives (signal on the design's rows, nuisance coefficients)."""
    fitted, scores, nuisance, infos, validation = {}, {}, {}, {}, {}
    for role, group, source_records in (("fit", designs, fit_records),
                                        ("validation", checks, held_out)):
        for design, item in zip(group, source_records):
            signal, coefficients = signal_of(design, item)
            full = np.full(len(item.time), np.nan)
            full[design.rows] = signal
            fitted[design.source] = full
            scores[design.source] = nrmse(design.measured, signal)
            if role == "validation":
                validation[design.source] = scores[design.source]
            for name, value in zip(design.nuisance_names, coefficients):
                if name in ("offset_m", "drift_m_per_s"):
                    nuisance[f"{name} [{design.source}]"] = float(value)
            infos[design.source] = {"role": role, **design.info}
    return fitted, scores, nuisance, infos, validation


def _profiled(design: _Design, weights: np.ndarray, creep_weights: np.ndarray):
    """The model with the record's own nuisances fitted (least squares): (fitted signal on
    the window, nuisance coefficients)."""
    effective = design.plays
    if design.creep is not None and creep_weights.size:
        effective = design.plays + design.creep @ creep_weights
    model = effective @ weights
    coefficients, *_ = np.linalg.lstsq(design.nuisance, design.measured - model, rcond=None)
    return model + design.nuisance @ coefficients, coefficients


def _solve_weights(matrix: np.ndarray, target: np.ndarray, nonnegative: bool) -> np.ndarray:
    """min |matrix w - target| with w_0 > 0 and (nonnegative) w_i >= 0 (bounded-variable
    least squares on the compressed system)."""
    count = matrix.shape[1]
    lower = np.full(count, 0.0 if nonnegative else -np.inf)
    lower[0] = _SMALLEST_FIRST_WEIGHT
    solution = lsq_linear(matrix, target, bounds=(lower, np.full(count, np.inf)),
                          method="bvls", tol=1e-14)
    return solution.x


def fit_piezo_hysteresis(records: Union[Record, Sequence[Record]], *,
                         model: str = "hysteresis", robot: Optional[Robot] = None,
                         piezo: Optional[_core.PiezoParams] = None, play_count: int = 8,
                         threshold_max: Optional[float] = None,
                         creep_terms: Optional[int] = None,
                         creep_time_range: Optional[Tuple[float, float]] = None,
                         validate: Sequence[Record] = (), initial_state: str = "unknown",
                         latency_periods: Optional[int] = None,
                         nonnegative_weights: bool = True,
                         drift: bool = True) -> HysteresisFitResult:
    """Fit the tube's Prandtl-Ishlinskii weights (and creep weights) to voltage and stroke
    records, jointly (see the module's docstring for the model and the method).

    Args:
        records: one or more records (``Record`` with ``voltage``; the displacement is the tube
            sensor's stroke, m): triangles or sines at several amplitudes and rates and, for
            the creep, a step held for seconds. Sources must be distinct.
        model: "hysteresis" (g Γ[V]) or "hysteresis+creep" (g C[Γ[V]]).
        robot: the linear tube (mass, stiffness, damping, force factor, held fixed) and the
            sensor's latency; default the fibre preset. ``piezo`` overrides its tube.
        play_count: n, 1..16; thresholds r_i = i threshold_max / n.
        threshold_max: V, default max |V| over the fit records.
        creep_terms: K, 1..8, with tau_k log-spaced over ``creep_time_range`` (s; one term:
            their geometric mean) as the C++ fit_logarithmic_creep does; default one per
            decade of the range (at most 8).
        creep_time_range: (t_min, t_max), s; default (0.01 s, the longest fit record's
            duration): a term slower than every record is a straight line there, which the
            drift absorbs (see ``drift``), and it would compensate a creep nobody measured.
        validate: held-out records scored with the fitted weights and their own nuisances.
        initial_state: "unknown" (records may start mid-cycle: the samples before the
            wiping-out instant are left out) or "rest".
        latency_periods: the sensor's delay, whole periods (default: the robot's sensors'):
            the stroke read at sample j + L is the tube's position at t_j.
        nonnegative_weights: impose w_i >= 0 for i >= 1 (default; a restriction, see above).
        drift: estimate a linear drift per record (default). A creep term much slower than
            the records (tau_k of 100 s on records of seconds) is nearly a straight line there
            and trades against the drift: it comes out unidentifiable when the time constants
            match the tube's, but when they do not, it may fit the curvature of the creep
            between the grid's terms with a large weight that the drift's slope offsets (a
            static gain far from the tube's). Choose ``creep_time_range`` within the records'
            durations, or give ``drift=False`` when the sensor does not drift.

    Returns:
        HysteresisFitResult: ``parameters`` w0.. (and c0..), their standard errors and
        verdicts, ``nrmse`` per record (fit and validation, over each residual window),
        ``validation``, ``records``, ``nuisance`` (each record's offset_m at its window's
        start and drift_m_per_s, with its source in brackets), the fixed thresholds and time
        constants.

    Raises:
        ValueError: an unknown model or initial state, counts or ranges out of bounds, a bad
            record (naming its source). (With ``nonnegative_weights=False`` the fitted weights
            may break a partial sum: the result says so through ``tube_nonlinearity()``.)
    """
    started = _time.perf_counter()
    if model not in HYSTERESIS_MODELS:
        raise ValueError(f"model = {model!r} is invalid: use one of {', '.join(HYSTERESIS_MODELS)}")
    if initial_state not in INITIAL_STATES:
        raise ValueError(f"initial_state = {initial_state!r} is invalid: use one of "
                         + ", ".join(INITIAL_STATES))
    play_count = _check_count("play_count", play_count, PLAY_COUNT_RANGE)
    fit_records = [records] if isinstance(records, Record) else list(records)
    if not fit_records:
        raise ValueError("records is empty: give at least one record to fit")
    held_out = list(validate)
    sources = [item.source for item in fit_records + held_out]
    repeated = sorted({source for source in sources if sources.count(source) > 1})
    if repeated:
        raise ValueError(f"records share the source name(s) {repeated}: give each record its "
                         "own source (a file name)")
    axes = sorted({item.axis for item in fit_records})
    if len(axes) > 1:
        raise ValueError(f"the fit records are of both axes ({', '.join(axes)}): each axis has "
                         "its own hysteresis, fit them separately")
    robot = robot_or_preset(robot)
    piezo = piezo or robot.piezo_params()
    latency = (robot.sensors.latency_periods if latency_periods is None else
               _check_count("latency_periods", latency_periods, (0, 15)))
    if model == "hysteresis+creep":
        if creep_time_range is None:
            longest = max(float(item.time[-1] - item.time[0]) for item in fit_records)
            creep_time_range = (DEFAULT_FASTEST_CREEP, max(longest, 10 * DEFAULT_FASTEST_CREEP))
        low, high = (float(value) for value in creep_time_range)
        if not (np.isfinite(low) and np.isfinite(high) and 0 < low < high):
            raise ValueError(f"creep_time_range = {tuple(creep_time_range)} s is invalid: must "
                             "be (t_min, t_max) with 0 < t_min < t_max, finite")
        if creep_terms is None:
            creep_terms = min(CREEP_TERM_RANGE[1], int(np.ceil(np.log10(high / low) - 1e-9)) + 1)
        creep_terms = _check_count("creep_terms", creep_terms, CREEP_TERM_RANGE)
        time_constants = (np.array([np.sqrt(low * high)]) if creep_terms == 1 else
                          np.geomspace(low, high, creep_terms))
    else:
        time_constants = np.zeros(0)
    for item in fit_records:
        if item.voltage is None:
            _check_record(item, model)  # the message naming the file
    if threshold_max is None:
        threshold_max = max(float(np.max(np.abs(item.voltage))) for item in fit_records)
    threshold_max = float(threshold_max)
    if not (np.isfinite(threshold_max) and threshold_max > 0):
        raise ValueError(f"threshold_max = {threshold_max} V is invalid: must be finite and > 0")
    thresholds = threshold_max * np.arange(play_count) / play_count
    options = dict(model=model, thresholds=thresholds, time_constants=time_constants,
                   piezo=piezo, latency=latency, initial_state=initial_state, drift=bool(drift))
    designs = [_design(item, **options) for item in fit_records]
    checks = [_design(item, **options) for item in held_out]

    # Project each record's nuisances out, then compress every record's columns at once:
    # B = [regressors | measured] (N x D) -> R (D x D) with |B a| = |R a| for every a.
    scale = float(np.ptp(designs[0].measured)) or 1.0
    blocks = []
    for design in designs:
        basis, _ = np.linalg.qr(design.nuisance / np.max(np.abs(design.nuisance), axis=0))
        block = np.column_stack([_regressors(design), design.measured]) / scale
        blocks.append(block - basis @ (basis.T @ block))
    compressed = np.linalg.qr(np.vstack(blocks), mode="r")
    plays_part = compressed[:, :play_count]
    terms = len(time_constants)
    creep_parts = [compressed[:, play_count * (k + 1):play_count * (k + 2)] for k in range(terms)]
    target = compressed[:, -1]

    def effective(creep_weights):
        matrix = plays_part.copy()
        for k in range(terms):
            matrix += creep_weights[k] * creep_parts[k]
        return matrix

    def residuals(creep_weights):
        matrix = effective(creep_weights)
        return target - matrix @ _solve_weights(matrix, target, nonnegative_weights)

    evaluations = 1
    creep_weights = np.zeros(terms)
    if terms:
        solution = least_squares(residuals, creep_weights, method="trf", jac="2-point",
                                 x_scale=1.0, xtol=1e-12, ftol=1e-12, gtol=1e-12,
                                 max_nfev=200)
        creep_weights = solution.x
        evaluations = int(solution.nfev)
    matrix = effective(creep_weights)
    weights = _solve_weights(matrix, target, nonnegative_weights)
    residual = target - matrix @ weights

    # The exact Jacobian in (w, c) and the residual variance over N - P - nuisances.
    jacobian = np.column_stack([-matrix] + [-(part @ weights) for part in creep_parts])
    names = [f"w{i}" for i in range(play_count)] + [f"c{k}" for k in range(terms)]
    values = np.concatenate([weights, creep_weights])
    samples = sum(len(design.measured) for design in designs)
    nuisances = sum(design.nuisance.shape[1] for design in designs)
    dof = max(samples - len(names) - nuisances, 1)
    # uncertainty() divides |r|^2 by (rows - P): rescale the compressed residual so that it
    # divides by the true degrees of freedom instead.
    stand_in = residual * np.sqrt(max(jacobian.shape[0] - len(names), 1) / dof)
    errors, _, correlations, singular, rank, condition = uncertainty(
        jacobian, stand_in, np.ones(len(names)))

    fitted, scores, nuisance, infos, validation = _scored_records(
        designs, checks, fit_records, held_out,
        lambda design, item: _profiled(design, weights, creep_weights))
    result = HysteresisFitResult(
        **verdicts(names, values, errors),
        correlations=correlations, names=names, singular_values=singular, rank=rank,
        condition_number=condition, nrmse=scores, nuisance=nuisance,
        evaluations=evaluations,
        simulations=sum(design.runs for design in designs + checks),
        wall_time_s=0.0,
        simulation_time_s=sum(design.seconds for design in designs + checks),
        fitted=fitted, model=model, thresholds=thresholds, time_constants=time_constants,
        gain=1.0, latency_periods=latency, initial_state=initial_state,
        nonnegative_weights=bool(nonnegative_weights), drift=bool(drift),
        validation=validation, records=infos, piezo=piezo)
    result.wall_time_s = _time.perf_counter() - started
    return result


@dataclass
class BoucWenFitResult(FitResult):
    """A FitResult of ``fit_piezo_bouc_wen``: the map V_eff = w0 V - h[V], h the Bouc-Wen
    element of parameters a, beta, gamma (``parameters`` w0, a, beta, gamma; beta and gamma in
    V^-n) and the fixed exponent n. The other attributes as HysteresisFitResult's."""

    model: str = BOUC_WEN_MODEL
    exponent: float = 1.0
    latency_periods: int = 0
    initial_state: str = "unknown"
    drift: bool = True
    validation: Dict[str, float] = field(default_factory=dict)
    records: Dict[str, dict] = field(default_factory=dict)
    piezo: Optional[_core.PiezoParams] = None

    def bouc_wen_params(self) -> _core.BoucWenParams:
        p = self.parameters
        return _core.BoucWenParams(a=p["a"], beta=p["beta"], gamma=p["gamma"],
                                   exponent=self.exponent)

    def tube_nonlinearity(self) -> _core.TubeNonlinearityParams:
        """The fitted map: one play of weight w0 (the gain) and the Bouc-Wen element."""
        return _core.TubeNonlinearityParams(
            hysteresis=_core.PrandtlIshlinskiiParams([0.0], [self.parameters["w0"]]),
            bouc_wen=self.bouc_wen_params())

    def actuator_tables(self) -> dict:
        """The robot file's [actuator.hysteresis] (one play: the gain w0) and
        [actuator.bouc_wen] tables of the fitted map."""
        p = self.parameters
        return {"hysteresis": {"thresholds_v": [0.0], "weights": [float(p["w0"])]},
                "bouc_wen": {"a": float(p["a"]), "beta": float(p["beta"]),
                             "gamma": float(p["gamma"]), "exponent": float(self.exponent)}}

    def summary(self) -> dict:
        data = super().summary()
        data.update({
            "model": self.model, "exponent": float(self.exponent),
            "latency_periods": int(self.latency_periods),
            "initial_state": self.initial_state, "drift": bool(self.drift),
            "validation": dict(self.validation),
            "records": {source: dict(info) for source, info in self.records.items()},
        })
        return data


#: The Bouc-Wen fit's bounds: a in [_A_BOUNDS], beta > 0, gamma = ratio beta with the ratio in
#: [-_GAMMA_RATIO_LIMIT, 1] (the element's condition -beta < gamma <= beta, kept off the edge).
_A_BOUNDS = (1e-6, 10.0)
_GAMMA_RATIO_LIMIT = 0.999


def _bouc_wen_column(design: _Design, record: Record, piezo: _core.PiezoParams, latency: int,
                     params: _core.BoucWenParams) -> np.ndarray:
    """R[h] on the design's window: the linear tube's response to the element's h (from rest
    at the record's first voltage)."""
    voltage = np.asarray(record.voltage, dtype=float)
    times = np.asarray(record.time, dtype=float) - float(record.time[0])
    first = int(design.rows[0]) - latency
    h = np.asarray(_core.BoucWen(params, float(voltage[0])).run(voltage))
    return np.asarray(_core.PiezoTube(piezo).voltage_response(times, h))[
        first:first + len(design.rows)]


def fit_piezo_bouc_wen(records: Union[Record, Sequence[Record]], *,
                       robot: Optional[Robot] = None, piezo: Optional[_core.PiezoParams] = None,
                       exponent: float = 1.0, validate: Sequence[Record] = (),
                       initial_state: str = "unknown", latency_periods: Optional[int] = None,
                       drift: bool = True) -> BoucWenFitResult:
    """Fit the tube map V_eff = w0 V - h[V] with a Bouc-Wen element h (bouc_wen.hpp: a, beta,
    gamma; the exponent n held) to voltage and stroke records, jointly, behind the robot's
    linear tube (held fixed), as ``fit_piezo_hysteresis`` does for the PI operator (the same
    records, windows, latency, nuisances: offset, drift, the tube's free response).

    Method: w0 is linear (projected out with the nuisances); (a, beta, gamma / beta) by SciPy
    ``least_squares`` (trust-region reflective, bounded: a in [1e-6, 10], beta > 0,
    -0.999 <= gamma / beta <= 1); standard errors s^2 (J'J)^-1 from the central-difference
    Jacobian in (w0, a, beta, gamma) at the optimum with the nuisances projected out, s^2 over
    the residual's degrees of freedom; the verdicts as every phrod fit (relative standard error
    below 0.1; gamma, possibly 0, against max(|gamma|, 0.01 beta)).

    Raises:
        ValueError: a bad record (naming its source), an exponent outside [1, 8], repeated
            sources, records of both axes.
    """
    started = _time.perf_counter()
    if initial_state not in INITIAL_STATES:
        raise ValueError(f"initial_state = {initial_state!r} is invalid: use one of "
                         + ", ".join(INITIAL_STATES))
    exponent = float(exponent)
    if not (np.isfinite(exponent) and 1.0 <= exponent <= 8.0):
        raise ValueError(f"exponent = {exponent} is invalid: must lie in [1, 8]")
    fit_records = [records] if isinstance(records, Record) else list(records)
    if not fit_records:
        raise ValueError("records is empty: give at least one record to fit")
    held_out = list(validate)
    sources = [item.source for item in fit_records + held_out]
    repeated = sorted({source for source in sources if sources.count(source) > 1})
    if repeated:
        raise ValueError(f"records share the source name(s) {repeated}: give each record its "
                         "own source (a file name)")
    if len({item.axis for item in fit_records}) > 1:
        raise ValueError("the fit records are of both axes: fit each axis separately")
    robot = robot_or_preset(robot)
    piezo = piezo or robot.piezo_params()
    latency = (robot.sensors.latency_periods if latency_periods is None else
               _check_count("latency_periods", latency_periods, (0, 15)))
    options = dict(model=BOUC_WEN_MODEL, thresholds=np.zeros(1), time_constants=np.zeros(0),
                   piezo=piezo, latency=latency, initial_state=initial_state, drift=bool(drift))
    designs = [_design(item, **options) for item in fit_records]
    checks = [_design(item, **options) for item in held_out]
    scale = float(np.ptp(designs[0].measured)) or 1.0
    bases = [np.linalg.qr(d.nuisance / np.max(np.abs(d.nuisance), axis=0))[0] for d in designs]

    def project(basis, values):
        return values - basis @ (basis.T @ values)

    linear = np.concatenate([project(b, d.plays[:, 0]) for b, d in zip(bases, designs)]) / scale
    measured = np.concatenate([project(b, d.measured) for b, d in zip(bases, designs)]) / scale
    runs = [0]

    def element(a, beta, gamma):
        return _core.BoucWenParams(a=float(a), beta=float(beta), gamma=float(gamma),
                                   exponent=exponent)

    def hysteretic(a, beta, gamma):
        runs[0] += 2 * len(designs)
        params = element(a, beta, gamma)
        return np.concatenate([
            project(b, _bouc_wen_column(d, item, piezo, latency, params))
            for b, d, item in zip(bases, designs, fit_records)]) / scale

    def residuals(theta):
        a, beta, ratio = theta
        h = hysteretic(a, beta, ratio * beta)
        # model = w0 L - H: w0 by least squares on the projected columns.
        w0 = float(linear @ (measured + h)) / float(linear @ linear)
        return measured - (w0 * linear - h)

    voltage_max = max(float(np.max(np.abs(item.voltage))) for item in fit_records)
    a0 = 0.2
    beta0 = a0 / (0.1 * voltage_max) ** exponent / 1.5
    solution = least_squares(residuals, np.array([a0, beta0, 0.5]), method="trf",
                             jac="2-point",
                             bounds=([_A_BOUNDS[0], 1e-12 * beta0, -_GAMMA_RATIO_LIMIT],
                                     [_A_BOUNDS[1], np.inf, 1.0]),
                             x_scale=np.array([a0, beta0, 0.5]), xtol=1e-12, ftol=1e-12,
                             gtol=1e-12, max_nfev=300)
    a, beta, ratio = solution.x
    gamma = ratio * beta
    h = hysteretic(a, beta, gamma)
    w0 = float(linear @ (measured + h)) / float(linear @ linear)
    residual = measured - (w0 * linear - h)

    # The Jacobian of the model in (w0, a, beta, gamma), central differences for the element.
    values = np.array([w0, a, beta, gamma])
    steps = 1e-5 * np.array([1.0, a, beta, max(abs(gamma), 0.01 * beta)])
    columns = [linear]

    def valid(point) -> bool:  # the element's condition -beta < gamma <= beta
        return -point[2] < point[3] <= point[2]

    for k in (1, 2, 3):
        up, down = values.copy(), values.copy()
        up[k] += steps[k]
        down[k] -= steps[k]
        # At the edge gamma = beta (or within a step of it): one-sided, inwards.
        up, down = (up if valid(up) else values), (down if valid(down) else values)
        columns.append(-(hysteretic(*up[1:]) - hysteretic(*down[1:])) / (up[k] - down[k]))
    names = ["w0", "a", "beta", "gamma"]
    scales = np.array([abs(w0), a, beta, max(abs(gamma), 0.01 * beta)])
    jacobian = np.column_stack(columns) * scales
    samples = len(measured)
    nuisances = sum(d.nuisance.shape[1] for d in designs)
    dof = max(samples - len(names) - nuisances, 1)
    stand_in = residual * np.sqrt(max(samples - len(names), 1) / dof)
    errors, _, correlations, singular, rank, condition = uncertainty(jacobian, stand_in, scales)
    judged = verdicts(names, values, errors)
    # gamma may be 0: its verdict against max(|gamma|, 0.01 beta) (as a coupling's against 0.01).
    judged["identifiable"]["gamma"] = bool(np.isfinite(errors[3])
                                           and errors[3] < 0.1 * scales[3])

    params = element(a, beta, gamma)
    def bouc_wen_signal(design, item):
        model = w0 * design.plays[:, 0] - _bouc_wen_column(design, item, piezo, latency, params)
        coefficients, *_ = np.linalg.lstsq(design.nuisance, design.measured - model, rcond=None)
        return model + design.nuisance @ coefficients, coefficients

    fitted, scores, nuisance, infos, validation = _scored_records(
        designs, checks, fit_records, held_out, bouc_wen_signal)
    result = BoucWenFitResult(
        **judged, correlations=correlations, names=names, singular_values=singular,
        rank=rank, condition_number=condition, nrmse=scores, nuisance=nuisance,
        evaluations=int(solution.nfev), simulations=runs[0], wall_time_s=0.0,
        simulation_time_s=0.0, fitted=fitted, exponent=exponent, latency_periods=latency,
        initial_state=initial_state, drift=bool(drift), validation=validation, records=infos,
        piezo=piezo)
    result.wall_time_s = _time.perf_counter() - started
    return result


def rate_dependence(result: Union[HysteresisFitResult, BoucWenFitResult],
                    records: Sequence[Record]) -> Dict[str, dict]:
    """The fitted model's nrmse on each record (its own offset, drift and, with an unknown
    initial state, tube state fitted; nothing else), with the record's rate, sorted by rate:
    source -> {frequency_hz (None without two reversals), voltage_amplitude_v, nrmse}.

    The PI operator is rate-independent and the model includes the tube's linear dynamics, the
    synthetic tube's only rate dependence: on a synthetic tube the nrmse stays at the noise
    level at every rate. Growth with the rate on measured records is the real tube's own rate
    dependence (or a wrong tube model: mass, stiffness, damping, latency)."""
    if isinstance(result, BoucWenFitResult):
        options = dict(model=BOUC_WEN_MODEL, thresholds=np.zeros(1),
                       time_constants=np.zeros(0))
    elif isinstance(result, HysteresisFitResult):
        options = dict(model=result.model, thresholds=result.thresholds,
                       time_constants=result.time_constants)
    else:
        raise ValueError("rate_dependence needs the result of fit_piezo_hysteresis or "
                         "fit_piezo_bouc_wen")
    options.update(piezo=result.piezo, latency=result.latency_periods,
                   initial_state=result.initial_state, drift=result.drift)
    rows = []
    for item in records:
        design = _design(item, **options)
        if isinstance(result, BoucWenFitResult):
            model = (result.parameters["w0"] * design.plays[:, 0]
                     - _bouc_wen_column(design, item, result.piezo, result.latency_periods,
                                        result.bouc_wen_params()))
            coefficients, *_ = np.linalg.lstsq(design.nuisance, design.measured - model,
                                               rcond=None)
            signal = model + design.nuisance @ coefficients
        else:
            signal, _ = _profiled(design, result.weights, result.creep_weights)
        rows.append((design.info["frequency_hz"], design.source, {
            "frequency_hz": design.info["frequency_hz"],
            "voltage_amplitude_v": 0.5 * (design.info["voltage_max_v"]
                                          - design.info["voltage_min_v"]),
            "nrmse": nrmse(design.measured, signal)}))
    rows.sort(key=lambda row: (row[0] is None, row[0] or 0.0, row[1]))
    return {source: entry for _, source, entry in rows}


def fitted_tube_robot(robot: Robot,
                      result: Union[HysteresisFitResult, BoucWenFitResult]) -> Robot:
    """``robot`` with the fitted [actuator.hysteresis] (and [actuator.creep]) tables, checked
    as a robot file is (``Robot.updated``). Fitting the hysteresis alone replaces a creep table
    the robot had (the fitted model has none). Raises the robot's error (a ValueError) when its
    schema cannot hold them."""
    tables = result.actuator_tables()
    if "creep" not in tables and robot.actuator.creep is not None:
        data = robot.as_dict()
        data["actuator"].pop("creep", None)
        data["actuator"].update(tables)
        return Robot.from_dict(data, source=robot.source or "<updated>")
    return robot.updated({"actuator": tables})


def hysteresis_fit_comment(result: HysteresisFitResult, title: str) -> str:
    """Comment lines (``# ...``) for the top of a fitted robot file: each weight = value +-
    standard error, its verdict, the fixed thresholds and time constants, the NRMSEs."""
    if isinstance(result, BoucWenFitResult):
        lines = [f"# {title}",
                 f"# Fitted tube map (bouc-wen: V_eff = w0 V - h, exponent n held at "
                 f"{result.exponent:g}; value +- standard error):"]
        for name, value in result.parameters.items():
            verdict = "identifiable" if result.identifiable[name] else "NOT identifiable"
            lines.append(f"#   {name} = {value:.9g} +- {result.standard_errors[name]:.3g} "
                         f"{PARAMETER_UNITS.get(name, '')} ({verdict})")
        lines.append(f"#   rank {result.rank} of {len(result.names)}, condition "
                     f"{result.condition_number:.3g}")
        for source, score in result.nrmse.items():
            role = "validation" if source in result.validation else "fit"
            lines.append(f"#   NRMSE {score:.3e} on {source} ({role})")
        return "\n".join(lines) + "\n"
    lines = [f"# {title}",
             f"# Fitted tube map ({result.model}; gain g held at {result.gain:g}, thresholds and "
             "time constants fixed; value +- standard error):"]
    for name, value in result.parameters.items():
        error = result.standard_errors[name]
        verdict = "identifiable" if result.identifiable[name] else "NOT identifiable"
        index = int(name[1:])
        fixed = (f"threshold {result.thresholds[index]:.6g} V" if name[0] == "w" else
                 f"tau {result.time_constants[index]:.6g} s")
        lines.append(f"#   {name} = {value:.9g} +- {error:.3g} ({verdict}; {fixed})")
    lines.append(f"#   rank {result.rank} of {len(result.names)}, condition "
                 f"{result.condition_number:.3g}")
    for source, score in result.nrmse.items():
        role = "validation" if source in result.validation else "fit"
        lines.append(f"#   NRMSE {score:.3e} on {source} ({role})")
    return "\n".join(lines) + "\n"
