// Tests of the classic Cosserat rod dynamics (thesis eq. 17, §2.5; ref. [8]): bending frequency
// against the beam formula, energy conservation and decay, rest equals statics, convergence
// orders in time and space, input validation.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "phrod/core/constants.hpp"
#include "phrod/rod/cosserat_dynamics.hpp"
#include "phrod/rod/statics.hpp"
#include "phrod/scenarios/cosserat_release.hpp"

namespace {

using phrod::CosseratDynamics;
using phrod::CosseratDynamicsOptions;
using phrod::kPi;
using phrod::RodParams;

/// Frequency of a signal from its mean-level crossings (linear interpolation between samples):
/// (crossings - 1) half periods between the first and the last crossing.
double crossing_frequency(const Eigen::VectorXd& time, const Eigen::VectorXd& signal) {
  const double mean = signal.mean();
  std::vector<double> crossings;
  for (Eigen::Index k = 1; k < signal.size(); ++k) {
    const double a = signal[k - 1] - mean;
    const double b = signal[k] - mean;
    if ((a < 0.0 && b >= 0.0) || (a > 0.0 && b <= 0.0)) {
      crossings.push_back(time[k - 1] + (time[k] - time[k - 1]) * a / (a - b));
    }
  }
  if (crossings.size() < 3) return 0.0;
  return 0.5 * (crossings.size() - 1) / (crossings.back() - crossings.front());
}

/// Clamped-free Euler-Bernoulli mode 1: W(x) = cosh - cos - sigma (sinh - sin) of beta x.
struct CantileverMode {
  double beta;   // 1/m
  double sigma;  // (cosh bL + cos bL) / (sinh bL + sin bL)
  explicit CantileverMode(double length) {
    // First root of 1 + cos(z) cosh(z) = 0 by bisection on [1.5, 2.5].
    double lo = 1.5, hi = 2.5;
    for (int i = 0; i < 200; ++i) {
      const double mid = 0.5 * (lo + hi);
      const double f_lo = 1.0 + std::cos(lo) * std::cosh(lo);
      const double f_mid = 1.0 + std::cos(mid) * std::cosh(mid);
      if ((f_lo < 0.0) == (f_mid < 0.0))
        lo = mid;
      else
        hi = mid;
    }
    const double z = 0.5 * (lo + hi);
    beta = z / length;
    sigma = (std::cosh(z) + std::cos(z)) / (std::sinh(z) + std::sin(z));
  }
  // Derivatives of order 0..3 of W at x.
  double derivative(int order, double x) const {
    const double b = beta * x;
    const double scale = std::pow(beta, order);
    switch (order) {
      case 0:
        return std::cosh(b) - std::cos(b) - sigma * (std::sinh(b) - std::sin(b));
      case 1:
        return scale * (std::sinh(b) + std::sin(b) - sigma * (std::cosh(b) - std::cos(b)));
      case 2:
        return scale * (std::cosh(b) + std::cos(b) - sigma * (std::sinh(b) + std::sin(b)));
      default:
        return scale * (std::sinh(b) - std::sin(b) - sigma * (std::cosh(b) + std::cos(b)));
    }
  }
  // int_0^L W^(order)^2 dx by the composite Simpson rule.
  double integral_squared(int order, double length) const {
    const int intervals = 2000;
    const double h = length / intervals;
    double sum = 0.0;
    for (int i = 0; i <= intervals; ++i) {
      const double value = derivative(order, i * h);
      const double weight = (i == 0 || i == intervals) ? 1.0 : (i % 2 ? 4.0 : 2.0);
      sum += weight * value * value;
    }
    return sum * h / 3.0;
  }
};

/// The reference first bending frequency, Hz: Euler-Bernoulli times the first-order
/// (Rayleigh) Timoshenko correction of the EB mode: rotary inertia (I/A) int W'^2 / int W^2 and
/// shear compliance (EI/(kappa G A)) int W'''^2 / int W''^2 lower omega^2 by their sum.
double reference_frequency(const RodParams& rod, double* euler_bernoulli = nullptr) {
  const double L = rod.length;
  const CantileverMode mode(L);
  const double EI = rod.youngs_modulus * rod.second_moment_of_area();
  const double omega_eb = mode.beta * mode.beta * std::sqrt(EI / rod.mass_per_length());
  const double rotary = rod.second_moment_of_area() / rod.area() * mode.integral_squared(1, L) /
                        mode.integral_squared(0, L);
  const double shear_stiffness = rod.Kse()(0, 0);
  const double shear =
      EI / shear_stiffness * mode.integral_squared(3, L) / mode.integral_squared(2, L);
  if (euler_bernoulli) *euler_bernoulli = omega_eb / (2.0 * kPi);
  return omega_eb * std::sqrt(1.0 - rotary - shear) / (2.0 * kPi);
}

CosseratDynamicsOptions steel_options(int points, double dt, double alpha) {
  CosseratDynamicsOptions options;
  options.points = points;
  options.time_step = dt;
  options.alpha = alpha;
  return options;
}

Eigen::VectorXd column(const Eigen::Matrix<double, Eigen::Dynamic, 3>& matrix, int index) {
  return matrix.col(index);
}

}  // namespace

