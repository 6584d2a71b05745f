"""Closed-loop scans of the fibre's tip: a setpoint (thesis Fig. 27) and the spiral (Figs. 28/29).

The simulation is the C++ closed loop (rod + tube + eq. 61); this module builds the
trajectories, runs it, and computes the metrics, the CSV time series and the figures.
SI inside; µm only in the metrics' names, the CSV columns and the plots.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from . import _core
from .io import atomic_write_text, save_figure
from .stability import make_loop, nominal_observer_model

__all__ = [
    "COLLOCATED_GAINS",
    "CONTROLLERS",
    "DEFAULT_GAINS",
    "OBSERVER_GAINS",
    "THESIS_GAINS",
    "ScanRun",
    "eased_progress",
    "plot_scan",
    "run_setpoint",
    "run_spiral",
    "run_spiral_reference",
    "setpoint_metrics",
    "tracking_metrics",
    "write_csv",
]

#: Kt (N/m), bt (N s/m) used by default: stable on this plant with the tip feedback of eq. (61)
#: (docs/validation.md: gain map, settling 0.52 s).
DEFAULT_GAINS = (1.0, 0.1)
#: The thesis's simulation gains (§6.2): unstable on this plant with tip feedback.
THESIS_GAINS = (50.0, 1.0)
#: Gains of the collocated variant (p -> p_pzt in eq. 61; passive, stable for any gains).
COLLOCATED_GAINS = (50.0, 1.0)
#: Gains of the observer law's collocated part (its modal gain: stability.MODAL_GAIN).
OBSERVER_GAINS = (50.0, 1.0)
#: Controller name to (fed-back position, default gains).
# Largest Radau step in closed-loop scans, s: 1/6 of the fibre's first-mode period (30 Hz).
RADAU_MAX_STEP = 5e-3

CONTROLLERS = {"ida-pbc": ("tip", DEFAULT_GAINS), "collocated": ("actuator", COLLOCATED_GAINS),
               "observer": ("observer", OBSERVER_GAINS)}

INTERPOLATIONS = {"hold": _core.Interpolation.HOLD, "linear": _core.Interpolation.LINEAR,
                  "cubic": _core.Interpolation.CUBIC}
TIMINGS = {"angular": _core.SpiralTiming.CONSTANT_ANGULAR_VELOCITY,
           "linear": _core.SpiralTiming.CONSTANT_LINEAR_VELOCITY}


@dataclass
class ScanRun:
    """One closed-loop run, SI units; arrays over the output times (T,) or (T, 2)."""

    kind: str
    gains: tuple
    feedback: str
    elements: int
    time: np.ndarray
    tip: np.ndarray
    target: np.ndarray
    actuator_position: np.ndarray
    actuator_velocity: np.ndarray
    voltage: np.ndarray
    energy: np.ndarray
    desired_energy: np.ndarray
    dissipated: np.ndarray
    supplied: np.ndarray
    wall_time_s: float
    steps: int
    trajectory_points: Optional[np.ndarray] = None
    trajectory_end: float = 0.0
    stats: dict = field(default_factory=dict)
    reference: Optional[np.ndarray] = None  # what the loop was given (the shaped r, or p*)
    trajectory_start: float = 0.0

    @property
    def realtime_factor(self) -> float:
        return float(self.time[-1] / self.wall_time_s) if self.wall_time_s > 0 else float("inf")

    @property
    def error(self) -> np.ndarray:
        """|p - p*| per output, m."""
        return np.linalg.norm(self.tip - self.target, axis=1)


def _run(kind: str, trajectory: _core.Trajectory, duration: float, *, gains, feedback: str,
         elements: int, integrator: str, rtol: float, output_dt: float,
         trajectory_end: float, points=None, desired: Optional[_core.Trajectory] = None,
         trajectory_start: float = 0.0, plant_rod: Optional[_core.RodParams] = None,
         plant_piezo: Optional[_core.PiezoParams] = None,
         modal_gain: Optional[float] = None) -> ScanRun:
    kt, bt = gains
    # The controller always believes in the nominal tube (Table 7) and, with the observer, in
    # the nominal fibre; the plant may differ.
    model = nominal_observer_model(elements) if feedback == "observer" else None
    loop = make_loop(kt, bt, elements=elements, feedback=feedback, rod=plant_rod,
                     piezo=plant_piezo, controller_piezo=_core.PiezoParams.pt230_94(),
                     observer_model=model,
                     **({} if modal_gain is None else {"modal_gain": modal_gain}))
    # Radau's filtered error estimate lets it step over the lightly excited first bending mode
    # (30 Hz) of a scan and damp it numerically (3 s eased spiral: 0.099 µm tracking error
    # against 0.0031 µm converged, measured): its step is capped at 1/6 of that mode's period.
    max_step = RADAU_MAX_STEP if integrator == "radau" else 0.0
    result = _core.simulate_closed_loop(loop, trajectory, duration, output_dt=output_dt,
                                        integrator=integrator, rtol=rtol, max_step=max_step)
    # With reference shaping the loop follows r(t); the tip is judged against the desired path.
    target = np.asarray(result.target) if desired is None else \
        np.asarray(desired.positions(np.asarray(result.time)))
    return ScanRun(
        kind=kind, gains=(float(kt), float(bt)), feedback=feedback, elements=elements,
        time=np.asarray(result.time), tip=np.asarray(result.tip),
        target=target, reference=np.asarray(result.target),
        actuator_position=np.asarray(result.actuator_position),
        actuator_velocity=np.asarray(result.actuator_velocity),
        voltage=np.asarray(result.voltage), energy=np.asarray(result.energy),
        desired_energy=np.asarray(result.desired_energy),
        dissipated=np.asarray(result.dissipated), supplied=np.asarray(result.supplied),
        wall_time_s=float(result.wall_time_s), steps=int(result.steps),
        trajectory_points=points, trajectory_end=trajectory_end, stats=dict(result.stats),
        trajectory_start=trajectory_start)


def run_setpoint(target: Sequence[float], duration: float = 3.0, *, gains=DEFAULT_GAINS,
                 feedback: str = "tip", elements: int = 20, integrator: str = "radau",
                 rtol: float = 1e-6, output_dt: float = 1e-3) -> ScanRun:
    """A step of p* from the origin to ``target`` (m, (x, y)) at t = 0 (thesis Fig. 27)."""
    target = np.asarray(target, dtype=float)
    return _run("setpoint", _core.Trajectory.setpoint(target), duration, gains=gains,
                feedback=feedback, elements=elements, integrator=integrator, rtol=rtol,
                output_dt=output_dt, trajectory_end=0.0)


def run_spiral(final_point: Sequence[float] = (0.0, 10e-6), *, points: int = 100,
               turns: float = 3.0, duration: float = 30.0, settle: float = 2.0,
               timing: str = "angular", interpolation: str = "cubic", gains=DEFAULT_GAINS,
               feedback: str = "tip", elements: int = 20, integrator: str = "radau",
               rtol: float = 1e-6, output_dt: float = 1e-3, feedforward: bool = False,
               lead_in: float = 0.5, plant_rod: Optional[_core.RodParams] = None,
               plant_piezo: Optional[_core.PiezoParams] = None, ease: float = 0.0,
               modal_gain: Optional[float] = None, shaper: Optional[str] = None) -> ScanRun:
    """The Archimedean spiral of thesis §6.2 (default [0, 10] µm, 100 points, 3 turns) over
    ``duration`` s, then ``settle`` s holding the final point.

    With ``feedforward`` the loop is given the reference shaped by inverting its linearised
    tip transfer (phrod.feedforward; the spiral then starts after ``lead_in`` s at rest, during
    which the shaped reference may already move), and the tip is judged against the spiral.
    ``plant_rod``/``plant_piezo`` replace the plant while the controller and the feedforward keep
    the nominal model (robustness).

    ``ease`` (0 <= ease < 0.5): the same path (the thesis's spiral through its points) with a
    smooth start and end: the progress along it is time-warped so that its speed ramps up over
    the first ``ease`` of the duration and down over the last (raised-cosine speed profile, so
    speed and acceleration are zero at both ends); 0 keeps the thesis's timing (abrupt start and
    stop).

    ``shaper`` ("zv" or "zvd", instead of ``feedforward``): the loop is given the path
    convolved with a zero-vibration input shaper at its own first mode (frequency and damping
    from the nominal loop's eigenvalues); the tip is judged against the path delayed by the
    shaper's mean delay sum A_i t_i (a scan's timing is known, so a pure delay costs nothing)."""
    if shaper is not None:
        return _run_input_shaped(final_point, points=points, turns=turns, duration=duration,
                                 settle=settle, timing=timing, interpolation=interpolation,
                                 gains=gains, feedback=feedback, elements=elements,
                                 integrator=integrator, rtol=rtol, output_dt=output_dt,
                                 plant_rod=plant_rod, plant_piezo=plant_piezo, ease=ease,
                                 modal_gain=modal_gain, shaper=shaper)
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation = {interpolation!r} is invalid: use one of "
                         f"{sorted(INTERPOLATIONS)}")
    if timing not in TIMINGS:
        raise ValueError(f"timing = {timing!r} is invalid: use one of {sorted(TIMINGS)}")
    if not settle >= 0:
        raise ValueError(f"settle = {settle} s is invalid: must be >= 0")
    options = _core.SpiralOptions(final_point=np.asarray(final_point, dtype=float),
                                  points=points, turns=turns, duration=duration,
                                  timing=TIMINGS[timing],
                                  interpolation=INTERPOLATIONS[interpolation])
    if not 0.0 <= ease < 0.5:
        raise ValueError(f"ease = {ease} is invalid: must lie in [0, 0.5)")
    if ease > 0.0:
        options.start_time = lead_in if feedforward else 0.0
        spiral = _core.Trajectory.spiral(options)
        start = options.start_time
        total = start + duration + settle
        times = np.arange(0.0, total + 0.5 * output_dt, output_dt)
        warped = start + duration * eased_progress((times - start) / duration, ease)
        desired = _core.Trajectory.from_samples(times, np.asarray(spiral.positions(warped)),
                                                _core.Interpolation.CUBIC)
        return _shaped_or_direct(desired, np.asarray(spiral.points), times, start, duration,
                                 total, gains=gains, feedback=feedback, elements=elements,
                                 integrator=integrator, rtol=rtol, output_dt=output_dt,
                                 feedforward=feedforward, plant_rod=plant_rod,
                                 plant_piezo=plant_piezo, modal_gain=modal_gain)
    if not feedforward:
        trajectory = _core.Trajectory.spiral(options)
        return _run("spiral", trajectory, duration + settle, gains=gains, feedback=feedback,
                    elements=elements, integrator=integrator, rtol=rtol, output_dt=output_dt,
                    trajectory_end=duration, points=np.asarray(trajectory.points),
                    plant_rod=plant_rod, plant_piezo=plant_piezo)
    from .feedforward import shaped_reference

    if not lead_in >= 0:
        raise ValueError(f"lead_in = {lead_in} s is invalid: must be >= 0")
    options.start_time = lead_in
    desired = _core.Trajectory.spiral(options)
    total = lead_in + duration + settle
    times = np.arange(0.0, total + 0.5 * output_dt, output_dt)
    # The linearisation for the inversion uses a coarser rod (10 elements): the bending modes
    # it must respect are converged there (docs/validation.md) and it is 8x cheaper.
    linear = make_loop(gains[0], gains[1], elements=min(elements, 10), feedback=feedback)
    reference = shaped_reference(linear, times, np.asarray(desired.positions(times)))
    shaped = _core.Trajectory.from_samples(times, reference, _core.Interpolation.CUBIC)
    return _run("spiral", shaped, total, gains=gains, feedback=feedback, elements=elements,
                integrator=integrator, rtol=rtol, output_dt=output_dt,
                trajectory_end=lead_in + duration, points=np.asarray(desired.points),
                desired=desired, trajectory_start=lead_in, plant_rod=plant_rod,
                plant_piezo=plant_piezo)


def _run_input_shaped(final_point, *, points, turns, duration, settle, timing, interpolation,
                      gains, feedback, elements, integrator, rtol, output_dt, plant_rod,
                      plant_piezo, ease, modal_gain, shaper) -> ScanRun:
    from .feedforward import apply_shaper, first_mode, input_shaper

    if interpolation not in INTERPOLATIONS or timing not in TIMINGS:
        raise ValueError("interpolation or timing is invalid: see run_spiral")
    if not 0.0 <= ease < 0.5:
        raise ValueError(f"ease = {ease} is invalid: must lie in [0, 0.5)")
    options = _core.SpiralOptions(final_point=np.asarray(final_point, dtype=float),
                                  points=points, turns=turns, duration=duration,
                                  timing=TIMINGS[timing],
                                  interpolation=INTERPOLATIONS[interpolation])
    spiral = _core.Trajectory.spiral(options)
    extra = {} if modal_gain is None else {"modal_gain": modal_gain}
    frequency, damping = first_mode(make_loop(gains[0], gains[1], elements=min(elements, 10),
                                              feedback=feedback, **extra))
    impulses = input_shaper(frequency, damping, shaper)
    delay = float(np.dot(*impulses))
    total = duration + settle + impulses[0][-1]
    times = np.arange(0.0, total + 0.5 * output_dt, output_dt)
    path = np.asarray(spiral.positions(duration * eased_progress(times / duration, ease)))
    reference = _core.Trajectory.from_samples(times, apply_shaper(times, path, impulses),
                                              _core.Interpolation.CUBIC)
    late = np.asarray(spiral.positions(duration * eased_progress((times - delay) / duration,
                                                                 ease)))
    desired = _core.Trajectory.from_samples(times, late, _core.Interpolation.CUBIC)
    return _run("spiral", reference, total, gains=gains, feedback=feedback, elements=elements,
                integrator=integrator, rtol=rtol, output_dt=output_dt,
                trajectory_end=delay + duration, points=np.asarray(spiral.points),
                desired=desired, trajectory_start=delay, plant_rod=plant_rod,
                plant_piezo=plant_piezo, modal_gain=modal_gain)


def eased_progress(tau: np.ndarray, ease: float) -> np.ndarray:
    """Progress s(tau) in [0, 1] for tau in [0, 1] (clipped outside) whose rate is a
    raised-cosine ramp over [0, ease] and [1 - ease, 1] and constant between; s(0) = 0,
    s(1) = 1, s' = s'' = 0 at both ends (closed form)."""
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    if ease <= 0.0:
        return tau
    peak = 1.0 / (1.0 - ease)  # the rate's plateau: its integral over [0, 1] is 1

    def ramp(x):  # integral of (1 - cos(pi x / ease)) / 2 from 0 to x, x in [0, ease]
        return 0.5 * (x - ease / np.pi * np.sin(np.pi * x / ease))

    head = np.minimum(tau, ease)
    tail = np.maximum(tau - (1.0 - ease), 0.0)
    middle = np.clip(tau - ease, 0.0, 1.0 - 2.0 * ease)
    # The tail mirrors the head: its integral from 1 - ease to tau is R(ease) - R(ease - tail).
    return peak * (ramp(head) + middle + ramp(ease) - ramp(ease - tail))


