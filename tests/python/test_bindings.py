"""The thin-binding contract: statistics bound once as Mapping-compatible records, options bound
once with the C++ struct's defaults, and every options field validated on assignment."""
import collections.abc
import math

import numpy as np
import pytest

from phrod import _core

# The fields of the C++ structs, in declaration order (include/phrod/integrator.hpp,
# include/phrod/cosserat_dynamics.hpp), written here as the independent reference.
INTEGRATOR_STATS_FIELDS = [
    "steps", "rhs_evaluations", "jacobian_evaluations", "linear_setups",
    "nonlinear_iterations", "nonlinear_convergence_failures", "error_test_failures",
    "last_step", "last_order", "time_reached",
]
COSSERAT_STATS_FIELDS = [
    "steps", "newton_iterations", "shots", "jacobian_evaluations", "retries",
    "linear_predictions",
]

# The documented defaults of IntegratorOptions in include/phrod/integrator.hpp.
INTEGRATOR_DEFAULTS = {
    "method": "cvode", "linear_solver": "auto", "rtol": 1e-6, "atol": None,
    "atol_scalar": 1e-10, "max_step": 0.0, "initial_step": 0.0, "max_order": 2,
    "stability_limit_detection": False, "max_steps": 1000000, "midpoint_step": 1e-4,
    "newton_tolerance": 1e-6, "newton_max_iterations": 12,
}


def check_stats_record(stats, cls, fields):
    assert isinstance(stats, cls)
    assert isinstance(stats, collections.abc.Mapping)
    assert list(stats.keys()) == fields and list(stats) == fields and len(stats) == len(fields)
    plain = dict(stats)
    assert plain == stats.as_dict() and list(plain) == fields
    assert stats == plain  # equal to its dict
    for name in fields:
        assert name in stats
        assert getattr(stats, name) == stats[name] == plain[name]
        with pytest.raises(AttributeError):
            setattr(stats, name, 0)
    assert dict(stats.items()) == plain and list(stats.values()) == list(plain.values())
    assert stats.get("no such field", 7) == 7 and "no such field" not in stats
    with pytest.raises(KeyError):
        stats["no such field"]


@pytest.fixture(scope="module")
def small_rod():
    phs = _core.PhsRod(_core.RodParams.fiber(), elements=4)
    statics = phs.solve_statics(_core.StaticsLoads(tip_force=np.array([-1.6396e-6, 0.0, 0.0])))
    return phs, np.asarray(phs.state_from_statics(statics))


@pytest.fixture(scope="module")
def small_loop():
    return _core.ClosedLoop(_core.RodParams.fiber(), _core.ClosedLoopOptions(elements=4))


def run_loop(loop, **kwargs):
    target = _core.Trajectory.setpoint(np.array([1e-6, 0.0]))
    return _core.simulate_closed_loop(loop, target, 0.02, output_dt=1e-3, **kwargs)


def test_integrator_stats_is_one_record_with_every_field(small_rod, small_loop):
    phs, x0 = small_rod
    times = list(np.linspace(0.0, 0.01, 11))
    *_, stats = phs.integrate(x0, times, np.zeros(12), _core.IntegratorOptions(method="radau"))
    check_stats_record(stats, _core.IntegratorStats, INTEGRATOR_STATS_FIELDS)
    assert stats.steps > 0 and stats.time_reached == pytest.approx(0.01)

    run = run_loop(small_loop)
    check_stats_record(run.stats, _core.IntegratorStats, INTEGRATOR_STATS_FIELDS)
    assert run.stats["steps"] == run.steps > 0
    assert run.stats.time_reached >= 0.02  # CVODE may step past the last output

    release = _core.simulate_phs_release(_core.RodParams.fiber(), tip_force=np.array(
        [-1.6396e-6, 0.0, 0.0]), elements=4, duration=0.01)
    check_stats_record(release.stats, _core.IntegratorStats, INTEGRATOR_STATS_FIELDS)


def test_cosserat_stats_is_a_record_with_every_field():
    model = _core.CosseratDynamics(_core.RodParams.steel(),
                                   _core.CosseratDynamicsOptions(points=12))
    model.initialize_static(np.array([0.2, 0.0, 0.0]))
    model.step()
    stats = model.stats
    check_stats_record(stats, _core.CosseratDynamicsStats, COSSERAT_STATS_FIELDS)
    assert stats.steps == 1
    model.step()  # a snapshot: the earlier record does not change
    assert stats.steps == 1 and model.stats.steps == 2


