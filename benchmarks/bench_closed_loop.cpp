// Benchmark: the closed-loop spiral scan (fibre, n = 20, both axes, IDA-PBC with the default
// stable gains Kt = 1 N/m, bt = 0.1 N s/m, thesis spiral to [0, 10] µm in 3 turns over 30 s with
// cubic interpolation, 2 s hold), rtol 1e-6, with Radau IIA (the scans' default) and CVODE.
// Prints the real-time factor and the solver statistics, and the linearisation + eigenvalue
// time of `phrod stability`; then the same for the observer law (collocated Kt = 50, bt = 1 +
// active damping g = 50 1/s, 8 more states) on a 1 s spiral.
//
// Each spiral run also prints its accuracy: the largest distance of its tip from the tip of a
// reference run (Radau IIA at rtol 1e-10, step cap 1 ms) over the whole run.
//
//   bench_closed_loop [--smoke]
//   bench_closed_loop --only radau|cvode [--reference]   one spiral run (for profiling)
#include <chrono>
#include <cstdio>
#include <cstring>
#include <optional>
#include <string>

#include <cmath>

#include "phrod/loop/closed_loop.hpp"

namespace {

// The tip (x, y) at the outputs of a spiral run, m.
Eigen::MatrixXd spiral_tip(const phrod::ClosedLoop& loop, const phrod::SpiralOptions& spiral,
                           double duration, const phrod::IntegratorOptions& integrator,
                           phrod::ClosedLoopResult* result = nullptr) {
  phrod::ClosedLoopResult run = phrod::simulate_closed_loop(loop, phrod::Trajectory::spiral(spiral),
                                                            duration, 1e-3, integrator);
  Eigen::MatrixXd tip = run.tip;
  if (result != nullptr) *result = std::move(run);
  return tip;
}

void print_run(const phrod::ClosedLoopResult& run, double duration, double spiral_duration,
               const std::optional<Eigen::MatrixXd>& reference, const char* method) {
  double max_error = 0.0;
  for (Eigen::Index k = 0; k < run.time.size(); ++k) {
    if (run.time[k] <= spiral_duration) {
      max_error = std::max(max_error, (run.tip.row(k) - run.target.row(k)).norm());
    }
  }
  double deviation = std::nan("");
  if (reference && reference->rows() == run.tip.rows()) {
    deviation = (run.tip - *reference).rowwise().norm().maxCoeff();
  }
  std::printf("  %-6s wall %.3f s for %.1f s simulated: real-time factor %.1f (aim >= 200)\n",
              method, run.wall_time_s, duration, duration / run.wall_time_s);
  std::printf("         steps %ld, rhs %ld, Jacobians %ld, linear setups %ld, Newton %ld, "
              "error-test failures %ld; max tracking error %.3f um; max distance from the "
              "reference tip %.2e um\n",
              run.stats.steps, run.stats.rhs_evaluations, run.stats.jacobian_evaluations,
              run.stats.linear_setups, run.stats.nonlinear_iterations,
              run.stats.error_test_failures, max_error * 1e6, deviation * 1e6);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  bool smoke = false, with_reference = false;
  const char* only = nullptr;
  for (int i = 1; i < argc; ++i) {
    smoke = smoke || std::strcmp(argv[i], "--smoke") == 0;
    with_reference = with_reference || std::strcmp(argv[i], "--reference") == 0;
    if (std::strcmp(argv[i], "--only") == 0 && i + 1 < argc) only = argv[i + 1];
  }
  phrod::ClosedLoopOptions options;
  options.elements = smoke ? 6 : 20;
  options.gains.Kt.setConstant(1.0);
  options.gains.bt.setConstant(0.1);
  const phrod::ClosedLoop loop(phrod::RodParams::fiber(), options);
  phrod::SpiralOptions spiral;
  spiral.duration = smoke ? 1.0 : 30.0;
  spiral.interpolation = phrod::Interpolation::kCubic;
  const double duration = spiral.duration + (smoke ? 0.1 : 2.0);
  std::printf("bench_closed_loop: fibre n = %d, spiral %.0f s + hold, rtol 1e-6\n",
              options.elements, spiral.duration);
  if (only == nullptr) {
    const auto start = std::chrono::steady_clock::now();
    const phrod::StabilityReport report = loop.stability();
    const double eigen_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("  stability (linearise + %d-state eigenvalues) %.3f s: max real part %.3e "
                "1/s\n",
                loop.state_size(), eigen_seconds, report.max_real_part);
  }
  phrod::IntegratorOptions integrator;
  integrator.rtol = 1e-6;
  std::optional<Eigen::MatrixXd> reference;
  if (only == nullptr || with_reference) {
    phrod::IntegratorOptions tight;
    tight.method = phrod::IntegratorMethod::kRadau;
    tight.rtol = 1e-10;
    tight.max_step = 1e-3;
    reference = spiral_tip(loop, spiral, duration, tight);
  }
  for (phrod::IntegratorMethod method :
       {phrod::IntegratorMethod::kRadau, phrod::IntegratorMethod::kCvode}) {
    if (only != nullptr && phrod::integrator_method_name(method) != only) continue;
    integrator.method = method;
    // Radau's step capped at 1/6 of the first mode's period, as the scans do (docs/model.md).
    integrator.max_step = method == phrod::IntegratorMethod::kRadau ? 5e-3 : 0.0;
    phrod::ClosedLoopResult run;
    spiral_tip(loop, spiral, duration, integrator, &run);
    print_run(run, duration, spiral.duration, reference,
              phrod::integrator_method_name(method).c_str());
  }
  if (only != nullptr) return 0;

  phrod::ClosedLoopOptions observed = options;
  observed.feedback = phrod::Feedback::kObserver;
  observed.gains.Kt.setConstant(50.0);
  observed.gains.bt.setConstant(1.0);
  const auto built = std::chrono::steady_clock::now();
  const phrod::ClosedLoop observer_loop(phrod::RodParams::fiber(), observed);
  const double build_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - built).count();
  phrod::SpiralOptions fast = spiral;
  fast.duration = 1.0;
  for (phrod::IntegratorMethod method :
       {phrod::IntegratorMethod::kRadau, phrod::IntegratorMethod::kCvode}) {
    integrator.method = method;
    integrator.max_step = method == phrod::IntegratorMethod::kRadau ? 5e-3 : 0.0;
    const phrod::ClosedLoopResult observer_run = phrod::simulate_closed_loop(
        observer_loop, phrod::Trajectory::spiral(fast), fast.duration + 0.3, 1e-3, integrator);
    std::printf("  observer law, %-6s model reduction + CARE %.3f s; 1.3 s simulated in %.3f s "
                "(real-time factor %.1f), %ld steps\n",
                phrod::integrator_method_name(method).c_str(), build_seconds,
                observer_run.wall_time_s, 1.3 / observer_run.wall_time_s, observer_run.stats.steps);
  }
  return 0;
}
