"""Iterative learning control over repeated frames (issue 16): the reference given to the
closed loop is learned from the measured error frame after frame,

    r_{k+1} = Q (r_k + L e_k),    e_k = d - y_k,

with d the desired tip path over the frame, y_k the tip measured in frame k, L the inverse of
the nominal model's closed-loop transfer from the reference to the tip (``"inverse"``) or a
gain with a time advance (``"lead"``), and Q a zero-phase low-pass (a Butterworth filter run
forward and backward, scipy.signal.filtfilt). The learned signal is the reference of the loop,
so this works with every law and with the actuator compensation (reference-update form).

The error evolves as e_{k+1} = Q (1 - L T) e_k + (1 - Q) d-terms (T the true loop's transfer):
it converges monotonically (in the 2-norm of the frame, for frames long against the loop's
memory) when |Q(i w) (1 - L(i w) T(i w))| < 1 at every frequency. ``IlcDesign.check`` tests
that from the model and, when given, from a measured closed-loop response, and refuses with
the frequency and the value where it fails.

Each frame starts from rest (a trial: lead-in, the frame, the settle; a real scanner returns to
the start between frames). Frames run on the simulated rig (``learn_on_rig``: the embedded
controller at the sensors' rate, noise, latency) or in the continuous simulation loop
(``learn_in_simulation``, for design). SI inside; µm in reports.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
from scipy import signal

from .. import _core
from ..analysis.linearization import tip_transfer
from ..checks import check_integer, check_number
from ..controllers import check_elements, controller_named
from ..io import save_figure
from ..robot import Robot, robot_or_preset
from .closed_loop import run_closed_loop
from .rig import rig_metrics, run_rig
from .scan import run_spiral_reference

__all__ = ["FrameResult", "IlcDesign", "LearningRun", "design_for", "learn_in_simulation",
           "learn_on_rig", "pattern_frame", "plot_learning"]

#: The ILC works on this grid, s (the rig's references are given at 1 kHz too).
FRAME_STEP = 1e-3
LEARNING_FILTERS = ("inverse", "lead")


@dataclass
class FrameResult:
    frame: int
    max_error_um: float
    rms_error_um: float
    saturated: bool = False  # the rig's output hit its voltage limit during the frame

    def as_dict(self) -> dict:
        return {"frame": self.frame, "max_error_um": self.max_error_um,
                "rms_error_um": self.rms_error_um, "saturated": self.saturated}


@dataclass
class IlcDesign:
    """The learning law on a frame of ``samples`` points ``step`` s apart: the nominal loop
    ``loop`` (its tip transfer is T_model), L (``learning`` "inverse" or "lead" with
    ``lead_gain`` and ``lead_s``), and Q (Butterworth of ``q_order`` at ``q_cutoff_hz``, run
    forward and backward: |Q| = 1 / (1 + (f / f_c)^(2 order))). ``q_cutoff_hz`` None: no Q."""

    loop: _core.ClosedLoop
    samples: int
    step: float = FRAME_STEP
    q_cutoff_hz: Optional[float] = None
    q_order: int = 2
    learning: str = "inverse"
    lead_gain: float = 1.0
    lead_s: float = 0.0

    def __post_init__(self):
        self.samples = check_integer("samples", self.samples, low=8, high=10_000_000)
        self.step = check_number("step", self.step, "s", low=0.0, low_open=True)
        if self.learning not in LEARNING_FILTERS:
            raise ValueError(f"learning = {self.learning!r} is invalid: use one of "
                             f"{LEARNING_FILTERS}")
        nyquist = 0.5 / self.step
        if self.q_cutoff_hz is not None:
            self.q_cutoff_hz = check_number("q_cutoff_hz", self.q_cutoff_hz, "Hz", low=0.0,
                                            low_open=True, high=nyquist, high_open=True)
        self.q_order = check_integer("q_order", self.q_order, low=1, high=8)
        self.lead_gain = check_number("lead_gain", self.lead_gain, low=0.0, low_open=True)
        self.lead_s = check_number("lead_s", self.lead_s, "s", low=0.0)
        # The mirrored frame (as phrod.scenarios.feedforward) and L on its FFT grid.
        self._count = 2 * self.samples - 2
        self._frequencies = np.fft.rfftfreq(self._count, d=self.step)
        self._learning = self.learning_response(self._frequencies)
        if self.q_cutoff_hz is not None:
            self._q = signal.butter(self.q_order, self.q_cutoff_hz, fs=1.0 / self.step)

    # -- the filters in the frequency domain ----------------------------------------------------

    def model_transfer(self, frequencies_hz: np.ndarray) -> np.ndarray:
        """T_model(i 2 pi f): the nominal loop's tip per reference (x axis)."""
        return tip_transfer(self.loop, np.asarray(frequencies_hz, dtype=float))

    def learning_response(self, frequencies_hz: np.ndarray) -> np.ndarray:
        """L(i 2 pi f)."""
        frequencies = np.asarray(frequencies_hz, dtype=float)
        if self.learning == "inverse":
            return 1.0 / self.model_transfer(frequencies)
        return self.lead_gain * np.exp(2j * np.pi * frequencies * self.lead_s)

    def q_magnitude(self, frequencies_hz: np.ndarray) -> np.ndarray:
        """|Q(i 2 pi f)| of the forward-backward filter (its phase is zero)."""
        frequencies = np.asarray(frequencies_hz, dtype=float)
        if self.q_cutoff_hz is None:
            return np.ones_like(frequencies)
        _, response = signal.freqz(*self._q, worN=frequencies, fs=1.0 / self.step)
        return np.abs(response) ** 2

    def contraction(self, frequencies_hz: np.ndarray, loop_transfer: np.ndarray) -> np.ndarray:
        """|Q (1 - L T)| at ``frequencies_hz`` for the loop transfer T given there."""
        return self.q_magnitude(frequencies_hz) * np.abs(
            1.0 - self.learning_response(frequencies_hz) * loop_transfer)

    def check(self, measured=None) -> dict:
        """The convergence condition |Q (1 - L T)| < 1 with T the model's (on the frame's
        frequency grid) and, when ``measured`` is given (a python-control
        FrequencyResponseData of the closed loop from the reference to the tip, rad/s, or a
        pair (frequencies Hz, complex response)), the measured one at its frequencies.
        Returns the worst values and where; raises ValueError with them when it fails."""
        report = {}
        sources = [("model", self._frequencies, self.model_transfer(self._frequencies))]
        if measured is not None:
            frequencies, values = _measured_pairs(measured)
            sources.append(("measured", frequencies, values))
        for name, frequencies, transfer in sources:
            values = self.contraction(frequencies, transfer)
            worst = int(np.argmax(values))
            report[f"{name}_contraction"] = float(values[worst])
            report[f"{name}_worst_hz"] = float(frequencies[worst])
            if not values[worst] < 1.0:
                failing = frequencies[(values >= 1.0)]
                raise ValueError(
                    f"the learning cannot converge: |Q (1 - L T)| = {values[worst]:.3g} >= 1 at "
                    f"{frequencies[worst]:.4g} Hz with the {name} closed-loop response (it fails "
                    f"from {failing.min():.4g} Hz; the model's loop differs from it there): "
                    f"lower q_cutoff_hz (now {self.q_cutoff_hz}) well below "
                    f"{failing.min():.4g} Hz or use a nearer model")
        return report

    # -- the update ---------------------------------------------------------------------------

    def q_filter(self, values: np.ndarray) -> np.ndarray:
        if self.q_cutoff_hz is None:
            return values
        return signal.filtfilt(*self._q, values, padtype="even")

    def apply_learning(self, error: np.ndarray) -> np.ndarray:
        """L e over the frame (the mirrored frame's FFT, as the reference shaping)."""
        mirrored = np.concatenate([error, error[-2:0:-1]])
        spectrum = np.fft.rfft(mirrored)
        return np.fft.irfft(spectrum * self._learning, n=self._count)[: self.samples]

    # -- the coefficients the embedded buffer takes (phrod._core.LearningBuffer, C API
    #    phrod_learning_*; include/phrod/control/learning_buffer.hpp) --------------------------

    def learning_taps(self, count: Optional[int] = None) -> tuple:
        """(taps, advance): L as the embedded buffer's FIR, (L e)[n] = sum_j taps[j]
        e[n + advance - j] over the frame mirrored at its ends. ``count`` None: all 2N-2 taps
        of L's circular impulse response on the mirrored frame, so the FIR is apply_learning
        exactly (to round-off); fewer: the ``count`` consecutive lags (lag 0 among them) that
        hold the most of sum |h|, the rest dropped (bound: dropped_learning_weight)."""
        period = self._count
        impulse = np.fft.irfft(self._learning, n=period)  # h[lag mod 2N-2]
        count = period if count is None else check_integer("count", count, low=1, high=period)
        if count == period:
            advance = period // 2
        else:
            # The window of lags -advance .. count-1-advance, advance in 0..count-1.
            magnitude = np.abs(impulse)
            cumulative = np.concatenate([[0.0], np.cumsum(np.concatenate([magnitude,
                                                                          magnitude]))])
            advances = np.arange(count)
            starts = (-advances) % period
            weights = cumulative[starts + count] - cumulative[starts]
            advance = int(advances[int(np.argmax(weights))])
        taps = impulse[(np.arange(count) - advance) % period]
        return taps, advance

    def dropped_learning_weight(self, count: int) -> float:
        """sum |h| over the lags learning_taps(count) drops: max |L e - FIR e| <= this times
        max |e|."""
        taps, _ = self.learning_taps(count)
        return float(np.sum(np.abs(np.fft.irfft(self._learning, n=self._count)))
                     - np.sum(np.abs(taps)))

    @property
    def q_coefficients(self) -> Optional[tuple]:
        """Q's (b, a) (run forward and backward, filtfilt padtype "even"); None: no Q."""
        if self.q_cutoff_hz is None:
            return None
        return tuple(np.asarray(c, dtype=float) for c in self._q)

    def embedded_buffer(self, count: Optional[int] = None, window=None):
        """The embedded ILC buffer (phrod._core.LearningBuffer) holding this design: L as
        learning_taps(count), Q's coefficients; ``window`` (first, count) of frame samples the
        frame's error is judged on (None: the whole frame)."""
        taps, advance = self.learning_taps(count)
        q = self.q_coefficients
        b, a = ([], []) if q is None else (list(q[0]), list(q[1]))
        first, length = (0, 0) if window is None else window
        return _core.LearningBuffer(self.samples, list(taps), advance, b, a, first, length)

    def update(self, reference: np.ndarray, error: np.ndarray) -> np.ndarray:
        """r_{k+1} = Q (r_k + L e_k); ValueError for a record of the wrong length or with a
        non-finite value."""
        reference = _frame_record("reference", reference, self.samples)
        error = _frame_record("error", error, self.samples)
        return self.q_filter(reference + self.apply_learning(error))


