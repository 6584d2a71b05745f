"""``phrod release``: the release test of thesis §2.5 / §4 (Figs. 7/8, 13/14, 22/23).

The rod is held at rest by a tip force, the force is removed at t = 0, and the tip oscillates.
Either rod model: the classic Cosserat PDEs (``--model cosserat``: BDF-alpha in time, shooting
in s) or the port-Hamiltonian staggered-grid rod (``--model phs``).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from ..analysis.signals import damping_ratio, first_frequency
from ..io import atomic_write, save_figure
from ..model import cosserat_dynamics, phs_rod
from .common import (
    add_output_arguments,
    add_robot_arguments,
    announce_work,
    figure_file,
    load_robot,
    record_outputs,
)

MODELS = ("cosserat", "phs")
INTEGRATORS = ("radau", "cvode", "ida", "midpoint")
DAMPING = ("none", "identified")


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "release",
        help="release test: the rod held by a tip force, then let go",
        description="Release test (thesis §2.5, Figs. 7/8): the rod, clamped at the origin along "
        "+z, is held at rest by a tip force (N), released at t = 0 and simulated for the given "
        "duration (s). Prints the first frequency and damping ratio of the tip signal.",
    )
    add_robot_arguments(parser, default="steel")
    parser.add_argument("--model", choices=MODELS, default="cosserat",
                        help="classic Cosserat (BDF-alpha + shooting) or port-Hamiltonian rod")
    parser.add_argument("--tip-force", nargs=3, type=float, metavar=("FX", "FY", "FZ"),
                        required=True, help="held tip force, N")
    parser.add_argument("--duration", type=float, required=True, help="simulated time, s")
    parser.add_argument("--gravity", nargs=3, type=float, metavar=("GX", "GY", "GZ"),
                        default=[0.0, 0.0, 0.0], help="gravitational acceleration, m/s^2")
    parser.add_argument("--points", type=int, default=40,
                        help="cosserat: grid points along s, both ends included (default 40)")
    parser.add_argument("--dt", type=float, default=2e-3, help="cosserat: time step, s (2e-3)")
    parser.add_argument("--alpha", type=float, default=-0.48,
                        help="cosserat: BDF-alpha parameter in [-0.5, 0] (default -0.48)")
    parser.add_argument("--scheme", choices=["rk4", "midpoint", "euler"], default="rk4",
                        help="cosserat: integration along s (rk4 4th order, midpoint 2nd, euler "
                        "1st; default rk4)")
    parser.add_argument("--shooting-segments", type=int, default=None, metavar="M",
                        help="cosserat: shooting segments along s: 0 automatic from dt (default), "
                        "1 single shooting, M > 1 multiple shooting (needed below dt ~0.5 ms on "
                        "the steel rod); in [0, points - 1]")
    parser.add_argument("--elements", type=int, default=None,
                        help="phs: staggered-grid elements (default: the robot's, 20)")
    parser.add_argument("--integrator", choices=INTEGRATORS, default="radau",
                        help="phs: time integrator (default radau: Radau IIA, order 5)")
    parser.add_argument("--damping", choices=DAMPING, default=None,
                        help="phs: 'identified' (Table 6 velocity damping, the phs default) or "
                        "'none'; cosserat: only 'none' (no identified Kelvin-Voigt values exist)")
    add_output_arguments(parser, json=False, csv="write t_s,tip_x_m,tip_y_m,tip_z_m",
                         plot="tip position against time (Fig. 8)")
    parser.add_argument("--animate", type=figure_file, metavar="FILE",
                        help="centreline frames (Fig. 7): a PNG frame strip, or a GIF when "
                        "pillow is installed")
    add_output_arguments(parser)
    parser.set_defaults(handler=run)


def _frame_count(args: argparse.Namespace) -> int:
    if not args.animate:
        return 0
    return 40 if args.animate.lower().endswith(".gif") else 8


def _simulate(args: argparse.Namespace, rod):
    frames = _frame_count(args)
    if args.model == "cosserat":
        if args.damping == "identified":
            raise ValueError(
                "--damping identified is not available for --model cosserat: Table 6 identifies "
                "velocity damping of the port-Hamiltonian rod, not Kelvin-Voigt strain-rate "
                "damping; use --damping none or --model phs"
            )
        segments = 0 if args.shooting_segments is None else args.shooting_segments
        steps = cosserat_dynamics.release_steps(args.duration, args.dt)  # refused if too long
        announce_work(args, "cosserat step", steps * args.points / 40,
                      f"{steps:.3g} steps of BDF-alpha")
        progress = sys.stderr.isatty() and not args.json and steps > 5000
        return cosserat_dynamics.simulate_release(
            rod, args.tip_force, args.duration, gravity=args.gravity, points=args.points,
            dt=args.dt, alpha=args.alpha, frame_count=frames, scheme=args.scheme,
            shooting_segments=segments, progress=progress,
        )
    if args.shooting_segments is not None:
        raise ValueError(
            f"--shooting-segments = {args.shooting_segments} is only for --model cosserat (the "
            "port-Hamiltonian rod is integrated in time, not shot along s)"
        )
    if not hasattr(phs_rod, "simulate_release"):
        raise RuntimeError(
            "--model phs needs phrod.model.phs_rod.simulate_release, which this build lacks"
        )
    phs_rod.release_samples(args.duration)  # refused here when too long
    announce_work(args, "phs release second", args.duration,
                  f"{args.duration:g} s of the port-Hamiltonian rod", elements=args.elements)
    return phs_rod.simulate_release(
        rod, args.tip_force, args.duration, gravity=args.gravity, elements=args.elements,
        integrator=args.integrator, damping=args.damping or "identified", frame_count=frames,
    )


def _write_csv(path: str, time: np.ndarray, tip: np.ndarray) -> None:
    """t_s and the tip's x, y, z in m, atomically (phrod.io: complete or absent)."""
    def write(temporary: str) -> None:
        with open(temporary, "w", encoding="utf-8") as stream:
            stream.write("t_s,tip_x_m,tip_y_m,tip_z_m\n")
            for t, (x, y, z) in zip(time, tip):
                stream.write(f"{t:.9g},{x:.12g},{y:.12g},{z:.12g}\n")

    atomic_write(path, write)


