"""The controller FMU (issue 19) driven by FMPy: its model description validates, it equals
``phrod._core.EmbeddedController`` (the C API's controller) step for step, bit for bit, under
each law and with the actuator compensation, and it refuses a wrong communication step and bad
parameter values with fmi2Error and a logged message.

The FMU is built by CMake (``-DPHROD_BUILD_FMU=ON``) as ``phrod_controller.fmu`` in the build
directory; these tests look for it with ``phrod.fmu.find_fmu`` (``$PHROD_FMU_DIR``, then
``build/dev``, ``build/embedded`` and ``build/fmu``), and are skipped (with the reason) when it
or FMPy is absent.
"""

from __future__ import annotations

import struct
from ctypes import byref

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="FMPy is not installed (pip install fmpy)")
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from phrod import _core, controllers  # noqa: E402
from phrod.fmu import controller_start_values as start_values  # noqa: E402
from phrod.fmu import find_fmu  # noqa: E402

FMU_NAME = "phrod_controller.fmu"
PERIOD = 1e-4  # the FMU's default sample period, s


FMU_PATH = find_fmu("controller")
pytestmark = pytest.mark.skipif(
    FMU_PATH is None,
    reason=f"{FMU_NAME} not built: configure with -DPHROD_BUILD_FMU=ON and set PHROD_FMU_DIR "
           "to its build directory")


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory):
    return fmpy.extract(str(FMU_PATH), str(tmp_path_factory.mktemp("fmu") / "controller"))


@pytest.fixture(scope="module")
def description(unzipped):
    return fmpy.read_model_description(unzipped)


