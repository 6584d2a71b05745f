"""The thesis's rig experiments (§6.3, x axis only) on the simulated rig: the embedded
controller (C++, the same code a real rig would run) reading simulated laser sensors and
driving the tube through a simulated A400DI, around the port-Hamiltonian fibre.

Scenarios: a 4 µm setpoint (Fig. 32), a 6 µm setpoint with a push that takes the tip to about
-21 µm (Fig. 33), and a time-varying trajectory (Fig. 34). SI inside; µm in names and plots.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from . import _core
from .io import save_figure
from .scan import DEFAULT_GAINS

__all__ = ["RigRun", "plot_rig", "rig_metrics", "run_rig"]

#: The thesis's rig gains (§6.3): unstable on this plant (docs/validation.md).
THESIS_RIG_GAINS = (500.0, 1.0)


@dataclass
class RigRun:
    kind: str
    gains: tuple
    log: dict
    statistics: object
    wall_time_s: float
    settle_from: float

    @property
    def realtime_factor(self) -> float:
        return float(self.log["t_s"][-1] / self.wall_time_s) if self.wall_time_s else float("inf")


def run_rig(kind: str, *, duration: Optional[float] = None, gains=DEFAULT_GAINS,
            elements: int = 20, sample_rate_hz: float = 10_000.0, noise_um: float = 0.02,
            latency_periods: int = 1, target_um: Optional[float] = None,
            push_force_un: float = -0.6, push_start: float = 1.5, push_duration: float = 0.1,
            amplitude_um: float = 4.0, frequency_hz: float = 0.1, seed: int = 1,
            log_path=None, plant: str = "fiber") -> RigRun:
    """Runs one rig scenario (``step``, ``push`` or ``track``) and returns its log as arrays."""
    import time

    if kind not in ("step", "push", "track"):
        raise ValueError(f"rig scenario {kind!r} is unknown: use step, push or track")
    kt, bt = gains
    controller = _core.EmbeddedControllerConfig(Kt=float(kt), bt=float(bt),
                                                sample_period=1.0 / sample_rate_hz)
    sensors = [_core.SensorModel(noise_std=noise_um * 1e-6, latency_periods=latency_periods,
                                 seed=seed + k) for k in range(2)]
    disturbance = _core.Disturbance()
    if kind == "step":
        duration = duration or 3.0
        target = _core.Trajectory.setpoint([(target_um or 4.0) * 1e-6, 0.0])
        settle_from = 0.8 * duration
    elif kind == "push":
        duration = duration or 4.0
        target = _core.Trajectory.setpoint([(target_um or 6.0) * 1e-6, 0.0])
        disturbance = _core.Disturbance(start=push_start, duration=push_duration,
                                        force=push_force_un * 1e-6)
        settle_from = 0.8 * duration
    else:
        duration = duration or 20.0
        times = np.linspace(0.0, duration, max(200, int(duration * 50)) + 1)
        x = amplitude_um * 1e-6 * np.sin(2 * np.pi * frequency_hz * times)
        target = _core.Trajectory.from_samples(times, np.column_stack([x, np.zeros_like(x)]),
                                               _core.Interpolation.CUBIC)
        settle_from = min(2.0, 0.2 * duration)
    with tempfile.TemporaryDirectory() as scratch:
        path = Path(log_path) if log_path else Path(scratch) / "rig.csv"
        started = time.perf_counter()
        common = dict(target=target, duration=duration, controller=controller,
                      tip_sensor=sensors[0], actuator_sensor=sensors[1],
                      disturbance=disturbance, log_path=str(path))
        if plant == "fiber":
            statistics = _core.run_fiber_rig(elements=elements, **common)
        elif plant == "rigid":
            statistics = _core.run_rigid_fiber_rig(**common)
        else:
            raise ValueError(f"plant = {plant!r} is invalid: use 'fiber' or 'rigid'")
        wall = time.perf_counter() - started
        log = {key: np.asarray(value) for key, value in _core.read_sample_log(str(path)).items()}
    return RigRun(kind, (float(kt), float(bt)), log, statistics, wall, settle_from)


def rig_metrics(run: RigRun) -> dict:
    """final_error_um: |mean tip - target| after ``settle_from`` (setpoints) or the RMS error
    there (track); max_abs_error_um: max |tip - target| after ``settle_from``; overruns."""
    log = run.log
    error = log["tip_m"] - log["target_m"]
    after = log["t_s"] >= run.settle_from
    if run.kind == "track":
        final = float(np.sqrt(np.mean(error[after] ** 2)))
    else:
        final = float(abs(np.mean(error[after])))
    faults = int(run.statistics.status_union) & 0x1E
    return {"final_error_um": final * 1e6,
            "max_abs_error_um": float(np.max(np.abs(error[after]))) * 1e6,
            "lowest_tip_um": float(np.min(log["tip_m"])) * 1e6,
            "noise_std_um": float(np.std(error[after] - np.mean(error[after]))) * 1e6,
            "overruns": int(run.statistics.overruns), "ticks": int(run.statistics.ticks),
            "faults": faults, "realtime_factor": run.realtime_factor}


def plot_rig(run: RigRun, path, *, title: str = "") -> None:
    """Thesis Figs. 32-34: desired against measured tip position, and the error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = run.log
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True,
                                         constrained_layout=True,
                                         gridspec_kw={"height_ratios": [2, 1]})
    top.plot(log["t_s"], log["target_m"] * 1e6, "--", color="0.3", label="desired p*")
    top.plot(log["t_s"], log["tip_m"] * 1e6, "-", color="C0", linewidth=0.8,
             label="tip (measured)")
    top.plot(log["t_s"], log["actuator_m"] * 1e6, "-", color="C1", linewidth=0.6, alpha=0.7,
             label="tube (measured)")
    top.set_ylabel("x (µm)")
    top.grid(True, alpha=0.3)
    top.legend(loc="best", fontsize=8)
    bottom.plot(log["t_s"], (log["tip_m"] - log["target_m"]) * 1e6, color="C3", linewidth=0.6)
    bottom.set_ylabel("error (µm)")
    bottom.set_xlabel("time (s)")
    bottom.grid(True, alpha=0.3)
    kt, bt = run.gains
    figure.suptitle(title or f"simulated rig, {run.kind}: Kt = {kt:g} N/m, bt = {bt:g} N s/m, "
                    f"10 kHz, sensor noise and latency")
    save_figure(figure, path)
    plt.close(figure)
