// Radau IIA (radau_iia.hpp) against closed-form solutions: its order (5) at a fixed step, its
// stiff behaviour (L-stability: a 1e6 1/s decay costs no small steps), dense output between
// steps, continuation across calls, the quadrature rule, and failures with diagnostics.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>

#include "phrod/core/constants.hpp"
#include "phrod/integrators/integrator.hpp"

namespace phrod {
namespace {

// x' = A x + b(t) with a constant 2 x 2 A given by its entries, and a forcing chosen by `kind`.
class Linear2 : public OdeSystem {
 public:
  Linear2(const Eigen::Matrix2d& a, int kind) : a_(a), kind_(kind) {
    pattern_.resize(2, 2);
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 2; ++c) pattern_.insert(r, c) = 0.0;
    pattern_.makeCompressed();
  }
  int size() const override { return 2; }
  void rhs(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
           Eigen::Ref<Eigen::VectorXd> xdot) override {
    xdot = a_ * x;
    if (kind_ == 1) {
      // Prothero-Robinson on component 0: x0' = lambda (x0 - cos t) - sin t, exact x0 = cos t.
      xdot[0] += -a_(0, 0) * std::cos(t) - std::sin(t);
    }
  }
  const Eigen::SparseMatrix<double>& jacobian_pattern() const override { return pattern_; }
  void jacobian(double, const Eigen::Ref<const Eigen::VectorXd>&,
                Eigen::SparseMatrix<double>& jac) override {
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 2; ++c) jac.coeffRef(r, c) = a_(r, c);
  }
  int quadrature_size() const override { return 1; }
  void quadrature(double, const Eigen::Ref<const Eigen::VectorXd>& x,
                  Eigen::Ref<Eigen::VectorXd> q) override {
    q[0] = x[0] * x[0];
  }

 private:
  Eigen::Matrix2d a_;
  int kind_;
  Eigen::SparseMatrix<double> pattern_;
};

// Undamped oscillator at 1 Hz: x = (cos w t, -w sin w t).
Eigen::Matrix2d oscillator() {
  const double w = 2.0 * kPi;
  Eigen::Matrix2d a;
  a << 0.0, 1.0, -w * w, 0.0;
  return a;
}

IntegratorOptions radau_options(double rtol) {
  IntegratorOptions options;
  options.method = IntegratorMethod::kRadau;
  options.rtol = rtol;
  options.atol_scalar = rtol;
  return options;
}

TEST(RadauIIA, FixedStepErrorFallsAtOrderFive) {
  // With a loose tolerance and max_step = initial_step the step never changes: the global error
  // at t = 1 s on the oscillator then falls as h^5.
  double errors[2];
  const double steps[2] = {0.05, 0.025};
  for (int k = 0; k < 2; ++k) {
    Linear2 system(oscillator(), 0);
    IntegratorOptions options = radau_options(1e-1);
    options.atol_scalar = 1.0;
    options.initial_step = steps[k];
    options.max_step = steps[k];
    Integrator integrator(system, options);
    const Eigen::VectorXd end = integrator.integrate(0.0, Eigen::Vector2d(1.0, 0.0), {1.0});
    EXPECT_EQ(integrator.stats().steps, static_cast<long>(std::lround(1.0 / steps[k])));
    errors[k] = std::abs(end[0] - 1.0);
  }
  const double order = std::log2(errors[0] / errors[1]);
  EXPECT_NEAR(order, 5.0, 0.3) << errors[0] << " " << errors[1];
}

TEST(RadauIIA, ToleranceControlsTheErrorAndDenseOutputHoldsIt) {
  double previous = 1.0;
  for (double rtol : {1e-4, 1e-6, 1e-8}) {
    Linear2 system(oscillator(), 0);
    Integrator integrator(system, radau_options(rtol));
    std::vector<double> times;
    for (int i = 1; i <= 500; ++i) times.push_back(5.0 * i / 500);  // many outputs per step
    const IntegrationResult result =
        integrator.integrate_store(0.0, Eigen::Vector2d(1.0, 0.0), times);
    double worst = 0.0;
    for (int i = 0; i < result.time.size(); ++i) {
      worst = std::max(worst, std::abs(result.states(i, 0) - std::cos(2 * kPi * result.time[i])));
    }
    EXPECT_LT(worst, previous) << rtol;
    EXPECT_LT(worst, 200.0 * rtol) << rtol;
    EXPECT_LT(integrator.stats().steps, 500) << rtol;  // outputs do not shorten the steps
    // Quadrature of x0^2 = cos^2: integral t/2 + sin(4 pi t)/(8 pi).
    const double t_end = result.time[result.time.size() - 1];
    const double exact = t_end / 2 + std::sin(4 * kPi * t_end) / (8 * kPi);
    EXPECT_LT(std::abs(result.quadratures(result.time.size() - 1, 0) - exact), 200.0 * rtol);
    previous = worst;
  }
}