def _frame_record(name: str, values, samples: int) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.shape != (samples,):
        raise ValueError(f"{name} has shape {values.shape}: the frame has {samples} samples "
                         "(one per frame step)")
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ValueError(f"{name}[{bad[0]}] = {values[bad[0]]}: every sample of a frame's "
                         f"record must be finite ({bad.size} are not)")
    return values


def _measured_pairs(measured):
    """(frequencies Hz, complex response) of an FRD or a pair."""
    if hasattr(measured, "omega") and hasattr(measured, "frdata"):
        frequencies = np.asarray(measured.omega, dtype=float) / (2 * np.pi)
        values = np.asarray(measured.frdata).reshape(-1)
    else:
        try:
            frequencies, values = measured
        except (TypeError, ValueError):
            raise ValueError("measured must be a python-control FrequencyResponseData or a pair "
                             "(frequencies_hz, response)") from None
        frequencies = np.asarray(frequencies, dtype=float)
        values = np.asarray(values, dtype=complex)
    if frequencies.ndim != 1 or values.shape != frequencies.shape or frequencies.size == 0:
        raise ValueError("measured: the frequencies and the response must be 1-D arrays of the "
                         "same length")
    if not (np.all(np.isfinite(frequencies)) and np.all(np.isfinite(values))):
        raise ValueError("measured: the frequencies and the response must be finite")
    return frequencies, values


