#include "phrod/rod/phs_rod.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include <Eigen/SparseLU>

#include "phrod/core/so3.hpp"
#include "phrod/core/validation.hpp"

namespace phrod {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;

// One cell of the centreline: p += R Gamma(theta) w and R <- R exp(theta^), with
// exp(theta^) = I + s K + c K^2 and Gamma(theta) = I + c K + g K^2 (K = theta^, angle |theta|):
// s = sin/angle, c = (1 - cos)/angle^2, g = (angle - sin)/angle^3, by their series below 1e-3
// rad (where the closed forms lose digits to cancellation). Gamma(theta) = int_0^1
// exp(tau theta^) d tau is the SE(3) translation integral of a constant strain over a cell.
inline void se3_step(const Vector3d& theta, const Vector3d& w, Vector3d& p, Matrix3d& R) {
  const double a2 = theta.squaredNorm();
  double s, c, g;
  if (a2 < 1e-6) {
    s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0;
    c = 0.5 - a2 / 24.0 + a2 * a2 / 720.0;
    g = 1.0 / 6.0 - a2 / 120.0 + a2 * a2 / 5040.0;
  } else {
    const double angle = std::sqrt(a2);
    const double sine = std::sin(angle);
    s = sine / angle;
    c = (1.0 - std::cos(angle)) / a2;
    g = (angle - sine) / (a2 * angle);
  }
  const Vector3d tw = theta.cross(w);
  p += R * (w + c * tw + g * theta.cross(tw));
  // exp(theta^) = (1 - c a2) I + s K + c theta theta' (K^2 = theta theta' - a2 I).
  Matrix3d E = c * theta * theta.transpose();
  E.diagonal().array() += 1.0 - c * a2;
  E(0, 1) -= s * theta[2];
  E(0, 2) += s * theta[1];
  E(1, 0) += s * theta[2];
  E(1, 2) -= s * theta[0];
  E(2, 0) -= s * theta[1];
  E(2, 1) += s * theta[0];
  R = (R * E).eval();
}

}  // namespace

void PhsRodOptions::validate() const {
  require_count("PhsRodOptions.elements", elements, 1, 10000);
  require_finite("PhsRodOptions.gravity", gravity, "m/s^2");
  base.validate();
}

PhsRod::PhsRod(const RodParams& rod, const PhsRodOptions& options) : rod_(rod), options_(options) {
  rod_.validate();
  options_.validate();
  n_ = options_.elements;
  h_ = rod_.length / (n_ + 0.5);  // (n + 1/2) h = L (§4.1).
  rho_a_ = rod_.mass_per_length();
  Kse_ = rod_.Kse();
  Kbt_ = rod_.Kbt();
  Kse_inverse_ = Kse_.inverse();
  Kbt_inverse_ = Kbt_.inverse();
  rho_j_inverse_ = rod_.rotational_inertia_per_length().inverse();
  Bse_ = rod_.Bse;
  Bbt_ = rod_.Bbt;
  rotation_scratch_.resize(n_ + 1);

  // The Jacobian pattern: every block that jacobian_blocks() emits, dense 3x3.
  std::vector<Eigen::Triplet<double>> triplets;
  std::vector<std::pair<int, int>> blocks;
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(state_size());
  jacobian_blocks(zero, PhsInput::Zero(), [&](int row, int col, const Matrix3d&) {
    blocks.emplace_back(row, col);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) triplets.emplace_back(row + i, col + j, 1.0);
  });
  pattern_.resize(state_size(), state_size());
  pattern_.setFromTriplets(triplets.begin(), triplets.end());
  pattern_.makeCompressed();
  const int* outer = pattern_.outerIndexPtr();
  const int* inner = pattern_.innerIndexPtr();
  block_slots_.reserve(9 * blocks.size());
  for (const auto& [row, col] : blocks) {
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        const int c = col + j;
        const int* begin = inner + outer[c];
        const int* end = inner + outer[c + 1];
        const int* found = std::lower_bound(begin, end, row + i);
        block_slots_.push_back(static_cast<int>(found - inner));
      }
    }
  }
  std::fill(pattern_.valuePtr(), pattern_.valuePtr() + pattern_.nonZeros(), 0.0);

  // The rest pattern: the entries of df/dx at x = 0 that are not exactly zero, and the diagonal.
  const Eigen::SparseMatrix<double> at_rest = jacobian(zero, PhsInput::Zero());
  std::vector<Eigen::Triplet<double>> rest;
  for (int col = 0; col < at_rest.outerSize(); ++col) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(at_rest, col); it; ++it) {
      if (it.value() != 0.0 || it.row() == it.col()) rest.emplace_back(it.row(), it.col(), 1.0);
    }
  }
  rest_pattern_.resize(state_size(), state_size());
  rest_pattern_.setFromTriplets(rest.begin(), rest.end());
  rest_pattern_.makeCompressed();
  std::fill(rest_pattern_.valuePtr(), rest_pattern_.valuePtr() + rest_pattern_.nonZeros(), 0.0);
}

