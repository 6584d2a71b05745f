#pragma once
/// @file ida_pbc.hpp
/// The thesis's IDA-PBC boundary controller (§3.3, eq. 58 and 61), per lateral axis.
///
/// @f[ \beta = K_t (p^* - p) + K p_{pzt} + (b - b_t) q_{pzt},\qquad V = \text{force
/// factor}\cdot\beta @f] (eq. 61) with p the measured tip position, p_pzt and q_pzt the tube's
/// position and velocity. In closed loop the tube's momentum balance becomes dm/dt = K_t (p* - p) -
/// b_t q_pzt - F_rod: the tube's spring is cancelled and replaced by a spring of stiffness Kt
/// between the tip and the target, and bt is the injected damping. The desired Hamiltonian (eq. 58,
/// corrected as in MODEL_NOTES) is
/// @f[ H_d = H_{rod} + \frac{m_{pzt}^2}{2M} + \frac{K_t}{2} (p - p^*)^2 @f]
/// The force acts at the base while p is measured at the tip: the feedback is non-collocated,
/// so H_d is not a Lyapunov function of the discretised closed loop by construction; stability
/// must be checked on the linearised closed loop (docs/validation.md).

#include <Eigen/Dense>

#include "phrod/control/control_law.hpp"
#include "phrod/core/params.hpp"

namespace phrod {

class IdaPbcController {
 public:
  /// Throws std::invalid_argument for invalid parameters.
  IdaPbcController(const PiezoParams& piezo, const ControllerParams& gains);

  const PiezoParams& piezo() const { return piezo_; }
  const ControllerParams& gains() const { return gains_; }
  /// Gains may change between calls (validated; unchanged on error).
  void set_gains(const ControllerParams& gains);

  /// Eq. (61): the actuation force beta, N, per axis.
  Eigen::Vector2d force(const Eigen::Vector2d& tip_position, const Eigen::Vector2d& target,
                        const Eigen::Vector2d& actuator_position,
                        const Eigen::Vector2d& actuator_velocity) const;
  /// V = force_factor * beta, V.
  Eigen::Vector2d voltage(const Eigen::Vector2d& tip_position, const Eigen::Vector2d& target,
                          const Eigen::Vector2d& actuator_position,
                          const Eigen::Vector2d& actuator_velocity) const;
  /// The partial derivatives of beta per axis (diagonal): d beta / d p = -Kt,
  /// d beta / d p_pzt = K, d beta / d q_pzt = b - bt. For analytic closed-loop Jacobians.
  Eigen::Vector2d d_force_d_tip() const {
    return {ida_pbc_partials(axis_gains(0)).d_fed_back_position,
            ida_pbc_partials(axis_gains(1)).d_fed_back_position};
  }
  Eigen::Vector2d d_force_d_actuator_position() const {
    return {ida_pbc_partials(axis_gains(0)).d_actuator_position,
            ida_pbc_partials(axis_gains(1)).d_actuator_position};
  }
  Eigen::Vector2d d_force_d_actuator_velocity() const {
    return {ida_pbc_partials(axis_gains(0)).d_actuator_velocity,
            ida_pbc_partials(axis_gains(1)).d_actuator_velocity};
  }
  /// The law's gains of one axis (0 = x, 1 = y) in control_law.hpp's form.
  LawGains axis_gains(int axis) const {
    return LawGains{gains_.Kt[axis], gains_.bt[axis], piezo_.stiffness, piezo_.damping};
  }

  /// Eq. (58): H_d, J, given the rod's energy (J), the tube's momentum and the tip position.
  double desired_hamiltonian(double rod_energy, const Eigen::Vector2d& actuator_momentum,
                             const Eigen::Vector2d& tip_position,
                             const Eigen::Vector2d& target) const;

 private:
  PiezoParams piezo_;
  ControllerParams gains_;
};

}  // namespace phrod
