"""The desk's server without a browser (Starlette's TestClient): the REST contract, the
WebSocket protocol, input validation with the loop unchanged, the stability guard, one
controlling client, recording with provenance, the bind address of ``phrod desk``."""

import json
import time

import numpy as np
import pytest

pytest.importorskip("fastapi", reason="the desk needs fastapi (pip install 'phrod[desk]')")
from fastapi.testclient import TestClient

from phrod import cli
from phrod.desk import Desk, server

ELEMENTS = 4  # a coarse fibre: the protocol, not the physics, is under test here


@pytest.fixture
def desk(tmp_path):
    desk = Desk(elements=ELEMENTS, record_dir=tmp_path / "records")
    yield desk
    desk.close()


@pytest.fixture
def client(desk):
    with TestClient(server.make_app(desk, frame_rate_hz=50.0)) as client:
        yield client


def test_page_and_the_state_contract(client):
    page = client.get("/")
    assert page.status_code == 200 and "/static/plotly.min.js" in page.text
    plotly = client.get("/static/plotly.min.js")
    assert plotly.status_code == 200 and len(plotly.content) > 1_000_000  # the real library
    assert client.get("/static/desk.js").status_code == 200
    state = client.get("/api/state").json()
    assert state["running"] is False
    assert state["law"] == "ida-pbc"
    assert state["gains"] == {"Kt": 1.0, "bt": 0.1}  # the fibre robot's gains
    assert state["setpoint_um"] == {"x_um": 0.0, "y_um": 0.0}
    assert set(state["tip_um"]) == {"x_um", "y_um"}


def test_setpoint_start_and_stop_drive_the_loop(client):
    answer = client.post("/api/setpoint", json={"x_um": 2.0, "y_um": -1.5})
    assert answer.status_code == 200
    assert answer.json()["state"]["setpoint_um"] == pytest.approx({"x_um": 2.0, "y_um": -1.5})
    assert client.post("/api/start").json()["state"]["running"] is True
    time.sleep(0.3)
    state = client.get("/api/state").json()
    assert state["running"] and state["ticks"] > 1000  # 10 kHz: 0.3 s is 3000 ticks
    assert client.post("/api/stop").json()["state"]["running"] is False
    ticks = client.get("/api/state").json()["ticks"]
    time.sleep(0.05)
    assert client.get("/api/state").json()["ticks"] == ticks


@pytest.mark.parametrize("route, body, named", [
    ("gains", {"Kt": -1.0, "bt": 0.1}, "Kt"),
    ("gains", {"Kt": 1.0, "bt": -0.5}, "bt"),
    ("gains", {"Kt": 2e6, "bt": 0.1}, "Kt"),
    ("gains", {"Kt": "stiff", "bt": 0.1}, "Kt"),
    ("gains", {"Kt": 1.0}, "bt is missing"),
    ("setpoint", {"x_um": 500.0, "y_um": 0.0}, "setpoint x"),
    ("setpoint", {"x_um": 0.0, "y_um": None}, "y_um"),
    ("law", {"law": "pid"}, "law"),
    ("scan", {"pattern": "raster"}, "pattern"),
    ("scan", {"pattern": "spiral", "amplitude_um": 500.0}, "trajectory point"),
    ("record", {"action": "pause"}, "action"),
])
def test_bad_input_is_refused_with_its_reason_and_the_loop_unchanged(client, route, body,
                                                                      named):
    client.post("/api/setpoint", json={"x_um": 1.0, "y_um": 2.0})
    client.post("/api/start")
    before = client.get("/api/state").json()
    answer = client.post(f"/api/{route}", json=body)
    assert answer.status_code == 400, answer.text
    assert named in answer.json()["error"]
    after = client.get("/api/state").json()
    for key in ("running", "law", "gains", "setpoint_um", "scan"):
        assert after[key] == before[key], key
    assert client.post("/api/gains", content=b"{not json").status_code == 400