void PhsRod::check_state(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  if (x.size() != state_size()) {
    std::ostringstream message;
    message << "the PHS rod state has " << x.size() << " entries; expected 12 n = " << state_size()
            << " for n = " << n_ << " elements";
    throw std::invalid_argument(message.str());
  }
}

double PhsRod::hamiltonian(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  check_state(x);
  double energy = 0.0;
  for (int k = 1; k <= n_; ++k) {
    const auto x1 = x.segment<3>(index(k, 0));
    const auto x2 = x.segment<3>(index(k, 1));
    const auto x3 = x.segment<3>(index(k, 2));
    const auto x4 = x.segment<3>(index(k, 3));
    energy += x1.dot(Kse_ * x1) + x2.squaredNorm() / rho_a_ + x3.dot(Kbt_ * x3) +
              x4.dot(rho_j_inverse_ * x4);  // Eq. (24)
  }
  return 0.5 * h_ * energy;
}

Eigen::VectorXd PhsRod::efforts(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  check_state(x);
  Eigen::VectorXd e(state_size());
  for (int k = 1; k <= n_; ++k) {
    e.segment<3>(index(k, 0)) = Kse_ * x.segment<3>(index(k, 0));            // Eq. (25)
    e.segment<3>(index(k, 1)) = x.segment<3>(index(k, 1)) / rho_a_;          // Eq. (26)
    e.segment<3>(index(k, 2)) = Kbt_ * x.segment<3>(index(k, 2));            // Eq. (27)
    e.segment<3>(index(k, 3)) = rho_j_inverse_ * x.segment<3>(index(k, 3));  // Eq. (28)
  }
  return e;
}

Eigen::VectorXd PhsRod::gradient(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  return h_ * efforts(x);
}

void PhsRod::node_rotations(const Eigen::Ref<const Eigen::VectorXd>& x, const Matrix3d& base,
                            std::vector<Matrix3d>& rotations) const {
  rotations.resize(n_ + 1);
  rotations[0] = base;
  for (int k = 1; k <= n_; ++k) {
    const Vector3d curvature = rod_.u_star + x.segment<3>(index(k, 2));
    rotations[k] = rotations[k - 1] * exp_so3(h_ * curvature);
  }
}

void PhsRod::rhs(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u,
                 Eigen::Ref<Eigen::VectorXd> xdot) const {
  check_state(x);
  if (xdot.size() != state_size()) throw std::invalid_argument("xdot has the wrong size");
  const double inv_h = 1.0 / h_;
  const Vector3d& v_star = rod_.v_star;
  const Vector3d& u_star = rod_.u_star;
  // Extended grid values: node 0 and half node n + 1 are the boundary inputs.
  auto q = [&](int k) -> Vector3d {
    return k == 0 ? Vector3d(u.segment<3>(0)) : Vector3d(x.segment<3>(index(k, 1)) / rho_a_);
  };
  auto w = [&](int k) -> Vector3d {
    return k == 0 ? Vector3d(u.segment<3>(3))
                  : Vector3d(rho_j_inverse_ * x.segment<3>(index(k, 3)));
  };
  auto force = [&](int k) -> Vector3d {
    return k == n_ + 1 ? Vector3d(u.segment<3>(6)) : Vector3d(Kse_ * x.segment<3>(index(k, 0)));
  };
  auto moment = [&](int k) -> Vector3d {
    return k == n_ + 1 ? Vector3d(u.segment<3>(9)) : Vector3d(Kbt_ * x.segment<3>(index(k, 2)));
  };
  auto strain = [&](int k) -> Vector3d {
    return k == n_ + 1 ? Vector3d(v_star + Kse_inverse_ * u.segment<3>(6))
                       : Vector3d(v_star + x.segment<3>(index(k, 0)));
  };
  auto curvature = [&](int k) -> Vector3d {
    return k == n_ + 1 ? Vector3d(u_star + Kbt_inverse_ * u.segment<3>(9))
                       : Vector3d(u_star + x.segment<3>(index(k, 2)));
  };

  const bool gravity = !options_.gravity.isZero(0.0);
  if (gravity) node_rotations(x, options_.base.rotation, rotation_scratch_);

  // One pass over the grid indices; every effort and strain is evaluated once and carried to
  // the next index (node k - 1 and half node k + 1 are each shared by two rows).
  Vector3d q_previous = q(0), w_previous = w(0);
  Vector3d qk = q(1), wk = w(1);
  Vector3d Nk = force(1), Mk = moment(1), uk = curvature(1), vk = strain(1);
  for (int k = 1; k <= n_; ++k) {
    const Vector3d N_next = force(k + 1), M_next = moment(k + 1);
    const Vector3d u_next = curvature(k + 1), v_next = strain(k + 1);
    // Half node k: x1 and x3 rows (eqs. 29, 31, 50-51 on the staggered grid).
    xdot.segment<3>(index(k, 0)) = (qk - q_previous) * inv_h + 0.5 * uk.cross(qk + q_previous) +
                                   0.5 * vk.cross(wk + w_previous);  // Eq. (29)
    xdot.segment<3>(index(k, 2)) =
        (wk - w_previous) * inv_h + 0.5 * uk.cross(wk + w_previous);  // Eq. (31)
    // Node k: x2 and x4 rows (eqs. 30, 32, 52), minus the transpose of the half-node rows.
    const auto x4k = x.segment<3>(index(k, 3));
    Vector3d f2 = (N_next - Nk) * inv_h + 0.5 * (uk.cross(Nk) + u_next.cross(N_next)) -
                  rho_a_ * wk.cross(qk) - Bse_ * qk;  // Eq. (30)
    if (gravity) f2 += rho_a_ * rotation_scratch_[k].transpose() * options_.gravity;
    xdot.segment<3>(index(k, 1)) = f2;
    xdot.segment<3>(index(k, 3)) = (M_next - Mk) * inv_h +
                                   0.5 * (uk.cross(Mk) + u_next.cross(M_next)) +
                                   0.5 * (vk.cross(Nk) + v_next.cross(N_next)) + x4k.cross(wk) -
                                   Bbt_ * wk;  // Eq. (32), gyroscopic block hat(x4)
    if (k == n_) break;
    q_previous = qk;
    w_previous = wk;
    qk = q(k + 1);
    wk = w(k + 1);
    Nk = N_next;
    Mk = M_next;
    uk = u_next;
    vk = v_next;
  }
}

