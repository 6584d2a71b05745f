"""The thesis's rig experiments (§6.3, x axis only) on the simulated rig: the embedded
controller (C++, the same code a real rig would run) reading simulated laser sensors and
driving the tube through a simulated A400DI, around the port-Hamiltonian fibre.

Scenarios: a 4 µm setpoint (Fig. 32), a 6 µm setpoint with a push that takes the tip to about
-21 µm (Fig. 33), and a time-varying trajectory (Fig. 34). SI inside; µm in names and plots.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from .. import _core
from ..checks import (
    MAX_SEED,
    check_integer,
    check_number,
    check_samples,
    describe_rate,
    warn_validity,
)
from ..controllers import check_elements, controller_named
from ..io import save_figure
from ..robot import Robot, robot_or_preset
from .scan import run_spiral_reference

__all__ = ["LOG_BYTES_PER_SAMPLE", "RIG_SCENARIOS", "RigRun", "plot_rig", "rig_metrics",
           "rig_samples", "run_rig"]

#: The embedded controller's fault bits (EmbeddedStatus::kFaultMask, every bit but the
#: saturation's; their names: _core.STATUS_BITS).
FAULT_BITS = _core.FAULT_MASK

#: The rig's scenarios (``phrod rig KIND``).
RIG_SCENARIOS = ("step", "push", "track", "spiral")
#: Each scenario's duration when none is given, s (spiral: the scan's; 0.8 s of lead-in and
#: settling are added).
DEFAULT_DURATIONS = {"step": 3.0, "push": 4.0, "track": 20.0, "spiral": 1.0}
#: Memory of one logged sample: 8 columns of doubles read back into numpy, and the CSV line
#: (about 100 characters) the log keeps on disk.
LOG_BYTES_PER_SAMPLE = 8 * 8 + 100


def rig_samples(kind: str, duration: Optional[float], sample_rate_hz: float) -> int:
    """The samples a rig run logs, refused (ValueError, phrod.checks.check_samples) when the
    run would not fit; ``duration`` None: the scenario's own."""
    duration = DEFAULT_DURATIONS[kind] if duration is None else duration
    total = duration + (0.8 if kind == "spiral" else 0.0)
    return check_samples(f"duration = {duration:g} s at {describe_rate(sample_rate_hz)}",
                         total * sample_rate_hz + 1, bytes_per_sample=LOG_BYTES_PER_SAMPLE)


@dataclass
class RigRun:
    kind: str
    gains: tuple
    log: dict
    statistics: object
    wall_time_s: float
    settle_from: float
    controller: str = "ida-pbc"
    desired: Optional[np.ndarray] = None  # spiral: the desired tip x at each logged sample's time
    scan_window: tuple = (0.0, 0.0)

    @property
    def realtime_factor(self) -> float:
        return float(self.log["t_s"][-1] / self.wall_time_s) if self.wall_time_s else float("inf")


