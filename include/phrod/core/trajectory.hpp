#pragma once
/// @file trajectory.hpp
/// Desired tip trajectories p*(t) in the lateral plane (x, y): a constant setpoint, the
/// Archimedean scanning spiral of thesis §6.2 (final point [0, 10] µm, 100 points, 3 turns),
/// and any user trajectory given as samples. All are a table of samples (t_k, p_k) with an
/// interpolation rule; before the first sample p* is the first point, after the last the last.

#include <Eigen/Dense>

namespace phrod {

/// How p*(t) runs between samples.
enum class Interpolation {
  kHold,    ///< Zero-order hold: p_k on [t_k, t_k+1) (a sequence of setpoints, as the thesis).
  kLinear,  ///< Piecewise linear.
  kCubic,   ///< C1 piecewise cubic Hermite with centred-difference slopes (Catmull-Rom).
};

/// How the spiral's angle advances with time.
enum class SpiralTiming {
  kConstantAngularVelocity,  ///< theta = omega t, r = P theta / (2 pi).
  kConstantLinearVelocity,   ///< theta = sqrt(4 pi v t / P) (Mahmood & Moheimani 2011).
};

/// An Archimedean spiral from `centre` out to `final_point` in `turns` turns.
struct SpiralOptions {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();           ///< m.
  Eigen::Vector2d final_point = Eigen::Vector2d(0.0, 10e-6);  ///< m (thesis: [0, 10] µm).
  int points = 100;         ///< Samples, both ends included; >= 2 (thesis: 100).
  double turns = 3.0;       ///< > 0 (thesis: 3).
  double start_time = 0.0;  ///< s.
  double duration = 10.0;   ///< s, > 0 (the thesis does not give it).
  SpiralTiming timing = SpiralTiming::kConstantAngularVelocity;
  Interpolation interpolation = Interpolation::kHold;

  void validate() const;
};

class Trajectory {
 public:
  /// p*(t) = target for all t.
  static Trajectory setpoint(const Eigen::Vector2d& target);
  /// Samples at strictly increasing finite times (>= 2), finite points of shape (K, 2).
  /// Throws std::invalid_argument naming the offending sample.
  static Trajectory from_samples(const Eigen::VectorXd& times,
                                 const Eigen::Matrix<double, Eigen::Dynamic, 2>& points,
                                 Interpolation interpolation);
  /// The scanning spiral; throws std::invalid_argument for invalid options.
  static Trajectory spiral(const SpiralOptions& options);

  Eigen::Vector2d position(double time) const;  ///< p*(t), m.
  Eigen::Vector2d velocity(double time) const;  ///< dp*/dt, m/s (zero for kHold).

  const Eigen::VectorXd& times() const { return times_; }
  const Eigen::Matrix<double, Eigen::Dynamic, 2>& points() const { return points_; }
  Interpolation interpolation() const { return interpolation_; }
  double start_time() const { return times_[0]; }
  double end_time() const { return times_[times_.size() - 1]; }

 private:
  Trajectory() = default;
  /// The samples around a time: index k, p_k, p_k+1, t_k+1 - t_k and the fraction u in [0, 1).
  struct Segment {
    Eigen::Index k;
    Eigen::Vector2d start;
    Eigen::Vector2d end;
    double step;
    double u;
  };
  Eigen::Index interval(double time) const;  ///< k with t_k <= time < t_k+1 (clamped).
  Segment segment(double time) const;
  Eigen::Vector2d slope(Eigen::Index k) const;  ///< Catmull-Rom tangent at sample k.

  Eigen::VectorXd times_;
  Eigen::Matrix<double, Eigen::Dynamic, 2> points_;
  Interpolation interpolation_ = Interpolation::kHold;
};

}  // namespace phrod