Eigen::VectorXd PhsRod::rhs(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u) const {
  Eigen::VectorXd xdot(state_size());
  rhs(x, u, xdot);
  return xdot;
}

Eigen::SparseMatrix<double> PhsRod::structure_matrix(
    const Eigen::Ref<const Eigen::VectorXd>& x) const {
  check_state(x);
  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(static_cast<size_t>(n_) * 14 * 9);
  const double inv_h = 1.0 / h_;
  const Matrix3d I = Matrix3d::Identity();
  // One coupling block B at (row, col) and -B' at (col, row): skew by construction. The
  // discrete J_d acts on the efforts; J = J_d / h acts on grad H_d = h e.
  auto add_pair = [&](int row, int col, const Matrix3d& block) {
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        triplets.emplace_back(row + i, col + j, block(i, j) * inv_h);
        triplets.emplace_back(col + j, row + i, -block(i, j) * inv_h);
      }
    }
  };
  auto add_skew = [&](int at, const Vector3d& axis) {
    const Matrix3d skew = hat(axis);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (i != j) triplets.emplace_back(at + i, at + j, skew(i, j) * inv_h);
  };
  for (int k = 1; k <= n_; ++k) {
    const Matrix3d u_hat = hat(rod_.u_star + x.segment<3>(index(k, 2)));
    const Matrix3d v_hat = hat(rod_.v_star + x.segment<3>(index(k, 0)));
    add_pair(index(k, 0), index(k, 1), I * inv_h + 0.5 * u_hat);  // D + u^ (averaged)
    add_pair(index(k, 0), index(k, 3), 0.5 * v_hat);
    add_pair(index(k, 2), index(k, 3), I * inv_h + 0.5 * u_hat);
    if (k >= 2) {
      add_pair(index(k, 0), index(k - 1, 1), -I * inv_h + 0.5 * u_hat);
      add_pair(index(k, 0), index(k - 1, 3), 0.5 * v_hat);
      add_pair(index(k, 2), index(k - 1, 3), -I * inv_h + 0.5 * u_hat);
    }
  }
  for (int j = 1; j <= n_; ++j) {
    const Vector3d w = rho_j_inverse_ * x.segment<3>(index(j, 3));
    add_skew(index(j, 1), -rho_a_ * w);                // -rho A w^
    add_skew(index(j, 3), x.segment<3>(index(j, 3)));  // hat(x4)
  }
  Eigen::SparseMatrix<double> J(state_size(), state_size());
  J.setFromTriplets(triplets.begin(), triplets.end());
  return J;
}

Eigen::SparseMatrix<double> PhsRod::dissipation_matrix() const {
  std::vector<Eigen::Triplet<double>> triplets;
  for (int j = 1; j <= n_; ++j) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        const int q_row = index(j, 1) + r, w_row = index(j, 3) + r;
        if (Bse_(r, c) != 0.0) triplets.emplace_back(q_row, index(j, 1) + c, Bse_(r, c) / h_);
        if (Bbt_(r, c) != 0.0) triplets.emplace_back(w_row, index(j, 3) + c, Bbt_(r, c) / h_);
      }
    }
  }
  Eigen::SparseMatrix<double> R(state_size(), state_size());
  R.setFromTriplets(triplets.begin(), triplets.end());
  return R;
}

