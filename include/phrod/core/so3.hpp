#pragma once
/// @file so3.hpp
/// The rotation-group helpers used by every rod model: the hat map of thesis Table 2, its
/// inverse, the exponential and logarithm maps and the re-orthonormalisation of a rotation matrix.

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
  return 0.5 *
         Eigen::Vector3d(skew(2, 1) - skew(1, 2), skew(0, 2) - skew(2, 0), skew(1, 0) - skew(0, 1));
}

/// exp(hat(theta)) by Rodrigues' formula, accurate for small angles.
Eigen::Matrix3d exp_so3(const Eigen::Vector3d& theta);

/// log of a rotation matrix: the rotation vector theta with exp_so3(theta) = rotation,
/// |theta| <= pi.
Eigen::Vector3d log_so3(const Eigen::Matrix3d& rotation);

/// The iteration of the polar decomposition that orthonormalize runs.
enum class PolarIteration {
  kNewtonSchulz,  ///< R <- R (3 I - R'R) / 2: products only, the error R'R - I squared.
  kNewton,        ///< R <- (R + R^-T) / 2: a 3x3 inverse per step, quadratic as well.
};

// orthonormalize runs in the shooting's stage loop: it must be inlined (GCC kept it out of line).
#if defined(__GNUC__)
#define PHROD_SO3_INLINE inline __attribute__((always_inline))
#else
#define PHROD_SO3_INLINE inline
#endif

/// Projects a nearly orthonormal matrix back onto SO(3), in place (its polar factor), by `steps`
/// steps of `iteration`. The one re-orthonormalisation of phrod: one Newton-Schulz step after
/// each interval of the classic dynamics along s, after the rotation update of the
/// port-Hamiltonian rod and after each retraction of a multiple-shooting interface rotation;
/// two Newton steps after each RK4 interval of the statics (whose results, and those of the
/// models started from them, stay bit for bit those of before this function was shared).
PHROD_SO3_INLINE void orthonormalize(Eigen::Matrix3d& rotation,
                                     PolarIteration iteration = PolarIteration::kNewtonSchulz,
                                     int steps = 1) {
  for (int step = 0; step < steps; ++step) {
    if (iteration == PolarIteration::kNewton) {
      rotation = 0.5 * (rotation + rotation.inverse().transpose());
    } else {
      const Eigen::Matrix3d gram = rotation.transpose() * rotation;
      const Eigen::Matrix3d correction = 1.5 * Eigen::Matrix3d::Identity() - 0.5 * gram;
      rotation = (rotation * correction).eval();
    }
  }
}

}  // namespace phrod