TEST(RadauIIA, StiffDecayCostsNoSmallSteps) {
  // Prothero-Robinson with lambda = -1e6 1/s started off the slow manifold: the fast transient
  // dies in ~1e-5 s and the solution follows cos t. Explicit methods would need 1e6 steps.
  Eigen::Matrix2d a;
  a << -1e6, 0.0, 0.0, -1.0;
  Linear2 system(a, 1);
  Integrator integrator(system, radau_options(1e-6));
  const Eigen::VectorXd end = integrator.integrate(0.0, Eigen::Vector2d(2.0, 1.0), {10.0});
  EXPECT_NEAR(end[0], std::cos(10.0), 1e-6);
  EXPECT_NEAR(end[1], std::exp(-10.0), 1e-6);
  EXPECT_LT(integrator.stats().steps, 300);
}

TEST(RadauIIA, ContinuationEqualsOneCall) {
  Linear2 system(oscillator(), 0);
  Integrator one(system, radau_options(1e-8));
  const Eigen::VectorXd whole = one.integrate(0.0, Eigen::Vector2d(1.0, 0.0), {2.0});
  Linear2 other(oscillator(), 0);
  Integrator split(other, radau_options(1e-8));
  Eigen::VectorXd x = Eigen::Vector2d(1.0, 0.0);
  double t = 0.0;
  for (int k = 1; k <= 20; ++k) {
    x = split.integrate(t, x, {0.1 * k});
    t = 0.1 * k;
  }
  EXPECT_LT((x - whole).norm(), 1e-6);
  EXPECT_NEAR(x[0], std::cos(2 * kPi * 2.0), 1e-6);
}

// y' = y^2 blows up at t = 1 from y(0) = 1.
class BlowUp : public OdeSystem {
 public:
  BlowUp() {
    pattern_.resize(1, 1);
    pattern_.insert(0, 0) = 0.0;
    pattern_.makeCompressed();
  }
  int size() const override { return 1; }
  void rhs(double, const Eigen::Ref<const Eigen::VectorXd>& x,
           Eigen::Ref<Eigen::VectorXd> xdot) override {
    xdot[0] = x[0] * x[0];
  }
  const Eigen::SparseMatrix<double>& jacobian_pattern() const override { return pattern_; }
  void jacobian(double, const Eigen::Ref<const Eigen::VectorXd>& x,
                Eigen::SparseMatrix<double>& jac) override {
    jac.coeffRef(0, 0) = 2.0 * x[0];
  }

 private:
  Eigen::SparseMatrix<double> pattern_;
};

TEST(RadauIIA, FailureRaisesWithTimeAndStep) {
  BlowUp system;
  IntegratorOptions options = radau_options(1e-6);
  options.max_steps = 100000;
  Integrator integrator(system, options);
  try {
    integrator.integrate(0.0, Eigen::VectorXd::Ones(1), {2.0});
    ADD_FAILURE() << "expected a failure";
  } catch (const std::runtime_error& error) {
    const std::string what = error.what();
    EXPECT_NE(what.find("Radau IIA"), std::string::npos) << what;
    EXPECT_NE(what.find("at t = "), std::string::npos) << what;
    EXPECT_NE(what.find("step"), std::string::npos) << what;
    // The step size collapses at the blow-up time t = 1 (an implicit stage can straddle the
    // pole: the last accepted time lies within a few 1e-6 of it, measured 2.8e-6 past).
    EXPECT_NEAR(integrator.stats().time_reached, 1.0, 1e-5) << what;
  }
}

}  // namespace
}  // namespace phrod
