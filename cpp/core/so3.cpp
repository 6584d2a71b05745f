#include "phrod/core/so3.hpp"

#include <cmath>

namespace phrod {

Eigen::Matrix3d exp_so3(const Eigen::Vector3d& theta) {
  const double angle_squared = theta.squaredNorm();
  const Eigen::Matrix3d skew = hat(theta);
  double a, b;  // sin(t)/t and (1 - cos(t))/t^2, by series below 1e-4 rad.
  if (angle_squared < 1e-8) {
    a = 1.0 - angle_squared / 6.0;
    b = 0.5 - angle_squared / 24.0;
  } else {
    const double angle = std::sqrt(angle_squared);
    a = std::sin(angle) / angle;
    b = (1.0 - std::cos(angle)) / angle_squared;
  }
  return Eigen::Matrix3d::Identity() + a * skew + b * skew * skew;
}

Eigen::Vector3d log_so3(const Eigen::Matrix3d& rotation) {
  const Eigen::AngleAxisd angle_axis(rotation);
  return angle_axis.angle() * angle_axis.axis();
}

}  // namespace phrod