def run_rig(kind: str, *, duration: Optional[float] = None, gains=None,
            elements: int = 20, sample_rate_hz: Optional[float] = None,
            noise_um: Optional[float] = None,
            latency_periods: Optional[int] = None, target_um: Optional[float] = None,
            push_force_un: float = -0.6, push_start: float = 1.5, push_duration: float = 0.1,
            amplitude_um: float = 4.0, frequency_hz: float = 0.1, seed: Optional[int] = None,
            log_path=None, plant: str = "fiber", controller: str = "ida-pbc",
            ease: float = 0.1, feedforward: bool = True,
            voltage_limit: Optional[float] = None,
            robot: Optional[Robot] = None, compensate: Optional[bool] = None,
            compensation_model: Optional[_core.TubeNonlinearityParams] = None,
            plant_robot: Optional[Robot] = None,
            reference: Optional[_core.Trajectory] = None) -> RigRun:
    """Runs one rig scenario (``step``, ``push``, ``track`` or ``spiral``: the x component of
    the thesis spiral over ``duration`` s, default 1, with ``ease`` and reference shaping as in
    phrod.scenarios.scan.run_spiral) and returns its log as arrays. ``gains`` None: the
    controller's. ``voltage_limit``: the tube's and the amplifier's +- limit, V (200: the
    A400DI; the thesis spiral's 10 µm needs 208 V static, so it saturates there).

    ``robot`` (default: the fibre preset) gives the plant (its rod on its tube), the model the
    controller believes in, the sensors (rate, noise, quantisation, latency, range, seed) and
    the amplifier (gain; its output limits, unless ``voltage_limit`` is given); the arguments
    ``sample_rate_hz``, ``noise_um``, ``latency_periods``, ``seed`` and ``voltage_limit``
    (the tube's limit, default the robot's ``actuator.voltage_limit_v``) override it.

    The robot's tube nonlinearity ([actuator.hysteresis], [actuator.creep]) and amplifier
    dynamics are the rig's; ``compensate`` (default: the robot's
    ``controller.compensate_actuator``) makes the embedded controller invert
    ``compensation_model`` (default: the robot's own tube map).

    ``plant_robot`` (default: ``robot``) is the true plant the rig simulates: its rod, tube,
    tube nonlinearity and amplifier; the controller, the feedforward and the sensors stay
    ``robot``'s (what the model believes). ``reference`` (spiral only): the reference given to
    the controller instead of the shaped one (iterative learning control feeds its learned
    reference here); the desired path and the scan window stay the spiral's."""
    robot = robot_or_preset(robot)
    plant_robot = robot if plant_robot is None else plant_robot
    sample_rate_hz = robot.sensors.sample_rate_hz if sample_rate_hz is None else sample_rate_hz
    sample_rate_hz = check_number("sample_rate_hz", sample_rate_hz, "Hz", low=0.0,
                                  low_open=True)
    latency_periods = (robot.sensors.latency_periods if latency_periods is None
                       else latency_periods)
    seed = (robot.sensors.seed if seed is None else
            check_integer("seed", seed, low=0, high=MAX_SEED - 1))

    if kind not in RIG_SCENARIOS:
        raise ValueError(f"rig scenario {kind!r} is unknown: use step, push, track or spiral")
    if reference is not None and (kind != "spiral" or
                                  not isinstance(reference, _core.Trajectory)):
        raise ValueError(f"reference = {reference!r} is invalid for the {kind} scenario: only "
                         "the spiral takes a reference, a phrod._core.Trajectory")
    # Every argument checked whatever the scenario (one check per argument, as scan's), and
    # the log's size, before any work.
    elements = check_elements(elements)
    if duration is not None:
        duration = check_number("duration", duration, "s", low=0.0, low_open=True)
    ease = check_number("ease", ease, low=0.0, high=0.5, high_open=True)
    check_number("push_force_un", push_force_un, "µN")
    for name, value, unit in (("push_start", push_start, "s"),
                              ("push_duration", push_duration, "s"),
                              ("amplitude_um", amplitude_um, "µm")):
        check_number(name, value, unit, low=0.0)
    if target_um is not None:
        check_number("target_um", target_um, "µm")
    if noise_um is not None:
        check_number("noise_um", noise_um, "µm", low=0.0)
    rig_samples(kind, duration, sample_rate_hz)
    if voltage_limit is not None:
        voltage_limit = check_number("voltage_limit", voltage_limit, "V", low=0.0,
                                     low_open=True)
        if voltage_limit > robot.actuator.voltage_limit_v:
            warn_validity(f"voltage_limit = {voltage_limit:g} V is beyond the tube's rated "
                          f"{robot.actuator.voltage_limit_v:g} V (actuator.voltage_limit_v): "
                          "the linear tube model does not hold there")
    law = controller_named(controller)
    gains = robot.gains_for(controller, gains)
    kt, bt = gains
    name = controller
    if compensation_model is not None and compensate is None:
        compensate = True
    if compensate and compensation_model is not None:
        controller = robot.embedded_config(name, gains, sample_rate_hz=sample_rate_hz,
                                           latency_periods=latency_periods, elements=elements,
                                           compensate=False)
        controller.compensation = compensation_model
    else:
        controller = robot.embedded_config(name, gains, sample_rate_hz=sample_rate_hz,
                                           latency_periods=latency_periods, elements=elements,
                                           compensate=compensate)
    limits = plant_robot.actuator.amplifier
    output = (limits.output_min_v, limits.output_max_v)
    if voltage_limit is None:
        voltage_limit = robot.actuator.voltage_limit_v
    else:
        output = (-float(voltage_limit), float(voltage_limit))
    controller.voltage_min, controller.voltage_max = -float(voltage_limit), float(voltage_limit)
    amplifier = plant_robot.amplifier_model()
    amplifier.output_min, amplifier.output_max = output
    desired_trajectory = None
    sensors = []
    for k, which in enumerate(("tip", "actuator")):
        sensor = robot.sensor_model(which)
        sensor.latency_periods = int(latency_periods)
        sensor.seed = int(seed) + k
        if noise_um is not None:
            sensor.noise_std = noise_um * 1e-6
        sensors.append(sensor)
    disturbance = _core.Disturbance()
    # None means the scenario's own duration; anything else must be a real duration (0 used to
    # run the default silently; checked above).
    check_number("frequency_hz", frequency_hz, "Hz", low=0.0, low_open=True)
    if duration is None:
        duration = DEFAULT_DURATIONS[kind]
    if kind == "step":
        target = _core.Trajectory.setpoint([(4.0 if target_um is None else target_um) * 1e-6,
                                            0.0])
        settle_from = 0.8 * duration
    elif kind == "push":
        target = _core.Trajectory.setpoint([(6.0 if target_um is None else target_um) * 1e-6,
                                            0.0])
        disturbance = _core.Disturbance(start=push_start, duration=push_duration,
                                        force=push_force_un * 1e-6)
        settle_from = 0.8 * duration
    elif kind == "spiral":
        scan_duration = duration
        given = reference
        reference, desired_trajectory, window = run_spiral_reference(
            scan_duration, feedback=law.feedback, gains=gains, ease=ease,
            feedforward=feedforward and given is None, robot=robot)
        target = reference if given is None else given
        duration = window[1] + 0.3
        settle_from = window[0]
    else:
        times = np.linspace(0.0, duration, max(200, int(duration * 50)) + 1)
        x = amplitude_um * 1e-6 * np.sin(2 * np.pi * frequency_hz * times)
        target = _core.Trajectory.from_samples(times, np.column_stack([x, np.zeros_like(x)]),
                                               _core.Interpolation.CUBIC)
        settle_from = min(2.0, 0.2 * duration)
    with tempfile.TemporaryDirectory() as scratch:
        path = Path(log_path) if log_path else Path(scratch) / "rig.csv"
        started = time.perf_counter()
        common = dict(target=target, duration=duration, controller=controller,
                      tip_sensor=sensors[0], actuator_sensor=sensors[1],
                      disturbance=disturbance, log_path=str(path), amplifier=amplifier,
                      tube=plant_robot.tube_nonlinearity())
        if plant == "fiber":
            statistics = _core.run_fiber_rig(elements=elements, rod=plant_robot.rod_params(),
                                             piezo=plant_robot.piezo_params(), **common)
        elif plant == "rigid":
            statistics = _core.run_rigid_fiber_rig(piezo=plant_robot.piezo_params(), **common)
        else:
            raise ValueError(f"plant = {plant!r} is invalid: use 'fiber' or 'rigid'")
        wall = time.perf_counter() - started
        log = {key: np.asarray(value) for key, value in _core.read_sample_log(str(path)).items()}
    run = RigRun(kind, (float(kt), float(bt)), log, statistics, wall, settle_from, name)
    if desired_trajectory is not None:
        # The logged tip is the sample of latency_periods earlier: judge it against the path then.
        when = log["t_s"] - latency_periods / sample_rate_hz
        run.desired = np.asarray(desired_trajectory.positions(np.maximum(when, 0.0)))[:, 0]
        run.scan_window = window
    return run


