#pragma once
/// @file so3.hpp
/// The rotation-group helpers used by every rod model: the hat map of thesis Table 2, its
/// inverse, the exponential map and the re-orthonormalisation of a rotation matrix.

#include <Eigen/Dense>

namespace phrod {

/// hat(u) u2 = u x u2 (thesis Table 2): the skew-symmetric matrix of u.
inline Eigen::Matrix3d hat(const Eigen::Vector3d& u) {
  Eigen::Matrix3d skew;
  skew << 0.0, -u.z(), u.y(), u.z(), 0.0, -u.x(), -u.y(), u.x(), 0.0;
  return skew;
}

/// vee(hat(u)) = u, taking the skew part of its argument.
inline Eigen::Vector3d vee(const Eigen::Matrix3d& skew) {
  return 0.5 * Eigen::Vector3d(skew(2, 1) - skew(1, 2), skew(0, 2) - skew(2, 0),
                               skew(1, 0) - skew(0, 1));
}

/// exp(hat(theta)) by Rodrigues' formula, accurate for small angles.
Eigen::Matrix3d exp_so3(const Eigen::Vector3d& theta);

/// log of a rotation matrix: the rotation vector theta with exp_so3(theta) = rotation,
/// |theta| <= pi.
Eigen::Vector3d log_so3(const Eigen::Matrix3d& rotation);

/// Nearest rotation to a nearly orthonormal matrix (two Newton steps of the polar
/// decomposition, R <- (R + R^-T)/2): restores orthonormality to round-off after a step of a
/// Runge-Kutta scheme, which preserves it only to the scheme's order.
Eigen::Matrix3d orthonormalize(const Eigen::Matrix3d& nearly_rotation);

}  // namespace phrod
