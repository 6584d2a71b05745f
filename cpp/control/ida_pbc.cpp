#include "phrod/control/ida_pbc.hpp"

#include "phrod/control/control_law.hpp"

namespace phrod {

IdaPbcController::IdaPbcController(const PiezoParams& piezo, const ControllerParams& gains)
    : piezo_(piezo), gains_(gains) {
  piezo_.validate();
  gains_.validate();
}

void IdaPbcController::set_gains(const ControllerParams& gains) {
  gains.validate();
  gains_ = gains;
}

Eigen::Vector2d IdaPbcController::force(const Eigen::Vector2d& tip_position,
                                        const Eigen::Vector2d& target,
                                        const Eigen::Vector2d& actuator_position,
                                        const Eigen::Vector2d& actuator_velocity) const {
  Eigen::Vector2d force;
  for (int axis = 0; axis < 2; ++axis) {
    force[axis] =
        ida_pbc_force(axis_gains(axis), target[axis], tip_position[axis], actuator_position[axis],
                      actuator_velocity[axis]);  // Eq. (61)
  }
  return force;
}

Eigen::Vector2d IdaPbcController::voltage(const Eigen::Vector2d& tip_position,
                                          const Eigen::Vector2d& target,
                                          const Eigen::Vector2d& actuator_position,
                                          const Eigen::Vector2d& actuator_velocity) const {
  return piezo_.force_factor * force(tip_position, target, actuator_position, actuator_velocity);
}

double IdaPbcController::desired_hamiltonian(double rod_energy,
                                             const Eigen::Vector2d& actuator_momentum,
                                             const Eigen::Vector2d& tip_position,
                                             const Eigen::Vector2d& target) const {
  // Eq. (58): the rod's energy, the tube's kinetic energy, and the shaped spring Kt.
  const Eigen::Vector2d error = tip_position - target;
  return rod_energy + 0.5 * actuator_momentum.squaredNorm() / piezo_.mass +
         0.5 * gains_.Kt.dot(error.cwiseProduct(error));
}

}  // namespace phrod
