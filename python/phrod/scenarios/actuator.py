"""The tube's nonlinear parts on the simulated rig, open loop (the actuator issue's
evaluation): a triangle of voltage for the hysteresis loop and a step held for seconds for the
creep, each without and with the compensation (the exact inverse of a believed tube model, the
same C++ code the embedded controller runs). SI inside; µm and V in names and plots.

The rig drives the tube alone (the ``rigid`` plant: the tube with a massless fibre, advanced
exactly) and reads the tube's laser sensor (noise, quantisation, one period of latency). The
compensated command is the inverse of the believed map applied to the voltage a linear tube
would need (``tube_nonlinearity_inverse_response``); without compensation it is that voltage.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .. import _core
from ..analysis.hysteresis import creep_fraction, hysteresis_metrics
from ..checks import check_samples, describe_rate
from ..io import save_figure
from ..robot import Robot, robot_or_preset

__all__ = [
    "MAX_OPEN_LOOP_SAMPLES",
    "ActuatorRun",
    "open_loop_commands",
    "plot_creep",
    "plot_hysteresis",
    "run_creep",
    "run_hysteresis",
]

#: The most samples an open-loop record may hold (1e8: 800 MB per series).
MAX_OPEN_LOOP_SAMPLES = 20_000_000


@dataclass
class ActuatorRun:
    """One open-loop experiment: the voltage asked for (what a linear tube would need), the
    electrode voltage sent, the effective voltage, the tube sensor's stroke, and its metrics."""

    kind: str
    time: np.ndarray
    command_voltage: np.ndarray
    voltage: np.ndarray
    effective_voltage: np.ndarray
    stroke: np.ndarray
    compensated: bool
    metrics: dict = field(default_factory=dict)


def _sampling(robot: Robot, duration: float) -> tuple:
    rate = robot.sensors.sample_rate_hz
    period = 1.0 / rate
    what = f"duration = {duration:g} s at {describe_rate(rate)}"
    samples = check_samples(what, round(duration / period) + 1, bytes_per_sample=8 * 8)
    if samples > MAX_OPEN_LOOP_SAMPLES:
        raise ValueError(f"{what} is {samples:.3g} samples: more than the "
                         f"{MAX_OPEN_LOOP_SAMPLES:.0e} an open-loop record may hold (shorten it)")
    return period, samples


def open_loop_commands(robot: Robot, wanted_voltage: np.ndarray, *, compensate: bool,
                       compensation_model: Optional[_core.TubeNonlinearityParams] = None
                       ) -> np.ndarray:
    """The electrode voltages for a sequence of wanted (linear-tube) voltages: the same
    sequence, or with ``compensate`` the exact inverse of ``compensation_model`` (default: the
    robot's own tube map) applied to it."""
    if not compensate:
        return np.asarray(wanted_voltage, dtype=float)
    model = compensation_model or robot.compensation_map()
    period = 1.0 / robot.sensors.sample_rate_hz
    return np.asarray(_core.tube_nonlinearity_inverse_response(model, period, wanted_voltage))


def _drive(robot: Robot, voltage: np.ndarray, period: float) -> dict:
    amplifier = robot.amplifier_model()
    limit = robot.actuator.voltage_limit_v
    record = _core.run_open_loop_rig(
        plant="rigid", piezo=robot.piezo_params(),
        commands=np.clip(voltage, -limit, limit) / amplifier.gain, sample_period=period,
        tip_sensor=robot.sensor_model("tip"), actuator_sensor=robot.sensor_model("actuator"),
        amplifier=amplifier, tube=robot.tube_nonlinearity())
    return {name: np.asarray(value) for name, value in record.items()}


def _check_positive(name: str, value: float, unit: str) -> float:
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value} {unit} is invalid: must be finite and > 0")
    return float(value)


def run_hysteresis(robot: Optional[Robot] = None, *, amplitude_v: Optional[float] = None,
                   rate_hz: float = 0.1, cycles: int = 2, compensate: bool = False,
                   compensation_model: Optional[_core.TubeNonlinearityParams] = None
                   ) -> ActuatorRun:
    """A symmetric triangle of ``amplitude_v`` (default 90 % of the robot's voltage limit, so
    that a compensated command keeps room below the limit) at ``rate_hz`` for ``cycles``
    periods, from 0 V; the metrics are those of the last period (phrod.analysis.hysteresis)
    against the wanted voltage. Default rate 0.1 Hz: the tube's own lag (first mode 26 Hz,
    damping ratio 0.85) then adds a loop of about 0.6 % of the stroke."""
    robot = robot_or_preset(robot)
    limit = robot.actuator.voltage_limit_v
    amplitude_v = 0.9 * limit if amplitude_v is None else amplitude_v
    _check_positive("amplitude_v", amplitude_v, "V")
    if amplitude_v > limit:
        raise ValueError(f"amplitude_v = {amplitude_v:g} V is invalid: must be <= the tube's "
                         f"voltage limit {limit:g} V")
    _check_positive("rate_hz", rate_hz, "Hz")
    if not (isinstance(cycles, int) and 1 <= cycles <= 1000):
        raise ValueError(f"cycles = {cycles!r} is invalid: must be an integer in [1, 1000]")
    duration = cycles / rate_hz
    period, samples = _sampling(robot, duration)
    time = np.arange(samples) * period
    # Triangle from 0 V, rising first: A (1 - 4 |frac(f t + 1/4) - 1/2|).
    wanted = amplitude_v * (1.0 - 4.0 * np.abs(np.mod(rate_hz * time + 0.25, 1.0) - 0.5))
    voltage = open_loop_commands(robot, wanted, compensate=compensate,
                                 compensation_model=compensation_model)
    record = _drive(robot, voltage, period)
    run = ActuatorRun("hysteresis", record["t_s"], wanted, record["voltage_V"],
                      record["effective_voltage_V"], record["actuator_m"], compensate)
    # The sensor's reading lags by its latency: compare it with the command of then.
    latency = robot.sensors.latency_periods
    shifted = np.concatenate([np.full(latency, wanted[0]), wanted[:len(wanted) - latency]])
    run.metrics = hysteresis_metrics(shifted, run.stroke)  # its last full cycle
    run.metrics.update(amplitude_v=float(amplitude_v), rate_hz=float(rate_hz),
                       max_voltage_v=float(np.max(np.abs(run.voltage))),
                       hysteresis_dissipation_v2=float(record["hysteresis_dissipation_V2"]))
    return run