Eigen::MatrixXd PhsRod::input_matrix(const Eigen::Ref<const Eigen::VectorXd>& x,
                                     const PhsInput& u) const {
  check_state(x);
  const double inv_h = 1.0 / h_;
  const Matrix3d I = Matrix3d::Identity();
  Eigen::MatrixXd g = Eigen::MatrixXd::Zero(state_size(), 12);
  const Matrix3d u1_hat = hat(rod_.u_star + x.segment<3>(index(1, 2)));
  const Matrix3d v1_hat = hat(rod_.v_star + x.segment<3>(index(1, 0)));
  const Matrix3d ut_hat = hat(rod_.u_star + Kbt_inverse_ * u.segment<3>(9));
  const Matrix3d vt_hat = hat(rod_.v_star + Kse_inverse_ * u.segment<3>(6));
  // Base: the node-0 columns of the half-node rows of cell 1 (eq. 51's g_1, g_3).
  g.block<3, 3>(index(1, 0), 0) = -I * inv_h + 0.5 * u1_hat;
  g.block<3, 3>(index(1, 0), 3) = 0.5 * v1_hat;
  g.block<3, 3>(index(1, 2), 3) = -I * inv_h + 0.5 * u1_hat;
  // Tip: minus the transpose of the half-node (n + 1) rows (eq. 52's g_2, g_4).
  g.block<3, 3>(index(n_, 1), 6) = I * inv_h + 0.5 * ut_hat;
  g.block<3, 3>(index(n_, 3), 6) = 0.5 * vt_hat;
  g.block<3, 3>(index(n_, 3), 9) = I * inv_h + 0.5 * ut_hat;
  return g;
}

PhsInput PhsRod::output(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u) const {
  // Eq. (54), y = g' dH/dx, from the six nonzero 3 x 3 blocks of g (input_matrix) and
  // dH/dx = h e, without forming g: the closed loop evaluates this in every right-hand side.
  // With hat(a)' = -hat(a):
  //   y_q0 = -N_1 - h/2 u_1^ N_1,   y_w0 = -M_1 - h/2 (v_1^ N_1 + u_1^ M_1),
  //   y_N  = q_n - h/2 (u_t^ q_n + v_t^ w_n),   y_M = w_n - h/2 u_t^ w_n.
  check_state(x);
  const Vector3d N1 = Kse_ * x.segment<3>(index(1, 0));
  const Vector3d M1 = Kbt_ * x.segment<3>(index(1, 2));
  const Vector3d u1 = rod_.u_star + x.segment<3>(index(1, 2));
  const Vector3d v1 = rod_.v_star + x.segment<3>(index(1, 0));
  const Vector3d qn = x.segment<3>(index(n_, 1)) / rho_a_;
  const Vector3d wn = rho_j_inverse_ * x.segment<3>(index(n_, 3));
  const Vector3d ut = rod_.u_star + Kbt_inverse_ * u.segment<3>(9);
  const Vector3d vt = rod_.v_star + Kse_inverse_ * u.segment<3>(6);
  const double half_h = 0.5 * h_;
  PhsInput y;
  y.segment<3>(0) = -N1 - half_h * u1.cross(N1);
  y.segment<3>(3) = -M1 - half_h * (v1.cross(N1) + u1.cross(M1));
  y.segment<3>(6) = qn - half_h * (ut.cross(qn) + vt.cross(wn));
  y.segment<3>(9) = wn - half_h * ut.cross(wn);
  return y;
}

double PhsRod::dissipated_power(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  check_state(x);
  double power = 0.0;
  for (int j = 1; j <= n_; ++j) {
    const Vector3d q = x.segment<3>(index(j, 1)) / rho_a_;
    const Vector3d w = rho_j_inverse_ * x.segment<3>(index(j, 3));
    power += q.dot(Bse_ * q) + w.dot(Bbt_ * w);
  }
  return h_ * power;
}

double PhsRod::gravity_power(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  check_state(x);
  if (options_.gravity.isZero(0.0)) return 0.0;
  node_rotations(x, options_.base.rotation, rotation_scratch_);
  double power = 0.0;
  for (int j = 1; j <= n_; ++j) {
    const Vector3d q = x.segment<3>(index(j, 1)) / rho_a_;
    power += rho_a_ * q.dot(rotation_scratch_[j].transpose() * options_.gravity);
  }
  return h_ * power;
}

