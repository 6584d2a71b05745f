"""Benchmark: a 400-case (Kt, bt) stability map with 1 and 2 local worker processes, and the
sweep's overhead per case against calling the scenario directly.

    python benchmarks/bench_sweep.py [--smoke]
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from phrod import sweep
from phrod.sweep import scenarios


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--smoke", action="store_true", help="a 4-case map")
    args = parser.parse_args()
    side = 2 if args.smoke else 20
    cases = sweep.grid_plan(kt=np.geomspace(0.1, 1000, side), bt=np.geomspace(0.01, 100, side))
    for case in cases:
        case["elements"] = 6 if args.smoke else 10
    # The direct cost from an even sample of the plan (stable points cost more: their settling
    # time is computed too).
    sample = cases[:: max(1, len(cases) // 20)]
    started = time.perf_counter()
    for case in sample:
        scenarios.stability_point(case)
    direct = (time.perf_counter() - started) / len(sample)
    print(f"bench_sweep: {len(cases)}-case stability map, n = {cases[0]['elements']}")
    print(f"  direct call          {direct * 1e3:8.1f} ms per case")
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as folder:
            started = time.perf_counter()
            sweep.run_sweep(scenarios.stability_point, cases, Path(folder) / "map.csv",
                            workers=workers, progress=False)
            wall = time.perf_counter() - started
        per_case = wall / len(cases)
        print(f"  {workers} worker(s)         {wall:8.2f} s total, {per_case * 1e3:8.1f} ms per "
              f"case, overhead {(per_case * workers - direct) * 1e3:+7.1f} ms per case-worker")


if __name__ == "__main__":
    main()