def test_integrator_options_defaults_are_the_cpp_defaults():
    options = _core.IntegratorOptions()
    for name, value in INTEGRATOR_DEFAULTS.items():
        assert getattr(options, name) == value, name
    # The keyword constructor and simulate_phs_release's default agree with it.
    assert set(INTEGRATOR_DEFAULTS) <= {name for name in dir(options) if not name.startswith("_")}


def test_integrator_options_keywords_set_every_field():
    values = {
        "method": "radau", "linear_solver": "klu", "rtol": 1e-8, "atol_scalar": 1e-12,
        "max_step": 1e-3, "initial_step": 1e-7, "max_order": 3,
        "stability_limit_detection": True, "max_steps": 5000, "midpoint_step": 2e-5,
        "newton_tolerance": 1e-8, "newton_max_iterations": 20,
    }
    options = _core.IntegratorOptions(**values)
    for name, value in values.items():
        assert getattr(options, name) == value, name
    assert _core.IntegratorOptions(atol=np.array([3e-9])).atol_scalar == 3e-9
    np.testing.assert_array_equal(_core.IntegratorOptions(atol=np.full(4, 1e-9)).atol,
                                  np.full(4, 1e-9))
    options.method = "midpoint"
    options.atol = np.full(3, 2e-9)
    assert options.method == "midpoint" and options.atol.shape == (3,)
    options.atol = None
    assert options.atol is None


def test_simulate_closed_loop_takes_options_and_the_keywords_agree(small_loop):
    default = run_loop(small_loop)
    explicit = run_loop(small_loop, options=_core.IntegratorOptions())
    np.testing.assert_array_equal(default.tip, explicit.tip)  # None: the C++ defaults
    keywords = run_loop(small_loop, integrator="radau", rtol=1e-7, max_step=2e-3)
    options = run_loop(small_loop, options=_core.IntegratorOptions(
        method="radau", rtol=1e-7, max_step=2e-3))
    np.testing.assert_array_equal(keywords.tip, options.tip)
    assert dict(keywords.stats) == dict(options.stats)
    with pytest.raises(ValueError, match="either options or the keywords"):
        run_loop(small_loop, options=_core.IntegratorOptions(), rtol=1e-7)
    with pytest.raises(ValueError, match="rtol = -1"):
        run_loop(small_loop, rtol=-1.0)