#: What each metric of rig_metrics is, for reports.
METRIC_MEANINGS = {
    "final_error_um": "|mean tip - target| after settling; track: the RMS error there",
    "max_abs_error_um": "max |tip - target| after settling, t >= settle_from_s",
    "max_excursion_um": "max |tip - target| over the whole run, the step and push included",
    "settle_from_s": "where 'after settling' starts",
    "lowest_tip_um": "the lowest tip position measured",
    "noise_std_um": "std of the error after settling, its mean removed",
}


def rig_metrics(run: RigRun) -> dict:
    """final_error_um: |mean tip - target| after ``settle_from`` (setpoints) or the RMS error
    there (track); max_abs_error_um: max |tip - target| after ``settle_from`` (the settled
    error: a push before it is not in it); max_excursion_um: max |tip - target| over the whole
    run (the step's start and the push included: Fig. 33's 27 µm); settle_from_s; overruns.
    METRIC_MEANINGS says what each is."""
    log = run.log
    if run.kind == "spiral":
        radius = 10e-6
        during = (log["t_s"] >= run.scan_window[0]) & (log["t_s"] <= run.scan_window[1])
        error = log["tip_m"][during] - run.desired[during]
        faults = int(run.statistics.status_union) & FAULT_BITS
        return {"max_error_um": float(np.max(np.abs(error))) * 1e6,
                "saturated": bool(int(run.statistics.status_union) & 0x1),
                "rms_error_um": float(np.sqrt(np.mean(error ** 2))) * 1e6,
                "max_error_fraction": float(np.max(np.abs(error))) / radius,
                "overruns": int(run.statistics.overruns), "ticks": int(run.statistics.ticks),
                "faults": faults, "realtime_factor": run.realtime_factor}
    error = log["tip_m"] - log["target_m"]
    after = log["t_s"] >= run.settle_from
    if run.kind == "track":
        final = float(np.sqrt(np.mean(error[after] ** 2)))
    else:
        final = float(abs(np.mean(error[after])))
    faults = int(run.statistics.status_union) & FAULT_BITS
    return {"final_error_um": final * 1e6,
            "max_abs_error_um": float(np.max(np.abs(error[after]))) * 1e6,
            "max_excursion_um": float(np.max(np.abs(error))) * 1e6,
            "settle_from_s": float(run.settle_from),
            "lowest_tip_um": float(np.min(log["tip_m"])) * 1e6,
            "noise_std_um": float(np.std(error[after] - np.mean(error[after]))) * 1e6,
            "overruns": int(run.statistics.overruns), "ticks": int(run.statistics.ticks),
            "faults": faults, "realtime_factor": run.realtime_factor}