def run_creep(robot: Optional[Robot] = None, *, step_um: float = 4.0, duration: float = 10.0,
              step_time: float = 0.01, compensate: bool = False,
              compensation_model: Optional[_core.TubeNonlinearityParams] = None
              ) -> ActuatorRun:
    """A voltage step at ``step_time`` that a linear tube would turn into ``step_um`` of static
    stroke (V = step force_factor K), held to ``duration``; ``creep_fraction`` is the drift
    from 0.1 s after the step to the end over the step."""
    robot = robot_or_preset(robot)
    if not (np.isfinite(step_um) and step_um != 0):
        raise ValueError(f"step_um = {step_um} is invalid: must be finite and non-zero")
    _check_positive("duration", duration, "s")
    if not (0 <= step_time and step_time + 0.2 < duration):
        raise ValueError(f"duration = {duration:g} s is invalid: must exceed step_time + 0.2 s "
                         f"= {step_time + 0.2:g} s")
    tube = robot.actuator
    step_voltage = step_um * 1e-6 * tube.force_factor_v_per_n * tube.stiffness_n_per_m
    if abs(step_voltage) > tube.voltage_limit_v:
        raise ValueError(f"step_um = {step_um:g} needs {step_voltage:.4g} V: beyond the tube's "
                         f"limit {tube.voltage_limit_v:g} V")
    period, samples = _sampling(robot, duration)
    time = np.arange(samples) * period
    wanted = np.where(time >= step_time, step_voltage, 0.0)
    voltage = open_loop_commands(robot, wanted, compensate=compensate,
                                 compensation_model=compensation_model)
    record = _drive(robot, voltage, period)
    run = ActuatorRun("creep", record["t_s"], wanted, record["voltage_V"],
                      record["effective_voltage_V"], record["actuator_m"], compensate)
    step = step_um * 1e-6
    run.metrics = {"creep_fraction": creep_fraction(run.time, run.stroke, step,
                                                    step_time=step_time),
                   "step_um": float(step_um), "step_voltage_v": float(step_voltage),
                   "duration_s": float(duration),
                   "final_stroke_um": float(np.nanmean(run.stroke[-50:])) * 1e6}
    return run


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_hysteresis(runs, path, *, title: str = "") -> None:
    """Stroke against the wanted voltage (the loops), for each run (last cycle bold)."""
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(7.5, 6), constrained_layout=True)
    for index, run in enumerate(runs):
        label = "compensated (inverse model)" if run.compensated else "uncompensated"
        metrics = run.metrics
        axes.plot(run.command_voltage, run.stroke * 1e6, color=f"C{index}", linewidth=0.6,
                  label=f"{label}: nonlinearity {100 * metrics['nonlinearity_error_fraction']:.2f}"
                        f" %, width {100 * metrics['hysteresis_width_fraction']:.2f} %")
    axes.set_xlabel("wanted voltage (linear tube), V")
    axes.set_ylabel("tube stroke (sensor), µm")
    axes.grid(True, alpha=0.3)
    axes.legend(loc="upper left", fontsize=8)
    axes.set_title(title or "simulated rig, open loop: the tube's hysteresis loop")
    save_figure(figure, path)
    plt.close(figure)


def plot_creep(runs, path, *, title: str = "") -> None:
    """Stroke against the time after the step (log scale), for each run."""
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(8, 5), constrained_layout=True)
    for index, run in enumerate(runs):
        after = run.time > 0.011
        label = "compensated" if run.compensated else "uncompensated"
        axes.semilogx(run.time[after] - 0.01, run.stroke[after] * 1e6, color=f"C{index}",
                      linewidth=0.7, label=f"{label}: creep "
                      f"{100 * run.metrics['creep_fraction']:.3f} % of the step")
    axes.set_xlabel("time after the step, s")
    axes.set_ylabel("tube stroke (sensor), µm")
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(loc="best", fontsize=8)
    axes.set_title(title or "simulated rig, open loop: creep after a voltage step")
    save_figure(figure, path)
    plt.close(figure)
