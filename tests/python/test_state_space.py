"""The linearised robot as a state-space model: poles against the stability analysis, the
frequency response against simulated sines and the tube's static gain, the sampling, the
reduction's bound, and the exported files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.io import loadmat
from scipy.optimize import linear_sum_assignment

from phrod import _core, controllers
from phrod.analysis import state_space
from phrod.cli import main
from phrod.robot import Robot

ELEMENTS = 8


def matched_relative_distance(expected: np.ndarray, actual: np.ndarray) -> float:
    """Largest distance between paired eigenvalues (optimal pairing), relative to |lambda|."""
    cost = np.abs(expected[:, None] - actual[None, :])
    rows, columns = linear_sum_assignment(cost)
    return float(np.max(cost[rows, columns] / np.maximum(np.abs(expected[rows]), 1.0)))


@pytest.mark.parametrize("name", sorted(controllers.CONTROLLERS))
def test_closed_loop_poles_are_the_stability_eigenvalues(name):
    controller = controllers.CONTROLLERS[name]
    model = state_space.linearize(closed_loop=True, controller=name, elements=ELEMENTS)
    observer = controllers.nominal_observer_model(ELEMENTS) if controller.has_observer else None
    loop = controllers.make_loop(*controller.gains, elements=ELEMENTS,
                                 feedback=controller.feedback, observer_model=observer)
    expected = np.asarray(loop.stability().eigenvalues)
    assert model.A.shape == (expected.size, expected.size)
    assert matched_relative_distance(expected, model.poles) < 1e-9
    assert len(model.state_names) == expected.size
    assert model.input_names == ["reference_x", "reference_y"]


def test_plant_static_gain_is_the_tubes_stroke_per_volt():
    # At DC the fibre moves rigidly with its base: tube and tip follow V / (force_factor K).
    piezo = _core.PiezoParams.pt230_94()
    model = state_space.linearize(elements=ELEMENTS)
    dc = model.frequency_response([0.0])[0].real
    expected = 1.0 / (piezo.force_factor * piezo.stiffness)
    np.testing.assert_allclose(np.diag(dc), expected, rtol=1e-9)
    assert abs(dc[0, 1]) < 1e-9 * expected  # the axes are uncoupled
    assert model.output_names == ["tube_x", "tube_y", "tip_x", "tip_y"]
    assert model.input_units == ["V", "V"]


@pytest.mark.parametrize("frequency_hz", [2.0, 12.0])
def test_closed_loop_response_matches_a_simulated_sine(frequency_hz):
    # The nonlinear closed loop driven by a small sine reference: its steady tip response has
    # the exported model's gain and phase at that frequency.
    amplitude = 0.2e-6
    duration = 4.0
    times = np.linspace(0.0, duration, 40001)
    reference = np.column_stack([amplitude * np.sin(2 * np.pi * frequency_hz * times),
                                 np.zeros_like(times)])
    loop = controllers.make_loop(*controllers.DEFAULT_GAINS, elements=ELEMENTS)
    run = _core.simulate_closed_loop(
        loop, _core.Trajectory.from_samples(times, reference, _core.Interpolation.CUBIC),
        duration, output_dt=2.5e-4, integrator="radau", rtol=1e-8, max_step=1e-3)
    time = np.asarray(run.time)
    tip = np.asarray(run.tip)[:, 0]
    window = time >= duration - 2.0  # whole periods after the transient (settling 0.5 s)
    basis = np.column_stack([np.sin(2 * np.pi * frequency_hz * time[window]),
                             np.cos(2 * np.pi * frequency_hz * time[window])])
    (sine, cosine), *_ = np.linalg.lstsq(basis, tip[window], rcond=None)
    measured = complex(sine, cosine) / amplitude  # tip = |G| sin(w t + phase)
    model = state_space.linearize(closed_loop=True, elements=ELEMENTS)
    predicted = model.select(inputs=["reference_x"], outputs=["tip_x"]).frequency_response(
        [frequency_hz])[0, 0, 0]
    assert abs(measured - predicted) < 2e-3 * abs(predicted)


def test_sampling_maps_the_poles_and_appends_the_latency():
    model = state_space.linearize(elements=ELEMENTS)
    period = 1e-4
    sampled = state_space.discretize(model, period, latency_periods=2)
    size = model.A.shape[0]
    assert sampled.A.shape == (size + 2 * 4, size + 2 * 4)
    assert sampled.dt == period
    # x[k+1] = exp(A T) x[k]: the plant's poles are exp(lambda T); the delay line adds zeros.
    expected = np.concatenate([np.exp(model.poles * period), np.zeros(8)])
    assert matched_relative_distance(expected, sampled.poles) < 1e-9
    # The delayed output of a held step: after 2 periods of nothing, the continuous response.
    dc_sampled = sampled.frequency_response([0.0])[0].real
    dc = model.frequency_response([0.0])[0].real
    np.testing.assert_allclose(dc_sampled, dc, rtol=1e-6, atol=1e-9 * np.abs(dc).max())
    assert sampled.state_names[-1] == "tip_y.delay2"
    robot_sampled = state_space.linearize(elements=ELEMENTS, sampled=True)
    assert robot_sampled.dt == pytest.approx(1e-4)  # the fibre's robot file: 10 kHz


def test_balanced_truncation_stays_within_its_bound():
    loop = controllers.make_loop(*controllers.COLLOCATED_GAINS, elements=ELEMENTS,
                                 feedback="actuator")
    model = state_space.closed_loop_model(loop).select(inputs=["reference_x"],
                                                       outputs=["tip_x"])
    frequencies = np.geomspace(0.1, 3e4, 3000)
    full = model.frequency_response(frequencies)[:, 0, 0]
    for order in (4, 8, 12):
        reduced, bound, hankel = state_space.balanced_truncation(
            model, order, scaling=np.asarray(loop.energy_scaling()))
        error = np.max(np.abs(reduced.frequency_response(frequencies)[:, 0, 0] - full))
        assert error <= bound * (1 + 1e-6)
        assert np.all(np.diff(hankel) <= 1e-12 * hankel[0])  # sorted, largest first
    assert bound < 1e-2  # 12 states keep the bending modes that matter below 1 %
    with pytest.raises(ValueError, match="order"):
        state_space.balanced_truncation(model, 0)


def test_selection_refuses_unknown_channels():
    model = state_space.linearize(elements=4)
    with pytest.raises(ValueError, match="outputs"):
        model.select(outputs=["tip_z"])


def test_as_control_carries_the_names():
    control = pytest.importorskip("control")
    system = state_space.linearize(elements=4).as_control()
    assert isinstance(system, control.StateSpace)
    assert system.input_labels == ["voltage_x", "voltage_y"]
    assert system.output_labels == ["tube_x", "tube_y", "tip_x", "tip_y"]


@pytest.mark.parametrize("form", ["npz", "mat", "json"])
def test_export_model_command_writes_the_matrices(tmp_path, capsys, form):
    out = tmp_path / f"model.{form}"
    assert main(["export-model", "--rod", "fiber", "--elements", "4", "--closed-loop",
                 "--controller", "collocated", "--sampled", "--out", str(out)]) == 0
    expected = state_space.linearize(Robot.preset("fiber"), closed_loop=True,
                                     controller="collocated", elements=4, sampled=True)
    if form == "json":
        data = json.loads(out.read_text())
        arrays = {key: np.asarray(data[key]) for key in "ABCD"}
        names = data["output_names"]
        dt = data["dt"]
    elif form == "npz":
        data = np.load(out)
        arrays = {key: data[key] for key in "ABCD"}
        names = list(data["output_names"])
        dt = float(data["dt"])
    else:
        data = loadmat(out)
        arrays = {key: data[key] for key in "ABCD"}
        names = [str(np.squeeze(name)) for name in np.ravel(data["output_names"])]
        dt = float(np.squeeze(data["dt"]))
    for key in "ABCD":
        np.testing.assert_array_equal(arrays[key], getattr(expected, key))
    assert names == expected.output_names
    assert dt == pytest.approx(1e-4)


def test_bode_command_reports_the_reduction(tmp_path, capsys):
    figure = tmp_path / "bode.png"
    assert main(["bode", "--elements", "6", "--closed-loop", "--controller", "collocated",
                 "--reduced-order", "10", "--plot", str(figure), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["dc_gain"] == pytest.approx(1.0, rel=1e-6)  # the loop holds its setpoint
    assert summary["error_on_grid"] <= summary["error_bound"] * (1 + 1e-6)
    assert figure.stat().st_size > 10_000
    assert main(["export-model", "--out", str(tmp_path / "m.txt")]) == 2
    assert "--format" in capsys.readouterr().err


def test_closed_loop_about_another_setpoint_has_that_equilibriums_poles():
    around = (8e-6, -5e-6)
    model = state_space.linearize(closed_loop=True, controller="collocated",
                                  elements=ELEMENTS, around=around)
    loop = controllers.make_loop(*controllers.COLLOCATED_GAINS, elements=ELEMENTS,
                                 feedback="actuator")
    expected = np.asarray(loop.stability(np.array(around)).eigenvalues)
    assert matched_relative_distance(expected, model.poles) < 1e-9
    # The loop still holds its setpoint there: unit static gain from reference to tip.
    dc = model.select(inputs=["reference_x"], outputs=["tip_x"]).frequency_response([0.0])
    assert dc[0, 0, 0].real == pytest.approx(1.0, rel=1e-6)
    with pytest.raises(ValueError, match="around"):
        state_space.linearize(elements=4, around=around)  # the plant: about rest only
    with pytest.raises(ValueError, match="around"):
        state_space.linearize(closed_loop=True, elements=4, around=(np.nan, 0.0))