double PhsRod::supplied_power(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u) const {
  // y'u without forming g: the boundary terms of the rhs dotted with grad H_d.
  const double inv_h = 1.0 / h_;
  const Matrix3d I = Matrix3d::Identity();
  const Vector3d N1 = Kse_ * x.segment<3>(index(1, 0));
  const Vector3d M1 = Kbt_ * x.segment<3>(index(1, 2));
  const Vector3d qn = x.segment<3>(index(n_, 1)) / rho_a_;
  const Vector3d wn = rho_j_inverse_ * x.segment<3>(index(n_, 3));
  const Matrix3d u1_hat = hat(rod_.u_star + x.segment<3>(index(1, 2)));
  const Matrix3d v1_hat = hat(rod_.v_star + x.segment<3>(index(1, 0)));
  const Matrix3d ut_hat = hat(rod_.u_star + Kbt_inverse_ * u.segment<3>(9));
  const Matrix3d vt_hat = hat(rod_.v_star + Kse_inverse_ * u.segment<3>(6));
  const Vector3d q0 = u.segment<3>(0), w0 = u.segment<3>(3);
  const Vector3d Nt = u.segment<3>(6), Mt = u.segment<3>(9);
  const double boundary = N1.dot((-I * inv_h + 0.5 * u1_hat) * q0 + 0.5 * v1_hat * w0) +
                          M1.dot((-I * inv_h + 0.5 * u1_hat) * w0) +
                          qn.dot((I * inv_h + 0.5 * ut_hat) * Nt) +
                          wn.dot(0.5 * vt_hat * Nt + (I * inv_h + 0.5 * ut_hat) * Mt);
  return h_ * boundary + gravity_power(x);
}

template <typename BlockSink>
void PhsRod::jacobian_blocks(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u,
                             BlockSink&& sink) const {
  const double inv_h = 1.0 / h_;
  const Matrix3d I = Matrix3d::Identity();
  auto q = [&](int k) -> Vector3d {
    return k == 0 ? Vector3d(u.segment<3>(0)) : Vector3d(x.segment<3>(index(k, 1)) / rho_a_);
  };
  auto w = [&](int k) -> Vector3d {
    return k == 0 ? Vector3d(u.segment<3>(3))
                  : Vector3d(rho_j_inverse_ * x.segment<3>(index(k, 3)));
  };
  auto curvature = [&](int k) -> Vector3d {
    return k == n_ + 1 ? Vector3d(rod_.u_star + Kbt_inverse_ * u.segment<3>(9))
                       : Vector3d(rod_.u_star + x.segment<3>(index(k, 2)));
  };
  auto strain = [&](int k) -> Vector3d {
    return k == n_ + 1 ? Vector3d(rod_.v_star + Kse_inverse_ * u.segment<3>(6))
                       : Vector3d(rod_.v_star + x.segment<3>(index(k, 0)));
  };
  for (int k = 1; k <= n_; ++k) {
    const int r1 = index(k, 0), r3 = index(k, 2);
    const Vector3d q_mean = 0.5 * (q(k) + q(k - 1)), w_mean = 0.5 * (w(k) + w(k - 1));
    const Matrix3d u_hat = hat(curvature(k)), v_hat = hat(strain(k));
    const Matrix3d w_mean_hat = hat(w_mean);
    sink(r1, index(k, 0), -w_mean_hat);
    sink(r1, index(k, 2), -hat(q_mean));
    sink(r1, index(k, 1), (I * inv_h + 0.5 * u_hat) / rho_a_);
    sink(r1, index(k, 3), 0.5 * v_hat * rho_j_inverse_);
    sink(r3, index(k, 2), -w_mean_hat);
    sink(r3, index(k, 3), (I * inv_h + 0.5 * u_hat) * rho_j_inverse_);
    if (k >= 2) {
      sink(r1, index(k - 1, 1), (-I * inv_h + 0.5 * u_hat) / rho_a_);
      sink(r1, index(k - 1, 3), 0.5 * v_hat * rho_j_inverse_);
      sink(r3, index(k - 1, 3), (-I * inv_h + 0.5 * u_hat) * rho_j_inverse_);
    }
  }
  for (int j = 1; j <= n_; ++j) {
    const int r2 = index(j, 1), r4 = index(j, 3);
    const Vector3d Nj = Kse_ * x.segment<3>(index(j, 0));
    const Vector3d Mj = Kbt_ * x.segment<3>(index(j, 2));
    const Matrix3d uj_hat = hat(curvature(j)), vj_hat = hat(strain(j));
    const Matrix3d wj_hat = hat(w(j));
    sink(r2, index(j, 0), (-I * inv_h + 0.5 * uj_hat) * Kse_);
    sink(r2, index(j, 2), -0.5 * hat(Nj));
    sink(r2, index(j, 1), -wj_hat - Bse_ / rho_a_);
    sink(r2, index(j, 3), hat(x.segment<3>(index(j, 1))) * rho_j_inverse_);
    sink(r4, index(j, 0), 0.5 * (vj_hat * Kse_ - hat(Nj)));
    sink(r4, index(j, 2), (-I * inv_h + 0.5 * uj_hat) * Kbt_ - 0.5 * hat(Mj));
    sink(r4, index(j, 3),
         hat(x.segment<3>(index(j, 3))) * rho_j_inverse_ - wj_hat - Bbt_ * rho_j_inverse_);
    if (j < n_) {
      const Vector3d Nj1 = Kse_ * x.segment<3>(index(j + 1, 0));
      const Vector3d Mj1 = Kbt_ * x.segment<3>(index(j + 1, 2));
      const Matrix3d uj1_hat = hat(curvature(j + 1)), vj1_hat = hat(strain(j + 1));
      sink(r2, index(j + 1, 0), (I * inv_h + 0.5 * uj1_hat) * Kse_);
      sink(r2, index(j + 1, 2), -0.5 * hat(Nj1));
      sink(r4, index(j + 1, 0), 0.5 * (vj1_hat * Kse_ - hat(Nj1)));
      sink(r4, index(j + 1, 2), (I * inv_h + 0.5 * uj1_hat) * Kbt_ - 0.5 * hat(Mj1));
    }
  }
}

