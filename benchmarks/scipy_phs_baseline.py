"""NumPy/SciPy baseline of the discretised port-Hamiltonian rod (the same equations as
``cpp/rod/phs_rod.cpp``, written independently, vectorised over the grid), integrated with
``scipy.integrate.solve_ivp`` given the Jacobian's sparsity. It cross-checks the C++ right-hand
side (tests/python/test_phs_rod.py) and measures the speed ratio phrod / SciPy.

Usage:  python benchmarks/scipy_phs_baseline.py [--elements 20] [--duration 0.1] [--method Radau]
                                                [--repeats 3]

Each solver runs `repeats` times and the best wall time counts (as timeit does: the other runs
measure the machine's load, not the solver).

SciPy's BDF (variable order up to 5) is not stable next to the imaginary axis where the rod's
lightly damped waves live (MODEL_NOTES "Stiffness"), so the default method is Radau.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse
from scipy.integrate import solve_ivp


def _hat_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.cross(a, b)


def _rotation(theta: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(theta)
    K = np.array([[0.0, -theta[2], theta[1]], [theta[2], 0.0, -theta[0]],
                  [-theta[1], theta[0], 0.0]])
    if angle < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return (np.eye(3) + np.sin(angle) / angle * K
            + (1.0 - np.cos(angle)) / angle**2 * K @ K)


class NumpyPhsRod:
    """f(x, u) of the staggered-grid rod; x has 12 n entries laid out per grid index as
    [x1, x2, x3, x4], u = [q0, w0, N_tip, M_tip]."""

    def __init__(self, *, length, Kse, Kbt, rho_a, rho_j, Bse, Bbt, v_star, u_star, elements,
                 gravity=(0.0, 0.0, 0.0), base_rotation=None):
        self.n = int(elements)
        self.h = length / (self.n + 0.5)
        self.Kse, self.Kbt = np.asarray(Kse), np.asarray(Kbt)
        self.Kse_inv, self.Kbt_inv = np.linalg.inv(self.Kse), np.linalg.inv(self.Kbt)
        self.rho_a = float(rho_a)
        self.rho_j_inv = np.linalg.inv(np.asarray(rho_j))
        self.Bse, self.Bbt = np.asarray(Bse), np.asarray(Bbt)
        self.v_star, self.u_star = np.asarray(v_star), np.asarray(u_star)
        self.gravity = np.asarray(gravity, dtype=float)
        self.base_rotation = np.eye(3) if base_rotation is None else np.asarray(base_rotation)

    @classmethod
    def from_rod(cls, rod, elements, gravity=(0.0, 0.0, 0.0)):
        return cls(length=rod.length, Kse=np.asarray(rod.Kse), Kbt=np.asarray(rod.Kbt),
                   rho_a=rod.mass_per_length, rho_j=np.asarray(rod.rotational_inertia_per_length),
                   Bse=np.asarray(rod.Bse), Bbt=np.asarray(rod.Bbt), v_star=np.asarray(rod.v_star),
                   u_star=np.asarray(rod.u_star), elements=elements, gravity=gravity)

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        n, h = self.n, self.h
        X = x.reshape(n, 12)
        x1, x2, x3, x4 = X[:, 0:3], X[:, 3:6], X[:, 6:9], X[:, 9:12]
        N = x1 @ self.Kse.T
        q = x2 / self.rho_a
        M = x3 @ self.Kbt.T
        w = x4 @ self.rho_j_inv.T
        q0, w0, Nt, Mt = u[0:3], u[3:6], u[6:9], u[9:12]
        q_ext = np.vstack([q0, q])            # nodes 0..n
        w_ext = np.vstack([w0, w])
        N_ext = np.vstack([N, Nt])            # half nodes 1..n+1
        M_ext = np.vstack([M, Mt])
        v_ext = np.vstack([self.v_star + x1, self.v_star + self.Kse_inv @ Nt])
        u_ext = np.vstack([self.u_star + x3, self.u_star + self.Kbt_inv @ Mt])
        uk, vk = u_ext[:n], v_ext[:n]
        q_sum = q_ext[1:] + q_ext[:-1]
        w_sum = w_ext[1:] + w_ext[:-1]
        f1 = (q_ext[1:] - q_ext[:-1]) / h + 0.5 * np.cross(uk, q_sum) + 0.5 * np.cross(vk, w_sum)
        f3 = (w_ext[1:] - w_ext[:-1]) / h + 0.5 * np.cross(uk, w_sum)
        uN = np.cross(u_ext, N_ext)
        uM = np.cross(u_ext, M_ext)
        vN = np.cross(v_ext, N_ext)
        f2 = ((N_ext[1:] - N_ext[:-1]) / h + 0.5 * (uN[:-1] + uN[1:])
              - self.rho_a * np.cross(w, q) - q @ self.Bse.T)
        f4 = ((M_ext[1:] - M_ext[:-1]) / h + 0.5 * (uM[:-1] + uM[1:]) + 0.5 * (vN[:-1] + vN[1:])
              + np.cross(x4, w) - w @ self.Bbt.T)
        if np.any(self.gravity != 0.0):
            R = self.base_rotation
            for j in range(n):
                R = R @ _rotation(h * uk[j])
                f2[j] += self.rho_a * R.T @ self.gravity
        return np.hstack([f1, f2, f3, f4]).reshape(-1)

    def hamiltonian(self, x: np.ndarray) -> float:
        X = x.reshape(self.n, 12)
        x1, x2, x3, x4 = X[:, 0:3], X[:, 3:6], X[:, 6:9], X[:, 9:12]
        density = (np.einsum("ki,ij,kj->", x1, self.Kse, x1) + np.sum(x2**2) / self.rho_a
                   + np.einsum("ki,ij,kj->", x3, self.Kbt, x3)
                   + np.einsum("ki,ij,kj->", x4, self.rho_j_inv, x4))
        return 0.5 * self.h * density

    def jacobian_sparsity(self) -> scipy.sparse.csr_matrix:
        """Block-tridiagonal superset of the pattern: index k couples with k - 1, k, k + 1."""
        n = self.n
        blocks = scipy.sparse.diags([np.ones(n - 1), np.ones(n), np.ones(n - 1)], [-1, 0, 1])
        return scipy.sparse.kron(blocks, np.ones((12, 12)), format="csr")


def run(elements: int, duration: float, method: str, rtol: float, repeats: int = 3) -> None:
    """Integrates the fibre release with SciPy and with phrod (Radau IIA and CVODE) at the same
    rtol and the same energy-scaled atol, and prints the wall times, the speed ratios, and each
    run's tip error against a tight phrod Radau IIA reference (rtol 1e-10)."""
    from phrod import _core
    from phrod.model.phs_rod import simulate_release

    rod = _core.RodParams.fiber()
    tip_force = np.array([-1.6396e-6, 0.0, 0.0])
    runs, phrod_wall = {}, {}
    for name in ("radau", "cvode"):
        for _ in range(repeats):
            runs[name] = simulate_release(rod, tip_force, duration, elements=elements, rtol=rtol,
                                          integrator=name)
            phrod_wall[name] = min(phrod_wall.get(name, np.inf), runs[name].wall_time_s)
    reference = simulate_release(rod, tip_force, duration, elements=elements, rtol=1e-10,
                                 integrator="radau").tip_position[:, 0]

    phs = _core.PhsRod(rod, elements=elements)
    statics = phs.solve_statics(_core.StaticsLoads(tip_force=tip_force))
    x0 = np.asarray(phs.state_from_statics(statics))
    model = NumpyPhsRod.from_rod(rod, elements)
    atol = np.asarray(_core.energy_scaled_atol(phs, rtol, phs.hamiltonian(x0)))
    u = np.zeros(12)
    times = np.linspace(0.0, duration, round(duration / 1e-3) + 1)
    scipy_wall = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        solution = solve_ivp(lambda t, x: model.rhs(x, u), (0.0, duration), x0, method=method,
                             t_eval=times, rtol=rtol, atol=atol,
                             jac_sparsity=model.jacobian_sparsity())
        scipy_wall = min(scipy_wall, time.perf_counter() - start)
    tip_scipy = np.array([np.asarray(phs.centreline(solution.y[:, k], u)[1])[-1, 0]
                          for k in range(solution.t.size)])

    def error(tip: np.ndarray) -> float:
        return float(np.sqrt(np.mean((tip - reference) ** 2)) / abs(reference[0]))

    print(f"fibre release, n = {elements}, {duration} s, rtol {rtol}, energy-scaled atol; "
          f"best of {repeats} runs each")
    print(f"SciPy {method}: {scipy_wall:.3f} s, nfev {solution.nfev}, njev {solution.njev}, "
          f"status {solution.status}, tip error (RMS/amplitude) {error(tip_scipy):.1e}")
    for name, result in runs.items():
        print(f"phrod {name}: {phrod_wall[name]:.4f} s, {result.steps} steps, tip error "
              f"{error(result.tip_position[:, 0]):.1e}; speed ratio phrod/SciPy = "
              f"{scipy_wall / phrod_wall[name]:.0f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elements", type=int, default=20)
    parser.add_argument("--duration", type=float, default=0.1)
    parser.add_argument("--method", default="Radau")
    parser.add_argument("--rtol", type=float, default=1e-6)
    parser.add_argument("--repeats", type=int, default=3, help="runs per solver, best counts")
    arguments = parser.parse_args()
    if arguments.repeats < 1:
        parser.error(f"--repeats = {arguments.repeats} is invalid: it must be >= 1")
    run(arguments.elements, arguments.duration, arguments.method, arguments.rtol,
        arguments.repeats)
