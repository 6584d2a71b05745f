"""One closed-loop run of the simulation: the fibre on the tube under a controller, following a
given reference trajectory, with its results (ScanRun). The scans (phrod.scenarios.scan) and
the resonant scan build their trajectories and call run_closed_loop.
SI units inside.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .. import _core
from ..controllers import make_loop
from ..robot import Robot, robot_or_preset

__all__ = ["RADAU_MAX_STEP", "ScanRun", "run_closed_loop"]

# Largest Radau step in closed-loop scans, s: 1/6 of the fibre's first-mode period (30 Hz).
RADAU_MAX_STEP = 5e-3


@dataclass
class ScanRun:
    """One closed-loop run, SI units; arrays over the output times (T,) or (T, 2)."""

    kind: str
    gains: tuple
    feedback: str
    elements: int
    time: np.ndarray
    tip: np.ndarray
    target: np.ndarray
    actuator_position: np.ndarray
    actuator_velocity: np.ndarray
    voltage: np.ndarray
    energy: np.ndarray
    desired_energy: np.ndarray
    dissipated: np.ndarray
    supplied: np.ndarray
    wall_time_s: float
    steps: int
    trajectory_points: Optional[np.ndarray] = None
    trajectory_end: float = 0.0
    stats: dict = field(default_factory=dict)
    reference: Optional[np.ndarray] = None  # what the loop was given (the shaped r, or p*)
    trajectory_start: float = 0.0
    modal_gain: Optional[float] = None  # the observer law's g, 1/s (None: MODAL_GAIN)

    @property
    def realtime_factor(self) -> float:
        return float(self.time[-1] / self.wall_time_s) if self.wall_time_s > 0 else float("inf")

    @property
    def error(self) -> np.ndarray:
        """|p - p*| per output, m."""
        return np.linalg.norm(self.tip - self.target, axis=1)


def run_closed_loop(kind: str, trajectory: _core.Trajectory, duration: float, *, gains,
                    feedback: str, elements: int, integrator: str, rtol: float,
                    output_dt: float, trajectory_end: float, points=None,
                    desired: Optional[_core.Trajectory] = None, trajectory_start: float = 0.0,
                    plant_rod: Optional[_core.RodParams] = None,
                    plant_piezo: Optional[_core.PiezoParams] = None,
                    modal_gain: Optional[float] = None,
                    robot: Optional[Robot] = None) -> ScanRun:
    """Runs the loop (gains (Kt, bt), ``feedback``, the observer law's ``modal_gain``, default
    the robot's, MODAL_GAIN for the fibre) on ``trajectory`` for ``duration`` s and returns its
    outputs every ``output_dt`` s. ``desired``: the path the tip is judged against when the loop
    is given a shaped reference; ``plant_rod``/``plant_piezo``: a plant that differs from the model;
    ``robot``: the plant and the model the controller believes in (default: the fibre)."""
    kt, bt = gains
    # The controller always believes in the robot's tube and, with the observer, in the
    # robot's rod on it; the plant may differ.
    robot = robot_or_preset(robot)
    model = robot.observer_model(elements) if feedback == "observer" else None
    loop = make_loop(kt, bt, elements=elements, feedback=feedback,
                     rod=plant_rod or robot.rod_params(), piezo=plant_piezo or robot.piezo_params(),
                     controller_piezo=robot.piezo_params(), observer_model=model,
                     modal_gain=(robot.controller.modal_gain_per_s if modal_gain is None
                                 else modal_gain))
    # Radau's filtered error estimate lets it step over the lightly excited first bending mode
    # (30 Hz) of a scan and damp it numerically (3 s eased spiral: 0.099 µm tracking error
    # against 0.0031 µm converged, measured): its step is capped at 1/6 of that mode's period.
    max_step = RADAU_MAX_STEP if integrator == "radau" else 0.0
    result = _core.simulate_closed_loop(loop, trajectory, duration, output_dt=output_dt,
                                        integrator=integrator, rtol=rtol, max_step=max_step)
    # With reference shaping the loop follows r(t); the tip is judged against the desired path.
    target = np.asarray(result.target) if desired is None else \
        np.asarray(desired.positions(np.asarray(result.time)))
    return ScanRun(
        kind=kind, gains=(float(kt), float(bt)), feedback=feedback, elements=elements,
        modal_gain=modal_gain,
        time=np.asarray(result.time), tip=np.asarray(result.tip),
        target=target, reference=np.asarray(result.target),
        actuator_position=np.asarray(result.actuator_position),
        actuator_velocity=np.asarray(result.actuator_velocity),
        voltage=np.asarray(result.voltage), energy=np.asarray(result.energy),
        desired_energy=np.asarray(result.desired_energy),
        dissipated=np.asarray(result.dissipated), supplied=np.asarray(result.supplied),
        wall_time_s=float(result.wall_time_s), steps=int(result.steps),
        trajectory_points=points, trajectory_end=trajectory_end, stats=dict(result.stats),
        trajectory_start=trajectory_start)
