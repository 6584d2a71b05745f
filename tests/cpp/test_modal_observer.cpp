// The reduced model and the observer: the reduced model's first frequency and static gains
// against the full linearised plant (independent eigen-decomposition and solve here) and the
// Euler-Bernoulli beam; the ZOH discretisation against a fine Euler product; the Riccati
// residuals; the discrete gain tends to the continuous one as T -> 0; and the discrete observer
// converges on the full port-Hamiltonian plant (FiberRigPlant), not on the reduced model.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>

#include "phrod/control/modal_observer.hpp"
#include "phrod/core/constants.hpp"
#include "phrod/loop/reduced_model.hpp"
#include "phrod/rig/fiber_plant.hpp"

namespace phrod {
namespace {

ClosedLoop plant_loop(int elements) {
  ClosedLoopOptions options;
  options.elements = elements;
  options.feedback = Feedback::kActuator;
  return ClosedLoop(RodParams::fiber(), options);
}

TEST(ReducedModel, FirstFrequencyAndStaticGainMatchTheFullLinearisation) {
  const ClosedLoop loop = plant_loop(20);
  const ReducedModelReport report = reduce_plant(loop, 0);
  const ReducedModel& model = report.model;
  // Independent reference 1: the full plant's eigenvalues; the lightly damped pair nearest
  // the Euler-Bernoulli first frequency.
  const Eigen::VectorXd s = loop.energy_scaling().head(loop.plant_state_size());
  const Eigen::MatrixXd A =
      s.asDiagonal() * loop.plant_linearization() * s.cwiseInverse().asDiagonal();
  const Eigen::VectorXcd values = Eigen::EigenSolver<Eigen::MatrixXd>(A, false).eigenvalues();
  double full = 0.0;
  for (Eigen::Index k = 0; k < values.size(); ++k) {
    const double f = std::abs(values[k]) / (2 * kPi);
    if (std::abs(values[k].imag()) > 10.0 * std::abs(values[k].real()) &&
        std::abs(f - 30.45) < std::abs(full - 30.45)) {
      full = f;
    }
  }
  EXPECT_NEAR(model.first_mode_frequency_hz(), full, 1e-3 * full);
  // Independent reference 2: Euler-Bernoulli, 1.8751^2 sqrt(EI / (rho A)) / (2 pi L^2).
  EXPECT_NEAR(model.first_mode_frequency_hz(), 30.45, 0.01 * 30.45);
  EXPECT_GT(model.first_mode_damping_ratio(), 0.0);
  EXPECT_LT(model.first_mode_damping_ratio(), 0.05);
  // Static gains F -> [p_pzt, p_tip]: the full plant's -C A^-1 b (C by central differences).
  const int n = loop.plant_state_size();
  Eigen::VectorXd b = Eigen::VectorXd::Zero(n);
  b[loop.rod_state_size() + 2] = 1.0;
  // Solved in energy coordinates (A = S^-1 A~ S): the raw matrix spans 1e-16..1e16.
  const Eigen::VectorXd rest =
      -(s.cwiseInverse().asDiagonal() * A.partialPivLu().solve(s.cwiseProduct(b))).eval();
  Eigen::VectorXd state = Eigen::VectorXd::Zero(loop.state_size());
  state.head(n) = 1e-6 * rest;  // 1 µN held
  const double tip = loop.tip_position(state).x() / 1e-6;
  const double tube = rest[loop.rod_state_size()];
  const Eigen::Vector2d gain = model.dc_gain();
  EXPECT_NEAR(gain[0], tube, 1e-6 * tube);
  EXPECT_NEAR(gain[1], tip, 1e-6 * tip);
  EXPECT_NEAR(gain[0], 1.0 / 27.5713, 1e-6 / 27.5713);  // the tube's compliance
  EXPECT_LT(report.static_correction, 0.05);
  EXPECT_LT(report.imaginary_residue, 1e-8);
  // Base excitation: delta'' = -Gamma p'' with Gamma near the cantilever's 1.566 (tip-normed).
  EXPECT_NEAR(-model.B[3] / model.B[1], 1.566, 0.03);
  // The y axis is the same by symmetry (to the discretisation's x/y asymmetry, 2.5e-5).
  const ReducedModel y = reduce_plant(loop, 1).model;
  EXPECT_NEAR(y.first_mode_frequency_hz(), model.first_mode_frequency_hz(), 1e-4 * full);
}

TEST(ReducedModel, ZeroOrderHoldMatchesAFineProduct) {
  const ReducedModel model = reduce_plant(plant_loop(6), 0).model;
  DiscreteReducedModel discrete;
  ASSERT_TRUE(discretize(model, 1e-4, discrete));
  // Reference: 2^14 steps of the exact-in-the-limit midpoint (Crank-Nicolson) map.
  const int steps = 1 << 14;
  const double h = 1e-4 / steps;
  const Eigen::Matrix4d I = Eigen::Matrix4d::Identity();
  const Eigen::Matrix4d step = (I - 0.5 * h * model.A).inverse() * (I + 0.5 * h * model.A);
  const Eigen::Vector4d input = (I - 0.5 * h * model.A).inverse() * model.B * h;
  Eigen::Matrix4d Ad = I;
  Eigen::Vector4d Bd = Eigen::Vector4d::Zero();
  for (int k = 0; k < steps; ++k) {
    Ad = step * Ad;
    Bd = step * Bd + input;
  }
  EXPECT_LT((discrete.Ad - Ad).norm(), 1e-9 * Ad.norm());
  EXPECT_LT((discrete.Bd - Bd).norm(), 1e-9 * Bd.norm());
}

TEST(ModalObserver, RiccatiSolutionsAndTheContinuousLimit) {
  const ReducedModel model = reduce_plant(plant_loop(6), 0).model;
  const ObserverNoise noise;
  ObserverGain continuous;
  ASSERT_TRUE(continuous_observer_gain(model, noise, continuous));
  EXPECT_LT(last_riccati_residual(), 1e-10);
  const Eigen::Matrix4d closed = model.A - continuous * ReducedModel::C();
  EXPECT_LT(Eigen::EigenSolver<Eigen::Matrix4d>(closed).eigenvalues().real().maxCoeff(), 0.0);
  double previous = 1e300;
  for (double T : {1e-4, 1e-5, 1e-6}) {
    DiscreteReducedModel discrete;
    ObserverGain gain;
    ASSERT_TRUE(discretize(model, T, discrete));
    ASSERT_TRUE(discrete_observer_gain(discrete, model, noise, T, gain));
    EXPECT_LT(last_riccati_residual(), 1e-10);
    const double error = (gain / T - continuous).norm() / continuous.norm();
    EXPECT_LT(error, 0.6 * previous) << "T = " << T;  // first order in T
    previous = error;
  }
  EXPECT_LT(previous, 5e-3);
  ObserverNoise bad;
  bad.sensor_noise = 0.0;
  EXPECT_FALSE(continuous_observer_gain(model, bad, continuous));
}

TEST(ModalObserver, EstimationErrorConvergesOnTheFullPortHamiltonianPlant) {
  // The plant: the 20-element PH fibre on the tube (FiberRigPlant, x axis), not the reduced
  // model. The observer: reduced model of a 20-element plant, started with a wrong state.
  const double T = 1e-4;
  const ReducedModel model = reduce_plant(plant_loop(20), 0).model;
  const ObserverNoise noise;
  DiscreteReducedModel discrete;
  ObserverGain gain;
  ASSERT_TRUE(discretize(model, T, discrete));
  ASSERT_TRUE(discrete_observer_gain(discrete, model, noise, T, gain));
  FiberRigPlant plant(RodParams::fiber(), PiezoParams{}, 20, T);
  const double force_factor = PiezoParams{}.force_factor;
  Eigen::Vector4d estimate(2e-6, 0.0, -1e-6, 0.0);  // wrong by 2 µm and 1 µm
  double early = 0.0, late = 0.0, scale = 0.0;
  double previous_force = 0.0;
  const int steps = 3000;  // 0.3 s
  for (int k = 0; k < steps; ++k) {
    const double t = k * T;
    // Truth at t: tube and relative tip deflection (the velocities by the reduced rows).
    const double tube = plant.actuator_position();
    const double deflection = plant.tip_position() - tube;
    if (k > 0) {
      const Eigen::Vector4d predicted = discrete.Ad * estimate + discrete.Bd * previous_force;
      const Eigen::Vector2d y(tube, plant.tip_position());
      estimate = predicted + gain * (y - ReducedModel::C() * predicted);
    }
    const double error = std::hypot(estimate[0] - tube, estimate[2] - deflection);
    if (k == 1) early = error;
    if (t > 0.2) late = std::max(late, error);
    scale = std::max(scale, std::abs(deflection));
    // A chirp-like force that excites the tube and the first mode: 2 µN at 10-40 Hz.
    const double force = 2e-6 * std::sin(2 * kPi * (10.0 + 50.0 * t) * t);
    plant.advance(T, force * force_factor, 0.0);
    previous_force = force;
  }
  EXPECT_GT(scale, 2e-8);  // the mode was excited
  EXPECT_GT(early, 1e-6);  // started wrong
  EXPECT_LT(late, 0.02 * early);
  EXPECT_LT(late, 0.1 * scale + 5e-9);
}

}  // namespace
}  // namespace phrod
