#pragma once
/// @file piezo.hpp
/// The PT230.94 piezoelectric tube as a port-Hamiltonian mass-spring-damper per lateral axis
/// (thesis §3.2, eq. 36-41, with the typos of MODEL_NOTES.md corrected).
///
/// State per axis: x_p1 = p_pzt (position, m), x_p2 = m_pzt (momentum, kg m/s). With
/// @f[ H_{pzt} = \tfrac12 K p_{pzt}^2 + \tfrac{1}{2M} m_{pzt}^2 @f]          (eq. 38, corrected)
/// @f[ \dot p_{pzt} = m_{pzt}/M,\quad
///     \dot m_{pzt} = -K p_{pzt} - b\, m_{pzt}/M + F(V) - F_{rod} @f]        (eq. 41, R = diag(0,
///     b))
/// where F(V) = V / force_factor is the electrical actuation force and F_rod the force the rod
/// exerts back on the tube (the rod's base-force output). Power balance:
/// dH/dt = -b q^2 + F(V) q - F_rod q with q = m/M (the base velocity given to the rod).

#include <Eigen/Dense>

#include "phrod/core/params.hpp"

namespace phrod {

/// Both lateral axes (x, y) of the tube; the axes are uncoupled and identical.
class PiezoTube {
 public:
  /// Throws std::invalid_argument for invalid parameters.
  explicit PiezoTube(const PiezoParams& params);

  const PiezoParams& params() const { return params_; }

  /// H_pzt of eq. (38) (corrected), J; position m, momentum kg m/s, per axis.
  double energy(const Eigen::Vector2d& position, const Eigen::Vector2d& momentum) const;
  /// e_p2 = m/M (eq. 40): the tube's velocity, m/s, which is the rod's base velocity input.
  Eigen::Vector2d velocity(const Eigen::Vector2d& momentum) const;
  /// F(V) = V / force_factor, N.
  Eigen::Vector2d force_from_voltage(const Eigen::Vector2d& voltage) const;
  /// V = force_factor * F, V.
  Eigen::Vector2d voltage_from_force(const Eigen::Vector2d& force) const;

  /// Eq. (41): time derivatives of position and momentum.
  void derivative(const Eigen::Vector2d& position, const Eigen::Vector2d& momentum,
                  const Eigen::Vector2d& actuator_force, const Eigen::Vector2d& rod_force,
                  Eigen::Vector2d& position_rate, Eigen::Vector2d& momentum_rate) const;

  /// One axis as a linear system x' = A x + B F on x = [p, m]: A = [[0, 1/M], [-K, -b/M]],
  /// B = [0, 1].
  Eigen::Matrix2d state_matrix() const;

  /// Exact response of one free axis (no rod) to a voltage held constant over each sample
  /// interval (zero-order hold), from rest: positions at `times` (s, increasing, first >= 0).
  /// voltage(k) acts on [times(k), times(k+1)). Uses the matrix exponential of the 2x2 system,
  /// so it has no discretisation error. Throws std::invalid_argument for non-finite or
  /// non-increasing times, or sizes that differ.
  Eigen::VectorXd voltage_response(const Eigen::VectorXd& times,
                                   const Eigen::VectorXd& voltage) const;

 private:
  PiezoParams params_;
};

}  // namespace phrod
