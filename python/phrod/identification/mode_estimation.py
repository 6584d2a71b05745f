"""On-line estimation of the first bending mode and the tube's static gain on the simulated rig
(issue 16; the C++ estimator is include/phrod/control/mode_estimator.hpp, its method
docs/model.md "On-line estimation").

The estimator runs beside the embedded controller from the signals the controller already has:
the voltage it sent and the tube and tip samples it used, every period. It only reads them, so
stepping it over the rig's log (the same samples in the same order) is what it computes on line;
the model update (``updated_robot``) then gives the controller, the observer's reduced model
and the feedforward the estimated plant. A small multisine added to the reference
(``excitation_reference``) keeps the data exciting; without it (a single-frequency spiral, a
setpoint) the excitation monitor holds the estimate.

The reference for the estimates is the true plant's own linearisation
(phrod.identification.frequency_response.plant_first_mode: the eigenvalue of the analytic
Jacobian of the port-Hamiltonian plant; 1 / (force factor K) for the gain), computed apart from
the rig and the estimator. SI inside; µm, Hz at the edges.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import List, Optional, Sequence

import numpy as np

from .. import _core
from ..checks import check_integer, check_number
from ..controllers import check_elements
from ..io import save_figure
from ..robot import Robot, robot_or_preset
from ..scenarios.rig import run_rig
from .frequency_response import plant_first_mode
from .model_update import initial_from_mode, robot_with

__all__ = ["EstimationRun", "estimate_on_rig", "estimator_for", "excitation_reference",
           "plot_estimation", "prior_of", "true_values", "updated_robot"]

#: The estimates' names in summaries, and their units.
ESTIMATE_KEYS = ("first_mode_hz", "first_mode_damping_ratio", "static_gain_m_per_v")


def prior_of(robot: Robot, elements: int) -> dict:
    """What ``robot``'s model believes: its first mode (its linearisation), the tube's pole pair
    (sqrt(K / M), b / (2 sqrt(K M))) and static gain 1 / (force factor K)."""
    frequency, damping = plant_first_mode(robot, elements)
    actuator = robot.actuator
    return {"first_mode_hz": frequency, "first_mode_damping_ratio": damping,
            "static_gain_m_per_v": 1.0 / (actuator.force_factor_v_per_n *
                                          actuator.stiffness_n_per_m),
            "tube_frequency_hz": float(np.sqrt(actuator.stiffness_n_per_m / actuator.mass_kg)
                                       / (2 * np.pi)),
            "tube_damping_ratio": float(actuator.damping_n_s_per_m /
                                        (2 * np.sqrt(actuator.stiffness_n_per_m *
                                                     actuator.mass_kg)))}


def true_values(plant: Robot, elements: int) -> dict:
    """The reference: the true plant's first mode from its own linearisation and its tube's
    static gain 1 / (force factor K) (independent of the rig's data and of the estimator)."""
    prior = prior_of(plant, elements)
    return {key: prior[key] for key in ESTIMATE_KEYS}


def estimator_for(robot: Robot, *, elements: int, decimation: int = 50,
                  tube_decimation: int = 50,
                  forgetting_factor: float = 0.995, excitation_threshold: float = 5e-5,
                  sample_rate_hz: Optional[float] = None,
                  latency_periods: Optional[int] = None) -> _core.ModeEstimator:
    """A ModeEstimator at ``robot``'s sensor rate and latency with its model as the prior, the
    monitor told the sensors' noise (sqrt(sigma^2 + quantum^2 / 12))."""
    rate = robot.sensors.sample_rate_hz if sample_rate_hz is None else sample_rate_hz
    latency = robot.sensors.latency_periods if latency_periods is None else latency_periods
    decimation = check_integer("decimation", decimation, low=1, high=1000)
    tube_decimation = check_integer("tube_decimation", tube_decimation, low=1, high=1000)
    position_scale = 1e-6
    noise = float(np.sqrt(robot.sensors.noise_std_m ** 2 + robot.sensors.quantum_m ** 2 / 12))
    prior = prior_of(robot, elements)
    return _core.ModeEstimator(
        sample_period=1.0 / rate, decimation=decimation, tube_decimation=tube_decimation,
        latency_periods=int(latency),
        forgetting_factor=forgetting_factor, excitation_threshold=float(excitation_threshold),
        sensor_noise=noise, position_scale=position_scale, voltage_scale=10.0,
        first_mode_hz=prior["first_mode_hz"],
        first_mode_damping_ratio=prior["first_mode_damping_ratio"],
        static_gain=prior["static_gain_m_per_v"],
        tube_frequency_hz=prior["tube_frequency_hz"],
        tube_damping_ratio=prior["tube_damping_ratio"])


def excitation_reference(duration: float, *, amplitude_um: float = 2.0,
                         band_hz: Sequence[float] = (5.0, 60.0), spacing_hz: float = 1.0,
                         offset_um: float = 0.0, seed: int = 0,
                         base: Optional[_core.Trajectory] = None) -> _core.Trajectory:
    """The reference with a multisine added (random phases, seeded; lines every ``spacing_hz``
    in ``band_hz``; peak ``amplitude_um``), x axis, on ``base`` (None: the constant
    ``offset_um``). Sampled at 2 kHz, cubic between samples."""
    duration = check_number("duration", duration, "s", low=0.0, low_open=True)
    amplitude_um = check_number("amplitude_um", amplitude_um, "µm", low=0.0)
    low, high = (check_number("band_hz", value, "Hz", low=0.0, low_open=True)
                 for value in band_hz)
    if not high > low:
        raise ValueError(f"band_hz = {tuple(band_hz)} is invalid: the upper edge must exceed "
                         "the lower")
    times = np.arange(0.0, duration + 1e-3, 5e-4)
    lines = np.arange(low, high + 1e-9, check_number("spacing_hz", spacing_hz, "Hz", low=0.0,
                                                      low_open=True))
    phases = np.random.default_rng(seed).uniform(0.0, 2 * np.pi, lines.size)
    signal = np.sin(2 * np.pi * np.outer(times, lines) + phases).sum(axis=1)
    signal *= amplitude_um * 1e-6 / max(np.abs(signal).max(), 1e-300)
    # Faded in over 0.1 s: the loop starts at rest.
    signal *= np.clip(times / 0.1, 0.0, 1.0)
    if base is None:
        x = offset_um * 1e-6 + signal
    else:
        x = np.asarray(base.positions(times))[:, 0] + signal
    return _core.Trajectory.from_samples(times, np.column_stack([x, np.zeros_like(x)]),
                                         _core.Interpolation.CUBIC)


@dataclass
class EstimationRun:
    """The estimates against time (after every estimator update) with the reference."""

    time_s: np.ndarray
    history: dict
    truth: List[dict]  # per segment (a drifting plant has several)
    segment_starts_s: List[float]
    prior: dict
    final: dict
    controller: str
    log: dict = field(repr=False, default_factory=dict)

    def errors(self) -> dict:
        """The final estimates' relative errors against the last segment's truth."""
        truth = self.truth[-1]
        return {key: self.final[key] / truth[key] - 1.0 for key in ESTIMATE_KEYS}

    def convergence_time_s(self, tolerances: dict) -> dict:
        """Per estimate, the first time after which it stays within ``tolerances`` (relative)
        of the last segment's truth; None if it never settles there."""
        truth = self.truth[-1]
        start = self.segment_starts_s[-1]
        result = {}
        for key in ESTIMATE_KEYS:
            inside = np.abs(self.history[key] / truth[key] - 1.0) <= tolerances[key]
            inside &= self.time_s >= start
            outside = np.nonzero(~inside & (self.time_s >= start))[0]
            if inside.size and inside[-1]:
                result[key] = float(self.time_s[outside[-1] + 1] if outside.size else start)
            else:
                result[key] = None
        return result

    def out_of_band_from_s(self) -> Optional[float]:
        """The first time the estimator flagged its data out of band (None: never)."""
        flagged = (np.asarray(self.history["status"]).astype(np.int64) &
                   _core.ESTIMATOR_STATUS_BITS["out_of_band"]) != 0
        return float(self.time_s[np.argmax(flagged)]) if flagged.any() else None

    def refusal(self) -> Optional[str]:
        """Why the estimate cannot be trusted, or None. The estimator holds both models while
        the deflection's power lies mostly above the mode model's band (status bit
        ``out_of_band``): the loop is then out of its linear range (an oscillation above the
        blocks' Nyquist rate, a higher mode destabilised by the law), and the updates before
        the flag rose were already taken on such data, so once flagged the run's estimate is
        refused as a whole."""
        start = self.out_of_band_from_s()
        if start is None:
            return None
        share = float(np.max(self.history["out_of_band_share"]))
        return (f"the estimate cannot be trusted: from t = {start:.3f} s the tip's deflection "
                f"had up to {100 * share:.0f} % of its power above the mode model's band (limit "
                "50 %; status bit out_of_band), i.e. the loop oscillated out of its linear range "
                f"under the {self.controller} law (a higher mode destabilised, the voltage "
                "saturating); estimate beside a law that is stable on this plant (collocated)")

    def summary(self, tolerances: Optional[dict] = None) -> dict:
        tolerances = tolerances or DEFAULT_TOLERANCES
        out = {"controller": self.controller,
               "first_mode_hz": self.final["first_mode_hz"],
               "first_mode_hz_standard_error": self.final["first_mode_hz_standard_error"],
               "first_mode_damping_ratio": self.final["first_mode_damping_ratio"],
               "first_mode_damping_ratio_standard_error":
                   self.final["first_mode_damping_ratio_standard_error"],
               "static_gain_um_per_v": self.final["static_gain_m_per_v"] * 1e6,
               "static_gain_um_per_v_standard_error":
                   self.final["static_gain_m_per_v_standard_error"] * 1e6,
               "mode_updates": self.final["mode_updates"],
               "tube_updates": self.final["tube_updates"],
               "status": self.final["status"],
               "out_of_band_share": self.final["out_of_band_share"],
               "out_of_band_from_s": self.out_of_band_from_s(),
               "trusted": self.refusal() is None,
               "refusal": self.refusal(),
               "prior": {"first_mode_hz": self.prior["first_mode_hz"],
                         "first_mode_damping_ratio": self.prior["first_mode_damping_ratio"],
                         "static_gain_um_per_v": self.prior["static_gain_m_per_v"] * 1e6},
               "truth": [{"first_mode_hz": t["first_mode_hz"],
                          "first_mode_damping_ratio": t["first_mode_damping_ratio"],
                          "static_gain_um_per_v": t["static_gain_m_per_v"] * 1e6}
                         for t in self.truth],
               "segment_starts_s": list(self.segment_starts_s),
               "relative_errors": self.errors(),
               "tolerances": dict(tolerances),
               "convergence_time_s": self.convergence_time_s(tolerances)}
        return out


#: What the evaluation asks of the estimates at the end of a run (relative to the truth).
DEFAULT_TOLERANCES = {"first_mode_hz": 0.005, "first_mode_damping_ratio": 0.15,
                      "static_gain_m_per_v": 0.02}


def estimate_on_rig(robot: Optional[Robot] = None, *, plant=None, controller: str = "observer",
                    duration: float = 4.0, amplitude_um: float = 2.0,
                    band_hz: Sequence[float] = (5.0, 60.0), elements: int = 10,
                    seed: Optional[int] = None, decimation: int = 50,
                    forgetting_factor: float = 0.995,
                    excitation: bool = True) -> EstimationRun:
    """Runs the rig with ``robot`` as the controller's model around ``plant`` (a Robot, or a list
    of Robots: a plant that drifts, one segment of ``duration`` s each, the estimator carried
    over from one to the next while the rig restarts from rest), the reference a multisine of
    ``amplitude_um`` (``excitation`` False: a constant 0, nothing excites), and steps the
    estimator over the log."""
    robot = robot_or_preset(robot)
    plants = [robot] if plant is None else (list(plant) if isinstance(plant, (list, tuple))
                                            else [plant])
    elements = check_elements(elements)
    duration = check_number("duration", duration, "s", low=1.0)
    estimator = estimator_for(robot, elements=elements, decimation=decimation,
                              forgetting_factor=forgetting_factor)
    prior = prior_of(robot, elements)
    period = 1.0 / robot.sensors.sample_rate_hz
    histories, truths, starts, logs = [], [], [], []
    offset = 0.0
    for index, segment in enumerate(plants):
        reference = excitation_reference(duration, amplitude_um=amplitude_um if excitation
                                         else 0.0, band_hz=band_hz,
                                         seed=(0 if seed is None else seed) + index)
        run = run_rig("spiral", duration=duration - 0.8, reference=reference,
                      controller=controller, robot=robot, plant_robot=segment,
                      elements=elements,
                      seed=None if seed is None else seed + 17 * index)
        log = run.log
        history = estimator.run(log["voltage_V"], log["actuator_m"], log["tip_m"])
        history = {key: np.asarray(value) for key, value in history.items()}
        history["time_s"] = offset + (history["step"] + 1) * period
        histories.append(history)
        truths.append(true_values(segment, elements))
        starts.append(offset)
        logs.append(log)
        offset += float(log["t_s"][-1]) + period
    history = {key: np.concatenate([h[key] for h in histories]) for key in histories[0]}
    return EstimationRun(history["time_s"], history, truths, starts, prior,
                         dict(estimator.estimate), controller,
                         log=logs[-1])


def updated_robot(robot: Robot, estimate: dict, elements: int) -> Robot:
    """The model update from an estimate: E scaled by (f / f_model)^2, the rod's damping by
    zeta / zeta_model, K = 1 / (force factor g) (identification.model_update.initial_from_mode,
    as the FRF update starts); its controller, observer model and feedforward then believe the
    estimated plant. A part the estimator never updated (its status bit *_from_prior) is kept.
    ValueError when the estimate's data were out of the model's band (status bit out_of_band:
    EstimationRun.refusal says why)."""
    bits = _core.ESTIMATOR_STATUS_BITS
    status = int(estimate["status"])
    if status & bits["out_of_band"]:
        raise ValueError(f"estimate status = {status:#x} is refused for a model update: its "
                         "data lie out of the mode model's band (bit out_of_band, out-of-band "
                         f"share {estimate.get('out_of_band_share', float('nan')):.2f} > 0.5); "
                         "the loop left its linear range")
    mode = SimpleNamespace(frequency_hz=float(estimate["first_mode_hz"]),
                           damping_ratio=float(estimate["first_mode_damping_ratio"]),
                           static_gain_m_per_v=float(estimate["static_gain_m_per_v"]))
    values = initial_from_mode(robot, mode, elements)
    values.pop("damping")  # b: the estimator does not see it apart from K
    if status & bits["mode_from_prior"]:
        values.pop("youngs_modulus")
        values.pop("rod_damping_factor")
    if status & bits["gain_from_prior"]:
        values.pop("stiffness")
    return robot_with(robot, values) if values else robot


def plot_estimation(run: EstimationRun, path, *, title: str = "") -> None:
    """Estimates (+- 2 standard errors) against time with the truth and the prior: the first
    mode, its damping ratio, the tube's static gain, and the excitation measures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    t = run.time_s
    rows = (("first_mode_hz", "first_mode_hz_standard_error", 1.0, "first mode (Hz)"),
            ("first_mode_damping_ratio", "first_mode_damping_ratio_standard_error", 1.0,
             "damping ratio (1)"),
            ("static_gain_m_per_v", "static_gain_m_per_v_standard_error", 1e6,
             "tube static gain (µm/V)"))
    ends = run.segment_starts_s[1:] + [float(t[-1])]
    for axis, (key, error_key, scale, label) in zip(axes, rows):
        value = run.history[key] * scale
        error = run.history[error_key] * scale
        axis.plot(t, value, color="C0", label="estimate")
        axis.fill_between(t, value - 2 * error, value + 2 * error, color="C0", alpha=0.25,
                          label="+- 2 standard errors")
        for index, (start, end) in enumerate(zip(run.segment_starts_s, ends)):
            axis.hlines(run.truth[index][key] * scale, start, end, colors="k",
                        linestyles="--", label="true plant (its linearisation)"
                        if index == 0 else None)
        axis.axhline(run.prior[key] * scale, color="C3", linestyle=":",
                     label="the model's (prior)")
        axis.set_ylabel(label)
        axis.grid(True, alpha=0.3)
        truth = np.array([segment[key] for segment in run.truth]) * scale
        spread = max(np.abs(truth - run.prior[key] * scale).max(), 0.05 * abs(truth).max())
        axis.set_ylim(min(truth.min(), run.prior[key] * scale) - 0.7 * spread,
                      max(truth.max(), run.prior[key] * scale) + 0.7 * spread)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[3].semilogy(t, np.maximum(run.history["mode_excitation"], 1e-12), label="mode model")
    axes[3].semilogy(t, np.maximum(run.history["tube_excitation"], 1e-12), label="tube model")
    axes[3].set_ylabel("excitation (smallest\nregressor eigenvalue, µm²)")
    axes[3].set_xlabel("time (s)")
    axes[3].legend(fontsize=8)
    axes[3].grid(True, alpha=0.3)
    figure.suptitle(title or f"On-line estimation on the simulated rig ({run.controller} law)")
    figure.tight_layout()
    save_figure(figure, path)
    plt.close(figure)
