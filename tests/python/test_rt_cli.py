"""``phrod-rt`` (issue 19), the real-time runner's executable, as installed with the package:
its contract run (the JSON keys; the thesis's 4 µm step on the simulated plant, every logged
sample equal to phrod._core.run_fiber_rig's offline run with the same controller and sensors),
its refusals (exit 2 naming the flag, the value and the range), a SIGINT/SIGTERM stop (0 V out,
the log complete), the real-time setup's messages both when it is granted and when it is not,
and the shared-memory backend without a peer. The loop's parts and the shared-memory backend
with a live and a killed peer are tested in C++ (tests/cpp/test_rt_runner.cpp).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from phrod import _core

SOURCE_ROOT = Path(__file__).resolve().parents[2]


def find_runner():
    for candidate in (Path(sys.executable).parent / "phrod-rt",
                      SOURCE_ROOT / "build" / "dev" / "phrod-rt"):
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    return None


RUNNER = find_runner()
pytestmark = pytest.mark.skipif(RUNNER is None, reason="phrod-rt is not built (Linux only)")

CONTRACT_KEYS = ("latency_p50_us", "latency_p99_us", "latency_max_us", "overruns",
                 "final_error_um")


def run(*argv, timeout=60):
    return subprocess.run([str(RUNNER), *argv], capture_output=True, text=True, timeout=timeout)


def read_log(path):
    lines = Path(path).read_text().splitlines()
    header = lines[0].split(",")
    assert len(header) == 16
    rows = [line.split(",") for line in lines[1:]]
    assert all(len(row) == 16 for row in rows)
    return {name: np.array([float(row[i]) for row in rows]) for i, name in enumerate(header)}


def offline_rig(tmp_path, axis, rate_hz, duration):
    """The simulated rig offline (virtual clock) with phrod-rt's defaults: eq. (61) at
    Kt = 1 N/m, bt = 0.1 N s/m, the fibre at n = 10, the default laser sensors with seeds 1/2
    (x) and 3/4 (y), the default amplifier, p* = (4, 0) µm."""
    config = _core.EmbeddedControllerConfig(Kt=1.0, bt=0.1, sample_period=1.0 / rate_hz)
    path = tmp_path / f"offline_{axis}.csv"
    _core.run_fiber_rig(target=_core.Trajectory.setpoint([4e-6, 0.0]), duration=duration,
                        controller=config, tip_sensor=_core.SensorModel(seed=1 + 2 * axis),
                        actuator_sensor=_core.SensorModel(seed=2 + 2 * axis),
                        log_path=str(path), elements=10, axis=axis)
    return {key: np.asarray(value) for key, value in _core.read_sample_log(str(path)).items()}


def test_the_contract_run_settles_the_step_and_equals_the_offline_rig(tmp_path):
    log_path = tmp_path / "rt.csv"
    done = run("--plant", "simulated", "--rate-hz", "2000", "--duration", "1",
               "--setpoint-um", "4", "0", "--json", "--log", str(log_path))
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    for key in CONTRACT_KEYS:
        assert isinstance(summary[key], (int, float)), key
    assert summary["ticks"] == summary["planned_ticks"] == 2000
    assert summary["fault"] is None and summary["stopped_by"] is None
    assert summary["output_after_stop_V"] == [0, 0]
    assert summary["log_records"] == 2000 and summary["log"] == str(log_path)
    assert 0 <= summary["latency_p50_us"] <= summary["latency_p99_us"]
    assert summary["latency_p99_us"] <= summary["latency_p999_us"] <= summary["latency_max_us"]
    assert not Path(str(log_path) + ".partial").exists()
    log = read_log(log_path)
    np.testing.assert_array_equal(log["tick"], np.arange(2000))
    for axis, name in enumerate("xy"):
        offline = offline_rig(tmp_path, axis, 2000.0, 1.0)
        np.testing.assert_array_equal(log[f"tip_{name}_m"], offline["tip_m"])
        np.testing.assert_array_equal(log[f"tube_{name}_m"], offline["actuator_m"])
        np.testing.assert_array_equal(log[f"voltage_{name}_V"], offline["voltage_V"])
    # The final error is the last readings' distance from p*; the step has settled into the
    # 2 % band (80 nm) of its 4 µm over the last 0.1 s.
    last = {name: log[f"tip_{name}_m"][-1] for name in "xy"}
    assert summary["final_error_um"] == pytest.approx(
        math.hypot(4e-6 - last["x"], last["y"]) * 1e6, rel=1e-12)
    assert abs(np.mean(log["tip_x_m"][-200:]) - 4e-6) < 80e-9
    assert abs(np.mean(log["tip_y_m"][-200:])) < 80e-9


def test_the_observer_law_settles_the_step_and_equals_the_offline_rig(tmp_path):
    """--law observer at 2 kHz: the collocated law at its default gains (50 N/m, 1 N s/m) with
    the first mode damped by the observer (g = 50 1/s) on the reduced model phrod-rt derives at
    start-up; phrod's own configuration of that law (phrod.controllers.embedded_config, the
    nominal fibre's model at n = 20, one period of latency) on the offline rig gives the same
    samples, so the runner's model is phrod's nominal one."""
    from phrod.controllers import embedded_config

    log_path = tmp_path / "rt.csv"
    done = run("--law", "observer", "--rate-hz", "2000", "--duration", "1", "--json",
               "--log", str(log_path))
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["law"] == "observer" and summary["gains"] == [50, 1]
    assert summary["modal_gain_per_s"] == 50 and summary["fault"] is None
    assert summary["status_x"] == 0 and summary["status_y"] == 0
    log = read_log(log_path)
    config = embedded_config("observer", sample_rate_hz=2000.0)
    path = tmp_path / "offline.csv"
    _core.run_fiber_rig(target=_core.Trajectory.setpoint([4e-6, 0.0]), duration=1.0,
                        controller=config, tip_sensor=_core.SensorModel(seed=1),
                        actuator_sensor=_core.SensorModel(seed=2), log_path=str(path),
                        elements=10, axis=0)
    offline = _core.read_sample_log(str(path))
    np.testing.assert_array_equal(log["tip_x_m"], np.asarray(offline["tip_m"]))
    np.testing.assert_array_equal(log["voltage_x_V"], np.asarray(offline["voltage_V"]))
    # Settled into the 2 % band (80 nm) of the 4 µm step over the last 0.1 s.
    assert abs(np.mean(log["tip_x_m"][-200:]) - 4e-6) < 80e-9
    assert abs(np.mean(log["tip_y_m"][-200:])) < 80e-9


@pytest.mark.parametrize("argv, message", [
    (["--rate-hz", "0"], "--rate-hz = 0 is invalid: it must lie in 1..100000 Hz"),
    (["--rate-hz", "-5"], "--rate-hz = -5 is invalid: it must lie in 1..100000 Hz"),
    (["--rate-hz", "1e7"], "--rate-hz = 1e+07 is invalid: it must lie in 1..100000 Hz"),
    (["--rate-hz", "abc"], "--rate-hz = 'abc' is not a number"),
    (["--duration", "0"], "--duration = 0 s is invalid: it must lie in (0, 1e6] s"),
    (["--duration", "inf"], "--duration = inf s is invalid: it must lie in (0, 1e6] s"),
    (["--setpoint-um", "nan", "0"], "--setpoint-um x = nan µm is invalid: it must be finite"),
    (["--setpoint-um", "0", "250"], "--setpoint-um y = 250 µm is invalid: it must be finite and "
                                    "within the sensor range -200..200 µm"),
    (["--setpoint-um", "4"], "--setpoint-um needs 2 values"),
    (["--plant", "dspace"], "--plant = 'dspace' is invalid: use simulated, shm or iio"),
    (["--law", "lqr"], "--law = 'lqr' is invalid: use ida-pbc, collocated or observer"),
    (["--law", "observer", "--modal-gain", "-1"],
     "--modal-gain = -1 1/s is invalid: it must be finite and >= 0 (1/s)"),
    (["--law", "observer", "--modal-gain", "nan"], "--modal-gain = nan 1/s is invalid"),
    (["--law", "observer", "--observer-elements", "0"],
     "--observer-elements = '0' is invalid: it must be an integer in 1..200"),
    (["--law", "observer", "--observer-elements", "201"],
     "--observer-elements = '201' is invalid: it must be an integer in 1..200"),
    (["--modal-gain", "50"], "--modal-gain is only for --law observer (the law is ida-pbc)"),
    (["--law", "collocated", "--observer-elements", "20"],
     "--observer-elements is only for --law observer (the law is collocated)"),
    (["--elements", "0"], "--elements = '0' is invalid: it must be an integer in 1..100"),
    (["--priority", "100"], "--priority = '100' is invalid: it must be an integer in 1..99"),
    (["--gains", "-1", "0.1"], "--gains: EmbeddedControllerConfig.Kt = -1 is invalid: it must "
                               "be finite and > 0 (N/m)"),
    (["--rate-hz", "1000"], "--rate-hz = 1000 Hz is invalid for the controller (its "
                            "tube-velocity filter needs a rate above twice its cutoff): "
                            "EmbeddedControllerConfig.velocity_cutoff_hz = 500 is invalid"),
    (["--plant", "shm", "--shm-name", "bad/name"], "--shm-name = 'bad/name' is invalid"),
    (["--rate-hz", "10", "--rate-hz", "20"], "--rate-hz is given twice"),
    (["--frobnicate"], "unknown option '--frobnicate'"),
])
def test_bad_configurations_are_refused_naming_the_flag(tmp_path, argv, message):
    log_path = tmp_path / "never.csv"
    done = run("--log", str(log_path), *argv)
    assert done.returncode == 2
    assert f"phrod-rt: error: {message}" in done.stderr
    assert done.stdout == ""
    assert not log_path.exists() and not Path(str(log_path) + ".partial").exists()


def wait_for_rows(path: Path, rows: int, timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and path.read_text().count("\n") > rows:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} did not reach {rows} rows")


@pytest.mark.parametrize("which", ["SIGINT", "SIGTERM"])
def test_a_signal_stops_it_with_the_actuator_at_zero_and_the_log_complete(tmp_path, which):
    log_path = tmp_path / "stopped.csv"
    process = subprocess.Popen([str(RUNNER), "--rate-hz", "2000", "--duration", "60", "--json",
                                "--log", str(log_path)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    # The writer drains every 5 ms: the partial file grows while the loop runs.
    wait_for_rows(Path(str(log_path) + ".partial"), 200)
    started = time.monotonic()
    process.send_signal(getattr(signal, which))
    stdout, stderr = process.communicate(timeout=10)
    assert time.monotonic() - started < 2.0
    assert process.returncode == 130, stderr
    summary = json.loads(stdout)
    assert summary["stopped_by"] == which and summary["fault"] is None
    assert summary["output_after_stop_V"] == [0, 0]
    assert 200 <= summary["ticks"] < summary["planned_ticks"] == 120000
    assert f"phrod-rt: stopped by {which}: the actuator at 0 V, the log complete" in stderr
    assert not Path(str(log_path) + ".partial").exists()
    log = read_log(log_path)  # every line complete (16 fields), one per period run
    assert len(log["tick"]) == summary["ticks"] == summary["log_records"]
    np.testing.assert_array_equal(log["tick"], np.arange(summary["ticks"]))


FIFO_REFUSED = ("phrod-rt: warning: SCHED_FIFO priority 80 refused (EPERM: Operation not "
                "permitted): running under the ordinary scheduler (SCHED_OTHER), latencies are "
                "not real-time")
MLOCK_REFUSED = "phrod-rt: warning: mlockall(MCL_CURRENT | MCL_FUTURE) refused ("


def test_the_realtime_setup_reports_what_it_got():
    """Whatever this machine grants: a granted SCHED_FIFO/mlockall carries no warning, a refused
    one exactly its warning line; --no-realtime asks for neither."""
    summary_text = run("--rate-hz", "2000", "--duration", "0.05", "--json")
    assert summary_text.returncode == 0
    summary = json.loads(summary_text.stdout)
    assert (FIFO_REFUSED in summary_text.stderr) == (not summary["sched_fifo"])
    assert (MLOCK_REFUSED in summary_text.stderr) == (not summary["memory_locked"])
    assert len(summary["warnings"]) == (not summary["sched_fifo"]) + (not summary["memory_locked"])
    plain = run("--rate-hz", "2000", "--duration", "0.05", "--json", "--no-realtime")
    quiet = json.loads(plain.stdout)
    assert plain.returncode == 0 and plain.stderr == ""
    assert (quiet["sched_fifo"], quiet["memory_locked"], quiet["warnings"]) == (False, False, [])


@pytest.mark.skipif(not (shutil.which("setpriv") and shutil.which("prlimit")),
                    reason="needs setpriv and prlimit (util-linux)")
def test_without_permission_it_warns_and_runs():
    """CAP_SYS_NICE and CAP_IPC_LOCK dropped, rtprio and memlock limits 0: both refused, one
    warning line each, the run completes under the ordinary scheduler."""
    done = subprocess.run(
        ["setpriv", "--bounding-set=-sys_nice,-ipc_lock", "--inh-caps=-sys_nice,-ipc_lock",
         "prlimit", "--rtprio=0", "--memlock=0", str(RUNNER), "--rate-hz", "2000",
         "--duration", "0.1", "--json"], capture_output=True, text=True, timeout=60)
    if done.returncode != 0 and "setpriv" in done.stderr:
        pytest.skip(f"setpriv cannot drop capabilities here: {done.stderr.strip()}")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert (summary["sched_fifo"], summary["memory_locked"]) == (False, False)
    lines = done.stderr.splitlines()
    assert len(lines) == 2
    assert lines[0].startswith(MLOCK_REFUSED)
    assert lines[1].startswith(FIFO_REFUSED)
    assert summary["warnings"] == lines
    assert summary["ticks"] == 200


def test_shared_memory_without_a_peer_goes_safe_and_fails():
    name = f"/phrod-rt-pytest-{os.getpid()}"
    done = run("--plant", "shm", "--shm-name", name, "--peer-wait", "0.2", "--json")
    assert done.returncode == 1
    summary = json.loads(done.stdout)
    assert summary["fault"] == f"no plant peer on the shared memory {name} within 0.2 s"
    assert summary["ticks"] == 0 and summary["output_after_stop_V"] == [0, 0]
    assert "the actuator was driven to 0 V" in done.stderr
    assert not Path("/dev/shm" + name).exists()  # unlinked


def test_an_unwritable_log_is_an_error_before_the_run(tmp_path):
    target = tmp_path / "missing" / "rt.csv"
    done = run("--duration", "0.1", "--log", str(target))
    assert done.returncode == 1
    assert f"phrod-rt: error: cannot write {target}: No such file or directory" in done.stderr
    assert not target.parent.exists()


def start(*argv):
    return subprocess.Popen([str(RUNNER), *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_shared_memory_with_a_plant_process_closes_the_loop():
    """phrod-rt --plant shm and a second process, phrod-rt --serve-plant (the simulated plant
    as the peer): the step is driven across the shared memory. The stale-sample budget is
    raised to 200 periods (100 ms) so that a stall of this loaded virtual machine, which holds
    both processes up, does not latch the controller's stale-sensor fault."""
    name = f"/phrod-rt-pytest-loop-{os.getpid()}"
    runner = start("--plant", "shm", "--shm-name", name, "--rate-hz", "2000", "--duration", "1",
                   "--max-stale-periods", "200", "--json")
    plant = start("--serve-plant", "--shm-name", name, "--json")
    runner_out, runner_err = runner.communicate(timeout=30)
    plant_out, plant_err = plant.communicate(timeout=30)
    assert runner.returncode == 0, runner_err
    assert plant.returncode == 0, plant_err
    summary, served = json.loads(runner_out), json.loads(plant_out)
    assert summary["fault"] is None and summary["ticks"] == 2000
    assert served["ended"] == "the runner stopped" and not served["runner_lost"]
    assert served["served_ticks"] >= 1800  # a late peer serves the newest tick, skipping some
    # The tip (x) went to the 4 µm step: the commands reached the plant, its readings the loop.
    assert 3.5 < summary["final_tip_um"][0] < 4.5
    assert abs(summary["final_tip_um"][1]) < 0.5
    assert summary["output_after_stop_V"] == [0, 0]


