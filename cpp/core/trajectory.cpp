#include "phrod/core/trajectory.hpp"
#include "phrod/core/constants.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "phrod/core/validation.hpp"

namespace phrod {

void SpiralOptions::validate() const {
  require_finite("SpiralOptions.centre", centre, "m");
  require_finite("SpiralOptions.final_point", final_point, "m");
  if ((final_point - centre).norm() == 0.0) {
    throw std::invalid_argument(
        "SpiralOptions.final_point is invalid: it must differ from the centre (a spiral of "
        "radius 0)");
  }
  require_count("SpiralOptions.points", points, 2, 100000000);
  require_positive("SpiralOptions.turns", turns, "");
  require_finite("SpiralOptions.start_time", start_time, "s");
  require_positive("SpiralOptions.duration", duration, "s");
}

Trajectory Trajectory::setpoint(const Eigen::Vector2d& target) {
  require_finite("target", target, "m");
  Trajectory trajectory;
  trajectory.times_ = Eigen::Vector2d(0.0, 1.0);
  trajectory.points_.resize(2, 2);
  trajectory.points_.row(0) = target.transpose();
  trajectory.points_.row(1) = target.transpose();
  trajectory.interpolation_ = Interpolation::kHold;
  return trajectory;
}

Trajectory Trajectory::from_samples(const Eigen::VectorXd& times,
                                    const Eigen::Matrix<double, Eigen::Dynamic, 2>& points,
                                    Interpolation interpolation) {
  if (times.size() < 2) {
    throw std::invalid_argument("a trajectory needs at least 2 samples, got " +
                                std::to_string(times.size()));
  }
  if (points.rows() != times.size()) {
    throw std::invalid_argument("trajectory points has " + std::to_string(points.rows()) +
                                " rows but times has " + std::to_string(times.size()) +
                                " samples: they must match");
  }
  require_finite("trajectory times", times, "s");
  require_finite("trajectory points", points, "m");
  for (Eigen::Index k = 1; k < times.size(); ++k) {
    if (!(times[k] > times[k - 1])) {
      throw std::invalid_argument(
          "trajectory times[" + std::to_string(k) + "] = " + format_value(times[k]) +
          " s is invalid: it must be > times[" + std::to_string(k - 1) +
          "] = " + format_value(times[k - 1]) + " s (times must increase strictly)");
    }
  }
  Trajectory trajectory;
  trajectory.times_ = times;
  trajectory.points_ = points;
  trajectory.interpolation_ = interpolation;
  return trajectory;
}

Trajectory Trajectory::spiral(const SpiralOptions& options) {
  options.validate();
  const Eigen::Vector2d offset = options.final_point - options.centre;
  const double final_radius = offset.norm();
  const double final_angle = std::atan2(offset.y(), offset.x());
  const double total_angle = 2.0 * kPi * options.turns;
  Eigen::VectorXd times(options.points);
  Eigen::Matrix<double, Eigen::Dynamic, 2> points(options.points, 2);
  for (int k = 0; k < options.points; ++k) {
    const double fraction = static_cast<double>(k) / (options.points - 1);  // of the duration
    // theta/theta_final: t/T at constant angular velocity; sqrt(t/T) at constant linear
    // velocity, since theta = sqrt(4 pi v t / P) and theta_final = sqrt(4 pi v T / P).
    const double angle_fraction =
        options.timing == SpiralTiming::kConstantAngularVelocity ? fraction : std::sqrt(fraction);
    const double theta = total_angle * angle_fraction;
    const double radius = final_radius * angle_fraction;  // r = P theta / (2 pi)
    // The spiral ends at the final point: its angle runs up to final_angle.
    const double angle = final_angle - total_angle + theta;
    times[k] = options.start_time + fraction * options.duration;
    points(k, 0) = options.centre.x() + radius * std::cos(angle);
    points(k, 1) = options.centre.y() + radius * std::sin(angle);
  }
  return from_samples(times, points, options.interpolation);
}

Eigen::Index Trajectory::interval(double time) const {
  const double* begin = times_.data();
  const double* end = begin + times_.size();
  const double* upper = std::upper_bound(begin, end, time);
  const Eigen::Index k = static_cast<Eigen::Index>(upper - begin) - 1;
  return std::clamp<Eigen::Index>(k, 0, times_.size() - 2);
}

Eigen::Vector2d Trajectory::slope(Eigen::Index k) const {
  const Eigen::Index last = times_.size() - 1;
  const Eigen::Index before = std::max<Eigen::Index>(k - 1, 0);
  const Eigen::Index after = std::min<Eigen::Index>(k + 1, last);
  return (points_.row(after) - points_.row(before)).transpose() / (times_[after] - times_[before]);
}

Trajectory::Segment Trajectory::segment(double time) const {
  const Eigen::Index k = interval(time);
  const double step = times_[k + 1] - times_[k];
  return Segment{k, points_.row(k).transpose(), points_.row(k + 1).transpose(), step,
                 (time - times_[k]) / step};
}

Eigen::Vector2d Trajectory::position(double time) const {
  if (!(time > times_[0])) return points_.row(0).transpose();
  const Eigen::Index last = times_.size() - 1;
  if (time >= times_[last]) return points_.row(last).transpose();
  const auto [k, start, end, step, u] = segment(time);
  switch (interpolation_) {
    case Interpolation::kHold:
      return start;
    case Interpolation::kLinear:
      return start + u * (end - start);
    case Interpolation::kCubic: {
      const double u2 = u * u, u3 = u2 * u;
      return (2 * u3 - 3 * u2 + 1) * start + (u3 - 2 * u2 + u) * step * slope(k) +
             (-2 * u3 + 3 * u2) * end + (u3 - u2) * step * slope(k + 1);
    }
  }
  return start;
}

Eigen::Vector2d Trajectory::velocity(double time) const {
  const Eigen::Index last = times_.size() - 1;
  if (!(time > times_[0]) || time >= times_[last]) return Eigen::Vector2d::Zero();
  const auto [k, start, end, step, u] = segment(time);
  switch (interpolation_) {
    case Interpolation::kHold:
      return Eigen::Vector2d::Zero();
    case Interpolation::kLinear:
      return (end - start) / step;
    case Interpolation::kCubic: {
      const double u2 = u * u;
      return ((6 * u2 - 6 * u) * start + (3 * u2 - 4 * u + 1) * step * slope(k) +
              (-6 * u2 + 6 * u) * end + (3 * u2 - 2 * u) * step * slope(k + 1)) /
             step;
    }
  }
  return Eigen::Vector2d::Zero();
}

}  // namespace phrod
