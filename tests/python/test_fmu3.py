"""The controller FMU's FMI 3.0 Co-Simulation variant (issue 19), driven by FMPy's FMU3Slave:
its model description validates and holds the FMI 2.0 FMU's variables (the contract's names,
units, causalities, variabilities and starts; Int32 references offset by 1000, FMI 3.0 having one
reference space); it equals ``phrod._core.EmbeddedController`` (the C API's controller) step for
step, bit for bit, under each law with a gain change while stepping; and it refuses a wrong
communication step, a bad parameter value and a wrong reference with fmi3Error and a logged
message.

The FMU is built by CMake beside ``phrod_controller.fmu`` as ``phrod_controller_fmi3.fmu`` (when
the FMI 3.0 headers are with the FMI 2.0 ones: FMPy's); skipped when it or FMPy is absent.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="FMPy is not installed (pip install fmpy)")
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from phrod import _core, controllers  # noqa: E402
from phrod.fmu import controller_start_values as start_values  # noqa: E402
from phrod.fmu import find_fmu  # noqa: E402

PERIOD = 1e-4  # the FMU's default sample period, s
FMU2_PATH = find_fmu("controller")
FMU3_PATH = None if FMU2_PATH is None else FMU2_PATH.with_name("phrod_controller_fmi3.fmu")
pytestmark = pytest.mark.skipif(
    FMU3_PATH is None or not FMU3_PATH.is_file(),
    reason="phrod_controller_fmi3.fmu not built: configure with -DPHROD_BUILD_FMU=ON and the "
           "FMI 3.0 headers beside the FMI 2.0 ones (FMPy's c-code)")


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory):
    return fmpy.extract(str(FMU3_PATH), str(tmp_path_factory.mktemp("fmu3") / "controller"))


@pytest.fixture(scope="module")
def description(unzipped):
    return fmpy.read_model_description(unzipped)


class Controller:
    """One FMI 3.0 instance through FMPy's FMU3Slave, its log messages collected."""

    def __init__(self, unzipped, description, start=None):
        self.references = {v.name: v.valueReference for v in description.modelVariables}
        self.types = {v.name: v.type for v in description.modelVariables}
        self.messages = []

        def log(_environment, status, _category, message):
            self.messages.append((status, message.decode("utf-8")))

        self.fmu = FMU3Slave(guid=description.instantiationToken, unzipDirectory=unzipped,
                             modelIdentifier=description.coSimulation.modelIdentifier,
                             instanceName="controller")
        self.fmu.instantiate(logMessage=log)
        self.fmu.enterInitializationMode(startTime=0.0)
        try:
            for name, value in (start or {}).items():
                self.set(name, value)
            self.fmu.exitInitializationMode()
        except FMICallException:
            self.fmu.freeInstance()
            raise
        self.time = 0.0

    def set(self, name, value):
        if self.types[name] == "Int32":
            self.fmu.setInt32([self.references[name]], [int(value)])
        else:
            self.fmu.setFloat64([self.references[name]], [float(value)])

    def real(self, name):
        return self.fmu.getFloat64([self.references[name]])[0]

    def integer(self, name):
        return self.fmu.getInt32([self.references[name]])[0]

    def step(self, step_size=None):
        _, _, _, last = self.fmu.doStep(self.time, PERIOD if step_size is None else step_size)
        self.time += PERIOD
        return last

    def errors(self):
        return [message for status, message in self.messages if status == 3]

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def test_the_description_validates_and_holds_the_fmi2_fmus_variables():
    assert validate_fmu(str(FMU3_PATH)) == []
    fmi3 = fmpy.read_model_description(str(FMU3_PATH), validate=True)
    fmi2 = fmpy.read_model_description(str(FMU2_PATH))
    assert fmi3.fmiVersion == "3.0" and fmi3.coSimulation.modelIdentifier == "phrod_controller"
    assert fmi3.coSimulation.canHandleVariableCommunicationStepSize is False
    two = {v.name: v for v in fmi2.modelVariables}
    three = {v.name: v for v in fmi3.modelVariables}
    assert three.pop("time").causality == "independent"
    assert sorted(three) == sorted(two)
    types = {"Real": "Float64", "Integer": "Int32"}
    for name, v in two.items():
        w = three[name]
        assert (w.type, w.causality, w.variability, w.unit) == (
            types[v.type], v.causality, v.variability, v.unit), name
        assert (w.start is None) == (v.start is None), name
        if v.start is not None:
            assert float(w.start) == float(v.start), name
        offset = 1000 if v.type == "Integer" else 0
        assert w.valueReference == v.valueReference + offset, name
    for name in ("tip_x", "tip_y", "tube_x", "tube_y", "ref_x", "ref_y"):
        assert three[name].causality == "input" and three[name].unit == "m"
    assert three["fault"].type == "Int32" and three["fault"].causality == "output"
    outputs = {three[u.variable.name].valueReference for u in fmi3.outputs}
    assert outputs == {w.valueReference for w in three.values() if w.causality == "output"}


