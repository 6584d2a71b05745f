// The Prandtl-Ishlinskii operator (control/hysteresis.hpp): a single play's parallelogram and
// the major loop's width and energy against their closed forms, the exact inverse composing to
// the identity in both orders on random walks (measured round-off printed), closed loops,
// rate independence (bitwise), the dissipated energy against the loop area by trapezoids, zero
// heap allocations in the step (counted), and every bad parameter.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <new>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "phrod/control/hysteresis.hpp"
#include "phrod/core/constants.hpp"

namespace phrod {
namespace {

// n plays, thresholds spread over [0, r_max], positive (or mixed-sign, still invertible) weights.
PrandtlIshlinskiiParams random_params(std::mt19937_64& generator, int n, double r_max,
                                      bool mixed_signs) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<double> r(n), w(n);
  r[0] = 0.0;
  for (int i = 1; i < n; ++i) r[i] = r[i - 1] + (0.2 + unit(generator)) * r_max / (n - 1);
  double partial = 0.0;
  for (int i = 0; i < n; ++i) {
    w[i] = i == 0 ? 0.5 + unit(generator) : (0.05 + unit(generator)) / n;
    if (mixed_signs && i > 0 && unit(generator) < 0.4) w[i] = -0.3 * partial * unit(generator);
    partial += w[i];
  }
  return PrandtlIshlinskiiParams::from_vectors(r, w);
}

// A random walk with large and small increments and forced reversals.
std::vector<double> random_walk(std::mt19937_64& generator, int count, double scale) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<double> x(count);
  double value = 0.0, direction = 1.0;
  for (int k = 0; k < count; ++k) {
    if (unit(generator) < 0.05) direction = -direction;  // reversal
    const double amplitude = unit(generator) < 0.5 ? scale : 1e-3 * scale;
    value += direction * amplitude * std::fabs(normal(generator));
    value = std::clamp(value, -5.0 * scale, 5.0 * scale);
    x[k] = value;
  }
  return x;
}

TEST(Hysteresis, SinglePlayTracesTheAnalyticParallelogram) {
  const double r = 0.3, amplitude = 1.0;
  PrandtlIshlinskii pi(PrandtlIshlinskiiParams::from_vectors({0.0, r}, {1.0, 2.0}));
  // A triangle 0 -> A -> -A -> A, 400 samples per quarter.
  const int quarter = 400;
  double turning = 0.0;  // the play's output at the last reversal
  for (int k = 0; k <= 5 * quarter; ++k) {
    double x;
    double expected;
    if (k <= quarter) {  // first loading from rest
      x = amplitude * k / quarter;
      expected = std::max(x - r, 0.0);
    } else if (k <= 3 * quarter) {  // descending from A
      x = amplitude * (1.0 - double(k - quarter) / quarter);
      turning = amplitude - r;
      expected = std::min(x + r, turning);
    } else {  // ascending from -A
      x = amplitude * (-1.0 + double(k - 3 * quarter) / quarter);
      turning = -amplitude + r;
      expected = std::max(x - r, turning);
    }
    pi.step(x);
    EXPECT_NEAR(pi.play_states()[1], expected, 1e-15) << k;
    EXPECT_NEAR(pi.output(), x + 2.0 * expected, 1e-14) << k;
  }
}

TEST(Hysteresis, MajorLoopWidthAndEnergyMatchTheClosedForms) {
  std::mt19937_64 generator(7);
  const PrandtlIshlinskiiParams params = random_params(generator, 12, 1.0, false);
  for (const double amplitude : {0.4, 1.0, 2.5}) {  // partial and fully saturated loops
    PrandtlIshlinskii pi(params);
    // Width at x = 0 between the descending and ascending branches of the loop between +-A:
    // every play gives 2 min(r_i, max(A - r_i, 0)).
    double width = 0.0, energy = 0.0;
    for (int i = 0; i < params.play_count; ++i) {
      const double r = params.thresholds[i], w = params.weights[i];
      width += 2.0 * w * std::min(r, std::max(amplitude - r, 0.0));
      energy += 4.0 * w * r * std::max(amplitude - r, 0.0);
    }
    pi.step(amplitude);
    pi.step(-amplitude);
    pi.step(amplitude);  // on the loop now
    pi.step(0.0);
    const double descending = pi.output();
    pi.reset_dissipated_energy();
    pi.step(-amplitude);
    pi.step(0.0);
    const double ascending = pi.output();
    pi.step(amplitude);
    pi.step(0.0);
    EXPECT_NEAR(descending - ascending, width, 1e-14) << amplitude;
    EXPECT_NEAR(pi.dissipated_energy(), energy, 1e-14 * std::max(1.0, energy)) << amplitude;
    if (amplitude >= 2.0 * params.thresholds[params.play_count - 1]) {
      double saturated = 0.0;  // sum 2 w_i r_i
      for (int i = 0; i < params.play_count; ++i)
        saturated += 2.0 * params.weights[i] * params.thresholds[i];
      EXPECT_NEAR(descending - ascending, saturated, 1e-14);
    }
  }
}

