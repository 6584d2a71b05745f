// Benchmark: the steel release of thesis §2.5 with the classic Cosserat dynamics (ref. [8]):
// L 0.4 m, 40 points, dt 2 ms, alpha -0.48, 0.5 N released, 1.5 s (0.05 s with --smoke).
// For each configuration: the real-time factor (simulated time / wall time, best of 3),
// microseconds per step, Newton iterations, shots and Jacobians per step, and the largest tip
// distance over the run from (a) the same discretisation solved to tolerance 1e-12 (the error
// the Newton settings cause) and (b) a fine reference (RK4, 40 points, dt 0.5 ms, alpha -0.45,
// tolerance 1e-9: the discretisation error of the configuration); the last two cases use
// multiple shooting (4 and 8 segments). Asserts nothing about time.
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <exception>
#include <vector>

#include "phrod/rod/cosserat_dynamics.hpp"
#include "phrod/scenarios/cosserat_release.hpp"

namespace {

using Trajectory = Eigen::Matrix<double, Eigen::Dynamic, 3>;

/// Largest |tip - reference tip| over the samples of `tip` (time step dt), the reference
/// sampled at a step that divides dt (every `stride`-th reference sample).
double largest_distance(const Trajectory& tip, const Trajectory& reference, int stride) {
  double worst = 0.0;
  for (Eigen::Index k = 0; k < tip.rows() && k * stride < reference.rows(); ++k) {
    worst = std::max(worst, (tip.row(k) - reference.row(k * stride)).norm());
  }
  return worst;
}

}  // namespace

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
    const Eigen::Vector3d hold(0.5, 0.0, 0.0);
    const int repeats = smoke ? 1 : 3;
    std::printf("bench_cosserat_dynamics: steel release 0.5 N, 40 points, dt 2 ms, alpha -0.48, "
                "%.2f s simulated (best of %d)\n",
                duration, repeats);

    phrod::CosseratDynamicsOptions base;
    base.points = 40;
    base.time_step = 2e-3;
    base.alpha = -0.48;

    // The fine reference: dt / 4 (alpha -0.45: at alpha -0.48 and below, dt 0.5 ms needs the
    // continuation fallback on many steps; see docs).
    Trajectory fine;
    if (!smoke) {
      phrod::CosseratDynamicsOptions options = base;
      options.time_step = 5e-4;
      options.alpha = -0.45;
      options.time_error_fraction = 0.0;
      fine = phrod::simulate_cosserat_release(rod, options, hold, duration).tip_position;
    }

    struct Case {
      const char* name;
      phrod::SpatialScheme scheme;
      double time_error_fraction;
      bool linear_prediction;
      int shooting_segments = 1;
    };
    const Case cases[] = {
        {"rk4, tolerance 1e-9 only, quadratic extrapolation (last session's Newton)",
         phrod::SpatialScheme::kRk4, 0.0, false},
        {"rk4, tolerance 1e-9 only, linear prediction", phrod::SpatialScheme::kRk4, 0.0, true},
        {"rk4, default (linear prediction, time_error_fraction 1e-4)", phrod::SpatialScheme::kRk4,
         1e-4, true},
        {"rk4, time_error_fraction 1e-3", phrod::SpatialScheme::kRk4, 1e-3, true},
        {"midpoint, default Newton", phrod::SpatialScheme::kMidpoint, 1e-4, true},
        {"euler (the published examples' scheme), default Newton", phrod::SpatialScheme::kEuler,
         1e-4, true},
        // Multiple shooting where single shooting suffices: the cost of the larger Newton
        // space (it is needed below dt ~0.5 ms, see docs).
        {"rk4, default Newton, multiple shooting, 4 segments", phrod::SpatialScheme::kRk4, 1e-4,
         true, 4},
        {"rk4, default Newton, multiple shooting, 8 segments", phrod::SpatialScheme::kRk4, 1e-4,
         true, 8},
    };
    for (const Case& c : cases) {
      phrod::CosseratDynamicsOptions options = base;
      options.spatial_scheme = c.scheme;
      options.time_error_fraction = c.time_error_fraction;
      options.linear_prediction = c.linear_prediction;
      options.shooting_segments = c.shooting_segments;
      std::vector<double> walls;
      phrod::CosseratReleaseResult result;
      for (int r = 0; r < repeats; ++r) {
        result = phrod::simulate_cosserat_release(rod, options, hold, duration);
        walls.push_back(result.wall_time_s);
      }
      std::sort(walls.begin(), walls.end());
      const double best_wall = walls.front();
      const double median_wall = walls[walls.size() / 2];
      // The same discretisation, Newton converged to 1e-12 (tolerance only).
      phrod::CosseratDynamicsOptions tight = options;
      tight.tolerance = 1e-12;
      tight.time_error_fraction = 0.0;
      const Trajectory converged =
          phrod::simulate_cosserat_release(rod, tight, hold, duration).tip_position;
      const double steps = static_cast<double>(result.steps);
      std::printf("  %s\n", c.name);
      std::printf("    real-time factor          %.1f x best, %.1f x median\n",
                  duration / best_wall, duration / median_wall);
      std::printf("    microseconds per step     %.1f best, %.1f median\n", 1e6 * best_wall / steps,
                  1e6 * median_wall / steps);
      std::printf("    Newton iterations         %.3f per step\n",
                  static_cast<double>(result.stats.newton_iterations) / steps);
      std::printf("    shots (residuals)         %.3f per step\n",
                  static_cast<double>(result.stats.shots) / steps);
      std::printf("    Jacobian evaluations      %.3f per step\n",
                  static_cast<double>(result.stats.jacobian_evaluations) / steps);
      std::printf("    linear predictions        %ld of %ld steps; continuation retries %ld\n",
                  result.stats.linear_predictions, result.stats.steps, result.stats.retries);
      std::printf("    max |tip - converged|     %.3e m (same discretisation, tolerance 1e-12)\n",
                  largest_distance(result.tip_position, converged, 1));
      if (!smoke) {
        std::printf("    max |tip - fine|          %.3e m (dt 0.5 ms, alpha -0.45 reference)\n",
                    largest_distance(result.tip_position, fine, 4));
      }
    }
  } catch (const std::exception& error) {
    std::fprintf(stderr, "bench_cosserat_dynamics: %s\n", error.what());
    return 1;
  }
  return 0;
}