def design_for(robot: Robot, controller: str, samples: int, *, q_cutoff_hz: Optional[float],
               learning: str = "inverse", lead_gain: float = 1.0, lead_s: float = 0.0,
               elements: int = 10, gains=None,
               learning_model: Optional[Robot] = None) -> IlcDesign:
    """The design on ``robot``'s loop under ``controller`` (its gains, modal gain): the
    controller believes ``robot``; the plant of the loop L inverts is ``learning_model``'s
    (default: ``robot``'s; e.g. the model updated on a measured frequency response,
    phrod.identification.model_update)."""
    law = controller_named(controller)
    kt, bt = robot.gains_for(controller, gains)
    elements = check_elements(elements)
    if learning_model is None:
        loop = robot.make_loop(kt, bt, elements=elements, feedback=law.feedback)
    else:
        loop = robot.make_loop(kt, bt, elements=elements, feedback=law.feedback,
                               plant_rod=learning_model.rod_params(),
                               plant_piezo=learning_model.piezo_params())
    return IlcDesign(loop, samples, q_cutoff_hz=q_cutoff_hz, learning=learning,
                     lead_gain=lead_gain, lead_s=lead_s)


@dataclass
class LearningRun:
    """The frames of one learning run: per frame the errors (µm), the last frame's error and
    the learned reference on the frame grid (m), and the design's check."""

    controller: str
    where: str
    frames: List[FrameResult]
    times: np.ndarray
    desired: np.ndarray
    references: List[np.ndarray]
    errors: List[np.ndarray]
    window: tuple
    radius: float = 10e-6
    check: dict = field(default_factory=dict)
    wall_time_s: float = 0.0

    def summary(self) -> dict:
        return {"controller": self.controller, "loop": self.where,
                "radius_um": self.radius * 1e6,
                "frames": [frame.as_dict() for frame in self.frames],
                "final_max_error_fraction": self.frames[-1].max_error_um * 1e-6 / self.radius,
                "convergence_check": self.check, "wall_time_s": self.wall_time_s}


