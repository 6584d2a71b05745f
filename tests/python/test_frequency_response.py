"""Frequency-response identification on the simulated rig (issue 16): the response of a known
linear system recovered within its standard errors, the first mode and damping of a plant off
the model against its own eigenvalues, the model update moving the model to the plant, and the
refusals."""

import json

import numpy as np
import pytest
from scipy import signal

from phrod import Robot
from phrod.analysis.state_space import linearize
from phrod.identification.frequency_response import (
    fit_first_mode,
    measure_frequency_response,
)
from phrod.identification.model_update import robot_with, update_model

ELEMENTS = 6
NOMINAL = Robot.preset("fiber")
#: A plant off the model in each parameter the update fits.
OFF = {"youngs_modulus": 9e9 * 1.1, "rod_damping_factor": 1.3, "stiffness": 27.5713 * 0.9,
       "damping": 0.2821 * 1.15}


@pytest.fixture(scope="module")
def off_plant():
    return robot_with(NOMINAL, OFF)


@pytest.fixture(scope="module")
def off_response(off_plant):
    return measure_frequency_response(off_plant, robot=NOMINAL, elements=ELEMENTS,
                                      period_s=0.5, periods=3, transient_periods=2)


def true_first_mode(plant, elements, axis="x"):
    """The first bending mode of the plant's linearisation: the least-damped eigenvalue
    between 10 and 100 Hz that the axis's voltage drives and its tip sees (the eigenvalues of
    the analytic Jacobian, independent of the experiment and of the fit)."""
    kt, bt = plant.controller_gains()
    loop = plant.make_loop(kt, bt, elements=elements)
    A = np.asarray(loop.plant_linearization())
    B = np.zeros(A.shape[0])
    B[loop.rod_state_size + 2 + "xy".index(axis)] = 1.0  # the force on the tube's momentum
    model = linearize(plant, elements=elements, inputs=[f"voltage_{axis}"],
                      outputs=[f"tip_{axis}"])
    values, vectors = np.linalg.eig(A)
    seen = np.abs((model.C @ vectors)[0] * np.linalg.solve(vectors, B))
    band = ((np.abs(values) > 2 * np.pi * 10) & (np.abs(values) < 2 * np.pi * 100) &
            (values.imag > 0) & (seen > 1e-6 * seen.max()))
    candidates = values[band]
    mode = candidates[np.argmin(-candidates.real / np.abs(candidates))]
    return abs(mode) / (2 * np.pi), -mode.real / abs(mode)


def test_the_tube_alone_is_recovered_within_its_standard_errors():
    # The rigid plant: the tube with a massless fibre, advanced exactly. Its sampled response
    # is the ZOH discretisation of (1 / ff) / (M s^2 + b s + K), delayed by the latency.
    response = measure_frequency_response(NOMINAL, rigid=True, band_hz=(2.0, 200.0),
                                          period_s=0.5, periods=6, transient_periods=1)
    tube = NOMINAL.actuator
    continuous = ([1.0 / tube.force_factor_v_per_n],
                  [tube.mass_kg, tube.damping_n_s_per_m, tube.stiffness_n_per_m])
    numerator, denominator, _ = signal.cont2discrete(continuous, response.sample_period,
                                                     method="zoh")
    _, exact = signal.freqz(numerator.ravel(), denominator, worN=response.frequencies_hz,
                            fs=1.0 / response.sample_period)
    exact = exact * np.exp(-1j * response.omega * response.sample_period *
                           response.latency_periods)
    for values, errors in ((response.tube, response.tube_standard_error),
                           (response.tip, response.tip_standard_error)):
        normalised = np.abs(values - exact) / errors
        assert np.mean(normalised < 3.0) >= 0.95
        # The standard errors are the scatter's: the normalised misfit is of order one.
        assert 0.3 < np.sqrt(np.mean(normalised**2)) < 2.0
    # Coherence near 1 where the response stands far above the noise (the low lines).
    assert np.all(response.tube_coherence[response.frequencies_hz < 50] > 0.999)
    assert np.all((response.tube_coherence > 0) & (response.tube_coherence <= 1 + 1e-12))
    frd = response.frd("tube")
    assert np.allclose(frd.omega, 2 * np.pi * response.frequencies_hz)


