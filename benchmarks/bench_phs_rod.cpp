// Benchmark: the fibre release of thesis Figs. 22/23 (tip force -1.6396 µN, Table 6 damping,
// 1.5 s) with the port-Hamiltonian rod, rtol 1e-6, for n = 10, 20, 40, 80, 160, with each
// integrator. Prints the real-time factor, the cost per simulated second and the solver
// statistics. Asserts nothing about time.
//   bench_phs_rod            full table (CVODE and midpoint at every n, IDA at n <= 40)
//   bench_phs_rod --smoke    n = 10, 0.05 s, every integrator (well under a second)
//   bench_phs_rod --orders   CVODE with max_order 1..5 at n = 20 over 0.3 s
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>
#include <vector>

#include "phrod/phs_rod.hpp"

namespace {

void run(int n, double duration, phrod::IntegratorMethod method, int max_order,
         long max_steps = 3000000) {
  phrod::PhsReleaseOptions options;
  options.tip_force = Eigen::Vector3d(-1.6396e-6, 0.0, 0.0);
  options.elements = n;
  options.duration = duration;
  options.output_dt = 1e-3;
  options.integrator.method = method;
  options.integrator.rtol = 1e-6;
  options.integrator.max_order = max_order;
  options.integrator.max_steps = max_steps;
  const std::string name = phrod::integrator_method_name(method);
  try {
    const phrod::PhsReleaseResult r =
        phrod::simulate_phs_release(phrod::RodParams::fiber(), options);
    const phrod::IntegratorStats& s = r.stats;
    std::printf(
        "%-8s n=%4d ord<=%d  wall %8.4f s  RTF %8.2f  wall/sim-s/n %8.2e  steps %7ld  rhs %7ld  "
        "jac %5ld  setups %5ld  newton %7ld  ncf %3ld  etf %4ld  h_last %.2e  tip(T) %+.4e m  "
        "balance %.1e\n",
        name.c_str(), n, max_order, r.wall_time_s, duration / r.wall_time_s,
        r.wall_time_s / duration / n, s.steps, s.rhs_evaluations, s.jacobian_evaluations,
        s.linear_setups, s.nonlinear_iterations, s.nonlinear_convergence_failures,
        s.error_test_failures, s.last_step, r.tip_position(r.time.size() - 1, 0),
        r.energy_balance_residual);
  } catch (const std::exception& error) {
    std::printf("%-8s n=%4d ord<=%d  FAILED: %s\n", name.c_str(), n, max_order, error.what());
  }
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  using phrod::IntegratorMethod;
  const bool smoke = argc > 1 && std::strcmp(argv[1], "--smoke") == 0;
  const bool orders = argc > 1 && std::strcmp(argv[1], "--orders") == 0;
  std::printf("PHS rod, fibre release (-1.6396 uN, Table 6 damping), rtol 1e-6, "
              "energy-scaled atol\n");
  if (smoke) {
    for (IntegratorMethod m :
         {IntegratorMethod::kCvode, IntegratorMethod::kIda, IntegratorMethod::kImplicitMidpoint})
      run(10, 0.05, m, 2);
    return 0;
  }
  if (orders) {
    // Orders 3-5 are expected to fail: their step collapses to ~1e-8 s (budget 2e5 steps).
    for (int order = 1; order <= 5; ++order) run(20, 0.3, IntegratorMethod::kCvode, order, 200000);
    return 0;
  }
  for (int n : {10, 20, 40, 80, 160}) {
    run(n, 1.5, IntegratorMethod::kCvode, 2);
    if (n <= 40) run(n, 1.5, IntegratorMethod::kIda, 2);
    run(n, 1.5, IntegratorMethod::kImplicitMidpoint, 2);
  }
  return 0;
}
