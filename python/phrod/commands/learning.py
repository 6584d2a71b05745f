"""``phrod rig frequency-response`` and ``phrod rig learn`` (issue 16): measure the simulated
rig's frequency response, fit its first mode, update the model; learn the spiral's reference
frame after frame (iterative learning control)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Optional

import numpy as np

from ..analysis.linearization import tip_transfer
from ..controllers import CONTROLLERS, controller_named
from ..identification.frequency_response import (
    fit_first_mode,
    measure_frequency_response,
    plant_first_mode,
    plot_frequency_response,
)
from ..identification.model_update import (
    initial_from_mode,
    model_response,
    update_comment,
    update_model,
)
from ..io import atomic_write_text
from ..robot import Robot
from ..scenarios.learning import learn_in_simulation, learn_on_rig, plot_learning
from ..scenarios.rig import rig_samples
from .common import (
    add_actuator_arguments,
    add_output_arguments,
    add_robot_arguments,
    announce_work,
    load_robot,
    output_file,
    record_outputs,
)


def load_plant(args: argparse.Namespace) -> Optional[Robot]:
    """The robot file of ``--plant`` (None when not given): the rig's true plant."""
    path = getattr(args, "plant", None)
    return Robot.load(Path(path)) if path else None


def register_learning(kinds) -> None:
    response = kinds.add_parser(
        "frequency-response", help="measure the rig's frequency response, fit its first mode, "
        "update the model",
        description="Drive the tube of the simulated rig open loop with a periodic multisine "
        "(linear range), read the tip and tube sensors, and give the response per line with "
        "its standard error and coherence, the first bending mode (frequency, damping ratio) "
        "and the tube's static gain fitted to it; --update-model fits the robot's fibre E, "
        "damping and tube K, b to it and writes the updated robot file.")
    add_robot_arguments(response)
    response.add_argument("--plant", metavar="FILE", default=None,
                          help="the true plant the rig simulates (default: the robot)")
    response.add_argument("--axis", choices=("x", "y"), default="x")
    response.add_argument("--elements", type=int, default=None,
                          help="rod elements (default: the robot's)")
    response.add_argument("--band-hz", nargs=2, type=float, default=(1.0, 150.0),
                          metavar=("LOW", "HIGH"), help="excited lines, Hz (default 1 150)")
    response.add_argument("--period-s", type=float, default=1.0,
                          help="multisine period, s (the line spacing is its inverse)")
    response.add_argument("--periods", type=int, default=4, help="measured periods")
    response.add_argument("--transient-periods", type=int, default=2,
                          help="periods dropped first")
    response.add_argument("--line-amplitude-v", type=float, default=2.0,
                          help="tube voltage amplitude of each line, V")
    response.add_argument("--update-model", type=output_file, metavar="OUT.toml",
                          help="write the model updated on the response (a robot file)")
    add_output_arguments(response, plot="Bode figure: measurement, model before and after")
    response.set_defaults(handler=run_frequency_response)

    learn = kinds.add_parser(
        "learn", help="iterative learning control of the 1 s spiral over repeated frames",
        description="Run the rig's spiral (x component) frame after frame, learning the "
        "reference from each frame's error: r_{k+1} = Q (r_k + L e_k), L the inverse of the "
        "model's closed loop, Q a zero-phase low-pass. The convergence condition "
        "|Q (1 - L T)| < 1 is checked first, from the model and, with --plant, from the true "
        "plant's loop; the command refuses when it fails.")
    add_robot_arguments(learn)
    add_actuator_arguments(learn, compensation=False)
    learn.add_argument("--compensate", action="store_true",
                       help="the embedded controller inverts the tube's hysteresis and creep "
                       "(rig only)")
    learn.add_argument("--plant", metavar="FILE", default=None,
                       help="the true plant the rig simulates (default: the robot; "
                       "--actuator applies to it too)")
    learn.add_argument("--learning-model", metavar="FILE", default=None,
                       help="the plant model L inverts (a robot file, e.g. written by "
                       "frequency-response --update-model; default: the robot)")
    learn.add_argument("--controller", choices=sorted(CONTROLLERS), default=None,
                       help="the embedded law (default: the robot's)")
    learn.add_argument("--frames", type=int, default=10)
    learn.add_argument("--duration", type=float, default=1.0, help="the spiral's scan, s")
    learn.add_argument("--ease", type=float, default=0.1)
    learn.add_argument("--elements", type=int, default=None,
                       help="rod elements of the rig's plant (default: the robot's)")
    learn.add_argument("--q-cutoff-hz", type=float, default=40.0,
                       help="Q's cut-off, Hz (default 40)")
    learn.add_argument("--simulation", action="store_true",
                       help="learn in the continuous simulation loop instead of the rig")
    add_output_arguments(learn, plot="error against iteration and the learned reference")
    learn.set_defaults(handler=run_learn)


