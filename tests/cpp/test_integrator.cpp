// The integrators against the closed-form damped oscillator: CVODE (KLU and band), IDA, the
// implicit midpoint rule and Radau IIA meet the exact solution at their tolerances, the
// quadrature of the dissipated power closes the energy balance, re-running re-initialises the
// solver, and failures raise with the solver's diagnostics.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "phrod/integrators/integrator.hpp"

namespace phrod {
namespace {

// Mass-spring-damper in port-Hamiltonian form: x = (displacement p, momentum m),
// H = K p^2 / 2 + m^2 / (2 M), p' = m / M, m' = -K p - b m / M. Quadrature: b (m / M)^2.
class Oscillator : public OdeSystem {
 public:
  Oscillator(double mass, double stiffness, double damping)
      : mass_(mass), stiffness_(stiffness), damping_(damping) {
    pattern_.resize(2, 2);
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 2; ++c) pattern_.insert(r, c) = 0.0;
    pattern_.makeCompressed();
  }
  int size() const override { return 2; }
  void rhs(double, const Eigen::Ref<const Eigen::VectorXd>& x,
           Eigen::Ref<Eigen::VectorXd> xdot) override {
    if (throw_in_rhs) throw std::logic_error("rhs asked to fail");
    xdot[0] = x[1] / mass_;
    xdot[1] = -stiffness_ * x[0] - damping_ * x[1] / mass_;
  }
  const Eigen::SparseMatrix<double>& jacobian_pattern() const override { return pattern_; }
  void jacobian(double, const Eigen::Ref<const Eigen::VectorXd>&,
                Eigen::SparseMatrix<double>& jac) override {
    jac.coeffRef(0, 0) = 0.0;
    jac.coeffRef(0, 1) = 1.0 / mass_;
    jac.coeffRef(1, 0) = -stiffness_;
    jac.coeffRef(1, 1) = -damping_ / mass_;
  }
  int quadrature_size() const override { return 1; }
  void quadrature(double, const Eigen::Ref<const Eigen::VectorXd>& x,
                  Eigen::Ref<Eigen::VectorXd> q) override {
    q[0] = damping_ * std::pow(x[1] / mass_, 2);
  }
  double energy(const Eigen::VectorXd& x) const {
    return 0.5 * stiffness_ * x[0] * x[0] + 0.5 * x[1] * x[1] / mass_;
  }
  // Exact displacement from p(0) = 1, m(0) = 0 (underdamped).
  double exact(double t) const {
    const double w0 = std::sqrt(stiffness_ / mass_);
    const double zeta = damping_ / (2.0 * std::sqrt(stiffness_ * mass_));
    const double wd = w0 * std::sqrt(1.0 - zeta * zeta);
    return std::exp(-zeta * w0 * t) * (std::cos(wd * t) + zeta * w0 / wd * std::sin(wd * t));
  }
  bool throw_in_rhs = false;

