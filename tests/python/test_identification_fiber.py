"""Fibre identification (thesis §5.4): round trips on synthetic free decays made with the
port-Hamiltonian rod and Table 6 damping, identifiability verdicts, validation on held-out
voltages, the voltage-to-deflection mapping, bad input, and the identify/synth fiber commands.

Short records (0.5 s at 2 kHz) on a coarse grid (n = 10) keep each fit at a few seconds; the
synthetic records and the fits use the same grid, so these tests check the estimator and its
error bars, not the discretisation."""

import json

import numpy as np
import pytest

from phrod import _core, identification
from phrod.cli import main
from phrod.records import Record, read_record

N = 10
SHORT = {"duration": 0.5, "sample_rate_hz": 2000.0, "elements": N}
TABLE_6 = identification.fiber_damping(_core.RodParams.fiber())
OFF_PLANE = ("bse_y", "bse_z", "bbt_x", "bbt_z")  # motion in the x-z plane never excites them


def _start(factor=1.5, names=identification.FIBER_PARAMETERS):
    return {name: factor * TABLE_6[name] for name in names}


def test_table_6_is_the_fibre_preset():
    assert TABLE_6 == pytest.approx({"bse_x": 1.0883e-6, "bse_y": 9.9051e-7, "bse_z": 6.0282e-7,
                                     "bbt_x": 4.6677e-7, "bbt_y": 3.4323e-7, "bbt_z": 1.3407e-6})


def test_voltage_maps_to_the_tube_stroke_and_tip_force_to_the_cantilever_deflection():
    # Tube stroke V / force_factor / K with Table 7 (independent arithmetic): 9.6 µm at 200 V.
    assert identification.tube_stroke(200.0) == pytest.approx(200.0 / 0.7557e6 / 27.5713,
                                                              rel=1e-12)
    assert identification.tube_stroke(200.0) == pytest.approx(9.6e-6, rel=1e-3)
    # Euler-Bernoulli cantilever: d = F L^3 / (3 E I) (shear adds 1e-5 here); the rod grid
    # reproduces it to its discretisation error (0.15 % at n = 10).
    rod = _core.RodParams.fiber()
    inertia = np.pi * rod.radius**4 / 4
    force = identification.tip_force_for_deflection(4.8e-6, rod=rod, elements=N)
    assert force * rod.length**3 / (3 * rod.youngs_modulus * inertia) == pytest.approx(
        4.8e-6, rel=3e-3)
    clean = identification.synthesize_fiber_release(voltage=100.0, noise_std=0.0, **SHORT)
    assert clean.displacement[0] == pytest.approx(identification.tube_stroke(100.0), rel=1e-9)
    assert clean.source == "synthetic fibre release 100 V"


def test_decay_shape_does_not_depend_on_the_deflection():
    # The nuisance initial deflection is linear (profiled out): the normalised decay is the
    # same for 1x and 3x the deflection, up to the geometric nonlinearity (d / L)^2 ~ 1e-8.
    rod = _core.RodParams.fiber()
    record = Record(time=np.arange(401) / 2000.0, displacement=np.zeros(401))
    small = identification.simulate_fiber_record(rod, record, 1e-7, elements=N)
    large = identification.simulate_fiber_record(rod, record, 3e-7, elements=N)
    assert np.max(np.abs(large / large[0] - small / small[0])) < 1e-6
    assert np.ptp(small / small[0]) > 1.0  # it does oscillate through zero


def test_non_uniform_sampling_is_resampled_onto_the_record_times():
    rod = _core.RodParams.fiber()
    uniform = Record(time=np.arange(1001) / 2000.0, displacement=np.zeros(1001))
    keep = np.sort(np.random.default_rng(11).choice(np.arange(1, 1001), 400, replace=False))
    keep = np.concatenate([[0], keep])
    jittered = Record(time=uniform.time[keep], displacement=np.zeros(keep.size))
    reference = identification.simulate_fiber_record(rod, uniform, 1e-7, elements=N)
    resampled = identification.simulate_fiber_record(rod, jittered, 1e-7, elements=N)
    assert np.max(np.abs(resampled - reference[keep])) < 1e-6 * np.ptp(reference)