def test_a_killed_plant_process_makes_it_go_safe_and_fail():
    name = f"/phrod-rt-pytest-kill-{os.getpid()}"
    runner = start("--plant", "shm", "--shm-name", name, "--rate-hz", "2000", "--duration", "30",
                   "--max-stale-periods", "200", "--json")
    plant = start("--serve-plant", "--shm-name", name)
    time.sleep(0.5)
    assert runner.poll() is None and plant.poll() is None  # running together
    plant.kill()  # SIGKILL: no goodbye
    killed = time.monotonic()
    stdout, stderr = runner.communicate(timeout=10)
    plant.communicate(timeout=10)
    assert time.monotonic() - killed < 2.0
    assert runner.returncode == 1
    summary = json.loads(stdout)
    assert summary["fault"] == ("the plant peer stopped beating: no heartbeat for 20 periods "
                                "(10 ms)")
    assert 500 <= summary["ticks"] < 60000
    assert summary["output_after_stop_V"] == [0, 0]
    assert ("phrod-rt: fault: the plant peer stopped beating: no heartbeat for 20 periods (10 "
            "ms); the actuator was driven to 0 V") in stderr
    assert not Path("/dev/shm" + name).exists()


def test_a_signal_while_waiting_for_the_peer_stops_it():
    name = f"/phrod-rt-pytest-wait-{os.getpid()}"
    runner = start("--plant", "shm", "--shm-name", name, "--peer-wait", "30", "--json")
    deadline = time.monotonic() + 10
    while not Path("/dev/shm" + name).exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    runner.send_signal(signal.SIGINT)
    stdout, stderr = runner.communicate(timeout=5)
    assert runner.returncode == 130, stderr
    summary = json.loads(stdout)
    assert summary["stopped_by"] == "SIGINT" and summary["ticks"] == 0
    assert summary["output_after_stop_V"] == [0, 0]
    assert not Path("/dev/shm" + name).exists()


