"""The tube's optional Bouc-Wen element and dielectric relaxation (control/bouc_wen.hpp,
control/dielectric_relaxation.hpp): the element against an independent integration of its ODE
in time (SciPy solve_ivp), the relaxation against its analytic sine response, the parts off
equal today's tube bit for bit on the simulated rig, bad parameters refused (the robot file's
key, the value, the range), the compensation and the continuous loop refusing them, and the
identification round trip (``identify piezo --model bouc-wen``: parameters recovered within
two standard errors, the held-out record predicted at the noise level)."""

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phrod import _core, identification
from phrod.cli import main
from phrod.records import Record, read_record
from phrod.robot import Robot, RobotFileError

PERIOD = 1e-4  # s, the rig's
NOISE = 20e-9  # m
# The element the round trip recovers (the map w0 V - h; n = 1).
TRUE = {"w0": 1.174, "a": 0.352, "beta": 0.00511, "gamma": 0.00255}


def reference_h(params, frequency, amplitude, times):
    """h(t) for V = amplitude sin(2 pi f t) by solve_ivp on dh/dt = (A - beta sgn(V') |h|^(n-1)
    h - gamma |h|^n) V', written here from the ODE (not the core's V-path update)."""
    w = 2 * np.pi * frequency

    def rate(t, h):
        dv = amplitude * w * np.cos(w * t)
        x = h[0]
        magnitude = abs(x) ** (params.exponent - 1.0)
        return [params.a * dv - params.beta * abs(dv) * magnitude * x
                - params.gamma * dv * magnitude * abs(x)]

    solution = solve_ivp(rate, (0.0, times[-1]), [0.0], t_eval=times, method="DOP853",
                         rtol=1e-11, atol=1e-12, max_step=1.0 / (400 * frequency))
    return solution.y[0]


@pytest.mark.parametrize("exponent, beta, gamma", [(1.0, 0.006, 0.003), (2.0, 1.5e-4, -5e-5),
                                                   (1.0, 0.004, 0.004)])
def test_the_element_matches_solve_ivp_on_its_ode(exponent, beta, gamma):
    params = _core.BoucWenParams(a=0.3, beta=beta, gamma=gamma, exponent=exponent)
    frequency, amplitude = 5.0, 180.0
    times = np.arange(0, 20001) * 1e-5  # 1 s, 20000 samples per 0.2 s cycle
    h = np.asarray(_core.BoucWen(params).run(amplitude * np.sin(2 * np.pi * frequency * times)))
    reference = reference_h(params, frequency, amplitude, times)
    # The samples' straight path differs from the sine only within a sample of each reversal
    # (a V excursion of amplitude (pi f dt)^2 / 2 = 2e-7 V).
    assert np.max(np.abs(h - reference)) < 1e-6 * params.bound
    assert np.max(np.abs(h)) > 0.5 * params.bound  # the loop is well developed


def test_the_relaxation_matches_its_analytic_sine_response():
    fraction, tau, frequency, amplitude = 0.05, 1e-3, 100.0, 150.0
    period = 1e-6
    tube = _core.TubeNonlinearity(_core.TubeNonlinearityParams(
        relaxation=_core.DielectricRelaxationParams(fraction=fraction, time_constant=tau)),
        period)
    times = (np.arange(int(0.1 / period)) + 0.5) * period
    voltage = amplitude * np.sin(2 * np.pi * frequency * times)
    effective = np.asarray(tube.run(voltage))
    # Steady state of V - c (V - z), z the first-order lag of V: the transfer function
    # 1 - c j w tau / (1 + j w tau).
    w = 2 * np.pi * frequency
    gain = 1 - fraction * 1j * w * tau / (1 + 1j * w * tau)
    expected = amplitude * np.imag(gain * np.exp(1j * w * times))
    late = times > 0.05
    assert np.max(np.abs(effective[late] - expected[late])) < 1e-4 * amplitude


