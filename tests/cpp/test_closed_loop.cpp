// The closed loop rod + tube + IDA-PBC: power balance of the interconnection, the Jacobian
// against finite differences, the equilibrium, passivity of the collocated loop for every
// positive gain, and the growth rate of a perturbation against the dominant eigenvalue.
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <random>

#include "phrod/loop/closed_loop.hpp"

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
      const double scale =
          loop.dissipated_power(state) + std::abs(loop.supplied_power(state, target));
      EXPECT_NEAR(energy_rate, expected, 1e-10 * scale) << "seed " << seed;
    }
  }
}

// The analytic Jacobian against central differences of the right-hand side (column steps from
// `step_of`), both in energy coordinates, where every entry has a comparable scale.
struct JacobianCheck {
  Eigen::MatrixXd scaled_error;  // S (analytic - numeric) S^-1
  Eigen::MatrixXd scaled;        // S numeric S^-1
};

template <typename StepOf>
JacobianCheck check_jacobian(const ClosedLoop& loop, const Eigen::VectorXd& state,
                             const Eigen::Vector2d& target, StepOf step_of) {
  Eigen::SparseMatrix<double> jacobian = loop.jacobian_pattern();
  loop.jacobian(state, target, jacobian);
  const Eigen::MatrixXd analytic(jacobian);
  Eigen::MatrixXd numeric(loop.state_size(), loop.state_size());
  Eigen::VectorXd up(loop.state_size()), down(loop.state_size());
  for (int column = 0; column < loop.state_size(); ++column) {
    Eigen::VectorXd plus = state, minus = state;
    const double step = step_of(column);
    plus[column] += step;
    minus[column] -= step;
    loop.rhs(plus, target, up);
    loop.rhs(minus, target, down);
    numeric.col(column) = (up - down) / (2.0 * step);
  }
  const Eigen::VectorXd s = loop.energy_scaling();
  return {s.asDiagonal() * (analytic - numeric) * s.cwiseInverse().asDiagonal(),
          s.asDiagonal() * numeric * s.cwiseInverse().asDiagonal()};
}