TEST(CosseratDynamics, FirstBendingFrequencyMatchesBeamTheory) {
  const RodParams rod = RodParams::steel();
  double euler_bernoulli = 0.0;
  const double reference = reference_frequency(rod, &euler_bernoulli);
  EXPECT_NEAR(euler_bernoulli, 10.67, 0.005);  // the value quoted by MODEL_NOTES.md
  const auto result = phrod::simulate_cosserat_release(rod, steel_options(40, 2e-3, -0.48),
                                                       Eigen::Vector3d(0.5, 0.0, 0.0), 1.5);
  const double frequency = crossing_frequency(result.time, column(result.tip_position, 0));
  RecordProperty("frequency_hz", std::to_string(frequency));
  RecordProperty("reference_hz", std::to_string(reference));
  EXPECT_NEAR(frequency / reference, 1.0, 0.005)
      << "simulated " << frequency << " Hz, Euler-Bernoulli " << euler_bernoulli
      << " Hz, with Timoshenko correction " << reference << " Hz";
  // The released rod starts at the statics deflection: F L^3 / (3 EI) + F L / (kappa G A) to
  // within the geometric nonlinearity of an 8 % deflection.
  const double EI = rod.youngs_modulus * rod.second_moment_of_area();
  const double linear =
      0.5 * std::pow(rod.length, 3) / (3.0 * EI) + 0.5 * rod.length / rod.Kse()(0, 0);
  EXPECT_NEAR(result.tip_position(0, 0) / linear, 1.0, 0.03);
  EXPECT_EQ(result.steps, 750);
}

TEST(CosseratDynamics, UndampedTrapezoidalConservesEnergy) {
  const RodParams rod = RodParams::steel();
  const auto result = phrod::simulate_cosserat_release(rod, steel_options(40, 2e-3, -0.5),
                                                       Eigen::Vector3d(0.5, 0.0, 0.0), 1.5);
  const double initial = result.energy[0];
  ASSERT_GT(initial, 0.0);
  // Released from F: H(0) is the strain energy F delta / 2.
  EXPECT_NEAR(initial / (0.5 * 0.5 * result.tip_position(0, 0)), 1.0, 0.02);
  // The implicit scheme sees the release as the tip force ramped to zero over the first step;
  // that ramp does work on the moving tip (measured: 1.1 % of H(0) at dt = 2 ms, 0.4 % at 1 ms).
  const double released = result.energy[1];
  const double release_loss = (initial - released) / initial;
  RecordProperty("release_step_loss", std::to_string(release_loss));
  EXPECT_GT(release_loss, 0.0);
  EXPECT_LT(release_loss, 0.015);
  // After the release the trapezoidal rule conserves H (no damping, no input).
  const double drift =
      (result.energy.tail(result.energy.size() - 1).array() - released).abs().maxCoeff() / released;
  RecordProperty("energy_drift", std::to_string(drift));
  EXPECT_LT(drift, 0.01) << "max |H - H(dt)| / H(dt) = " << drift;
  // The amplitude holds: the last period's peak is close to the initial deflection.
  const Eigen::Index last = result.time.size();
  const double late_peak = result.tip_position.col(0).tail(last / 15).cwiseAbs().maxCoeff();
  EXPECT_GT(late_peak / result.tip_position(0, 0), 0.98);
}