def test_unstable_gains_are_shown_and_applied_only_when_confirmed(client):
    # The thesis's rig gains (Kt = 500, bt = 1) are unstable on the fibre (docs/validation.md).
    verdict = client.post("/api/stability", json={"Kt": 500.0, "bt": 1.0}).json()["stability"]
    assert verdict["stable"] is False and verdict["spectral_radius"] > 1.0
    answer = client.post("/api/gains", json={"Kt": 500.0, "bt": 1.0})
    assert answer.status_code == 409
    assert answer.json()["unstable"] is True and "confirm" in answer.json()["error"]
    assert client.get("/api/state").json()["gains"] == {"Kt": 1.0, "bt": 0.1}
    stable = client.post("/api/gains", json={"Kt": 2.0, "bt": 0.1})
    assert stable.status_code == 200 and stable.json()["stability"]["stable"] is True
    confirmed = client.post("/api/gains", json={"Kt": 500.0, "bt": 1.0, "confirm": True})
    assert confirmed.status_code == 200
    assert client.get("/api/state").json()["gains"] == {"Kt": 500.0, "bt": 1.0}


def test_websocket_frames_and_one_controlling_client(client):
    with client.websocket_connect("/ws") as first:
        hello = json.loads(first.receive_text())
        assert hello["type"] == "hello" and hello["role"] == "control" and hello["token"]
        token = hello["token"]
        with client.websocket_connect("/ws") as second:
            other = json.loads(second.receive_text())
            assert other["role"] == "read-only" and other["token"] is None
            # The second page (or a script without the token) is read-only ...
            refused = client.post("/api/setpoint", json={"x_um": 3.0, "y_um": 0.0})
            assert refused.status_code == 403 and "read-only" in refused.json()["error"]
            assert client.post("/api/start", headers={"X-Desk-Token": "guess"}).status_code \
                == 403
            assert client.get("/api/state").json()["running"] is False
            # ... the controller is not.
            headers = {"X-Desk-Token": token}
            assert client.post("/api/setpoint", json={"x_um": 3.0, "y_um": 0.0},
                               headers=headers).status_code == 200
            assert client.post("/api/start", headers=headers).status_code == 200
            frames = []
            while sum(len(f["samples"]["t_s"]) for f in frames) < 30:
                message = json.loads(first.receive_text())
                assert message["type"] == "frame"
                frames.append(message)
                first.send_text(json.dumps({"type": "ack", "seq": message["seq"]}))
            watched = json.loads(second.receive_text())
            assert watched["type"] == "frame"  # a read-only page watches too
        seqs = [f["seq"] for f in frames]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
        t = np.concatenate([f["samples"]["t_s"] for f in frames])
        assert np.all(np.diff(t) > 0)
        # 100 samples per second at 10 kHz: decimation 100, 10 ms apart.
        np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-9)
        sample = frames[-1]["samples"]
        k = len(sample["t_s"])
        for key in ("tip_um", "actuator_um", "target_um", "voltage_V", "status"):
            assert np.shape(sample[key]) == (k, 2), key
        assert sample["target_um"][-1] == pytest.approx([3.0, 0.0])
        assert frames[-1]["state"]["running"] is True
        assert client.get("/api/latency").json()["page_round_trip"]["count"] > 0
    # Every page closed: control released, the loop as it was (running, its setpoint).
    time.sleep(0.1)
    state = client.get("/api/state").json()
    assert state["control_held"] is False and state["running"] is True
    assert state["setpoint_um"] == pytest.approx({"x_um": 3.0, "y_um": 0.0})
    assert client.post("/api/stop").status_code == 200


