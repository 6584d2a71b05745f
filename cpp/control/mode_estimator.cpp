// On-line estimation of the first bending mode and the tube's static gain (mode_estimator.hpp).
// Nothing here allocates: the two RLS models and the histories are fixed-size members.
#include "phrod/control/mode_estimator.hpp"

#include <cmath>
#include <complex>

#include "phrod/core/constants.hpp"

namespace phrod {
namespace {

// Delay, in periods, from the voltage sent to the first sample it moves: the sample used at
// period k is of time (k - s) T, the position then integrates the voltages sent up to k - s - 1.
int voltage_delay(int latency_periods) { return latency_periods + 1; }

// The continuous pole pair (w, zeta) of z^2 - a1 z - a2 at the period T. False unless the roots
// are a complex pair strictly inside the unit circle (a lightly damped mode).
bool resonant_pair(double a1, double a2, double period, double& omega, double& zeta) {
  const double discriminant = a1 * a1 + 4.0 * a2;
  if (!(discriminant < 0.0) || !(a2 < 0.0) || !(a2 > -1.0)) return false;
  const double log_radius = 0.5 * std::log(-a2);                              // Re(log z)
  const double angle = std::atan2(0.5 * std::sqrt(-discriminant), 0.5 * a1);  // Im(log z)
  const double magnitude = std::hypot(log_radius, angle);
  if (!(magnitude > 0.0)) return false;
  omega = magnitude / period;
  zeta = -log_radius / magnitude;
  return std::isfinite(omega) && std::isfinite(zeta);
}

// z^2 - a1 z - a2 with the roots exp(s T), s the pair of (w, zeta).
void discrete_pair(double frequency_hz, double damping, double period, double& a1, double& a2) {
  const double omega = 2.0 * kPi * frequency_hz;
  const std::complex<double> s(-damping * omega,
                               omega * std::sqrt(std::fmax(1.0 - damping * damping, 0.0)));
  const std::complex<double> z = std::exp(s * period);
  if (damping < 1.0) {
    a1 = 2.0 * z.real();
    a2 = -std::norm(z);
  } else {  // two real roots
    const double root = omega * std::sqrt(damping * damping - 1.0);
    const double z1 = std::exp((-damping * omega + root) * period);
    const double z2 = std::exp((-damping * omega - root) * period);
    a1 = z1 + z2;
    a2 = -z1 * z2;
  }
}

bool positive_finite(double value) { return std::isfinite(value) && value > 0.0; }

// The state-variable filter F(s) = wc^3 / (s + wc)^3 with the normalised states
// [x_f, x_f' / wc, x_f'' / wc^2], discretised exactly for an input held over the period:
// [Phi Gamma; 0 1] = exp([A B; 0 0] T) by scaling and squaring with a Taylor series (the
// normalised matrix has norm ~7 wc T <= 2.2, fixed-size: no heap).
void held_input_filter(double cutoff_hz, double period, Eigen::Matrix3d& transition,
                       Eigen::Vector3d& input) {
  const double wt = 2.0 * kPi * cutoff_hz * period;
  Eigen::Matrix4d generator = Eigen::Matrix4d::Zero();
  generator(0, 1) = generator(1, 2) = wt;
  generator(2, 0) = -wt;
  generator(2, 1) = generator(2, 2) = -3.0 * wt;
  generator(2, 3) = wt;
  int squarings = 0;
  double norm = generator.cwiseAbs().rowwise().sum().maxCoeff();
  while (norm > 0.25 && squarings < 30) {
    norm *= 0.5;
    ++squarings;
  }
  const Eigen::Matrix4d scaled = generator / std::ldexp(1.0, squarings);
  Eigen::Matrix4d term = Eigen::Matrix4d::Identity(), sum = Eigen::Matrix4d::Identity();
  for (int k = 1; k <= 14; ++k) {
    term = (term * scaled / static_cast<double>(k)).eval();
    sum += term;
  }
  for (int k = 0; k < squarings; ++k) sum = (sum * sum).eval();
  transition = sum.topLeftCorner<3, 3>();
  input = sum.block<3, 1>(0, 3);
}

// The filter states' stationary covariance for a unit white sample noise entering as the mean
// of two consecutive samples (as the positions do): z = [x; n_prev] with
// z+ = [Phi Gamma/2; 0 0] z + [Gamma/2; 1] n, X = F X F' + g g' by doubling (50 steps: the
// filter's pole radius exp(-wc T) ^ (2^50) is nothing). Fixed size, bounded.
Eigen::Matrix3d filtered_noise_covariance(const Eigen::Matrix3d& transition,
                                          const Eigen::Vector3d& input) {
  Eigen::Matrix4d step = Eigen::Matrix4d::Zero();
  step.topLeftCorner<3, 3>() = transition;
  step.block<3, 1>(0, 3) = 0.5 * input;
  Eigen::Vector4d entry;
  entry << 0.5 * input, 1.0;
  Eigen::Matrix4d covariance = entry * entry.transpose();
  for (int k = 0; k < 50; ++k) {
    covariance += step * covariance * step.transpose();
    step = (step * step).eval();
  }
  return covariance.topLeftCorner<3, 3>();
}

}  // namespace

const char* ModeEstimatorConfig::check() const noexcept {
  if (!positive_finite(sample_period)) return "sample_period must be finite and > 0 (s)";
  if (decimation < 1 || decimation > 1000) return "decimation must lie in 1..1000 (periods)";
  if (tube_decimation < 1 || tube_decimation > 1000) {
    return "tube_decimation must lie in 1..1000 (periods)";
  }
  if (latency_periods < 0 || latency_periods > 15) return "latency_periods must lie in 0..15";
  RlsConfig rls;
  rls.forgetting_factor = forgetting_factor;
  rls.initial_covariance = initial_covariance;
  rls.covariance_limit = covariance_limit;
  rls.excitation_threshold = excitation_threshold;
  const char* problem = rls.check();
  if (problem[0] != '\0') return problem;
  if (!positive_finite(position_scale)) return "position_scale must be finite and > 0 (m)";
  if (!positive_finite(voltage_scale)) return "voltage_scale must be finite and > 0 (V)";
  if (!(std::isfinite(sensor_noise) && sensor_noise >= 0.0)) {
    return "sensor_noise must be finite and >= 0 (m, per sample)";
  }
  const double nyquist_hz = 0.5 / (sample_period * decimation);
  if (!positive_finite(first_mode_hz) || !(first_mode_hz < nyquist_hz)) {
    return "first_mode_hz must be > 0 and below the estimator's Nyquist rate "
           "1 / (2 sample_period decimation) (Hz)";
  }
  if (!(first_mode_damping_ratio > 0.0 && first_mode_damping_ratio < 1.0)) {
    return "first_mode_damping_ratio must lie in (0, 1) (a resonant mode)";
  }
  if (!positive_finite(static_gain)) return "static_gain must be finite and > 0 (m/V)";
  if (!positive_finite(tube_filter_hz) || !(tube_filter_hz <= 0.05 / sample_period)) {
    return "tube_filter_hz must be > 0 and <= 0.05 / sample_period (Hz: the filter's pole "
           "well inside the control rate)";
  }
  if (!positive_finite(tube_frequency_hz) || !(tube_frequency_hz < 0.5 / sample_period)) {
    return "tube_frequency_hz must be > 0 and below the control rate's Nyquist rate "
           "1 / (2 sample_period) (Hz)";
  }
  if (!(out_of_band_limit > 0.0 && out_of_band_limit <= 1.0)) {
    return "out_of_band_limit must lie in (0, 1] (1: no check)";
  }
  if (!(std::isfinite(tube_damping_ratio) && tube_damping_ratio > 0.0 &&
        tube_damping_ratio != 1.0 && tube_damping_ratio < 100.0)) {
    return "tube_damping_ratio must lie in (0, 100) and not be exactly 1";
  }
  return "";
}

const char* ModeEstimator::configure(const ModeEstimatorConfig& config) noexcept {
  const char* problem = config.check();
  if (problem[0] != '\0') return problem;
  config_ = config;
  configured_ = true;
  const double period = config.sample_period * config.decimation;
  RlsConfig rls;
  rls.forgetting_factor = config.forgetting_factor;
  rls.initial_covariance = config.initial_covariance;
  rls.covariance_limit = config.covariance_limit;
  rls.excitation_threshold = config.excitation_threshold;

  // The mode's regressors' noise covariance (block means of white noise: variance sigma^2 / n,
  // white from block to block): [d1, d2, p0, p1, p2], d = tip - tube, has 2 v on d and v on p,
  // and d[k-1] and p[k-1] share the tube's noise with the opposite sign (-v).
  const double ratio = config.sensor_noise / config.position_scale;
  const double v = ratio * ratio / config.decimation;

  // The tube: the filter, the prior th = [1/g, 2 zeta_t wc / w_t / g, (wc / w_t)^2 / g, 0, 0]
  // (normalised), and the filtered regressors' noise [p_f, p_f' / wc, p_f'' / wc^2, d_f,
  // d_f' / wc]: r^2 X on p's, 2 r^2 X on d's (tip and tube noise), -r^2 X between them (the
  // tube's noise enters d with the opposite sign).
  held_input_filter(config.tube_filter_hz, config.sample_period, filter_transition_, filter_input_);
  tube_warmup_ = static_cast<long>(
      std::ceil(12.0 / (2.0 * kPi * config.tube_filter_hz * config.sample_period)));
  const double inverse_gain = config.position_scale / (config.voltage_scale * config.static_gain);
  const double cutoff_ratio = config.tube_filter_hz / config.tube_frequency_hz;
  RlsVector tube_prior;
  tube_prior << inverse_gain, inverse_gain * 2.0 * config.tube_damping_ratio * cutoff_ratio,
      inverse_gain * cutoff_ratio * cutoff_ratio, 0.0, 0.0;
  const Eigen::Matrix3d unit = filtered_noise_covariance(filter_transition_, filter_input_);
  RlsMatrix tube_noise = RlsMatrix::Zero();
  const double r2 = ratio * ratio;
  tube_noise.topLeftCorner<3, 3>() = r2 * unit;
  tube_noise.bottomRightCorner<2, 2>() = 2.0 * r2 * unit.topLeftCorner<2, 2>();
  tube_noise.topRightCorner<3, 2>() = -r2 * unit.topLeftCorner<3, 2>();
  tube_noise.bottomLeftCorner<2, 3>() = -r2 * unit.topLeftCorner<2, 3>();
  tube_.configure(rls, tube_prior, tube_noise);
  double a1 = 0.0, a2 = 0.0;
  discrete_pair(config.first_mode_hz, config.first_mode_damping_ratio, period, a1, a2);
  const double e = -(1.0 + a1 - a2) / 4.0;
  RlsVector mode_prior;
  mode_prior << a1, a2, e, -2.0 * e, e;
  RlsMatrix mode_noise = RlsMatrix::Zero();
  mode_noise(0, 0) = mode_noise(1, 1) = 2.0 * v;
  mode_noise(2, 2) = mode_noise(3, 3) = mode_noise(4, 4) = v;
  mode_noise(0, 3) = mode_noise(3, 0) = -v;
  mode_noise(1, 4) = mode_noise(4, 1) = -v;
  mode_.configure(rls, mode_prior, mode_noise);
  reset();
  return "";
}

void ModeEstimator::reset() noexcept {
  mode_.reset();
  tube_.reset();
  estimate_ = ModeEstimate{};
  estimate_.first_mode_hz = config_.first_mode_hz;
  estimate_.first_mode_damping_ratio = config_.first_mode_damping_ratio;
  estimate_.static_gain = config_.static_gain;
  estimate_.tube_frequency_hz = config_.tube_frequency_hz;
  estimate_.tube_damping_ratio = config_.tube_damping_ratio;
  for (double& v : voltages_) v = 0.0;
  voltage_count_ = 0;
  sum_tube_ = sum_tip_ = 0.0;
  block_count_ = 0;
  history_ = 0;
  sum_deflection_square_ = 0.0;
  band_count_ = band_sum_ = band_square_ = band_within_ = 0.0;
  restart_tube();
}

void ModeEstimator::restart_tube() noexcept {
  voltage_state_.setZero();
  tube_state_.setZero();
  deflection_state_.setZero();
  last_tube_ = last_deflection_ = 0.0;
  tube_steps_ = 0;
  tube_count_ = 0;
}

std::uint32_t ModeEstimator::step(double voltage, double tube, double tip) noexcept {
  if (!configured_) return kEstimatorRejected;
  ++estimate_.steps;
  // The voltage line: voltages_[j] was sent j periods ago.
  for (int j = kMaxLatency + 1; j > 0; --j) voltages_[j] = voltages_[j - 1];
  voltages_[0] = voltage;
  if (voltage_count_ <= kMaxLatency + 1) ++voltage_count_;
  const int delay = voltage_delay(config_.latency_periods);
  if (!std::isfinite(voltage) || !std::isfinite(tube) || !std::isfinite(tip)) {
    // A gap: the blocks and the histories restart (the regressors need consecutive samples).
    block_count_ = 0;
    sum_tube_ = sum_tip_ = sum_deflection_square_ = 0.0;
    history_ = 0;
    voltage_count_ = 0;
    restart_tube();
    estimate_.status |= kEstimatorSampleSkipped;
    return estimate_.status;
  }
  estimate_.status &= ~static_cast<std::uint32_t>(kEstimatorSampleSkipped);
  if (voltage_count_ <= delay) return estimate_.status;  // the aligned voltage is not known yet

  // The tube's filters: the voltage held over the period that ends at this sample, the
  // positions as the mean of this sample and the previous one (the same interval).
  const double position = tube / config_.position_scale;
  const double deflection = (tip - tube) / config_.position_scale;
  if (tube_steps_ == 0) {  // the first sample after a (re)start: no previous one
    last_tube_ = position;
    last_deflection_ = deflection;
  }
  voltage_state_ = filter_transition_ * voltage_state_ +
                   filter_input_ * (voltages_[delay] / config_.voltage_scale);
  tube_state_ = filter_transition_ * tube_state_ + filter_input_ * (0.5 * (position + last_tube_));
  deflection_state_ = filter_transition_ * deflection_state_ +
                      filter_input_ * (0.5 * (deflection + last_deflection_));
  last_tube_ = position;
  last_deflection_ = deflection;
  ++tube_steps_;
  if (tube_steps_ > tube_warmup_ && ++tube_count_ >= config_.tube_decimation &&
      !(estimate_.status & kEstimatorOutOfBand)) {
    tube_count_ = 0;
    RlsVector phi;
    phi << tube_state_[0], tube_state_[1], tube_state_[2], deflection_state_[0],
        deflection_state_[1];
    const RlsUpdate result = tube_.update(phi, voltage_state_[0]);
    estimate_.tube_excitation = tube_.excitation();
    estimate_.status &= ~static_cast<std::uint32_t>(kEstimatorTubeNotExcited | kEstimatorRejected);
    if (result == RlsUpdate::kNotExcited) estimate_.status |= kEstimatorTubeNotExcited;
    if (result == RlsUpdate::kRejected) estimate_.status |= kEstimatorRejected;
    if (result == RlsUpdate::kUpdated) {
      ++estimate_.tube_updates;
      publish_tube();
    }
  }

  // The mode's block.
  sum_tube_ += tube;
  sum_tip_ += tip;
  sum_deflection_square_ += deflection * deflection;
  if (++block_count_ < config_.decimation) return estimate_.status;
  const double n = static_cast<double>(config_.decimation);
  update_band(n);
  for (int j = 2; j > 0; --j) {
    p_[j] = p_[j - 1];
    d_[j] = d_[j - 1];
  }
  p_[0] = sum_tube_ / n / config_.position_scale;
  d_[0] = (sum_tip_ - sum_tube_) / n / config_.position_scale;
  sum_tube_ = sum_tip_ = 0.0;
  block_count_ = 0;
  if (history_ < 3) ++history_;
  if (history_ < 3) return estimate_.status;
  if (estimate_.status & kEstimatorOutOfBand) return estimate_.status;  // held
  RlsVector mode_phi;
  mode_phi << d_[1], d_[2], p_[0], p_[1], p_[2];
  const RlsUpdate mode_result = mode_.update(mode_phi, d_[0]);
  estimate_.mode_excitation = mode_.excitation();
  estimate_.status &=
      ~static_cast<std::uint32_t>(kEstimatorModeNotExcited | kEstimatorCovarianceBounded);
  if (mode_result == RlsUpdate::kNotExcited) estimate_.status |= kEstimatorModeNotExcited;
  if (mode_result == RlsUpdate::kRejected) estimate_.status |= kEstimatorRejected;
  if (tube_.covariance_bounded() || mode_.covariance_bounded()) {
    estimate_.status |= kEstimatorCovarianceBounded;
  }
  if (mode_result == RlsUpdate::kUpdated) {
    ++estimate_.mode_updates;
    publish_mode();
  }
  return estimate_.status;
}

void ModeEstimator::update_band(double n) noexcept {
  // The block's deflection (normalised): its sum (from the block's tube and tip sums, before
  // they are cleared) and its sum of squares; within the block, sum d^2 - (sum d)^2 / n.
  const double sum = (sum_tip_ - sum_tube_) / config_.position_scale;
  const double within = std::fmax(sum_deflection_square_ - sum * sum / n, 0.0);
  sum_deflection_square_ = 0.0;
  const double lambda = config_.forgetting_factor;
  band_count_ = lambda * band_count_ + n;
  band_sum_ = lambda * band_sum_ + sum;
  band_square_ = lambda * band_square_ + (within + sum * sum / n);
  band_within_ = lambda * band_within_ + within;
  // The sensors' noise on d (2 sigma^2 per sample, white) is all variance, (n - 1) / n of it
  // within the blocks: taken off both, so that a loop at rest is not "out of band".
  const double ratio = config_.sensor_noise / config_.position_scale;
  const double noise = 2.0 * ratio * ratio;
  const double mean = band_sum_ / band_count_;
  const double total = band_square_ / band_count_ - mean * mean - noise;
  const double inside = band_within_ / band_count_ - noise * (n - 1.0) / n;
  double share = 0.0;
  if (total > noise && std::isfinite(total) && std::isfinite(inside)) {
    share = std::fmax(inside, 0.0) / total;
  }
  estimate_.out_of_band_share = share;
  if (config_.out_of_band_limit < 1.0 && share > config_.out_of_band_limit) {
    estimate_.status |= kEstimatorOutOfBand;
  } else {
    estimate_.status &= ~static_cast<std::uint32_t>(kEstimatorOutOfBand);
  }
}

void ModeEstimator::publish_mode() noexcept {
  const double period = config_.sample_period * config_.decimation;
  const RlsVector& theta = mode_.theta();
  double omega = 0.0, zeta = 0.0;
  if (!resonant_pair(theta[0], theta[1], period, omega, zeta)) {
    estimate_.status |= kEstimatorModeNotResonant;
    return;
  }
  // Delta method: the Jacobian of (w, zeta) in (c1, c2) by central differences (the map is
  // smooth inside the resonant region; a step 1e-7 is far inside it for any published pair).
  const RlsMatrix covariance = mode_.parameter_covariance();
  double jacobian[2][2] = {};
  constexpr double h = 1e-7;
  for (int k = 0; k < 2; ++k) {
    double plus[2] = {theta[0], theta[1]}, minus[2] = {theta[0], theta[1]};
    plus[k] += h;
    minus[k] -= h;
    double w_plus = 0.0, z_plus = 0.0, w_minus = 0.0, z_minus = 0.0;
    if (!resonant_pair(plus[0], plus[1], period, w_plus, z_plus) ||
        !resonant_pair(minus[0], minus[1], period, w_minus, z_minus)) {
      estimate_.status |= kEstimatorModeNotResonant;
      return;
    }
    jacobian[0][k] = (w_plus - w_minus) / (2.0 * h);
    jacobian[1][k] = (z_plus - z_minus) / (2.0 * h);
  }
  double variance[2] = {};
  for (int r = 0; r < 2; ++r) {
    for (int i = 0; i < 2; ++i) {
      for (int j = 0; j < 2; ++j) variance[r] += jacobian[r][i] * covariance(i, j) * jacobian[r][j];
    }
  }
  const double frequency_error = std::sqrt(std::fmax(variance[0], 0.0)) / (2.0 * kPi);
  const double damping_error = std::sqrt(std::fmax(variance[1], 0.0));
  if (!std::isfinite(frequency_error) || !std::isfinite(damping_error)) {
    estimate_.status |= kEstimatorRejected;
    return;
  }
  estimate_.first_mode_hz = omega / (2.0 * kPi);
  estimate_.first_mode_damping_ratio = zeta;
  estimate_.first_mode_hz_standard_error = frequency_error;
  estimate_.first_mode_damping_ratio_standard_error = damping_error;
  estimate_.status &=
      ~static_cast<std::uint32_t>(kEstimatorModeNotResonant | kEstimatorModeFromPrior);
}

void ModeEstimator::publish_tube() noexcept {
  RlsVector theta;
  RlsMatrix covariance;
  if (!tube_.bias_compensated(theta, covariance)) {
    // The noise's share is as large as the data's along some direction: not excited enough.
    estimate_.status |= kEstimatorTubeNotExcited;
    return;
  }
  // K, b and the mass (with the fibre's) must come out positive.
  if (!(theta[0] > 0.0 && theta[1] > 0.0 && theta[2] > 0.0)) {
    estimate_.status |= kEstimatorTubeUnstable;
    return;
  }
  // g = 1 / th1 (normalised), its standard error by the delta method.
  const double scale = config_.position_scale / config_.voltage_scale;
  const double gain = scale / theta[0];
  const double gain_error =
      scale * std::sqrt(std::fmax(covariance(0, 0), 0.0)) / (theta[0] * theta[0]);
  const double cutoff = config_.tube_filter_hz;
  const double frequency = cutoff * std::sqrt(theta[0] / theta[2]);
  const double damping = theta[1] / (2.0 * std::sqrt(theta[0] * theta[2]));
  if (!std::isfinite(gain) || !std::isfinite(gain_error) || !std::isfinite(frequency) ||
      !std::isfinite(damping)) {
    estimate_.status |= kEstimatorTubeUnstable;
    return;
  }
  estimate_.static_gain = gain;
  estimate_.static_gain_standard_error = gain_error;
  estimate_.tube_frequency_hz = frequency;
  estimate_.tube_damping_ratio = damping;
  estimate_.status &= ~static_cast<std::uint32_t>(kEstimatorTubeUnstable | kEstimatorGainFromPrior);
}

}  // namespace phrod
