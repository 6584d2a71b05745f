#include "phrod/control/modal_observer.hpp"
#include "phrod/core/constants.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <complex>

namespace phrod {

namespace {

// Velocity scale of the solvers' coordinates: [p, q / w_s, delta, delta' / w_s].
constexpr double kVelocityScale = 200.0;  // rad/s
constexpr int kMaxIterations = 60;

thread_local double riccati_residual = 0.0;

using Matrix24 = Eigen::Matrix<double, 2, 4>;
using Matrix16 = Eigen::Matrix<double, 16, 16>;

Eigen::Vector4d scales() { return Eigen::Vector4d(1.0, kVelocityScale, 1.0, kVelocityScale); }

bool finite(const Eigen::Matrix4d& a) { return a.allFinite(); }

// Q_c / R_c in the scaled coordinates (R_c = sensor_noise^2 T).
Eigen::Matrix4d scaled_process_noise(const ReducedModel& model, const ObserverNoise& noise) {
  const Eigen::Vector4d d = scales();
  const Eigen::Vector4d b = model.B.cwiseQuotient(d);
  Eigen::Vector4d acceleration = Eigen::Vector4d::Zero();
  acceleration[3] = 1.0 / d[3];
  const double r = noise.sensor_noise * noise.sensor_noise * noise.sample_period;
  return (noise.force_noise * noise.force_noise * b * b.transpose() +
          noise.mode_noise * noise.mode_noise * acceleration * acceleration.transpose()) /
         r;
}

// Solves A P + P A' = -S for symmetric S (Kronecker form, 16 x 16, no heap).
bool lyapunov(const Eigen::Matrix4d& A, const Eigen::Matrix4d& S, Eigen::Matrix4d& P) {
  Matrix16 K = Matrix16::Zero();
  const Eigen::Matrix4d I = Eigen::Matrix4d::Identity();
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      // vec(A P) = (I kron A) vec P, vec(P A') = (A kron I) vec P (column-major vec).
      K.block<4, 4>(4 * i, 4 * j) += I(i, j) * A + A(i, j) * I;
    }
  }
  Eigen::Matrix<double, 16, 1> rhs;
  for (int j = 0; j < 4; ++j) rhs.segment<4>(4 * j) = -S.col(j);
  const Eigen::Matrix<double, 16, 1> solution = K.fullPivLu().solve(rhs);
  for (int j = 0; j < 4; ++j) P.col(j) = solution.segment<4>(4 * j);
  P = 0.5 * (P + P.transpose()).eval();
  return P.allFinite();
}

}  // namespace

Eigen::Matrix<double, 2, 4> ReducedModel::C() {
  Matrix24 c = Matrix24::Zero();
  c(0, 0) = 1.0;
  c(1, 0) = 1.0;
  c(1, 2) = 1.0;
  return c;
}

namespace {
// Index of the eigenvalue (upper half plane or real) of the first bending mode.
bool first_mode(const Eigen::Matrix4d& A, std::complex<double>& value) {
  Eigen::EigenSolver<Eigen::Matrix4d> solver(A, true);
  if (solver.info() != Eigen::Success) return false;
  const Eigen::Matrix4cd vectors = solver.eigenvectors();
  double best = -1.0;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector4cd vector = vectors.col(k);
    const double ratio = std::abs(vector[2]) / (std::abs(vector[0]) + 1e-300);
    if (ratio > best) {
      best = ratio;
      value = solver.eigenvalues()[k];
    }
  }
  return best >= 0.0;
}
}  // namespace

double ReducedModel::first_mode_frequency_hz() const {
  std::complex<double> value;
  if (!first_mode(A, value)) return 0.0;
  return std::abs(value) / (2.0 * kPi);
}

double ReducedModel::first_mode_damping_ratio() const {
  std::complex<double> value;
  if (!first_mode(A, value)) return 0.0;
  return -value.real() / std::abs(value);
}

Eigen::Vector2d ReducedModel::dc_gain() const { return -C() * A.fullPivLu().solve(B); }

bool ReducedModel::valid() const noexcept {
  if (!A.allFinite() || !B.allFinite() || !(B[1] > 0.0)) return false;
  const Eigen::Vector4d e2(0.0, 1.0, 0.0, 0.0), e4(0.0, 0.0, 0.0, 1.0);
  return A.row(0).transpose() == e2 && A.row(2).transpose() == e4 && B[0] == 0.0 && B[2] == 0.0;
}

const char* ObserverNoise::check() const noexcept {
  if (!(std::isfinite(force_noise) && force_noise >= 0.0)) {
    return "ObserverNoise.force_noise must be finite and >= 0 (N/sqrt(Hz))";
  }
  if (!(std::isfinite(mode_noise) && mode_noise >= 0.0)) {
    return "ObserverNoise.mode_noise must be finite and >= 0 (m/s^2/sqrt(Hz))";
  }
  if (!(force_noise > 0.0 || mode_noise > 0.0)) {
    return "ObserverNoise: force_noise and mode_noise cannot both be 0";
  }
  if (!(std::isfinite(sensor_noise) && sensor_noise > 0.0)) {
    return "ObserverNoise.sensor_noise must be finite and > 0 (m)";
  }
  if (!(std::isfinite(sample_period) && sample_period > 0.0)) {
    return "ObserverNoise.sample_period must be finite and > 0 (s)";
  }
  return "";
}