def _spiral_frame(robot: Robot, controller: str, duration: float, ease: float, gains,
                  feedforward: bool):
    law = controller_named(controller)
    gains = robot.gains_for(controller, gains)
    reference, desired, window = run_spiral_reference(
        duration, feedback=law.feedback, gains=gains, ease=ease, feedforward=feedforward,
        robot=robot, output_dt=FRAME_STEP)
    times = np.arange(0.0, window[1] + 0.3 + 0.5 * FRAME_STEP, FRAME_STEP)
    return times, np.asarray(reference.positions(times))[:, 0], \
        np.asarray(desired.positions(times))[:, 0], window


def pattern_frame(pattern) -> tuple:
    """(times, desired x, window) of a phrod.scenarios.patterns.ScanPattern on the frame grid:
    the spiral (from rest at the origin), or a pattern whose frame is a whole number of its
    repeat periods (the same figure every frame); ValueError for one that is not periodic."""
    duration = pattern.frame[1] - pattern.frame[0]
    if pattern.name != "spiral":
        period = pattern.repeat_period_s
        repeats = None if period is None else duration / period
        if repeats is None or round(repeats) < 1 or abs(repeats - round(repeats)) > 1e-6:
            raise ValueError(
                f"the {pattern.name} pattern is not periodic over its frame (repeat period "
                f"{period} s, frame {duration:g} s): a learning frame must trace the same "
                "figure every time; choose frequencies whose figure closes within the frame")
    times = np.arange(pattern.times[0], pattern.times[-1] + 0.5 * FRAME_STEP, FRAME_STEP)
    desired = np.interp(times, pattern.times, pattern.positions[:, 0])
    return times, desired, tuple(pattern.frame)


def _trajectory(times: np.ndarray, x: np.ndarray) -> _core.Trajectory:
    return _core.Trajectory.from_samples(times, np.column_stack([x, np.zeros_like(x)]),
                                         _core.Interpolation.CUBIC)


