#pragma once
/// @file mode_estimator.hpp
/// On-line estimation of the fibre's first bending mode (frequency, damping ratio) and of the
/// tube's static gain from the signals the controller already has, per axis (issue 16; the
/// thesis's future work, §7: "a non-linear observer to estimate these parameters that can not be
/// measured"). Method and its justification: docs/model.md, "On-line estimation".
///
/// Each control period the loop gives the voltage it sent and the two sensor samples it used.
/// The samples are of time k - s (s = latency_periods), so the voltage is delayed by s to line
/// up with them. Every `decimation` periods the block means of the three signals form one sample
/// of a slower series (period T_d = decimation T: the mode at 30 Hz is then 0.9 rad per sample
/// at 200 Hz, where a discrete model is well conditioned and the equation error's bias from the
/// sensors' noise is small; the block mean also averages the noise down by the decimation),
/// on which the mode's ARX model is identified by recursive least squares with forgetting
/// (recursive_least_squares.hpp):
///  - the mode: d[k] = c1 d[k-1] + c2 d[k-2] + e0 p[k] + e1 p[k-1] + e2 p[k-2] (d = tip - tube,
///    the deflection the observer law's reduced model calls delta); the fibre on the moving
///    tube is a base-excited mode, d'' + 2 zeta w d' + w^2 d = -gamma p'' (delta's row of the
///    reduced model), so the discrete poles, the roots of z^2 - c1 z - c2, are exp(s T_d) with
///    s = -zeta w +- i w sqrt(1 - zeta^2): w = |log z| / T_d, zeta = -Re(log z) / |log z|.
/// The tube's static gain comes from its differential equation in continuous time on filtered
/// signals (a state-variable filter, Young's method; docs/model.md explains why the block-mean
/// ARX it replaces was biased by +2..+4 % in closed loop):
///  - the tube with the fibre's reaction on it: u / f = M p'' + b p' + K p - (its base force,
///    linear in d and d' through the mode's equation, with the fibre's mass in M), so
///    u_f = th1 p_f + th2 p_f' / wc + th3 p_f'' / wc^2 + th4 d_f + th5 d_f' / wc, where x_f is
///    x through F(s) = wc^3 / (s + wc)^3 (wc = 2 pi tube_filter_hz) and its derivatives are
///    the filter's states, run at the control rate (the voltage exactly as the held value it
///    is, the sampled positions as the mean of two consecutive samples); the filtered
///    equation holds at every instant whatever the input's spectrum (no structural error,
///    only the positions' discretisation, O((wc T)^2 / 12)); static gain g = 1 / (f K) =
///    1 / th1 (normalised units);
///    tube pair sqrt(K / M) = wc sqrt(th1 / th3), zeta = th2 / (2 sqrt(th1 th3));
///  - the positions carry the sensors' noise, known (sensor_noise): its covariance N in the
///    filtered regressors (the filters' stationary covariance, a discrete Lyapunov equation)
///    biases least squares by -R^-1 N theta, and the tube's estimate is the RLS's
///    bias-compensated one; the voltage, the regressand, is exact (what was sent), so the
///    closed loop's feedback of the noise into it is part of the true input. One update
///    every `tube_decimation` periods, after a warm-up of the filters (12 / wc).
/// A band monitor holds both models while the deflection's power lies mostly within the blocks
/// (above the mode model's band: aliased into the block means), `out_of_band_limit`.
/// Standard errors come from the RLS covariance by the delta method (the exact Jacobians of
/// w, zeta and g with respect to the coefficients). An estimate is published only from an
/// update whose poles are a stable complex pair (the mode), or with th1, th2, th3 > 0 (the tube,
/// from the compensated parameters); otherwise the
/// last published one is kept and a status bit says why. Nothing is ever NaN: a non-finite
/// sample is skipped (the block restarts), a non-finite update is rejected.
///
/// Real-time contract: fixed size, no heap, no throw; step is O(1) on the periods between
/// updates (three 3-state filters each period) and two 5-parameter RLS updates (with their
/// 5 x 5 eigenvalue checks, and a 5 x 5 LU for the compensation) on the update periods.
/// Configuration returns a sentence naming the bad field ("" when valid).