def actuator_file(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def open_loop(robot, voltage):
    sensor = robot.sensor_model("actuator")
    return _core.run_open_loop_rig(commands=voltage / 20.0, sample_period=PERIOD,
                                   tip_sensor=sensor, actuator_sensor=sensor,
                                   amplifier=robot.amplifier_model(),
                                   tube=robot.tube_nonlinearity())


def test_the_parts_off_are_todays_tube_bit_for_bit(tmp_path):
    today = Robot.preset("fiber").with_actuator("nonlinear")
    off = today.with_actuator(actuator_file(tmp_path, "off.toml", """
[actuator.bouc_wen]
a = 0.0
beta = 0.01
exponent = 2.0
[actuator.dielectric_relaxation]
fraction = 0.0
time_constant_s = 1e-3
"""))
    assert off.actuator.has_rate_dependent_part
    assert not off.tube_nonlinearity().has_rate_dependent_part
    voltage = 170.0 * np.sin(2 * np.pi * 3.0 * np.arange(6000) * PERIOD)
    a, b = open_loop(today, voltage), open_loop(off, voltage)
    for key in ("actuator_m", "voltage_V", "effective_voltage_V", "hysteresis_dissipation_V2"):
        assert np.array_equal(np.asarray(a[key]), np.asarray(b[key])), key


def test_the_rig_books_the_elements_dissipation(tmp_path):
    robot = Robot.preset("fiber").with_actuator(actuator_file(tmp_path, "bw.toml", """
[actuator.bouc_wen]
a = 0.3
beta = 0.006
gamma = 0.003
"""))
    voltage = 180.0 * np.sin(2 * np.pi * 2.0 * np.arange(10001) * PERIOD)  # two cycles
    record = open_loop(robot, voltage)
    voltage = np.asarray(record["voltage_V"])  # the electrodes' (the amplifier's output)
    params = robot.tube_nonlinearity().bouc_wen
    h = np.asarray(_core.BoucWen(params).run(voltage))
    # D = int h dV - h^2 / (2A) from rest (trapezoids on the samples), the rig's books.
    work = float(np.sum(0.5 * (h[1:] + h[:-1]) * np.diff(voltage)))
    expected = work - h[-1] ** 2 / (2 * params.a)
    assert expected > 0
    assert float(record["hysteresis_dissipation_V2"]) == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize("table, key, fragment", [
    ("a = 0.3\nbeta = 0.006\ngamma = 0.01", "actuator.bouc_wen.gamma",
     "BoucWenParams.gamma = 0.01 V^-n is invalid: it must lie in (-beta, beta]"),
    ("a = 0.3\nbeta = 0.0", "actuator.bouc_wen.beta", "must be > 0 when a > 0"),
    ("a = 11.0\nbeta = 0.006", "actuator.bouc_wen.a", "11"),
    ("a = 0.3\nbeta = 0.006\nexponent = 0.5", "actuator.bouc_wen.exponent", "0.5"),
])
def test_bad_bouc_wen_parameters_are_refused(tmp_path, table, key, fragment):
    path = actuator_file(tmp_path, "bad.toml", "[actuator.bouc_wen]\n" + table + "\n")
    with pytest.raises(RobotFileError) as error:
        Robot.preset("fiber").with_actuator(path)
    assert key in str(error.value) and fragment in str(error.value)


def test_bad_relaxation_and_core_parameters_are_refused(tmp_path):
    path = actuator_file(tmp_path, "bad.toml", "[actuator.dielectric_relaxation]\n"
                         "fraction = 1.0\ntime_constant_s = 1e-3\n")
    with pytest.raises(RobotFileError, match="actuator.dielectric_relaxation.fraction"):
        Robot.preset("fiber").with_actuator(path)
    with pytest.raises(ValueError, match=r"BoucWenParams.a = -1 is invalid: it must lie in "
                                         r"\[0, 10\]"):
        _core.BoucWenParams(a=-1.0, beta=0.01)
    with pytest.raises(ValueError, match="DielectricRelaxationParams.time_constant = 0 s"):
        _core.DielectricRelaxationParams(fraction=0.1, time_constant=0.0)


def test_the_compensation_and_the_continuous_loop_refuse_the_parts(tmp_path):
    robot = Robot.preset("fiber").with_actuator("nonlinear").with_actuator(actuator_file(
        tmp_path, "relax.toml",
        "[actuator.dielectric_relaxation]\nfraction = 0.05\ntime_constant_s = 1e-3\n"))
    # A compensation of this tube inverts its PI operator, creep and gain only ...
    assert not robot.compensation_map().has_rate_dependent_part
    config = robot.embedded_config("collocated", compensate=True)
    assert not config.compensation.has_rate_dependent_part
    # ... and the core refuses a model or a loop tube with them.
    with pytest.raises(ValueError, match="relaxation.fraction = 0.05 are invalid: they must be "
                                         "0 .the continuous loop"):
        robot.make_loop(*robot.gains_for("collocated"), feedback="collocated", elements=4,
                        actuator=True)


def synth(tmp_path, robot_file, name, amplitude, frequency, seed):
    out = tmp_path / f"{name}.csv"
    code = main(["synth", "piezo", "--actuator", robot_file, "--waveform", "triangle",
                 "--amplitude-v", str(amplitude), "--frequency-hz", str(frequency),
                 "--duration", str(2.0 / frequency), "--seed", str(seed), "--out", str(out)])
    assert code == 0
    return str(out)


def test_identify_bouc_wen_recovers_the_parameters_within_two_standard_errors(tmp_path,
                                                                             capsys):
    tube = actuator_file(tmp_path, "tube.toml", f"""
[actuator.hysteresis]
thresholds_v = [0.0]
weights = [{TRUE['w0']}]
[actuator.bouc_wen]
a = {TRUE['a']}
beta = {TRUE['beta']}
gamma = {TRUE['gamma']}
""")
    fits = [synth(tmp_path, tube, "big", 180.0, 1.0, 3),
            synth(tmp_path, tube, "small", 90.0, 2.0, 5)]
    held_out = synth(tmp_path, tube, "held", 135.0, 1.5, 7)
    capsys.readouterr()
    code = main(["identify", "piezo", "--model", "bouc-wen", "--data", *fits,
                 "--validate", held_out, "--json"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("parameters", "standard_errors", "identifiable", "nrmse", "validation"):
        assert key in report
    for name, value in TRUE.items():
        fitted, error = report["parameters"][name], report["standard_errors"][name]
        assert report["identifiable"][name], name
        assert abs(fitted - value) < 2 * error, (name, fitted, value, error)
    # The held-out record at the noise level: against its own noiseless version.
    record = read_record(held_out)
    robot = Robot.preset("fiber").with_actuator(tube)
    sensor = robot.sensor_model("actuator")
    sensor.noise_std, sensor.quantum = 0.0, 0.0
    clean = _core.run_open_loop_rig(commands=record.voltage / 20.0, sample_period=PERIOD,
                                    tip_sensor=sensor, actuator_sensor=sensor,
                                    amplifier=robot.amplifier_model(),
                                    tube=robot.tube_nonlinearity())
    noise_level = (np.sqrt(np.mean((record.displacement - np.asarray(clean["actuator_m"]))**2))
                   / np.ptp(record.displacement))
    assert report["validation"][record.source] < 1.2 * noise_level


def test_a_bouc_wen_fit_refuses_a_record_that_never_reverses():
    times = np.arange(2000) * PERIOD
    record = Record(time=times, displacement=1e-6 * times, voltage=100.0 * times,
                    column="actuator_x_um", source="ramp")
    with pytest.raises(ValueError, match="ramp: the voltage never reverses"):
        identification.fit_piezo_bouc_wen(record)


@pytest.mark.parametrize("argv, fragment", [
    (["--model", "hysteresis", "--bouc-wen-exponent", "2"],
     "--bouc-wen-exponent is for --model bouc-wen"),
    (["--model", "bouc-wen", "--bouc-wen-exponent", "nan"],
     "--bouc-wen-exponent nan is invalid: must lie in [1, 8]"),
])
def test_the_exponent_flag_is_refused_where_it_means_nothing(tmp_path, capsys, argv, fragment):
    times = np.arange(3000) * PERIOD
    voltage = 100.0 * np.sin(2 * np.pi * 5.0 * times)
    path = tmp_path / "r.csv"
    path.write_text("t_s,actuator_x_um,voltage_V\n" + "".join(
        f"{float(t)!r},{0.3 * float(v)!r},{float(v)!r}\n" for t, v in zip(times, voltage)))
    code = main(["identify", "piezo", "--data", str(path), *argv])
    assert code == 2
    assert fragment in capsys.readouterr().err
