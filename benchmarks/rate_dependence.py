"""Evaluation: where the rate-independent tube models stop fitting (issue 15).

Records from ``phrod synth piezo`` (the simulated rig, open loop: the tube sensor's noise and
quantisation, one period of latency, 10 kHz) of 180 V triangles at 1, 5, 10, 20, 50, 100 and
200 Hz on six tubes: the PT230-class PI operator alone and with the dielectric relaxation on
(fraction 0.05, tau 1 ms or 5 ms; docs/model.md); the Bouc-Wen element alone and with the same
relaxations. On each tube the rate-independent models, the PI operator (``--model hysteresis``,
8 plays) and the Bouc-Wen element (``--model bouc-wen``), are fitted at 1 Hz (180 V and 90 V
triangles) behind the robot's linear tube, then scored on each rate (validation nrmse: the
record's offset, drift and initial tube state fitted, nothing else) and on its noiseless twin
(the same synth with ideal sensors: no noise, no quantisation; the model's own error). The
noise floor is each record's nrmse against its noiseless twin. A model "stops fitting" at
the first rate where its own error exceeds the floor (the sensor would see it). A third model,
PI with creep terms from 1 ms (a linear relaxation: rate-dependent), fitted on the 1 Hz
records and a 20 Hz one, checks whether linear dynamics restore the fit. Prints the table;
``--figure FILE`` draws it.

    python benchmarks/rate_dependence.py                    # ~3 min on 2 cores
    python benchmarks/rate_dependence.py --figure docs/figures/rate_dependence.png
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path

import numpy as np

from phrod import Robot, identification
from phrod.cli import main as phrod_main
from phrod.records import read_record

RATES_HZ = (1.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0)
AMPLITUDE_V = 180.0
PI_TABLE = """[actuator.hysteresis]
thresholds_v = [0.0, 25.0, 50.0, 75.0, 100.0, 125.0, 150.0, 175.0]
weights = [0.6654, 0.151, 0.1082, 0.07755, 0.05557, 0.03981, 0.02853, 0.02044]
"""
BOUC_WEN_TABLE = """[actuator.hysteresis]
thresholds_v = [0.0]
weights = [1.174]
[actuator.bouc_wen]
a = 0.352
beta = 0.00511
gamma = 0.00255
"""
#: The rate-dependent model of the check: creep terms one per decade over this range, s.
FAST_CREEP_S = (1e-3, 1.0)
FAST_LABEL = "PI+creep*"


def relaxation_table(time_constant_s: float) -> str:
    return ("[actuator.dielectric_relaxation]\nfraction = 0.05\n"
            f"time_constant_s = {time_constant_s!r}\n")


TUBES = {"PI": PI_TABLE, "PI + relax. 1 ms": PI_TABLE + relaxation_table(1e-3),
         "PI + relax. 5 ms": PI_TABLE + relaxation_table(5e-3),
         "Bouc-Wen": BOUC_WEN_TABLE,
         "Bouc-Wen + relax. 1 ms": BOUC_WEN_TABLE + relaxation_table(1e-3),
         "Bouc-Wen + relax. 5 ms": BOUC_WEN_TABLE + relaxation_table(5e-3)}


def synth(folder: Path, actuator: Path, name: str, amplitude: float, frequency: float,
          seed: int, robot=None) -> Path:
    out = folder / f"{name}.csv"
    duration = max(2.0 / frequency, 0.05)
    argv = ["synth", "piezo", "--actuator", str(actuator), "--waveform", "triangle",
            "--amplitude-v", str(amplitude), "--frequency-hz", str(frequency),
            "--duration", str(duration), "--seed", str(seed), "--out", str(out)]
    if robot is not None:
        argv += ["--robot", str(robot)]
    with contextlib.redirect_stdout(io.StringIO()):
        if phrod_main(argv) != 0:
            raise RuntimeError(f"phrod synth piezo failed: {' '.join(argv)}")
    return out


def floor(noisy, clean) -> float:
    error = noisy.displacement - clean.displacement
    return float(np.sqrt(np.mean(error ** 2)) / np.ptp(noisy.displacement))


def study(folder: Path) -> dict:
    # The noiseless twin: the fibre robot's sensors without noise and quantisation.
    ideal = folder / "ideal_sensors.toml"
    ideal.write_text(Robot.preset("fiber").updated(
        {"sensors": {"noise_std_m": 0.0, "quantum_m": 0.0}}).to_toml())
    results = {}
    for index, (tube, table) in enumerate(TUBES.items()):
        actuator = folder / f"tube{index}.toml"
        actuator.write_text(table)
        fits = [read_record(synth(folder, actuator, f"t{index}_fit_{a:g}", a, 1.0, 100 + k))
                for k, a in enumerate((AMPLITUDE_V, 90.0))]
        # The rate-dependent check: PI + creep terms from 1 ms (a linear relaxation), fitted
        # on the 1 Hz records and one at 20 Hz.
        fast = read_record(synth(folder, actuator, f"t{index}_fit_fast", AMPLITUDE_V, 20.0, 150))
        rates, cleans, floors = [], [], {}
        for k, rate in enumerate(RATES_HZ):
            name = f"t{index}_rate_{rate:g}"
            noisy = read_record(synth(folder, actuator, name, AMPLITUDE_V, rate, 200 + k))
            clean = read_record(synth(folder, actuator, name + "_clean", AMPLITUDE_V, rate,
                                      200 + k, robot=ideal))
            rates.append(noisy)
            cleans.append(clean)
            floors[rate] = floor(noisy, clean)
        started = time.perf_counter()
        pi = identification.fit_piezo_hysteresis(fits, model="hysteresis")
        pi_time = time.perf_counter() - started
        started = time.perf_counter()
        bouc_wen = identification.fit_piezo_bouc_wen(fits)
        bw_time = time.perf_counter() - started
        relaxing = identification.fit_piezo_hysteresis(
            [*fits, fast], model="hysteresis+creep", creep_time_range=FAST_CREEP_S)
        scores, errors = {}, {}
        for label, result in (("PI", pi), ("Bouc-Wen", bouc_wen), (FAST_LABEL, relaxing)):
            by_source = identification.rate_dependence(result, rates)
            scores[label] = {rate: by_source[record.source]["nrmse"]
                             for rate, record in zip(RATES_HZ, rates)}
            # The model's own error: scored on the noiseless record (quantisation only).
            by_source = identification.rate_dependence(result, cleans)
            errors[label] = {rate: by_source[record.source]["nrmse"]
                             for rate, record in zip(RATES_HZ, cleans)}
        results[tube] = {"floor": floors, "scores": scores, "errors": errors,
                         "fit_nrmse": {"PI": max(pi.nrmse.values()),
                                       "Bouc-Wen": max(bouc_wen.nrmse.values())},
                         "fit_time_s": {"PI": pi_time, "Bouc-Wen": bw_time},
                         "bouc_wen": {name: (bouc_wen.parameters[name],
                                             bouc_wen.standard_errors[name])
                                      for name in bouc_wen.names}}
    return results


def stops_at(errors: dict, floors: dict) -> str:
    """The first rate at which the model's own error exceeds the record's noise (the sensor
    would see it); "never fits" when that is already so at the fitting rate."""
    for rate in RATES_HZ:
        if errors[rate] > floors[rate]:
            return "never fits (the model's form)" if rate == RATES_HZ[0] else f"{rate:g} Hz"
    return "-"


NOTE = (f"{FAST_LABEL}: PI (8 plays) + creep terms at 1, 10, 100, 1000 ms (a linear relaxation), "
        "fitted at 1 Hz (180 V, 90 V) and 20 Hz (180 V)")


def report(results: dict) -> None:
    print("models fitted at 1 Hz (180 V + 90 V triangles), scored on 180 V triangles at each "
          "rate (nrmse of the stroke range): 'nrmse' on the noisy record (validation), "
          "'error' on its noiseless twin (the model's own error); floor = the noise alone; "
          + NOTE)
    header = f"{'tube':22s} {'model':16s} " + " ".join(f"{rate:>8g}" for rate in RATES_HZ)
    print(header + "   model error > floor from")
    for tube, data in results.items():
        print(f"{tube:22s} {'floor':16s} "
              + " ".join(f"{data['floor'][rate]:8.2e}" for rate in RATES_HZ))
        for model in data["scores"]:
            print(f"{'':22s} {model + ' nrmse':16s} "
                  + " ".join(f"{data['scores'][model][rate]:8.2e}" for rate in RATES_HZ))
            print(f"{'':22s} {model + ' error':16s} "
                  + " ".join(f"{data['errors'][model][rate]:8.2e}" for rate in RATES_HZ)
                  + f"   {stops_at(data['errors'][model], data['floor'])}")
        print(f"{'':22s} fit nrmse at 1 Hz: PI {data['fit_nrmse']['PI']:.2e}, Bouc-Wen "
              f"{data['fit_nrmse']['Bouc-Wen']:.2e}; fit time PI {data['fit_time_s']['PI']:.2f} "
              f"s, Bouc-Wen {data['fit_time_s']['Bouc-Wen']:.2f} s")
        print(f"{'':22s} Bouc-Wen fit: " + ", ".join(
            f"{name} {value:.5g} +- {error:.2g}"
            for name, (value, error) in data["bouc_wen"].items()))


def figure(results: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True, constrained_layout=True)
    for axis, family in zip(axes, ("PI", "Bouc-Wen")):
        tubes = [tube for tube in results if tube.split(" +")[0] == family]
        for colour, tube in zip(("C0", "C1", "C3"), tubes):
            data = results[tube]
            for marker, model, style in (("o", "PI", "-"), ("s", "Bouc-Wen", "--"),
                                         ("^", FAST_LABEL, "-.")):
                axis.loglog(RATES_HZ, [data["errors"][model][r] for r in RATES_HZ],
                            marker=marker, color=colour, linestyle=style, markersize=4,
                            label=f"{model} model, tube {tube}")
            axis.loglog(RATES_HZ, [data["floor"][r] for r in RATES_HZ], ":", color=colour,
                        label=f"noise floor, tube {tube}")
        axis.set_xlabel("triangle rate (Hz)")
        axis.set_title(f"tubes with {family} hysteresis; PI and Bouc-Wen fitted at 1 Hz",
                       fontsize=9)
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=5.5, ncol=2)
    axes[0].set_ylabel("NRMSE on the noiseless record (of the stroke range)")
    fig.suptitle("Rate dependence: where the rate-independent hysteresis models stop fitting\n"
                 + NOTE, fontsize=10)
    fig.savefig(path, dpi=120)
    print(f"figure -> {path}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figure", metavar="FILE", default=None)
    args = parser.parse_args(argv)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as scratch:
        results = study(Path(scratch))
    report(results)
    if args.figure:
        figure(results, args.figure)
    print(f"total {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