def _shaped_or_direct(desired, points, times, start, duration, total, *, gains, feedback,
                      elements, integrator, rtol, output_dt, feedforward, plant_rod,
                      plant_piezo, modal_gain):
    """Runs the loop on ``desired`` (sampled on ``times``), shaped by model inversion or not."""
    if not feedforward:
        return _run("spiral", desired, total, gains=gains, feedback=feedback, elements=elements,
                    integrator=integrator, rtol=rtol, output_dt=output_dt,
                    trajectory_end=start + duration, points=points, desired=desired,
                    trajectory_start=start, plant_rod=plant_rod, plant_piezo=plant_piezo,
                    modal_gain=modal_gain)
    from .feedforward import shaped_reference

    linear = make_loop(gains[0], gains[1], elements=min(elements, 10), feedback=feedback,
                       **({} if modal_gain is None else {"modal_gain": modal_gain}))
    reference = shaped_reference(linear, times, np.asarray(desired.positions(times)))
    shaped = _core.Trajectory.from_samples(times, reference, _core.Interpolation.CUBIC)
    return _run("spiral", shaped, total, gains=gains, feedback=feedback, elements=elements,
                integrator=integrator, rtol=rtol, output_dt=output_dt,
                trajectory_end=start + duration, points=points, desired=desired,
                trajectory_start=start, plant_rod=plant_rod, plant_piezo=plant_piezo,
                modal_gain=modal_gain)


