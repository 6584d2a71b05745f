#pragma once
/// @file statics.hpp
/// Static equilibrium of a Cosserat rod by the shooting method (thesis eq. 17 with the time
/// derivatives set to zero, §4.2 and its reference [8]).
///
/// Along the reference arclength s in [0, L], with v = R' Kse^-1 n + v* (eq. 13) and
/// u = R' Kbt^-1 m + u* (eq. 14):
/// @f[ p_s = R v,\quad R_s = R \hat u,\quad n_s = -f,\quad m_s = -\hat{p_s} n - l @f]
/// The base pose (p(0), R(0)) is given; the base wrench (n(0), m(0)) is unknown and found by
/// Newton's method so that the tip meets n(L) = F_tip and m(L) = M_tip. The integration is the
/// classic fourth-order Runge-Kutta scheme on `points - 1` equal intervals, with R projected
/// back onto SO(3) after every step; the Newton Jacobian comes from the variational equations
/// integrated alongside (exact for the discrete map up to that projection).
///
/// Sign convention (thesis §2.2): n(s) and m(s) are the force and moment that the material at
/// s+ exerts on the material at s-, in the global frame. At the base, n(0) and m(0) are
/// therefore the wrench that the rod transmits to its clamp, equal to the total applied load
/// (about p(0) for the moment).

#include <Eigen/Dense>
#include <vector>

#include "phrod/core/params.hpp"

namespace phrod {

/// Loads on the rod, global frame, SI.
struct StaticsLoads {
  Eigen::Vector3d tip_force = Eigen::Vector3d::Zero();   ///< F_tip, N.
  Eigen::Vector3d tip_moment = Eigen::Vector3d::Zero();  ///< M_tip, N m.
  /// g, m/s^2: adds the distributed force rho A g.
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();
  Eigen::Vector3d distributed_force = Eigen::Vector3d::Zero();   ///< f, N/m (besides gravity).
  Eigen::Vector3d distributed_moment = Eigen::Vector3d::Zero();  ///< l, N m/m.

  void validate() const;
};

/// The clamped base: its position and orientation (columns: the material directors d1 d2 d3,
/// d3 along the rod's axis when v* = e3).
struct BasePose {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();

  void validate() const;
};

struct StaticsOptions {
  int points = 100;         ///< Grid points along s, including both ends; >= 2.
  int max_iterations = 50;  ///< Newton iterations per load step.
  /// Convergence: |tip force residual| + |tip moment residual| / L <= tolerance * load scale,
  /// the load scale being |F_tip| + |M_tip|/L + |f| L + |l| (or EI/L^2 when all are zero).
  double tolerance = 1e-11;
  /// When Newton fails from the cold start, retry by ramping the loads over up to this many
  /// steps (load continuation). 1 disables it.
  int max_load_steps = 64;

  void validate() const;
};

/// The equilibrium, sampled at `points` grid points. Rows index s.
struct StaticsSolution {
  Eigen::VectorXd arclength;                                 ///< s, m, shape (N).
  Eigen::Matrix<double, Eigen::Dynamic, 3> position;         ///< p(s), m, shape (N, 3).
  std::vector<Eigen::Matrix3d> rotation;                     ///< R(s), N matrices.
  Eigen::Matrix<double, Eigen::Dynamic, 3> internal_force;   ///< n(s), N, global frame.
  Eigen::Matrix<double, Eigen::Dynamic, 3> internal_moment;  ///< m(s), N m, global frame.
  Eigen::Matrix<double, Eigen::Dynamic, 3> strain;           ///< v(s), local frame.
  Eigen::Matrix<double, Eigen::Dynamic, 3> curvature;        ///< u(s), 1/m, local frame.
  Eigen::Vector3d base_force = Eigen::Vector3d::Zero();      ///< n(0), N.
  Eigen::Vector3d base_moment = Eigen::Vector3d::Zero();     ///< m(0), N m.
  int iterations = 0;     ///< Newton iterations, summed over load steps.
  int load_steps = 1;     ///< 1 unless load continuation was needed.
  double residual = 0.0;  ///< Final scaled residual (see StaticsOptions::tolerance).

  Eigen::Vector3d tip_position() const { return position.row(position.rows() - 1).transpose(); }
  Eigen::Matrix3d tip_rotation() const { return rotation.back(); }
};

/// Shooting-method statics solver for one rod. Keeps the last converged base wrench so that a
/// sequence of nearby solves (a load sweep, a time-stepping caller) starts warm.
class StaticsSolver {
 public:
  /// Throws std::invalid_argument if the rod or the options are invalid.
  explicit StaticsSolver(const RodParams& rod, const StaticsOptions& options = {});

  /// Solves for the equilibrium. With `warm_start` the Newton iteration starts from the last
  /// converged base wrench (when there is one), otherwise from the rigid-rod wrench.
  /// Throws std::invalid_argument for invalid loads or base pose, and std::runtime_error with the
  /// residual and the iteration count when Newton (and load continuation) fails.
  StaticsSolution solve(const StaticsLoads& loads, const BasePose& base = {},
                        bool warm_start = true);

  /// Solve from a given base wrench guess [n(0); m(0)].
  StaticsSolution solve_from(const StaticsLoads& loads, const BasePose& base,
                             const Eigen::Matrix<double, 6, 1>& base_wrench_guess);

  /// Forgets the stored warm start.
  void reset_warm_start() { has_warm_start_ = false; }

  const RodParams& rod() const { return rod_; }
  const StaticsOptions& options() const { return options_; }

 private:
  bool newton(const StaticsLoads& loads, const BasePose& base,
              Eigen::Matrix<double, 6, 1>& base_wrench, int& iterations, double& residual) const;
  /// Integrates from the base; returns the scaled tip residual and, when `jacobian` is given,
  /// its derivative with respect to the base wrench.
  Eigen::Matrix<double, 6, 1> shoot(const StaticsLoads& loads, const BasePose& base,
                                    const Eigen::Matrix<double, 6, 1>& base_wrench,
                                    Eigen::Matrix<double, 6, 6>* jacobian,
                                    StaticsSolution* solution) const;
  double load_scale(const StaticsLoads& loads) const;

  RodParams rod_;
  StaticsOptions options_;
  Eigen::Matrix3d Kse_inverse_;
  Eigen::Matrix3d Kbt_inverse_;
  Eigen::Matrix<double, 6, 1> warm_start_wrench_ = Eigen::Matrix<double, 6, 1>::Zero();
  bool has_warm_start_ = false;
};

}  // namespace phrod
