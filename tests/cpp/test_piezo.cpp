// The piezo tube against closed forms: the underdamped step response of a mass-spring-damper,
// the static stroke, the port-Hamiltonian power balance of eq. (41); and the IDA-PBC law of
// eq. (61) and its matching property.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "phrod/actuator/piezo.hpp"
#include "phrod/control/ida_pbc.hpp"

namespace phrod {
namespace {

TEST(PiezoTube, StepResponseMatchesTheClosedForm) {
  const PiezoTube tube(PiezoParams::pt230_94());
  const PiezoParams& p = tube.params();
  const double voltage = 200.0;
  const double force = voltage / p.force_factor;
  const double natural = std::sqrt(p.stiffness / p.mass);
  const double zeta = p.damping / (2.0 * std::sqrt(p.stiffness * p.mass));
  ASSERT_LT(zeta, 1.0);  // Table 7 gives an underdamped tube (zeta = 0.85)
  const double damped = natural * std::sqrt(1.0 - zeta * zeta);
  const int samples = 2001;
  Eigen::VectorXd times = Eigen::VectorXd::LinSpaced(samples, 0.0, 0.2);
  const Eigen::VectorXd volts = Eigen::VectorXd::Constant(samples, voltage);
  const Eigen::VectorXd position = tube.voltage_response(times, volts);
  for (int k = 0; k < samples; k += 50) {
    const double t = times[k];
    const double expected = force / p.stiffness *
                            (1.0 - std::exp(-zeta * natural * t) *
                                       (std::cos(damped * t) + zeta / std::sqrt(1.0 - zeta * zeta) *
                                                                   std::sin(damped * t)));
    EXPECT_NEAR(position[k], expected, 1e-12 * force / p.stiffness) << "t = " << t;
  }
  // A plausible stroke for a PT230.94: 9.6 µm at 200 V (docs/model.md).
  EXPECT_NEAR(position[samples - 1], 200.0 / 0.7557 * 1e-6 / 27.5713, 1e-9);
  EXPECT_GT(position[samples - 1], 1e-6);
  EXPECT_LT(position[samples - 1], 50e-6);
}

TEST(PiezoTube, PowerBalanceOfEquation41) {
  const PiezoTube tube(PiezoParams::pt230_94());
  std::mt19937 generator(7);
  std::normal_distribution<double> normal;
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Vector2d position(1e-5 * normal(generator), 1e-5 * normal(generator));
    const Eigen::Vector2d momentum(1e-6 * normal(generator), 1e-6 * normal(generator));
    const Eigen::Vector2d actuator(1e-4 * normal(generator), 1e-4 * normal(generator));
    const Eigen::Vector2d rod(1e-5 * normal(generator), 1e-5 * normal(generator));
    Eigen::Vector2d position_rate, momentum_rate;
    tube.derivative(position, momentum, actuator, rod, position_rate, momentum_rate);
    // dH/dt = K p . p' + (m/M) . m'
    const double energy_rate = tube.params().stiffness * position.dot(position_rate) +
                               tube.velocity(momentum).dot(momentum_rate);
    const Eigen::Vector2d q = tube.velocity(momentum);
    const double expected = -tube.params().damping * q.squaredNorm() + actuator.dot(q) - rod.dot(q);
    EXPECT_NEAR(energy_rate, expected, 1e-12 * (std::abs(expected) + 1e-12));
  }
}

TEST(PiezoTube, InvalidInputRaises) {
  PiezoParams params;
  params.mass = -1.0;
  EXPECT_THROW(PiezoTube{params}, std::invalid_argument);
  const PiezoTube tube(PiezoParams::pt230_94());
  EXPECT_THROW(tube.voltage_response(Eigen::Vector3d(0.0, 0.0, 1.0), Eigen::Vector3d::Ones()),
               std::invalid_argument);
  EXPECT_THROW(tube.voltage_response(Eigen::Vector3d(0.0, 0.5, 1.0), Eigen::Vector2d::Ones()),
               std::invalid_argument);
}

TEST(IdaPbc, ForceIsEquation61) {
  ControllerParams gains;
  gains.Kt = Eigen::Vector2d(50.0, 70.0);
  gains.bt = Eigen::Vector2d(1.0, 0.5);
  const IdaPbcController controller(PiezoParams::pt230_94(), gains);
  const Eigen::Vector2d tip(3e-6, -1e-6), target(20e-6, -20e-6), p_pzt(2e-6, 4e-6),
      q_pzt(1e-4, -3e-4);
  const Eigen::Vector2d force = controller.force(tip, target, p_pzt, q_pzt);
  // By hand: Kt (p* - p) + K p_pzt + (b - bt) q_pzt, per axis.
  EXPECT_NEAR(force.x(), 50.0 * 17e-6 + 27.5713 * 2e-6 + (0.2821 - 1.0) * 1e-4, 1e-18);
  EXPECT_NEAR(force.y(), 70.0 * -19e-6 + 27.5713 * 4e-6 + (0.2821 - 0.5) * -3e-4, 1e-18);
  EXPECT_NEAR(controller.voltage(tip, target, p_pzt, q_pzt).x(), 0.7557e6 * force.x(), 1e-9);
}

TEST(IdaPbc, ClosedLoopMatchesTheDesiredActuatorDynamics) {
  // With beta of eq. (61), the tube's momentum balance becomes Kt (p* - p) - bt q - F_rod.
  const PiezoTube tube(PiezoParams::pt230_94());
  const IdaPbcController controller(PiezoParams::pt230_94(), ControllerParams::thesis_rig());
  const Eigen::Vector2d tip(1e-6, 2e-6), target(4e-6, 0.0), position(3e-6, -1e-6),
      momentum(2e-7, 5e-8), rod_force(1e-6, -2e-6);
  const Eigen::Vector2d q = tube.velocity(momentum);
  Eigen::Vector2d position_rate, momentum_rate;
  tube.derivative(position, momentum, controller.force(tip, target, position, q), rod_force,
                  position_rate, momentum_rate);
  const Eigen::Vector2d expected = 500.0 * (target - tip) - 1.0 * q - rod_force;
  EXPECT_LT((momentum_rate - expected).norm(), 1e-15);
  const double hd = controller.desired_hamiltonian(2.0e-9, momentum, tip, target);
  EXPECT_NEAR(hd, 2.0e-9 + 0.5 * momentum.squaredNorm() / 1e-3 + 0.5 * 500.0 * (9e-12 + 4e-12),
              1e-22);
}

}  // namespace
}  // namespace phrod
