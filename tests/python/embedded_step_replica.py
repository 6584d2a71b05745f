"""An independent NumPy replica of the embedded step (EmbeddedController::step of
include/phrod/control/embedded_controller.hpp, away from the clamp, the faults and the bumpless
offset), written from the thesis's eq. (61), its collocated variant and the observer law as
docs/model.md states them: the reference the tests hold the C++ step and its linearisation to.
"""

from __future__ import annotations

import numpy as np

from phrod import _core


def replica_step_matrices(config, latency: int):
    """The embedded step of one axis as a discrete linear system (no clamp, no fault, no bump):
    c[k+1] = Ac c[k] + Bc m[k], u[k] = Cc c[k] + Dc m[k], m = (p_pzt, p_tip) as sampled, target 0.
    Built by probing the NumPy replica below."""
    state_size = replica_state_size(config, latency)
    Ac = np.zeros((state_size, state_size))
    Bc = np.zeros((state_size, 2))
    Cc = np.zeros((1, state_size))
    Dc = np.zeros((1, 2))
    for j in range(state_size):
        c = np.zeros(state_size)
        c[j] = 1.0
        nxt, u = replica_step(config, latency, c, np.zeros(2))
        Ac[:, j], Cc[0, j] = nxt, u
    for j in range(2):
        m = np.zeros(2)
        m[j] = 1.0
        nxt, u = replica_step(config, latency, np.zeros(state_size), m)
        Bc[:, j], Dc[0, j] = nxt, u
    return Ac, Bc, Cc, Dc


def replica_state_size(config, latency: int) -> int:
    return 4 + latency + 1 if config.law == _core.EmbeddedLaw.OBSERVER else 2


def replica_step(config, latency: int, c: np.ndarray, m: np.ndarray, target: float = 0.0):
    """One step of the NumPy replica: returns (c[k+1], beta[k]). Eq. (61) variants: c = (q_f[k-1],
    p[k-1]); observer: c = (z^[k-1-s] filtered (4), F[k-1], ..., F[k-1-s])."""
    p, tip = m
    K, b, Kt, bt = config.stiffness, config.damping, config.Kt, config.bt
    if config.law != _core.EmbeddedLaw.OBSERVER:
        a = np.exp(-2 * np.pi * config.velocity_cutoff_hz * config.sample_period)
        velocity = a * c[0] + (1 - a) * (p - c[1]) / config.sample_period
        fed_back = tip if config.law == _core.EmbeddedLaw.IDA_PBC else p
        force = Kt * (target - fed_back) + K * p + (b - bt) * velocity
        return np.array([velocity, p]), force
    controller = _core.EmbeddedController(config)
    Ad, Bd = (np.asarray(v) for v in controller.discrete_model)
    L = np.asarray(controller.observer_gain)
    C = np.array([[1.0, 0, 0, 0], [1.0, 0, 1.0, 0]])
    filtered, applied = c[:4], c[4:]
    predicted = Ad @ filtered + Bd * applied[latency]
    filtered = predicted + L @ (np.array([p, tip]) - C @ predicted)
    now = filtered.copy()
    for j in range(latency - 1, -1, -1):
        now = Ad @ now + Bd * applied[j]
    force = Kt * (target - p) + K * p + b * now[1] - bt * (now[1] - config.modal_gain * now[2])
    return np.concatenate([filtered, [force], applied[:-1]]), force