void PhsRod::jacobian(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u,
                      Eigen::SparseMatrix<double>& jacobian) const {
  check_state(x);
  if (jacobian.rows() != state_size() || jacobian.cols() != state_size() ||
      jacobian.nonZeros() != pattern_.nonZeros() || !jacobian.isCompressed()) {
    throw std::invalid_argument(
        "the Jacobian matrix passed to PhsRod::jacobian does not have the rod's pattern; "
        "start from a copy of jacobian_pattern()");
  }
  double* values = jacobian.valuePtr();
  size_t slot = 0;
  jacobian_blocks(x, u, [&](int, int, const Matrix3d& block) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) values[block_slots_[slot++]] = block(i, j);
  });
}

Eigen::SparseMatrix<double> PhsRod::jacobian(const Eigen::Ref<const Eigen::VectorXd>& x,
                                             const PhsInput& u) const {
  Eigen::SparseMatrix<double> result = pattern_;
  jacobian(x, u, result);
  return result;
}

template <typename PointSink>
void PhsRod::integrate_centreline(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u,
                                  const BasePose& base, PointSink&& sink) const {
  check_state(x);
  Matrix3d R = base.rotation;
  Vector3d p = base.position;
  sink(0, 0.0, p, R);
  for (int k = 1; k <= n_ + 1; ++k) {
    const bool tip = k == n_ + 1;
    const double length = tip ? 0.5 * h_ : h_;
    const Vector3d v = tip ? Vector3d(rod_.v_star + Kse_inverse_ * u.segment<3>(6))
                           : Vector3d(rod_.v_star + x.segment<3>(index(k, 0)));
    const Vector3d c = tip ? Vector3d(rod_.u_star + Kbt_inverse_ * u.segment<3>(9))
                           : Vector3d(rod_.u_star + x.segment<3>(index(k, 2)));
    // One cell of constant strain (eq. 17): p += R Gamma(theta) (length v), R = R exp(theta^),
    // with the two SE(3) factors sharing their coefficients and Gamma applied by cross
    // products (se3_step; the centreline is reconstructed in every closed-loop rhs).
    se3_step(length * c, length * v, p, R);
    // Back onto SO(3) (so3.hpp): the product of exact rotations drifts by ~1e-16 per cell.
    orthonormalize(R);
    sink(k, tip ? rod_.length : k * h_, p, R);
  }
}

PhsCentreline PhsRod::centreline(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u,
                                 const BasePose& base) const {
  PhsCentreline line;
  line.arclength.resize(n_ + 2);
  line.position.resize(n_ + 2, 3);
  line.rotation.resize(n_ + 2);
  integrate_centreline(x, u, base, [&](int k, double s, const Vector3d& p, const Matrix3d& R) {
    line.arclength[k] = s;
    line.position.row(k) = p.transpose();
    line.rotation[k] = R;
  });
  return line;
}

void PhsRod::tip_pose(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u,
                      const BasePose& base, Eigen::Vector3d& position,
                      Eigen::Matrix3d& rotation) const {
  integrate_centreline(x, u, base, [&](int k, double, const Vector3d& p, const Matrix3d& R) {
    if (k == n_ + 1) {
      position = p;
      rotation = R;
    }
  });
}

Eigen::VectorXd PhsRod::state_from_statics(const StaticsSolution& solution) const {
  const Eigen::VectorXd& s = solution.arclength;
  if (s.size() < 2 || std::abs(s[s.size() - 1] - rod_.length) > 1e-9 * rod_.length) {
    throw std::invalid_argument("the statics solution does not span the rod's length " +
                                format_value(rod_.length) + " m (its last arclength is " +
                                format_value(s.size() ? s[s.size() - 1] : 0.0) + " m)");
  }
  Eigen::VectorXd x = Eigen::VectorXd::Zero(state_size());
  for (int k = 1; k <= n_; ++k) {
    const double sk = half_node_arclength(k);
    const auto upper = std::upper_bound(s.data(), s.data() + s.size(), sk);
    int i = static_cast<int>(upper - s.data()) - 1;
    i = std::clamp(i, 0, static_cast<int>(s.size()) - 2);
    const double t = (sk - s[i]) / (s[i + 1] - s[i]);
    const Vector3d v =
        ((1.0 - t) * solution.strain.row(i) + t * solution.strain.row(i + 1)).transpose();
    const Vector3d c =
        ((1.0 - t) * solution.curvature.row(i) + t * solution.curvature.row(i + 1)).transpose();
    x.segment<3>(index(k, 0)) = v - rod_.v_star;  // Eq. (18)
    x.segment<3>(index(k, 2)) = c - rod_.u_star;  // Eq. (20)
  }
  return x;
}

