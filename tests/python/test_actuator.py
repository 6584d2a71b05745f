"""The real tube (issue 15): the robot file's [actuator.hysteresis] and [actuator.creep], the
nonlinear tube on the simulated rig, the open-loop experiments ``phrod rig hysteresis|creep``
and their JSON contract, the compensation (the same C++ inverse in the Python path and in the
embedded controller), and ``phrod synth piezo --waveform``.

References are independent of the code under test: the linear tube's exact ZOH response
(PiezoTube.voltage_response) for the wiring, an analytic ellipse for the loop metrics, the
logarithmic creep law for the preset, and the uncompensated controller's own voltages for the
compensated one.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

from phrod import Robot, RobotFileError, _core
from phrod.analysis.hysteresis import creep_fraction, hysteresis_metrics
from phrod.cli import main
from phrod.robot import PRESET_FOLDER
from phrod.scenarios import actuator, rig

NONLINEAR = Robot.preset("fiber").with_actuator("nonlinear")
PERIOD = 1e-4


def quiet(model: _core.SensorModel) -> _core.SensorModel:
    model.noise_std, model.quantum, model.latency_periods = 0.0, 0.0, 0
    return model


# ---- the robot file -------------------------------------------------------------------------

def test_nonlinear_sections_round_trip_through_a_file(tmp_path):
    path = NONLINEAR.save(tmp_path / "tube.toml")
    again = Robot.load(path)
    assert again == NONLINEAR
    assert again.actuator.hysteresis.weights[0] == 0.6654
    assert again.actuator.creep.time_constants_s == (0.01, 0.1, 1.0, 10.0, 100.0)
    assert again.actuator.amplifier.bandwidth_hz == 10000.0
    assert repr(again.tube_nonlinearity()) == repr(NONLINEAR.tube_nonlinearity())
    # The shipped fibre has neither: the identity map, today's linear tube.
    assert Robot.preset("fiber").tube_nonlinearity().is_identity
    assert not Robot.preset("fiber").actuator.is_nonlinear


BASE = (Robot.preset("fiber").to_toml().split("# [actuator.hysteresis]")[0])


@pytest.mark.parametrize("table, pattern", [
    ("[actuator.hysteresis]\nthresholds_v = [0.0, 10.0]\nweights = [1.0]\n",
     r"actuator\.hysteresis\.weights: has 1 entries and thresholds_v 2"),
    ("[actuator.hysteresis]\nthresholds_v = [1.0]\nweights = [1.0]\n",
     r"actuator\.hysteresis\.thresholds_v: PrandtlIshlinskiiParams\.thresholds\[0\] = 1 is "
     r"invalid: the first play's threshold must be 0"),
    ("[actuator.hysteresis]\nthresholds_v = [0.0, 10.0]\nweights = [1.0, -1.0]\n",
     r"actuator\.hysteresis\.weights: .*partial sum .* must be > 0"),
    ("[actuator.hysteresis]\nthresholds_v = []\nweights = []\n",
     r"actuator\.hysteresis\.thresholds_v: \[\] is invalid: it must be an array of 1 to 16"),
    ("[actuator.creep]\nweights = [0.01]\ntime_constants_s = [-1.0]\n",
     r"actuator\.creep\.time_constants_s\[0\]: -1\.0 s is invalid"),
    ("[actuator.creep]\nweights = [0.01]\ntime_constants_s = [1.0]\ngain = 0\n",
     r"actuator\.creep\.gain: 0\.0 is invalid"),
    ("[actuator.creep]\nweights = [0.01]\n", r"actuator\.creep\.time_constants_s: missing"),
    ("[actuator.creep]\nweight = [0.01]\n", r"actuator\.creep\.weight: unknown key"),
])
def test_bad_nonlinear_tables_name_the_key(table, pattern):
    with pytest.raises(RobotFileError, match=pattern):
        Robot.from_toml(BASE + table)


def test_compensation_without_a_nonlinear_tube_is_refused():
    text = Robot.preset("fiber").to_toml().replace("compensate_actuator = false",
                                                   "compensate_actuator = true")
    with pytest.raises(RobotFileError, match=r"controller\.compensate_actuator: true is "
                                             r"invalid without \[actuator\.hysteresis\]"):
        Robot.from_toml(text)


def test_actuator_files_are_checked(tmp_path):
    empty = tmp_path / "empty.toml"
    empty.write_text("[actuator]\nmass_kg = 0.002\n")
    with pytest.raises(RobotFileError, match=r"has none of the tables"):
        Robot.preset("fiber").with_actuator(empty)
    with pytest.raises(RobotFileError, match=r"cannot be read"):
        Robot.preset("fiber").with_actuator(tmp_path / "missing.toml")


def test_some_tables_of_an_actuator_file_can_be_taken_alone(tmp_path):
    linear = Robot.preset("fiber")
    coupled = linear.with_actuator("nonlinear", tables=("coupling",))
    # The preset's coupling, the rest of the tube as the linear robot's (compared with the
    # tables of the file as TOML parses them, not with the code under test).
    preset = tomllib.loads((PRESET_FOLDER / "pt230_nonlinear.toml").read_text())["actuator"]
    data, plain = coupled.as_dict()["actuator"], linear.as_dict()["actuator"]
    assert data["coupling"] == preset["coupling"]
    assert {key: value for key, value in data.items() if key != "coupling"} == {
        key: value for key, value in plain.items() if key != "coupling"}
    tube = linear.with_actuator("nonlinear", tables=("hysteresis", "creep")).as_dict()
    assert tube["actuator"]["hysteresis"]["weights"] == preset["hysteresis"]["weights"]
    assert tube["actuator"]["creep"]["time_constants_s"] == preset["creep"]["time_constants_s"]
    assert tube["actuator"].get("coupling") == plain.get("coupling")
    with pytest.raises(ValueError, match=r"tables = \('backlash',\) is invalid"):
        linear.with_actuator("nonlinear", tables=("backlash",))
    with pytest.raises(ValueError, match=r"tables = \(\) is invalid"):
        linear.with_actuator("nonlinear", tables=())
    only_creep = tmp_path / "creep.toml"
    only_creep.write_text("[actuator.creep]\nweights = [0.01]\ntime_constants_s = [1.0]\n")
    with pytest.raises(RobotFileError, match=r"has no table \[actuator.coupling\]"):
        linear.with_actuator(only_creep, tables=("creep", "coupling"))


def test_the_preset_is_in_the_literature_ranges():
    # Hysteresis: the full-stroke (+-200 V) major loop of the map alone (no dynamics) is
    # 10-15 % of the stroke wide (the PZT range the issue quotes).
    params = NONLINEAR.tube_nonlinearity()
    hysteresis_only = _core.TubeNonlinearityParams(hysteresis=params.hysteresis)
    time = np.arange(0.0, 3.0, PERIOD)
    triangle = 200.0 * (1.0 - 4.0 * np.abs(np.mod(time + 0.25, 1.0) - 0.5))
    effective = _core.tube_nonlinearity_response(hysteresis_only, PERIOD, triangle)
    metrics = hysteresis_metrics(triangle, effective)  # its last full cycle
    assert 0.10 <= metrics["hysteresis_width_fraction"] <= 0.15
    assert metrics["slope_m_per_v"] == pytest.approx(1.0, abs=0.01)
    # Creep: the step response per decade against Jung & Gweon's law with gamma 0.015.
    creep_only = _core.TubeNonlinearityParams(creep=params.creep, gain=params.gain)
    step = _core.tube_nonlinearity_response(creep_only, PERIOD, np.ones(100001))
    at = {t: step[round(t / PERIOD) - 1] for t in (0.1, 1.0, 10.0)}
    for t in (1.0, 10.0):
        assert (at[t] - at[t / 10]) / at[0.1] == pytest.approx(0.015, abs=0.0015)
    assert at[0.1] == pytest.approx(1.0, abs=2e-3)  # the gain: a linear tube's stroke at t0


# ---- the plant ------------------------------------------------------------------------------

def test_the_rig_drives_the_tube_with_the_effective_voltage():
    # Independent reference: the linear tube's exact ZOH response to the effective voltage.
    time = np.arange(4000) * PERIOD
    voltage = 150.0 * np.sin(2 * np.pi * 3.0 * time) + 30.0 * np.sin(2 * np.pi * 41.0 * time)
    tube = NONLINEAR.tube_nonlinearity()
    piezo = NONLINEAR.piezo_params()
    record = _core.run_open_loop_rig(
        plant="rigid", piezo=piezo, commands=voltage / 20.0, sample_period=PERIOD,
        tip_sensor=quiet(_core.SensorModel()), actuator_sensor=quiet(_core.SensorModel()),
        tube=tube)
    effective = _core.tube_nonlinearity_response(tube, PERIOD, voltage)
    np.testing.assert_allclose(record["effective_voltage_V"], effective, rtol=0, atol=1e-12)
    expected = np.asarray(_core.PiezoTube(piezo).voltage_response(time, effective))
    scale = np.max(np.abs(expected))
    assert np.max(np.abs(record["actuator_m"] - expected)) < 1e-9 * scale
    # The linear tube: the voltage itself, to round-off.
    linear = _core.run_open_loop_rig(
        plant="rigid", piezo=piezo, commands=voltage / 20.0, sample_period=PERIOD,
        tip_sensor=quiet(_core.SensorModel()), actuator_sensor=quiet(_core.SensorModel()))
    np.testing.assert_array_equal(linear["effective_voltage_V"], linear["voltage_V"])
    reference = np.asarray(_core.PiezoTube(piezo).voltage_response(time, voltage))
    assert np.max(np.abs(linear["actuator_m"] - reference)) < 1e-9 * np.max(np.abs(reference))


def test_open_loop_rig_refuses_bad_input():
    with pytest.raises(ValueError, match="commands is empty"):
        _core.run_open_loop_rig(commands=np.zeros(0))
    with pytest.raises(ValueError, match="commands"):
        _core.run_open_loop_rig(commands=np.array([0.0, math.nan]))
    with pytest.raises(ValueError, match="plant = 'soft' is invalid"):
        _core.run_open_loop_rig(plant="soft", commands=np.zeros(3))
    with pytest.raises(ValueError, match="AmplifierModel.bandwidth"):
        _core.AmplifierModel(bandwidth=0.0)


# ---- the loop metrics -----------------------------------------------------------------------

def test_loop_metrics_of_an_ellipse_are_the_analytic_ones():
    # x = A sin(theta), y = A sin(theta - phi): the branches are 2 A sin(phi) apart at x = 0
    # (width sin(phi) of the range 2 A) and the best line has slope cos(phi) with the largest
    # residual A sin(phi) (nonlinearity sin(phi) / 2).
    theta = np.linspace(0.0, 4 * np.pi, 400001)  # two cycles: the last full one is measured
    phi = 0.2
    x, y = 3.0 * np.sin(theta), 3.0 * np.sin(theta - phi)
    metrics = hysteresis_metrics(x, y, bins=400)
    assert metrics["hysteresis_width_fraction"] == pytest.approx(math.sin(phi), rel=2e-3)
    assert metrics["nonlinearity_error_fraction"] == pytest.approx(math.sin(phi) / 2, rel=2e-3)
    assert metrics["slope_m_per_v"] == pytest.approx(math.cos(phi), rel=2e-3)
    # A straight line: no loop, no nonlinearity.
    line = hysteresis_metrics(x, 2.0 * x + 1.0)
    assert line["hysteresis_width_fraction"] < 1e-12
    assert line["nonlinearity_error_fraction"] < 1e-12
    with pytest.raises(ValueError, match="constant"):
        hysteresis_metrics(np.ones(10), np.arange(10.0))
    with pytest.raises(ValueError, match="fewer than one full cycle"):
        hysteresis_metrics(np.sin(np.linspace(0, 3, 100)), np.arange(100.0))


def test_creep_fraction_of_the_logarithmic_law():
    time = np.arange(0.0, 10.0, 1e-3)
    law = 4e-6 * (1 + 0.02 * np.log10(np.maximum(time, 1e-3) / 0.1))
    # From 0.1 s to the last 0.1 s (mean at 9.95 s): 0.02 log10(9.95 / 0.1) over the step.
    expected = 0.02 * np.log10(9.95 / 0.1)
    assert creep_fraction(time, law, 4e-6) == pytest.approx(expected, rel=2e-3)
    with pytest.raises(ValueError, match="must run past"):
        creep_fraction(time[:100], law[:100], 4e-6)


# ---- the experiments and their contract -----------------------------------------------------

def test_rig_hysteresis_and_creep_json_contract(capsys):
    figures = {}
    for compensate in ([], ["--compensate"]):
        assert main(["rig", "hysteresis", "--actuator", "nonlinear", "--json", *compensate]) == 0
        hysteresis = json.loads(capsys.readouterr().out)
        assert main(["rig", "creep", "--actuator", "nonlinear", "--json", *compensate]) == 0
        creep = json.loads(capsys.readouterr().out)
        figures[bool(compensate)] = (hysteresis, creep)
    (loop, creep), (loop_compensated, creep_compensated) = figures[False], figures[True]
    # Uncompensated: the preset's loop and its creep over 0.1-10 s (about 2 decades at 1.5 %).
    assert 0.10 <= loop["hysteresis_width_fraction"] <= 0.16
    assert loop["nonlinearity_error_fraction"] > 0.05
    assert 0.015 <= creep["creep_fraction"] <= 0.035
    # With the exact inverse: the targets (<= 2 %, <= 0.2 % in 10 s).
    assert loop_compensated["compensated"] and creep_compensated["compensated"]
    assert loop_compensated["nonlinearity_error_fraction"] <= 0.02
    assert creep_compensated["creep_fraction"] <= 0.002


def test_rig_experiments_refuse_bad_options(capsys):
    assert main(["rig", "creep", "--compensate"]) == 2
    assert "needs a nonlinear tube" in capsys.readouterr().err
    assert main(["rig", "hysteresis", "--rate-hz", "nan"]) == 2
    assert "rate_hz" in capsys.readouterr().err
    assert main(["rig", "hysteresis", "--amplitude-v", "300"]) == 2
    assert "voltage limit" in capsys.readouterr().err
    assert main(["rig", "creep", "--step-um", "20"]) == 2
    assert "beyond the tube's limit" in capsys.readouterr().err
    assert main(["rig", "hysteresis", "--actuator", "nowhere.toml"]) == 2
    assert "cannot be read" in capsys.readouterr().err


def test_python_and_embedded_compensation_agree_bit_for_bit():
    # The embedded controller asks for force_factor * beta and sends the inverse of its tube
    # model; the Python path inverts the same sequence with the same C++ class.
    model = NONLINEAR.tube_nonlinearity()
    linear = _core.EmbeddedControllerConfig(Kt=1.0, bt=0.1)
    compensated = _core.EmbeddedControllerConfig(Kt=1.0, bt=0.1, compensation=model)
    outputs = {}
    for name, config in (("linear", linear), ("compensated", compensated)):
        controller = _core.EmbeddedController(config)
        voltages = []
        for k in range(3000):
            t = k * PERIOD
            tube = 3e-6 * math.sin(7.0 * t)
            if k == 100:
                controller.set_target(4e-6)
            voltages.append(controller.step(tube + 1e-7 * math.sin(900 * t), k + 1, tube,
                                            k + 1)["voltage"])
        outputs[name] = np.array(voltages)
    python = actuator.open_loop_commands(NONLINEAR, outputs["linear"], compensate=True)
    np.testing.assert_array_equal(outputs["compensated"], python)
    assert np.max(np.abs(python - outputs["linear"])) > 1.0  # the compensation acts


def test_closed_loop_on_the_nonlinear_tube_is_restored_by_compensation():
    errors = {}
    for compensate in (False, True):
        run = rig.run_rig("step", duration=1.5, controller="collocated", robot=NONLINEAR,
                          compensate=compensate, plant="rigid")
        errors[compensate] = rig.rig_metrics(run)["final_error_um"]
    assert errors[False] > 0.1  # hysteresis and creep defeat the cancellation of K p_pzt
    assert errors[True] < 0.2 * errors[False]


def test_synth_piezo_waveforms(tmp_path, capsys):
    path = tmp_path / "triangle.csv"
    assert main(["synth", "piezo", "--actuator", "nonlinear", "--waveform", "triangle",
                 "--frequency-hz", "1", "--out", str(path)]) == 0
    lines = path.read_text().splitlines()
    assert lines[0] == "t_s,actuator_x_um,voltage_V"
    assert len(lines) == 1 + 20001
    volts = np.array([float(line.split(",")[2]) for line in lines[1:]])
    assert volts.max() == pytest.approx(180.0, abs=0.1)  # the amplifier's output
    assert main(["synth", "piezo", "--waveform", "sine", "--amplitude-v", "250",
                 "--out", str(tmp_path / "x.csv")]) == 2
    assert "beyond the tube's limit" in capsys.readouterr().err


def test_the_identified_inverse_meets_the_targets(tmp_path, capsys):
    # The chain: records from the nonlinear tube on the rig, the fit, the fitted tables
    # as the compensation model, the open-loop figures with the identified inverse.
    records = []
    for name, flags in (("t180", ["--waveform", "triangle", "--amplitude-v", "180",
                                  "--frequency-hz", "0.5", "--seed", "1"]),
                        ("t90", ["--waveform", "triangle", "--amplitude-v", "90",
                                 "--frequency-hz", "1", "--seed", "2"]),
                        ("s150", ["--waveform", "step", "--voltage", "150", "--duration", "10",
                                  "--seed", "3"])):
        path = tmp_path / f"{name}.csv"
        assert main(["synth", "piezo", "--actuator", "nonlinear", *flags, "--out",
                     str(path)]) == 0
        records.append(str(path))
    fitted = tmp_path / "fitted.toml"
    assert main(["identify", "piezo", "--model", "hysteresis+creep", "--data", *records,
                 "--out", str(fitted), "--json"]) == 0
    capsys.readouterr()
    figures = {}
    for experiment in ("hysteresis", "creep"):
        assert main(["rig", experiment, "--actuator", "nonlinear", "--compensation-model",
                     str(fitted), "--json"]) == 0
        figures.update(json.loads(capsys.readouterr().out))
    assert figures["nonlinearity_error_fraction"] <= 0.02
    assert abs(figures["creep_fraction"]) <= 0.002