def _frame_metrics(frame: int, times, error, window) -> FrameResult:
    during = (times >= window[0]) & (times <= window[1])
    return FrameResult(frame, float(np.max(np.abs(error[during]))) * 1e6,
                       float(np.sqrt(np.mean(error[during] ** 2))) * 1e6)


def _check_frames(frames: int) -> int:
    return check_integer("frames", frames, low=1, high=1000)


def learn_on_rig(robot: Optional[Robot] = None, *, plant: Optional[Robot] = None,
                 controller: Optional[str] = None, frames: int = 10, duration: float = 1.0,
                 ease: float = 0.1, elements: Optional[int] = None,
                 q_cutoff_hz: Optional[float] = 40.0, learning: str = "inverse",
                 lead_gain: float = 1.0, lead_s: float = 0.0, measured=None,
                 feedforward: bool = True, noise_um: Optional[float] = None,
                 seed: Optional[int] = None, gains=None,
                 learning_model: Optional[Robot] = None,
                 voltage_limit: Optional[float] = None,
                 compensate: Optional[bool] = None) -> LearningRun:
    """``frames`` frames of the rig's 1 s spiral (x axis, ``duration`` s, ``ease``) on the
    simulated rig around ``plant`` (default: ``robot``) with the embedded ``controller`` of
    ``robot`` (default: the robot's law); frame 0 runs the model's shaped reference
    (``feedforward``) or the path itself, each later one the learned reference. Frame k's
    sensor noise has seed ``seed + 2 k`` (the default seed: the robot's). The tip is
    averaged over the frame step (10 samples at 10 kHz, centred: zero phase) and judged at the
    time it was true (the sensors' latency removed). ``q_cutoff_hz`` etc.: IlcDesign;
    ``learning_model``: design_for; ``voltage_limit``: the rig's +- limit, V, and
    ``compensate``: the embedded controller inverts the robot's tube nonlinearity (run_rig;
    default the robot's ``controller.compensate_actuator``)."""
    robot = robot_or_preset(robot)
    plant = robot if plant is None else plant
    controller = controller or robot.controller.law
    controller_named(controller)
    frames = _check_frames(frames)
    elements = check_elements(robot.rod.elements if elements is None else elements)
    seed = robot.sensors.seed if seed is None else check_integer("seed", seed, low=0,
                                                                  high=2**32 - 2 * frames - 2)
    times, reference, desired, window = _spiral_frame(robot, controller, duration, ease, gains,
                                                      feedforward)
    design = design_for(robot, controller, times.size, q_cutoff_hz=q_cutoff_hz,
                        learning=learning, lead_gain=lead_gain, lead_s=lead_s, gains=gains,
                        learning_model=learning_model)
    report = design.check(measured)
    rate = robot.sensors.sample_rate_hz
    latency = robot.sensors.latency_periods
    width = max(1, round(FRAME_STEP * rate))
    started = time.perf_counter()
    run = LearningRun(controller, "rig", [], times, desired, [], [], window, check=report)
    for frame in range(frames):
        result = run_rig("spiral", duration=duration, elements=elements, controller=controller,
                         ease=ease, robot=robot, plant_robot=plant, gains=gains,
                         reference=_trajectory(times, reference), noise_um=noise_um,
                         seed=seed + 2 * frame, voltage_limit=voltage_limit,
                         compensate=compensate)
        log = result.log
        smoothed = np.convolve(log["tip_m"], np.ones(width) / width, mode="same")
        measured_tip = np.interp(times + latency / rate, log["t_s"], smoothed)
        error = desired - measured_tip
        metrics = rig_metrics(result)
        run.frames.append(FrameResult(frame, metrics["max_error_um"], metrics["rms_error_um"],
                                      metrics["saturated"]))
        run.references.append(reference.copy())
        run.errors.append(error)
        if frame + 1 < frames:
            reference = design.update(reference, error)
    run.wall_time_s = time.perf_counter() - started
    return run


