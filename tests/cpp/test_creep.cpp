// The creep operator (control/creep.hpp): the step response against the analytic sum of
// exponentials at several sample periods, the exact discrete inverse in series, the
// one-term continuous inverse, the logarithmic-law fit's reported error against an independent
// fine grid, zero heap allocations in the steps (counted), and every bad parameter.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <new>
#include <stdexcept>
#include <string>

#include "allocation_counter.hpp"
#include "phrod/control/creep.hpp"

namespace phrod {
namespace {

CreepParams three_terms() {
  CreepParams params;
  params.term_count = 3;
  params.weights = {0.01, 0.015, 0.02};
  params.time_constants = {0.05, 0.8, 12.0};
  return params;
}

TEST(Creep, StepResponseIsTheAnalyticSumOfExponentials) {
  const CreepParams params = three_terms();
  const double height = 4.0;
  for (const double period : {1e-4, 1e-3, 0.37}) {
    CreepOperator creep(params, period);
    const int steps = static_cast<int>(30.0 / period);
    double worst = 0.0;
    for (int n = 1; n <= steps; ++n) {
      const double y = creep.step(height);
      const double t = n * period;
      double expected = height;
      for (int k = 0; k < params.term_count; ++k) {
        expected += params.weights[k] * height * (1.0 - std::exp(-t / params.time_constants[k]));
      }
      worst = std::max(worst, std::fabs(y - expected) / height);
    }
    std::cout << "[ measured ] T = " << period << " s: max relative error " << worst << "\n";
    EXPECT_LT(worst, 1e-12) << period;
  }
}

TEST(Creep, DiscreteInverseInSeriesIsExact) {
  const CreepParams params = three_terms();
  CreepOperator inverse(params, 1e-3, 0.3), forward(params, 1e-3, 0.3);
  double worst = 0.0;
  for (int n = 0; n < 20000; ++n) {
    const double desired = std::sin(1e-3 * n) + (n > 5000 ? 2.0 : 0.0);
    const double u = inverse.inverse_step(desired);
    worst = std::max(worst, std::fabs(forward.step(u) - desired));
    EXPECT_EQ(inverse.output(), forward.output());
  }
  std::cout << "[ measured ] max |G(G^-1(y)) - y| = " << worst << "\n";
  EXPECT_LT(worst, 1e-13);
}

TEST(Creep, OneTermContinuousInverseHasTheClosedForm) {
  // 1/G for one term: 1 - (c/(1+c)) / (1 + s tau/(1+c)), again a creep operator.
  CreepParams params;
  params.term_count = 1;
  params.weights[0] = 0.05;
  params.time_constants[0] = 2.0;
  CreepParams inverse_params;
  inverse_params.term_count = 1;
  inverse_params.weights[0] = -0.05 / 1.05;
  inverse_params.time_constants[0] = 2.0 / 1.05;
  const double period = 1e-4;
  CreepOperator forward(params, period), inverse(inverse_params, period);
  double worst = 0.0;
  for (int n = 0; n < 100000; ++n) {
    const double y = forward.step(n < 10 ? 0.0 : 1.0);
    const double back = inverse.step(y);
    if (n > 20) worst = std::max(worst, std::fabs(back - 1.0));
  }
  EXPECT_LT(worst, 1e-4);  // the two discretisations differ by O(T / tau)
}

TEST(Creep, LogarithmicFitReportsItsErrorHonestly) {
  for (const int terms : {5, 6, 8}) {  // >= 1 term per decade (3 over 4 decades: 0.24 gamma)
    const double gamma = 0.015, t0 = 0.1, t_min = 0.01, t_max = 100.0;
    const CreepFit fit = fit_logarithmic_creep(gamma, t0, t_min, t_max, terms);
    // Independent: 20000 log-spaced points of the same range.
    double measured = 0.0;
    const int points = 20000;
    for (int m = 0; m < points; ++m) {
      const double t = t_min * std::pow(t_max / t_min, double(m) / (points - 1));
      double model = 1.0;
      for (int k = 0; k < fit.params.term_count; ++k) {
        model += fit.params.weights[k] * (1.0 - std::exp(-t / fit.params.time_constants[k]));
      }
      measured = std::max(measured, std::fabs(fit.gain * model - (1 + gamma * std::log10(t / t0))));
    }
    std::cout << "[ measured ] " << terms << " terms: reported " << fit.max_error
              << ", measured on the fine grid " << measured << "\n";
    EXPECT_LE(fit.max_error, measured * (1.0 + 1e-9)) << terms;
    EXPECT_LE(measured, fit.max_error * 1.05) << terms;  // the fit's grid is not too coarse
    EXPECT_LT(fit.max_error, 0.1 * gamma) << terms;
    // The fitted operator's step response from the ordinary step.
    CreepOperator creep(fit.params, 1e-3);
    double y = 0.0;
    for (int n = 0; n < 1000; ++n) y = creep.step(1.0);  // t = 1 s
    EXPECT_NEAR(fit.gain * y, 1.0 + gamma * std::log10(1.0 / t0), 1.5 * measured) << terms;
  }
}

TEST(Creep, StepsAllocateNothingAndAreNoexcept) {
  CreepOperator creep(three_terms(), 1e-4), inverse(three_terms(), 1e-4);
  static_assert(noexcept(creep.step(1.0)), "the creep step must be noexcept");
  static_assert(noexcept(creep.inverse_step(1.0)), "the inverse step must be noexcept");
  const long before = g_allocations.load();
  double sink = 0.0;
  for (int n = 0; n < 100000; ++n) sink += creep.step(inverse.inverse_step(std::sin(1e-3 * n)));
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(Creep, NoTermsIsTheIdentityAndNonFiniteHolds) {
  CreepOperator creep(CreepParams{}, 1e-4);
  for (double u : {0.0, 1.25, -7.5}) EXPECT_EQ(creep.step(u), u);
  EXPECT_EQ(creep.step(std::nan("")), -7.5);
  EXPECT_EQ(creep.inverse_step(INFINITY), -7.5);
}

void expect_invalid(const CreepParams& params, double period, const std::string& field) {
  try {
    CreepOperator creep(params, period);
    ADD_FAILURE() << "no exception for " << field;
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find(field), std::string::npos) << error.what();
  }
}

TEST(Creep, BadParametersThrowNamingTheField) {
  CreepParams params = three_terms();
  params.time_constants[1] = 0.0;
  expect_invalid(params, 1e-3, "time_constants[1]");
  params.time_constants[1] = -1.0;
  expect_invalid(params, 1e-3, "time_constants[1]");
  params = three_terms();
  params.weights[2] = std::nan("");
  expect_invalid(params, 1e-3, "weights[2]");
  params = three_terms();
  params.term_count = 9;
  expect_invalid(params, 1e-3, "term_count");
  params.term_count = -1;
  expect_invalid(params, 1e-3, "term_count");
  params = three_terms();
  params.weights[0] = -1.5;
  expect_invalid(params, 1e-3, "static gain");
  expect_invalid(three_terms(), 0.0, "sample_period");
  EXPECT_THROW(fit_logarithmic_creep(0.01, 0.1, 1.0, 0.5, 3), std::invalid_argument);
  EXPECT_THROW(fit_logarithmic_creep(0.01, 0.1, 0.0, 1.0, 3), std::invalid_argument);
  EXPECT_THROW(fit_logarithmic_creep(0.01, 0.1, 0.01, 1.0, 9), std::invalid_argument);
  EXPECT_THROW(fit_logarithmic_creep(std::nan(""), 0.1, 0.01, 1.0, 3), std::invalid_argument);
}

}  // namespace
}  // namespace phrod