# ---- --plant iio (phrod-rt's libiio backend; tests/cpp/test_rt_iio_plant_io.cpp has the rest) --

IIO_DTD = (
    "<!DOCTYPE context [<!ELEMENT context (device)*><!ELEMENT device (channel|attribute)*>"
    "<!ELEMENT channel (scan-element?,attribute*)><!ELEMENT attribute EMPTY>"
    "<!ELEMENT scan-element EMPTY><!ATTLIST context name CDATA #REQUIRED description CDATA "
    "#IMPLIED><!ATTLIST device id CDATA #REQUIRED name CDATA #IMPLIED><!ATTLIST channel id "
    "CDATA #REQUIRED type (input|output) #REQUIRED name CDATA #IMPLIED><!ATTLIST scan-element "
    "index CDATA #REQUIRED format CDATA #REQUIRED scale CDATA #IMPLIED><!ATTLIST attribute name "
    "CDATA #REQUIRED filename CDATA #IMPLIED value CDATA #IMPLIED>]>")


def iio_rig(tmp_path, **changes):
    """An XML context with a 4-channel ADC and a 2-channel DAC, and the configuration file
    mapping the six signals onto it (``changes``: key -> value lines replaced), in a new
    folder under ``tmp_path``."""
    tmp_path = tmp_path / f"rig{len(list(tmp_path.glob('rig*')))}"
    tmp_path.mkdir()
    channels = "".join(f'<channel id="voltage{c}" type="input"><attribute name="raw" '
                       f'filename="in_voltage{c}_raw"/></channel>' for c in range(4))
    outputs = "".join(f'<channel id="voltage{c}" type="output"><attribute name="raw" '
                      f'filename="out_voltage{c}_raw"/></channel>' for c in range(2))
    xml = tmp_path / "rig.xml"
    xml.write_text(f'<?xml version="1.0" encoding="utf-8"?>\n{IIO_DTD}\n<context name="xml">'
                   f'<device id="iio:device0" name="adc">{channels}</device>'
                   f'<device id="iio:device1" name="dac">{outputs}</device></context>\n')
    keys = {"context": f"xml:{xml}"}
    for c, name in enumerate(("tip_x", "tip_y", "tube_x", "tube_y")):
        keys[name] = f"adc:voltage{c}"
        keys[f"{name}.m_per_count"] = "1e-9"
    for c, name in enumerate(("drive_x", "drive_y")):
        keys.update({name: f"dac:voltage{c}", f"{name}.counts_per_volt": "3276.7",
                     f"{name}.zero_counts": "32768", f"{name}.min_counts": "0",
                     f"{name}.max_counts": "65535"})
    keys.update(changes)
    config = tmp_path / "rig.conf"
    config.write_text("".join(f"{key} = {value}\n" for key, value in keys.items()))
    return config


