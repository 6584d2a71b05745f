"""Stability of the closed loop: eigenvalues of its linearisation (computed in the C++ core on
the energy-scaled matrix), the linear step response from the eigen-decomposition, settling
times, and gain maps over (Kt, bt).

The feedback of eq. (61) is non-collocated (force at the base, position at the tip), so the
derivation proves nothing about the discretised closed loop: these computations decide.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from . import _core
from .io import save_figure

__all__ = ["GainMap", "gain_map", "linear_step_response", "make_loop", "plot_gain_map",
           "settling_time"]

FEEDBACKS = {"tip": _core.Feedback.TIP, "actuator": _core.Feedback.ACTUATOR}


def make_loop(kt: float, bt: float, *, elements: int = 20, feedback: str = "tip",
              rod: Optional[_core.RodParams] = None,
              piezo: Optional[_core.PiezoParams] = None,
              controller_piezo: Optional[_core.PiezoParams] = None) -> _core.ClosedLoop:
    """The fibre (default) with the tube and eq. (61), gains Kt (N/m) and bt (N s/m) on both
    axes, feedback ``"tip"`` (thesis) or ``"actuator"`` (collocated). ``controller_piezo``: the
    tube the controller believes in (default: the plant's)."""
    if feedback not in FEEDBACKS:
        raise ValueError(f"feedback = {feedback!r} is invalid: use 'tip' or 'actuator'")
    gains = _core.ControllerParams(Kt=[kt, kt], bt=[bt, bt])
    options = _core.ClosedLoopOptions(elements=elements, piezo=piezo or _core.PiezoParams(),
                                      gains=gains, feedback=FEEDBACKS[feedback],
                                      controller_piezo=controller_piezo)
    return _core.ClosedLoop(rod or _core.RodParams.fiber(), options)


def _output_and_input_maps(loop: _core.ClosedLoop):
    """C = d tip_xy / d X and B = d Xdot / d p* at the equilibrium, by central differences
    (both maps are smooth; steps 1e-10 in the states, 1e-9 m in the target)."""
    target = np.zeros(2)
    state = np.asarray(loop.equilibrium(target))
    size = loop.state_size
    scaling = np.asarray(loop.energy_scaling())
    C = np.zeros((2, size))
    step = 1e-10  # strains, momenta and tube states alike: the tip is linear at this scale
    for column in range(size):
        plus, minus = state.copy(), state.copy()
        plus[column] += step
        minus[column] -= step
        C[:, column] = (np.asarray(loop.tip_position(plus))[:2] -
                        np.asarray(loop.tip_position(minus))[:2]) / (2 * step)
    B = np.zeros((size, 2))
    for axis in range(2):
        plus, minus = target.copy(), target.copy()
        plus[axis] += 1e-9
        minus[axis] -= 1e-9
        B[:, axis] = (np.asarray(loop.rhs(state, plus)) - np.asarray(loop.rhs(state, minus))) / 2e-9
    return C, B


def linear_step_response(loop: _core.ClosedLoop, times: np.ndarray, axis: int = 0) -> np.ndarray:
    """Tip response (both axes, m per m of step, shape (T, 2)) of the linearised loop to a unit
    step of p* along ``axis``, from the equilibrium at rest: x(t) = x_ss + V exp(L t) V^-1
    (x0 - x_ss), evaluated in energy coordinates for conditioning."""
    scaling = np.asarray(loop.energy_scaling())
    A = scaling[:, None] * np.asarray(loop.linearization(np.zeros(2))) / scaling[None, :]
    C, B = _output_and_input_maps(loop)
    C = C / scaling[None, :]
    b = scaling * B[:, axis]
    steady = -np.linalg.solve(A, b)
    values, vectors = np.linalg.eig(A)
    coefficients = np.linalg.solve(vectors, -steady)  # x(0) = 0
    modal_output = C @ vectors  # (2, S)
    exponentials = np.exp(np.outer(times, values))  # (T, S)
    response = (exponentials * coefficients[None, :]) @ modal_output.T
    return np.real(response) + C @ steady


def settling_time(times: np.ndarray, response: np.ndarray, final: float,
                  band: float = 0.02) -> float:
    """Last time the response is outside ``band`` of its final value (inf if never inside)."""
    outside = np.flatnonzero(np.abs(response - final) > band * abs(final))
    if outside.size == 0:
        return float(times[0])
    if outside[-1] == len(times) - 1:
        return float("inf")
    return float(times[outside[-1] + 1])


@dataclass
class GainMap:
    """Stability and settling over a (Kt, bt) grid; arrays of shape (len(kt), len(bt))."""

    kt: np.ndarray
    bt: np.ndarray
    max_real_part: np.ndarray
    dominant_frequency_hz: np.ndarray
    stable: np.ndarray
    settling_time_s: np.ndarray
    feedback: str
    elements: int


def gain_map(kt: Sequence[float], bt: Sequence[float], *, elements: int = 10,
             feedback: str = "tip", horizon: float = 60.0, progress: bool = False) -> GainMap:
    """Eigenvalues and the linear step response's 2 % settling time at every (Kt, bt)."""
    from tqdm import tqdm

    kt = np.asarray(kt, dtype=float)
    bt = np.asarray(bt, dtype=float)
    shape = (kt.size, bt.size)
    max_real = np.zeros(shape)
    frequency = np.zeros(shape)
    stable = np.zeros(shape, dtype=bool)
    settling = np.full(shape, np.inf)
    times = np.concatenate([[0.0], np.geomspace(1e-4, horizon, 4000)])
    cells = [(i, j) for i in range(kt.size) for j in range(bt.size)]
    for i, j in tqdm(cells, disable=not progress, desc="gain map", unit="point"):
        loop = make_loop(kt[i], bt[j], elements=elements, feedback=feedback)
        report = loop.stability()
        max_real[i, j] = report.max_real_part
        frequency[i, j] = report.dominant_frequency_hz
        stable[i, j] = report.stable
        if report.stable:
            response = linear_step_response(loop, times)[:, 0]
            settling[i, j] = settling_time(times, response, 1.0)
    return GainMap(kt, bt, max_real, frequency, stable, settling, feedback, elements)


def plot_gain_map(result: GainMap, path, *, mark: Sequence[tuple] = ()) -> None:
    """Two panels: the largest real part (sign: stable or not) and the settling time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, SymLogNorm

    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True)
    extent_kt, extent_bt = result.kt, result.bt
    mesh = left.pcolormesh(extent_bt, extent_kt, result.max_real_part, shading="nearest",
                           cmap="RdBu_r", norm=SymLogNorm(linthresh=1e-2, vmin=-np.abs(
                               result.max_real_part).max(), vmax=np.abs(
                               result.max_real_part).max()))
    figure.colorbar(mesh, ax=left, label="largest real part of the eigenvalues (1/s)")
    left.contour(extent_bt, extent_kt, result.stable.astype(float), levels=[0.5], colors="k",
                 linewidths=1.5)
    left.set_title(f"stability ({result.feedback} feedback, n = {result.elements}); "
                   "black: boundary")
    finite = np.where(np.isfinite(result.settling_time_s), result.settling_time_s, np.nan)
    if np.isfinite(finite).any():
        mesh = right.pcolormesh(extent_bt, extent_kt, finite, shading="nearest", cmap="viridis",
                                norm=LogNorm())
        figure.colorbar(mesh, ax=right, label="2 % settling time of a step (s)")
    right.set_title("settling time (blank: unstable or not settled)")
    for axes in (left, right):
        axes.set_xscale("log")
        axes.set_yscale("log")
        axes.set_xlabel("bt, damping injection (N s/m)")
        axes.set_ylabel("Kt, tip stiffness (N/m)")
        for kt_mark, bt_mark, label in mark:
            axes.plot(bt_mark, kt_mark, "*", color="gold", markersize=14, markeredgecolor="k")
            axes.annotate(label, (bt_mark, kt_mark), textcoords="offset points", xytext=(6, 6))
    save_figure(figure, path)
    plt.close(figure)
