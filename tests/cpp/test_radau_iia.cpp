// Radau IIA (radau_iia.hpp) against closed-form solutions: its order (5) at a fixed step, its
// stiff behaviour (L-stability: a 1e6 1/s decay costs no small steps), dense output between
// steps, continuation across calls, the quadrature rule, and failures with diagnostics.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <complex>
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

// x' = A x (2 x 2) offering the diagonal as its newton_pattern(): the off-diagonal entries are
// the couplings a decoupled Newton matrix leaves out.
class CoupledPair : public OdeSystem {
 public:
  explicit CoupledPair(const Eigen::Matrix2d& a) : a_(a) {
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 2; ++c) pattern_.insert(r, c) = 0.0;
    pattern_.makeCompressed();
    diagonal_.insert(0, 0) = 0.0;
    diagonal_.insert(1, 1) = 0.0;
    diagonal_.makeCompressed();
  }
  int size() const override { return 2; }
  void rhs(double, const Eigen::Ref<const Eigen::VectorXd>& x,
           Eigen::Ref<Eigen::VectorXd> xdot) override {
    xdot = a_ * x;
  }
  const Eigen::SparseMatrix<double>& jacobian_pattern() const override { return pattern_; }
  void jacobian(double, const Eigen::Ref<const Eigen::VectorXd>&,
                Eigen::SparseMatrix<double>& jac) override {
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 2; ++c) jac.coeffRef(r, c) = a_(r, c);
  }
  const Eigen::SparseMatrix<double>* newton_pattern() const override {
    return wrong_ ? &wrong_size_ : &diagonal_;
  }
  // A newton_pattern() of the wrong size (3 x 3 for the 2 states).
  void offer_a_pattern_of_the_wrong_size() {
    wrong_size_.resize(3, 3);
    for (int i = 0; i < 3; ++i) wrong_size_.insert(i, i) = 0.0;
    wrong_size_.makeCompressed();
    wrong_ = true;
  }

 private:
  Eigen::Matrix2d a_;
  Eigen::SparseMatrix<double> pattern_{2, 2}, diagonal_{2, 2}, wrong_size_;
  bool wrong_ = false;
};

// The exact solution exp(A t) x0 of CoupledPair.
Eigen::Vector2d coupled_pair_exact(const Eigen::Matrix2d& a, const Eigen::Vector2d& x0, double t) {
  Eigen::EigenSolver<Eigen::Matrix2d> eigen(a);
  const Eigen::Matrix2cd v = eigen.eigenvectors();
  const Eigen::Vector2cd lambda = eigen.eigenvalues();
  const Eigen::Vector2cd c = v.inverse() * x0.cast<std::complex<double>>();
  Eigen::Vector2cd result = Eigen::Vector2cd::Zero();
  for (int k = 0; k < 2; ++k) result += c[k] * std::exp(lambda[k] * t) * v.col(k);
  return result.real();
}

TEST(RadauIIA, DecoupledNewtonMatrixIsKeptForWeakCouplingsAndLeftForStrongOnes) {
  const Eigen::Vector2d x0(1.0, 0.5);
  // Weak: couplings 1e-4 of the diagonal. Strong: an oscillator at 50 rad/s, damped at 1 1/s,
  // whose diagonal alone is a poor Newton matrix once h * 50 is not small.
  Eigen::Matrix2d weak, strong;
  weak << -1.0, 1e-4, -1e-4, -20.0;
  strong << -1.0, 50.0, -50.0, -1.0;
  // Both linear solvers: KLU's solve needs a factorisation, so a step finished with a
  // matrix that was never factorised would fail here.
  for (const LinearSolverKind solver : {LinearSolverKind::kAuto, LinearSolverKind::kKlu})
    for (const bool strong_case : {false, true}) {
      const Eigen::Matrix2d& a = strong_case ? strong : weak;
      Eigen::Vector2d ends[2];
      IntegratorStats stats[2];
      for (const bool decoupled : {true, false}) {
        CoupledPair system(a);
        IntegratorOptions options = radau_options(1e-8);
        options.linear_solver = solver;
        options.decoupled_newton = decoupled;
        Integrator integrator(system, options);
        ends[decoupled] = integrator.integrate(0.0, x0, {2.0});
        stats[decoupled] = integrator.stats();
      }
      const Eigen::Vector2d exact = coupled_pair_exact(a, x0, 2.0);
      for (int k = 0; k < 2; ++k) {
        // The same answer to the tolerance (the decoupled run against the exact solution, and
        // as close to it as the full Newton matrix gets).
        EXPECT_NEAR(ends[1][k], exact[k], 1e-7) << "strong " << strong_case << " component " << k;
        EXPECT_NEAR(ends[0][k], exact[k], 1e-7) << "strong " << strong_case << " component " << k;
      }
      EXPECT_EQ(stats[0].newton_matrix_fallbacks, 0);  // none offered without the option
      if (strong_case) {
        EXPECT_EQ(stats[1].newton_matrix_fallbacks, 1) << "the diagonal alone contracts poorly";
      } else {
        EXPECT_EQ(stats[1].newton_matrix_fallbacks, 0) << "weak couplings keep the diagonal";
        // A simplified Newton on the diagonal converges about as fast as on the full matrix.
        EXPECT_LE(stats[1].nonlinear_iterations, stats[0].nonlinear_iterations * 11 / 10 + 2);
      }
    }
}

TEST(RadauIIA, NewtonPatternOfTheWrongSizeIsRefused) {
  CoupledPair system(Eigen::Matrix2d::Identity() * -1.0);
  system.offer_a_pattern_of_the_wrong_size();
  IntegratorOptions options = radau_options(1e-6);
  try {
    Integrator integrator(system, options);
    integrator.integrate(0.0, Eigen::Vector2d(1.0, 1.0), {1.0});
    ADD_FAILURE() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("newton_pattern"), std::string::npos) << error.what();
  }
}

}  // namespace
}  // namespace phrod
