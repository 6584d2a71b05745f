// The tube's optional parts (control/bouc_wen.hpp, control/dielectric_relaxation.hpp) and their
// place in the map (control/tube_nonlinearity.hpp): the Bouc-Wen update against a fine-step
// integration of dh/dV written here; closed loops on a periodic input (h returns, the booked
// dissipation is the loop area by trapezoids); rate independence (a denser sampling of the same
// path gives the same h); the relaxation's dissipation per cycle against its analytic value;
// the parts switched off (their other fields set) are today's map bit for bit; the step
// allocates nothing; bad parameters name the field, the value and the range.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "phrod/control/bouc_wen.hpp"
#include "phrod/control/dielectric_relaxation.hpp"
#include "phrod/control/embedded_controller.hpp"
#include "phrod/control/tube_nonlinearity.hpp"

namespace phrod {
namespace {

constexpr double kPi = 3.14159265358979323846;

BoucWenParams element(double exponent = 1.0) {
  BoucWenParams params;
  params.a = 0.2;
  params.beta = exponent == 1.0 ? 0.012 : 1e-3;
  params.gamma = exponent == 1.0 ? 0.004 : -3e-4;
  params.exponent = exponent;
  return params;
}

// dh/dV integrated by the explicit midpoint rule with 2e-3 V steps: the reference.
double reference_move(const BoucWenParams& p, double h, double from, double to) {
  const int steps = std::max(1, static_cast<int>(std::ceil(std::abs(to - from) / 2e-3)));
  const double dv = (to - from) / steps, s = to > from ? 1.0 : -1.0;
  const auto slope = [&](double x) {
    return p.a - p.beta * s * std::pow(std::abs(x), p.exponent - 1.0) * x -
           p.gamma * std::pow(std::abs(x), p.exponent);
  };
  for (int i = 0; i < steps; ++i) h += dv * slope(h + 0.5 * dv * slope(h));
  return h;
}

std::vector<double> triangle(double amplitude, int per_cycle, int cycles) {
  std::vector<double> v;
  for (int k = 1; k <= per_cycle * cycles; ++k) {
    const double phase = std::fmod(static_cast<double>(k) / per_cycle, 1.0);
    v.push_back(amplitude * (phase < 0.25   ? 4 * phase
                             : phase < 0.75 ? 2 - 4 * phase
                                            : 4 * phase - 4));
  }
  return v;
}

TEST(BoucWen, StepMatchesAFineIntegrationOfTheOde) {
  for (double exponent : {1.0, 2.0}) {
    const BoucWenParams params = element(exponent);
    BoucWen bw(params);
    double reference = 0.0, previous = 0.0, worst = 0.0;
    // Large jumps of both signs, reversals with h of either sign, a crossing of h = 0.
    for (double v : {150.0, 40.0, -180.0, -120.0, 60.0, 200.0, 199.0, -10.0, 0.0}) {
      reference = reference_move(params, reference, previous, v);
      worst = std::max(worst, std::abs(bw.step(v) - reference));
      previous = v;
    }
    EXPECT_LT(worst, 1e-7 * params.bound()) << "n = " << exponent;
  }
}

TEST(BoucWen, StaysWithinItsBoundAndIsRateIndependent) {
  const BoucWenParams params = element();
  BoucWen coarse(params), fine(params);
  const std::vector<double> slow = triangle(200.0, 400, 3), fast = triangle(200.0, 4000, 3);
  double worst = 0.0;
  for (size_t k = 0; k < slow.size(); ++k) {
    const double h = coarse.step(slow[k]);
    for (int j = 0; j < 10; ++j) fine.step(fast[10 * k + j]);
    EXPECT_LE(std::abs(h), params.bound() * (1 + 1e-12));
    worst = std::max(worst, std::abs(h - fine.hysteretic_voltage()));
  }
  // n = 1 is exact per straight segment: the denser sampling of the same path agrees.
  EXPECT_LT(worst, 1e-11 * params.bound());
}

TEST(BoucWen, PeriodicInputClosesTheLoopAndTheDissipationIsItsArea) {
  for (double exponent : {1.0, 2.0}) {
    const BoucWenParams params = element(exponent);
    BoucWen bw(params);
    const int per_cycle = 20000;
    const int cycles = 6;  // n > 1 forgets its start more slowly (h_max's neighbourhood)
    const std::vector<double> v = triangle(180.0, per_cycle, cycles);
    std::vector<double> h(v.size());
    for (size_t k = 0; k < v.size(); ++k) h[k] = bw.step(v[k]);
    // The last two cycles: h repeats (the loop is closed) ...
    double drift = 0.0;
    for (int k = (cycles - 2) * per_cycle; k < (cycles - 1) * per_cycle; ++k) {
      drift = std::max(drift, std::abs(h[k] - h[k + per_cycle]));
    }
    EXPECT_LT(drift, 1e-9 * params.bound()) << "n = " << exponent;
    // ... and the dissipation booked over the last cycle is oint h dV (trapezoids).
    BoucWen again(params);
    double area = 0.0, before = 0.0;
    for (int k = 0; k < cycles * per_cycle; ++k) {
      again.step(v[k]);
      if (k == (cycles - 1) * per_cycle - 1) before = again.dissipated_energy();
      if (k >= (cycles - 1) * per_cycle) area += 0.5 * (h[k] + h[k - 1]) * (v[k] - v[k - 1]);
    }
    const double booked = again.dissipated_energy() - before;
    EXPECT_GT(booked, 0.0);
    EXPECT_NEAR(booked, area, 1e-6 * area) << "n = " << exponent;
  }
}

TEST(DielectricRelaxation, DissipationPerCycleIsTheAnalyticValue) {
  DielectricRelaxationParams params{0.05, 1e-3};
  const double period = 1e-6, frequency = 200.0, amplitude = 150.0;
  DielectricRelaxation relaxation(params, period);
  const int per_cycle = static_cast<int>(std::lround(1.0 / (frequency * period)));
  double before = 0.0;
  for (int k = 0; k < 20 * per_cycle; ++k) {
    if (k == 19 * per_cycle) before = relaxation.dissipated_energy();
    relaxation.step(amplitude * std::sin(2 * kPi * frequency * (k + 0.5) * period));
  }
  // Steady state of dz/dt = (V - z)/tau: c tau int z'^2 over a cycle = c pi A^2 w tau / (1 +
  // w^2 tau^2).
  const double w = 2 * kPi * frequency, tau = params.time_constant;
  const double expected =
      params.fraction * kPi * amplitude * amplitude * w * tau / (1 + w * w * tau * tau);
  EXPECT_NEAR(relaxation.dissipated_energy() - before, expected, 1e-4 * expected);
}

TubeNonlinearityParams pi_and_creep() {
  TubeNonlinearityParams params;
  params.hysteresis =
      PrandtlIshlinskiiParams::from_vectors({0.0, 50.0, 100.0, 150.0}, {0.8, 0.1, 0.07, 0.05});
  params.creep.term_count = 2;
  params.creep.weights = {0.012, 0.015};
  params.creep.time_constants = {0.05, 0.9};
  params.gain = 0.97;
  return params;
}

TEST(TubeNonlinearity, OptionalPartsOffAreTodaysMapBitForBit) {
  TubeNonlinearityParams today = pi_and_creep(), off = pi_and_creep();
  off.bouc_wen.beta = 0.01;  // a = 0: off whatever the other fields
  off.bouc_wen.exponent = 2.0;
  off.relaxation.time_constant = 1e-3;  // fraction = 0: off
  EXPECT_FALSE(off.has_rate_dependent_part());
  TubeNonlinearity a(today, 1e-4), b(off, 1e-4);
  for (double v : triangle(190.0, 997, 3)) {
    ASSERT_EQ(a.preview(v), b.preview(v));
    ASSERT_EQ(a.step(v), b.step(v));
  }
  EXPECT_EQ(a.dissipated_energy(), b.dissipated_energy());
  EXPECT_TRUE(TubeNonlinearityParams{}.is_identity());
}

TEST(TubeNonlinearity, PartsInParallelAddTheirLoopAreas) {
  // PI + Bouc-Wen + relaxation on V (no creep, g = 1): the booked dissipation over a steady
  // cycle is the loop area oint V dV_eff of the map's held output (trapezoids on a fine grid).
  TubeNonlinearityParams params;
  params.hysteresis = pi_and_creep().hysteresis;
  params.bouc_wen = element();
  params.relaxation = {0.05, 2e-4};
  const double period = 1e-6;
  TubeNonlinearity tube(params, period);
  const int per_cycle = 20000;  // 50 Hz
  const std::vector<double> v = triangle(180.0, per_cycle, 4);
  std::vector<double> out(v.size());
  double before = 0.0;
  for (size_t k = 0; k < v.size(); ++k) {
    if (static_cast<int>(k) == 3 * per_cycle) before = tube.dissipated_energy();
    out[k] = tube.step(v[k]);
  }
  // The held output is the period's mean: the voltage at mid-period is its partner.
  double area = 0.0;
  for (int k = 3 * per_cycle; k < 4 * per_cycle; ++k) {
    const double mid_now = 0.5 * (v[k] + v[k + 1 < 4 * per_cycle ? k + 1 : 3 * per_cycle]);
    const double mid_before = 0.5 * (v[k - 1] + v[k]);
    area += 0.5 * (mid_now + mid_before) * (out[k] - out[k - 1]);
  }
  const double booked = tube.dissipated_energy() - before;
  EXPECT_NEAR(booked, area, 2e-3 * area);
}

TEST(TubeNonlinearity, StepWithTheOptionalPartsAllocatesNothing) {
  TubeNonlinearityParams params = pi_and_creep();
  params.bouc_wen = element(2.0);
  params.relaxation = {0.05, 1e-3};
  TubeNonlinearity tube(params, 1e-4);
  const std::vector<double> v = triangle(150.0, 100, 2);
  const long before = g_allocations.load();
  double sum = 0.0;
  for (double x : v) sum += tube.step(x) + tube.preview(x);
  EXPECT_EQ(g_allocations.load(), before);
  EXPECT_TRUE(std::isfinite(sum));
  EXPECT_TRUE(std::isfinite(tube.step(std::nan(""))));
}

void expect_refused(const BoucWenParams& params, const std::string& fragment) {
  try {
    params.validate();
    FAIL() << "accepted " << fragment;
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find(fragment), std::string::npos) << error.what();
  }
}

TEST(BoucWen, BadParametersNameTheFieldValueAndRange) {
  BoucWenParams p = element();
  p.a = -0.1;
  expect_refused(p, "BoucWenParams.a = -0.1 is invalid: it must lie in [0, 10]");
  p = element();
  p.exponent = 0.5;
  expect_refused(p, "BoucWenParams.exponent = 0.5 is invalid: it must lie in [1, 8]");
  p = element();
  p.beta = 0.0;
  p.gamma = 0.0;
  expect_refused(p, "BoucWenParams.beta = 0 V^-n is invalid: it must be > 0 when a > 0");
  p = element();
  p.gamma = 0.02;
  expect_refused(p, "BoucWenParams.gamma = 0.02 V^-n is invalid: it must lie in (-beta, beta]");
  p.gamma = -0.012;
  expect_refused(p, "BoucWenParams.gamma = -0.012 V^-n is invalid");
  p.gamma = std::nan("");
  expect_refused(p, "BoucWenParams.gamma = nan");
  try {
    DielectricRelaxationParams{1.0, 1e-3}.validate();
    FAIL();
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what())
                  .find("DielectricRelaxationParams.fraction = 1 is "
                        "invalid: it must lie in [0, 1)"),
              std::string::npos);
  }
  try {
    DielectricRelaxationParams{0.1, 0.0}.validate();
    FAIL();
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what())
                  .find("DielectricRelaxationParams.time_constant = 0 s is "
                        "invalid: it must be finite and > 0"),
              std::string::npos);
  }
}

TEST(TubeNonlinearity, TheCompensationRefusesTheOptionalParts) {
  TubeNonlinearityParams model = pi_and_creep();
  model.bouc_wen = element();
  const std::string problem = EmbeddedController::check_compensation(model, 1e-4);
  EXPECT_NE(problem.find("bouc_wen.a = 0.2 and relaxation.fraction = 0 are invalid"),
            std::string::npos)
      << problem;
}

}  // namespace
}  // namespace phrod
