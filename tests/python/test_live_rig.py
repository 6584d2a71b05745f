"""The live rig's binding (phrod._core.LiveRig): bad input is a ValueError naming the
parameter with the loop unchanged, blocking calls release the GIL, samples come back as
arrays."""

import threading
import time

import numpy as np
import pytest

from phrod import _core


def rigid_rig(**options):
    controller = _core.EmbeddedControllerConfig(Kt=50.0, bt=1.0)
    return _core.LiveRig(plant="rigid", controller=controller, **options)


def test_bad_input_raises_value_error_naming_the_parameter():
    rig = rigid_rig(decimation=10)
    rig.set_setpoint(1e-6, 2e-6)
    for call, name in ((lambda: rig.set_gains(-1.0, 1.0), "Kt"),
                       (lambda: rig.set_gains(1.0, float("nan")), "bt"),
                       (lambda: rig.set_setpoint(1.0, 0.0), "setpoint x")):
        with pytest.raises(ValueError, match=name):
            call()
    state = rig.state()
    assert (state["Kt"], state["bt"]) == (50.0, 1.0)
    assert state["setpoint_m"] == (1e-6, 2e-6)
    with pytest.raises(ValueError, match="decimation"):
        rigid_rig(decimation=0)
    with pytest.raises(ValueError, match="plant"):
        _core.LiveRig(plant="glass")


def test_samples_come_back_as_arrays_every_decimation_ticks():
    rig = rigid_rig(decimation=10)
    rig.set_setpoint(4e-6, -2e-6)
    rig.run_ticks(1000)
    samples = rig.drain()
    assert samples["t_s"].shape == (100,) and samples["tip_m"].shape == (100, 2)
    np.testing.assert_allclose(np.diff(samples["t_s"]), 1e-3, rtol=1e-9)
    np.testing.assert_array_equal(samples["target_m"][-1], [4e-6, -2e-6])
    # Settled at 0.1 s (the collocated rigid loop's time constant bt / Kt is 20 ms).
    np.testing.assert_allclose(samples["tip_m"][-1], [4e-6, -2e-6], atol=0.15e-6)


def test_waiting_for_samples_releases_the_gil():
    rig = rigid_rig(decimation=100)
    counter = [0]
    stop = threading.Event()

    def count():
        while not stop.is_set():
            counter[0] += 1

    worker = threading.Thread(target=count)
    worker.start()
    rig.start()
    before = counter[0]
    began = time.monotonic()
    assert rig.wait_for_samples(10, 5.0)  # 0.09 s of loop
    waited = time.monotonic() - began
    during = counter[0] - before
    stop.set()
    worker.join()
    rig.stop()
    # Held, the GIL would let the worker in for at most a switch interval (5 ms) of the wait.
    assert waited > 0.05 and during > 20_000, (waited, during)
    assert rig.state()["running"] is False and rig.state()["ticks"] >= 901
