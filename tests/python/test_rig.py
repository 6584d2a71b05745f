"""The simulated rig from Python: a run's log comes back as arrays, bad configurations raise."""

import numpy as np
import pytest

from phrod import _core, controllers
from phrod.scenarios import rig


def test_rigid_fiber_rig_run_returns_its_log(tmp_path):
    log_path = tmp_path / "rig.csv"
    stats = _core.run_rigid_fiber_rig(target=_core.Trajectory.setpoint([4e-6, 0.0]),
                                      duration=0.3, log_path=str(log_path))
    assert stats.ticks == 3000 and stats.overruns == 0
    log = _core.read_sample_log(str(log_path))
    assert set(log) >= {"t_s", "tip_m", "actuator_m", "target_m", "voltage_V", "status"}
    assert len(log["t_s"]) == 3000
    np.testing.assert_allclose(np.diff(log["t_s"]), 1e-4, rtol=1e-9)
    # Settled within the sensor noise (20 nm std, 10 nm quantum) over the last 0.1 s.
    tail = log["tip_m"][-1000:]
    assert abs(np.mean(tail) - 4e-6) < 10e-9
    assert 10e-9 < np.std(tail) < 40e-9


def test_every_fault_bit_counts_in_the_rig_metrics(tmp_path):
    # The mask is the union of the named fault bits (every status bit but the saturation's),
    # and a run whose tip sensor drops out reports its faults through rig_metrics.
    bits = _core.STATUS_BITS
    assert _core.FAULT_MASK == sum(value for name, value in bits.items() if name != "saturated")
    assert len(set(bits.values())) == len(bits) and bits["saturated"] == 1
    assert rig.FAULT_BITS == _core.FAULT_MASK
    sensor = _core.SensorModel()
    sensor.fault = _core.SensorFault(kind=_core.SensorFaultKind.DROPOUT, start=0.05,
                                     duration=0.01)
    log_path = tmp_path / "rig.csv"
    stats = _core.run_rigid_fiber_rig(target=_core.Trajectory.setpoint([2e-6, 0.0]),
                                      duration=0.1, tip_sensor=sensor, log_path=str(log_path))
    run = rig.RigRun("step", (500.0, 1.0), {key: np.asarray(value) for key, value in
                                            _core.read_sample_log(str(log_path)).items()},
                     stats, 1.0, 0.08, "ida-pbc")
    faults = rig.rig_metrics(run)["faults"]
    assert faults & bits["nonfinite_sample"] and faults & bits["latched"]


def test_rig_configuration_errors_name_the_field(tmp_path):
    with pytest.raises(ValueError, match="EmbeddedControllerConfig.velocity_cutoff_hz"):
        _core.EmbeddedControllerConfig(velocity_cutoff_hz=1e6)
    with pytest.raises(ValueError, match="no field 'gain'"):
        _core.EmbeddedControllerConfig(gain=2.0)
    with pytest.raises(ValueError, match="SensorModel.latency_periods"):
        _core.SensorModel(latency_periods=40)
    with pytest.raises(ValueError, match="duration"):
        _core.run_rigid_fiber_rig(target=_core.Trajectory.setpoint([0.0, 0.0]), duration=0.0,
                                  log_path=str(tmp_path / "x.csv"))


def test_embedded_controller_step_from_python():
    controller = _core.EmbeddedController(_core.EmbeddedControllerConfig())
    controller.set_target(4e-6)
    out = controller.step(1e-6, 1, 2e-6, 1)
    assert out["force"] == pytest.approx(500 * 3e-6 + 27.5713 * 2e-6, rel=1e-12)
    fault = controller.step(float("nan"), 2, 0.0, 2)
    assert fault["voltage"] == 0.0 and fault["status"] & 0x10


def test_fiber_rig_step_settles_within_the_sensor_noise():

    run = rig.run_rig("step", duration=1.5, elements=8)
    metrics = rig.rig_metrics(run)
    assert metrics["overruns"] == 0 and metrics["faults"] == 0
    # Steady-state error of the mean within the noise of the mean (20 nm sensors, 10 nm steps).
    assert metrics["final_error_um"] < 0.05
    assert metrics["noise_std_um"] < 0.1


def test_fiber_rig_push_is_recovered():

    run = rig.run_rig("push", duration=3.0, push_start=1.0, elements=8)
    metrics = rig.rig_metrics(run)
    assert metrics["lowest_tip_um"] < -10.0  # the push moved the tip far past zero
    assert metrics["final_error_um"] < 0.05   # and the loop brought it back to 6 µm


def test_fiber_rig_with_the_thesis_rig_gains_trips_the_safety():

    run = rig.run_rig("step", duration=0.5, gains=controllers.THESIS_RIG_GAINS, elements=8)
    metrics = rig.rig_metrics(run)
    assert metrics["faults"] != 0  # sensor out of range: output held at 0 V
    assert np.all(run.log["voltage_V"][-100:] == 0.0)
