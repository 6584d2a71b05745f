#include "phrod/actuator/piezo.hpp"

#include <unsupported/Eigen/MatrixFunctions>

#include <stdexcept>
#include <string>

#include "phrod/core/validation.hpp"

namespace phrod {

PiezoTube::PiezoTube(const PiezoParams& params) : params_(params) { params_.validate(); }

double PiezoTube::energy(const Eigen::Vector2d& position, const Eigen::Vector2d& momentum) const {
  // Eq. (38), with its second term read as the kinetic energy m^2 / (2M) (MODEL_NOTES).
  return 0.5 * params_.stiffness * position.squaredNorm() +
         0.5 * momentum.squaredNorm() / params_.mass;
}

Eigen::Vector2d PiezoTube::velocity(const Eigen::Vector2d& momentum) const {
  return momentum / params_.mass;  // Eq. (40)
}

Eigen::Vector2d PiezoTube::force_from_voltage(const Eigen::Vector2d& voltage) const {
  return voltage / params_.force_factor;
}

Eigen::Vector2d PiezoTube::voltage_from_force(const Eigen::Vector2d& force) const {
  return params_.force_factor * force;
}

void PiezoTube::derivative(const Eigen::Vector2d& position, const Eigen::Vector2d& momentum,
                           const Eigen::Vector2d& actuator_force, const Eigen::Vector2d& rod_force,
                           Eigen::Vector2d& position_rate, Eigen::Vector2d& momentum_rate) const {
  const Eigen::Vector2d velocity = momentum / params_.mass;
  // Eq. (41): (J - R) e + g F(V) - g F_rod with J = [[0, 1], [-1, 0]], R = diag(0, b).
  position_rate = velocity;
  momentum_rate =
      -params_.stiffness * position - params_.damping * velocity + actuator_force - rod_force;
}

Eigen::Matrix2d PiezoTube::state_matrix() const {
  Eigen::Matrix2d A;
  A << 0.0, 1.0 / params_.mass, -params_.stiffness, -params_.damping / params_.mass;
  return A;
}

Eigen::VectorXd PiezoTube::voltage_response(const Eigen::VectorXd& times,
                                            const Eigen::VectorXd& voltage) const {
  if (times.size() != voltage.size()) {
    throw std::invalid_argument("voltage has " + std::to_string(voltage.size()) +
                                " samples but times has " + std::to_string(times.size()) +
                                ": they must match");
  }
  require_finite("times", times, "s");
  require_finite("voltage", voltage, "V");
  for (Eigen::Index k = 1; k < times.size(); ++k) {
    if (!(times[k] > times[k - 1])) {
      throw std::invalid_argument("times[" + std::to_string(k) + "] = " + format_value(times[k]) +
                                  " s is invalid: times must increase");
    }
  }
  // Augmented 3x3 system [x; F] with F' = 0: exp of it gives the exact zero-order-hold map.
  Eigen::Matrix3d augmented = Eigen::Matrix3d::Zero();
  augmented.topLeftCorner<2, 2>() = state_matrix();
  augmented(1, 2) = 1.0;
  Eigen::VectorXd position(times.size());
  Eigen::Vector3d state = Eigen::Vector3d::Zero();
  double last_step = -1.0;
  Eigen::Matrix3d transition = Eigen::Matrix3d::Identity();
  for (Eigen::Index k = 0; k < times.size(); ++k) {
    position[k] = state[0];
    if (k + 1 == times.size()) break;
    const double step = times[k + 1] - times[k];
    if (step != last_step) {  // uniform sampling reuses one exponential
      transition = (augmented * step).exp();
      last_step = step;
    }
    state[2] = voltage[k] / params_.force_factor;
    state = transition * state;
  }
  return position;
}

}  // namespace phrod
