#pragma once
/// @file embedded_linearization.hpp
/// The embedded step (embedded_controller.hpp) of one axis as a discrete linear system, for the
/// sampled-data stability analysis:
///   c[k+1] = A c[k] + B m[k],   u[k] = C c[k] + D m[k],
/// with m = (p_pzt, p_tip) as sampled, u = beta (N, before the clamp) and the setpoint at 0.
/// It holds away from the clamp, the fault logic and the bumpless offset, where the step is
/// linear. The matrices are read off the step itself (EmbeddedController::step, probed column
/// by column from chosen internal states), so the law is written once: in the controller.
///
/// Internal state c: for eq. (61) and the collocated law (q_pzt estimate [k-1], p_pzt[k-1]);
/// for the observer law (z^[k-1-s] (4), F[k-1], ..., F[k-1-s]) with s = latency_periods.
/// Host side (allocates): not for the control loop.

#include <Eigen/Dense>

#include "phrod/control/embedded_controller.hpp"

namespace phrod {

struct EmbeddedStepMatrices {
  Eigen::MatrixXd A;  ///< (S, S)
  Eigen::MatrixXd B;  ///< (S, 2), per m of (p_pzt, p_tip)
  Eigen::MatrixXd C;  ///< (1, S), N per state unit
  Eigen::MatrixXd D;  ///< (1, 2), N/m
};

/// The internal state's size S of a configuration's step (2, or 5 + latency_periods).
int embedded_step_state_size(const EmbeddedControllerConfig& config);

/// The step's matrices; throws std::invalid_argument when EmbeddedController::check rejects
/// `config`.
EmbeddedStepMatrices linearize_embedded_step(const EmbeddedControllerConfig& config);

}  // namespace phrod