#include <cstdint>

#include "phrod/control/recursive_least_squares.hpp"

namespace phrod {

/// Status bits of ModeEstimate::status.
enum EstimatorStatus : std::uint32_t {
  kEstimatorModeNotExcited = 0x1u,      ///< the last update of the mode model was held (PE)
  kEstimatorTubeNotExcited = 0x2u,      ///< the last update of the tube model was held (PE)
  kEstimatorModeNotResonant = 0x4u,     ///< the mode model's poles are not a stable complex pair
  kEstimatorTubeUnstable = 0x8u,        ///< the tube model's poles are not inside the unit circle
  kEstimatorSampleSkipped = 0x10u,      ///< a non-finite sample restarted the block (this step)
  kEstimatorRejected = 0x20u,           ///< an update that was not finite was rejected
  kEstimatorCovarianceBounded = 0x40u,  ///< trace(P) reached covariance_limit
  kEstimatorModeFromPrior = 0x80u,      ///< the mode estimate is still the configured prior
  kEstimatorGainFromPrior = 0x100u,     ///< the gain estimate is still the configured prior
  /// The deflection's power lies mostly above the mode model's band (out_of_band_share >
  /// out_of_band_limit): both models are held, their estimates not to be trusted on these data.
  kEstimatorOutOfBand = 0x200u,
};

struct ModeEstimatorConfig {
  double sample_period = 1e-4;  ///< T, the control period, s
  int decimation = 50;          ///< periods per update of the mode model, 1..1000
  int tube_decimation = 50;     ///< periods per update of the tube model, 1..1000
  /// The tube's state-variable filter's cutoff, Hz, in (0, 0.05 / sample_period]: above the
  /// tube's pair and the first mode (what the tube model describes), below the second mode.
  double tube_filter_hz = 60.0;
  /// The largest share of the deflection's power (the sensors' noise taken off) that may lie
  /// within the blocks rather than in their means, in (0, 1] (1: no check). A sinusoid at f
  /// puts 1 - sinc^2(pi f T_d) there: 7 % at 30 Hz, 26 % at 60 Hz, 59 % at the blocks' Nyquist
  /// rate, 86 % at 138 Hz (at 200 Hz blocks). Above it the data are mostly out of the mode
  /// model's band (aliased into the block means) and both models are held: 0.5.
  double out_of_band_limit = 0.5;
  int latency_periods = 1;           ///< the sensors' latency s, 0..15 (the controller's)
  double forgetting_factor = 0.995;  ///< per update, (0.5, 1]: memory 200 updates, 1 s
  double initial_covariance = 1e4;   ///< P0 = p0 I (normalised units), > 0
  double covariance_limit = 1e7;     ///< max trace(P), >= 5 p0
  /// The smallest eigenvalue of the regressors' mean outer product, the sensors' noise taken
  /// off (in units of position_scale squared), below which the data does not excite and the
  /// models are held, >= 0 (0: no monitor). 5e-5: 7 nm RMS along the weakest direction.
  double excitation_threshold = 5e-5;
  /// The per-sample standard deviation of each position sensor's noise (quantisation
  /// included), m, >= 0: the monitor takes its covariance in the regressors off.
  double sensor_noise = 20e-9;
  double position_scale = 1e-6;  ///< m: the positions are divided by it (O(1) regressors), > 0
  double voltage_scale = 10.0;   ///< V: the voltage is divided by it, > 0
  /// The prior (what the controller's model believes), published until the first update.
  /// (Defaults: the thesis fibre on the PT230.94, its linearisation at n = 10.)
  double first_mode_hz = 30.57;              ///< > 0, below the Nyquist rate of T_d
  double first_mode_damping_ratio = 0.0185;  ///< (0, 1)
  double static_gain = 4.80e-8;              ///< tube position per volt, m/V, > 0
  double tube_frequency_hz = 26.43;   ///< the tube's pole pair, Hz, > 0, below the control Nyquist
  double tube_damping_ratio = 0.849;  ///< > 0, != 1

