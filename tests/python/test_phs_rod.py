"""The port-Hamiltonian rod from Python: release frequency against the Euler-Bernoulli/Timoshenko
cantilever, the energy balance of a damped fibre release, the linearisation, and bad input."""

import numpy as np
import pytest

from phrod import _core
from phrod.model.phs_rod import bending_frequencies, oscillation_frequency, simulate_release


def euler_bernoulli_first_frequency(rod):
    """(1.8751^2 / (2 pi L^2)) sqrt(EI / (rho A)), Hz."""
    EI = rod.Kbt[0, 0]
    return 1.8751**2 / (2.0 * np.pi * rod.length**2) * np.sqrt(EI / rod.mass_per_length)


def test_steel_release_oscillates_at_the_cantilever_frequency():
    rod = _core.RodParams.steel()
    reference = euler_bernoulli_first_frequency(rod)
    assert reference == pytest.approx(10.67, abs=0.01)
    # Shear and rotary inertia lower it by ~(r/L)^2 ~ 1e-5: below the 1 % checked here.
    result = simulate_release(
        rod, (0.5, 0.0, 0.0), 1.5, elements=20, integrator="midpoint", damping="none",
        output_dt=5e-4, frame_count=4,
    )
    assert result.model == "phs"
    assert result.tip_position.shape == (3001, 3)
    assert result.frames.shape == (4, 22, 3)
    frequency = oscillation_frequency(result.time, result.tip_position[:, 0])
    assert abs(frequency - reference) / reference < 0.01
    # Held at the statics deflection (8 % of L), released towards the straight rod.
    assert result.tip_position[0, 0] == pytest.approx(0.0317, rel=0.05)
    # Undamped and integrated by the discrete gradient: energy kept to the Newton tolerance.
    assert result.energy_balance_residual < 1e-9
    assert result.stats["steps"] == result.steps >= 15000


@pytest.mark.parametrize("integrator", ["radau", "cvode"])
def test_damped_fibre_release_closes_its_energy_balance(integrator):
    rod = _core.RodParams.fiber()
    result = simulate_release(rod, (-1.6396e-6, 0.0, 0.0), 1.5, elements=10, rtol=1e-6,
                              integrator=integrator)
    energy = result.energy
    assert energy[-1] < 0.2 * energy[0]  # Table 6 damping takes most of the energy
    # Radau IIA and BDF (order <= 2) close H(t) - H(0) + dissipated - supplied to ~rtol per
    # period.
    assert result.energy_balance_residual < 1e-3
    assert result.stats["integrator"] == integrator
    assert result.realtime_factor > 0.0
    frequency = oscillation_frequency(result.time, result.tip_position[:, 0])
    assert frequency == pytest.approx(euler_bernoulli_first_frequency(rod), rel=0.01)


def test_linearised_frequencies_converge():
    rod = _core.RodParams.steel()
    errors = []
    for elements in (10, 20):
        first = bending_frequencies(rod, elements=elements, count=1)[0]
        errors.append(abs(first - euler_bernoulli_first_frequency(rod)))
    assert errors[1] < errors[0] / 3.5  # second order in h


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"duration": -1.0}, "duration"),
        ({"elements": 0}, "elements"),
        ({"integrator": "euler"}, "integrator"),
        ({"damping": "viscous"}, "damping"),
        ({"rtol": 0.0}, "rtol"),
        ({"output_dt": 5.0}, "output_dt"),
        ({"tip_force": (1.0, 2.0)}, "tip_force"),
        ({"atol": -1.0}, "atol"),
        ({"frame_count": -2}, "frame_count"),
    ],
)
def test_bad_input_raises_value_error(kwargs, fragment):
    arguments = {"tip_force": (0.5, 0.0, 0.0), "duration": 0.01}
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=fragment):
        simulate_release(_core.RodParams.steel(), arguments.pop("tip_force"),
                         arguments.pop("duration"), **arguments)


def test_rod_structure_from_python():
    phs = _core.PhsRod(_core.RodParams.fiber(), elements=5)
    rng = np.random.default_rng(4)
    x = 1e-3 * rng.standard_normal(phs.state_size)
    J = phs.structure_matrix(x)
    assert abs(J + J.T).max() == 0.0
    with pytest.raises(ValueError, match="12"):
        phs.rhs(x, np.zeros(5))


