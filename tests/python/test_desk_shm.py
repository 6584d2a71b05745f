"""``phrod desk --rig shm``: the desk's loop against a plant process on phrod-rt's shared-memory
channel, here ``phrod-rt --serve-plant`` started by the test (the simulated fibre, n = 10, as a
separate process). Through the server (Starlette's TestClient): the /api/state contract keys,
the setpoint reached within a tolerance the offline rig sets, a killed peer shown as a plant
fault (not running, 0 V, the reason) and a start with no peer refused (409) without a hang;
bad flag values refused (exit 2 naming the flag)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi", reason="the desk needs fastapi (pip install 'phrod[desk]')")
from fastapi.testclient import TestClient

from phrod import _core, cli
from phrod.desk import Desk, server

SOURCE_ROOT = Path(__file__).resolve().parents[2]
CONTRACT = ("running", "law", "gains", "setpoint_um", "tip_um", "rig", "plant", "plant_fault",
            "faulted", "voltage_V")


def find_runner():
    for candidate in (Path(sys.executable).parent / "phrod-rt",
                      SOURCE_ROOT / "build" / "dev" / "phrod-rt"):
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    return None


RUNNER = find_runner()
pytestmark = pytest.mark.skipif(RUNNER is None or not hasattr(_core.LiveRig, "on_shared_memory"),
                                reason="phrod-rt and the shared-memory rig are Linux only")


def start_peer(name):
    return subprocess.Popen([str(RUNNER), "--serve-plant", "--shm-name", name, "--no-realtime",
                             "--peer-wait", "10"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def offline_final_tip_um(duration):
    """The offline rig (another code path: run_fiber_rig on the virtual clock) with the desk's
    controller on the fibre preset's n = 10 plant and phrod-rt's sensors: x's tip at the end of
    a 4 µm step, µm."""
    desk = Desk(elements=10)
    config = desk.rig.config
    desk.close()
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"desk_shm_offline_{os.getpid()}.csv"
    _core.run_fiber_rig(target=_core.Trajectory.setpoint([4e-6, 0.0]), duration=duration,
                        controller=config, tip_sensor=_core.SensorModel(seed=1),
                        actuator_sensor=_core.SensorModel(seed=2), log_path=str(path),
                        elements=10, axis=0)
    log = _core.read_sample_log(str(path))
    path.unlink()
    return np.asarray(log["tip_m"]) * 1e6, np.asarray(log["t_s"])


@pytest.fixture
def shm_name():
    return f"/phrod-desk-pytest-{os.getpid()}"


def test_the_desk_runs_over_shared_memory_and_shows_a_killed_peer(tmp_path, shm_name):
    tip_offline, t_offline = offline_final_tip_um(1.0)
    band_um = 0.2  # 5 % of the step, 10 sensor-noise standard deviations
    outside = np.nonzero(np.abs(tip_offline - 4.0) > band_um)[0]
    settling = t_offline[outside[-1]] + 1e-4  # the offline rig's settling time, ~0.4 s
    assert 0.1 < settling < 0.7
    # Two processes without real-time priority on a loaded CI machine: the stale-sample limit
    # and the peer timeout at 100 ms (docs/validation.md, the desk over shared memory).
    desk = Desk(elements=10, record_dir=tmp_path, rig="shm", shm_name=shm_name,
                peer_timeout_periods=1000, max_stale_periods=1000)
    peer = None
    try:
        with TestClient(server.make_app(desk, frame_rate_hz=50.0)) as client:
            state = client.get("/api/state").json()
            for key in CONTRACT:
                assert key in state, key
            assert state["rig"] == "shm" and state["plant"] == f"shared memory {shm_name}"
            assert state["running"] is False and state["plant_fault"] is None
            # No peer yet: start is refused with the reason, promptly, the loop stopped.
            began = time.monotonic()
            refused = client.post("/api/start")
            assert time.monotonic() - began < 3.0
            assert refused.status_code == 409 and "no plant peer" in refused.json()["error"]
            state = client.get("/api/state").json()
            assert state["running"] is False and state["faulted"] is True
            assert "no plant peer answers" in state["plant_fault"]
            # With phrod-rt --serve-plant as the peer the loop runs and reaches the setpoint.
            peer = start_peer(shm_name)
            deadline = time.monotonic() + 10.0
            while True:
                answer = client.post("/api/start")
                if answer.status_code == 200 or time.monotonic() > deadline:
                    break
                time.sleep(0.1)
            assert answer.status_code == 200, answer.text
            assert answer.json()["state"]["running"] is True
            assert answer.json()["state"]["plant_fault"] is None
            client.post("/api/setpoint", json={"x_um": 4.0, "y_um": -3.0})
            time.sleep(2.0 * settling)
            tips = []
            for _ in range(30):  # 30 readings 10 ms apart
                state = client.get("/api/state").json()
                tips.append([state["tip_um"]["x_um"], state["tip_um"]["y_um"]])
                time.sleep(0.01)
            error = np.asarray(tips) - [4.0, -3.0]
            # (Under a load of 7 on the 2 cores a stall beyond the 100 ms peer timeout stopped
            # the loop once: the reason is printed.)
            assert state["running"] is True and state["plant_fault"] is None, state["plant_fault"]
            # Reached: the mean over 0.3 s within the settling band (0.2 µm, 5 % of the step),
            # every reading within 1.5 µm (well off the start at 0): with the server's threads
            # in this process and the loop and the peer process without real-time priority on a
            # loaded 2-core machine, periods the peer answers late kick the fibre's lightly
            # damped mode (eq. (61) at Kt = 1 N/m), measured at 0.1-0.66 µm with means
            # <= 0.1 µm (docs/validation.md, the desk over shared memory).
            assert np.all(np.abs(error.mean(axis=0)) < band_um), error
            assert np.all(np.abs(error) < 1.5), error
            assert state["ticks"] > 0.9 * 2.0 * settling * 1e4  # the loop rate held (10 kHz)
            # The peer killed: a plant fault within the timeout (100 ms) plus scheduling.
            peer.kill()
            peer.wait(timeout=10)
            killed = time.monotonic()
            while client.get("/api/state").json()["running"]:
                assert time.monotonic() - killed < 3.0
                time.sleep(0.01)
            state = client.get("/api/state").json()
            assert state["faulted"] is True
            assert state["plant_fault"] == ("the plant peer stopped beating: no heartbeat for "
                                            "1000 periods (100 ms)")
            assert state["voltage_V"] == {"x_V": 0.0, "y_V": 0.0}  # 0 V commanded
    finally:
        desk.close()
        if peer is not None and peer.poll() is None:
            peer.kill()
            peer.wait(timeout=10)


@pytest.mark.parametrize("argv, named", [
    (["--rig", "glass"], "--rig"),
    (["--rig", "shm", "--shm-name", "no-slash"], "--shm-name"),
    (["--rig", "shm", "--peer-timeout-periods", "0"], "--peer-timeout-periods"),
    (["--max-stale-periods", "0"], "--max-stale-periods"),
    (["--shm-name", "/x"], "--shm-name"),
])
def test_bad_flag_values_are_refused_naming_the_flag(argv, named, capsys, tmp_path):
    try:
        code = cli.main(["desk", *argv, "--record-dir", str(tmp_path)])
    except SystemExit as done:  # argparse's own refusal (a value outside --rig's choices)
        code = done.code
    assert code == 2
    assert named in capsys.readouterr().err
