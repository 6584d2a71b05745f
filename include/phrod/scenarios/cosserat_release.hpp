#pragma once
/// @file cosserat_release.hpp
/// The release scenario of thesis §2.5 on the classic Cosserat dynamics (cosserat_dynamics.hpp):
/// the rod held at rest by a tip force, the force removed at t = 0, the tip, the energy and its
/// balance against the dissipated energy recorded at every step.

#include <vector>

#include <Eigen/Dense>

#include "phrod/core/params.hpp"
#include "phrod/rod/cosserat_dynamics.hpp"

namespace phrod {

/// Result of simulate_cosserat_release. Row k of the time series is t_k = k dt, k = 0..steps.
struct CosseratReleaseResult {
  Eigen::VectorXd time;                                   ///< s, shape (T).
  Eigen::Matrix<double, Eigen::Dynamic, 3> tip_position;  ///< m, shape (T, 3).
  std::vector<Eigen::Matrix3d> tip_rotation;              ///< T rotations.
  Eigen::VectorXd energy;                                 ///< J, shape (T).
  /// max_k |H_k - H_0 + D_k| / H_0, D_k the dissipated energy (trapezoidal rule on the
  /// dissipation rate). Not a solver-tolerance quantity: it contains the BDF-alpha numerical
  /// dissipation (zero only for alpha = -0.5 on a linear rod).
  double energy_balance_residual = 0.0;
  Eigen::VectorXd frame_times;                                   ///< s, shape (F).
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, 3>> frames;  ///< F centrelines (N, 3), m.
  long steps = 0;
  double wall_time_s = 0.0;  ///< Wall time of the stepping loop, s.
  CosseratDynamicsStats stats;
  int shooting_segments = 0;  ///< Shooting segments used (the automatic choice resolved).
};

/// The release test of thesis §2.5: the rod at rest under `hold_force` (N, global) with the
/// options' gravity, the force removed at t = 0, simulated for `duration` s
/// (ceil(duration/dt) steps). `frame_count` centreline frames are stored at evenly spaced steps
/// (0 for none). Throws std::invalid_argument for bad input, std::runtime_error when a step
/// fails.
CosseratReleaseResult simulate_cosserat_release(const RodParams& rod,
                                                const CosseratDynamicsOptions& options,
                                                const Eigen::Vector3d& hold_force, double duration,
                                                int frame_count = 0);

}  // namespace phrod