def run_frequency_response(args: argparse.Namespace) -> int:
    robot = load_robot(args)
    plant = load_plant(args) or robot
    elements = args.elements if args.elements is not None else plant.rod.elements
    total = (args.periods + args.transient_periods) * args.period_s
    announce_work(args, "rig tick", total * robot.sensors.sample_rate_hz,
                  f"{total:g} s of open-loop rig", elements=elements)
    response = measure_frequency_response(
        plant, robot=robot, axis=args.axis, band_hz=args.band_hz,
        line_amplitude_v=args.line_amplitude_v, period_s=args.period_s, periods=args.periods,
        transient_periods=args.transient_periods, elements=elements)
    model_hz, model_damping = plant_first_mode(robot, elements, args.axis)
    mode = fit_first_mode(response, guess_hz=model_hz)
    summary = {"robot": robot.name, "plant": plant.name if args.plant else robot.name,
               "axis": args.axis, **mode.summary(),
               "model_first_mode_hz": model_hz, "model_first_mode_damping_ratio": model_damping,
               "model_static_gain_um_per_v": robot.derived()["tube_static_gain_um_per_v"],
               "lines": int(response.frequencies_hz.size), "periods": response.periods,
               "peak_voltage_v": response.peak_voltage_v,
               "peak_tip_um": response.peak_tip_m * 1e6,
               "min_tip_coherence": float(response.tip_coherence.min()),
               "experiment_wall_time_s": response.wall_time_s}
    outputs = []
    models = {"model (before)": model_response(robot, response, elements)}
    if args.update_model:
        result, updated = update_model(response, robot, elements=elements,
                                       initial=initial_from_mode(robot, mode, elements,
                                                                 args.axis))
        atomic_write_text(args.update_model, update_comment(result) + "\n" + updated.to_toml())
        outputs.append(args.update_model)
        models["model (updated)"] = model_response(updated, response, elements)
        summary["update"] = {**result.summary(), "robot_file": str(args.update_model)}
        summary["updated_first_mode_hz"], summary["updated_first_mode_damping_ratio"] = \
            plant_first_mode(updated, elements, args.axis)
    if args.plot:
        plot_frequency_response(response, args.plot, models=models)
        outputs.append(args.plot)
        summary["plot"] = str(args.plot)
    record_outputs(args, robot, outputs, integrator={"plant": "fiber rig, open loop",
                                                     "elements": elements})
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"phrod rig frequency-response ({args.axis} axis, {summary['lines']} lines)")
        print(f"  first mode      {mode.frequency_hz:.5g} +- {mode.frequency_standard_error_hz:.2g}"
              f" Hz (model {model_hz:.5g} Hz)")
        print(f"  damping ratio   {mode.damping_ratio:.4g} +- "
              f"{mode.damping_ratio_standard_error:.2g} (model {model_damping:.4g})")
        print(f"  static gain     {mode.static_gain_m_per_v * 1e6:.5g} µm/V (model "
              f"{summary['model_static_gain_um_per_v']:.5g} µm/V)")
        if args.update_model:
            for name, value in summary["update"]["parameters"].items():
                verdict = ("identifiable" if summary["update"]["identifiable"][name]
                           else "NOT identifiable")
                print(f"  updated {name:20s} {value:.6g} +- "
                      f"{summary['update']['standard_errors'][name]:.2g} ({verdict})")
            print(f"  written         {args.update_model}")
    return 0


def run_learn(args: argparse.Namespace) -> int:
    robot = load_robot(args)
    plant = load_plant(args)
    if plant is not None and args.actuator:
        plant = plant.with_actuator(args.actuator)
    if args.compensate and args.simulation:
        raise ValueError("--compensate is for the rig: the simulation loop has a linear tube")
    controller = args.controller or robot.controller.law
    elements = args.elements if args.elements is not None else robot.rod.elements
    measured = None
    if plant is not None:
        measured = _true_loop_response(robot, plant, controller, elements)
    learning_model = Robot.load(Path(args.learning_model)) if args.learning_model else None
    options = dict(plant=plant, controller=controller, frames=args.frames,
                   learning_model=learning_model,
                   duration=args.duration, ease=args.ease, q_cutoff_hz=args.q_cutoff_hz,
                   measured=measured, elements=min(elements, 10) if args.simulation
                   else elements)
    if args.simulation:
        run = learn_in_simulation(robot, feedforward=True, **options)
    else:
        ticks = rig_samples("spiral", args.duration, robot.sensors.sample_rate_hz)
        announce_work(args, "rig tick", ticks * args.frames,
                      f"{args.frames} frames of rig", elements=elements)
        run = learn_on_rig(robot, compensate=True if args.compensate else None, **options)
    summary = {"robot": robot.name, "plant": plant.name if plant is not None else robot.name,
               "learning_model": args.learning_model or robot.name,
               "nonlinear_tube": robot.actuator.is_nonlinear,
               "compensated": bool(args.compensate),
               **run.summary(), "q_cutoff_hz": args.q_cutoff_hz}
    if args.plot:
        plot_learning([run], args.plot)
        summary["plot"] = str(args.plot)
        record_outputs(args, robot, [args.plot])
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"phrod rig learn: {controller}, {run.where}, {len(run.frames)} frames")
        for frame in run.frames:
            print(f"  frame {frame.frame:3d}  max {frame.max_error_um:.4f} µm "
                  f"({frame.max_error_um / (run.radius * 1e4):.2f} %)  RMS "
                  f"{frame.rms_error_um:.4f} µm")
    return 0


def _true_loop_response(robot: Robot, plant: Robot, controller: str, elements: int):
    """The simulated rig's true closed loop (plant under the robot's controller), linearised:
    its tip per reference on 1 to 500 Hz, the response the check is given as measured."""
    law = controller_named(controller)
    kt, bt = robot.gains_for(controller)
    loop = robot.make_loop(kt, bt, elements=min(elements, 10), feedback=law.feedback,
                           plant_rod=plant.rod_params(), plant_piezo=plant.piezo_params())
    frequencies = np.linspace(0.5, 500.0, 2000)
    return frequencies, tip_transfer(loop, frequencies)
