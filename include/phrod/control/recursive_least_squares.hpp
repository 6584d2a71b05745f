#pragma once
/// @file recursive_least_squares.hpp
/// Recursive least squares with exponential forgetting on a linear regression y = phi' theta + e
/// of five parameters, with the safeguards an on-line estimator needs (issue 16,
/// mode_estimator.hpp):
///  - a persistence-of-excitation monitor: the information of the recent data,
///    R = sum_j lambda^j phi phi' / sum_j lambda^j (the regressors' mean outer product over the
///    forgetting window), is updated at every sample; the known covariance of the regressors'
///    measurement noise N is taken off (the sensors' noise alone would otherwise look like
///    excitation in every direction); when the smallest eigenvalue of R - N is below
///    `excitation_threshold` the data does not excite every direction and the sample is not
///    used (theta and P are held: no covariance wind-up while the loop sits still);
///  - a bounded covariance: trace(P) is kept <= covariance_limit (P scaled down when beyond);
///  - a bias-compensated estimate (`bias_compensated`): when the regressors carry measurement
///    noise of the known covariance N, uncorrelated with the output's, least squares is biased
///    by -R^-1 N theta (errors in variables); the compensated estimate solves the normal
///    equations with the noise's expected share W N taken off the information,
///    (P^-1 - W N) theta_bc = P^-1 theta, W = sum_j lambda^j over the updates (the weight the
///    noise has in P^-1);
///  - a covariance of theta: cov = s^2 P S2 P with S2 = sum_j lambda^(2j) phi phi' (the sandwich
///    of the weighted estimate for white equation error; = s^2 P when lambda = 1 and P0 -> inf)
///    and s^2 the weighted mean square of the a-posteriori residuals.
/// Without the safeguards triggered, theta after n updates is exactly the weighted, regularised
/// batch estimate argmin sum_k lambda^(n-k) (y_k - phi_k' theta)^2 + lambda^n |theta - theta_0|^2
/// / p0 (tests/cpp/test_mode_estimator.cpp holds it to a batch solve).
///
/// Fixed size, no heap, no throw; update is O(25) plus a 5 x 5 symmetric eigenvalue solve.

#include <Eigen/Dense>

namespace phrod {

constexpr int kRlsParameters = 5;
using RlsVector = Eigen::Matrix<double, kRlsParameters, 1>;
using RlsMatrix = Eigen::Matrix<double, kRlsParameters, kRlsParameters>;

struct RlsConfig {
  double forgetting_factor = 0.999;   ///< lambda, (0.5, 1]; memory 1 / (1 - lambda) samples
  double initial_covariance = 1e4;    ///< P0 = p0 I, > 0
  double covariance_limit = 1e6;      ///< max trace(P), >= 5 p0
  double excitation_threshold = 0.0;  ///< min eigenvalue of R to update, >= 0 (0: no monitor)

  /// "" when valid, else a sentence naming the field, its value's rule (a string literal).
  const char* check() const noexcept;
};

/// What one update did.
enum class RlsUpdate : int {
  kUpdated = 0,     ///< theta and P updated
  kNotExcited = 1,  ///< the data did not excite: held
  kRejected = 2,    ///< a non-finite regressor or output, or an update that was not finite: held
};

class RecursiveLeastSquares {
 public:
  RecursiveLeastSquares() = default;
  /// Precondition: config.check() returned "". theta starts at `initial`; `noise` is the
  /// regressors' noise covariance N the monitor takes off (zero: none).
  void configure(const RlsConfig& config, const RlsVector& initial,
                 const RlsMatrix& noise = RlsMatrix::Zero()) noexcept;
  /// Back to the configured start (theta_0, P0, no data).
  void reset() noexcept;
  RlsUpdate update(const RlsVector& phi, double y) noexcept;

  const RlsVector& theta() const noexcept { return theta_; }
  const RlsMatrix& covariance_factor() const noexcept { return P_; }  ///< P
  /// s^2 P S2 P (zero before the first update).
  RlsMatrix parameter_covariance() const noexcept;
  /// The bias-compensated estimate (I - W P N)^-1 theta and its covariance (the same map
  /// applied to parameter_covariance()). False, the outputs untouched, before the first update,
  /// when N is zero-information against the data (I - W P N near singular: the noise is as
  /// large as the signal in some direction) or when the result is not finite. Exact while the
  /// covariance bound has not acted (it scales P, not the information).
  bool bias_compensated(RlsVector& theta, RlsMatrix& covariance) const noexcept;
  /// W = sum_j lambda^j over the updates taken.
  double update_weight() const noexcept { return residual_weight_; }
  /// The smallest eigenvalue of R - N at the last update.
  double excitation() const noexcept { return excitation_; }
  double residual_variance() const noexcept { return residual_variance_; }
  long updates() const noexcept { return updates_; }
  bool covariance_bounded() const noexcept { return bounded_; }

 private:
  RlsConfig config_;
  RlsVector initial_ = RlsVector::Zero();
  RlsMatrix noise_ = RlsMatrix::Zero();
  RlsVector theta_ = RlsVector::Zero();
  RlsMatrix P_ = RlsMatrix::Identity();
  RlsMatrix information_ = RlsMatrix::Zero();  // sum lambda^j phi phi' (not normalised)
  double information_weight_ = 0.0;            // sum lambda^j
  RlsMatrix sandwich_ = RlsMatrix::Zero();     // S2
  double residual_sum_ = 0.0;                  // sum lambda^j eps^2 (updated samples)
  double residual_weight_ = 0.0;
  double residual_variance_ = 0.0;
  double excitation_ = 0.0;
  long updates_ = 0;
  bool bounded_ = false;
};

}  // namespace phrod
