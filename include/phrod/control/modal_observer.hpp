#pragma once
/// @file modal_observer.hpp
/// The reduced per-axis model of the fibre on the tube and the observer of its state from the
/// two position sensors (tube and tip) and the applied force. Fixed-size, no heap: the same
/// code configures the embedded controller and the simulated closed loop.
///
/// State (one lateral axis), SI:
/// @f[ z = [\,p_{pzt}\ (m),\ q_{pzt}\ (m/s),\ \delta\ (m),\ \dot\delta\ (m/s)\,],\qquad
///     \delta = p_{tip} - p_{pzt} @f]
/// the tube's position and velocity and the tip's deflection relative to the base (the first
/// bending mode). Model: z' = A z + B F (F the actuation force on the tube, N), measured
/// y = C z = [p_pzt, p_tip] with C = [[1, 0, 0, 0], [1, 0, 1, 0]]. The rows of p_pzt and delta
/// are kinematic (A(0,:) = e1', A(2,:) = e3'); the two dynamic rows are derived from the full
/// model (reduced_model.hpp), not typed in.
///
/// Observer: a steady-state Kalman filter of z with an unmodelled force on the tube and an
/// unmodelled acceleration of the mode as process noise and white sensor noise:
///  - continuous: z^' = A z^ + B F + L_c (y - C z^), L_c from the filter CARE (Newton-Kleinman);
///  - discrete, at the sample period T (zero-order hold of F): the current-estimator form
///    z-[k] = Ad z^[k-1] + Bd F[k-1], z^[k] = z-[k] + L_d (y[k] - C z-[k]), L_d from the filter
///    DARE (structured doubling). With Q_d = Q_c T and R_d = R_c / T, L_d / T -> L_c as T -> 0.
/// The solvers work in the scaled state [p, q / w_s, delta, delta' / w_s] (w_s = 200 rad/s)
/// with the noise normalised by the sensor variance, so the Riccati matrices are O(1).

#include <Eigen/Dense>

namespace phrod {

/// z' = A z + B F, y = C z (one axis). Continuous time, SI.
struct ReducedModel {
  Eigen::Matrix4d A = Eigen::Matrix4d::Zero();  ///< 1/s, 1/s^2 per row unit.
  Eigen::Vector4d B = Eigen::Vector4d::Zero();  ///< per N.

  /// C = [[1, 0, 0, 0], [1, 0, 1, 0]]: the tube's and the tip's positions.
  static Eigen::Matrix<double, 2, 4> C();
  /// The tube stiffness the static rows encode, K = -A(1,0) / B(1), N/m.
  double stiffness() const { return -A(1, 0) / B(1); }
  /// The undamped frequency of the first bending mode: the eigenvalue pair of A whose
  /// eigenvector has the larger delta component, |lambda| / (2 pi), Hz.
  double first_mode_frequency_hz() const;
  /// Its damping ratio, -Re(lambda) / |lambda|.
  double first_mode_damping_ratio() const;
  /// -C A^-1 B: static gain from F to [p_pzt, p_tip], m/N.
  Eigen::Vector2d dc_gain() const;
  /// Finite, the kinematic rows exact, B(1) > 0. False otherwise (no throw).
  bool valid() const noexcept;
};

/// Noise model of the observer.
struct ObserverNoise {
  /// Spectral density amplitude of an unmodelled force on the tube, N / sqrt(Hz).
  double force_noise = 1e-7;
  /// Spectral density amplitude of an unmodelled acceleration of the mode (higher modes,
  /// model error), m / s^2 / sqrt(Hz).
  double mode_noise = 1e-4;
  /// Standard deviation of each sensor sample, m (LC-2420 class: 20 nm).
  double sensor_noise = 20e-9;
  /// Sample period at which sensor_noise is a per-sample std, s: R_c = sensor_noise^2 T.
  double sample_period = 1e-4;

  /// Empty when valid, otherwise a sentence naming the first invalid field (no heap).
  const char* check() const noexcept;
};

using ObserverGain = Eigen::Matrix<double, 4, 2>;

/// Zero-order-hold discretisation of a reduced model at T: Ad = exp(A T),
/// Bd = int_0^T exp(A s) ds B (exact, scaling and squaring of the augmented exponential).
struct DiscreteReducedModel {
  Eigen::Matrix4d Ad = Eigen::Matrix4d::Identity();
  Eigen::Vector4d Bd = Eigen::Vector4d::Zero();
};

/// No heap, no throw. Returns false for a non-finite model or T <= 0.
bool discretize(const ReducedModel& model, double sample_period,
                DiscreteReducedModel& discrete) noexcept;

/// Continuous Kalman gain L_c (4 x 2) of the model with `noise` (filter CARE
/// A P + P A' - P C' R^-1 C P + Q = 0, Newton-Kleinman from L = 0; needs A Hurwitz).
/// No heap, no throw: returns false (gain untouched) when A is not Hurwitz or the iteration
/// does not converge within 60 iterations.
bool continuous_observer_gain(const ReducedModel& model, const ObserverNoise& noise,
                              ObserverGain& gain) noexcept;

/// Discrete current-estimator Kalman gain L_d (4 x 2) at the sample period of `discrete`
/// (filter DARE by structured doubling; Q_d = Q_c T, R_d = R_c / T). No heap, no throw:
/// returns false when the doubling does not converge within 60 iterations.
bool discrete_observer_gain(const DiscreteReducedModel& discrete, const ReducedModel& model,
                            const ObserverNoise& noise, double sample_period,
                            ObserverGain& gain) noexcept;

/// The relative residual of the last CARE/DARE solved on this thread (for tests).
double last_riccati_residual() noexcept;

}  // namespace phrod