TEST(CosseratDynamics, KelvinVoigtDampingDecaysEnergyMonotonically) {
  const RodParams rod = RodParams::steel();
  CosseratDynamicsOptions options = steel_options(20, 2e-3, -0.5);
  // Strain-rate damping with a retardation time of 1 ms: B = tau K.
  const double tau = 1e-3;
  options.kelvin_voigt_shear = tau * rod.Kse();
  options.kelvin_voigt_bending = tau * rod.Kbt();
  const auto result =
      phrod::simulate_cosserat_release(rod, options, Eigen::Vector3d(0.5, 0.0, 0.0), 0.5);
  const double initial = result.energy[0];
  double worst_increase = 0.0;
  for (Eigen::Index k = 1; k < result.energy.size(); ++k) {
    worst_increase = std::max(worst_increase, (result.energy[k] - result.energy[k - 1]) / initial);
  }
  EXPECT_LE(worst_increase, 1e-9) << "energy rose by " << worst_increase << " H0 in one step";
  // Modal damping of a Kelvin-Voigt beam: zeta = omega tau / 2, so H decays like
  // exp(-omega^2 tau t); after 0.5 s the energy is well below its start.
  const double omega = 2.0 * kPi * reference_frequency(rod);
  const double expected = std::exp(-omega * omega * tau * 0.5);
  const double final_ratio = result.energy[result.energy.size() - 1] / initial;
  EXPECT_LT(final_ratio, 1.0);
  EXPECT_NEAR(final_ratio, expected, 0.25 * expected)
      << "H(0.5 s)/H(0) = " << final_ratio << ", first-mode estimate " << expected;
  // The energy balance H - H0 + dissipated closes to the trapezoidal rule's accuracy.
  EXPECT_LT(result.energy_balance_residual, 0.02);
}

