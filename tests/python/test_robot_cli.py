"""Robot files on the command line (issue 17): ``--robot FILE`` and ``--rod PRESET`` on every
command, ``phrod robot init|show``, fitted robots from ``phrod identify --out``, provenance
beside every result file, ``phrod.records.load`` and ``phrod replay``.

The shipped presets must give today's numbers exactly: each is compared with the default run
(no robot named) in the same test. The custom robot is a 3 cm rod of 0.2 mm radius, E = 75 GPa,
rho = 6450 kg/m^3 on a stiffer tube; its expected values come from closed forms
(Euler-Bernoulli), not from phrod.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from phrod import Robot, records
from phrod.cli import main
from phrod.robot import PRESET_FOLDER

LENGTH, RADIUS, YOUNG, DENSITY, NU = 0.03, 2e-4, 75e9, 6450.0, 0.3
TUBE_STIFFNESS = 40.0
CUSTOM = f"""
name = "custom"
description = "3 cm rod, 0.2 mm radius, E 75 GPa (a test robot)"
[rod]
length_m = {LENGTH}
radius_m = {RADIUS}
youngs_modulus_pa = {YOUNG}
poisson_ratio = {NU}
density_kg_per_m3 = {DENSITY}
damping_shear_extension_n_s_per_m2 = [2e-6, 2e-6, 1e-6]
damping_bending_torsion_n_s = [1e-6, 1e-6, 2e-6]
elements = 4
[actuator]
stiffness_n_per_m = {TUBE_STIFFNESS}
"""
#: Wall-clock numbers: they measure the computer, not the result.
CLOCK = ("wall_time_s", "realtime_factor")


def euler_bernoulli_first_hz(length, radius, young, density):
    """First bending frequency of a clamped-free Euler-Bernoulli beam, Hz."""
    inertia = math.pi * radius**4 / 4
    area = math.pi * radius**2
    return 1.875104068711961**2 / (2 * math.pi) * math.sqrt(
        young * inertia / (density * area * length**4))


@pytest.fixture
def custom(tmp_path) -> Path:
    path = tmp_path / "custom.toml"
    path.write_text(CUSTOM, encoding="utf-8")
    return path


def run_json(capsys, argv) -> dict:
    """``phrod ARGV --json`` in process: its exit code must be 0; its JSON object."""
    capsys.readouterr()
    assert main(argv) == 0, argv
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def without_clock(value):
    if isinstance(value, dict):
        return {key: without_clock(item) for key, item in value.items()
                if key not in CLOCK and key not in ("csv", "summary", "plot", "out")}
    if isinstance(value, list):
        return [without_clock(item) for item in value]
    return value


# ---------------------------------------------------------------------------------------------
# The presets: today's numbers.


def test_rod_fiber_and_the_shipped_file_give_the_default_stability_exactly(capsys):
    default = run_json(capsys, ["stability", "--json", "--elements", "8"])
    by_rod = run_json(capsys, ["stability", "--rod", "fiber", "--json", "--elements", "8"])
    by_file = run_json(capsys, ["stability", "--robot", str(PRESET_FOLDER / "fiber.toml"),
                                "--json", "--elements", "8"])
    assert default == by_rod == by_file
    assert default["stable"] and default["gains"] == {"Kt": 1.0, "bt": 0.1}


def test_rod_fiber_and_the_shipped_file_give_the_default_scan_exactly(capsys, tmp_path):
    outputs = {}
    for label, extra in (("default", []), ("rod", ["--rod", "fiber"]),
                         ("file", ["--robot", str(PRESET_FOLDER / "fiber.toml")])):
        csv = tmp_path / f"{label}.csv"
        summary = run_json(capsys, ["scan", "setpoint", "--duration", "0.3", "--elements", "6",
                                    "--target-um", "5", "-5", "--csv", str(csv), "--json",
                                    *extra])
        outputs[label] = (without_clock(summary), csv.read_bytes())
    assert outputs["default"] == outputs["rod"] == outputs["file"]


def test_rod_steel_and_the_shipped_file_give_the_default_statics_exactly(capsys):
    force = ["--tip-force", "0.5", "0", "0", "--json"]
    default = run_json(capsys, ["statics", *force])
    by_rod = run_json(capsys, ["statics", "--rod", "steel", *force])
    by_file = run_json(capsys, ["statics", "--robot", str(PRESET_FOLDER / "steel.toml"), *force])
    assert default == by_rod == by_file
    assert default["rod"] == "steel"


def test_rod_fiber_gives_the_default_rig_run_exactly(capsys):
    argv = ["rig", "step", "--duration", "0.05", "--elements", "6", "--json"]
    default = without_clock(run_json(capsys, argv))
    assert default == without_clock(run_json(capsys, [*argv, "--rod", "fiber"]))
    assert default == without_clock(run_json(
        capsys, [*argv, "--robot", str(PRESET_FOLDER / "fiber.toml")]))


def test_robot_and_rod_are_mutually_exclusive(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["stability", "--rod", "fiber", "--robot", str(PRESET_FOLDER / "fiber.toml")])
    assert stop.value.code == 2
    assert "not allowed with" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# phrod robot.


def test_robot_init_prints_the_complete_preset(capsys, tmp_path):
    for name in ("fiber", "steel"):
        capsys.readouterr()
        assert main(["robot", "init", "--from", name]) == 0
        text = capsys.readouterr().out
        assert text == Robot.preset(name).to_toml()
        (tmp_path / f"{name}.toml").write_text(text)
        assert Robot.load(tmp_path / f"{name}.toml") == Robot.preset(name)


def test_robot_show_json_has_the_contract_keys_and_the_closed_forms(capsys, custom):
    shown = run_json(capsys, ["robot", "show", str(custom), "--json"])
    fibre = run_json(capsys, ["robot", "show", "--json"])
    for key in ("first_frequency_hz", "static_tip_compliance_m_per_n",
                "stroke_um_at_voltage_limit", "rod", "actuator", "sensors", "controller"):
        assert key in shown and key in fibre
    assert shown["rod"]["length_m"] == LENGTH and shown["actuator"]["stiffness_n_per_m"] == 40
    # Euler-Bernoulli: 212 Hz; the 4-element grid and shear lie within 3 %.
    expected = euler_bernoulli_first_hz(LENGTH, RADIUS, YOUNG, DENSITY)
    assert shown["first_frequency_hz"] == pytest.approx(expected, rel=0.03)
    assert fibre["first_frequency_hz"] < expected / 3  # the fibre: about 30 Hz
    inertia = math.pi * RADIUS**4 / 4
    assert shown["static_tip_compliance_m_per_n"] == pytest.approx(
        LENGTH**3 / (3 * YOUNG * inertia), rel=1e-3)
    # The stroke at the limit: 200 V / (force factor K), K = 40 instead of 27.5713 N/m.
    assert shown["stroke_um_at_voltage_limit"] == pytest.approx(
        200.0 / (755700.0 * TUBE_STIFFNESS) * 1e6, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# Invalid robot files.


def test_an_invalid_robot_file_exits_2_with_one_line_naming_the_file_and_key(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(CUSTOM.replace(f"youngs_modulus_pa = {YOUNG}", "youngs_modulus_pa = -1.0"))
    for argv in (["stability", "--robot", str(bad)], ["robot", "show", str(bad)],
                 ["scan", "setpoint", "--robot", str(bad), "--duration", "0.1"],
                 ["identify", "piezo", "--robot", str(bad), "--data", str(bad)]):
        capsys.readouterr()
        assert main(argv) == 2, argv
        error = capsys.readouterr().err.strip().splitlines()
        assert len(error) == 1, error
        assert str(bad) in error[0] and "rod.youngs_modulus_pa" in error[0]
        assert "> 0" in error[0] and "Traceback" not in error[0]
    typo = tmp_path / "typo.toml"
    typo.write_text(CUSTOM.replace("radius_m", "radius_mm"))
    assert main(["stability", "--robot", str(typo)]) == 2
    assert "radius_m" in capsys.readouterr().err


def test_the_console_script_shows_no_traceback_for_an_invalid_robot(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[rod]\nlength_m = 0.03\n")
    completed = subprocess.run([sys.executable, "-m", "phrod.cli", "scan", "setpoint",
                                "--robot", str(bad)], capture_output=True, text=True,
                               timeout=120)
    assert completed.returncode == 2
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in completed.stderr
    assert str(bad) in lines[0] and "rod.radius_m" in lines[0]


# ---------------------------------------------------------------------------------------------
# A custom robot through every command.


def test_the_custom_robot_changes_statics_and_release(capsys, custom, tmp_path):
    force = 1e-4
    statics = run_json(capsys, ["statics", "--robot", str(custom), "--tip-force", str(force),
                                "0", "0", "--json"])
    inertia = math.pi * RADIUS**4 / 4
    assert statics["rod"] == "custom"
    assert statics["tip_position"][0] == pytest.approx(force * LENGTH**3 / (3 * YOUNG * inertia),
                                                       rel=2e-3)
    assert statics["tip_position"][2] == pytest.approx(LENGTH, rel=1e-6)
    release = run_json(capsys, ["release", "--robot", str(custom), "--model", "phs",
                                "--tip-force", str(force), "0", "0", "--duration", "0.03",
                                "--integrator", "midpoint", "--csv", str(tmp_path / "r.csv"),
                                "--json"])
    shown = run_json(capsys, ["robot", "show", str(custom), "--json"])
    assert release["first_frequency_hz"] == pytest.approx(shown["first_frequency_hz"], rel=0.03)
    assert records.load(tmp_path / "r.csv").provenance["integrator"]["elements"] == 4


def test_the_custom_robot_changes_stability(capsys, custom):
    fibre = run_json(capsys, ["stability", "--controller", "collocated", "--elements", "4",
                              "--json"])
    mine = run_json(capsys, ["stability", "--robot", str(custom), "--controller", "collocated",
                             "--json"])
    assert mine["robot"] == "custom" and mine["elements"] == 4  # the robot's rod.elements
    expected = euler_bernoulli_first_hz(LENGTH, RADIUS, YOUNG, DENSITY)
    # The first bending mode of the loop: near the rod's clamped one, not the fibre's 30 Hz.
    assert mine["bending_modes"][0]["frequency_hz"] == pytest.approx(expected, rel=0.1)
    assert fibre["bending_modes"][0]["frequency_hz"] < expected / 3
    assert mine["max_real_part"] != fibre["max_real_part"]
    explicit = run_json(capsys, ["stability", "--robot", str(custom), "--elements", "6",
                                 "--gains", "2", "0.5", "--json"])
    assert explicit["elements"] == 6 and explicit["gains"] == {"Kt": 2.0, "bt": 0.5}


def test_the_custom_robot_runs_every_scan(capsys, custom, tmp_path):
    setpoint = run_json(capsys, ["scan", "setpoint", "--robot", str(custom), "--controller",
                                 "collocated", "--duration", "0.2", "--json"])
    fibre = run_json(capsys, ["scan", "setpoint", "--controller", "collocated", "--elements",
                              "4", "--duration", "0.2", "--json"])
    assert setpoint["robot"] == "custom" and setpoint["elements"] == 4
    assert setpoint["final_error_um"] != fibre["final_error_um"]
    spiral = run_json(capsys, ["scan", "spiral", "--robot", str(custom), "--duration", "0.2",
                               "--settle", "0.05", "--points", "20", "--json"])
    assert spiral["robot"] == "custom" and spiral["kind"] == "spiral"
    resonant = run_json(capsys, ["scan", "resonant", "--robot", str(custom), "--scan-time",
                                 "0.05", "--settle", "0.02", "--lead-in", "0.01",
                                 "--brake-periods", "2", "--json"])
    expected = euler_bernoulli_first_hz(LENGTH, RADIUS, YOUNG, DENSITY)
    # The resonance sits at the custom rod's first mode (about 212 Hz), not the fibre's 30 Hz.
    assert resonant["frequency_hz"] == pytest.approx(expected, rel=0.1)


def test_the_custom_robot_runs_the_rig_sweep_and_comparison(capsys, custom, tmp_path):
    rig = run_json(capsys, ["rig", "step", "--robot", str(custom), "--controller", "collocated",
                            "--duration", "0.05", "--log", str(tmp_path / "rig.csv"), "--json"])
    fibre = run_json(capsys, ["rig", "step", "--controller", "collocated", "--elements", "4",
                              "--duration", "0.05", "--json"])
    assert rig["robot"] == "custom" and rig != fibre
    assert records.load(tmp_path / "rig.csv").provenance["robot"]["name"] == "custom"
    out = tmp_path / "sweep.csv"
    assert main(["sweep", "stability", "--robot", str(custom), "--kt", "1:1000:2", "--bt",
                 "0.01:1:2", "--elements", "4", "--workers", "1", "--out", str(out),
                 "--no-progress"]) == 0
    table = records.load(out)
    assert table.time is None and len(table.columns["max_real_part"]) == 4
    assert table.provenance["robot"]["rod"]["length_m"] == LENGTH
    # Kt = 1000 N/m destabilises the tip feedback: settling times inf, replay agrees on them.
    assert list(table.columns["stable"]) == [1, 1, 0, 0]
    assert (table.columns["settling_time_s"][2:] == math.inf).all()
    assert main(["replay", str(out)]) == 0
    rows = run_json(capsys, ["compare-controllers", "--robot", str(custom), "--durations",
                             "0.2", "--elements", "4", "--json"])
    assert len(rows) >= 3 and all(row["duration_s"] == 0.2 for row in rows)


def test_identify_piezo_writes_a_fitted_robot(capsys, custom, tmp_path):
    data, fitted = tmp_path / "step.csv", tmp_path / "fitted.toml"
    assert main(["synth", "piezo", "--robot", str(custom), "--duration", "0.1",
                 "--out", str(data)]) == 0
    start = Robot.load(custom).updated({"actuator": {"stiffness_n_per_m": 30.0}})
    start.save(tmp_path / "start.toml")
    result = run_json(capsys, ["identify", "piezo", "--robot", str(tmp_path / "start.toml"),
                               "--data", str(data), "--out", str(fitted), "--json"])
    robot = Robot.load(fitted)
    # The record is of the custom tube (K = 40 N/m): the fit starts at 30 and finds it.
    assert robot.actuator.stiffness_n_per_m == pytest.approx(result["parameters"]["stiffness"])
    assert robot.actuator.stiffness_n_per_m == pytest.approx(TUBE_STIFFNESS, rel=0.01)
    assert robot.rod == start.rod  # the rest of the robot is the one given
    text = fitted.read_text()
    error = result["standard_errors"]["stiffness"]
    assert f"stiffness = {result['parameters']['stiffness']:.9g} +- {error:.3g}" in text
    assert "identifiable" in text and text.startswith("# phrod identify piezo")
    assert records.read_provenance(fitted)["extra"]["fit"]["parameters"]["stiffness"] == \
        result["parameters"]["stiffness"]
    assert main(["replay", str(fitted)]) == 0
    # Ready for the scans.
    scanned = run_json(capsys, ["scan", "setpoint", "--robot", str(fitted), "--duration", "0.1",
                                "--json"])
    assert scanned["robot"] == "custom"


def test_identify_fiber_writes_the_fitted_damping(capsys, custom, tmp_path):
    data, fitted = tmp_path / "decay.csv", tmp_path / "fitted.toml"
    assert main(["synth", "fiber", "--robot", str(custom), "--voltage", "100", "--duration",
                 "0.05", "--out", str(data)]) == 0
    result = run_json(capsys, ["identify", "fiber", "--robot", str(custom), "--data", str(data),
                               "--params", "bbt_x", "--out", str(fitted), "--json"])
    robot = Robot.load(fitted)
    value = result["parameters"]["bbt_x"]
    assert robot.rod.damping_bending_torsion_n_s[0][0] == pytest.approx(value)
    assert value == pytest.approx(1e-6, rel=0.2)  # the synthetic record's damping
    assert robot.rod.damping_bending_torsion_n_s[1][1] == pytest.approx(1e-6)  # not fitted
    assert "bbt_x = " in fitted.read_text()


# ---------------------------------------------------------------------------------------------
# Records with provenance, replay.


def test_a_record_carries_its_provenance_and_loads_back(capsys, custom, tmp_path):
    csv, summary = tmp_path / "s.csv", tmp_path / "s.json"
    argv = ["scan", "setpoint", "--robot", str(custom), "--duration", "0.1", "--csv", str(csv),
            "--summary", str(summary), "--json"]
    printed = run_json(capsys, argv)
    for path in (csv, summary):
        provenance = json.loads(Path(str(path) + ".provenance.json").read_text())
        assert provenance["argv"] == argv and provenance["command"][0] == "phrod"
        assert provenance["robot"] == Robot.load(custom).as_dict()
        assert provenance["integrator"]["integrator"] == "radau"
        assert provenance["integrator"]["rtol"] == 1e-6
        assert provenance["phrod_version"] and provenance["host"]["numpy"]
        assert provenance["created_utc"].endswith("+00:00")
    record = records.load(csv)
    assert record.output_labels == ["tip_x", "tip_y"]
    assert "voltage_x" in record.input_labels and "actuator_x" in record.state_labels
    assert record.time[-1] == pytest.approx(0.1)
    # SI inside: the file's µm are metres here.
    assert record.outputs[0] == pytest.approx(record.columns["tip_x_um"] * 1e-6)
    assert record.provenance["robot"]["name"] == "custom"
    assert printed["robot"] == "custom"


def test_replay_reproduces_a_record_and_finds_a_changed_one(capsys, custom, tmp_path):
    csv = tmp_path / "s.csv"
    assert main(["scan", "setpoint", "--robot", str(custom), "--duration", "0.1", "--csv",
                 str(csv)]) == 0
    capsys.readouterr()
    assert main(["replay", str(csv)]) == 0
    assert "agrees" in capsys.readouterr().out
    # The robot file changing afterwards does not matter: the provenance carries the robot.
    custom.write_text(CUSTOM.replace(f"length_m = {LENGTH}", "length_m = 0.04"))
    assert main(["replay", str(csv)]) == 0
    lines = csv.read_text().splitlines()
    header = lines[0].split(",")
    row = lines[-1].split(",")
    column = header.index("tip_x_um")
    row[column] = repr(float(row[column]) + 0.5)
    csv.write_text("\n".join(lines[:-1] + [",".join(row)]) + "\n")
    capsys.readouterr()
    assert main(["replay", str(csv), "--tolerance", "1e-6"]) == 1
    out = capsys.readouterr().out
    assert any("DIFF" in line and "tip_x_um" in line and "5.000e-01" in line
               for line in out.splitlines())
    assert main(["replay", str(csv), "--tolerance", "1"]) == 0


def test_replay_refuses_a_file_without_provenance(capsys, tmp_path):
    lone = tmp_path / "lone.csv"
    lone.write_text("t_s,tip_x_um\n0,1\n")
    assert main(["replay", str(lone)]) == 2
    assert "no provenance" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# The library: robot=None is the fibre preset; another robot is its plant and its model.


def test_the_library_default_robot_is_the_fibre_preset_exactly(custom):
    from phrod.analysis import stability
    from phrod.controllers import nominal_observer_model
    from phrod.scenarios import scan

    fibre = Robot.load(PRESET_FOLDER / "fiber.toml")
    default = scan.run_setpoint([5e-6, 0.0], 0.2, gains=(50.0, 1.0), feedback="observer",
                                elements=6)
    given = scan.run_setpoint([5e-6, 0.0], 0.2, gains=(50.0, 1.0), feedback="observer",
                              elements=6, robot=fibre)
    assert (default.tip == given.tip).all() and (default.voltage == given.voltage).all()
    assert (fibre.observer_model(6).A == nominal_observer_model(6).A).all()
    other = scan.run_setpoint([5e-6, 0.0], 0.2, gains=(50.0, 1.0), feedback="observer",
                              elements=4, robot=Robot.load(custom))
    assert other.tip.shape == default.tip.shape
    assert abs(other.tip - default.tip).max() > 1e-8  # the transient: another rod
    values, radius = stability.sampled_data_eigenvalues("observer", elements=4)
    same, same_radius = stability.sampled_data_eigenvalues("observer", elements=4, robot=fibre)
    assert (values == same).all() and radius == same_radius
    mine, _ = stability.sampled_data_eigenvalues("observer", elements=4,
                                                 robot=Robot.load(custom))
    assert mine.shape == values.shape and not (abs(mine - values) < 1e-12).all()


def test_the_robot_s_modal_gain_reaches_the_observer_law():
    from phrod import controllers

    fibre = Robot.preset("fiber")
    faster = fibre.updated({"controller": {"modal_gain_per_s": 80.0}})

    def spectrum(loop):
        return sorted(loop.stability().eigenvalues, key=lambda value: (value.real, value.imag))

    ours = spectrum(faster.make_loop(50.0, 1.0, elements=4, feedback="observer"))
    assert ours == spectrum(controllers.make_loop(50.0, 1.0, elements=4, feedback="observer",
                                                  modal_gain=80.0))
    assert ours != spectrum(fibre.make_loop(50.0, 1.0, elements=4, feedback="observer"))