def run_spiral_reference(duration: float, *, feedback: str, gains, ease: float = 0.1,
                         feedforward: bool = True, lead_in: float = 0.5, settle: float = 0.3,
                         output_dt: float = 1e-3, elements: int = 10):
    """The thesis spiral's reference for a rig run: (reference Trajectory the controller is
    given, desired Trajectory the tip must follow, (scan start, scan end) in s)."""
    options = _core.SpiralOptions(final_point=np.array([0.0, 10e-6]), points=100, turns=3.0,
                                  duration=duration, timing=TIMINGS["angular"],
                                  interpolation=INTERPOLATIONS["cubic"])
    options.start_time = lead_in
    spiral = _core.Trajectory.spiral(options)
    total = lead_in + duration + settle
    times = np.arange(0.0, total + 0.5 * output_dt, output_dt)
    warped = lead_in + duration * eased_progress((times - lead_in) / duration, ease)
    path = np.asarray(spiral.positions(warped))
    desired = _core.Trajectory.from_samples(times, path, _core.Interpolation.CUBIC)
    if not feedforward:
        return desired, desired, (lead_in, lead_in + duration)
    from .feedforward import shaped_reference

    linear = make_loop(gains[0], gains[1], elements=elements, feedback=feedback)
    reference = shaped_reference(linear, times, path)
    shaped = _core.Trajectory.from_samples(times, reference, _core.Interpolation.CUBIC)
    return shaped, desired, (lead_in, lead_in + duration)