TEST(CosseratDynamics, SquareLawDragDissipates) {
  const RodParams rod = RodParams::steel();
  CosseratDynamicsOptions options = steel_options(20, 2e-3, -0.5);
  options.drag = Eigen::Vector3d(0.5, 0.5, 0.0).asDiagonal();  // kg/m^2, lateral only
  CosseratDynamics model(rod, options);
  model.initialize_static(Eigen::Vector3d(0.5, 0.0, 0.0));
  model.set_tip_wrench(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  model.step();
  const double released = model.energy();
  double previous = released;
  double dissipated = 0.0;
  double previous_rate = model.dissipation_rate();
  for (int k = 0; k < 150; ++k) {
    model.step();
    EXPECT_LE(model.energy(), previous * (1.0 + 1e-9)) << "step " << k;
    EXPECT_GE(model.dissipation_rate(), 0.0);
    dissipated += 1e-3 * (previous_rate + model.dissipation_rate());
    previous_rate = model.dissipation_rate();
    previous = model.energy();
  }
  EXPECT_LT(model.energy(), 0.9 * released);
  // The energy lost is the drag work (trapezoidal rule on the dissipation rate) to 2 %.
  EXPECT_NEAR((released - model.energy()) / dissipated, 1.0, 0.02);
}

TEST(CosseratDynamics, RodHeldStillEqualsStatics) {
  const RodParams rod = RodParams::steel();
  CosseratDynamicsOptions options = steel_options(25, 2e-3, -0.48);
  options.gravity = Eigen::Vector3d(-9.81, 0.0, 0.0);
  const Eigen::Vector3d force(0.3, -0.2, 0.1);
  CosseratDynamics model(rod, options);
  model.initialize_static(force);
  for (int k = 0; k < 10; ++k) model.step();

  phrod::StaticsOptions statics_options;
  statics_options.points = 25;
  phrod::StaticsSolver statics(rod, statics_options);
  phrod::StaticsLoads loads;
  loads.tip_force = force;
  loads.gravity = options.gravity;
  const phrod::StaticsSolution solution = statics.solve(loads);
  const double position_error = (model.centreline() - solution.position).cwiseAbs().maxCoeff();
  const double force_error =
      (model.internal_force() - solution.internal_force).cwiseAbs().maxCoeff();
  const double moment_error =
      (model.internal_moment() - solution.internal_moment).cwiseAbs().maxCoeff();
  EXPECT_LT(position_error, 1e-10) << "max |p - p_statics| = " << position_error << " m";
  EXPECT_LT(force_error, 1e-8) << "max |n - n_statics| = " << force_error << " N";
  EXPECT_LT(moment_error, 1e-8) << "max |m - m_statics| = " << moment_error << " N m";
  EXPECT_NEAR(model.time(), 10 * 2e-3, 1e-15);
  EXPECT_NEAR(model.dissipation_rate(), 0.0, 1e-12);
}

TEST(CosseratDynamics, TimeStepConvergesAtSecondOrder) {
  // A smooth tip-force pulse F(t) = F0 sin^2(pi t / T) on the straight rod at rest, so that the
  // solution is smooth in time (an abrupt release excites modes far beyond 1/dt, which keeps
  // the differences out of the asymptotic range at affordable dt).
  const RodParams rod = RodParams::steel();
  const double pulse = 0.1;
  std::vector<Eigen::Vector3d> tips;
  for (double dt : {4e-3, 2e-3, 1e-3}) {
    CosseratDynamicsOptions options = steel_options(16, dt, -0.48);
    CosseratDynamics model(rod, options);
    model.initialize_static(Eigen::Vector3d::Zero());
    const int steps = static_cast<int>(std::lround(pulse / dt));
    for (int k = 1; k <= steps; ++k) {
      const double s = std::sin(kPi * k * dt / pulse);
      model.set_tip_wrench(Eigen::Vector3d(0.5 * s * s, 0.0, 0.0), Eigen::Vector3d::Zero());
      model.step();
    }
    ASSERT_NEAR(model.time(), pulse, 1e-12);
    tips.push_back(model.tip_position());
  }
  const double coarse = (tips[0] - tips[1]).norm();
  const double fine = (tips[1] - tips[2]).norm();
  const double order = std::log2(coarse / fine);
  RecordProperty("time_order", std::to_string(order));
  EXPECT_NEAR(order, 2.0, 0.3) << "differences " << coarse << " m, " << fine << " m";
}

TEST(CosseratDynamics, GridConvergesAtFourthOrder) {
  const RodParams rod = RodParams::steel();
  std::vector<Eigen::Vector3d> tips;
  for (int points : {11, 21, 41}) {
    CosseratDynamicsOptions options = steel_options(points, 2e-3, -0.48);
    options.tolerance = 1e-11;
    options.time_error_fraction = 0.0;  // isolate the spatial error (see the test below)
    const auto result =
        phrod::simulate_cosserat_release(rod, options, Eigen::Vector3d(0.5, 0.0, 0.0), 0.05);
    tips.push_back(result.tip_position.row(result.tip_position.rows() - 1).transpose());
  }
  const double coarse = (tips[0] - tips[1]).norm();
  const double fine = (tips[1] - tips[2]).norm();
  const double order = std::log2(coarse / fine);
  RecordProperty("space_order", std::to_string(order));
  // RK4 in s: at least fourth order (measured about 5 in this pre-asymptotic range).
  EXPECT_GT(order, 3.5) << "differences " << coarse << " m, " << fine << " m";
  EXPECT_LT(fine, 1e-7);
}

TEST(CosseratDynamics, LowerOrderSchemesConvergeAtTheirOrder) {
  const RodParams rod = RodParams::steel();
  for (auto [scheme, expected] : {std::pair{phrod::SpatialScheme::kMidpoint, 2.0},
                                  std::pair{phrod::SpatialScheme::kEuler, 1.0}}) {
    std::vector<Eigen::Vector3d> tips;
    for (int points : {41, 81, 161}) {
      CosseratDynamicsOptions options = steel_options(points, 2e-3, -0.48);
      options.spatial_scheme = scheme;
      // The spatial differences at 81/161 points (~1e-7 m) are below the error that the
      // default time-error-tied Newton tolerance allows (1e-4 of the local time error): this
      // test isolates the spatial scheme, so Newton converges to `tolerance` alone.
      options.time_error_fraction = 0.0;
      const auto result =
          phrod::simulate_cosserat_release(rod, options, Eigen::Vector3d(0.5, 0.0, 0.0), 0.05);
      tips.push_back(result.tip_position.row(result.tip_position.rows() - 1).transpose());
    }
    const double order = std::log2((tips[0] - tips[1]).norm() / (tips[1] - tips[2]).norm());
    RecordProperty(expected == 2.0 ? "midpoint_order" : "euler_order", std::to_string(order));
    EXPECT_NEAR(order, expected, 0.3) << "scheme order " << expected;
  }
}

/// Euler-Bernoulli transmissibility of a cantilever under harmonic base translation: tip over
/// base amplitude, (cosh bL + cos bL) / (1 + cosh bL cos bL), b = (rho A omega^2 / EI)^(1/4).
double beam_transmissibility(const RodParams& rod, double omega) {
  const double EI = rod.youngs_modulus * rod.second_moment_of_area();
  const double z = std::pow(rod.mass_per_length() * omega * omega / EI, 0.25) * rod.length;
  return (std::cosh(z) + std::cos(z)) / (1.0 + std::cosh(z) * std::cos(z));
}

/// Tip amplitude at the drive frequency over base amplitude: least squares on
/// {sin, cos} at the drive and at the free frequency f1 (the start-up transient) and a constant.
double simulated_transmissibility(const RodParams& rod, double frequency, double free_frequency,
                                  double duration) {
  const double amplitude = 1e-3;
  const double omega = 2.0 * kPi * frequency;
  const double dt = 2e-3;
  CosseratDynamics model(rod, steel_options(20, dt, -0.48));
  model.initialize_static(Eigen::Vector3d::Zero());
  const int steps = static_cast<int>(std::lround(duration / dt));
  Eigen::MatrixXd basis(steps, 5);
  Eigen::VectorXd tip(steps);
  const double omega1 = 2.0 * kPi * free_frequency;
  for (int k = 1; k <= steps; ++k) {
    const double t = k * dt;
    model.set_base_state(Eigen::Vector3d(amplitude * std::sin(omega * t), 0.0, 0.0),
                         Eigen::Matrix3d::Identity(),
                         Eigen::Vector3d(amplitude * omega * std::cos(omega * t), 0.0, 0.0),
                         Eigen::Vector3d::Zero());
    model.step();
    basis.row(k - 1) << std::sin(omega * t), std::cos(omega * t), std::sin(omega1 * t),
        std::cos(omega1 * t), 1.0;
    tip[k - 1] = model.tip_position().x();
    EXPECT_NEAR(model.centreline()(0, 0), amplitude * std::sin(omega * t), 1e-15);
  }
  const Eigen::VectorXd c = basis.colPivHouseholderQr().solve(tip);
  return std::hypot(c[0], c[1]) / amplitude;
}

TEST(CosseratDynamics, BaseMotionTransmissibility) {
  const RodParams rod = RodParams::steel();
  const double f1 = reference_frequency(rod);
  // Well below the first mode the tip follows the base (T slightly above 1).
  const double low = simulated_transmissibility(rod, 1.0, f1, 2.0);
  const double low_reference = beam_transmissibility(rod, 2.0 * kPi * 1.0);
  RecordProperty("transmissibility_1hz", std::to_string(low));
  EXPECT_NEAR(low, low_reference, 2e-3 * low_reference)
      << "simulated " << low << ", Euler-Bernoulli " << low_reference;
  // At 0.8 f1 the resonance shows: T about 3.8.
  const double near = simulated_transmissibility(rod, 0.8 * f1, f1, 2.0);
  const double near_reference = beam_transmissibility(rod, 2.0 * kPi * 0.8 * f1);
  RecordProperty("transmissibility_0p8f1", std::to_string(near));
  EXPECT_GT(near_reference, 2.0);
  EXPECT_NEAR(near, near_reference, 0.05 * near_reference)
      << "simulated " << near << ", Euler-Bernoulli " << near_reference;
}

TEST(CosseratDynamics, RejectsInvalidInput) {
  const RodParams rod = RodParams::steel();
  CosseratDynamicsOptions options;
  options.alpha = 0.1;
  try {
    CosseratDynamics model(rod, options);
    FAIL() << "alpha = 0.1 was accepted";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("alpha"), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("[-0.5, 0]"), std::string::npos) << error.what();
  }
  options = CosseratDynamicsOptions{};
  options.time_step = -1.0;
  EXPECT_THROW(CosseratDynamics(rod, options), std::invalid_argument);
  options = CosseratDynamicsOptions{};
  options.points = 1;
  EXPECT_THROW(CosseratDynamics(rod, options), std::invalid_argument);
  options = CosseratDynamicsOptions{};
  options.kelvin_voigt_bending(0, 0) = -1.0;
  EXPECT_THROW(CosseratDynamics(rod, options), std::invalid_argument);
  options = CosseratDynamicsOptions{};
  options.time_error_fraction = 0.5;
  try {
    CosseratDynamics model(rod, options);
    FAIL() << "time_error_fraction = 0.5 was accepted";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("time_error_fraction"), std::string::npos)
        << error.what();
  }

  CosseratDynamics model(rod, CosseratDynamicsOptions{});
  EXPECT_THROW(model.step(), std::logic_error);
  model.initialize_static(Eigen::Vector3d(0.1, 0.0, 0.0));
  EXPECT_THROW(model.set_tip_wrench(Eigen::Vector3d(NAN, 0.0, 0.0), Eigen::Vector3d::Zero()),
               std::invalid_argument);
  EXPECT_THROW(model.set_base_state(Eigen::Vector3d::Zero(), 2.0 * Eigen::Matrix3d::Identity(),
                                    Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()),
               std::invalid_argument);
  EXPECT_THROW(phrod::simulate_cosserat_release(rod, CosseratDynamicsOptions{},
                                                Eigen::Vector3d(0.5, 0.0, 0.0), 0.0),
               std::invalid_argument);
}

