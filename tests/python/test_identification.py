"""Identification round trips on synthetic records made from known parameters, record
checks, and the identify/synth commands."""

import json

import numpy as np
import pytest

from phrod import identification
from phrod.cli import main
from phrod.records import Record, read_record, write_record

TABLE_7 = {"stiffness": 27.5713, "damping": 0.2821, "force_factor": 0.7557e6}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_piezo_fit_recovers_table_7_within_two_standard_errors(seed):
    record = identification.synthesize_piezo_step(seed=seed, noise_std=20e-9)
    result = identification.fit_piezo(record)
    for name, truth in TABLE_7.items():
        assert result.identifiable[name], name
        error = result.standard_errors[name]
        assert 0 < error < 0.01 * truth, (name, error)
        assert abs(result.parameters[name] - truth) < 2 * error, (name, result.parameters[name])
    assert result.rank == 3
    # Residuals at the noise level: NRMSE = 20 nm / 9.6 µm range.
    assert result.nrmse[record.source] == pytest.approx(20e-9 / np.ptp(record.displacement),
                                                        rel=0.15)


def test_piezo_standard_errors_are_calibrated():
    # Over many noise realisations about 95 % of the estimates fall within 2 standard errors:
    # the reported errors are neither optimistic nor padded.
    inside, total = 0, 0
    for seed in range(100, 140):
        result = identification.fit_piezo(identification.synthesize_piezo_step(seed=seed))
        for name, truth in TABLE_7.items():
            inside += abs(result.parameters[name] - truth) < 2 * result.standard_errors[name]
            total += 1
    assert 0.85 <= inside / total <= 1.0, inside / total


def test_piezo_fit_with_free_mass_flags_the_unidentifiable_direction():
    # A step determines K/M, b/M and M * force factor only: direction (1, 1, -1, 1) in logs.
    record = identification.synthesize_piezo_step(seed=3)
    result = identification.fit_piezo(record, free_mass=True)
    assert result.rank == 3
    assert not any(result.identifiable.values())
    p = result.parameters
    assert p["stiffness"] / p["mass"] == pytest.approx(27.5713 / 1e-3, rel=5e-3)
    assert p["damping"] / p["mass"] == pytest.approx(0.2821 / 1e-3, rel=5e-3)
    assert p["force_factor"] * p["mass"] == pytest.approx(0.7557e6 * 1e-3, rel=5e-3)


def test_validation_records_score_at_the_noise_level():
    fit_record = identification.synthesize_piezo_step(voltage=200.0, seed=4)
    held_out = identification.synthesize_piezo_step(voltage=120.0, seed=5)
    held_out.source = "held-out 120 V"
    result = identification.fit_piezo(fit_record, validate=[held_out])
    assert result.nrmse["held-out 120 V"] < 2.5 * 20e-9 / np.ptp(held_out.displacement)


def test_record_round_trip_keeps_si_values(tmp_path):
    record = identification.synthesize_piezo_step(seed=6, duration=0.05)
    path = write_record(tmp_path / "step.csv", record, unit="um", name="actuator")
    header = path.read_text().splitlines()[0]
    assert header == "t_s,actuator_x_um,voltage_V"
    loaded = read_record(path)
    np.testing.assert_allclose(loaded.displacement, record.displacement, rtol=1e-15, atol=1e-21)
    np.testing.assert_array_equal(loaded.time, record.time)
    assert loaded.axis == "x"


@pytest.mark.parametrize("text,message", [
    ("t_s,tip_x_um\n" + "".join(f"{k * 0.1},{k}\n" for k in range(5)), "too few"),
    ("t_s,tip_x_um\n" + "".join(f"{(k if k != 7 else 6) * 0.1},{k}\n" for k in range(20)),
     "increase strictly"),
    ("t_s,tip_x_um\n" + "".join(f"{k * 0.1},{'nan' if k == 3 else k}\n" for k in range(20)),
     "sample 3"),
    ("t_s,tip_x\n" + "".join(f"{k * 0.1},{k}\n" for k in range(20)), "names no unit"),
    ("time,tip_x_um\n" + "".join(f"{k * 0.1},{k}\n" for k in range(20)), "t_s"),
    ("t_s,tip_x_um\n0.0,abc\n", "not a number"),
])
def test_bad_records_raise_clear_errors(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        read_record(path)


def test_axis_and_unit_come_from_the_column_name(tmp_path):
    path = tmp_path / "y.csv"
    path.write_text("t_s,tip_y_m\n" + "".join(f"{k * 0.1},{k * 1e-6}\n" for k in range(12)))
    record = read_record(path)
    assert record.axis == "y"
    assert record.displacement[5] == pytest.approx(5e-6)


def test_identify_and_synth_commands(tmp_path, capsys):
    data = tmp_path / "step.csv"
    assert main(["synth", "piezo", "--seed", "7", "--out", str(data)]) == 0
    capsys.readouterr()
    figure = tmp_path / "fit.png"
    assert main(["identify", "piezo", "--data", str(data), "--json", "--plot", str(figure)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary["parameters"]) == {"stiffness", "damping", "force_factor"}
    for key in ("standard_errors", "identifiable", "nrmse"):
        assert set(summary[key]) >= ({str(data)} if key == "nrmse" else set(summary["parameters"]))
    assert summary["parameters"]["stiffness"] == pytest.approx(27.5713, rel=0.01)
    assert figure.stat().st_size > 10_000


def test_piezo_record_without_voltage_is_refused():
    record = Record(time=np.linspace(0, 1, 20), displacement=np.zeros(20))
    with pytest.raises(ValueError, match="voltage_V"):
        identification.fit_piezo(record)