PhsInput PhsRod::input_from_statics(const StaticsSolution& solution) const {
  PhsInput u = PhsInput::Zero();
  const Matrix3d& R = solution.rotation.back();
  const long last = solution.arclength.size() - 1;
  u.segment<3>(6) = R.transpose() * solution.internal_force.row(last).transpose();
  u.segment<3>(9) = R.transpose() * solution.internal_moment.row(last).transpose();
  return u;
}

StaticsSolution PhsRod::solve_statics(const StaticsLoads& loads, int min_points) const {
  require_count("min_points", min_points, 2, 1000000);
  // points - 1 = m (2n + 1) intervals put every half node (2k - 1) L / (2n + 1) on the grid.
  const int cells = 2 * n_ + 1;
  const int multiple = std::max(1, (min_points - 1 + cells - 1) / cells);
  StaticsOptions statics_options;
  statics_options.points = multiple * cells + 1;
  StaticsSolver solver(rod_, statics_options);
  return solver.solve(loads, options_.base, false);
}

Eigen::VectorXd PhsRod::static_equilibrium(const Eigen::Ref<const Eigen::VectorXd>& guess,
                                           const PhsInput& u, double tolerance,
                                           int max_iterations) const {
  check_state(guess);
  require_positive("tolerance", tolerance, "");
  require_count("max_iterations", max_iterations, 1, 10000);
  Eigen::VectorXd x = guess;
  Eigen::VectorXd f = rhs(x, u);
  Eigen::SparseMatrix<double> jac = pattern_;
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  lu.analyzePattern(jac);
  double step_norm = 0.0;
  for (int iteration = 1; iteration <= max_iterations; ++iteration) {
    if (f.norm() == 0.0) return x;
    jacobian(x, u, jac);
    lu.factorize(jac);
    if (lu.info() != Eigen::Success) {
      throw std::runtime_error("PhsRod::static_equilibrium: the Jacobian is singular at "
                               "iteration " +
                               std::to_string(iteration));
    }
    const Eigen::VectorXd step = lu.solve(f);
    x -= step;
    f = rhs(x, u);
    step_norm = step.norm();
    if (step_norm <= tolerance * std::max(x.norm(), 1e-300)) return x;
  }
  std::ostringstream message;
  message << "PhsRod::static_equilibrium did not converge in " << max_iterations
          << " iterations: last step norm " << step_norm << ", residual norm " << f.norm();
  throw std::runtime_error(message.str());
}

// ---- The rod as an OdeSystem -------------------------------------------------------------------

PhsRodSystem::PhsRodSystem(const PhsRod& rod, const PhsInput& input) : rod_(rod), input_(input) {
  require_finite("PhsRodSystem.input", input_, "SI");
}

void PhsRodSystem::rhs(double, const Eigen::Ref<const Eigen::VectorXd>& x,
                       Eigen::Ref<Eigen::VectorXd> xdot) {
  rod_.rhs(x, input_, xdot);
}

void PhsRodSystem::jacobian(double, const Eigen::Ref<const Eigen::VectorXd>& x,
                            Eigen::SparseMatrix<double>& jacobian) {
  rod_.jacobian(x, input_, jacobian);
}

void PhsRodSystem::quadrature(double, const Eigen::Ref<const Eigen::VectorXd>& x,
                              Eigen::Ref<Eigen::VectorXd> qdot) {
  qdot[0] = rod_.dissipated_power(x);
  qdot[1] = rod_.supplied_power(x, input_);
}

Eigen::VectorXd energy_scaled_atol(const PhsRod& rod, double rtol, double energy) {
  require_positive("rtol", rtol, "");
  require_positive("energy", energy, "J");
  const RodParams& params = rod.rod();
  const Eigen::Vector3d kse = params.Kse().diagonal();
  const Eigen::Vector3d kbt = params.Kbt().diagonal();
  const Eigen::Vector3d rho_j_inverse = params.rotational_inertia_per_length().inverse().diagonal();
  const double rho_a_inverse = 1.0 / params.mass_per_length();
  const double density = 2.0 * energy / params.length;
  Eigen::VectorXd atol(rod.state_size());
  for (int k = 1; k <= rod.elements(); ++k) {
    for (int c = 0; c < 3; ++c) {
      atol[PhsRod::index(k, 0) + c] = rtol * std::sqrt(density / kse[c]);
      atol[PhsRod::index(k, 1) + c] = rtol * std::sqrt(density / rho_a_inverse);
      atol[PhsRod::index(k, 2) + c] = rtol * std::sqrt(density / kbt[c]);
      atol[PhsRod::index(k, 3) + c] = rtol * std::sqrt(density / rho_j_inverse[c]);
    }
  }
  return atol;
}