  /// "" when valid, else a sentence naming the field and its range (a string literal).
  const char* check() const noexcept;
};

/// The published estimate. SI; standard errors 0 while the value is the prior.
struct ModeEstimate {
  double first_mode_hz = 0.0;
  double first_mode_hz_standard_error = 0.0;
  double first_mode_damping_ratio = 0.0;
  double first_mode_damping_ratio_standard_error = 0.0;
  double static_gain = 0.0;  ///< m/V
  double static_gain_standard_error = 0.0;
  double tube_frequency_hz = 0.0;
  double tube_damping_ratio = 0.0;
  double mode_excitation = 0.0;  ///< the mode model's smallest regressor eigenvalue
  double tube_excitation = 0.0;
  /// The deflection's power within the blocks over its total, the sensors' noise taken off, over
  /// the forgetting window (0 while nothing moves).
  double out_of_band_share = 0.0;
  long mode_updates = 0;  ///< updates the mode model took (excited and finite)
  long tube_updates = 0;
  long steps = 0;
  std::uint32_t status = kEstimatorModeFromPrior | kEstimatorGainFromPrior;
};

class ModeEstimator {
 public:
  ModeEstimator() = default;
  /// Checks and applies `config`; the estimate is reset to the prior. On a bad config the
  /// estimator is unchanged and the sentence is returned.
  const char* configure(const ModeEstimatorConfig& config) noexcept;
  /// Back to the prior, no data.
  void reset() noexcept;
  /// One control period: the voltage sent at this period (V) and the samples used at it (m).
  /// Returns the estimate's status bits after this step (the last update's, the prior's).
  std::uint32_t step(double voltage, double tube, double tip) noexcept;

  const ModeEstimate& estimate() const noexcept { return estimate_; }
  const ModeEstimatorConfig& config() const noexcept { return config_; }
  const RecursiveLeastSquares& mode_model() const noexcept { return mode_; }
  const RecursiveLeastSquares& tube_model() const noexcept { return tube_; }

 private:
  static constexpr int kMaxLatency = 15;
  void publish_mode() noexcept;
  void publish_tube() noexcept;
  void restart_tube() noexcept;
  void update_band(double block_length) noexcept;

  ModeEstimatorConfig config_;
  bool configured_ = false;
  RecursiveLeastSquares mode_;
  RecursiveLeastSquares tube_;
  ModeEstimate estimate_;
  double voltages_[kMaxLatency + 2] = {};  // voltages_[j]: sent j periods ago (j <= s + 1)
  int voltage_count_ = 0;
  // The mode's block and its decimated series' history ([0] the latest), and the tube's.
  double sum_tube_ = 0.0, sum_tip_ = 0.0;
  int block_count_ = 0;
  double p_[3] = {}, d_[3] = {};
  int history_ = 0;
  // The band monitor: the block's sum of d^2 (normalised), and over the forgetting window the
  // weighted sample count, sums of d and d^2, and the within-block sum of squares.
  double sum_deflection_square_ = 0.0;
  double band_count_ = 0.0, band_sum_ = 0.0, band_square_ = 0.0, band_within_ = 0.0;
  // The tube's state-variable filter (normalised states [x_f, x_f' / wc, x_f'' / wc^2]), its
  // exact discretisation for a held input, and its states for the voltage, the tube and d.
  Eigen::Matrix3d filter_transition_ = Eigen::Matrix3d::Zero();
  Eigen::Vector3d filter_input_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d voltage_state_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d tube_state_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d deflection_state_ = Eigen::Vector3d::Zero();
  double last_tube_ = 0.0, last_deflection_ = 0.0;  // the previous samples (normalised)
  long tube_steps_ = 0;                             // filter steps since the (re)start
  long tube_warmup_ = 0;                            // steps before the first tube update
  int tube_count_ = 0;                              // steps since the last tube update
};

}  // namespace phrod
