"""The on-line mode estimator (phrod._core.ModeEstimator, include/phrod/control/mode_estimator.hpp)
and the model update from it: its RLS against numpy's batch least squares on the same data (the
mode's block means, the tube's state-variable filter and its noise compensation, rebuilt here),
its convergence on the simulated rig from the nominal model to a plant off it (the reference:
the plant's own linearisation, computed apart), held at its prior when nothing excites, bad
configurations refused, the reduced model refreshed to the plant's own, and the CLI. The C++
side (batch equality in Eigen, a known system, the tube's gain in closed loop, no heap, the C
API) is tests/cpp/test_mode_estimator.cpp."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_lyapunov

from phrod import Robot, _core
from phrod.identification.mode_estimation import (
    DEFAULT_TOLERANCES,
    estimate_on_rig,
    true_values,
    updated_robot,
)
from phrod.identification.model_update import robot_with

ELEMENTS = 6
NOMINAL = Robot.preset("fiber")
#: The plant of the brief: the fibre 20 % stiffer, the tube 15 % softer.
OFF_MODEL = robot_with(NOMINAL, {"youngs_modulus": 9e9 * 1.2, "stiffness": 27.5713 * 0.85})


def _filter_matrices(cutoff_hz, period):
    """F(s) = wc^3 / (s + wc)^3 on the normalised states [x, x' / wc, x'' / wc^2], exact for an
    input held over the period (scipy's expm, apart from the estimator's own series)."""
    wc = 2 * np.pi * cutoff_hz
    generator = np.zeros((4, 4))
    generator[:3, :3] = wc * np.array([[0, 1, 0], [0, 0, 1], [-1, -3, -3]])
    generator[2, 3] = wc
    exponential = expm(generator * period)
    return exponential[:3, :3], exponential[:3, 3]


def test_rls_equals_numpy_batch_least_squares_on_the_same_data():
    decimation, latency, forgetting, p0, cutoff, period = 4, 2, 0.99, 50.0, 20.0, 1e-3
    noise = 20e-9
    estimator = _core.ModeEstimator(sample_period=period, decimation=decimation,
                                    tube_decimation=decimation, tube_filter_hz=cutoff,
                                    latency_periods=latency, forgetting_factor=forgetting,
                                    initial_covariance=p0, covariance_limit=1e12,
                                    excitation_threshold=0.0, first_mode_hz=20.0,
                                    tube_frequency_hz=30.0, sensor_noise=noise,
                                    out_of_band_limit=1.0)  # white data: no band check
    start_mode, start_tube = estimator.mode_parameters, estimator.tube_parameters
    rng = np.random.default_rng(4)
    n = 2400
    voltage = rng.normal(0.0, 10.0, n)
    tube = np.convolve(rng.normal(0.0, 1e-6, n), np.ones(8) / 8, mode="same")
    tip = tube + np.convolve(rng.normal(0.0, 3e-7, n), [0.5, 0.3, 0.2], mode="same")
    estimator.run(voltage, tube, tip)
    # The estimator's data, rebuilt here: the voltage delayed by latency + 1 periods, from the
    # first period whose delayed voltage is known, normalised by 1 µm and 10 V.
    delay = latency + 1
    aligned_u = voltage[:-delay][:n - delay] / 10.0
    aligned_p, aligned_t = tube[delay:] / 1e-6, tip[delay:] / 1e-6

    def batch(phi, y, start):
        count = len(y)
        weights = np.sqrt(forgetting ** (count - 1 - np.arange(count)))
        prior = np.sqrt(forgetting ** count / p0) * np.eye(5)
        rows = np.vstack([phi * weights[:, None], prior])
        rhs = np.concatenate([y * weights, prior @ start])
        return np.linalg.lstsq(rows, rhs, rcond=None)[0], rows, rhs, weights

    # The mode: block means over `decimation` periods.
    blocks = (n - delay) // decimation
    mean = lambda x: x[:blocks * decimation].reshape(blocks, decimation).mean(axis=1)  # noqa
    p = mean(aligned_p)
    d = mean(aligned_t) - mean(aligned_p)
    k = np.arange(2, blocks)
    theta, *_ = batch(np.column_stack([d[k - 1], d[k - 2], p[k], p[k - 1], p[k - 2]]), d[k],
                      start_mode)
    np.testing.assert_allclose(estimator.mode_parameters, theta, rtol=1e-9, atol=1e-10)

    # The tube: the state-variable filter at every period (the voltage held, the positions the
    # mean of two consecutive samples), sampled every `decimation` periods after 12 / wc.
    transition, entry = _filter_matrices(cutoff, period)
    warmup = int(np.ceil(12.0 / (2 * np.pi * cutoff * period)))
    deflection = aligned_t - aligned_p
    states = np.zeros((3, 3))  # rows: voltage, tube, deflection
    previous = np.array([aligned_p[0], deflection[0]])
    rows, outputs = [], []
    for j in range(aligned_u.size):
        current = np.array([aligned_p[j], deflection[j]])
        inputs = np.array([aligned_u[j], *(0.5 * (current + previous))])
        previous = current
        states = states @ transition.T + inputs[:, None] * entry[None, :]
        if j + 1 > warmup and (j + 1 - warmup) % decimation == 0:
            rows.append([*states[1], *states[2, :2]])
            outputs.append(states[0, 0])
    phi, y = np.array(rows), np.array(outputs)
    theta, weighted_rows, weighted_rhs, weights = batch(phi, y, start_tube)
    np.testing.assert_allclose(estimator.tube_parameters, theta, rtol=1e-9, atol=1e-10)
    assert estimator.estimate["tube_updates"] == y.size

    # Its bias compensation: the filtered noise's covariance N (a discrete Lyapunov equation
    # of the filter with the sample noise entering as a mean of two samples, solved by scipy)
    # taken off the normal equations W times, W the weights' sum.
    step = np.zeros((4, 4))
    step[:3, :3] = transition
    step[:3, 3] = 0.5 * entry
    inlet = np.append(0.5 * entry, 1.0)
    unit = solve_discrete_lyapunov(step, np.outer(inlet, inlet))[:3, :3]
    r2 = (noise / 1e-6) ** 2
    covariance = np.zeros((5, 5))
    covariance[:3, :3] = r2 * unit
    covariance[3:, 3:] = 2 * r2 * unit[:2, :2]
    covariance[:3, 3:] = -r2 * unit[:, :2]
    covariance[3:, :3] = -r2 * unit[:2, :]
    information = weighted_rows.T @ weighted_rows
    compensated = np.linalg.solve(information - np.sum(weights ** 2) * covariance,
                                  weighted_rows.T @ weighted_rhs)
    np.testing.assert_allclose(estimator.tube_compensated_parameters, compensated, rtol=1e-7,
                               atol=1e-9)


def test_converges_on_the_rig_from_the_nominal_model_to_a_plant_off_it():
    truth = true_values(OFF_MODEL, ELEMENTS)
    run = estimate_on_rig(NOMINAL, plant=OFF_MODEL, controller="observer", duration=4.0,
                          elements=ELEMENTS, seed=2)
    # The prior (the nominal model) is off by more than the tolerance; the estimate is not.
    prior_errors = {key: run.prior[key] / truth[key] - 1 for key in DEFAULT_TOLERANCES}
    assert abs(prior_errors["first_mode_hz"]) > 0.05
    assert abs(prior_errors["static_gain_m_per_v"]) > 0.1
    errors = run.errors()
    for key, tolerance in DEFAULT_TOLERANCES.items():
        assert abs(errors[key]) < tolerance, (key, errors[key])
    assert run.refusal() is None and run.summary()["trusted"]
    assert run.final["out_of_band_share"] < 0.2
    assert run.final["mode_updates"] > 100 and run.final["tube_updates"] > 100
    assert np.all(np.isfinite(run.history["first_mode_hz"]))
    settled = run.convergence_time_s(DEFAULT_TOLERANCES)
    assert all(value is not None and value < 3.0 for value in settled.values()), settled
    # The model update from it: the updated robot's first mode is the estimate's.
    updated = updated_robot(NOMINAL, run.final, ELEMENTS)
    assert true_values(updated, ELEMENTS)["first_mode_hz"] == pytest.approx(
        run.final["first_mode_hz"], rel=2e-3)
    assert updated.actuator.stiffness_n_per_m == pytest.approx(27.5713 * 0.85, rel=0.02)


#: The robustness study's plant where the observer law with the nominal model is marginal (the
#: hypercube's 2-sample plan, seed 0): the fibre 19 % longer, the tube 20 % stiffer.
LONG_FIBRE = robot_with(NOMINAL, {"youngs_modulus": 9e9 * 1.073, "rod_damping_factor": 0.946,
                                  "length": 0.05 * 1.192, "stiffness": 27.5713 * 1.197,
                                  "damping": 0.2821 * 1.037})


def test_refused_when_the_loop_oscillates_above_the_models_band():
    # Beside the observer law on the long fibre the loop oscillates at the second mode (138 Hz
    # at n = 10, above the 100 Hz Nyquist rate of the 200 Hz blocks) and saturates: the mode
    # model fitted the alias (+137 % before the check). The band monitor flags it and the run's
    # estimate is refused, with the reason, and no model update is made from it.
    run = estimate_on_rig(NOMINAL, plant=LONG_FIBRE, controller="observer", duration=2.5,
                          elements=ELEMENTS, seed=2)
    bits = _core.ESTIMATOR_STATUS_BITS
    assert run.final["status"] & bits["out_of_band"]
    assert run.final["out_of_band_share"] > 0.5
    assert run.out_of_band_from_s() is not None
    reason = run.refusal()
    assert reason is not None and "linear range" in reason and "observer" in reason
    summary = run.summary()
    assert not summary["trusted"] and summary["refusal"] == reason
    # The estimate it holds is indeed wrong (what the refusal protects against).
    assert abs(run.errors()["first_mode_damping_ratio"]) > 1.0
    with pytest.raises(ValueError, match="out_of_band"):
        updated_robot(NOMINAL, run.final, ELEMENTS)


def test_held_at_its_prior_when_nothing_excites_the_loop():
    run = estimate_on_rig(NOMINAL, plant=OFF_MODEL, controller="collocated", duration=1.5,
                          elements=ELEMENTS, excitation=False, seed=1)
    bits = _core.ESTIMATOR_STATUS_BITS
    assert run.final["mode_updates"] == 0 and run.final["tube_updates"] == 0
    assert run.final["status"] & bits["mode_from_prior"]
    assert run.final["status"] & bits["mode_not_excited"]
    assert run.final["first_mode_hz"] == run.prior["first_mode_hz"]
    assert run.final["static_gain_m_per_v"] == run.prior["static_gain_m_per_v"]
    assert np.all(np.isfinite(run.history["first_mode_hz"]))


@pytest.mark.parametrize("options, field", [
    ({"forgetting_factor": 1.5}, "forgetting_factor"),
    ({"decimation": 0}, "decimation"),
    ({"first_mode_hz": 200.0}, "first_mode_hz"),
    ({"sensor_noise": -1e-9}, "sensor_noise"),
    ({"latency_periods": 20}, "latency_periods"),
    ({"tube_filter_hz": 900.0}, "tube_filter_hz"),
    ({"out_of_band_limit": 1.5}, "out_of_band_limit"),
])
def test_bad_configuration_refused_naming_the_field_and_its_value(options, field):
    with pytest.raises(ValueError, match=field) as caught:
        _core.ModeEstimator(**options)
    assert f"{field} = {next(iter(options.values())):g}" in str(caught.value)


def test_refreshed_reduced_model_is_the_plants_own():
    # The embedded model update (model_refresh.hpp) moves the nominal reduced model's bending
    # pair and K to the plant's true values: its mode and stiffness are then the plant's own
    # reduced model's (derived apart, from the plant's full linearisation).
    nominal = NOMINAL.observer_model(ELEMENTS)
    plant = OFF_MODEL.observer_model(ELEMENTS)
    refreshed = _core.refresh_reduced_model(nominal, plant.first_mode_frequency_hz,
                                            plant.first_mode_damping_ratio, plant.stiffness)
    assert refreshed.first_mode_frequency_hz == pytest.approx(plant.first_mode_frequency_hz,
                                                              rel=1e-9)
    assert refreshed.first_mode_damping_ratio == pytest.approx(
        plant.first_mode_damping_ratio, rel=1e-8)
    assert refreshed.stiffness == pytest.approx(plant.stiffness, rel=1e-12)
    np.testing.assert_allclose(refreshed.dc_gain(), plant.dc_gain(), rtol=1e-9)
    with pytest.raises(ValueError, match="first_mode_damping_ratio = 1.5"):
        _core.refresh_reduced_model(nominal, 30.0, 1.5, 27.0)


def test_cli_rig_estimate(capsys, tmp_path):
    from phrod.cli import main

    code = main(["rig", "estimate", "--duration", "2.5", "--elements", str(ELEMENTS),
                 "--json", "--plot", str(tmp_path / "estimate.png"), "--update-model",
                 str(tmp_path / "updated.toml")])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    for key in ("first_mode_hz", "first_mode_damping_ratio", "static_gain_um_per_v",
                "first_mode_hz_standard_error", "truth", "convergence_time_s"):
        assert key in summary
    assert summary["first_mode_hz"] == pytest.approx(summary["truth"][0]["first_mode_hz"],
                                                     rel=DEFAULT_TOLERANCES["first_mode_hz"])
    assert (tmp_path / "estimate.png").stat().st_size > 0
    assert Robot.load(tmp_path / "updated.toml").rod.youngs_modulus_pa > 0


def test_cli_refuses_the_model_update_from_out_of_band_data(capsys, tmp_path):
    from phrod.cli import main

    plant = tmp_path / "long_fibre.toml"
    plant.write_text(LONG_FIBRE.to_toml(), encoding="utf-8")
    updated = tmp_path / "updated.toml"
    code = main(["rig", "estimate", "--plant", str(plant), "--controller", "observer",
                 "--duration", "2.5", "--elements", str(ELEMENTS), "--update-model",
                 str(updated)])
    assert code == 1
    assert "refused" in capsys.readouterr().err
    assert not updated.exists()