TEST(Hysteresis, InverseParametersInvertBack) {
  std::mt19937_64 generator(3);
  for (bool mixed : {false, true}) {
    const PrandtlIshlinskiiParams params = random_params(generator, 16, 2.0, mixed);
    const PrandtlIshlinskiiParams twice =
        inverse_prandtl_ishlinskii(inverse_prandtl_ishlinskii(params));
    ASSERT_EQ(twice.play_count, params.play_count);
    for (int i = 0; i < params.play_count; ++i) {
      EXPECT_NEAR(twice.thresholds[i], params.thresholds[i], 1e-13) << i;
      EXPECT_NEAR(twice.weights[i], params.weights[i], 1e-13) << i;
      EXPECT_GT(inverse_prandtl_ishlinskii(params).partial_weight(i), 0.0);
    }
  }
}

// Forward then inverse, and inverse then forward, from consistent initial states.
TEST(Hysteresis, InverseComposesToTheIdentityInBothOrders) {
  double worst_forward_inverse = 0.0, worst_inverse_forward = 0.0;
  for (const std::uint64_t seed : {1u, 2u, 3u, 4u, 5u, 6u}) {
    std::mt19937_64 generator(seed);
    const bool mixed = seed % 2 == 0;
    const int n = seed <= 2 ? 16 : int(2 + seed);
    const double r_max = seed == 3 ? 1e-3 : 50.0;  // small and large amplitudes
    const PrandtlIshlinskiiParams params = random_params(generator, n, r_max, mixed);
    const PrandtlIshlinskiiParams inverse_params = inverse_prandtl_ishlinskii(params);
    const std::vector<double> inputs = random_walk(generator, 20000, r_max);
    double input_scale = r_max;
    for (double x : inputs) input_scale = std::max(input_scale, std::fabs(x));

    // x -> F -> p -> F^-1 -> x.
    PrandtlIshlinskii forward(params, 0.1 * r_max);
    PrandtlIshlinskii inverse(inverse_params);
    inverse.set_play_states(forward.inverse_play_states());
    EXPECT_NEAR(inverse.output(), forward.input(), 1e-13 * input_scale);
    double output_scale = 0.0;
    for (double x : inputs) {
      const double p = forward.step(x);
      output_scale = std::max(output_scale, std::fabs(p));
      const double back = inverse.step(p);
      worst_forward_inverse = std::max(worst_forward_inverse, std::fabs(back - x) / input_scale);
    }

    // p -> F^-1 -> x -> F -> p, the forward operator started from the inverse's consistent
    // states (the inverse of the inverse is the forward operator).
    PrandtlIshlinskii inverse2(inverse_params, -0.2 * output_scale);
    PrandtlIshlinskii forward2(params);
    forward2.set_play_states(inverse2.inverse_play_states());
    for (double x : inputs) {
      const double p = x * params.partial_weight(params.play_count - 1);  // a path of outputs
      const double u = inverse2.step(p);
      const double back = forward2.step(u);
      worst_inverse_forward =
          std::max(worst_inverse_forward, std::fabs(back - p) / std::max(output_scale, 1e-300));
    }
  }
  std::cout << "[ measured ] max |F^-1(F(x)) - x| / scale = " << worst_forward_inverse
            << ", max |F(F^-1(p)) - p| / scale = " << worst_inverse_forward << "\n";
  EXPECT_LT(worst_forward_inverse, 1e-12);
  EXPECT_LT(worst_inverse_forward, 1e-12);
}

TEST(Hysteresis, PeriodicInputClosesTheLoopExactly) {
  std::mt19937_64 generator(11);
  const PrandtlIshlinskiiParams params = random_params(generator, 10, 1.0, true);
  PrandtlIshlinskii pi(params, 0.37);
  const int samples = 997;
  auto input = [&](int k) {
    const double t = double(k % samples) / samples;
    return 1.7 * std::sin(2 * kPi * t) + 0.4 * std::sin(6 * kPi * t + 0.3);  // minor loops
  };
  for (int k = 0; k < samples; ++k) pi.step(input(k));
  const PrandtlIshlinskii::PlayStates after_one = pi.play_states();
  const double output_one = pi.output();
  for (int period = 0; period < 3; ++period) {
    for (int k = 0; k < samples; ++k) pi.step(input(k));
    for (int i = 0; i < params.play_count; ++i) EXPECT_EQ(pi.play_states()[i], after_one[i]);
    EXPECT_EQ(pi.output(), output_one);
  }
}