TEST(ClosedLoop, JacobianMatchesFiniteDifferences) {
  ClosedLoop loop(RodParams::fiber(), ClosedLoopOptions{});
  const Eigen::VectorXd state = random_state(loop, 11);
  const Eigen::Vector2d target(2e-5, 0.0);
  const JacobianCheck check = check_jacobian(loop, state, target, [&](int column) {
    return 1e-6 * std::max(1e-12, std::abs(state[column]));
  });
  EXPECT_LT(check.scaled_error.norm(), 1e-6 * check.scaled.norm());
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
  const double mean_t =
      std::accumulate(peak_times.begin(), peak_times.end(), 0.0) / peak_times.size();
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

ClosedLoopOptions observer_options(int elements, double modal_gain = 100.0) {
  ClosedLoopOptions options;
  options.elements = elements;
  options.feedback = Feedback::kObserver;
  options.gains.Kt.setConstant(50.0);
  options.gains.bt.setConstant(1.0);
  options.observer.modal_gain = modal_gain;
  return options;
}

TEST(ClosedLoop, ObserverJacobianMatchesFiniteDifferences) {
  ClosedLoop loop(RodParams::fiber(), observer_options(8));
  ASSERT_EQ(loop.state_size(), loop.plant_state_size() + 8);
  Eigen::VectorXd state = Eigen::VectorXd::Zero(loop.state_size());
  state.head(loop.plant_state_size()) = random_state(loop, 12).head(loop.plant_state_size());
  std::mt19937 generator(3);
  std::normal_distribution<double> normal;
  for (int axis = 0; axis < 2; ++axis) {  // estimates: 10 µm, 1 mm/s, 1 µm, 1 mm/s
    const double scale[] = {1e-5, 1e-3, 1e-6, 1e-3};
    for (int i = 0; i < 4; ++i)
      state[loop.plant_state_size() + 4 * axis + i] = scale[i] * normal(generator);
  }
  const Eigen::Vector2d target(2e-5, -1e-5);
  const JacobianCheck check = check_jacobian(loop, state, target, [&](int column) {
    // Strains by an absolute 1e-7 (the tip is linear there): a step relative to a tiny strain
    // would leave round-off of the observer rows (L ~ 5e7 1/s) above entries of 1e-4.
    const bool strain = column < loop.rod_state_size() && ((column % PhsRod::kBlock) / 3) % 2 == 0;
    return strain ? 1e-7 : 1e-6 * std::max(1e-12, std::abs(state[column]));
  });
  EXPECT_LT(check.scaled_error.norm(), 1e-6 * check.scaled.norm());
  // The observer's rows alone (a small block of the whole).
  const int rows = 8, first = loop.plant_state_size();
  EXPECT_LT(check.scaled_error.middleRows(first, rows).norm(),
            1e-6 * check.scaled.middleRows(first, rows).norm());
}

TEST(ClosedLoop, ObserverEquilibriumIsExact) {
  ClosedLoop loop(RodParams::fiber(), observer_options(10));
  const Eigen::Vector2d target(20e-6, -20e-6);
  const Eigen::VectorXd state = loop.equilibrium(target);
  Eigen::VectorXd rate(loop.state_size());
  loop.rhs(state, target, rate);
  // The observer's rows are sums of terms of size |A(1,0)| 20 µm ~ 0.55 m/s^2: round-off.
  EXPECT_LT(rate.cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((loop.tip_position(state).head<2>() - target).norm(), 1e-18);
}

TEST(ClosedLoop, ObserverDampsTheFirstModeAndSpilloverBoundsTheModalGain) {
  // The first bending mode's damping ratio: open loop (collocated, g = 0) vs g = 100 1/s.
  const auto first_mode_damping = [](const StabilityReport& report) {
    double best = 1.0;
    for (Eigen::Index k = 0; k < report.eigenvalues.size(); ++k) {
      const std::complex<double> value = report.eigenvalues[k];
      const double magnitude = std::abs(value);
      if (magnitude > 2 * 3.14159265 * 15.0 && magnitude < 2 * 3.14159265 * 45.0 &&
          std::abs(value.imag()) > 1.0) {
        best = std::min(best, -value.real() / magnitude);
      }
    }
    return best;
  };
  ClosedLoopOptions collocated = observer_options(10);
  collocated.feedback = Feedback::kActuator;
  const StabilityReport passive = ClosedLoop(RodParams::fiber(), collocated).stability();
  const StabilityReport damped = ClosedLoop(RodParams::fiber(), observer_options(10)).stability();
  ASSERT_TRUE(passive.stable);
  ASSERT_TRUE(damped.stable);
  EXPECT_LT(first_mode_damping(passive), 0.03);
  EXPECT_GT(first_mode_damping(damped), 0.4);
  // Where the argument breaks: the second mode's participation has the opposite sign, so a
  // large modal gain feeds it negative damping through the observer (measured: unstable at
  // g = 400 1/s, +26 1/s at 172 Hz).
  const StabilityReport spill =
      ClosedLoop(RodParams::fiber(), observer_options(10, 400.0)).stability();
  EXPECT_FALSE(spill.stable);
  EXPECT_GT(spill.dominant_frequency_hz, 150.0);
}

TEST(ClosedLoop, CollocatedEnergyIsNonIncreasingWithAConstantReference) {
  // Passivity: with p* constant, dH_d/dt = -P_diss,rod - bt |q|^2 <= 0 along the nonlinear loop.
  ClosedLoopOptions options;
  options.elements = 10;
  options.feedback = Feedback::kActuator;
  ClosedLoop loop(RodParams::fiber(), options);
  const Eigen::Vector2d target(5e-6, -3e-6);
  Eigen::VectorXd start = loop.equilibrium(Eigen::Vector2d::Zero());
  start[loop.rod_state_size() + 2] = 2e-3 * options.piezo.mass;  // the tube moving at 2 mm/s
  IntegratorOptions integrator;
  integrator.rtol = 1e-8;
  const ClosedLoopResult run =
      simulate_closed_loop(loop, Trajectory::setpoint(target), 0.3, 1e-3, integrator, start);
  const double initial = run.desired_energy[0];
  ASSERT_GT(initial, 0.0);
  double largest_rise = 0.0;
  for (Eigen::Index k = 1; k < run.desired_energy.size(); ++k) {
    largest_rise = std::max(largest_rise, run.desired_energy[k] - run.desired_energy[k - 1]);
  }
  EXPECT_LT(largest_rise, 1e-6 * initial);  // non-increasing to the integrator's tolerance
  EXPECT_LT(run.desired_energy[run.desired_energy.size() - 1], 1e-2 * initial);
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
