// Benchmark: the fibre release of thesis Figs. 22/23 (tip force -1.6396 µN, Table 6 damping,
// 1.5 s) with the port-Hamiltonian rod, rtol 1e-6, for n = 10, 20, 40, 80, 160, with each
// integrator. Prints the real-time factor, the cost per simulated second, the solver
// statistics and the accuracy each run bought: the RMS of the tip's x error over the run
// against a reference computed with Radau IIA at rtol 1e-10 on the same grid, relative to the
// initial deflection. Asserts nothing about time.
//   bench_phs_rod            full table (CVODE, Radau and midpoint at every n, IDA at n <= 40,
//                            and Radau at rtol 1e-4 for n = 20: CVODE's accuracy at 1e-6)
//   bench_phs_rod --smoke    n = 10, 0.05 s, every integrator (well under a second)
//   bench_phs_rod --orders   CVODE with max_order 1..5 at n = 20 over 0.3 s
//   bench_phs_rod --only METHOD N [RTOL] [--reference] [--klu] [--full-newton]   one run (for
//                            profiling and tolerance studies), with the accuracy against the
//                            reference on request; --klu: KLU instead of the default linear
//                            solver (for Radau the banded LU); --full-newton: Radau's Newton
//                            matrices on the whole Jacobian, not the decoupled planes
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <optional>
#include <string>
#include <vector>

#include "phrod/rod/phs_rod.hpp"