def setpoint_metrics(run: ScanRun, band: float = 0.02) -> dict:
    """Final error, 2 % settling time and overshoot along the step direction."""
    target = run.target[-1]
    error = run.error
    size = np.linalg.norm(target)
    outside = np.flatnonzero(error > band * size)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == len(error) - 1:
        settling = float("inf")
    else:
        settling = float(run.time[outside[-1] + 1])
    direction = target / size if size > 0 else np.zeros(2)
    overshoot = max(0.0, float(np.max((run.tip - target) @ direction)))
    return {"final_error_um": float(error[-1] * 1e6), "settling_time_s": settling,
            "overshoot_um": overshoot * 1e6, "realtime_factor": run.realtime_factor}


def tracking_metrics(run: ScanRun) -> dict:
    """RMS and maximum error over the trajectory (t <= its end), in µm and as a fraction of
    the scan radius, and after the settling time."""
    during = (run.time >= run.trajectory_start - 1e-12) & (run.time <= run.trajectory_end + 1e-12)
    radius = float(np.max(np.linalg.norm(run.trajectory_points, axis=1))) \
        if run.trajectory_points is not None else float(np.max(np.linalg.norm(run.target, axis=1)))
    error = run.error
    rms = float(np.sqrt(np.mean(error[during] ** 2)))
    maximum = float(np.max(error[during]))
    return {"rms_error_um": rms * 1e6, "max_error_um": maximum * 1e6,
            "rms_error_fraction": rms / radius, "max_error_fraction": maximum / radius,
            "final_error_um": float(error[-1] * 1e6), "scan_radius_um": radius * 1e6,
            "realtime_factor": run.realtime_factor}