def iio_built():
    done = run("--plant", "iio", "--iio-config", "/nonexistent")
    return "built without libiio" not in done.stderr


def test_the_iio_plant_needs_its_configuration_and_refuses_a_bad_one(tmp_path):
    if not iio_built():
        done = run("--plant", "iio", "--iio-config", str(iio_rig(tmp_path)))
        assert done.returncode == 2
        assert "--plant = 'iio' is invalid: this phrod-rt was built without libiio" in done.stderr
        pytest.skip("phrod-rt was built without libiio (PHROD_WITH_IIO)")
    for argv, message in [
        (["--plant", "iio"], "--plant iio needs --iio-config FILE"),
        (["--iio-config", "x.conf"], "--iio-config is only for --plant iio (the plant is "
                                     "simulated)"),
        (["--plant", "iio", "--iio-config", str(tmp_path / "none.conf")],
         f"--iio-config = '{tmp_path / 'none.conf'}' is invalid: the file cannot be read"),
        (["--plant", "iio", "--iio-config", str(iio_rig(tmp_path, **{"tip_x": "scope:v0"}))],
         "tip_x = 'scope:v0' is invalid: the context 'xml:"),
        (["--plant", "iio", "--iio-config",
          str(iio_rig(tmp_path, **{"drive_y.max_counts": "40000"}))],
         "drive_y.counts_per_volt = 3276.7 is invalid: the controller's command 10 V (its "
         "voltage limit 200 V over the amplifier's gain 20) is code 65535, outside the DAC's "
         "range 0..40000"),
    ]:
        done = run(*argv)
        assert done.returncode == 2, (argv, done.stderr)
        assert f"phrod-rt: error: {message}" in done.stderr, done.stderr
        assert done.stdout == ""


def test_an_iio_context_that_cannot_convert_ends_the_run_safely(tmp_path):
    """An XML context resolves the channels but cannot read them: the first tick's read fails,
    the runner writes the safe command and exits 1 naming the signal, the channel and the
    error."""
    if not iio_built():
        pytest.skip("phrod-rt was built without libiio (PHROD_WITH_IIO)")
    done = run("--plant", "iio", "--iio-config", str(iio_rig(tmp_path)), "--rate-hz", "2000",
               "--duration", "1", "--json", "--no-realtime")
    assert done.returncode == 1, done.stderr
    summary = json.loads(done.stdout)
    assert summary["plant"] == "iio" and summary["ticks"] == 1
    assert summary["fault"].startswith("iio: reading tip_x (adc:voltage0) failed: Function not "
                                       "implemented")
    assert "the actuator was driven to 0 V" in done.stderr