// ---- Release test ------------------------------------------------------------------------------

void PhsReleaseOptions::validate() const {
  require_finite("tip_force", tip_force, "N");
  require_finite("gravity", gravity, "m/s^2");
  require_count("elements", elements, 1, 10000);
  require_positive("duration", duration, "s");
  require_positive("output_dt", output_dt, "s");
  if (output_dt > duration) {
    throw std::invalid_argument("output_dt = " + format_value(output_dt) +
                                " s exceeds the duration " + format_value(duration) + " s");
  }
  require_count("frame_count", frame_count, 0, 100000);
}

PhsReleaseResult simulate_phs_release(const RodParams& rod, const PhsReleaseOptions& options) {
  options.validate();
  PhsRodOptions rod_options;
  rod_options.elements = options.elements;
  rod_options.gravity = options.gravity;
  const PhsRod phs(rod, rod_options);

  StaticsLoads loads;
  loads.tip_force = options.tip_force;
  loads.gravity = options.gravity;
  const StaticsSolution statics = phs.solve_statics(loads);
  const Eigen::VectorXd x0 = phs.state_from_statics(statics);
  const double energy0 = phs.hamiltonian(x0);

  IntegratorOptions integrator_options = options.integrator;
  if (integrator_options.atol.size() == 0) {
    // With no load at all, scale by a tiny fraction of the bending energy EI / L.
    const double scale = energy0 > 0.0 ? energy0 : 1e-12 * rod.Kbt()(0, 0) / rod.length;
    integrator_options.atol = energy_scaled_atol(phs, integrator_options.rtol, scale);
  }
  // The decoupled Newton matrices (the rest pattern) leave out couplings proportional to the
  // bending: measured on the undamped steel rod released from 0.21 rad (0.5 N), they fell back
  // to the full matrices after 718 steps that measured a contraction, and changed its step
  // sequence, on the fibre (2.2e-3 rad) they never did. Above 0.02 rad of held bending the full
  // matrices are used from the start.
  double bend_angle = 0.0;
  for (int k = 1; k <= phs.elements(); ++k) {
    bend_angle =
        std::max(bend_angle, x0.segment<3>(PhsRod::index(k, 2)).head<2>().norm() * rod.length);
  }
  if (bend_angle > 0.02) integrator_options.decoupled_newton = false;
  PhsRodSystem system(phs);
  Integrator integrator(system, integrator_options);

  const long count = std::max(1L, std::lround(options.duration / options.output_dt));
  std::vector<double> times(count + 1);
  for (long i = 0; i <= count; ++i) times[i] = options.duration * static_cast<double>(i) / count;

  std::vector<long> frame_indices;
  if (options.frame_count == 1) frame_indices.push_back(0);
  for (int f = 0; options.frame_count > 1 && f < options.frame_count; ++f) {
    frame_indices.push_back(
        std::lround(static_cast<double>(f) * count / (options.frame_count - 1)));
  }

  PhsReleaseResult result;
  const long T = count + 1;
  result.time.resize(T);
  result.tip_position.resize(T, 3);
  result.energy.resize(T);
  result.dissipated.resize(T);
  result.supplied.resize(T);
  result.frame_times.resize(static_cast<long>(frame_indices.size()));
  long output = 0;
  size_t next_frame = 0;
  const PhsInput zero_input = PhsInput::Zero();
  auto observer = [&](double t, const Eigen::VectorXd& x, const Eigen::VectorXd& q) {
    Eigen::Vector3d tip_position;
    Eigen::Matrix3d tip_rotation;
    phs.tip_pose(x, zero_input, phs.options().base, tip_position, tip_rotation);
    result.time[output] = t;
    result.tip_position.row(output) = tip_position.transpose();
    result.energy[output] = phs.hamiltonian(x);
    result.dissipated[output] = q[0];
    result.supplied[output] = q[1];
    while (next_frame < frame_indices.size() && frame_indices[next_frame] == output) {
      result.frame_times[static_cast<long>(next_frame)] = t;
      result.frames.push_back(phs.centreline(x, zero_input).position);
      ++next_frame;
    }
    ++output;
  };
  const auto start = std::chrono::steady_clock::now();
  integrator.integrate(0.0, x0, times, observer);
  result.wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  result.stats = integrator.stats();
  double worst = 0.0;
  for (long i = 0; i < T; ++i) {
    worst = std::max(
        worst, std::abs(result.energy[i] - energy0 + result.dissipated[i] - result.supplied[i]));
  }
  result.energy_balance_residual = energy0 > 0.0 ? worst / energy0 : worst;
  return result;
}

}  // namespace phrod
