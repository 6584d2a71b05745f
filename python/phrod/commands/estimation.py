"""``phrod rig estimate`` (issue 16): the on-line estimator of the first bending mode and the
tube's static gain, run beside the embedded controller on the simulated rig."""

from __future__ import annotations

import argparse
import json
import sys

from ..controllers import CONTROLLERS
from ..identification.mode_estimation import (
    DEFAULT_TOLERANCES,
    estimate_on_rig,
    plot_estimation,
    updated_robot,
)
from ..identification.model_update import robot_with
from ..io import atomic_write_text
from .common import (
    add_output_arguments,
    add_robot_arguments,
    announce_work,
    load_robot,
    output_file,
    record_outputs,
)
from .learning import load_plant


def register_estimation(kinds) -> None:
    estimate = kinds.add_parser(
        "estimate", help="estimate the first mode and the tube's gain on line, beside the "
        "controller",
        description="Run the embedded controller on the simulated rig with a small multisine "
        "on the reference and the on-line estimator beside it (recursive least squares on the "
        "decimated voltage, tube and tip signals; control/mode_estimator.hpp): print the first "
        "mode's frequency and damping ratio and the tube's static gain with their standard "
        "errors, against the true plant's own linearisation, and the time each settles within "
        "its tolerance. --drift-e-percent makes the plant drift in steps (the rig cannot change "
        "a plant within a run: one run per step, the estimator carried over).")
    add_robot_arguments(estimate)
    estimate.add_argument("--plant", metavar="FILE", default=None,
                          help="the true plant the rig simulates (default: the robot)")
    estimate.add_argument("--controller", choices=sorted(CONTROLLERS), default="observer",
                          help="the embedded law (default: observer)")
    estimate.add_argument("--duration", type=float, default=4.0,
                          help="s of rig per plant (default 4)")
    estimate.add_argument("--amplitude-um", type=float, default=2.0,
                          help="the multisine's peak on the reference, µm (default 2; 0: none)")
    estimate.add_argument("--band-hz", nargs=2, type=float, default=(5.0, 60.0),
                          metavar=("LOW", "HIGH"), help="its lines, Hz (default 5 60)")
    estimate.add_argument("--elements", type=int, default=None,
                          help="rod elements (default: the robot's)")
    estimate.add_argument("--drift-e-percent", nargs="+", type=float, default=None,
                          metavar="PCT", help="further plants: the plant's fibre E changed by "
                          "each percentage in turn (one rig run each)")
    estimate.add_argument("--update-model", type=output_file, metavar="OUT.toml",
                          help="write the model updated from the final estimate (a robot file)")
    add_output_arguments(estimate, plot="estimates against time with the truth (PNG)")
    estimate.set_defaults(handler=run_estimate)


def run_estimate(args: argparse.Namespace) -> int:
    robot = load_robot(args)
    plant = load_plant(args) or robot
    elements = args.elements if args.elements is not None else min(robot.rod.elements, 10)
    plants = [plant]
    for percent in args.drift_e_percent or []:
        plants.append(robot_with(plant, {"youngs_modulus": plant.rod.youngs_modulus_pa *
                                         (1.0 + percent / 100.0)}))
    announce_work(args, "rig tick", len(plants) * args.duration * robot.sensors.sample_rate_hz,
                  f"{len(plants) * args.duration:g} s of rig", elements=elements)
    run = estimate_on_rig(robot, plant=plants, controller=args.controller,
                          duration=args.duration, amplitude_um=args.amplitude_um,
                          band_hz=args.band_hz, elements=elements,
                          excitation=args.amplitude_um > 0)
    summary = {"robot": robot.name, "plant": plant.name if args.plant else robot.name,
               "elements": elements, "duration_s": args.duration,
               "amplitude_um": args.amplitude_um, **run.summary(DEFAULT_TOLERANCES)}
    outputs = []
    refusal = run.refusal()
    if refusal is not None and args.update_model:
        print(f"phrod rig estimate: --update-model {args.update_model} refused: {refusal}",
              file=sys.stderr)
        return 1
    if args.update_model:
        updated = updated_robot(robot, run.final, elements)
        atomic_write_text(args.update_model,
                          "# Updated from the on-line estimate (phrod rig estimate)\n\n" +
                          updated.to_toml())
        outputs.append(args.update_model)
        summary["robot_file"] = str(args.update_model)
    if args.plot:
        plot_estimation(run, args.plot)
        outputs.append(args.plot)
        summary["plot"] = str(args.plot)
    record_outputs(args, robot, outputs, integrator={"plant": "fiber rig, closed loop",
                                                     "elements": elements})
    if args.json:
        print(json.dumps(summary))
        return 0
    truth = summary["truth"][-1]
    errors = summary["relative_errors"]
    settled = summary["convergence_time_s"]
    print(f"phrod rig estimate ({args.controller} law, {len(plants)} plant(s) x "
          f"{args.duration:g} s; {summary['mode_updates']} mode and {summary['tube_updates']} "
          "tube updates)")
    rows = (("first mode", "first_mode_hz", "Hz", 1.0),
            ("damping ratio", "first_mode_damping_ratio", "", 1.0),
            ("static gain", "static_gain_um_per_v", "µm/V", 1.0))
    for label, key, unit, _ in rows:
        error_key = key + "_standard_error"
        name = "static_gain_m_per_v" if key == "static_gain_um_per_v" else key
        when = settled[name]
        print(f"  {label:14s} {summary[key]:.5g} +- {summary[error_key]:.2g} {unit} (true "
              f"{truth[key]:.5g}, {100 * errors[name]:+.2f} %; model {summary['prior'][key]:.5g};"
              f" within {100 * DEFAULT_TOLERANCES[name]:g} % from "
              + ("never" if when is None else f"{when:.2f} s") + ")")
    if refusal is not None:
        print(f"  NOT TRUSTED: {refusal}")
    if args.update_model:
        print(f"  written        {args.update_model}")
    return 0
