// Benchmark: shooting-method statics of the steel rod (thesis Tables 3/4) under a 5 N tip
// force with 100 points, cold start (rigid-rod guess) and warm start (the previous solution,
// after a 0.1 % load change, as a load sweep or a time-stepping caller sees it).
//
//   bench_statics [--smoke] [--repeats N]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "phrod/rod/statics.hpp"

namespace {

double median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  return values[values.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 200;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--smoke") == 0) repeats = 3;
    if (std::strcmp(argv[i], "--repeats") == 0 && i + 1 < argc) repeats = std::atoi(argv[++i]);
  }
  using Clock = std::chrono::steady_clock;
  phrod::StaticsSolver solver(phrod::RodParams::steel(), phrod::StaticsOptions{100});
  phrod::StaticsLoads loads;
  loads.tip_force = Eigen::Vector3d(5.0, 0.0, 0.0);

  std::vector<double> cold_ms, warm_ms;
  int cold_iterations = 0, warm_iterations = 0;
  double tip_x = 0.0;
  for (int repeat = 0; repeat < repeats; ++repeat) {
    loads.tip_force.x() = 5.0;
    auto start = Clock::now();
    const phrod::StaticsSolution cold = solver.solve(loads, phrod::BasePose{}, false);
    cold_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - start).count());
    cold_iterations = cold.iterations;
    loads.tip_force.x() = 5.005;
    start = Clock::now();
    const phrod::StaticsSolution warm = solver.solve(loads, phrod::BasePose{}, true);
    warm_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - start).count());
    warm_iterations = warm.iterations;
    tip_x = cold.tip_position().x();
  }
  std::printf("bench_statics: steel rod, 5 N tip force, 100 points, %d repeats\n", repeats);
  std::printf("  tip x                 %.9f m\n", tip_x);
  std::printf("  cold start  median %8.3f ms  min %8.3f ms  (%d Newton iterations)\n",
              median(cold_ms), *std::min_element(cold_ms.begin(), cold_ms.end()), cold_iterations);
  std::printf("  warm start  median %8.3f ms  min %8.3f ms  (%d Newton iterations)\n",
              median(warm_ms), *std::min_element(warm_ms.begin(), warm_ms.end()), warm_iterations);
  return 0;
}