def test_control_passes_to_the_page_left_open(client):
    def hello(socket):
        message = json.loads(socket.receive_text())
        while message["type"] != "hello":  # frames may come first
            message = json.loads(socket.receive_text())
        return message

    with client.websocket_connect("/ws") as a:
        assert hello(a)["role"] == "control"
        with client.websocket_connect("/ws") as b:
            assert hello(b)["role"] == "read-only"
        assert client.get("/api/state").json()["control_held"] is True  # a still controls
    with client.websocket_connect("/ws") as a, client.websocket_connect("/ws") as b:
        assert hello(a)["role"] == "control"
        assert hello(b)["role"] == "read-only"
        a.close()
        promoted = hello(b)
        assert promoted["role"] == "control" and promoted["token"]
        headers = {"X-Desk-Token": promoted["token"]}
        assert client.post("/api/start", headers=headers).status_code == 200
        assert client.post("/api/stop").status_code == 403


def test_law_changes_only_while_stopped_and_scan_runs(client):
    client.post("/api/start")
    answer = client.post("/api/law", json={"law": "collocated"})
    assert answer.status_code == 409 and "stopped" in answer.json()["error"]
    client.post("/api/stop")
    answer = client.post("/api/law", json={"law": "collocated", "Kt": 50.0, "bt": 1.0})
    assert answer.status_code == 200
    state = answer.json()["state"]
    assert state["law"] == "collocated" and state["gains"] == {"Kt": 50.0, "bt": 1.0}
    answer = client.post("/api/scan", json={"pattern": "lissajous", "amplitude_um": 3.0,
                                            "duration_s": 2.0, "frequency_x_hz": 1.0,
                                            "frequency_y_hz": 2.0})
    assert answer.status_code == 200 and answer.json()["state"]["scan"]["pattern"] == "lissajous"
    # At t = 0 the Lissajous figure starts at (0, A).
    assert answer.json()["state"]["setpoint_um"]["y_um"] == pytest.approx(3.0)


def test_recording_is_written_with_provenance_and_downloadable(client, tmp_path):
    client.post("/api/setpoint", json={"x_um": 1.0, "y_um": 0.0})
    client.post("/api/start")
    assert client.post("/api/record", json={"action": "start"}).status_code == 200
    time.sleep(0.3)
    client.post("/api/gains", json={"Kt": 2.0, "bt": 0.1})
    time.sleep(0.1)
    answer = client.post("/api/record", json={"action": "stop"})
    assert answer.status_code == 200
    record = answer.json()["record"]
    assert record["rows"] >= 20  # 0.4 s at 100 samples/s, a margin for a loaded machine
    download = client.get(f"/api/records/{record['name']}")
    assert download.status_code == 200
    lines = download.text.strip().splitlines()
    assert lines[0].startswith("t_s,tip_x_um,tip_y_um") and len(lines) == record["rows"] + 1
    provenance = json.loads((tmp_path / "records" / (record["name"] + ".provenance.json"))
                            .read_text())
    assert provenance["robot"]["name"] == "fiber"
    events = [event["event"] for event in provenance["extra"]["events"]]
    assert events[0] == "record_start" and "gains" in events
    assert client.get("/api/records/nothing.csv").status_code == 404


def test_desk_binds_the_loopback_by_default_and_warns_otherwise(monkeypatch, capsys, tmp_path):
    calls = []
    monkeypatch.setattr(server, "serve", lambda desk, **kw: (calls.append(kw), desk.close()))
    assert cli.main(["desk", "--elements", "2", "--record-dir", str(tmp_path)]) == 0
    assert calls[-1]["host"] == "127.0.0.1" and calls[-1]["port"] == 8765
    captured = capsys.readouterr()
    assert "http://127.0.0.1:8765/" in captured.out and "warning" not in captured.err
    assert cli.main(["desk", "--elements", "2", "--host", "0.0.0.0", "--port", "9001",
                     "--record-dir", str(tmp_path)]) == 0
    assert calls[-1]["host"] == "0.0.0.0" and calls[-1]["port"] == 9001
    assert "warning" in capsys.readouterr().err
    assert server.bind_warning("::1") is None and server.bind_warning("192.168.1.2")
    assert cli.main(["desk", "--port", "0"]) == 2
