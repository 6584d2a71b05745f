// Recursive least squares with forgetting, an excitation monitor and a bounded covariance
// (recursive_least_squares.hpp). Fixed-size Eigen only: nothing here allocates.
#include "phrod/control/recursive_least_squares.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>

namespace phrod {

const char* RlsConfig::check() const noexcept {
  if (!(forgetting_factor > 0.5 && forgetting_factor <= 1.0)) {
    return "forgetting_factor must lie in (0.5, 1] (1: no forgetting; memory 1/(1 - lambda) "
           "updates)";
  }
  if (!(std::isfinite(initial_covariance) && initial_covariance > 0.0)) {
    return "initial_covariance must be finite and > 0 (P0 = p0 I, in the normalised units)";
  }
  if (!(std::isfinite(covariance_limit) && covariance_limit >= 5.0 * initial_covariance)) {
    return "covariance_limit must be finite and >= 5 initial_covariance (the trace of P0)";
  }
  if (!(std::isfinite(excitation_threshold) && excitation_threshold >= 0.0)) {
    return "excitation_threshold must be finite and >= 0 (the smallest eigenvalue of the "
           "regressors' mean outer product, normalised units)";
  }
  return "";
}

void RecursiveLeastSquares::configure(const RlsConfig& config, const RlsVector& initial,
                                      const RlsMatrix& noise) noexcept {
  config_ = config;
  initial_ = initial;
  noise_ = noise;
  reset();
}

void RecursiveLeastSquares::reset() noexcept {
  theta_ = initial_;
  P_ = config_.initial_covariance * RlsMatrix::Identity();
  information_.setZero();
  information_weight_ = 0.0;
  sandwich_.setZero();
  residual_sum_ = 0.0;
  residual_weight_ = 0.0;
  residual_variance_ = 0.0;
  excitation_ = 0.0;
  updates_ = 0;
  bounded_ = false;
}

RlsMatrix RecursiveLeastSquares::parameter_covariance() const noexcept {
  if (updates_ == 0) return RlsMatrix::Zero();
  return residual_variance_ * P_ * sandwich_ * P_;
}

bool RecursiveLeastSquares::bias_compensated(RlsVector& theta,
                                             RlsMatrix& covariance) const noexcept {
  if (updates_ == 0) return false;
  // P^-1 theta = (sum lambda^j phi phi' + prior) theta; the noise's expected share of the sum
  // is W N, so (P^-1 - W N) theta_bc = P^-1 theta, i.e. (I - W P N) theta_bc = theta.
  const RlsMatrix map = RlsMatrix::Identity() - residual_weight_ * P_ * noise_;
  const Eigen::PartialPivLU<RlsMatrix> lu(map);
  // Near singular: the data's information along some direction is no more than the noise's.
  if (!(lu.rcond() > 1e-8)) return false;
  const RlsVector compensated = lu.solve(theta_);
  const RlsMatrix inverse = lu.inverse();
  const RlsMatrix mapped = inverse * parameter_covariance() * inverse.transpose();
  if (!compensated.allFinite() || !mapped.allFinite()) return false;
  theta = compensated;
  covariance = mapped;
  return true;
}

RlsUpdate RecursiveLeastSquares::update(const RlsVector& phi, double y) noexcept {
  if (!phi.allFinite() || !std::isfinite(y)) return RlsUpdate::kRejected;
  const double lambda = config_.forgetting_factor;
  // The excitation of the recent data, whether or not this sample is used: the window forgets
  // old excitation, so a loop that stops moving is seen as such after about 1/(1 - lambda).
  information_ = lambda * information_ + phi * phi.transpose();
  information_weight_ = lambda * information_weight_ + 1.0;
  const RlsMatrix mean = information_ / information_weight_ - noise_;
  Eigen::SelfAdjointEigenSolver<RlsMatrix> spectrum(mean, Eigen::EigenvaluesOnly);
  excitation_ = spectrum.info() == Eigen::Success ? spectrum.eigenvalues()[0] : 0.0;
  if (!std::isfinite(excitation_)) excitation_ = 0.0;
  if (config_.excitation_threshold > 0.0 && !(excitation_ >= config_.excitation_threshold)) {
    return RlsUpdate::kNotExcited;
  }

  // The standard update: gain k = P phi / (lambda + phi' P phi).
  const RlsVector P_phi = P_ * phi;
  const double denominator = lambda + phi.dot(P_phi);
  if (!(denominator > 0.0) || !std::isfinite(denominator)) return RlsUpdate::kRejected;
  const RlsVector gain = P_phi / denominator;
  const double prior_error = y - phi.dot(theta_);
  const RlsVector theta = theta_ + gain * prior_error;
  RlsMatrix P = (P_ - gain * P_phi.transpose()) / lambda;
  P = 0.5 * (P + P.transpose()).eval();
  if (!theta.allFinite() || !P.allFinite()) return RlsUpdate::kRejected;
  theta_ = theta;
  P_ = P;
  // Bounded covariance: a direction little excited for long grows P by 1/lambda per update.
  const double trace = P_.trace();
  bounded_ = trace > config_.covariance_limit;
  if (bounded_) P_ *= config_.covariance_limit / trace;

  const double posterior_error = y - phi.dot(theta_);
  sandwich_ = lambda * lambda * sandwich_ + phi * phi.transpose();
  residual_sum_ = lambda * residual_sum_ + posterior_error * posterior_error;
  residual_weight_ = lambda * residual_weight_ + 1.0;
  // The mean square with the 5 fitted parameters' degrees of freedom taken out.
  const double dof = residual_weight_ - kRlsParameters;
  residual_variance_ = dof > 1.0 ? residual_sum_ / dof : residual_sum_;
  ++updates_;
  return RlsUpdate::kUpdated;
}

}  // namespace phrod