def write_csv(run: ScanRun, path) -> None:
    """The time series, units in the column names, written atomically."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["t_s", "tip_x_um", "tip_y_um", "target_x_um", "target_y_um",
                     "actuator_x_um", "actuator_y_um", "actuator_vx_um_per_s",
                     "actuator_vy_um_per_s", "voltage_x_V", "voltage_y_V", "energy_J",
                     "desired_energy_J"])
    for k in range(len(run.time)):
        writer.writerow([repr(float(run.time[k])),
                         *(repr(float(v * 1e6)) for v in run.tip[k]),
                         *(repr(float(v * 1e6)) for v in run.target[k]),
                         *(repr(float(v * 1e6)) for v in run.actuator_position[k]),
                         *(repr(float(v * 1e6)) for v in run.actuator_velocity[k]),
                         *(repr(float(v)) for v in run.voltage[k]),
                         repr(float(run.energy[k])), repr(float(run.desired_energy[k]))])
    atomic_write_text(path, buffer.getvalue())


def label_path_axes(axes, *, legend_location: str) -> None:
    """Labels, equal aspect, grid, legend and title of an x-y path plot in µm."""
    axes.set_xlabel("x (µm)")
    axes.set_ylabel("y (µm)")
    axes.set_aspect("equal", adjustable="datalim")
    axes.grid(True, alpha=0.3)
    axes.legend(loc=legend_location, fontsize=8)
    axes.set_title("x-y path")


def plot_scan(run: ScanRun, path, *, title: str = "") -> None:
    """Thesis Figs. 27-29: x and y against desired, the error, the actuator velocity, and (for
    a spiral) the x-y path over the desired points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    um = 1e6
    spiral = run.trajectory_points is not None
    figure = plt.figure(figsize=(13, 8) if spiral else (10, 8), constrained_layout=True)
    grid = figure.add_gridspec(4, 2 if spiral else 1, width_ratios=[1.6, 1] if spiral else None)
    axes_x = figure.add_subplot(grid[0, 0])
    axes_y = figure.add_subplot(grid[1, 0], sharex=axes_x)
    axes_error = figure.add_subplot(grid[2, 0], sharex=axes_x)
    axes_velocity = figure.add_subplot(grid[3, 0], sharex=axes_x)
    for axes, axis, name in ((axes_x, 0, "x"), (axes_y, 1, "y")):
        axes.plot(run.time, run.target[:, axis] * um, "--", color="0.3", label=f"desired {name}")
        axes.plot(run.time, run.tip[:, axis] * um, "-", color="C0", label=f"tip {name}")
        axes.plot(run.time, run.actuator_position[:, axis] * um, ":", color="C1",
                  label=f"tube {name}")
        axes.set_ylabel(f"{name} (µm)")
        axes.legend(loc="upper right", fontsize=8)
        axes.grid(True, alpha=0.3)
    axes_error.plot(run.time, (run.tip[:, 0] - run.target[:, 0]) * um, label="x error")
    axes_error.plot(run.time, (run.tip[:, 1] - run.target[:, 1]) * um, label="y error")
    axes_error.set_ylabel("error (µm)")
    axes_error.legend(loc="upper right", fontsize=8)
    axes_error.grid(True, alpha=0.3)
    axes_velocity.plot(run.time, run.actuator_velocity[:, 0] * um, label="q_pzt x")
    axes_velocity.plot(run.time, run.actuator_velocity[:, 1] * um, label="q_pzt y")
    axes_velocity.set_ylabel("tube velocity (µm/s)")
    axes_velocity.set_xlabel("time (s)")
    axes_velocity.legend(loc="upper right", fontsize=8)
    axes_velocity.grid(True, alpha=0.3)
    if spiral:
        path_axes = figure.add_subplot(grid[:, 1])
        path_axes.plot(run.trajectory_points[:, 0] * um, run.trajectory_points[:, 1] * um, "o",
                       color="0.5", markersize=3, label=f"{len(run.trajectory_points)} desired points")
        during = run.time <= run.trajectory_end + 1e-12
        path_axes.plot(run.target[during, 0] * um, run.target[during, 1] * um, "--",
                       color="0.3", linewidth=0.8, label="desired path")
        path_axes.plot(run.tip[:, 0] * um, run.tip[:, 1] * um, "-", color="C0", linewidth=1.0,
                       label="tip")
        label_path_axes(path_axes, legend_location="lower right")
    kt, bt = run.gains
    figure.suptitle(title or f"closed-loop {run.kind}: eq. (61), {run.feedback} feedback, "
                    f"Kt = {kt:g} N/m, bt = {bt:g} N s/m, n = {run.elements}")
    save_figure(figure, path)
    plt.close(figure)


