// Benchmark: the simulated rig at 10 kHz around the port-Hamiltonian fibre (n = 20) on the
// tube, the embedded controller in the loop (4 µm setpoint, default stable gains). Prints the
// real-time factor (aim >= 1) and the loop's overruns.
//
//   bench_rig [--smoke]
#include <chrono>
#include <cstdio>
#include <cstring>

#include "phrod/rig/fiber_plant.hpp"

int main(int argc, char** argv) {
  bool smoke = false;
  for (int i = 1; i < argc; ++i) smoke = smoke || std::strcmp(argv[i], "--smoke") == 0;
  const int elements = smoke ? 6 : 20;
  phrod::FiberRigPlant plant(phrod::RodParams::fiber(), phrod::PiezoParams::pt230_94(), elements,
                             1e-4);
  phrod::RigRunOptions options;
  options.duration = smoke ? 0.02 : 2.0;
  options.controller.Kt = 1.0;
  options.controller.bt = 0.1;
  options.log_path = smoke ? "bench_rig_smoke.csv" : "bench_rig.csv";
  const auto start = std::chrono::steady_clock::now();
  const phrod::LoopStatistics stats = phrod::run_simulated_rig(
      plant, phrod::Trajectory::setpoint(Eigen::Vector2d(4e-6, 0.0)), options);
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("bench_rig: fibre n = %d, 10 kHz, %.2f s simulated\n", elements, options.duration);
  std::printf("  wall %.3f s: real-time factor %.2f (aim >= 1), %.1f us per tick\n", wall,
              options.duration / wall, 1e6 * wall / stats.ticks);
  std::printf("  ticks %ld, overruns %ld, final tip %.4f um\n", stats.ticks, stats.overruns,
              plant.tip_position() * 1e6);
  std::remove(options.log_path.c_str());
  return 0;
}
