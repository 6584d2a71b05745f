// Trajectories: the spiral's geometry (centre, end point, turns, Archimedean radius, timing)
// and the interpolation rules, against the definitions.
#include <gtest/gtest.h>

#include <cmath>

#include "phrod/core/constants.hpp"
#include "phrod/core/trajectory.hpp"

namespace phrod {
namespace {

TEST(Spiral, ThesisSpiralGeometry) {
  SpiralOptions options;  // [0, 10] µm, 100 points, 3 turns
  const Trajectory spiral = Trajectory::spiral(options);
  ASSERT_EQ(spiral.points().rows(), 100);
  EXPECT_LT((spiral.points().row(0)).norm(), 1e-20);
  EXPECT_NEAR(spiral.points()(99, 0), 0.0, 1e-18);
  EXPECT_NEAR(spiral.points()(99, 1), 10e-6, 1e-18);
  // Unwrapped angle covers 3 turns; radius proportional to angle (Archimedean).
  double unwrapped = 0.0;
  for (int k = 2; k < 100; ++k) {
    const Eigen::Vector2d a = spiral.points().row(k - 1).transpose();
    const Eigen::Vector2d b = spiral.points().row(k).transpose();
    unwrapped += std::atan2(a.x() * b.y() - a.y() * b.x(), a.dot(b));
    const double expected_radius = 10e-6 * k / 99.0;
    EXPECT_NEAR(b.norm(), expected_radius, 1e-18);
  }
  const double first_step_angle = 2.0 * kPi * 3.0 / 99.0;
  EXPECT_NEAR(unwrapped + first_step_angle, 2.0 * kPi * 3.0, 1e-9);
  EXPECT_DOUBLE_EQ(spiral.end_time() - spiral.start_time(), options.duration);
}

TEST(Spiral, ConstantLinearVelocityKeepsTheSpeedEven) {
  SpiralOptions options;
  options.points = 4001;
  options.timing = SpiralTiming::kConstantLinearVelocity;
  const Trajectory spiral = Trajectory::spiral(options);
  const auto& p = spiral.points();
  // Arc length of r = a theta: ds = a sqrt(1 + theta^2) dtheta. With theta = theta_f sqrt(t/T)
  // the speed is proportional to sqrt(1 + 1/theta^2): constant once theta >> 1.
  const double theta_final = 2.0 * kPi * 3.0;
  auto theta_at = [&](int k, bool linear) {
    const double fraction = k / 4000.0;
    return theta_final * (linear ? std::sqrt(fraction) : fraction);
  };
  const double early = (p.row(1001) - p.row(1000)).norm();
  const double late = (p.row(4000) - p.row(3999)).norm();
  const double theta_early = theta_at(1000, true), theta_late = theta_at(4000, true);
  const double expected_ratio = std::sqrt(1.0 + 1.0 / (theta_early * theta_early)) /
                                std::sqrt(1.0 + 1.0 / (theta_late * theta_late));
  EXPECT_NEAR(early / late, expected_ratio, 1e-3);
  EXPECT_NEAR(early / late, 1.0, 1e-2);  // nearly constant speed
  options.timing = SpiralTiming::kConstantAngularVelocity;
  const Trajectory uniform = Trajectory::spiral(options);
  const double early_uniform = (uniform.points().row(1001) - uniform.points().row(1000)).norm();
  const double late_uniform = (uniform.points().row(4000) - uniform.points().row(3999)).norm();
  // Constant angular velocity: the speed grows as sqrt(1 + theta^2).
  const double a = theta_at(1000, false), b = theta_at(4000, false);
  EXPECT_NEAR(early_uniform / late_uniform, std::sqrt(1 + a * a) / std::sqrt(1 + b * b), 1e-3);
}

TEST(Trajectory, InterpolationRules) {
  Eigen::VectorXd times(4);
  times << 0.0, 1.0, 2.0, 4.0;
  Eigen::Matrix<double, Eigen::Dynamic, 2> points(4, 2);
  points << 0.0, 0.0, 1.0, 2.0, 3.0, 2.0, 3.0, -2.0;
  const auto hold = Trajectory::from_samples(times, points, Interpolation::kHold);
  const auto linear = Trajectory::from_samples(times, points, Interpolation::kLinear);
  const auto cubic = Trajectory::from_samples(times, points, Interpolation::kCubic);
  for (int k = 0; k < 4; ++k) {
    for (const Trajectory* t : {&hold, &linear, &cubic}) {
      EXPECT_LT((t->position(times[k]) - points.row(k).transpose()).norm(), 1e-15);
    }
  }
  EXPECT_LT((hold.position(1.5) - Eigen::Vector2d(1.0, 2.0)).norm(), 1e-15);
  EXPECT_LT((linear.position(1.5) - Eigen::Vector2d(2.0, 2.0)).norm(), 1e-15);
  EXPECT_LT((linear.velocity(3.0) - Eigen::Vector2d(0.0, -2.0)).norm(), 1e-15);
  EXPECT_LT((hold.position(-1.0) - Eigen::Vector2d(0.0, 0.0)).norm(), 1e-15);
  EXPECT_LT((hold.position(9.0) - Eigen::Vector2d(3.0, -2.0)).norm(), 1e-15);
  // Cubic: C1 at the samples, velocity equal to the Catmull-Rom slope.
  const Eigen::Vector2d left = cubic.velocity(2.0 - 1e-9), right = cubic.velocity(2.0 + 1e-9);
  EXPECT_LT((left - right).norm(), 1e-6);
  EXPECT_LT((right - Eigen::Vector2d(2.0 / 3.0, -4.0 / 3.0)).norm(), 1e-6);
  // Velocity is the derivative of position.
  const double t = 2.7, h = 1e-6;
  EXPECT_LT((cubic.velocity(t) - (cubic.position(t + h) - cubic.position(t - h)) / (2 * h)).norm(),
            1e-6);
}

TEST(Trajectory, BadTrajectoriesRaise) {
  Eigen::Matrix<double, Eigen::Dynamic, 2> points(3, 2);
  points.setZero();
  EXPECT_THROW(Trajectory::from_samples(Eigen::Vector3d(0.0, 1.0, 1.0), points,
                                        Interpolation::kLinear),
               std::invalid_argument);
  EXPECT_THROW(Trajectory::from_samples(Eigen::Vector3d(0.0, std::nan(""), 1.0), points,
                                        Interpolation::kLinear),
               std::invalid_argument);
  EXPECT_THROW(Trajectory::from_samples(Eigen::VectorXd::Zero(1),
                                        Eigen::Matrix<double, Eigen::Dynamic, 2>::Zero(1, 2),
                                        Interpolation::kHold),
               std::invalid_argument);
  points(1, 0) = std::nan("");
  EXPECT_THROW(Trajectory::from_samples(Eigen::Vector3d(0.0, 1.0, 2.0), points,
                                        Interpolation::kLinear),
               std::invalid_argument);
  SpiralOptions options;
  options.duration = 0.0;
  EXPECT_THROW(Trajectory::spiral(options), std::invalid_argument);
  options = SpiralOptions{};
  options.points = 1;
  EXPECT_THROW(Trajectory::spiral(options), std::invalid_argument);
  options = SpiralOptions{};
  options.final_point = options.centre;
  EXPECT_THROW(Trajectory::spiral(options), std::invalid_argument);
  EXPECT_THROW(Trajectory::setpoint(Eigen::Vector2d(std::nan(""), 0.0)), std::invalid_argument);
}

}  // namespace
}  // namespace phrod
