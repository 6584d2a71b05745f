"""The embedded ILC buffer (phrod._core.LearningBuffer, include/phrod/control/learning_buffer.hpp)
against the Python reference of phrod.scenarios.learning: its Q pass against scipy's filtfilt,
its update r <- Q (r + L e) against IlcDesign.update over a real frame, its truncated L within
the bound of the dropped taps, and a simulated-loop learning run driven sample by sample by the
buffer against learn_in_simulation's frames."""

from __future__ import annotations

import platform

import numpy as np
import pytest
from scipy import signal

from phrod import Robot, _core
from phrod.controllers import controller_named
from phrod.identification.model_update import robot_with
from phrod.scenarios.closed_loop import run_closed_loop
from phrod.scenarios.learning import (
    FRAME_STEP,
    _spiral_frame,
    _trajectory,
    design_for,
    learn_in_simulation,
)

ELEMENTS = 6
NOMINAL = Robot.preset("fiber")
MILD = robot_with(NOMINAL, {"youngs_modulus": 9e9 * 1.08, "stiffness": 27.5713 * 1.1,
                            "damping": 0.2821 * 0.9, "rod_damping_factor": 1.2})
EPS = np.finfo(float).eps


def embedded_update(buffer, reference, error):
    """One frame through the buffer as a rig runs it: per sample the reference read and the
    error recorded, the record closed, the update, the next frame's reference."""
    buffer.load_reference(list(reference))
    buffer.begin_frame()
    for k, value in enumerate(error):
        buffer.reference(k)
        buffer.record(k, float(value))
    buffer.end_frame()
    buffer.update()
    assert buffer.begin_frame()
    return np.array(buffer.active_reference)