 private:
  double mass_, stiffness_, damping_;
  Eigen::SparseMatrix<double> pattern_;
};

std::vector<double> linspace_times(double end, int count) {
  std::vector<double> times;
  for (int i = 0; i <= count; ++i) times.push_back(end * i / count);
  return times;
}

struct Case {
  IntegratorMethod method;
  LinearSolverKind solver;
  double tolerance;  // on the displacement, relative to its amplitude 1
};

TEST(Integrator, AllMethodsMeetTheDampedOscillator) {
  const Case cases[] = {{IntegratorMethod::kCvode, LinearSolverKind::kKlu, 2e-5},
                        {IntegratorMethod::kCvode, LinearSolverKind::kBand, 2e-5},
                        {IntegratorMethod::kIda, LinearSolverKind::kKlu, 2e-5},
                        {IntegratorMethod::kIda, LinearSolverKind::kBand, 2e-5},
                        {IntegratorMethod::kImplicitMidpoint, LinearSolverKind::kKlu, 2e-5},
                        {IntegratorMethod::kRadau, LinearSolverKind::kKlu, 2e-5}};
  for (const Case& c : cases) {
    Oscillator system(1.0, 4.0 * 3.14159265358979 * 3.14159265358979, 0.2);  // 1 Hz
    IntegratorOptions options;
    options.method = c.method;
    options.linear_solver = c.solver;
    options.rtol = 1e-8;
    options.atol_scalar = 1e-10;
    options.max_order = 5;
    // Midpoint frequency error w (w dt)^2 / 12: 1.3e-5 rad at t = 10 s, times e^-1 amplitude.
    options.midpoint_step = 2.5e-4;
    Integrator integrator(system, options);
    const IntegrationResult result =
        integrator.integrate_store(0.0, Eigen::Vector2d(1.0, 0.0), linspace_times(10.0, 100));
    double worst = 0.0, balance = 0.0;
    const double energy0 = system.energy(Eigen::Vector2d(1.0, 0.0));
    for (int i = 0; i < result.time.size(); ++i) {
      worst = std::max(worst, std::abs(result.states(i, 0) - system.exact(result.time[i])));
      const Eigen::VectorXd x = result.states.row(i).transpose();
      balance = std::max(balance,
                         std::abs(system.energy(x) - energy0 + result.quadratures(i, 0)) / energy0);
    }
    const std::string name = integrator_method_name(c.method);
    EXPECT_LT(worst, c.tolerance) << name;
    if (c.method == IntegratorMethod::kImplicitMidpoint) {
      EXPECT_LT(balance, 1e-11) << name;  // discrete gradient: exact to the Newton tolerance
    } else {
      EXPECT_LT(balance, 1e-5) << name;
    }
    EXPECT_GT(result.stats.steps, 0) << name;
    EXPECT_GT(result.stats.rhs_evaluations, result.stats.steps) << name;
    EXPECT_GT(result.stats.jacobian_evaluations, 0) << name;
    EXPECT_GT(result.stats.linear_setups, 0) << name;
    EXPECT_NEAR(result.stats.time_reached, 10.0, 1.0) << name;
    // A second run re-initialises and gives the same answer.
    const IntegrationResult again =
        integrator.integrate_store(0.0, Eigen::Vector2d(1.0, 0.0), linspace_times(10.0, 100));
    EXPECT_LE((again.states - result.states).cwiseAbs().maxCoeff(), 1e-14) << name;
  }
}

TEST(Integrator, ToleranceControlsTheError) {
  double previous = 1.0;
  for (double rtol : {1e-4, 1e-6, 1e-8}) {
    Oscillator system(1.0, 39.4784176, 0.0);
    IntegratorOptions options;
    options.rtol = rtol;
    options.atol_scalar = rtol;
    Integrator integrator(system, options);
    const Eigen::VectorXd end = integrator.integrate(0.0, Eigen::Vector2d(1.0, 0.0), {5.0});
    const double error = std::abs(end[0] - system.exact(5.0));
    EXPECT_LT(error, previous) << rtol;
    previous = error;
  }
}

TEST(Integrator, FailuresRaiseWithDiagnostics) {
  Oscillator system(1.0, 39.4784176, 0.1);
  IntegratorOptions options;
  options.max_steps = 10;
  Integrator integrator(system, options);
  try {
    integrator.integrate(0.0, Eigen::Vector2d(1.0, 0.0), {100.0});
    ADD_FAILURE() << "expected a failure";
  } catch (const std::runtime_error& error) {
    const std::string what = error.what();
    EXPECT_NE(what.find("CVode failed with flag"), std::string::npos) << what;
    EXPECT_NE(what.find("at t = "), std::string::npos) << what;
    EXPECT_NE(what.find("last step"), std::string::npos) << what;
  }
  // An exception inside the system's rhs reaches the caller unchanged.
  for (IntegratorMethod method : {IntegratorMethod::kCvode, IntegratorMethod::kIda,
                                  IntegratorMethod::kImplicitMidpoint, IntegratorMethod::kRadau}) {
    Oscillator failing(1.0, 1.0, 0.1);
    failing.throw_in_rhs = true;
    IntegratorOptions opts;
    opts.method = method;
    Integrator broken(failing, opts);
    EXPECT_THROW(broken.integrate(0.0, Eigen::Vector2d(1.0, 0.0), {1.0}), std::logic_error);
  }
}

TEST(Integrator, RejectsBadInput) {
  Oscillator system(1.0, 1.0, 0.1);
  IntegratorOptions options;
  options.rtol = -1.0;
  EXPECT_THROW(Integrator(system, options), std::invalid_argument);
  options = IntegratorOptions{};
  options.max_order = 7;
  EXPECT_THROW(Integrator(system, options), std::invalid_argument);
  options = IntegratorOptions{};
  options.atol = Eigen::VectorXd::Ones(3);
  EXPECT_THROW(Integrator(system, options), std::invalid_argument);
  Integrator integrator(system, IntegratorOptions{});
  EXPECT_THROW(integrator.integrate(0.0, Eigen::Vector3d(1.0, 0.0, 0.0), {1.0}),
               std::invalid_argument);
  EXPECT_THROW(integrator.integrate(0.0, Eigen::Vector2d(1.0, 0.0), {1.0, 0.5}),
               std::invalid_argument);
  EXPECT_THROW(integrator.integrate(0.0, Eigen::Vector2d(1.0, 0.0), {}), std::invalid_argument);
  EXPECT_THROW(parse_integrator_method("euler"), std::invalid_argument);
  EXPECT_EQ(parse_integrator_method("ida"), IntegratorMethod::kIda);
  EXPECT_EQ(parse_integrator_method("radau"), IntegratorMethod::kRadau);
  EXPECT_EQ(integrator_method_name(IntegratorMethod::kRadau), "radau");
}

}  // namespace
}  // namespace phrod
