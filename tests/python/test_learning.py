"""Iterative learning control over repeated frames (issue 16): one-step convergence with the
exact inverse on the model, monotonic convergence on a mismatched plant that meets the
condition, refusal on one that does not, the rig loop and the CLI's contract, bad inputs."""

import json

import numpy as np
import pytest

from phrod import Robot
from phrod.analysis.linearization import tip_transfer
from phrod.controllers import controller_named
from phrod.identification.model_update import robot_with
from phrod.scenarios.learning import (
    design_for,
    learn_in_simulation,
    pattern_frame,
)
from phrod.scenarios.patterns import lissajous_pattern, spiral_pattern

ELEMENTS = 6
NOMINAL = Robot.preset("fiber")
MILD = robot_with(NOMINAL, {"youngs_modulus": 9e9 * 1.08, "stiffness": 27.5713 * 1.1,
                            "damping": 0.2821 * 0.9, "rod_damping_factor": 1.2})
LONG = robot_with(NOMINAL, {"length": 0.05 * 1.18})


def true_loop_response(plant, law):
    """The plant's own closed loop under the nominal controller, linearised (the response a
    measurement of the rig's loop would give)."""
    kt, bt = NOMINAL.gains_for(law)
    loop = NOMINAL.make_loop(kt, bt, elements=ELEMENTS, feedback=controller_named(law).feedback,
                             plant_rod=plant.rod_params(), plant_piezo=plant.piezo_params())
    frequencies = np.linspace(0.5, 500.0, 1000)
    return frequencies, tip_transfer(loop, frequencies)


def test_exact_inverse_on_the_model_converges_in_one_step():
    run = learn_in_simulation(NOMINAL, controller="collocated", frames=2, elements=ELEMENTS,
                              q_cutoff_hz=None, feedforward=False)
    first, second = run.frames
    assert first.max_error_um > 1.0  # the unshaped spiral lags by micrometres
    assert second.max_error_um < 1e-3 * first.max_error_um


def test_monotonic_convergence_on_a_mismatched_plant_that_meets_the_condition():
    measured = true_loop_response(MILD, "observer")
    run = learn_in_simulation(NOMINAL, plant=MILD, controller="observer", frames=4,
                              elements=ELEMENTS, q_cutoff_hz=40.0, feedforward=True,
                              measured=measured)
    assert run.check["measured_contraction"] < 1.0
    errors = [frame.max_error_um for frame in run.frames]
    rms = [frame.rms_error_um for frame in run.frames]
    assert all(later < earlier for earlier, later in zip(errors, errors[1:]))
    assert all(later < earlier for earlier, later in zip(rms, rms[1:]))
    assert errors[-1] < 0.2 * errors[0]


def test_refused_when_the_condition_fails():
    # A fibre 18 % longer: its first mode at 22 Hz, the model's at 30.5 Hz, inside Q's band.
    with pytest.raises(ValueError, match="cannot converge.*measured"):
        learn_in_simulation(NOMINAL, plant=LONG, controller="collocated", frames=2,
                            elements=ELEMENTS, q_cutoff_hz=40.0,
                            measured=true_loop_response(LONG, "collocated"))


def test_refused_from_a_measured_frd_with_too_much_phase_lag():
    import control

    design = design_for(NOMINAL, "collocated", 801, q_cutoff_hz=40.0, elements=ELEMENTS)
    frequencies = np.linspace(1.0, 100.0, 200)
    # The model's loop behind 10 ms of delay: 90 degrees of lag from 25 Hz on.
    lagging = design.model_transfer(frequencies) * np.exp(-2j * np.pi * frequencies * 0.01)
    frd = control.frd(lagging, 2 * np.pi * frequencies)
    with pytest.raises(ValueError, match="cannot converge"):
        design.check(frd)
    # The model itself meets it (the exact inverse: 1 - L T = 0).
    assert design.check()["model_contraction"] < 1e-9