@pytest.mark.parametrize("seed", [0, 1])
def test_round_trip_recovers_bbt_y_and_flags_the_rest(seed):
    record = identification.synthesize_fiber_release(voltage=100.0, seed=seed, **SHORT)
    result = identification.fit_fiber(record, elements=N, initial=_start())
    truth, value, error = TABLE_6["bbt_y"], result.parameters["bbt_y"], \
        result.standard_errors["bbt_y"]
    assert result.identifiable["bbt_y"]
    assert 0 < error < 0.1 * truth
    assert abs(value - truth) < 2 * error, (value, error)
    # Torsion, axial and out-of-plane damping do not touch an x decay: infinite errors, flagged,
    # left at their starting values.
    for name in OFF_PLANE:
        assert not result.identifiable[name], name
        assert result.standard_errors[name] == np.inf, name
        assert result.parameters[name] == pytest.approx(1.5 * TABLE_6[name], rel=1e-12)
    # bse_x moves the decay, but 0.5 s of it cannot tell it from bbt_y (correlation ~ -1).
    assert not result.identifiable["bse_x"]
    assert np.isfinite(result.standard_errors["bse_x"])
    i, j = result.names.index("bse_x"), result.names.index("bbt_y")
    assert result.correlations[i, j] < -0.9
    assert result.rank == 2
    # Residuals at the noise level: NRMSE = 20 nm / range.
    assert result.nrmse[record.source] == pytest.approx(20e-9 / np.ptp(record.displacement),
                                                        rel=0.1)
    assert result.nuisance["initial_deflection_m"] == pytest.approx(4.8e-6, rel=2e-3)
    assert 0 < result.simulation_time_s <= result.wall_time_s
    assert result.simulations <= 50


def test_held_out_voltages_score_at_the_noise_level():
    fit_record = identification.synthesize_fiber_release(voltage=100.0, seed=3, **SHORT)
    held_out = [identification.synthesize_fiber_release(voltage=v, seed=s, **SHORT)
                for v, s in ((60.0, 4), (80.0, 5))]
    result = identification.fit_fiber(fit_record, params=("bse_x", "bbt_y"), elements=N,
                                      initial=_start(names=("bse_x", "bbt_y")),
                                      validate=held_out)
    for record, volts in zip(held_out, (60.0, 80.0)):
        noise_level = 20e-9 / np.ptp(record.displacement)
        assert result.nrmse[record.source] == pytest.approx(noise_level, rel=0.1)
        deflection = result.nuisance[f"initial_deflection_m [{record.source}]"]
        assert deflection == pytest.approx(identification.tube_stroke(volts), rel=3e-3)


def test_y_axis_decay_determines_bbt_x_not_bbt_y():
    # Bending in the y-z plane turns about x: the roles of bbt_x and bbt_y swap.
    record = identification.synthesize_fiber_release(tip_force=-0.2e-6, axis="y", seed=6,
                                                     **SHORT)
    assert record.source == "synthetic fibre release -0.2 uN"
    result = identification.fit_fiber(record, params=("bbt_x", "bbt_y"), elements=N,
                                      initial=_start(names=("bbt_x", "bbt_y")))
    assert result.identifiable["bbt_x"] and not result.identifiable["bbt_y"]
    error = result.standard_errors["bbt_x"]
    assert abs(result.parameters["bbt_x"] - TABLE_6["bbt_x"]) < 2 * error
    assert result.nuisance["tip_force_N"] == pytest.approx(-0.2e-6, rel=3e-3)


def test_bse_x_flag_matches_the_profile_of_the_fit():
    # Independent of the linearised errors: hold bse_x at 0.1x and 10x Table 6 and refit bbt_y.
    # chi^2 changes by less than 1 (the data cannot tell the two apart: bse_x is rightly
    # flagged), while bbt_y moves along the valley by several of its conditional errors and
    # by less than its marginal error from the full fit (5.6 %, bse_x free).
    record = identification.synthesize_fiber_release(voltage=100.0, seed=1, **SHORT)
    chi_square, bbt_y, conditional = [], [], []
    for factor in (0.1, 10.0):
        fit = identification.fit_fiber(record, params=("bbt_y",), elements=N,
                                       initial={"bse_x": factor * TABLE_6["bse_x"]})
        chi_square.append(np.sum((record.displacement - fit.fitted[record.source]) ** 2)
                          / (20e-9) ** 2)
        bbt_y.append(fit.parameters["bbt_y"])
        conditional.append(fit.standard_errors["bbt_y"])
    assert abs(chi_square[0] - chi_square[1]) < 1.0, chi_square
    assert abs(bbt_y[0] - bbt_y[1]) > 5 * max(conditional)
    full = identification.fit_fiber(record, params=("bse_x", "bbt_y"), elements=N)
    assert not full.identifiable["bse_x"]
    assert abs(bbt_y[0] - bbt_y[1]) < full.standard_errors["bbt_y"]


def test_only_unidentifiable_parameters_come_out_flagged_not_fitted():
    record = identification.synthesize_fiber_release(voltage=100.0, seed=7, **SHORT)
    result = identification.fit_fiber(record, params=("bbt_z", "bse_z"), elements=N)
    assert result.rank == 0 and result.evaluations == 0
    assert not any(result.identifiable.values())
    assert result.parameters == pytest.approx({"bbt_z": TABLE_6["bbt_z"],
                                               "bse_z": TABLE_6["bse_z"]})


