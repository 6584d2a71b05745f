// The closed loop rod + tube + IDA-PBC: power balance of the interconnection, the Jacobian
// against finite differences, the equilibrium, passivity of the collocated loop for every
// positive gain, and the growth rate of a perturbation against the dominant eigenvalue.
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <random>

#include "phrod/closed_loop.hpp"

namespace phrod {
namespace {

Eigen::VectorXd random_state(const ClosedLoop& loop, unsigned seed) {
  std::mt19937 generator(seed);
  std::normal_distribution<double> normal;
  Eigen::VectorXd state(loop.state_size());
  const int n_rod = loop.rod_state_size();
  for (int i = 0; i < n_rod; ++i) {
    const int block = (i % PhsRod::kBlock) / 3;  // x1, x2, x3, x4
    const double scale[] = {1e-6, 1e-9, 1e-3, 1e-16};
    state[i] = scale[block] * normal(generator);
  }
  for (int i = n_rod; i < n_rod + 2; ++i) state[i] = 1e-5 * normal(generator);
  for (int i = n_rod + 2; i < n_rod + 4; ++i) state[i] = 1e-6 * normal(generator);
  return state;
}

TEST(ClosedLoop, InterconnectionIsPowerConserving) {
  for (Feedback feedback : {Feedback::kTip, Feedback::kActuator}) {
    ClosedLoopOptions options;
    options.feedback = feedback;
    ClosedLoop loop(RodParams::fiber(), options);
    const int n_rod = loop.rod_state_size();
    for (unsigned seed = 1; seed <= 5; ++seed) {
      const Eigen::VectorXd state = random_state(loop, seed);
      const Eigen::Vector2d target(1e-5, -2e-5);
      Eigen::VectorXd rate(loop.state_size());
      loop.rhs(state, target, rate);
      // d(H_rod + H_pzt)/dt = grad H . xdot, with H_pzt = K|p|^2/2 + |m|^2/(2M).
      const double energy_rate =
          loop.rod_model().gradient(state.head(n_rod)).dot(rate.head(n_rod)) +
          options.piezo.stiffness * state.segment<2>(n_rod).dot(rate.segment<2>(n_rod)) +
          state.segment<2>(n_rod + 2).dot(rate.segment<2>(n_rod + 2)) / options.piezo.mass;
      const double expected = -loop.dissipated_power(state) + loop.supplied_power(state, target);
      const double scale = loop.dissipated_power(state) + std::abs(loop.supplied_power(state, target));
      EXPECT_NEAR(energy_rate, expected, 1e-10 * scale) << "seed " << seed;
    }
  }
}

TEST(ClosedLoop, JacobianMatchesFiniteDifferences) {
  ClosedLoop loop(RodParams::fiber(), ClosedLoopOptions{});
  const Eigen::VectorXd state = random_state(loop, 11);
  const Eigen::Vector2d target(2e-5, 0.0);
  Eigen::SparseMatrix<double> jacobian = loop.jacobian_pattern();
  loop.jacobian(state, target, jacobian);
  const Eigen::MatrixXd analytic(jacobian);
  Eigen::MatrixXd numeric(loop.state_size(), loop.state_size());
  Eigen::VectorXd up(loop.state_size()), down(loop.state_size());
  for (int column = 0; column < loop.state_size(); ++column) {
    Eigen::VectorXd plus = state, minus = state;
    const double step = 1e-6 * std::max(1e-12, std::abs(state[column]));
    plus[column] += step;
    minus[column] -= step;
    loop.rhs(plus, target, up);
    loop.rhs(minus, target, down);
    numeric.col(column) = (up - down) / (2.0 * step);
  }
  // Compare in energy coordinates, where every entry has a comparable scale.
  const Eigen::VectorXd s = loop.energy_scaling();
  const Eigen::MatrixXd scaled_error =
      s.asDiagonal() * (analytic - numeric) * s.cwiseInverse().asDiagonal();
  const Eigen::MatrixXd scaled = s.asDiagonal() * numeric * s.cwiseInverse().asDiagonal();
  EXPECT_LT(scaled_error.norm(), 1e-6 * scaled.norm());
}

TEST(ClosedLoop, EquilibriumPutsTheTipOnTheTarget) {
  for (Feedback feedback : {Feedback::kTip, Feedback::kActuator}) {
    ClosedLoopOptions options;
    options.feedback = feedback;
    ClosedLoop loop(RodParams::fiber(), options);
    const Eigen::Vector2d target(20e-6, -20e-6);
    const Eigen::VectorXd state = loop.equilibrium(target);
    Eigen::VectorXd rate(loop.state_size());
    loop.rhs(state, target, rate);
    EXPECT_LT(rate.cwiseAbs().maxCoeff(), 1e-15);
    EXPECT_LT((loop.tip_position(state).head<2>() - target).norm(), 1e-18);
  }
}

TEST(ClosedLoop, CollocatedFeedbackIsStableForEveryPositiveGain) {
  for (double Kt : {0.1, 10.0, 1000.0}) {
    for (double bt : {0.01, 1.0, 100.0}) {
      ClosedLoopOptions options;
      options.elements = 10;
      options.feedback = Feedback::kActuator;
      options.gains.Kt.setConstant(Kt);
      options.gains.bt.setConstant(bt);
      const StabilityReport report = ClosedLoop(RodParams::fiber(), options).stability();
      EXPECT_TRUE(report.stable) << "Kt " << Kt << " bt " << bt << ": " << report.max_real_part;
    }
  }
}

TEST(ClosedLoop, GrowthOfAPerturbationMatchesTheDominantEigenvalue) {
  // The thesis's gains with tip feedback: the first bending mode is unstable on this plant.
  ClosedLoopOptions options;
  options.elements = 10;
  ClosedLoop loop(RodParams::fiber(), options);
  const StabilityReport report = loop.stability();
  ASSERT_GT(report.max_real_part, 1.0);
  ASSERT_GT(report.dominant_frequency_hz, 20.0);
  Eigen::VectorXd start = loop.equilibrium(Eigen::Vector2d::Zero());
  start[loop.rod_state_size()] = 1e-9;  // a 1 nm push of the tube: e^8 later still linear
  IntegratorOptions integrator;
  integrator.rtol = 1e-8;
  const double duration = 8.0 / report.max_real_part;  // growth by e^8, still linear
  const ClosedLoopResult run = simulate_closed_loop(
      loop, Trajectory::setpoint(Eigen::Vector2d::Zero()), duration, 2e-4, integrator, start);
  // Envelope growth from the peaks of |tip x| over the second half of the run.
  std::vector<double> peak_times, peak_values;
  for (Eigen::Index k = 1; k + 1 < run.time.size(); ++k) {
    const double a = std::abs(run.tip(k - 1, 0)), b = std::abs(run.tip(k, 0)),
                 c = std::abs(run.tip(k + 1, 0));
    if (run.time[k] > 0.5 * duration && b > a && b >= c) {
      peak_times.push_back(run.time[k]);
      peak_values.push_back(std::log(b));
    }
  }
  ASSERT_GT(peak_times.size(), 4u);
  const double mean_t = std::accumulate(peak_times.begin(), peak_times.end(), 0.0) / peak_times.size();
  const double mean_v =
      std::accumulate(peak_values.begin(), peak_values.end(), 0.0) / peak_values.size();
  double numerator = 0.0, denominator = 0.0;
  for (size_t i = 0; i < peak_times.size(); ++i) {
    numerator += (peak_times[i] - mean_t) * (peak_values[i] - mean_v);
    denominator += (peak_times[i] - mean_t) * (peak_times[i] - mean_t);
  }
  const double growth = numerator / denominator;
  EXPECT_NEAR(growth, report.max_real_part, 0.05 * report.max_real_part);
}

TEST(ClosedLoop, InvalidOptionsRaise) {
  ClosedLoopOptions options;
  options.elements = 0;
  EXPECT_THROW(ClosedLoop(RodParams::fiber(), options), std::invalid_argument);
  options = ClosedLoopOptions{};
  options.gains.Kt.x() = -1.0;
  EXPECT_THROW(ClosedLoop(RodParams::fiber(), options), std::invalid_argument);
}

}  // namespace
}  // namespace phrod