class Controller:
    """One FMU instance through FMPy's low-level FMU2Slave, its log messages collected."""

    def __init__(self, unzipped, description, start_values=None):
        self.references = {v.name: v.valueReference for v in description.modelVariables}
        self.types = {v.name: v.type for v in description.modelVariables}
        self.messages = []

        def log(_environment, _instance, status, _category, message):
            self.messages.append((status, message.decode("utf-8")))

        # Kept on self: ctypes callbacks must outlive the instance.
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        addLoggerProxy(byref(self.callbacks))  # formats the variadic message natively
        self.fmu = FMU2Slave(guid=description.guid, unzipDirectory=unzipped,
                             modelIdentifier=description.coSimulation.modelIdentifier,
                             instanceName="controller")
        self.fmu.instantiate(callbacks=self.callbacks)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        try:
            for name, value in (start_values or {}).items():
                self.set(name, value)
            self.fmu.exitInitializationMode()
        except FMICallException:
            self.fmu.freeInstance()
            raise
        self.time = 0.0

    def set(self, name, value):
        if self.types[name] == "Integer":
            self.fmu.setInteger([self.references[name]], [int(value)])
        else:
            self.fmu.setReal([self.references[name]], [float(value)])

    def real(self, name):
        return self.fmu.getReal([self.references[name]])[0]

    def integer(self, name):
        return self.fmu.getInteger([self.references[name]])[0]

    def step(self, step_size=None):
        self.fmu.doStep(self.time, PERIOD if step_size is None else step_size)
        self.time += PERIOD

    def errors(self):
        return [message for status, message in self.messages if status == 3]

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def recorded_inputs(steps=3000, seed=19):
    """A recorded sequence per axis: random-ish tip and tube positions around a response to
    the setpoint, which jumps to 4 um (x) and -2 um (y) a third of the way in (m)."""
    rng = np.random.default_rng(seed)
    k = np.arange(steps)
    ref = np.stack([np.where(k < steps // 3, 0.0, 4e-6), np.where(k < steps // 3, 0.0, -2e-6)])
    response = ref * (1.0 - np.exp(-np.maximum(k - steps // 3, 0) / 200.0))
    tip = response + 3e-7 * rng.standard_normal((2, steps))
    tube = 0.7 * response + 2e-7 * rng.standard_normal((2, steps))
    return tip, tube, ref


def bits(values):
    return [struct.pack("<d", v) for v in values]


def run_both(unzipped, description, config, gain_change=None):
    """The FMU and two EmbeddedControllers (x, y) over the recorded inputs; the outputs of both
    as {name: (fmu list, reference list)}. gain_change = (step, Kt, bt): tuned at that step."""
    tip, tube, ref = recorded_inputs()
    fmu = Controller(unzipped, description, start_values(config))
    references = [_core.EmbeddedController(config) for _ in range(2)]
    got = {f"{name}_{axis}": ([], []) for name in ("voltage", "command", "force",
                                                   "tube_velocity", "status") for axis in "xy"}
    for k in range(tip.shape[1]):
        if gain_change is not None and k == gain_change[0]:
            fmu.set("Kt", gain_change[1])
            fmu.set("bt", gain_change[2])
            for controller in references:
                assert controller.set_gains(gain_change[1], gain_change[2])
        for a, axis in enumerate("xy"):
            fmu.set(f"tip_{axis}", tip[a, k])
            fmu.set(f"tube_{axis}", tube[a, k])
            fmu.set(f"ref_{axis}", ref[a, k])
        fmu.step()
        for a, axis in enumerate("xy"):
            references[a].set_target(ref[a, k])
            out = references[a].step(tip[a, k], k + 1, tube[a, k], k + 1)
            for name, key in (("voltage", "voltage"), ("command", "command"),
                              ("force", "force"), ("tube_velocity", "actuator_velocity")):
                got[f"{name}_{axis}"][0].append(fmu.real(f"{name}_{axis}"))
                got[f"{name}_{axis}"][1].append(out[key])
            got[f"status_{axis}"][0].append(fmu.integer(f"status_{axis}"))
            got[f"status_{axis}"][1].append(int(out["status"]))
    fmu.close()
    return got


def assert_bit_for_bit(got):
    for name, (fmu_values, reference) in got.items():
        if name.startswith("status"):
            assert fmu_values == reference, name
        else:
            mismatches = sum(a != b for a, b in zip(bits(fmu_values), bits(reference)))
            assert mismatches == 0, f"{name}: {mismatches} of {len(reference)} steps differ"


def test_model_description_validates():
    assert validate_fmu(str(FMU_PATH)) == []
    description = fmpy.read_model_description(str(FMU_PATH), validate=True)
    assert description.coSimulation.modelIdentifier == "phrod_controller"
    assert description.defaultExperiment.stepSize == str(PERIOD) or float(
        description.defaultExperiment.stepSize) == PERIOD
    variables = {v.name: v for v in description.modelVariables}
    for name in ("tip_x", "tip_y", "tube_x", "tube_y", "ref_x", "ref_y"):
        assert variables[name].causality == "input" and variables[name].unit == "m"
    for name in ("voltage_x", "voltage_y"):
        assert variables[name].causality == "output" and variables[name].unit == "V"
    assert variables["fault"].causality == "output" and variables["fault"].type == "Integer"
    for name in ("Kt", "bt"):
        assert variables[name].variability == "tunable"
    law = variables["law"]
    assert (law.type, law.variability, law.min, law.max) == ("Integer", "fixed", "0", "2")
    assert all(v.description for v in description.modelVariables)


@pytest.mark.parametrize("law", ["ida-pbc", "collocated", "observer"])
def test_fmu_equals_the_embedded_controller_bit_for_bit(unzipped, description, law):
    config = controllers.embedded_config(law)
    got = run_both(unzipped, description, config, gain_change=(2000, 0.8 * config.Kt,
                                                                1.5 * config.bt))
    assert_bit_for_bit(got)
    # The loop did something: the setpoint moved the voltage, and no fault was raised.
    assert max(abs(v) for v in got["voltage_x"][0]) > 1.0
    assert not any(s & ~1 for s in got["status_x"][0] + got["status_y"][0])


def test_fmu_with_compensation_equals_the_embedded_controller(unzipped, description):
    tube = _core.TubeNonlinearityParams(
        hysteresis=_core.PrandtlIshlinskiiParams([0.0, 10.0, 20.0], [0.8, 0.15, 0.05]),
        creep=_core.CreepParams([0.02], [0.5]), gain=1.05)
    config = controllers.embedded_config("collocated")
    config.compensation = tube
    assert_bit_for_bit(run_both(unzipped, description, config))


def test_simulate_fmu_with_an_input_signal(unzipped):
    """fmpy.simulate_fmu with a recorded input table: the reference's voltages, bit for bit."""
    tip, tube, ref = recorded_inputs(steps=1000)
    steps = tip.shape[1]
    names = ["tip_x", "tip_y", "tube_x", "tube_y", "ref_x", "ref_y"]
    signals = np.zeros(steps, dtype=[("time", np.float64)] + [(n, np.float64) for n in names])
    signals["time"] = np.arange(steps) * PERIOD
    for a, axis in enumerate("xy"):
        signals[f"tip_{axis}"], signals[f"tube_{axis}"] = tip[a], tube[a]
        signals[f"ref_{axis}"] = ref[a]
    config = controllers.embedded_config("ida-pbc")
    result = fmpy.simulate_fmu(unzipped, start_time=0.0, stop_time=(steps - 1) * PERIOD,
                               step_size=PERIOD, output_interval=PERIOD, input=signals,
                               start_values={"Kt": config.Kt, "bt": config.bt},
                               output=["voltage_x", "voltage_y", "fault"])
    reference = _core.EmbeddedController(config)
    expected = []
    for k in range(steps - 1):
        reference.set_target(ref[0, k])
        expected.append(reference.step(tip[0, k], k + 1, tube[0, k], k + 1)["voltage"])
    # Row k + 1 holds the output of the step from t_k (row 0: the initial safe voltage).
    assert bits(result["voltage_x"][1:]) == bits(expected)
    assert result["voltage_x"][0] == 0.0 and not result["fault"].any()


def test_a_wrong_communication_step_is_refused(unzipped, description):
    fmu = Controller(unzipped, description)
    fmu.step()
    with pytest.raises(FMICallException) as error:
        fmu.step(step_size=2 * PERIOD)
    assert error.value.status == 3
    assert any("communicationStepSize = 0.0002" in m and "sample period 0.0001" in m
               for m in fmu.errors())
    fmu.step()  # the instance survives and steps at its period again
    fmu.close()


@pytest.mark.parametrize("name, value, words", [
    ("Kt", -1.0, "Kt = -1 is invalid: it must be finite and > 0"),
    ("sample_period", float("nan"), "sample_period = nan is invalid"),
    ("bt", float("inf"), "bt = inf is invalid: it must be finite and >= 0"),
    ("law", 3, "law = 3 is invalid: it must lie in 0..2"),
    ("latency_periods", 16, "latency_periods = 16 is invalid"),
    ("hysteresis_play_count", 0, "hysteresis_play_count = 0 is invalid"),
    ("voltage_x", 1.0, "voltage_x cannot be set: it is an output"),
])
def test_bad_parameter_values_are_refused_and_logged(unzipped, description, name, value, words):
    fmu = Controller(unzipped, description)
    fmu.fmu.reset()
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    with pytest.raises(FMICallException) as error:
        fmu.set(name, value)
    assert error.value.status == 3
    assert any(words in message for message in fmu.errors()), fmu.errors()
    fmu.fmu.exitInitializationMode()  # nothing was changed: the defaults still initialise
    fmu.step()
    fmu.close()


def test_bad_values_while_stepping_are_refused(unzipped, description):
    fmu = Controller(unzipped, description)
    fmu.step()
    with pytest.raises(FMICallException):
        fmu.set("Kt", -1.0)  # tunable, but not to that
    with pytest.raises(FMICallException):
        fmu.set("sample_period", 2e-4)  # fixed after initialisation
    assert any("fixed parameter" in m for m in fmu.errors())
    assert fmu.real("Kt") == 500.0
    fmu.step()
    fmu.close()


def test_an_inconsistent_configuration_is_refused_at_initialisation(unzipped, description):
    """Valid value by value, invalid together: the C API's sentence is logged."""
    with pytest.raises(FMICallException) as error:
        Controller(unzipped, description, {"velocity_cutoff_hz": 6000.0})
    assert error.value.status == 3
    with pytest.raises(FMICallException):
        Controller(unzipped, description, {"law": 2})  # the observer without its model


def test_a_non_finite_force_is_a_fault_output(unzipped, description):
    # Gains and a setpoint beyond any physical range overflow the law: the FMU's fault output
    # carries that bit (0x100), not only the first four.
    fmu = Controller(unzipped, description, {"Kt": 1e300, "bt": 0.1})
    fmu.set("ref_x", 1e300)
    fmu.step()
    fault = fmu.integer("fault")
    assert fault & 0x100, hex(fault)
    assert fault == (fmu.integer("status_x") | fmu.integer("status_y")) & 0x1FE
    fmu.close()


def test_a_nan_sample_latches_the_fault(unzipped, description):
    fmu = Controller(unzipped, description, {"Kt": 1.0, "bt": 0.1})
    fmu.set("ref_x", 2e-6)
    fmu.step()
    assert fmu.integer("fault") == 0
    fmu.set("tip_x", float("nan"))
    fmu.step()
    fault = fmu.integer("fault")
    assert fault & 0x2 and fault & 0x10  # non-finite sample, latched
    assert fmu.real("voltage_x") == 0.0 and fmu.integer("status_y") == 0
    fmu.set("tip_x", 0.0)
    fmu.step()
    assert fmu.integer("fault") & 0x10  # latched until reset
    fmu.close()