@pytest.mark.parametrize("kwargs,message", [
    ({"params": ("bse_q",)}, "unknown fibre parameter"),
    ({"params": ("bbt_y", "bbt_y")}, "twice"),
    ({"params": ()}, "params is empty"),
    ({"initial": {"bbt_y": 0.0}}, "bbt_y = 0.0"),
    ({"initial": {"bbt_w": 1e-7}}, "initial names unknown"),
    ({"initial": {"bse_x": -1e-7}}, "bse_x = -1e-07"),
    ({"release_time": 5.0}, "release time"),
])
def test_bad_fit_arguments_raise_clear_errors(kwargs, message):
    record = Record(time=np.arange(20) * 1e-3, displacement=np.linspace(1e-6, 0, 20))
    with pytest.raises(ValueError, match=message):
        identification.fit_fiber(record, elements=N, **kwargs)


def test_record_that_does_not_start_at_a_release_is_refused_until_trimmed():
    flat = Record(time=np.arange(20) * 1e-3, displacement=np.full(20, 3e-6), source="flat.csv")
    with pytest.raises(ValueError, match="flat.csv: .*not start at a release"):
        identification.fit_fiber(flat, elements=N)
    # 50 ms at rest before the release: refused as is, fitted once trimmed at the release.
    decay = identification.synthesize_fiber_release(voltage=100.0, seed=10, **SHORT)
    rest = np.arange(1, 101)[::-1] / -2000.0
    late = Record(time=np.concatenate([rest, decay.time]),
                  displacement=np.concatenate([np.zeros(100), decay.displacement]),
                  source="late.csv")
    with pytest.raises(ValueError, match="late.csv: .*not start at a release"):
        identification.fit_fiber(late, params=("bbt_y",), elements=N)
    result = identification.fit_fiber(late, params=("bbt_y",), elements=N, release_time=0.0)
    assert abs(result.parameters["bbt_y"] - TABLE_6["bbt_y"]) < 2 * result.standard_errors[
        "bbt_y"]
    assert len(result.fitted["late.csv"]) == len(decay.time)


@pytest.mark.parametrize("kwargs,message", [
    ({}, "exactly one"),
    ({"voltage": 100.0, "tip_force": 1e-7}, "exactly one"),
    ({"voltage": 0.0}, "voltage"),
    ({"tip_force": float("nan")}, "tip_force"),
    ({"voltage": 100.0, "axis": "z"}, "axis"),
    ({"voltage": 100.0, "noise_std": -1.0}, "noise_std"),
])
def test_bad_synthesis_arguments_raise_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        identification.synthesize_fiber_release(**kwargs)


def test_identify_and_synth_fiber_commands(tmp_path, capsys):
    data, held_out = tmp_path / "decay_100V.csv", tmp_path / "decay_60V.csv"
    common = ["--duration", "0.5", "--rate-hz", "2000", "--elements", str(N)]
    assert main(["synth", "fiber", "--voltage", "100", "--seed", "8", *common,
                 "--out", str(data)]) == 0
    assert main(["synth", "fiber", "--voltage", "60", "--seed", "9", *common,
                 "--out", str(held_out)]) == 0
    assert read_record(data).column == "tip_x_um"
    capsys.readouterr()
    figure = tmp_path / "fit.png"
    assert main(["identify", "fiber", "--data", str(data), "--validate", str(held_out),
                 "--params", "bse_x,bbt_y,bbt_z", "--elements", str(N), "--json",
                 "--plot", str(figure)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary["parameters"]) == {"bse_x", "bbt_y", "bbt_z"}
    assert set(summary["standard_errors"]) == set(summary["identifiable"]) == \
        set(summary["parameters"])
    assert set(summary["nrmse"]) == {str(data), str(held_out)}
    assert summary["identifiable"] == {"bse_x": False, "bbt_y": True, "bbt_z": False}
    assert summary["standard_errors"]["bbt_z"] is None  # infinite -> null in JSON
    assert summary["parameters"]["bbt_y"] == pytest.approx(TABLE_6["bbt_y"], rel=0.15)
    assert figure.stat().st_size > 10_000


def test_identify_fiber_command_rejects_a_bad_file(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,tip_x\n" + "".join(f"{k * 1e-3},{k}\n" for k in range(20)))
    assert main(["identify", "fiber", "--data", str(bad)]) == 2
    assert "names no unit" in capsys.readouterr().err
    assert main(["identify", "fiber", "--data", str(bad), "--params", "bse_w"]) == 2