def plot_rig(run: RigRun, path, *, title: str = "") -> None:
    """Thesis Figs. 32-34: desired against measured tip position, and the error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = run.log
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True,
                                         constrained_layout=True,
                                         gridspec_kw={"height_ratios": [2, 1]})
    top.plot(log["t_s"], log["target_m"] * 1e6, "--", color="0.3",
             label="reference given to the controller" if run.desired is not None else "desired p*")
    if run.desired is not None:
        top.plot(log["t_s"], run.desired * 1e6, ":", color="k", label="desired path")
    top.plot(log["t_s"], log["tip_m"] * 1e6, "-", color="C0", linewidth=0.8,
             label="tip (measured)")
    top.plot(log["t_s"], log["actuator_m"] * 1e6, "-", color="C1", linewidth=0.6, alpha=0.7,
             label="tube (measured)")
    top.set_ylabel("x (µm)")
    top.grid(True, alpha=0.3)
    top.legend(loc="best", fontsize=8)
    reference = run.desired if run.desired is not None else log["target_m"]
    bottom.plot(log["t_s"], (log["tip_m"] - reference) * 1e6, color="C3", linewidth=0.6)
    bottom.set_ylabel("error (µm)")
    bottom.set_xlabel("time (s)")
    bottom.grid(True, alpha=0.3)
    kt, bt = run.gains
    figure.suptitle(title or f"simulated rig, {run.kind}, {run.controller}: Kt = {kt:g} N/m, "
                    f"bt = {bt:g} N s/m, 10 kHz, sensor noise and latency")
    save_figure(figure, path)
    plt.close(figure)