def test_first_mode_and_damping_of_a_plant_off_the_model(off_plant, off_response):
    frequency, damping = true_first_mode(off_plant, ELEMENTS)
    nominal_frequency, _ = true_first_mode(NOMINAL, ELEMENTS)
    assert abs(frequency / nominal_frequency - 1) > 0.03  # the plant is off the model
    mode = fit_first_mode(off_response)
    assert mode.frequency_hz == pytest.approx(frequency, rel=0.005)
    assert mode.damping_ratio == pytest.approx(damping, rel=0.10)
    static_gain = 1.0 / (off_plant.actuator.force_factor_v_per_n *
                         off_plant.actuator.stiffness_n_per_m)
    assert mode.static_gain_m_per_v == pytest.approx(static_gain, rel=0.01)
    summary = mode.summary()
    for key in ("first_mode_hz", "first_mode_damping_ratio", "static_gain_um_per_v"):
        assert np.isfinite(summary[key])


def test_the_y_axis_is_the_turned_rod_s_x_axis(off_plant):
    # The fibre's damping differs between its bending planes (Table 6): the y axis's mode
    # is damped differently from the x axis's, and the experiment on the turned rod sees it.
    response = measure_frequency_response(off_plant, robot=NOMINAL, elements=ELEMENTS,
                                          axis="y", period_s=0.5, periods=3,
                                          transient_periods=2)
    frequency, damping = true_first_mode(off_plant, ELEMENTS, "y")
    _, damping_x = true_first_mode(off_plant, ELEMENTS, "x")
    assert abs(damping / damping_x - 1) > 0.1
    mode = fit_first_mode(response)
    assert mode.frequency_hz == pytest.approx(frequency, rel=0.005)
    assert mode.damping_ratio == pytest.approx(damping, rel=0.10)


def test_the_update_moves_the_model_to_the_plant(off_response, tmp_path):
    result, updated = update_model(off_response, NOMINAL, elements=ELEMENTS)
    for name, true in OFF.items():
        assert result.parameters[name] == pytest.approx(true, rel=0.02), name
        assert result.identifiable[name]
    assert result.nrmse["nrmse_after"] < 0.05 * result.nrmse["nrmse_before"]
    path = updated.save(tmp_path / "updated.toml")
    loaded = Robot.load(path)
    assert loaded.rod.youngs_modulus_pa == pytest.approx(OFF["youngs_modulus"], rel=0.02)
    assert loaded.actuator.stiffness_n_per_m == pytest.approx(OFF["stiffness"], rel=0.02)


def test_length_and_modulus_together_are_nearly_confounded(off_response):
    # The first mode fixes sqrt(E) / L^2: E and L fitted together are almost fully
    # correlated (only the fibre's small mass loading of the tube tells them apart).
    names = ("youngs_modulus", "length", "rod_damping_factor", "stiffness", "damping")
    result, _ = update_model(off_response, NOMINAL, elements=ELEMENTS, parameters=names)
    assert abs(result.correlations[0, 1]) > 0.99
    relative = {name: result.standard_errors[name] / result.parameters[name] for name in names}
    assert relative["youngs_modulus"] > 10 * relative["stiffness"]


@pytest.mark.parametrize("options, message", [
    (dict(axis="z"), "axis"),
    (dict(line_amplitude_v=50.0), "linear range"),
    (dict(band_hz=(1.0, 6000.0)), "Nyquist"),
    (dict(period_s=0.50005), "whole number"),
    (dict(periods=1), "periods"),
    (dict(band_hz=(0.2, 0.4)), "no line"),
    (dict(line_amplitude_v=float("nan")), "line_amplitude_v"),
])
def test_bad_experiments_are_refused(options, message):
    with pytest.raises(ValueError, match=message):
        measure_frequency_response(NOMINAL, elements=ELEMENTS, **options)


def test_bad_updates_are_refused(off_response):
    with pytest.raises(ValueError, match="unknown"):
        update_model(off_response, NOMINAL, parameters=("mass_of_the_moon",))
    with pytest.raises(ValueError, match="empty"):
        update_model(off_response, NOMINAL, parameters=())
    with pytest.raises(ValueError, match="output"):
        off_response.frd("voltage")


def test_cli_frequency_response_json_and_robot_file(tmp_path, capsys, off_plant):
    from phrod.cli import main

    plant = off_plant.save(tmp_path / "plant.toml")
    out = tmp_path / "updated.toml"
    code = main(["rig", "frequency-response", "--plant", str(plant), "--elements",
                 str(ELEMENTS), "--period-s", "0.5", "--periods", "2", "--transient-periods",
                 "2", "--update-model", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    frequency, damping = true_first_mode(off_plant, ELEMENTS)
    assert summary["first_mode_hz"] == pytest.approx(frequency, rel=0.005)
    assert summary["first_mode_damping_ratio"] == pytest.approx(damping, rel=0.1)
    assert summary["static_gain_um_per_v"] > 0
    assert Robot.load(out).rod.youngs_modulus_pa == pytest.approx(OFF["youngs_modulus"],
                                                                  rel=0.02)