namespace {

// --full-newton: Radau IIA's Newton matrices on the full Jacobian pattern (not the rod's
// decoupled planar subsystems).
bool full_newton_matrices = false;

phrod::PhsReleaseOptions release_options(
    int n, double duration, phrod::IntegratorMethod method, double rtol, int max_order,
    long max_steps, phrod::LinearSolverKind solver = phrod::LinearSolverKind::kAuto) {
  phrod::PhsReleaseOptions options;
  options.tip_force = Eigen::Vector3d(-1.6396e-6, 0.0, 0.0);
  options.elements = n;
  options.duration = duration;
  options.output_dt = 1e-3;
  options.integrator.method = method;
  options.integrator.rtol = rtol;
  options.integrator.max_order = max_order;
  options.integrator.max_steps = max_steps;
  options.integrator.linear_solver = solver;
  options.integrator.decoupled_newton = !full_newton_matrices;
  return options;
}

// Tip x of the reference run (Radau IIA, rtol 1e-10).
std::optional<Eigen::VectorXd> reference_tip(int n, double duration) {
  try {
    const phrod::PhsReleaseResult r = phrod::simulate_phs_release(
        phrod::RodParams::fiber(),
        release_options(n, duration, phrod::IntegratorMethod::kRadau, 1e-10, 2, 3000000));
    return Eigen::VectorXd(r.tip_position.col(0));
  } catch (const std::exception& error) {
    std::printf("reference n=%d FAILED: %s\n", n, error.what());
    return std::nullopt;
  }
}

void run(int n, double duration, phrod::IntegratorMethod method, int max_order,
         const std::optional<Eigen::VectorXd>& reference, long max_steps = 3000000,
         double rtol = 1e-6, phrod::LinearSolverKind solver = phrod::LinearSolverKind::kAuto) {
  // Radau's automatic choice on the rod is the banded LU; the other methods use KLU.
  std::string name = phrod::integrator_method_name(method);
  if (method == phrod::IntegratorMethod::kRadau) {
    name += solver == phrod::LinearSolverKind::kKlu ? "/klu" : "/band";
  }
  try {
    const phrod::PhsReleaseResult r = phrod::simulate_phs_release(
        phrod::RodParams::fiber(),
        release_options(n, duration, method, rtol, max_order, max_steps, solver));
    const phrod::IntegratorStats& s = r.stats;
    double error = std::nan("");
    if (reference && reference->size() == r.tip_position.rows()) {
      const Eigen::VectorXd difference = r.tip_position.col(0) - *reference;
      error = std::sqrt(difference.squaredNorm() / difference.size()) / std::abs((*reference)[0]);
    }
    std::printf("%-10s n=%4d  rtol %.0e  wall %8.4f s  RTF %8.2f  wall/sim-s/n %8.2e  steps %7ld  "
                "rhs %7ld  "
                "jac %5ld  setups %5ld  newton %7ld  ncf %3ld  etf %4ld  h_last %.2e  "
                "fallbacks %ld  tip error (RMS/amplitude) %.2e  balance %.1e\n",
                name.c_str(), n, rtol, r.wall_time_s, duration / r.wall_time_s,
                r.wall_time_s / duration / n, s.steps, s.rhs_evaluations, s.jacobian_evaluations,
                s.linear_setups, s.nonlinear_iterations, s.nonlinear_convergence_failures,
                s.error_test_failures, s.last_step, s.newton_matrix_fallbacks, error,
                r.energy_balance_residual);
  } catch (const std::exception& error) {
    std::printf("%-10s n=%4d ord<=%d  FAILED: %s\n", name.c_str(), n, max_order, error.what());
  }
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  using phrod::IntegratorMethod;
  const bool smoke = argc > 1 && std::strcmp(argv[1], "--smoke") == 0;
  const bool orders = argc > 1 && std::strcmp(argv[1], "--orders") == 0;
  std::printf("PHS rod, fibre release (-1.6396 uN, Table 6 damping), rtol 1e-6, "
              "energy-scaled atol; CVODE and IDA capped at BDF order 2\n");
  if (smoke) {
    const auto reference = reference_tip(10, 0.05);
    for (IntegratorMethod m : {IntegratorMethod::kCvode, IntegratorMethod::kIda,
                               IntegratorMethod::kImplicitMidpoint, IntegratorMethod::kRadau})
      run(10, 0.05, m, 2, reference);
    return 0;
  }
  if (argc > 3 && std::strcmp(argv[1], "--only") == 0) {
    const int n = std::atoi(argv[3]);
    const double rtol = argc > 4 && argv[4][0] != '-' ? std::atof(argv[4]) : 1e-6;
    bool with_reference = false, klu = false;
    for (int i = 4; i < argc; ++i) {
      with_reference = with_reference || std::strcmp(argv[i], "--reference") == 0;
      klu = klu || std::strcmp(argv[i], "--klu") == 0;
      full_newton_matrices = full_newton_matrices || std::strcmp(argv[i], "--full-newton") == 0;
    }
    run(n, 1.5, phrod::parse_integrator_method(argv[2]), 2,
        with_reference ? reference_tip(n, 1.5) : std::nullopt, 3000000, rtol,
        klu ? phrod::LinearSolverKind::kKlu : phrod::LinearSolverKind::kAuto);
    return 0;
  }
  if (orders) {
    // Orders 3-5 are expected to fail: their step collapses to ~1e-8 s (budget 2e5 steps).
    for (int order = 1; order <= 5; ++order)
      run(20, 0.3, IntegratorMethod::kCvode, order, std::nullopt, 200000);
    return 0;
  }
  for (int n : {10, 20, 40, 80, 160}) {
    const auto reference = n <= 80 ? reference_tip(n, 1.5) : std::nullopt;
    run(n, 1.5, IntegratorMethod::kRadau, 2, reference);
    run(n, 1.5, IntegratorMethod::kRadau, 2, reference, 3000000, 1e-6,
        phrod::LinearSolverKind::kKlu);
    // Radau at the accuracy CVODE reaches at rtol 1e-6 (tip error ~7e-4): rtol 1e-4 suffices.
    if (n == 20) run(n, 1.5, IntegratorMethod::kRadau, 2, reference, 3000000, 1e-4);
    run(n, 1.5, IntegratorMethod::kCvode, 2, reference);
    if (n <= 40) run(n, 1.5, IntegratorMethod::kIda, 2, reference);
    run(n, 1.5, IntegratorMethod::kImplicitMidpoint, 2, reference);
  }
  return 0;
}