TEST(Hysteresis, RateIndependentAtTheSharedPointsExactly) {
  std::mt19937_64 generator(5);
  const PrandtlIshlinskiiParams params = random_params(generator, 16, 1.0, false);
  const std::vector<double> vertices = random_walk(generator, 200, 1.0);
  // The same piecewise-linear path sampled with 4 and with 12 samples per segment.
  auto run = [&](int per_segment) {
    PrandtlIshlinskii pi(params);
    std::vector<double> at_vertices_and_quarters;
    double previous = 0.0;
    for (double vertex : vertices) {
      for (int k = 1; k <= per_segment; ++k) {
        const double x = previous + (vertex - previous) * (double(k) / per_segment);
        const double p = pi.step(x);
        if ((k * 4) % per_segment == 0) at_vertices_and_quarters.push_back(p);
      }
      previous = vertex;
    }
    return at_vertices_and_quarters;
  };
  const std::vector<double> slow = run(4), fast = run(12);
  ASSERT_EQ(slow.size(), fast.size());
  for (std::size_t k = 0; k < slow.size(); ++k) EXPECT_EQ(slow[k], fast[k]) << k;
}

// The dissipated energy against the loop area oint x dp (= -oint p dx) by trapezoids.
TEST(Hysteresis, DissipatedEnergyEqualsTheLoopArea) {
  // A triangle whose kinks (x = +-A -+ 2 r_i) fall on the sampling grid: the trapezoids are
  // then exact and the comparison holds to round-off.
  {
    const PrandtlIshlinskiiParams params = PrandtlIshlinskiiParams::from_vectors(
        {0.0, 0.0625, 0.125, 0.25, 0.375, 0.5, 0.8125}, {1.0, 0.3, 0.2, 0.5, 0.1, 0.25, 0.05});
    PrandtlIshlinskii pi(params);
    const double amplitude = 1.0;
    const int quarter = 1024;
    std::vector<double> xs;
    for (int k = 0; k < 4 * quarter; ++k) {  // one period of the triangle 0 -> A -> -A -> 0
      const int phase = k % (4 * quarter);
      double x = phase <= quarter       ? double(phase) / quarter
                 : phase <= 3 * quarter ? 2.0 - double(phase) / quarter
                                        : double(phase) / quarter - 4.0;
      xs.push_back(amplitude * x);
    }
    for (double x : xs) pi.step(x);  // onto the loop
    pi.reset_dissipated_energy();
    double x_dp = 0.0, p_dx = 0.0;
    double x_previous = pi.input(), p_previous = pi.output();
    for (double x : xs) {
      const double p = pi.step(x);
      x_dp += 0.5 * (x + x_previous) * (p - p_previous);
      p_dx += 0.5 * (p + p_previous) * (x - x_previous);
      x_previous = x;
      p_previous = p;
    }
    std::cout << "[ measured ] triangle: energy " << pi.dissipated_energy() << ", oint x dp "
              << x_dp << ", relative difference " << std::fabs(pi.dissipated_energy() - x_dp) / x_dp
              << "\n";
    EXPECT_NEAR(pi.dissipated_energy(), x_dp, 1e-9 * x_dp);
    EXPECT_NEAR(-p_dx, x_dp, 1e-9 * x_dp);
  }
  // A sine with random thresholds: the trapezoids err by O(h^2) at each kink, so the agreement
  // improves with the sampling (1e-9 relative at 2^21 samples per period).
  {
    std::mt19937_64 generator(13);
    const PrandtlIshlinskiiParams params = random_params(generator, 16, 1.0, false);
    const int samples = 1 << 21;
    PrandtlIshlinskii pi(params);
    auto input = [&](int k) { return 1.5 * std::sin(2 * kPi * double(k) / samples); };
    for (int k = 0; k <= samples; ++k) pi.step(input(k));
    pi.reset_dissipated_energy();
    double x_dp = 0.0, x_previous = pi.input(), p_previous = pi.output();
    for (int k = 1; k <= samples; ++k) {
      const double x = input(k);
      const double p = pi.step(x);
      x_dp += 0.5 * (x + x_previous) * (p - p_previous);
      x_previous = x;
      p_previous = p;
    }
    std::cout << "[ measured ] sine: relative difference "
              << std::fabs(pi.dissipated_energy() - x_dp) / x_dp << "\n";
    EXPECT_NEAR(pi.dissipated_energy(), x_dp, 1e-9 * x_dp);
  }
}