def _length_unit(values: np.ndarray) -> tuple[float, str]:
    span = float(np.max(np.abs(values))) if values.size else 0.0
    return (1e6, "µm") if span < 1e-3 else (1e3, "mm")


def _plot(path: str, result, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tip = np.asarray(result.tip_position)
    scale, unit = _length_unit(tip[:, :2])
    figure, axis = plt.subplots(figsize=(7.0, 4.0))
    axis.plot(result.time, tip[:, 0] * scale, label="x")
    axis.plot(result.time, tip[:, 1] * scale, label="y")
    axis.plot(result.time, (tip[:, 2] - tip[0, 2]) * scale, label="z - z(0)")
    axis.set_xlabel("time (s)")
    axis.set_ylabel(f"tip position ({unit})")
    axis.set_title(title)
    axis.grid(True, alpha=0.3)
    axis.legend(loc="upper right")
    figure.tight_layout()
    save_figure(figure, path, dpi=120)
    plt.close(figure)


def _animate(path: str, result, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if result.frames is None or len(result.frames) == 0:
        raise RuntimeError("the simulation stored no centreline frames")
    frames = np.asarray(result.frames)
    times = np.asarray(result.frame_times)
    scale, unit = _length_unit(frames[:, :, 0])
    lateral = frames[:, :, 0] * scale
    axial = frames[:, :, 2]
    limit = 1.1 * float(np.max(np.abs(lateral))) or 1.0
    if path.lower().endswith(".gif"):
        try:
            import PIL  # noqa: F401
        except ImportError as error:
            raise ValueError(
                f"--animate {path}: writing a GIF needs pillow, which is not installed; "
                "give a .png file for a frame strip"
            ) from error
        from matplotlib.animation import FuncAnimation, PillowWriter

        figure, axis = plt.subplots(figsize=(4.0, 5.0))
        (line,) = axis.plot([], [], lw=2)
        axis.set_xlim(-limit, limit)
        axis.set_ylim(0.0, 1.05 * float(np.max(axial)))
        axis.set_xlabel(f"x ({unit})")
        axis.set_ylabel("z (m)")

        def update(k):
            line.set_data(lateral[k], axial[k])
            axis.set_title(f"{title}\nt = {times[k]:.3f} s")
            return (line,)

        animation = FuncAnimation(figure, update, frames=len(frames), blit=False)
        atomic_write(path, lambda temporary: animation.save(temporary,
                                                            writer=PillowWriter(fps=10)))
        plt.close(figure)
        return
    count = len(frames)
    figure, axes = plt.subplots(1, count, figsize=(1.8 * count + 1.0, 4.0), sharey=True,
                                squeeze=False)
    for k, axis in enumerate(axes[0]):
        axis.plot(lateral[k], axial[k], lw=2, label="centreline")
        axis.plot(lateral[0], axial[0], lw=1, ls=":", color="grey", label="held (t = 0)")
        axis.set_xlim(-limit, limit)
        axis.set_title(f"t = {times[k]:.3f} s", fontsize=9)
        axis.set_xlabel(f"x ({unit})")
        axis.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("z (m)")
    axes[0][0].legend(loc="lower left", fontsize=7)
    figure.suptitle(title)
    figure.tight_layout()
    save_figure(figure, path, dpi=110)
    plt.close(figure)


def _safe(function, *arguments):
    try:
        value = float(function(*arguments))
        return value if np.isfinite(value) else None
    except ValueError:
        return None


def run(args: argparse.Namespace) -> int:
    if not (np.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f"--duration = {args.duration} s is invalid: it must be finite and > 0")
    robot = load_robot(args)
    if args.elements is None:
        args.elements = robot.rod.elements
    rod = robot.rod_params()
    result = _simulate(args, rod)
    time = np.asarray(result.time)
    tip = np.asarray(result.tip_position)
    # The first frequency and damping from the lateral component that moves the most.
    lateral = int(np.argmax(np.ptp(tip[:, :2], axis=0)))
    signal = tip[:, lateral]
    summary = {
        "rod": args.rod,
        "model": result.model,
        "tip_force_n": list(map(float, args.tip_force)),
        "duration_s": float(args.duration),
        "tip_initial": tip[0].tolist(),
        "tip_final": tip[-1].tolist(),
        "first_frequency_hz": _safe(first_frequency, time, signal),
        "damping_ratio": _safe(damping_ratio, time, signal),
        "steps": int(result.steps),
        "wall_time_s": float(result.wall_time_s),
        "realtime_factor": float(result.realtime_factor),
    }
    if result.energy_balance_residual is not None:
        summary["energy_balance_residual"] = float(result.energy_balance_residual)
    stats = {k: v for k, v in result.stats.items() if np.isscalar(v)}
    summary["stats"] = {k: (v.item() if hasattr(v, "item") else v) for k, v in stats.items()}
    force = ", ".join(f"{value:g}" for value in args.tip_force)
    label = f"{args.rod} rod, {result.model} model, [{force}] N released"
    if args.csv:
        _write_csv(args.csv, time, tip)
        summary["csv"] = args.csv
        integrator = ({"model": "cosserat", "scheme": args.scheme, "dt_s": args.dt,
                       "alpha": args.alpha, "points": args.points,
                       "shooting_segments": args.shooting_segments}
                      if args.model == "cosserat" else
                      {"model": "phs", "integrator": args.integrator,
                       "elements": args.elements, "damping": args.damping or "identified"})
        record_outputs(args, robot, [args.csv], integrator=integrator)
    if args.plot:
        _plot(args.plot, result, f"Tip position: {label}")
        summary["plot"] = args.plot
    if args.animate:
        _animate(args.animate, result, label)
        summary["animate"] = args.animate
    if args.json:
        print(json.dumps(summary))
        return 0
    frequency = summary["first_frequency_hz"]
    zeta = summary["damping_ratio"]
    print(f"phrod release: {label}, {args.duration:g} s")
    print(f"  tip initial        [{tip[0][0]:+.6e}, {tip[0][1]:+.6e}, {tip[0][2]:+.6e}] m")
    print(f"  first frequency    {frequency:.4f} Hz" if frequency is not None
          else "  first frequency    n/a (fewer than 3 mean crossings)")
    print(f"  damping ratio      {zeta:.3e}" if zeta is not None else "  damping ratio      n/a")
    print(f"  steps              {result.steps}")
    print(f"  wall time          {result.wall_time_s:.3f} s "
          f"(real-time factor {result.realtime_factor:.1f})")
    if result.energy_balance_residual is not None:
        print(f"  energy balance     {result.energy_balance_residual:.3e} (relative)")
    for key in ("csv", "plot", "animate"):
        if key in summary:
            print(f"  {key:<18} {summary[key]}")
    return 0