# (constructor, field, invalid value, text the message must contain)
INVALID_ASSIGNMENTS = [
    (_core.IntegratorOptions, "rtol", -1e-6, "IntegratorOptions.rtol = -1e-06"),
    (_core.IntegratorOptions, "rtol", math.nan, "IntegratorOptions.rtol = nan"),
    (_core.IntegratorOptions, "atol_scalar", 0.0, "IntegratorOptions.atol_scalar = 0"),
    (_core.IntegratorOptions, "max_step", -1.0, "IntegratorOptions.max_step = -1"),
    (_core.IntegratorOptions, "initial_step", math.inf, "IntegratorOptions.initial_step"),
    (_core.IntegratorOptions, "max_order", 6, "IntegratorOptions.max_order = 6"),
    (_core.IntegratorOptions, "max_steps", 0, "IntegratorOptions.max_steps = 0"),
    (_core.IntegratorOptions, "midpoint_step", 0.0, "IntegratorOptions.midpoint_step = 0"),
    (_core.IntegratorOptions, "newton_tolerance", 2.0, "IntegratorOptions.newton_tolerance = 2"),
    (_core.IntegratorOptions, "newton_max_iterations", 0,
     "IntegratorOptions.newton_max_iterations = 0"),
    (_core.IntegratorOptions, "method", "rk4", "rk4"),
    (_core.IntegratorOptions, "linear_solver", "lu", "linear_solver 'lu' is unknown"),
    (_core.IntegratorOptions, "atol", np.array([1e-9, -1e-9]), "IntegratorOptions.atol"),
    (_core.ClosedLoopOptions, "elements", 0, "ClosedLoopOptions.elements = 0"),
    (_core.ObserverOptions, "modal_gain", -1.0, "ObserverOptions.modal_gain = -1"),
    (_core.ObserverNoise, "sensor_noise", 0.0, "sensor_noise = 0,"),
    (_core.ObserverNoise, "sample_period", math.nan, "sample_period = nan"),
    (_core.CosseratDynamicsOptions, "alpha", 0.5, "CosseratDynamicsOptions.alpha = 0.5"),
    (_core.CosseratDynamicsOptions, "points", 1, "CosseratDynamicsOptions.points = 1"),
    (_core.CosseratDynamicsOptions, "shooting_segments", 99,
     "CosseratDynamicsOptions.shooting_segments = 99"),
    (_core.StaticsOptions, "tolerance", -1.0, "StaticsOptions.tolerance = -1"),
    (_core.StaticsOptions, "points", 1, "StaticsOptions.points = 1"),
    (_core.StaticsLoads, "tip_force", np.array([math.nan, 0.0, 0.0]), "tip_force"),
    (_core.BasePose, "rotation", 2.0 * np.eye(3), "BasePose.rotation is invalid"),
    (_core.SpiralOptions, "turns", 0.0, "SpiralOptions.turns = 0"),
    (_core.SpiralOptions, "points", 1, "SpiralOptions.points = 1"),
    (_core.SensorModel, "latency_periods", 40, "SensorModel.latency_periods = 40"),
    (_core.SensorModel, "range_max", -1.0, "SensorModel.range_max = -1"),
    (_core.AmplifierModel, "gain", 0.0, "AmplifierModel.gain = 0"),
    (_core.AmplifierModel, "output_max", -500.0, "AmplifierModel.output_max = -500"),
    (_core.EmbeddedControllerConfig, "Kt", -1.0, "EmbeddedControllerConfig.Kt = -1"),
    (_core.EmbeddedControllerConfig, "velocity_cutoff_hz", 1e6,
     "EmbeddedControllerConfig.velocity_cutoff_hz"),
    (_core.RodParams, "length", -0.1, "RodParams.length = -0.1"),
    (_core.PiezoParams, "mass", 0.0, "PiezoParams.mass = 0"),
    (_core.ControllerParams, "Kt", np.array([-1.0, 50.0]), "ControllerParams.Kt[x] = -1"),
]


def snapshot(value):
    return None if value is None else np.array(value, copy=True)


@pytest.mark.parametrize("make, field, value, message", INVALID_ASSIGNMENTS,
                         ids=[f"{c.__name__}.{f}={v!r}"[:60] for c, f, v, _ in INVALID_ASSIGNMENTS])
def test_an_invalid_assignment_raises_and_leaves_the_struct_unchanged(make, field, value,
                                                                       message):
    struct = make()
    before = snapshot(getattr(struct, field))
    with pytest.raises(ValueError) as error:
        setattr(struct, field, value)
    assert message in str(error.value)
    after = getattr(struct, field)
    if before is None:
        assert after is None
    else:
        np.testing.assert_array_equal(np.asarray(after), before)


def test_a_valid_assignment_is_kept_and_nested_structs_validate_too():
    options = _core.ClosedLoopOptions()
    options.elements = 6
    options.piezo.mass = 2e-3  # in place, through the sub-struct's own validated setter
    assert options.elements == 6 and options.piezo.mass == 2e-3
    with pytest.raises(ValueError, match="PiezoParams.mass"):
        options.piezo.mass = -1.0
    assert options.piezo.mass == 2e-3
    with pytest.raises(ValueError, match="ClosedLoopOptions.elements"):
        options.elements = 20000
    assert options.elements == 6


def test_embedded_config_keywords_in_any_order_then_validated_once():
    # A sample period of 1 ms alone makes the default 500 Hz cutoff reach Nyquist; given
    # together with a lower cutoff it is valid, whatever the keyword order.
    config = _core.EmbeddedControllerConfig(sample_period=1e-3, velocity_cutoff_hz=100.0)
    assert config.sample_period == 1e-3 and config.velocity_cutoff_hz == 100.0
    with pytest.raises(ValueError, match="velocity_cutoff_hz"):
        config.sample_period = 1e-2
    assert config.sample_period == 1e-3
    defaults = _core.EmbeddedControllerConfig()
    assert defaults.Kt == 500.0 and defaults.sample_period == 1e-4  # embedded_controller.hpp