def test_bad_records_are_refused():
    design = design_for(NOMINAL, "collocated", 101, q_cutoff_hz=40.0, elements=ELEMENTS)
    good = np.zeros(101)
    with pytest.raises(ValueError, match="101 samples"):
        design.update(good, np.zeros(100))
    bad = good.copy()
    bad[7] = np.nan
    with pytest.raises(ValueError, match=r"error\[7\] = nan"):
        design.update(good, bad)
    with pytest.raises(ValueError, match="learning"):
        design_for(NOMINAL, "collocated", 101, q_cutoff_hz=40.0, learning="psychic")
    with pytest.raises(ValueError, match="q_cutoff_hz"):
        design_for(NOMINAL, "collocated", 101, q_cutoff_hz=900.0)
    with pytest.raises(ValueError, match="measured"):
        design.check(measured="a rumour")
    with pytest.raises(ValueError, match="frames"):
        learn_in_simulation(NOMINAL, frames=0)


def test_a_non_periodic_pattern_is_refused_and_a_periodic_one_taken():
    with pytest.raises(ValueError, match="not periodic"):
        pattern_frame(lissajous_pattern(frequency_x_hz=10.0,
                                        frequency_y_hz=10.0 * np.sqrt(2.0), duration=1.0))
    times, desired, window = pattern_frame(lissajous_pattern(frequency_x_hz=10.0,
                                                             frequency_y_hz=11.0))
    assert times.size == desired.size and window[1] > window[0]
    assert pattern_frame(spiral_pattern(duration=0.5))[0].size > 0


def test_learning_on_a_lissajous_frame_in_simulation():
    pattern = lissajous_pattern(frequency_x_hz=4.0, frequency_y_hz=5.0, duration=1.0,
                                radius=4e-6)
    run = learn_in_simulation(NOMINAL, controller="collocated", frames=2, elements=ELEMENTS,
                              q_cutoff_hz=None, pattern=pattern)
    assert run.frames[1].max_error_um < 0.01 * run.frames[0].max_error_um


def test_cli_learn_on_the_rig_reduces_the_error(capsys, tmp_path):
    from phrod.cli import main

    code = main(["rig", "learn", "--controller", "collocated", "--frames", "2", "--elements",
                 str(ELEMENTS), "--json", "--plot", str(tmp_path / "learn.png")])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["radius_um"] == pytest.approx(10.0)
    frames = summary["frames"]
    assert [frame["frame"] for frame in frames] == [0, 1]
    assert set(frames[0]) >= {"frame", "max_error_um", "rms_error_um"}
    assert frames[1]["max_error_um"] < 0.7 * frames[0]["max_error_um"]
    assert frames[1]["rms_error_um"] < frames[0]["rms_error_um"]
    assert (tmp_path / "learn.png").stat().st_size > 0


def test_a_phase_lead_filter_is_checked_on_the_model_itself():
    # L = gain exp(i w lead): the model check is not trivial. Gain 0.5: |1 - 0.5 T| < 1
    # where T is near 1; gain 3 overshoots at low frequency (|1 - 3| = 2): refused.
    gentle = design_for(NOMINAL, "collocated", 801, q_cutoff_hz=10.0, learning="lead",
                        lead_gain=0.5, lead_s=0.002, elements=ELEMENTS)
    report = gentle.check()
    assert 0.0 < report["model_contraction"] < 1.0
    greedy = design_for(NOMINAL, "collocated", 801, q_cutoff_hz=10.0, learning="lead",
                        lead_gain=3.0, elements=ELEMENTS)
    with pytest.raises(ValueError, match="cannot converge.*model"):
        greedy.check()


def test_the_rig_simulates_the_plant_not_the_model():
    # Eq. (61) cancels the tube's spring with the K it believes: on a tube 20 % stiffer the
    # collocated law's effective stiffness is Kt + (K - K_model), so a 4 µm step settles
    # short by 4 µm (K - K_model) / (Kt + K - K_model) (docs/validation.md, robustness).
    from phrod.scenarios.rig import rig_metrics, run_rig

    stiffer = robot_with(NOMINAL, {"stiffness": 27.5713 * 1.2})
    kt, _ = NOMINAL.gains_for("collocated")
    extra = 27.5713 * 0.2
    expected = 4.0 * extra / (kt + extra)
    nominal = rig_metrics(run_rig("step", duration=1.0, elements=ELEMENTS,
                                  controller="collocated", robot=NOMINAL))
    off = rig_metrics(run_rig("step", duration=1.0, elements=ELEMENTS, controller="collocated",
                              robot=NOMINAL, plant_robot=stiffer))
    assert nominal["final_error_um"] < 0.05
    assert off["final_error_um"] == pytest.approx(expected, rel=0.1)