def learn_in_simulation(robot: Optional[Robot] = None, *, plant: Optional[Robot] = None,
                        controller: Optional[str] = None, frames: int = 3,
                        duration: float = 1.0, ease: float = 0.1, elements: int = 10,
                        q_cutoff_hz: Optional[float] = None, learning: str = "inverse",
                        lead_gain: float = 1.0, lead_s: float = 0.0, measured=None,
                        feedforward: bool = False, rtol: float = 1e-8,
                        gains=None, pattern=None,
                        learning_model: Optional[Robot] = None) -> LearningRun:
    """As learn_on_rig in the continuous simulation loop (phrod.scenarios.closed_loop: the
    controller's continuous law, Radau at ``rtol``), for design: no noise, no sampling.
    ``pattern``: a ScanPattern of phrod.scenarios.patterns to learn instead of the spiral (its
    x axis; pattern_frame; frame 0 given the path itself)."""
    robot = robot_or_preset(robot)
    plant = robot if plant is None else plant
    controller = controller or robot.controller.law
    law = controller_named(controller)
    frames = _check_frames(frames)
    elements = check_elements(elements)
    kt, bt = robot.gains_for(controller, gains)
    if pattern is not None:
        times, desired, window = pattern_frame(pattern)
        reference = desired.copy()
    else:
        times, reference, desired, window = _spiral_frame(robot, controller, duration, ease,
                                                          gains, feedforward)
    design = design_for(robot, controller, times.size, q_cutoff_hz=q_cutoff_hz,
                        learning=learning, lead_gain=lead_gain, lead_s=lead_s,
                        elements=elements, gains=gains, learning_model=learning_model)
    report = design.check(measured)
    started = time.perf_counter()
    run = LearningRun(controller, "simulation", [], times, desired, [], [], window,
                      check=report, radius=pattern.radius if pattern is not None else 10e-6)
    for frame in range(frames):
        result = run_closed_loop("learning", _trajectory(times, reference), float(times[-1]),
                                 gains=(kt, bt), feedback=law.feedback, elements=elements,
                                 integrator="radau", rtol=rtol, output_dt=FRAME_STEP,
                                 trajectory_end=float(times[-1]), plant_rod=plant.rod_params(),
                                 plant_piezo=plant.piezo_params(), robot=robot)
        tip = np.interp(times, np.asarray(result.time) + times[0],
                        np.asarray(result.tip)[:, 0])
        error = desired - tip
        run.frames.append(_frame_metrics(frame, times, error, window))
        run.references.append(reference.copy())
        run.errors.append(error)
        if frame + 1 < frames:
            reference = design.update(reference, error)
    run.wall_time_s = time.perf_counter() - started
    return run


def plot_learning(runs: List[LearningRun], path, *, title: str = "") -> None:
    """The max error (µm and % of the radius) against the frame for each run, and the first
    run's learned reference and last error against time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    for run in runs:
        left.semilogy([f.frame for f in run.frames], [f.max_error_um for f in run.frames],
                      "o-", label=f"{run.controller}, max")
        left.semilogy([f.frame for f in run.frames], [f.rms_error_um for f in run.frames],
                      "s--", alpha=0.6, label=f"{run.controller}, RMS")
    radius = runs[0].radius * 1e6
    left.axhline(0.01 * radius, color="k", linestyle=":", label="1 % of the radius")
    left.set_xlabel("frame (iteration)")
    left.set_ylabel("tip error over the frame (µm)")
    left.set_title("error against iteration")
    left.grid(True, which="both", alpha=0.3)
    left.legend(fontsize=8)
    run = runs[0]
    right.plot(run.times, run.desired * 1e6, "k:", label="desired tip x")
    right.plot(run.times, run.references[0] * 1e6, color="C1", linewidth=0.8,
               label="reference, frame 0")
    right.plot(run.times, run.references[-1] * 1e6, color="C0", linewidth=0.8,
               label=f"learned reference, frame {run.frames[-1].frame}")
    right.plot(run.times, run.errors[-1] * 1e6 * 10, color="C3", linewidth=0.6,
               label=f"error x 10, frame {run.frames[-1].frame}")
    right.set_xlabel("time (s)")
    right.set_ylabel("x (µm)")
    right.set_title(f"learned input ({run.controller}, {run.where})")
    right.grid(True, alpha=0.3)
    right.legend(fontsize=8)
    figure.suptitle(title or "iterative learning control of the 1 s spiral")
    save_figure(figure, path)
    plt.close(figure)
