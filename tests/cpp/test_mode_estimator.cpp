// The on-line mode estimator (control/mode_estimator.hpp), its RLS
// (control/recursive_least_squares.hpp), the model refresh (control/model_refresh.hpp) and their
// C API: the RLS against a batch weighted least squares solved here with Eigen, the recovery of
// a known discrete second-order mode and tube, no heap in a step, frozen (never NaN) on data
// that does not excite, and every refusal with its sentence. The estimator on the simulated rig
// is tests/python/test_mode_estimator.py.
#include "phrod/control/mode_estimator.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "phrod/control/c_api.h"
#include "phrod/control/model_refresh.hpp"
#include "phrod/core/constants.hpp"

namespace {

using phrod::ModeEstimator;
using phrod::ModeEstimatorConfig;
using phrod::RecursiveLeastSquares;
using phrod::RlsConfig;
using phrod::RlsMatrix;
using phrod::RlsUpdate;
using phrod::RlsVector;

// z^2 - a1 z - a2 with the roots exp(s T) of the pair (f, zeta): written out here, from the
// definition, not taken from the estimator.
void pair_coefficients(double frequency_hz, double zeta, double period, double& a1, double& a2) {
  const double omega = 2.0 * phrod::kPi * frequency_hz;
  const std::complex<double> z =
      std::exp(std::complex<double>(-zeta * omega, omega * std::sqrt(1.0 - zeta * zeta)) * period);
  a1 = 2.0 * z.real();
  a2 = -std::norm(z);
}

void check_batch(double lambda) {
  RlsConfig config;
  config.forgetting_factor = lambda;
  config.initial_covariance = 10.0;  // a prior that still weighs: the batch must include it
  config.covariance_limit = 1e12;
  config.excitation_threshold = 0.0;
  RlsVector start;
  start << 0.3, -0.2, 0.1, 0.5, -0.4;
  RecursiveLeastSquares rls;
  rls.configure(config, start);
  std::mt19937 generator(7);
  std::normal_distribution<double> normal(0.0, 1.0);
  RlsVector truth;
  truth << 1.9, -0.95, 0.02, -0.04, 0.02;
  const int n = 400;
  std::vector<RlsVector> phis;
  std::vector<double> ys;
  for (int k = 0; k < n; ++k) {
    RlsVector phi;
    for (int i = 0; i < 5; ++i) phi[i] = normal(generator);
    const double y = phi.dot(truth) + 0.1 * normal(generator);
    phis.push_back(phi);
    ys.push_back(y);
    ASSERT_EQ(rls.update(phi, y), RlsUpdate::kUpdated);
  }
  // Batch: (lambda^n P0^-1 + sum lambda^(n-k) phi phi') theta = lambda^n P0^-1 theta0 + sum ...
  RlsMatrix normal_matrix = std::pow(lambda, n) / config.initial_covariance * RlsMatrix::Identity();
  RlsVector right = std::pow(lambda, n) / config.initial_covariance * start;
  for (int k = 0; k < n; ++k) {
    const double weight = std::pow(lambda, n - 1 - k);
    normal_matrix += weight * phis[k] * phis[k].transpose();
    right += weight * ys[k] * phis[k];
  }
  const RlsVector batch = normal_matrix.ldlt().solve(right);
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(rls.theta()[i], batch[i], 1e-11) << "theta " << i;
  // P is the inverse of the normal matrix.
  const RlsMatrix inverse = normal_matrix.inverse();
  EXPECT_LT((rls.covariance_factor() - inverse).norm(), 1e-10 * inverse.norm());
}

TEST(RecursiveLeastSquares, EqualsTheWeightedRegularisedBatchSolution) {
  check_batch(1.0);
  check_batch(0.98);
}

TEST(RecursiveLeastSquares, CovarianceIsTheBatchOneWithoutForgetting) {
  // lambda = 1, a vague prior: s^2 P S2 P = s^2 (Phi' Phi)^-1, the textbook covariance.
  RlsConfig config;
  config.forgetting_factor = 1.0;
  config.initial_covariance = 1e8;
  config.covariance_limit = 1e12;
  RecursiveLeastSquares rls;
  rls.configure(config, RlsVector::Zero());
  std::mt19937 generator(3);
  std::normal_distribution<double> normal(0.0, 1.0);
  RlsMatrix information = RlsMatrix::Zero();
  const int n = 2000;
  for (int k = 0; k < n; ++k) {
    RlsVector phi;
    for (int i = 0; i < 5; ++i) phi[i] = normal(generator);
    information += phi * phi.transpose();
    rls.update(phi, phi.sum() + 0.5 * normal(generator));
  }
  const RlsMatrix expected = rls.residual_variance() * information.inverse();
  EXPECT_LT((rls.parameter_covariance() - expected).norm(), 1e-6 * expected.norm());
  // And s^2 estimates the noise variance 0.25.
  EXPECT_NEAR(rls.residual_variance(), 0.25, 0.25 * 0.1);
}

// A known system at the estimator's rate (decimation 1, latency 0): the tube a continuous
// mass-spring-damper (pair 26 Hz, zeta 0.6, static gain g) driven by the voltage held over each
// period, sampled exactly: p[k] = a1 p[k-1] + a2 p[k-2] + h1 u[k-1] + h2 u[k-2] with h1 = s(T),
// h2 = s(2T) - (1 + a1) s(T) from its step response s(t) = g (1 - e^(-sigma t) (cos(wd t) +
// sigma / wd sin(wd t))) (the zero-order-hold equivalent, written out here); the deflection a
// discrete mode d[k] = c1 d[k-1] + c2 d[k-2] + e (p[k] - 2 p[k-1] + p[k-2]).
struct KnownSystem {
  double period = 1e-3;
  double mode_hz = 40.0, mode_zeta = 0.02;
  double tube_hz = 26.0, tube_zeta = 0.6;
  double gain = 5e-8;  // m/V
};

// The tube's accuracy on these data: the filter's discretisation (config_for), measured
// -3.1e-4 on the gain and -1.1e-3 on the pair; bounds with a margin of about 3.
constexpr double TUBE_GAIN_TOLERANCE = 1e-3;
constexpr double TUBE_PAIR_TOLERANCE = 3e-3;

double tube_step_response(const KnownSystem& system, double t) {
  const double omega = 2.0 * phrod::kPi * system.tube_hz;
  const double sigma = system.tube_zeta * omega;
  const double damped = omega * std::sqrt(1.0 - system.tube_zeta * system.tube_zeta);
  return system.gain * (1.0 - std::exp(-sigma * t) *
                                  (std::cos(damped * t) + sigma / damped * std::sin(damped * t)));
}

ModeEstimatorConfig config_for(const KnownSystem& system) {
  ModeEstimatorConfig config;
  config.sample_period = system.period;
  config.decimation = 1;
  config.tube_decimation = 1;
  config.latency_periods = 0;
  config.forgetting_factor = 1.0;
  config.sensor_noise = 0.0;         // the monitor takes no noise off (set where noise is added)
  config.initial_covariance = 1e10;  // a vague prior: the data decides
  config.covariance_limit = 1e12;
  config.first_mode_hz = 25.0;  // a wrong prior
  config.first_mode_damping_ratio = 0.1;
  config.static_gain = 8e-8;
  config.tube_frequency_hz = 40.0;
  config.tube_damping_ratio = 0.3;
  // The state-variable filter below the tube's pair: at 1 kHz its discretisation of the sampled
  // positions (their mean over the period) is O((2 pi f T)^2 / 12) for the content at f.
  config.tube_filter_hz = 20.0;
  return config;
}

// Steps `estimator` over `samples` periods of the system driven by a random voltage; the
// voltage given at step k is the one sent then, which moves the sample of step k + 1.
// `equation_noise_m`: white noise added to each recursion (the ARX's own equation error, for
// which least squares is unbiased and its covariance exact).
template <class Step>
void drive_with(Step step, const KnownSystem& system, int samples, double equation_noise_m,
                unsigned seed) {
  double a1, a2, c1, c2;
  pair_coefficients(system.tube_hz, system.tube_zeta, system.period, a1, a2);
  pair_coefficients(system.mode_hz, system.mode_zeta, system.period, c1, c2);
  const double h1 = tube_step_response(system, system.period);
  const double h2 = tube_step_response(system, 2.0 * system.period) - (1.0 + a1) * h1;
  const double e = -0.3;
  std::mt19937 generator(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  double p[3] = {0, 0, 0}, d[3] = {0, 0, 0};
  double previous_voltage = 0.0, older_voltage = 0.0;
  for (int k = 0; k < samples; ++k) {
    const double p_new = a1 * p[0] + a2 * p[1] + h1 * previous_voltage + h2 * older_voltage;
    const double d_new = c1 * d[0] + c2 * d[1] + e * (p_new - 2.0 * p[0] + p[1]) +
                         equation_noise_m * normal(generator);
    p[1] = p[0];
    p[0] = p_new;
    d[1] = d[0];
    d[0] = d_new;
    const double voltage = 20.0 * normal(generator);
    step(voltage, p_new, p_new + d_new);
    older_voltage = previous_voltage;
    previous_voltage = voltage;
  }
}

void drive(ModeEstimator& estimator, const KnownSystem& system, int samples,
           double equation_noise_m, unsigned seed) {
  drive_with([&](double v, double p, double t) { estimator.step(v, p, t); }, system, samples,
             equation_noise_m, seed);
}

TEST(ModeEstimator, RecoversAKnownDiscreteModeExactlyAndTheTubeWithoutNoise) {
  const KnownSystem system;
  auto estimator = std::make_unique<ModeEstimator>();
  ASSERT_STREQ(estimator->configure(config_for(system)), "");
  drive(*estimator, system, 3000, 0.0, 11);
  const phrod::ModeEstimate& e = estimator->estimate();
  EXPECT_EQ(e.status & (phrod::kEstimatorModeFromPrior | phrod::kEstimatorGainFromPrior), 0u);
  EXPECT_NEAR(e.first_mode_hz, system.mode_hz, 1e-6 * system.mode_hz);
  EXPECT_NEAR(e.first_mode_damping_ratio, system.mode_zeta, 1e-6 * system.mode_zeta);
  // The tube from its equation in filtered continuous time: exact but for the filter's
  // discretisation of the sampled positions, which a white voltage at 1 kHz (content up to
  // 500 Hz) makes the largest (at the rig's 10 kHz it is 100 times less: below).
  EXPECT_NEAR(e.static_gain, system.gain, TUBE_GAIN_TOLERANCE * system.gain);
  EXPECT_NEAR(e.tube_frequency_hz, system.tube_hz, TUBE_PAIR_TOLERANCE * system.tube_hz);
  EXPECT_NEAR(e.tube_damping_ratio, system.tube_zeta, TUBE_PAIR_TOLERANCE * system.tube_zeta);
}

TEST(ModeEstimator, WithEquationNoiseTheTruthLiesWithinFourStandardErrors) {
  // White equation error: least squares is unbiased and s^2 P S2 P its covariance, so the
  // delta-method standard errors of f, zeta and g must cover the truth (4 sigma, one seed).
  const KnownSystem system;
  auto estimator = std::make_unique<ModeEstimator>();
  ASSERT_STREQ(estimator->configure(config_for(system)), "");
  drive(*estimator, system, 20000, 2e-9, 5);
  const phrod::ModeEstimate& e = estimator->estimate();
  ASSERT_GT(e.first_mode_hz_standard_error, 0.0);
  ASSERT_GT(e.first_mode_damping_ratio_standard_error, 0.0);
  EXPECT_NEAR(e.first_mode_hz, system.mode_hz, 4.0 * e.first_mode_hz_standard_error);
  EXPECT_NEAR(e.first_mode_damping_ratio, system.mode_zeta,
              4.0 * e.first_mode_damping_ratio_standard_error);
  // And the errors are informative, not vacuous.
  EXPECT_LT(e.first_mode_hz_standard_error, 0.01 * system.mode_hz);
  EXPECT_LT(e.first_mode_damping_ratio_standard_error, 0.2 * system.mode_zeta);
}

// A tube carrying a fibre, in closed loop at 10 kHz under a collocated PD law on the noisy tube
// sensor (latency one period), a multisine on the reference: the loop feeds the sensors' white
// noise back into the voltage, colouring it, and the noise sits in the regressors. The plant,
// written here: M p'' + b p' + K p + mu d'' = u / f (the fibre's reaction: its rigid mass in M,
// mu its modal share) and d'' + 2 zeta w d' + w^2 d = -gamma p'' (its first mode on the moving
// base), integrated by RK4 over the held voltage; its static gain 1 / (f K) exactly.
struct ClosedLoopRecord {
  std::vector<double> voltage, tube, tip;
  double gain = 0.0;
};

ClosedLoopRecord closed_loop_record(double noise_m, unsigned seed) {
  const double period = 1e-4, mass = 1e-3 + 4.8e-6, damping = 0.2821, stiffness = 27.5713 * 1.1;
  const double force_factor = 755700.0, mu = 0.39 * 4.8e-6, gamma = 1.566;
  const double omega = 2.0 * phrod::kPi * 30.0, zeta = 0.0185;
  ClosedLoopRecord record;
  record.gain = 1.0 / (force_factor * stiffness);
  // [p, p', d, d'] -> its derivative for the voltage u: the accelerations from the 2 x 2 mass
  // matrix [[mass, mu], [gamma, 1]].
  auto derivative = [&](const Eigen::Vector4d& x, double u) {
    const double tube_force = u / force_factor - stiffness * x[0] - damping * x[1];
    const double mode_force = -omega * omega * x[2] - 2.0 * zeta * omega * x[3];
    const double determinant = mass - mu * gamma;
    const double p_acceleration = (tube_force - mu * mode_force) / determinant;
    const double d_acceleration = mode_force - gamma * p_acceleration;
    return Eigen::Vector4d(x[1], p_acceleration, x[3], d_acceleration);
  };
  std::mt19937 generator(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 2.0 * phrod::kPi);
  double phases[56];
  for (double& phase : phases) phase = uniform(generator);
  const int samples = 40000;
  std::vector<double> reference(samples);
  double peak = 0.0;
  for (int k = 0; k < samples; ++k) {
    double sum = 0.0;
    for (int line = 0; line < 56; ++line) {
      sum += std::sin(2.0 * phrod::kPi * (5.0 + line) * k * period + phases[line]);
    }
    reference[k] = sum;
    peak = std::fmax(peak, std::fabs(sum));
  }
  Eigen::Vector4d x = Eigen::Vector4d::Zero();
  double sampled_tube = 0.0, sampled_tip = 0.0, previous_tube = 0.0, velocity = 0.0;
  const double velocity_filter = std::exp(-2.0 * phrod::kPi * 1000.0 * period);
  for (int k = 0; k < samples; ++k) {
    // The samples used now are of the previous period (latency 1).
    const double used_tube = sampled_tube, used_tip = sampled_tip;
    sampled_tube = x[0] + noise_m * normal(generator);
    sampled_tip = x[0] + x[2] + noise_m * normal(generator);
    velocity =
        velocity_filter * velocity + (1.0 - velocity_filter) * (used_tube - previous_tube) / period;
    previous_tube = used_tube;
    const double target = 2e-6 * reference[k] / peak * std::fmin(k * period / 0.1, 1.0);
    const double force = 50.0 * (target - used_tube) + stiffness / 1.1 * target - 1.0 * velocity;
    const double u = force_factor * force;
    record.voltage.push_back(u);
    record.tube.push_back(used_tube);
    record.tip.push_back(used_tip);
    const double h = period / 10.0;
    for (int sub = 0; sub < 10; ++sub) {  // RK4 over the held voltage
      const Eigen::Vector4d k1 = derivative(x, u);
      const Eigen::Vector4d k2 = derivative(x + 0.5 * h * k1, u);
      const Eigen::Vector4d k3 = derivative(x + 0.5 * h * k2, u);
      const Eigen::Vector4d k4 = derivative(x + h * k3, u);
      x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
  }
  return record;
}

// The static gain of the block-mean ARX p[k] = a1 p[k-1] + a2 p[k-2] + b0 u[k] + b1 u[k-1] +
// b2 u[k-2] by batch least squares (the voltage delayed by latency + 1 = 2 periods; blocks of
// 50): what the estimator did before its state-variable filter, solved here apart.
double block_mean_arx_gain(const ClosedLoopRecord& record, int first) {
  const int n = 50, delay = 2;
  std::vector<double> u, p;
  for (int start = first; start + n + delay <= static_cast<int>(record.voltage.size());
       start += n) {
    double su = 0.0, sp = 0.0;
    for (int j = start; j < start + n; ++j) {
      su += record.voltage[j];
      sp += record.tube[j + delay];
    }
    u.push_back(su / n / 10.0);
    p.push_back(sp / n / 1e-6);
  }
  RlsMatrix normal_matrix = RlsMatrix::Zero();
  RlsVector right = RlsVector::Zero();
  for (std::size_t k = 2; k < p.size(); ++k) {
    RlsVector phi;
    phi << p[k - 1], p[k - 2], u[k], u[k - 1], u[k - 2];
    normal_matrix += phi * phi.transpose();
    right += phi * p[k];
  }
  const RlsVector theta = normal_matrix.ldlt().solve(right);
  return (theta[2] + theta[3] + theta[4]) / (1.0 - theta[0] - theta[1]) * 1e-6 / 10.0;
}

TEST(ModeEstimator, TubeGainUnbiasedInClosedLoopWithTheSensorsNoiseFedBack) {
  const ClosedLoopRecord record = closed_loop_record(20e-9, 3);
  // The problem is real here: the block-mean ARX on these data is biased beyond 2 %.
  const double arx = block_mean_arx_gain(record, 2000);
  EXPECT_GT(std::fabs(arx / record.gain - 1.0), 0.02) << "block-mean ARX gain " << arx;
  ModeEstimatorConfig config;  // the defaults: 10 kHz, blocks of 50, latency 1, 20 nm
  config.sensor_noise = 20e-9;
  auto estimator = std::make_unique<ModeEstimator>();
  ASSERT_STREQ(estimator->configure(config), "");
  for (std::size_t k = 0; k < record.voltage.size(); ++k) {
    estimator->step(record.voltage[k], record.tube[k], record.tip[k]);
  }
  const phrod::ModeEstimate& e = estimator->estimate();
  EXPECT_EQ(e.status & phrod::kEstimatorGainFromPrior, 0u);
  EXPECT_GT(e.tube_updates, 500);
  EXPECT_NEAR(e.static_gain / record.gain - 1.0, 0.0, 0.005)
      << "estimate " << e.static_gain << " against " << record.gain << " (old: " << arx << ")";
  EXPECT_GT(e.static_gain_standard_error, 0.0);
  EXPECT_NEAR(e.static_gain, record.gain, 4.0 * e.static_gain_standard_error);
  EXPECT_NEAR(e.first_mode_hz, 30.0, 0.005 * 30.0);
  // Told no noise, the same estimator is plain least squares on the filtered signals: the
  // compensation is what takes the regressors' noise bias off (it is larger without it).
  ModeEstimatorConfig uncompensated = config;
  uncompensated.sensor_noise = 0.0;
  uncompensated.excitation_threshold = 0.0;
  auto plain = std::make_unique<ModeEstimator>();
  ASSERT_STREQ(plain->configure(uncompensated), "");
  for (std::size_t k = 0; k < record.voltage.size(); ++k) {
    plain->step(record.voltage[k], record.tube[k], record.tip[k]);
  }
  std::printf("closed loop: gain error block-mean ARX %+.3f %%, filtered LS %+.3f %%, "
              "compensated %+.3f %% (standard error %.3f %%)\n",
              100.0 * (arx / record.gain - 1.0),
              100.0 * (plain->estimate().static_gain / record.gain - 1.0),
              100.0 * (e.static_gain / record.gain - 1.0),
              100.0 * e.static_gain_standard_error / record.gain);
}

TEST(ModeEstimator, TubeGainOfTheClosedLoopWithoutNoiseIsExact) {
  // The same loop, no noise: what is left is the filter's discretisation at 10 kHz.
  const ClosedLoopRecord record = closed_loop_record(0.0, 3);
  ModeEstimatorConfig config;
  config.sensor_noise = 0.0;
  config.excitation_threshold = 1e-9;
  auto estimator = std::make_unique<ModeEstimator>();
  ASSERT_STREQ(estimator->configure(config), "");
  for (std::size_t k = 0; k < record.voltage.size(); ++k) {
    estimator->step(record.voltage[k], record.tube[k], record.tip[k]);
  }
  const phrod::ModeEstimate& e = estimator->estimate();
  // Measured -1.3e-5.
  EXPECT_NEAR(e.static_gain / record.gain - 1.0, 0.0, 1e-4);
}

// The band monitor against its analytic value: a sinusoid at f puts 1 - sinc^2(pi f T_d) of
// its power within blocks of T_d (the block mean of sin(w t + phi) has the amplitude
// sinc(w T_d / 2)), the phases spread over the blocks.
double share_within_blocks(double frequency_hz, double block_s) {
  const double x = phrod::kPi * frequency_hz * block_s;
  const double sinc = std::sin(x) / x;
  return 1.0 - sinc * sinc;
}

TEST(ModeEstimator, OutOfBandShareIsTheAnalyticOneAndHoldsBothModels) {
  ModeEstimatorConfig config;  // 10 kHz, blocks of 50 (5 ms)
  config.sensor_noise = 0.0;
  for (const double frequency : {30.0, 138.3}) {
    config.out_of_band_limit = 1.0;  // measure only
    auto estimator = std::make_unique<ModeEstimator>();
    ASSERT_STREQ(estimator->configure(config), "");
    for (int k = 0; k < 40000; ++k) {
      const double t = k * 1e-4;
      estimator->step(0.0, 0.0, 1e-6 * std::sin(2.0 * phrod::kPi * frequency * t + 0.3));
    }
    EXPECT_NEAR(estimator->estimate().out_of_band_share, share_within_blocks(frequency, 5e-3), 0.01)
        << frequency << " Hz";
    EXPECT_EQ(estimator->estimate().status & phrod::kEstimatorOutOfBand, 0u);
  }
  // A loop that excites the model (a multisine 5-60 Hz on the tube, the tip's mode following)
  // and then oscillates at 138 Hz (a second mode destabilised, as the observer law did on a
  // fibre 19 % longer): flagged, and both models are held from then on.
  config.out_of_band_limit = 0.5;
  config.sensor_noise = 20e-9;
  auto estimator = std::make_unique<ModeEstimator>();
  ASSERT_STREQ(estimator->configure(config), "");
  std::mt19937 generator(2);
  std::uniform_real_distribution<double> uniform(0.0, 2.0 * phrod::kPi);
  std::normal_distribution<double> normal(0.0, 1.0);
  double phases[56];
  for (double& phase : phases) phase = uniform(generator);
  long mode_updates = 0, tube_updates = 0;
  double frequency_before = 0.0, gain_before = 0.0;
  for (int k = 0; k < 40000; ++k) {
    const double t = k * 1e-4;
    double tube = 0.0, deflection = 0.0;
    for (int line = 0; line < 56; ++line) {
      const double w = 2.0 * phrod::kPi * (5.0 + line);
      tube += 3e-8 * std::sin(w * t + phases[line]);
      deflection += 3e-8 * std::sin(w * t + phases[line] - 0.5) * (line < 30 ? 1.0 : 0.3);
    }
    if (k >= 20000) deflection += 3e-6 * std::sin(2.0 * phrod::kPi * 138.3 * t);
    if (k == 20000) {
      const phrod::ModeEstimate& e = estimator->estimate();
      EXPECT_EQ(e.status & phrod::kEstimatorOutOfBand, 0u) << "share " << e.out_of_band_share;
      EXPECT_GT(e.mode_updates, 0);
      EXPECT_GT(e.tube_updates, 0);
    }
    if (k == 24000) {  // 0.4 s into the oscillation: the window sees it
      mode_updates = estimator->estimate().mode_updates;
      tube_updates = estimator->estimate().tube_updates;
      frequency_before = estimator->estimate().first_mode_hz;
      gain_before = estimator->estimate().static_gain;
    }
    estimator->step(tube * 4e7, tube + 20e-9 * normal(generator),
                    tube + deflection + 20e-9 * normal(generator));
  }
  const phrod::ModeEstimate& e = estimator->estimate();
  EXPECT_NE(e.status & phrod::kEstimatorOutOfBand, 0u) << "share " << e.out_of_band_share;
  EXPECT_GT(e.out_of_band_share, 0.8);
  EXPECT_EQ(e.mode_updates, mode_updates);
  EXPECT_EQ(e.tube_updates, tube_updates);
  EXPECT_EQ(e.first_mode_hz, frequency_before);
  EXPECT_EQ(e.static_gain, gain_before);
}

TEST(ModeEstimator, StepAllocatesNothing) {
  const KnownSystem system;
  auto estimator = std::make_unique<ModeEstimator>();
  ASSERT_STREQ(estimator->configure(config_for(system)), "");
  std::vector<double> voltage(5000), tube(5000), tip(5000);
  for (int k = 0; k < 5000; ++k) {  // three tones: five directions excited
    voltage[k] = 10.0 * std::sin(0.37 * k) + 5.0 * std::sin(1.3 * k) + 5.0 * std::sin(2.1 * k);
    tube[k] = 1e-6 * std::sin(0.37 * k - 0.2) + 2e-7 * std::sin(2.1 * k - 0.3);
    tip[k] = 1.2e-6 * std::sin(0.37 * k - 0.4) + 1e-7 * std::sin(1.3 * k) +
             3e-7 * std::sin(2.1 * k - 1.0);
  }
  const long before = g_allocations.load();
  for (int k = 0; k < 5000; ++k) estimator->step(voltage[k], tube[k], tip[k]);
  estimator->step(std::nan(""), 0.0, 0.0);
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_GT(estimator->estimate().mode_updates, 0);
}

TEST(ModeEstimator, HeldAtItsPriorNeverNaNOnDataThatDoesNotExcite) {
  ModeEstimatorConfig config;  // the defaults: 10 kHz, decimation 10
  auto estimator = std::make_unique<ModeEstimator>();
  ASSERT_STREQ(estimator->configure(config), "");
  // At rest, then at a constant offset: no direction of either regression is excited.
  std::uint32_t status = 0;
  for (int k = 0; k < 20000; ++k) {
    const double offset = k < 10000 ? 0.0 : 1e-6;
    status = estimator->step(offset * 2e7, offset, offset);
  }
  const phrod::ModeEstimate& e = estimator->estimate();
  EXPECT_NE(status & phrod::kEstimatorModeNotExcited, 0u);
  EXPECT_NE(status & phrod::kEstimatorTubeNotExcited, 0u);
  EXPECT_EQ(e.mode_updates, 0);
  EXPECT_EQ(e.tube_updates, 0);
  EXPECT_EQ(e.first_mode_hz, config.first_mode_hz);
  EXPECT_EQ(e.first_mode_damping_ratio, config.first_mode_damping_ratio);
  EXPECT_EQ(e.static_gain, config.static_gain);
  EXPECT_NE(e.status & phrod::kEstimatorModeFromPrior, 0u);
  // A single sinusoid excites two directions of five: still held.
  for (int k = 0; k < 20000; ++k) {
    const double x = 1e-6 * std::sin(2.0 * phrod::kPi * 10.0 * k * 1e-4);
    estimator->step(x * 2e7, x, 1.01 * x);
  }
  EXPECT_EQ(estimator->estimate().mode_updates, 0);
  // Non-finite samples are skipped and flagged, the estimate stays finite.
  status = estimator->step(std::nan(""), std::nan(""), INFINITY);
  EXPECT_NE(status & phrod::kEstimatorSampleSkipped, 0u);
  EXPECT_TRUE(std::isfinite(estimator->estimate().first_mode_hz));
  EXPECT_TRUE(std::isfinite(estimator->estimate().static_gain));
}

TEST(ModeEstimatorCApi, BadConfigurationRefusedWithTheFieldNamed) {
  phrod_estimator_config config;
  phrod_estimator_default_config(&config);
  alignas(64) static unsigned char buffer[1 << 16];
  ASSERT_LE(phrod_estimator_size(), sizeof(buffer));
  phrod_estimator* estimator = nullptr;
  ASSERT_EQ(phrod_estimator_init(buffer, sizeof(buffer), &config, &estimator), PHROD_OK);
  struct Case {
    const char* field;
    void (*spoil)(phrod_estimator_config&);
  };
  const Case cases[] = {
      {"forgetting_factor", [](phrod_estimator_config& c) { c.forgetting_factor = 1.5; }},
      {"decimation", [](phrod_estimator_config& c) { c.decimation = 0; }},
      {"latency_periods", [](phrod_estimator_config& c) { c.latency_periods = 16; }},
      {"initial_covariance", [](phrod_estimator_config& c) { c.initial_covariance = -1.0; }},
      {"covariance_limit", [](phrod_estimator_config& c) { c.covariance_limit = 1.0; }},
      {"excitation_threshold", [](phrod_estimator_config& c) { c.excitation_threshold = NAN; }},
      {"first_mode_hz", [](phrod_estimator_config& c) { c.first_mode_hz = 600.0; }},
      {"first_mode_damping_ratio",
       [](phrod_estimator_config& c) { c.first_mode_damping_ratio = 1.0; }},
      {"static_gain", [](phrod_estimator_config& c) { c.static_gain = 0.0; }},
      {"sample_period", [](phrod_estimator_config& c) { c.sample_period = INFINITY; }},
      {"tube_filter_hz", [](phrod_estimator_config& c) { c.tube_filter_hz = 900.0; }},
      {"out_of_band_limit", [](phrod_estimator_config& c) { c.out_of_band_limit = 0.0; }},
  };
  for (const Case& c : cases) {
    phrod_estimator_config bad = config;
    c.spoil(bad);
    phrod_estimator* other = nullptr;
    EXPECT_EQ(phrod_estimator_init(buffer, sizeof(buffer), &bad, &other),
              PHROD_ERROR_INVALID_CONFIG)
        << c.field;
    EXPECT_NE(std::string(phrod_last_error()).find(c.field), std::string::npos)
        << c.field << ": " << phrod_last_error();
    EXPECT_EQ(other, nullptr);
  }
  EXPECT_EQ(phrod_estimator_init(buffer, 8, &config, &estimator), PHROD_ERROR_BUFFER_TOO_SMALL);
  EXPECT_EQ(phrod_estimator_step(nullptr, 0, 0, 0, nullptr), PHROD_ERROR_NULL_POINTER);
  phrod_estimate estimate;
  EXPECT_EQ(phrod_estimator_read(estimator, &estimate), PHROD_OK);
  EXPECT_EQ(estimate.first_mode_hz, config.first_mode_hz);
}

// A reduced model of the form reduced_model.hpp derives, built by hand.
phrod::ReducedModel hand_model(double mode_hz, double zeta, double stiffness) {
  const double mass = 1e-3, damping = 0.28;
  const double omega = 2.0 * phrod::kPi * mode_hz;
  phrod::ReducedModel model;
  model.B << 0.0, 1.0 / mass, 0.0, -1.0 / mass;
  model.A << 0, 1, 0, 0,                                               //
      -stiffness / mass, -damping / mass, 0.005 * omega * omega, 0.0,  //
      0, 0, 0, 1,                                                      //
      stiffness / mass, damping / mass, -omega * omega, -2.0 * zeta * omega;
  return model;
}

TEST(ModelRefresh, MovesTheBendingPairAndTheStiffnessExactly) {
  const phrod::ReducedModel model = hand_model(30.0, 0.01, 27.5);
  ASSERT_TRUE(model.valid());
  phrod::ReducedModel refreshed;
  const long before = g_allocations.load();
  ASSERT_TRUE(phrod::refresh_reduced_model(model, 36.0, 0.02, 23.4, refreshed));
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_NEAR(refreshed.first_mode_frequency_hz(), 36.0, 1e-8);
  EXPECT_NEAR(refreshed.first_mode_damping_ratio(), 0.02, 1e-9);
  EXPECT_NEAR(refreshed.stiffness(), 23.4, 1e-12);
  EXPECT_TRUE(refreshed.valid());
  // The static rows keep the rest state p = F / K, delta = 0.
  const Eigen::Vector2d dc = refreshed.dc_gain();
  EXPECT_NEAR(dc[0], 1.0 / 23.4, 1e-9);
  EXPECT_NEAR(dc[1], 1.0 / 23.4, 1e-9);
  // <= 0 keeps a part; bad inputs refused, the output untouched.
  phrod::ReducedModel kept;
  ASSERT_TRUE(phrod::refresh_reduced_model(model, 0.0, 0.0, 0.0, kept));
  EXPECT_EQ((kept.A - model.A).norm(), 0.0);
  EXPECT_FALSE(phrod::refresh_reduced_model(model, 36.0, 1.5, 23.4, refreshed));
  EXPECT_FALSE(phrod::refresh_reduced_model(model, std::nan(""), 0.02, 23.4, refreshed));
}

TEST(ModeEstimatorCApi, RefreshConfigMovesTheControllersModelToTheEstimate) {
  // An estimator fed the known system (decimation 1), then the observer law's configuration
  // refreshed from it: the model's mode and K become the estimate's, the rest is kept.
  const KnownSystem system;
  phrod_estimator_config config;
  phrod_estimator_default_config(&config);
  config.sample_period = system.period;
  config.decimation = config.tube_decimation = 1;
  config.latency_periods = 0;
  config.forgetting_factor = 1.0;
  config.sensor_noise = 0.0;
  config.initial_covariance = 1e10;
  config.covariance_limit = 1e12;
  config.first_mode_hz = 25.0;
  config.tube_frequency_hz = 40.0;
  config.tube_damping_ratio = 0.3;
  config.tube_filter_hz = 20.0;
  phrod_estimator* estimator = nullptr;
  ASSERT_EQ(phrod_estimator_create(&config, &estimator), PHROD_OK) << phrod_last_error();
  phrod_controller_config controller;
  phrod_controller_default_config(&controller);
  const phrod::ReducedModel model = hand_model(30.0, 0.01, 27.5);
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) controller.model_a[4 * i + j] = model.A(i, j);
    controller.model_b[i] = model.B[i];
  }
  // Still at its prior: nothing to move, the configuration unchanged.
  phrod_controller_config unchanged = controller;
  ASSERT_EQ(phrod_estimator_refresh_config(estimator, &unchanged), PHROD_OK);
  EXPECT_EQ(unchanged.stiffness, controller.stiffness);
  EXPECT_EQ(unchanged.model_a[14], controller.model_a[14]);
  drive_with([&](double v, double p,
                 double t) { phrod_estimator_step(estimator, v, p, t, nullptr); },
             system, 3000, 0.0, 11);
  ASSERT_EQ(phrod_estimator_refresh_config(estimator, &controller), PHROD_OK) << phrod_last_error();
  phrod::ReducedModel refreshed;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) refreshed.A(i, j) = controller.model_a[4 * i + j];
    refreshed.B[i] = controller.model_b[i];
  }
  EXPECT_NEAR(refreshed.first_mode_frequency_hz(), system.mode_hz, 1e-5 * system.mode_hz);
  EXPECT_NEAR(refreshed.first_mode_damping_ratio(), system.mode_zeta, 1e-5 * system.mode_zeta);
  const double stiffness = 1.0 / (controller.force_factor * system.gain);
  EXPECT_NEAR(controller.stiffness, stiffness, TUBE_GAIN_TOLERANCE * stiffness);
  EXPECT_NEAR(refreshed.stiffness(), stiffness, TUBE_GAIN_TOLERANCE * stiffness);
  EXPECT_EQ(refreshed.B, model.B);
  // A configuration whose model is not a reduced model is refused, unchanged.
  phrod_controller_config bad = controller;
  bad.model_b[1] = -1.0;
  EXPECT_EQ(phrod_estimator_refresh_config(estimator, &bad), PHROD_ERROR_INVALID_VALUE);
  EXPECT_NE(std::string(phrod_last_error()).find("model_a/model_b"), std::string::npos);
  EXPECT_EQ(bad.stiffness, controller.stiffness);
  phrod_estimator_destroy(estimator);
}

}  // namespace