#: The scanning variants compared by ``phrod compare-controllers``: (controller, feedforward,
#: ease). ease 0: the thesis's timing (abrupt start and stop); 0.1: the same path with a smooth
#: start and end.
VARIANTS = (("ida-pbc", False, 0.0), ("ida-pbc", True, 0.0), ("ida-pbc", True, 0.1),
            ("collocated", False, 0.0), ("collocated", True, 0.0), ("collocated", True, 0.1),
            ("observer", False, 0.0), ("observer", True, 0.0), ("observer", True, 0.1))


def compare_controllers(durations=(1.0, 3.0, 10.0, 30.0), *, elements: int = 10,
                        settle: float = 0.3, progress: bool = False, variants=VARIANTS) -> list:
    """Max and RMS tip error of the thesis spiral against its duration for every variant
    (each at its default stable gains); one row per variant and duration."""
    from tqdm import tqdm

    rows = []
    stable = {}
    cells = [(variant, duration) for variant in variants for duration in durations]
    for (controller, feedforward, ease), duration in tqdm(cells, disable=not progress,
                                                           desc="compare", unit="run"):
        feedback, gains = CONTROLLERS[controller]
        if controller not in stable:
            stable[controller] = bool(make_loop(*gains, elements=elements,
                                                feedback=feedback).stability().stable)
        name = controller + ("+feedforward" if feedforward else "") + \
            ("+smooth-end" if ease > 0 else "")
        row = {"controller": name, "duration_s": float(duration), "Kt": gains[0],
               "bt": gains[1], "stable": stable[controller]}
        run = run_spiral(duration=duration, settle=settle, gains=gains, feedback=feedback,
                         elements=elements, feedforward=feedforward, ease=ease)
        metrics = tracking_metrics(run)
        row.update(max_error_um=metrics["max_error_um"], rms_error_um=metrics["rms_error_um"],
                   max_error_fraction=metrics["max_error_fraction"],
                   realtime_factor=metrics["realtime_factor"])
        rows.append(row)
    return rows


def plot_comparison(rows: list, path) -> None:
    """Max and RMS error (% of the radius) against the scan duration, one line per variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    names = sorted({row["controller"] for row in rows}, key=[r["controller"] for r in rows].index)
    for index, name in enumerate(names):
        mine = [row for row in rows if row["controller"] == name]
        durations = [row["duration_s"] for row in mine]
        left.plot(durations, [100 * row["max_error_fraction"] for row in mine], "o-",
                  color=f"C{index}", label=name)
        right.plot(durations, [100 * row["rms_error_um"] / 10.0 for row in mine], "o-",
                   color=f"C{index}", label=name)
    for axes, label in ((left, "maximum error (% of the 10 µm radius)"),
                        (right, "RMS error (% of the 10 µm radius)")):
        axes.set_xscale("log")
        axes.set_yscale("log")
        axes.set_xlabel("spiral duration (s)")
        axes.set_ylabel(label)
        axes.axhline(2.0, color="0.5", linestyle=":", linewidth=1)
        axes.grid(True, which="both", alpha=0.3)
        axes.legend(fontsize=8)
    figure.suptitle("thesis spiral (100 points, 3 turns, 10 µm): tracking error against duration")
    save_figure(figure, path)
    plt.close(figure)
