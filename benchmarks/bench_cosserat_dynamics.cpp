// Benchmark: the steel release of thesis §2.5 with the classic Cosserat dynamics (ref. [8]):
// L 0.4 m, 40 points, dt 2 ms, alpha -0.48, 0.5 N released, 1.5 s (0.05 s with --smoke).
// Prints the real-time factor (simulated time / wall time), steps, mean Newton iterations per
// step and microseconds per step. Asserts nothing about time.
#include <cstdio>
#include <cstring>
#include <exception>

#include "phrod/cosserat_dynamics.hpp"

int main(int argc, char** argv) {
  bool smoke = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--smoke") == 0) {
      smoke = true;
    } else {
      std::fprintf(stderr, "usage: %s [--smoke]\n", argv[0]);
      return 2;
    }
  }
  try {
    const double duration = smoke ? 0.05 : 1.5;
    const phrod::RodParams rod = phrod::RodParams::steel();
    const int repeats = smoke ? 1 : 3;
    std::printf("bench_cosserat_dynamics: steel release 0.5 N, 40 points, dt 2 ms, alpha -0.48, "
                "%.2f s simulated (best of %d)\n",
                duration, repeats);
    // The default Newton tolerance, and a looser one still far below the time-discretisation
    // error (BDF-alpha: ~1e-3 relative on the tip trajectory at dt = 2 ms).
    struct Case {
      phrod::SpatialScheme scheme;
      const char* name;
      double tolerance;
    };
    const Case cases[] = {{phrod::SpatialScheme::kRk4, "rk4", 1e-9},
                          {phrod::SpatialScheme::kRk4, "rk4", 1e-6},
                          {phrod::SpatialScheme::kMidpoint, "midpoint", 1e-9},
                          {phrod::SpatialScheme::kEuler, "euler", 1e-9},
                          {phrod::SpatialScheme::kEuler, "euler", 1e-6}};
    Eigen::Matrix<double, Eigen::Dynamic, 3> reference;
    for (const Case& c : cases) {
      const double tolerance = c.tolerance;
      phrod::CosseratDynamicsOptions options;
      options.points = 40;
      options.time_step = 2e-3;
      options.alpha = -0.48;
      options.tolerance = tolerance;
      options.spatial_scheme = c.scheme;
      double best_wall = 1e300;
      phrod::CosseratReleaseResult result;
      for (int r = 0; r < repeats; ++r) {
        result = phrod::simulate_cosserat_release(rod, options, Eigen::Vector3d(0.5, 0.0, 0.0),
                                                  duration);
        if (result.wall_time_s < best_wall) best_wall = result.wall_time_s;
      }
      const double steps = static_cast<double>(result.steps);
      if (reference.rows() == 0) reference = result.tip_position;
      std::printf("  %s in s, Newton tolerance %.0e (relative to the force scale)\n", c.name,
                  tolerance);
      std::printf("    steps                     %ld\n", result.steps);
      std::printf("    wall time                 %.4f s\n", best_wall);
      std::printf("    real-time factor          %.1f x\n", duration / best_wall);
      std::printf("    microseconds per step     %.1f\n", 1e6 * best_wall / steps);
      std::printf("    mean Newton iterations    %.3f per step\n",
                  static_cast<double>(result.stats.newton_iterations) / steps);
      std::printf("    shots (residuals)         %.3f per step\n",
                  static_cast<double>(result.stats.shots) / steps);
      std::printf("    Jacobian evaluations      %ld (%.3f per step)\n",
                  result.stats.jacobian_evaluations,
                  static_cast<double>(result.stats.jacobian_evaluations) / steps);
      std::printf("    continuation retries      %ld\n", result.stats.retries);
      std::printf("    tip x at t = 0, end       %.6f m, %.6f m\n", result.tip_position(0, 0),
                  result.tip_position(result.tip_position.rows() - 1, 0));
      std::printf("    max |tip - tip(rk4, 1e-9)|  %.3e m\n",
                  (result.tip_position - reference).rowwise().norm().maxCoeff());
    }
  } catch (const std::exception& error) {
    std::fprintf(stderr, "bench_cosserat_dynamics: %s\n", error.what());
    return 1;
  }
  return 0;
}
