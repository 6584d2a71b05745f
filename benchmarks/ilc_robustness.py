"""Evaluation: learning from the rig (issue 16) on plants off the model.

The robustness study's Latin hypercube (the fibre's E, damping and length, the tube's K and b,
each within +-20 % of the model; docs/validation.md), few samples. For each sampled plant, on
the simulated rig at 10 kHz with the sensors' noise, quantisation and latency:

1. the frequency-response experiment (multisine, open loop) and the model update (E, damping
   factor, K, b) on it: the fitted first mode against the plant's own eigenvalue;
2. for each law, the convergence check |Q (1 - L T)| < 1 with L the inverse of the updated
   model's loop and T the plant's true loop (linearised), then ``--frames`` frames of the 1 s
   spiral (x axis, ease 0.1) with iterative learning control; frame 0 is today's result (the
   nominal model's shaped reference).

Prints per plant and law the max error / radius at frames 0, 1, 3 and the last, and the median
and worst over the plants; with ``--json FILE`` writes every number; with ``--figure FILE`` the
error against iteration.

    python benchmarks/ilc_robustness.py                      # 8 plants, 10 frames: ~15 min
    python benchmarks/ilc_robustness.py --samples 2 --frames 3 --laws collocated   # smoke
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from phrod import Robot
from phrod.analysis.linearization import tip_transfer
from phrod.controllers import controller_named
from phrod.identification.frequency_response import (
    fit_first_mode,
    measure_frequency_response,
    plant_first_mode,
)
from phrod.identification.model_update import initial_from_mode, robot_with, update_model
from phrod.scenarios.learning import learn_on_rig, plot_learning
from phrod.sweep.engine import latin_hypercube_plan

FACTORS = ("e_factor", "damping_factor", "length_factor", "k_factor", "b_factor")


def plant_of(nominal: Robot, case: dict) -> Robot:
    return robot_with(nominal, {
        "youngs_modulus": nominal.rod.youngs_modulus_pa * case["e_factor"],
        "rod_damping_factor": case["damping_factor"],
        "length": nominal.rod.length_m * case["length_factor"],
        "stiffness": nominal.actuator.stiffness_n_per_m * case["k_factor"],
        "damping": nominal.actuator.damping_n_s_per_m * case["b_factor"]})


def true_loop(nominal: Robot, plant: Robot, law: str, elements: int):
    kt, bt = nominal.gains_for(law)
    loop = nominal.make_loop(kt, bt, elements=elements, feedback=controller_named(law).feedback,
                             plant_rod=plant.rod_params(), plant_piezo=plant.piezo_params())
    frequencies = np.linspace(0.5, 500.0, 2000)
    return loop, (frequencies, tip_transfer(loop, frequencies))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--elements", type=int, default=10)
    parser.add_argument("--q-cutoff-hz", type=float, default=40.0)
    parser.add_argument("--voltage-limit", type=float, default=300.0,
                        help="the rig's +- voltage limit, V (default 300: a stiffer tube needs "
                        "more than the A400DI's 200 V for the spiral; 200 to see it saturate)")
    parser.add_argument("--laws", nargs="+", default=["collocated", "observer", "ida-pbc"])
    parser.add_argument("--json", metavar="FILE")
    parser.add_argument("--figure", metavar="FILE")
    args = parser.parse_args()

    nominal = Robot.preset("fiber")
    cases = latin_hypercube_plan(dict.fromkeys(FACTORS, (0.8, 1.2)), args.samples,
                                 seed=args.seed)
    rows = []
    runs_for_figure = []
    started = time.perf_counter()
    for index, case in enumerate(cases):
        plant = plant_of(nominal, case)
        true_hz, true_damping = plant_first_mode(plant, args.elements)
        clock = time.perf_counter()
        response = measure_frequency_response(plant, robot=nominal, elements=args.elements,
                                              seed=100 + index)
        mode = fit_first_mode(response)
        _, updated = update_model(response, nominal, elements=args.elements,
                                  initial=initial_from_mode(nominal, mode, args.elements))
        identify_s = time.perf_counter() - clock
        updated_hz, _ = plant_first_mode(updated, args.elements)
        row = {"case": {k: float(v) for k, v in case.items()}, "true_first_mode_hz": true_hz,
               "true_damping_ratio": true_damping, "fitted_first_mode_hz": mode.frequency_hz,
               "fitted_damping_ratio": mode.damping_ratio, "updated_first_mode_hz": updated_hz,
               "identify_wall_s": identify_s, "laws": {}}
        print(f"plant {index}: " + ", ".join(f"{k} {v:.3f}" for k, v in case.items()) +
              f"; first mode {true_hz:.3f} Hz (fit {mode.frequency_hz:.3f}, "
              f"{100 * (mode.frequency_hz / true_hz - 1):+.3f} %), damping {true_damping:.4f} "
              f"(fit {mode.damping_ratio:.4f}, "
              f"{100 * (mode.damping_ratio / true_damping - 1):+.2f} %); "
              f"identified in {identify_s:.1f} s", flush=True)
        for law in args.laws:
            loop, measured = true_loop(nominal, plant, law, args.elements)
            if not loop.stability().stable:
                row["laws"][law] = {"status": "unstable plant loop"}
                print(f"  {law:10s} the plant's loop is unstable: not run", flush=True)
                continue
            clock = time.perf_counter()
            try:
                run = learn_on_rig(nominal, plant=plant, controller=law, frames=args.frames,
                                   elements=args.elements, q_cutoff_hz=args.q_cutoff_hz,
                                   learning_model=updated, measured=measured,
                                   seed=1000 + 10 * index,
                                   voltage_limit=args.voltage_limit)
            except ValueError as error:
                row["laws"][law] = {"status": f"refused: {error}"}
                print(f"  {law:10s} refused: {error}", flush=True)
                continue
            fractions = [frame.max_error_um * 1e-6 / run.radius for frame in run.frames]
            row["laws"][law] = {"status": "ran", "max_error_fraction": fractions,
                                "saturated": [f.saturated for f in run.frames],
                                "rms_error_um": [f.rms_error_um for f in run.frames],
                                "check": run.check, "wall_s": time.perf_counter() - clock}
            if index == 0:
                runs_for_figure.append(run)
            print(f"  {law:10s} max error / radius: frame 0 {100 * fractions[0]:.2f} %, 1 "
                  f"{100 * fractions[min(1, len(fractions) - 1)]:.2f} %, last "
                  f"{100 * fractions[-1]:.2f} %"
                  f"{' (saturated)' if run.frames[-1].saturated else ''} (contraction "
                  f"{run.check.get('measured_contraction', float('nan')):.2f}; "
                  f"{time.perf_counter() - clock:.0f} s)", flush=True)
        rows.append(row)
    print(f"\n{args.samples} plants, {args.frames} frames, Q cut-off {args.q_cutoff_hz:g} Hz, "
          f"+-{args.voltage_limit:g} V, "
          f"{time.perf_counter() - started:.0f} s in all")
    frequency_errors = [abs(r["fitted_first_mode_hz"] / r["true_first_mode_hz"] - 1)
                        for r in rows]
    damping_errors = [abs(r["fitted_damping_ratio"] / r["true_damping_ratio"] - 1)
                      for r in rows]
    print(f"first mode fit: worst {100 * max(frequency_errors):.3f} %; damping ratio: worst "
          f"{100 * max(damping_errors):.2f} %")
    print("| law | plants run | frame 0 median, worst | frame 1 | frame 3 | last frame |")
    for law in args.laws:
        ran = [r["laws"][law]["max_error_fraction"] for r in rows
               if r["laws"].get(law, {}).get("status") == "ran"]
        if not ran:
            print(f"| {law} | 0 of {len(rows)} | | | | |")
            continue
        table = np.array(ran)
        cells = []
        for frame in (0, 1, 3, table.shape[1] - 1):
            frame = min(frame, table.shape[1] - 1)
            cells.append(f"{100 * np.median(table[:, frame]):.2f} %, "
                         f"{100 * np.max(table[:, frame]):.2f} %")
        print(f"| {law} | {len(ran)} of {len(rows)} | " + " | ".join(cells) + " |")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(rows, handle, indent=1)
    if args.figure and runs_for_figure:
        plot_learning(runs_for_figure, args.figure,
                      title="ILC of the 1 s spiral on the simulated rig, plant 0 of the "
                      "hypercube (model updated on its measured frequency response)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