def _load_baseline():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "scipy_phs_baseline.py"
    spec = importlib.util.spec_from_file_location("scipy_phs_baseline", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("gravity", [(0.0, 0.0, 0.0), (-9.81, 0.0, 2.0)])
def test_numpy_baseline_has_the_same_right_hand_side(gravity):
    baseline = _load_baseline()
    rod = _core.RodParams.fiber()
    rod.Bse = np.array([[1e-6, 2e-7, 0.0], [2e-7, 9e-7, 1e-7], [0.0, 1e-7, 6e-7]])
    for elements in (1, 7):
        phs = _core.PhsRod(rod, elements=elements, gravity=np.asarray(gravity))
        model = baseline.NumpyPhsRod.from_rod(rod, elements, gravity=gravity)
        rng = np.random.default_rng(elements)
        scale = np.tile(np.r_[np.full(3, 1e-3), np.full(3, 1e-5), np.full(3, 1.0),
                              np.full(3, 1e-13)], elements)
        for _ in range(5):
            x = scale * rng.standard_normal(phs.state_size)
            u = np.r_[0.1 * rng.standard_normal(6), 1e-6 * rng.standard_normal(6)]
            expected = np.asarray(phs.rhs(x, u))
            got = model.rhs(x, u)
            # Relative per block kind: the four rows differ by orders of magnitude.
            for block in range(4):
                rows = np.add.outer(12 * np.arange(elements), 3 * block + np.arange(3)).ravel()
                reference = np.abs(expected[rows]).max()
                assert np.abs(got[rows] - expected[rows]).max() <= 1e-12 * reference
            assert model.hamiltonian(x) == pytest.approx(phs.hamiltonian(x), rel=1e-13)


@pytest.mark.parametrize("integrator", ["radau", "cvode", "midpoint"])
def test_integrate_binding_returns_states_and_closes_the_energy_balance(integrator):
    # PhsRod.integrate releases the GIL while it integrates and builds its result with it held
    # (it once built Python objects without the GIL and crashed).
    rod = _core.RodParams.fiber()
    phs = _core.PhsRod(rod, elements=8)
    statics = phs.solve_statics(_core.StaticsLoads(tip_force=np.array([-1.6396e-6, 0.0, 0.0])))
    x0 = np.asarray(phs.state_from_statics(statics))
    times = list(np.linspace(0.0, 0.05, 51))
    options = _core.IntegratorOptions(method=integrator, rtol=1e-8)
    time, states, quadratures, stats = phs.integrate(x0, times, np.zeros(12), options)
    assert states.shape == (51, 96) and quadratures.shape == (51, 2)
    np.testing.assert_allclose(time, times)
    np.testing.assert_array_equal(states[0], x0)
    energy = np.array([phs.hamiltonian(x) for x in states])
    balance = energy - energy[0] + quadratures[:, 0] - quadratures[:, 1]
    assert np.abs(balance).max() < 1e-4 * energy[0]
    assert energy[-1] < energy[0] and stats["steps"] > 0


def test_radau_linear_solvers_agree_and_a_bad_name_is_refused():
    # The banded LU (Radau's automatic choice on the rod) and KLU solve the same Newton
    # systems: the trajectories agree to far below the tolerance.
    rod = _core.RodParams.fiber()
    phs = _core.PhsRod(rod, elements=8)
    statics = phs.solve_statics(_core.StaticsLoads(tip_force=np.array([-1.6396e-6, 0.0, 0.0])))
    x0 = np.asarray(phs.state_from_statics(statics))
    times = list(np.linspace(0.0, 0.05, 26))
    runs = {}
    for solver in ("auto", "band", "klu"):
        options = _core.IntegratorOptions(method="radau", rtol=1e-8, linear_solver=solver)
        runs[solver] = phs.integrate(x0, times, np.zeros(12), options)[1]
    scale = np.abs(runs["klu"]).max()
    assert np.abs(runs["band"] - runs["klu"]).max() < 1e-9 * scale
    np.testing.assert_array_equal(runs["auto"], runs["band"])
    with pytest.raises(ValueError, match="linear_solver 'lu' is unknown"):
        _core.IntegratorOptions(method="radau", linear_solver="lu")