TEST(CosseratDynamics, NonConvergenceReportsTimeResidualAndIterations) {
  // Single shooting and multiple shooting (which also names its segment count).
  for (const int segments : {1, 4}) {
    CosseratDynamicsOptions options = steel_options(20, 2e-3, -0.48);
    options.shooting_segments = segments;
    options.max_iterations = 1;
    options.tolerance = 1e-15;
    CosseratDynamics model(RodParams::steel(), options);
    model.initialize_static(Eigen::Vector3d::Zero());
    model.set_tip_wrench(Eigen::Vector3d(2.0, 0.0, 0.0), Eigen::Vector3d::Zero());
    try {
      model.step();
      FAIL() << "a single Newton iteration at tolerance 1e-15 converged";
    } catch (const std::runtime_error& error) {
      const std::string message = error.what();
      EXPECT_NE(message.find("t = 0.002"), std::string::npos) << message;
      EXPECT_NE(message.find("residual"), std::string::npos) << message;
      EXPECT_NE(message.find("iterations"), std::string::npos) << message;
      if (segments > 1) {
        EXPECT_NE(message.find("4 segments"), std::string::npos) << message;
      }
    }
  }
}

/// Largest H(t_k) / H(t_1) over a release of `duration` s (H(t_1): just after the release step)
/// and whether a step failed (runtime_error) before the end.
std::pair<double, bool> release_energy_growth(int points, double alpha, double duration,
                                              phrod::SpatialScheme scheme) {
  CosseratDynamicsOptions options = steel_options(points, 2e-3, -0.48);
  options.alpha = alpha;
  options.spatial_scheme = scheme;
  CosseratDynamics model(RodParams::steel(), options);
  model.initialize_static(Eigen::Vector3d(0.5, 0.0, 0.0));
  model.set_tip_wrench(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  model.step();
  const double released = model.energy();
  double largest = 1.0;
  const int steps = static_cast<int>(std::lround(duration / 2e-3));
  try {
    for (int k = 1; k < steps; ++k) {
      model.step();
      largest = std::max(largest, model.energy() / released);
    }
  } catch (const std::runtime_error&) {
    return {largest, true};
  }
  return {largest, false};
}

TEST(CosseratDynamics, TrapezoidalLimitIsOnlyMarginallyStableOnCoarseGrids) {
  // Pins a measured limitation (docs: "alpha = -0.5"). The shooting discretisation in s is not
  // energy-conserving: on coarse grids some modes are slightly anti-damped. alpha = -0.5 (the
  // trapezoidal rule, d1 = -1) adds no numerical damping, so they grow: on the steel release
  // with 20 points H rises from ~0.5 s and Newton fails at 0.91 s (RK4); explicit Euler and
  // midpoint in s, which have no repeated stage abscissae, blow up too (0.34 s, 0.61 s), so it
  // is not a mode of RK4's repeated stages. alpha = -0.49 damps it.
  const auto [rk4_growth, rk4_failed] =
      release_energy_growth(20, -0.5, 1.0, phrod::SpatialScheme::kRk4);
  RecordProperty("rk4_20_alpha_m0p5_growth", std::to_string(rk4_growth));
  EXPECT_TRUE(rk4_failed || rk4_growth > 1.05)
      << "alpha -0.5, 20 points: the known growth did not appear (H/H1 <= " << rk4_growth
      << "); update docs and this test";
  const auto [damped_growth, damped_failed] =
      release_energy_growth(20, -0.49, 1.5, phrod::SpatialScheme::kRk4);
  RecordProperty("rk4_20_alpha_m0p49_growth", std::to_string(damped_growth));
  EXPECT_FALSE(damped_failed);
  EXPECT_LT(damped_growth, 1.0 + 1e-3)
      << "alpha -0.49, 20 points: H rose to " << damped_growth << " H1";
}

/// Steel release (0.5 N, 40 points) with `segments` shooting segments; the tip trajectory.
phrod::CosseratReleaseResult segmented_release(double dt, double alpha, int segments,
                                               double duration, double tolerance = 1e-9,
                                               double time_error_fraction = 1e-4) {
  CosseratDynamicsOptions options = steel_options(40, dt, alpha);
  options.shooting_segments = segments;
  options.tolerance = tolerance;
  options.time_error_fraction = time_error_fraction;
  return phrod::simulate_cosserat_release(RodParams::steel(), options,
                                          Eigen::Vector3d(0.5, 0.0, 0.0), duration);
}

/// Bending boundary-layer length of the BDF-alpha BVP, (EI / (rho A c0^2))^(1/4), m, from the
/// rod data (written out here, independently of the solver's).
double boundary_layer(const RodParams& rod, double dt, double alpha) {
  const double c0 = (1.5 + alpha) / (dt * (1.0 + alpha));
  const double EI = rod.youngs_modulus * rod.second_moment_of_area();
  return std::pow(EI / (rod.mass_per_length() * c0 * c0), 0.25);
}

TEST(CosseratDynamics, MultipleShootingMatchesSingleShooting) {
  // Multiple shooting solves the same discrete BVP as single shooting, so at the Newton
  // tolerance the trajectories agree. Newton at tolerance 1e-12 (pure tolerance test);
  // measured max |tip(M) - tip(1)| over 1.5 s: dt 2 ms 2.8e-13 m (M = 4), 2.9e-13 m (M = 8);
  // dt 1 ms 9.0e-12 m (both), against a tip amplitude of 0.031 m. At the default tolerance
  // 1e-9 they differ by 6.3e-10 m (2 ms) and 2.8e-9 m (1 ms), the Newton error of either.
  for (const double dt : {2e-3, 1e-3}) {
    const auto single = segmented_release(dt, -0.48, 1, 1.5, 1e-12, 0.0);
    EXPECT_EQ(single.shooting_segments, 1);
    for (const int segments : {4, 8}) {
      const auto multiple = segmented_release(dt, -0.48, segments, 1.5, 1e-12, 0.0);
      EXPECT_EQ(multiple.shooting_segments, segments);
      ASSERT_EQ(multiple.tip_position.rows(), single.tip_position.rows());
      const double difference =
          (multiple.tip_position - single.tip_position).rowwise().norm().maxCoeff();
      RecordProperty("difference_dt" + std::to_string(static_cast<int>(dt * 1e6)) + "us_m" +
                         std::to_string(segments),
                     std::to_string(difference));
      EXPECT_LT(difference, 1e-10) << "dt " << dt << " s, M = " << segments;
      EXPECT_GT(multiple.stats.jacobian_evaluations, 0);
      EXPECT_GE(multiple.stats.shots, multiple.stats.newton_iterations);
    }
  }
}

TEST(CosseratDynamics, MultipleShootingRunsBelowTheSingleShootingTimeStepLimit) {
  // At dt 0.25 ms the spatial BVP has boundary layers of l = 0.020 m (L / l = 20): single
  // shooting's Newton diverges within a few steps (measured: at t = 1.75 ms), multiple shooting
  // runs the whole release and keeps the first frequency of the beam reference.
  const RodParams rod = RodParams::steel();
  const double reference = reference_frequency(rod);
  EXPECT_THROW(segmented_release(2.5e-4, -0.45, 1, 0.01), std::runtime_error);
  struct Case {
    double dt, alpha;
    int segments;
  };
  for (const Case& c : {Case{2.5e-4, -0.45, 4}, Case{2.5e-4, -0.48, 4}, Case{1.25e-4, -0.45, 0}}) {
    const auto result = segmented_release(c.dt, c.alpha, c.segments, 1.5);
    if (c.segments == 0) {
      // The automatic choice: segments of at most kAutomaticSegmentLayers layers.
      const double layers = rod.length / boundary_layer(rod, c.dt, c.alpha);
      EXPECT_NEAR(layers, 28.3, 0.05);
      EXPECT_EQ(result.shooting_segments,
                static_cast<int>(std::ceil(layers / phrod::kAutomaticSegmentLayers)));
    }
    EXPECT_EQ(result.steps, std::lround(1.5 / c.dt));
    const double frequency = crossing_frequency(result.time, column(result.tip_position, 0));
    EXPECT_NEAR(frequency / reference, 1.0, 0.005)
        << "dt " << c.dt << " s, alpha " << c.alpha << ": " << frequency << " Hz against "
        << reference << " Hz";
  }
}

TEST(CosseratDynamics, AutomaticShootingSegmentsKeepSingleShootingAtLargeSteps) {
  // L / l = 7.2 at dt 2 ms (alpha -0.48): one segment; 10.1 at 1 ms: two.
  const RodParams rod = RodParams::steel();
  CosseratDynamicsOptions options = steel_options(40, 2e-3, -0.48);
  options.shooting_segments = 0;
  const CosseratDynamics coarse(rod, options);
  EXPECT_EQ(coarse.shooting_segments(), 1);
  EXPECT_NEAR(coarse.boundary_layer_length(), boundary_layer(rod, 2e-3, -0.48), 1e-12);
  options.time_step = 1e-3;
  const CosseratDynamics fine(rod, options);
  EXPECT_EQ(fine.shooting_segments(), 2);
}

TEST(CosseratDynamics, RejectsInvalidShootingSegments) {
  const RodParams rod = RodParams::steel();
  for (const int segments : {-1, 40, 1000}) {
    CosseratDynamicsOptions options = steel_options(40, 2e-3, -0.48);
    options.shooting_segments = segments;
    try {
      CosseratDynamics model(rod, options);
      FAIL() << "shooting_segments = " << segments << " was accepted with 40 points";
    } catch (const std::invalid_argument& error) {
      const std::string message = error.what();
      EXPECT_NE(message.find("shooting_segments"), std::string::npos) << message;
      EXPECT_NE(message.find(std::to_string(segments)), std::string::npos) << message;
      EXPECT_NE(message.find("[0, 39]"), std::string::npos) << message;
    }
  }
  CosseratDynamicsOptions options = steel_options(40, 2e-3, -0.48);
  options.shooting_segments = 39;  // one segment per interval is the upper limit
  EXPECT_NO_THROW(CosseratDynamics(rod, options));
}
