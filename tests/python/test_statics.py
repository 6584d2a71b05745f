"""Statics against independent references: a planar Reissner rod solved with SciPy's
solve_bvp (large deflection), the Timoshenko cantilever, gravity sag, mirror symmetry and the
convergence order of the shooting integration."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_bvp

import phrod
from phrod.cli import main


def planar_reissner_tip(rod, force_x, force_z=0.0):
    """Tip (x, z) of a planar shearable, extensible cantilever along +z with a tip force in the
    x-z plane, by collocation (scipy.integrate.solve_bvp) with load continuation.

    Unknowns along s: x, z, theta (angle of the axis from +z towards +x) and theta'. With the
    force constant along the rod, n = F; strains: shear gamma = n.d1/(kappa G A), stretch
    eps = n.d3/(E A); balance (EI theta')' = x' F_z - z' F_x.
    """
    EI = rod.Kbt[0, 0]
    kGA = rod.Kse[0, 0]
    EA = rod.Kse[2, 2]
    L = rod.length

    def rates(s, y, fx, fz):
        _, _, theta, kappa = y
        sin, cos = np.sin(theta), np.cos(theta)
        n_d1 = fx * cos - fz * sin
        n_d3 = fx * sin + fz * cos
        shear = n_d1 / kGA
        stretch = 1.0 + n_d3 / EA
        dx = stretch * sin + shear * cos
        dz = stretch * cos - shear * sin
        return np.vstack([dx, dz, kappa, (dx * fz - dz * fx) / EI])

    def boundary(y0, yL):
        return np.array([y0[0], y0[1], y0[2], yL[3]])

    s = np.linspace(0.0, L, 401)
    guess = np.vstack([np.zeros_like(s), s, np.zeros_like(s), np.zeros_like(s)])
    for fraction in np.linspace(0.1, 1.0, 10):
        fx, fz = fraction * force_x, fraction * force_z
        result = solve_bvp(lambda s_, y, fx=fx, fz=fz: rates(s_, y, fx, fz), boundary, s, guess,
                           tol=1e-10, max_nodes=200000)
        assert result.success, result.message
        s, guess = result.x, result.y
    return guess[0, -1], guess[1, -1]


@pytest.mark.parametrize("force", [1.0, 3.0, 5.0])
def test_large_deflection_matches_planar_reissner_rod(force):
    rod = phrod.RodParams.steel()
    expected_x, expected_z = planar_reissner_tip(rod, force)
    solution = phrod.solve_statics(rod, tip_force=[force, 0.0, 0.0], points=100)
    tip = np.asarray(solution.tip_position)
    assert expected_x > 0.05 * force / 5  # genuinely large: tens of cm at 5 N
    # Issue's requirement: within 0.1 % of the tip position; measured ~1e-7.
    assert math.hypot(tip[0] - expected_x, tip[2] - expected_z) < 1e-3 * math.hypot(
        expected_x, expected_z)
    assert abs(tip[0] - expected_x) < 1e-6 * rod.length
    assert abs(tip[2] - expected_z) < 1e-6 * rod.length
    assert abs(tip[1]) < 1e-14


def test_small_load_matches_timoshenko_formula():
    rod = phrod.RodParams.fiber()
    EI, kGA, L = rod.Kbt[0, 0], rod.Kse[0, 0], rod.length
    force = -1.6396e-6  # the thesis's fibre release force, N (Fig. 22)
    solution = phrod.solve_statics(rod, tip_force=[force, 0, 0])
    expected = force * L**3 / (3 * EI) + force * L / kGA
    assert solution.tip_position[0] == pytest.approx(expected, rel=1e-4)


def test_gravity_sag_matches_uniform_load_formula():
    rod = phrod.RodParams.steel()
    g = 0.0981  # lateral and small, so the sag stays linear
    weight = rod.mass_per_length * g
    solution = phrod.solve_statics(rod, gravity=[g, 0.0, 0.0])
    L, EI, kGA = rod.length, rod.Kbt[0, 0], rod.Kse[0, 0]
    expected = weight * L**4 / (8 * EI) + weight * L**2 / (2 * kGA)
    assert solution.tip_position[0] == pytest.approx(expected, rel=1e-5)
    np.testing.assert_allclose(solution.base_force, [weight * L, 0, 0], rtol=1e-12)


def test_loads_in_x_and_y_give_the_mirrored_shape():
    rod = phrod.RodParams.steel()
    along_x = phrod.solve_statics(rod, tip_force=[3.0, 0, 0], points=80)
    along_y = phrod.solve_statics(rod, tip_force=[0, 3.0, 0], points=80)
    px, py = np.asarray(along_x.position), np.asarray(along_y.position)
    np.testing.assert_allclose(px[:, 0], py[:, 1], atol=1e-14)
    np.testing.assert_allclose(px[:, 2], py[:, 2], atol=1e-14)
    np.testing.assert_allclose(px[:, 1], 0.0, atol=1e-14)
    np.testing.assert_allclose(py[:, 0], 0.0, atol=1e-14)


def test_tip_position_converges_at_fourth_order():
    rod = phrod.RodParams.steel()
    loads = dict(tip_force=[4.0, 1.0, 0.0], tip_moment=[0.0, 0.0, 0.05])
    reference = np.asarray(phrod.solve_statics(rod, points=641, **loads).tip_position)
    errors = [np.linalg.norm(np.asarray(phrod.solve_statics(rod, points=n, **loads).tip_position)
                             - reference) for n in (11, 21, 41, 81)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.7), orders
    assert np.all(orders < 4.3), orders


def test_solution_arrays_have_documented_shapes():
    solution = phrod.solve_statics(phrod.RodParams.steel(), tip_force=[1, 0, 0], points=25)
    assert np.asarray(solution.arclength).shape == (25,)
    for name in ("position", "internal_force", "internal_moment", "strain", "curvature"):
        assert np.asarray(getattr(solution, name)).shape == (25, 3), name
    rotations = np.asarray(solution.rotation)
    assert rotations.shape == (25, 3, 3)
    products = np.einsum("kji,kjl->kil", rotations, rotations)
    np.testing.assert_allclose(products, np.broadcast_to(np.eye(3), products.shape), atol=1e-14)


def test_newton_failure_is_a_runtime_error_with_diagnostics():
    solver = phrod.StaticsSolver(
        phrod.RodParams.steel(), phrod.StaticsOptions(max_iterations=1, max_load_steps=1))
    with pytest.raises(RuntimeError, match="did not converge.*residual"):
        solver.solve(phrod.StaticsLoads(tip_force=[5.0, 0.0, 0.0]))


def test_bad_points_are_a_value_error():
    with pytest.raises(ValueError, match="StaticsOptions.points = 1"):
        phrod.solve_statics(phrod.RodParams.steel(), points=1)
    with pytest.raises(ValueError, match="tip_force"):
        phrod.StaticsLoads(tip_force=[float("nan"), 0.0, 0.0])


def test_cli_json_and_plot(tmp_path, capsys):
    figure = tmp_path / "rod.png"
    assert main(["statics", "--rod", "steel", "--tip-force", "5", "0", "0", "--json",
                 "--plot", str(figure)]) == 0
    summary = json.loads(capsys.readouterr().out)
    for key in ("tip_position", "base_force", "base_moment", "iterations", "residual"):
        assert key in summary
    expected_x, _ = planar_reissner_tip(phrod.RodParams.steel(), 5.0)
    assert summary["tip_position"][0] == pytest.approx(expected_x, rel=1e-5)
    assert summary["base_force"] == pytest.approx([5.0, 0.0, 0.0])
    assert figure.stat().st_size > 10_000
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_cli_reports_bad_input_without_a_traceback(capsys):
    assert main(["statics", "--points", "1"]) == 2
    assert "StaticsOptions.points = 1" in capsys.readouterr().err


def test_console_script_is_installed():
    script = Path(sys.executable).with_name("phrod")
    completed = subprocess.run([str(script), "statics", "--rod", "fiber", "--tip-force",
                                "-1.6396e-6", "0", "0", "--json"],
                               capture_output=True, text=True, timeout=120, check=True)
    summary = json.loads(completed.stdout.strip().splitlines()[-1])
    assert summary["tip_position"][0] < 0