TEST(Hysteresis, NonFiniteInputHoldsTheState) {
  PrandtlIshlinskii pi(PrandtlIshlinskiiParams::from_vectors({0.0, 0.5}, {1.0, 1.0}));
  const double before = pi.step(2.0);
  EXPECT_EQ(pi.step(std::nan("")), before);
  EXPECT_EQ(pi.step(INFINITY), before);
  EXPECT_EQ(pi.input(), 2.0);
}

TEST(Hysteresis, StepsAllocateNothingAndAreNoexcept) {
  std::mt19937_64 generator(17);
  const PrandtlIshlinskiiParams params = random_params(generator, 16, 1.0, false);
  PrandtlIshlinskii forward(params);
  PrandtlIshlinskii inverse(inverse_prandtl_ishlinskii(params));
  static_assert(noexcept(forward.step(1.0)), "the PI step must be noexcept");
  static_assert(noexcept(forward.inverse_play_states()), "must be noexcept");
  const long before = g_allocations.load();
  double sink = 0.0;
  for (int k = 0; k < 100000; ++k) {
    sink += inverse.step(forward.step(2.0 * std::sin(1e-3 * k) + 0.1 * std::sin(0.1 * k)));
    if (k % 1000 == 0) sink += forward.inverse_play_states()[3];
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_TRUE(std::isfinite(sink));
}

void expect_invalid(const std::vector<double>& r, const std::vector<double>& w,
                    const std::string& field) {
  try {
    PrandtlIshlinskiiParams::from_vectors(r, w);
    ADD_FAILURE() << "no exception for " << field;
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find(field), std::string::npos) << error.what();
  }
}

TEST(Hysteresis, BadParametersThrowNamingTheField) {
  expect_invalid({0.0, -0.1}, {1.0, 1.0}, "thresholds[1]");           // negative threshold
  expect_invalid({0.0, 0.5, 0.2}, {1.0, 1.0, 1.0}, "thresholds[2]");  // unsorted
  expect_invalid({0.0, 0.5, 0.5}, {1.0, 1.0, 1.0}, "strictly increasing");
  expect_invalid({0.1, 0.5}, {1.0, 1.0}, "thresholds[0]");           // r_0 != 0
  expect_invalid({0.0, 0.5}, {0.0, 1.0}, "weights[0]");              // zero first weight
  expect_invalid({0.0, 0.5, 1.0}, {1.0, -0.4, -0.6}, "weights[2]");  // W_2 = 0
  expect_invalid({0.0, 0.5, 1.0}, {1.0, -0.4, -0.6}, "not invertible");
  expect_invalid({0.0, std::nan("")}, {1.0, 1.0}, "thresholds[1]");  // NaN
  expect_invalid({0.0, 0.5}, {1.0, std::nan("")}, "weights[1]");
  expect_invalid({0.0, INFINITY}, {1.0, 1.0}, "thresholds[1]");
  expect_invalid(std::vector<double>(17, 0.0), std::vector<double>(17, 1.0), "play_count");
  expect_invalid({}, {}, "play_count");
  expect_invalid({0.0}, {1.0, 2.0}, "weights");  // length mismatch
  PrandtlIshlinskiiParams params;
  params.play_count = 0;
  EXPECT_THROW(PrandtlIshlinskii{params}, std::invalid_argument);
  EXPECT_THROW(PrandtlIshlinskii(PrandtlIshlinskiiParams{}, std::nan("")), std::invalid_argument);
  PrandtlIshlinskii pi(PrandtlIshlinskiiParams::from_vectors({0.0, 0.5}, {1.0, 1.0}));
  PrandtlIshlinskii::PlayStates incompatible{};
  incompatible[1] = 0.6;  // |y_1 - y_0| > r_1
  EXPECT_THROW(pi.set_play_states(incompatible), std::invalid_argument);
}

TEST(Hysteresis, DefaultIsTheIdentity) {
  PrandtlIshlinskii pi{PrandtlIshlinskiiParams{}};
  for (double x : {0.0, 1.5, -3.25, 1e-300}) EXPECT_EQ(pi.step(x), x);
  EXPECT_EQ(pi.dissipated_energy(), 0.0);
}

}  // namespace
}  // namespace phrod
