"""Every scanning variant against the spiral's duration (``phrod compare-controllers``): max
and RMS tip error of the thesis spiral for each controller, with and without the feedforward
and the smooth end, and its figure.
"""

from __future__ import annotations

from typing import Optional

from ..controllers import CONTROLLERS
from ..io import save_figure
from ..robot import Robot, robot_or_preset
from .scan import run_spiral, tracking_metrics

__all__ = ["VARIANTS", "compare_controllers", "plot_comparison"]


#: The scanning variants compared by ``phrod compare-controllers``: (controller, feedforward,
#: ease). ease 0: the thesis's timing (abrupt start and stop); 0.1: the same path with a smooth
#: start and end.
VARIANTS = (("ida-pbc", False, 0.0), ("ida-pbc", True, 0.0), ("ida-pbc", True, 0.1),
            ("collocated", False, 0.0), ("collocated", True, 0.0), ("collocated", True, 0.1),
            ("observer", False, 0.0), ("observer", True, 0.0), ("observer", True, 0.1))


def compare_controllers(durations=(1.0, 3.0, 10.0, 30.0), *, elements: int = 10,
                        settle: float = 0.3, progress: bool = False, variants=VARIANTS,
                        robot: Optional[Robot] = None) -> list:
    """Max and RMS tip error of the thesis spiral against its duration for every variant
    (each at its default stable gains, the robot's for its own law); one row per variant and
    duration, on ``robot`` (default: the fibre)."""
    robot = robot_or_preset(robot)
    from tqdm import tqdm

    rows = []
    stable = {}
    cells = [(variant, duration) for variant in variants for duration in durations]
    for (controller, feedforward, ease), duration in tqdm(cells, disable=not progress,
                                                           desc="compare", unit="run"):
        feedback, gains = CONTROLLERS[controller].feedback, robot.gains_for(controller)
        if controller not in stable:
            stable[controller] = bool(robot.make_loop(*gains, elements=elements,
                                                feedback=feedback).stability().stable)
        name = controller + ("+feedforward" if feedforward else "") + \
            ("+smooth-end" if ease > 0 else "")
        row = {"controller": name, "duration_s": float(duration), "Kt": gains[0],
               "bt": gains[1], "stable": stable[controller]}
        run = run_spiral(duration=duration, settle=settle, gains=gains, feedback=feedback,
                         elements=elements, feedforward=feedforward, ease=ease, robot=robot)
        metrics = tracking_metrics(run)
        row.update(max_error_um=metrics["max_error_um"], rms_error_um=metrics["rms_error_um"],
                   max_error_fraction=metrics["max_error_fraction"],
                   realtime_factor=metrics["realtime_factor"])
        rows.append(row)
    return rows


def plot_comparison(rows: list, path) -> None:
    """Max and RMS error (% of the radius) against the scan duration, one line per variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    names = sorted({row["controller"] for row in rows}, key=[r["controller"] for r in rows].index)
    for index, name in enumerate(names):
        mine = [row for row in rows if row["controller"] == name]
        durations = [row["duration_s"] for row in mine]
        left.plot(durations, [100 * row["max_error_fraction"] for row in mine], "o-",
                  color=f"C{index}", label=name)
        right.plot(durations, [100 * row["rms_error_um"] / 10.0 for row in mine], "o-",
                   color=f"C{index}", label=name)
    for axes, label in ((left, "maximum error (% of the 10 µm radius)"),
                        (right, "RMS error (% of the 10 µm radius)")):
        axes.set_xscale("log")
        axes.set_yscale("log")
        axes.set_xlabel("spiral duration (s)")
        axes.set_ylabel(label)
        axes.axhline(2.0, color="0.5", linestyle=":", linewidth=1)
        axes.grid(True, which="both", alpha=0.3)
        axes.legend(fontsize=8)
    figure.suptitle("thesis spiral (100 points, 3 turns, 10 µm): tracking error against duration")
    save_figure(figure, path)
    plt.close(figure)
