"""Benchmark: the closed loop of the two FMUs (phrod_controller.fmu, phrod_plant.fmu) in FMPy
against the same loop in C++ (the simulated rig, ``_core.run_fiber_rig``): steps per second
(one step = one controller period T = 1e-4 s, both axes in the FMU loop, one in the rig), the
plant FMU alone stepped by FMPy, and the loop's discretisation error on the 4 µm step (the
plant FMU at max_step = T against T/4, eq. (61) at its default gains, 0.3 s).

    python benchmarks/bench_fmu_loop.py [--smoke]

The FMUs are looked for with phrod.fmu.find_fmu ($PHROD_FMU_DIR, build/dev, ...).
"""

import argparse
import tempfile
import time
from pathlib import Path

import fmpy
import numpy as np

from phrod import _core, controllers
from phrod.fmu import FmuInstance, require_fmu, run_closed_loop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--smoke", action="store_true", help="0.05 s instead of 1 s")
    args = parser.parse_args()
    duration = 0.05 if args.smoke else 1.0
    period = 1e-4
    ticks = round(duration / period)
    options = _core.SpiralOptions()
    options.duration = duration
    options.interpolation = _core.Interpolation.CUBIC
    spiral = _core.Trajectory.spiral(options)
    config = controllers.embedded_config("ida-pbc", latency_periods=0)
    ideal = _core.SensorModel(noise_std=0.0, quantum=0.0, latency_periods=0)
    with tempfile.TemporaryDirectory() as folder:
        controller = fmpy.extract(str(require_fmu("controller")), str(Path(folder) / "c"))
        plant = fmpy.extract(str(require_fmu("plant")), str(Path(folder) / "p"))
        targets = np.asarray(spiral.positions(np.arange(ticks) * period))
        started = time.perf_counter()
        run_closed_loop(controller, plant, config, targets)
        loop_wall = time.perf_counter() - started

        instance = FmuInstance(plant)
        inputs = instance.refs("voltage_x", "voltage_y")
        outputs = instance.refs("tip_x", "tip_y", "tube_x", "tube_y")
        started = time.perf_counter()
        for k in range(ticks):
            instance.fmu.getReal(outputs)
            instance.fmu.setReal(inputs, [10.0, -10.0])
            instance.fmu.doStep(k * period, period)
        plant_wall = time.perf_counter() - started
        instance.close()

        started = time.perf_counter()
        _core.run_fiber_rig(target=spiral, duration=duration, controller=config,
                            tip_sensor=ideal, actuator_sensor=ideal,
                            log_path=str(Path(folder) / "rig.csv"))
        rig_wall = time.perf_counter() - started
        step = np.tile([4e-6, 0.0], (round(min(duration, 0.3) / period), 1))
        coarse = run_closed_loop(controller, plant, config, step)["tip_m"][:, 0]
        fine = run_closed_loop(controller, plant, config, step,
                               plant_parameters={"max_step": period / 4})["tip_m"][:, 0]
    print(f"bench_fmu_loop: the {duration:g} s spiral, {ticks} steps of {period:g} s, n = 20")
    print(f"  two FMUs in FMPy, x and y   {ticks / loop_wall:9.0f} steps/s "
          f"({loop_wall / duration:.2f} s per simulated s)")
    print(f"  plant FMU alone in FMPy     {ticks / plant_wall:9.0f} steps/s")
    print(f"  simulated rig in C++, x     {ticks / rig_wall:9.0f} steps/s "
          f"({rig_wall / duration:.2f} s per simulated s)")
    print(f"  4 um step, {len(step)} steps: max |tip(max_step T) - tip(T/4)| = "
          f"{np.max(np.abs(coarse - fine)) * 1e9:.3g} nm (max tip {np.max(fine) * 1e6:.3g} um)")


if __name__ == "__main__":
    main()