def recorded_inputs(steps=1500, seed=23):
    """Per axis: noisy tip and tube positions around a response to a setpoint that jumps to
    4 um (x) and -2 um (y) a third of the way in (m)."""
    rng = np.random.default_rng(seed)
    k = np.arange(steps)
    ref = np.stack([np.where(k < steps // 3, 0.0, 4e-6), np.where(k < steps // 3, 0.0, -2e-6)])
    response = ref * (1.0 - np.exp(-np.maximum(k - steps // 3, 0) / 200.0))
    tip = response + 3e-7 * rng.standard_normal((2, steps))
    tube = 0.7 * response + 2e-7 * rng.standard_normal((2, steps))
    return tip, tube, ref


def bits(values):
    return [struct.pack("<d", v) for v in values]


@pytest.mark.parametrize("law", ["ida-pbc", "collocated", "observer"])
def test_it_equals_the_embedded_controller_bit_for_bit(unzipped, description, law):
    config = controllers.embedded_config(law)
    tip, tube, ref = recorded_inputs()
    fmu = Controller(unzipped, description, start_values(config))
    references = [_core.EmbeddedController(config) for _ in range(2)]
    got = {f"{name}_{axis}": ([], []) for name in ("voltage", "command", "force",
                                                   "tube_velocity") for axis in "xy"}
    statuses = ([], [])
    for k in range(tip.shape[1]):
        if k == 1000:  # tuned while stepping (bumpless, as the C API)
            fmu.set("Kt", 0.8 * config.Kt)
            fmu.set("bt", 1.5 * config.bt)
            for controller in references:
                assert controller.set_gains(0.8 * config.Kt, 1.5 * config.bt)
        for a, axis in enumerate("xy"):
            fmu.set(f"tip_{axis}", tip[a, k])
            fmu.set(f"tube_{axis}", tube[a, k])
            fmu.set(f"ref_{axis}", ref[a, k])
        assert fmu.step() == pytest.approx((k + 1) * PERIOD, rel=1e-12)
        for a, axis in enumerate("xy"):
            references[a].set_target(ref[a, k])
            out = references[a].step(tip[a, k], k + 1, tube[a, k], k + 1)
            for name, key in (("voltage", "voltage"), ("command", "command"),
                              ("force", "force"), ("tube_velocity", "actuator_velocity")):
                got[f"{name}_{axis}"][0].append(fmu.real(f"{name}_{axis}"))
                got[f"{name}_{axis}"][1].append(out[key])
            statuses[0].append(fmu.integer(f"status_{axis}"))
            statuses[1].append(int(out["status"]))
    assert fmu.integer("fault") == 0
    fmu.close()
    for name, (values, reference) in got.items():
        mismatches = sum(a != b for a, b in zip(bits(values), bits(reference)))
        assert mismatches == 0, f"{name}: {mismatches} of {len(reference)} steps differ"
    assert statuses[0] == statuses[1]
    assert max(abs(v) for v in got["voltage_x"][0]) > 1.0  # the setpoint moved the voltage


def test_refusals_are_fmi3_errors_with_a_logged_message(unzipped, description):
    fmu = Controller(unzipped, description)
    with pytest.raises(FMICallException):
        fmu.step(2 * PERIOD)
    assert "fmi3DoStep: communicationStepSize = 0.00020000000000000001 s at t = 0 s is " \
           "refused: this FMU steps only at its sample period 0.0001 s" in fmu.errors()[-1]
    fmu.step()  # the next step at the period proceeds
    with pytest.raises(FMICallException):
        fmu.set("Kt", -1.0)
    assert fmu.errors()[-1].startswith("fmi3SetFloat64: Kt = -1 is invalid: it must")
    with pytest.raises(FMICallException):
        fmu.set("law", 2)  # fixed after initialisation
    assert "fmi3SetInt32: law cannot be set: it is a fixed parameter" in fmu.errors()[-1]
    with pytest.raises(FMICallException):
        fmu.fmu.getInt32([fmu.references["Kt"]])  # a Float64's reference
    assert "fmi3GetInt32: value reference 14 is not an Int32 variable" in fmu.errors()[-1]
    with pytest.raises(FMICallException):
        fmu.fmu.getFloat32([fmu.references["Kt"]])
    assert "fmi3GetFloat32: not supported by this FMU" in fmu.errors()[-1]
    fmu.close()