bool discretize(const ReducedModel& model, double sample_period,
                DiscreteReducedModel& discrete) noexcept {
  if (!(std::isfinite(sample_period) && sample_period > 0.0) || !finite(model.A) ||
      !model.B.allFinite()) {
    return false;
  }
  using Matrix5 = Eigen::Matrix<double, 5, 5>;
  Matrix5 M = Matrix5::Zero();
  M.topLeftCorner<4, 4>() = model.A * sample_period;
  M.topRightCorner<4, 1>() = model.B * sample_period;
  // Scaling and squaring: ||M / 2^s||_1 <= 1/4, Taylor to degree 18 (error < 1e-20).
  const double norm = M.cwiseAbs().colwise().sum().maxCoeff();
  int squarings = 0;
  if (norm > 0.25) squarings = static_cast<int>(std::ceil(std::log2(norm / 0.25)));
  if (squarings > 60) return false;
  const Matrix5 scaled = M / std::ldexp(1.0, squarings);
  Matrix5 result = Matrix5::Identity();
  for (int k = 18; k >= 1; --k) result = (Matrix5::Identity() + scaled * result / k).eval();
  for (int k = 0; k < squarings; ++k) result = (result * result).eval();
  discrete.Ad = result.topLeftCorner<4, 4>();
  discrete.Bd = result.topRightCorner<4, 1>();
  return discrete.Ad.allFinite() && discrete.Bd.allFinite();
}

bool continuous_observer_gain(const ReducedModel& model, const ObserverNoise& noise,
                              ObserverGain& gain) noexcept {
  if (noise.check()[0] != '\0' || !finite(model.A) || !model.B.allFinite()) return false;
  const Eigen::Vector4d d = scales();
  const Eigen::Matrix4d A = d.cwiseInverse().asDiagonal() * model.A * d.asDiagonal();
  const Matrix24 C = ReducedModel::C();  // C D = C: D is 1 on the positions
  const Eigen::Matrix4d Q = scaled_process_noise(model, noise);
  Eigen::EigenSolver<Eigen::Matrix4d> spectrum(A, false);
  if (spectrum.info() != Eigen::Success || spectrum.eigenvalues().real().maxCoeff() >= 0.0) {
    return false;  // Newton-Kleinman from L = 0 needs a Hurwitz A
  }
  ObserverGain L = ObserverGain::Zero();
  Eigen::Matrix4d P = Eigen::Matrix4d::Zero();
  bool converged = false;
  for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
    const Eigen::Matrix4d closed = A - L * C;
    if (!lyapunov(closed, Q + L * L.transpose(), P)) return false;
    const ObserverGain next = P * C.transpose();
    const double change = (next - L).norm();
    L = next;
    if (change <= 1e-13 * L.norm()) {
      converged = true;
      break;
    }
  }
  if (!converged) return false;
  const Eigen::Matrix4d residual = A * P + P * A.transpose() - P * C.transpose() * C * P + Q;
  riccati_residual = residual.norm() / (Q.norm() + (P * C.transpose() * C * P).norm());
  gain = d.asDiagonal() * L;
  return gain.allFinite();
}

bool discrete_observer_gain(const DiscreteReducedModel& discrete, const ReducedModel& model,
                            const ObserverNoise& noise, double sample_period,
                            ObserverGain& gain) noexcept {
  if (noise.check()[0] != '\0' || !(std::isfinite(sample_period) && sample_period > 0.0) ||
      !finite(discrete.Ad) || !discrete.Bd.allFinite()) {
    return false;
  }
  const Eigen::Vector4d d = scales();
  const Eigen::Matrix4d Ad = d.cwiseInverse().asDiagonal() * discrete.Ad * d.asDiagonal();
  const Matrix24 C = ReducedModel::C();
  // Normalised by R_d: with Q_d = Q_c T and R_d = R_c / T, Q_d / R_d = (Q_c / R_c) T^2 and
  // R_d -> I. Structured doubling for P = Ad P (I + G P)^-1 Ad' + Q, G = C' C.
  const Eigen::Matrix4d Qd = scaled_process_noise(model, noise) * sample_period * sample_period;
  Eigen::Matrix4d Ak = Ad.transpose();
  Eigen::Matrix4d Gk = C.transpose() * C;
  Eigen::Matrix4d Hk = Qd;
  const Eigen::Matrix4d I = Eigen::Matrix4d::Identity();
  bool converged = false;
  for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
    const Eigen::PartialPivLU<Eigen::Matrix4d> W(I + Gk * Hk);
    const Eigen::Matrix4d WA = W.solve(Ak);
    const Eigen::Matrix4d WG = W.solve(Gk);
    const Eigen::Matrix4d nextH = Hk + Ak.transpose() * Hk * WA;
    const Eigen::Matrix4d nextG = Gk + Ak * WG * Ak.transpose();
    const Eigen::Matrix4d nextA = Ak * WA;
    const double change = (nextH - Hk).norm();
    Hk = 0.5 * (nextH + nextH.transpose());
    Gk = 0.5 * (nextG + nextG.transpose());
    Ak = nextA;
    if (!Hk.allFinite()) return false;
    if (change <= 1e-14 * Hk.norm()) {
      converged = true;
      break;
    }
  }
  if (!converged) return false;
  const Eigen::Matrix4d& P = Hk;  // a priori covariance / R_d
  const Eigen::Matrix2d S = C * P * C.transpose() + Eigen::Matrix2d::Identity();
  const Eigen::Matrix4d& Q = Qd;
  const Eigen::Matrix4d residual = Ad * P * Ad.transpose() -
                                   Ad * P * C.transpose() * S.inverse() * C * P * Ad.transpose() +
                                   Q - P;
  riccati_residual = residual.norm() / P.norm();
  const ObserverGain L = P * C.transpose() * S.inverse();
  gain = d.asDiagonal() * L;
  return gain.allFinite();
}

double last_riccati_residual() noexcept { return riccati_residual; }

}  // namespace phrod