def frame_signals(samples, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(samples) * FRAME_STEP
    reference = 10e-6 * np.sin(2 * np.pi * 3.0 * t) * np.minimum(1.0, t / 0.2)
    error = 1e-7 * np.sin(2 * np.pi * 17.0 * t + 0.3) + 2e-8 * rng.standard_normal(samples)
    return reference, error


@pytest.mark.parametrize("order, cutoff_hz", [(2, 40.0), (4, 25.0), (1, 100.0)])
def test_q_pass_is_scipy_filtfilt_with_even_pads(order, cutoff_hz):
    samples = 1301
    b, a = signal.butter(order, cutoff_hz, fs=1.0 / FRAME_STEP)
    buffer = _core.LearningBuffer(samples, [1.0], 0, list(b), list(a))
    reference, _ = frame_signals(samples)
    ours = embedded_update(buffer, reference, np.zeros(samples))
    theirs = signal.filtfilt(b, a, reference, padtype="even")
    # The same recursion in the same order of operations (and zi from the same pivoted
    # elimination): bit for bit on x86-64, where neither side contracts to FMA; elsewhere a
    # few eps of the signal's scale.
    if platform.machine() in ("x86_64", "AMD64"):
        assert np.array_equal(ours, theirs)
    assert np.max(np.abs(ours - theirs)) <= 16 * EPS * np.max(np.abs(reference))


def test_update_equals_the_python_reference_over_a_frame():
    times, reference, _, _ = _spiral_frame(NOMINAL, "collocated", 1.0, 0.1, None, True)
    design = design_for(NOMINAL, "collocated", times.size, q_cutoff_hz=40.0,
                        elements=ELEMENTS)
    _, error = frame_signals(times.size)
    buffer = design.embedded_buffer()  # all 2N-2 taps: L exactly
    ours = embedded_update(buffer, reference, error)
    theirs = design.update(reference, error)
    taps, _ = design.learning_taps()
    # Direct summation of 2N-2 products against an FFT of the mirrored frame: the classic
    # bound of the sum's round-off, (terms) eps sum |h_j e_(n-j)|, plus the reference's add;
    # Q's gain on it is below 2 (sum of |impulse| of the zero-phase Butterworth).
    bound = 2 * (taps.size * EPS * np.sum(np.abs(taps)) * np.max(np.abs(error))
                 + 4 * EPS * np.max(np.abs(reference)))
    difference = np.max(np.abs(ours - theirs))
    assert difference <= bound
    assert difference <= 1e-9 * np.max(np.abs(theirs))  # the learned step itself is ~1e-7


def test_truncated_learning_filter_is_within_the_dropped_taps_bound():
    times, reference, _, _ = _spiral_frame(NOMINAL, "collocated", 1.0, 0.1, None, True)
    design = design_for(NOMINAL, "collocated", times.size, q_cutoff_hz=None,
                        elements=ELEMENTS)
    _, error = frame_signals(times.size)
    count = 1024
    ours = embedded_update(design.embedded_buffer(count), reference, error)
    theirs = design.update(reference, error)
    bound = design.dropped_learning_weight(count) * np.max(np.abs(error))
    difference = np.max(np.abs(ours - theirs))
    assert 0.0 < difference <= bound * (1 + 1e-6)


def test_refusals_name_the_argument():
    with pytest.raises(ValueError, match="samples"):
        _core.LearningBuffer(_core.LEARNING_MAX_SAMPLES + 1, [1.0], 0)
    with pytest.raises(ValueError, match="unstable"):
        _core.LearningBuffer(100, [1.0], 0, [0.5, 0.5], [1.0, -1.2])
    with pytest.raises(ValueError, match="q_numerator has 2"):
        _core.LearningBuffer(100, [1.0], 0, [0.5, 0.5], [1.0])
    with pytest.raises(ValueError, match="learning_taps"):
        _core.LearningBuffer(100, [1.0, float("nan")], 0)
    buffer = _core.LearningBuffer(10, [1.0], 0)
    with pytest.raises(ValueError, match="length"):
        buffer.load_reference([0.0] * 9)
    buffer.begin_frame()
    with pytest.raises(ValueError, match="not finite"):
        buffer.record(0, float("nan"))
    with pytest.raises(ValueError, match="incomplete"):
        buffer.end_frame()


def test_a_simulated_learning_run_driven_by_the_buffer_gives_the_python_frames():
    frames = 3
    python_run = learn_in_simulation(NOMINAL, plant=MILD, controller="observer",
                                     frames=frames, elements=ELEMENTS, q_cutoff_hz=40.0,
                                     feedforward=True)
    times, reference, desired, window = _spiral_frame(NOMINAL, "observer", 1.0, 0.1, None,
                                                      True)
    design = design_for(NOMINAL, "observer", times.size, q_cutoff_hz=40.0,
                        elements=ELEMENTS)
    during = np.flatnonzero((times >= window[0]) & (times <= window[1]))
    buffer = design.embedded_buffer(window=(int(during[0]), int(during.size)))
    buffer.load_reference(list(reference))
    kt, bt = NOMINAL.gains_for("observer")
    feedback = controller_named("observer").feedback
    for frame in range(frames):
        buffer.begin_frame()
        frame_reference = np.array([buffer.reference(k) for k in range(times.size)])
        result = run_closed_loop("learning", _trajectory(times, frame_reference),
                                 float(times[-1]), gains=(kt, bt), feedback=feedback,
                                 elements=ELEMENTS, integrator="radau", rtol=1e-8,
                                 output_dt=FRAME_STEP, trajectory_end=float(times[-1]),
                                 plant_rod=MILD.rod_params(), plant_piezo=MILD.piezo_params(),
                                 robot=NOMINAL)
        tip = np.interp(times, np.asarray(result.time) + times[0],
                        np.asarray(result.tip)[:, 0])
        for k, value in enumerate(desired - tip):
            buffer.record(k, float(value))
        max_error, rms_error = buffer.end_frame()
        expected = python_run.frames[frame]
        # The same frames: the references agree to round-off (the test above: ~15 eps of
        # their scale), which the loop (Radau, rtol 1e-8, the same step sequence) carries to
        # the error at ~1e-12 relative (measured); 1e-9 leaves room for another machine's
        # libm, not for a different update.
        assert max_error * 1e6 == pytest.approx(expected.max_error_um, rel=1e-9)
        assert rms_error * 1e6 == pytest.approx(expected.rms_error_um, rel=1e-9)
        np.testing.assert_allclose(frame_reference, python_run.references[frame],
                                   rtol=0, atol=1e-12 * np.max(np.abs(reference)))
        if frame + 1 < frames:
            buffer.update()
    errors = [f.max_error_um for f in python_run.frames]
    assert errors[-1] < errors[0]  # it learned
