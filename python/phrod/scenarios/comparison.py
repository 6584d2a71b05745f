"""Every scanning variant against the spiral's duration (``phrod compare-controllers``): max
and RMS tip error of the thesis spiral for each controller, with and without the feedforward
and the smooth end, and its figure; and with ``--images``, what each law images with each scan
pattern (SSIM, PSNR, distortion, MTF50 on a Siemens star) and the images side by side.
"""

from __future__ import annotations

from typing import Optional

from ..controllers import CONTROLLERS
from ..io import save_figure
from ..robot import Robot, robot_or_preset
from .image import run_image
from .patterns import PATTERNS
from .scan import run_spiral, tracking_metrics

__all__ = ["IMAGE_COLUMNS", "VARIANTS", "compare_controllers", "compare_images",
           "plot_comparison", "plot_image_comparison"]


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


#: The metrics of an image comparison row (``compare_images``), beside controller and pattern.
IMAGE_COLUMNS = ("ssim", "psnr_db", "distortion_rms_um", "distortion_max_um", "fill_factor",
                 "frame_rate_hz", "tracking_max_um", "resolved_bar_width_um",
                 "mtf50_cycles_per_um", "max_voltage_v", "saturated")


def compare_images(controllers=tuple(CONTROLLERS), patterns=PATTERNS, *, duration: float = 1.0,
                   target: str = "usaf", elements: Optional[int] = None,
                   progress: bool = False, robot: Optional[Robot] = None) -> list:
    """What every law images with every pattern: ``run_image`` of ``target`` over a frame of
    ``duration`` s (feedforward on, each law at its default stable gains), one row per
    (controller, pattern) with IMAGE_COLUMNS (a metric the target does not give is None) and
    the run itself under ``"run"`` (for the figure; not JSON)."""
    robot = robot_or_preset(robot)
    unknown = [name for name in controllers if name not in CONTROLLERS]
    if unknown or not controllers:
        raise ValueError(f"controllers = {list(controllers)} is invalid: use some of "
                         f"{', '.join(CONTROLLERS)}")
    bad = [name for name in patterns if name not in PATTERNS]
    if bad or not patterns:
        raise ValueError(f"patterns = {list(patterns)} is invalid: use some of "
                         f"{', '.join(PATTERNS)}")
    from tqdm import tqdm

    rows = []
    cells = [(controller, pattern) for controller in controllers for pattern in patterns]
    for controller, pattern in tqdm(cells, disable=not progress, desc="images", unit="frame"):
        run = run_image(robot, pattern=pattern, controller=controller, target=target,
                        duration=duration, elements=elements)
        row = {"controller": controller, "pattern": pattern, "duration_s": float(duration),
               "target": target, "Kt": run.gains[0], "bt": run.gains[1]}
        row.update({key: run.metrics.get(key) for key in IMAGE_COLUMNS})
        row["run"] = run
        rows.append(row)
    return rows


def plot_image_comparison(rows: list, path) -> None:
    """The images of ``compare_images`` in a grid: a row per law, a column per pattern, each
    titled with its SSIM and RMS distortion; the ideal image of each pattern on top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    controllers = list(dict.fromkeys(row["controller"] for row in rows))
    patterns = list(dict.fromkeys(row["pattern"] for row in rows))
    figure, axes = plt.subplots(len(controllers) + 1, len(patterns),
                                figsize=(3.2 * len(patterns), 3.2 * (len(controllers) + 1)),
                                squeeze=False, constrained_layout=True)
    for column, pattern in enumerate(patterns):
        mine = {row["controller"]: row for row in rows if row["pattern"] == pattern}
        first = mine[controllers[0]]["run"]
        half = first.pattern.radius * 1e6
        extent = (-half, half, -half, half)
        axes[0, column].imshow(first.ideal.image, cmap="gray", vmin=0, vmax=1, extent=extent)
        axes[0, column].set_title(f"{pattern}: ideal (tip where commanded)", fontsize=9)
        for line, controller in enumerate(controllers, start=1):
            row = mine[controller]
            axes[line, column].imshow(row["run"].image.image, cmap="gray", vmin=0, vmax=1,
                                      extent=extent)
            axes[line, column].set_title(
                f"{controller}: SSIM {row['ssim']:.3f}, distortion "
                f"{row['distortion_rms_um']:.3f} µm RMS", fontsize=8)
    for axis in axes.ravel():
        axis.set_xlabel("x (µm)")
        axis.set_ylabel("y (µm)")
    duration = rows[0]["duration_s"]
    figure.suptitle(f"what each law images: {duration:g} s frames of the {rows[0]['target']} "
                    "target (simulation loop)")
    save_figure(figure, path)
    plt.close(figure)
