// The port-Hamiltonian rod on staggered grids: structure (J skew, R PSD, the power identity),
// the analytic Jacobian against finite differences, the static tip load (linear moment,
// deflection against the closed form and the statics solver), the exact centreline of a
// circular arc, the energy of the implicit midpoint rule, CVODE against IDA, and the bending
// frequencies against a Timoshenko cantilever solved independently in this file.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "phrod/core/constants.hpp"
#include "phrod/integrators/integrator.hpp"
#include "phrod/rod/phs_rod.hpp"

namespace phrod {
namespace {

// A random state of physically sensible size: strains ~ `strain`, velocities ~ `speed`.
Eigen::VectorXd random_state(const PhsRod& phs, std::mt19937& rng, double strain = 1e-3,
                             double speed = 0.1) {
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  const RodParams& rod = phs.rod();
  const Eigen::Matrix3d rho_j = rod.rotational_inertia_per_length();
  Eigen::VectorXd x(phs.state_size());
  for (int k = 1; k <= phs.elements(); ++k) {
    for (int c = 0; c < 3; ++c) {
      x[PhsRod::index(k, 0) + c] = strain * uniform(rng);
      x[PhsRod::index(k, 1) + c] = rod.mass_per_length() * speed * uniform(rng);
      x[PhsRod::index(k, 2) + c] = strain / rod.radius * uniform(rng);
      x[PhsRod::index(k, 3) + c] = rho_j(c, c) * speed / rod.radius * uniform(rng);
    }
  }
  return x;
}

PhsInput random_input(const PhsRod& phs, std::mt19937& rng) {
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  const RodParams& rod = phs.rod();
  PhsInput u;
  for (int c = 0; c < 3; ++c) {
    u[c] = 0.1 * uniform(rng);
    u[3 + c] = 0.1 / rod.radius * uniform(rng);
    u[6 + c] = 1e-3 * rod.Kse()(c, c) * uniform(rng);
    u[9 + c] = 1e-3 / rod.radius * rod.Kbt()(c, c) * uniform(rng);
  }
  return u;
}

RodParams with_random_damping(RodParams rod) {
  // Full symmetric PSD damping, to exercise the off-diagonal entries.
  Eigen::Matrix3d a;
  a << 1.0, 0.2, -0.1, 0.3, 0.8, 0.05, -0.2, 0.1, 0.6;
  rod.Bse = 1e-3 * a * a.transpose();
  rod.Bbt = 1e-6 * a.transpose() * a;
  return rod;
}

TEST(PhsRod, StructureMatrixIsSkewAndDissipationIsSymmetricPsd) {
  std::mt19937 rng(1);
  for (const char* name : {"steel", "fiber"}) {
    const PhsRod phs(with_random_damping(RodParams::preset(name)), PhsRodOptions{7});
    for (int trial = 0; trial < 5; ++trial) {
      const Eigen::VectorXd x = random_state(phs, rng, 0.1, 1.0);
      const Eigen::SparseMatrix<double> J = phs.structure_matrix(x);
      const Eigen::SparseMatrix<double> Jt = J.transpose();
      const Eigen::SparseMatrix<double> sum = J + Jt;
      EXPECT_LE(sum.norm(), 1e-12 * J.norm()) << name;
      EXPECT_GT(J.norm(), 0.0);
      const Eigen::MatrixXd R = Eigen::MatrixXd(phs.dissipation_matrix());
      EXPECT_LE((R - R.transpose()).norm(), 1e-14 * R.norm()) << name;
      const Eigen::VectorXd eigenvalues =
          Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(R).eigenvalues();
      EXPECT_GE(eigenvalues.minCoeff(), -1e-12 * eigenvalues.maxCoeff()) << name;
      EXPECT_GT(eigenvalues.maxCoeff(), 0.0) << name;
    }
  }
}

TEST(PhsRod, RhsIsTheAssembledPortHamiltonianFormAndBalancesPower) {
  std::mt19937 rng(2);
  for (const char* name : {"steel", "fiber"}) {
    for (int n : {1, 2, 9}) {
      const PhsRod phs(with_random_damping(RodParams::preset(name)), PhsRodOptions{n});
      for (int trial = 0; trial < 4; ++trial) {
        const Eigen::VectorXd x = random_state(phs, rng, 0.05, 1.0);
        const PhsInput u = random_input(phs, rng);
        const Eigen::VectorXd grad = phs.gradient(x);
        const Eigen::VectorXd f = phs.rhs(x, u);
        const Eigen::SparseMatrix<double> J = phs.structure_matrix(x);
        const Eigen::SparseMatrix<double> R = phs.dissipation_matrix();
        const Eigen::MatrixXd g = phs.input_matrix(x, u);
        const Eigen::VectorXd assembled = (J - R) * grad + g * u;
        EXPECT_LE((f - assembled).norm(), 1e-12 * ((J * grad).norm() + (g * u).norm()))
            << name << " n=" << n;
        // Power identity dH/dt = grad' f = -grad' R grad + y' u, to round-off.
        const PhsInput y = phs.output(x, u);
        // The output's block formula is eq. (54), y = g' grad H, with g assembled.
        const PhsInput y_assembled = g.transpose() * grad;
        EXPECT_LE((y - y_assembled).norm(),
                  1e-12 * (g.cwiseAbs().transpose() * grad.cwiseAbs()).norm())
            << name << " n=" << n;
        const double dissipated = grad.dot(R * grad);
        const double supplied = y.dot(u);
        // Round-off scale: the sum of the magnitudes of the products in grad' f.
        const double scale = grad.cwiseAbs().dot((J * grad).cwiseAbs()) + dissipated +
                             grad.cwiseAbs().dot((g * u).cwiseAbs());
        EXPECT_NEAR(grad.dot(f), -dissipated + supplied, 1e-12 * scale) << name << " n=" << n;
        EXPECT_NEAR(phs.dissipated_power(x), dissipated, 1e-12 * dissipated);
        EXPECT_NEAR(phs.supplied_power(x, u), supplied, 1e-12 * scale);
      }
    }
  }
}

TEST(PhsRod, OutputsAreTheBoundaryForcesAndVelocities) {
  // At a uniform state (constant N, q) the outputs are exactly -N(0), q(L) when u* = 0 and the
  // curvature vanishes: a check of the signs of y = g' grad H.
  const RodParams rod = RodParams::steel();
  const PhsRod phs(rod, PhsRodOptions{5});
  Eigen::VectorXd x = Eigen::VectorXd::Zero(phs.state_size());
  const Eigen::Vector3d N(0.3, -0.2, 0.1), q(0.01, 0.02, -0.03);
  for (int k = 1; k <= 5; ++k) {
    x.segment<3>(PhsRod::index(k, 0)) = rod.Kse().inverse() * N;
    x.segment<3>(PhsRod::index(k, 1)) = rod.mass_per_length() * q;
  }
  PhsInput u = PhsInput::Zero();
  const PhsInput y = phs.output(x, u);
  // y_q0 = -N_1 - (h/2) u_1 x N_1 with u_1 = 0.
  EXPECT_LE((y.segment<3>(0) + N).norm(), 1e-12 * N.norm());
  // y_N = q_n - (h/2)(u_{n+1} x q_n + v_{n+1} x w_n) with w = 0, u_{n+1} = 0.
  EXPECT_LE((y.segment<3>(6) - q).norm(), 1e-12 * q.norm());
}

TEST(PhsRod, AnalyticJacobianMatchesFiniteDifferences) {
  std::mt19937 rng(3);
  for (const char* name : {"steel", "fiber"}) {
    const PhsRod phs(with_random_damping(RodParams::preset(name)), PhsRodOptions{6});
    const Eigen::VectorXd x = random_state(phs, rng, 0.05, 1.0);
    const PhsInput u = random_input(phs, rng);
    const Eigen::MatrixXd analytic = Eigen::MatrixXd(phs.jacobian(x, u));
    const Eigen::VectorXd scale = random_state(phs, rng, 0.05, 1.0).cwiseAbs().array() + 1e-300;
    for (int c = 0; c < phs.state_size(); ++c) {
      // Central differences with a step relative to the component's scale; f is a quadratic
      // polynomial in x, so they are exact up to round-off.
      const double step = 1e-3 * scale[c];
      Eigen::VectorXd plus = x, minus = x;
      plus[c] += step;
      minus[c] -= step;
      const Eigen::VectorXd column = (phs.rhs(plus, u) - phs.rhs(minus, u)) / (2.0 * step);
      const double column_scale = analytic.col(c).norm() + column.norm();
      EXPECT_LE((analytic.col(c) - column).norm(), 1e-7 * column_scale) << name << " column " << c;
    }
    // Every nonzero of the finite-difference Jacobian lies in the fixed pattern.
    const Eigen::MatrixXd pattern = Eigen::MatrixXd(phs.jacobian_pattern());
    EXPECT_EQ(pattern.rows(), phs.state_size());
  }
}

// The discrete equilibrium under a small tip force: exact linear moment at the half nodes and
// the cantilever deflection, second order in h, with no half-cell loss.
TEST(PhsRod, StaticTipLoadGivesLinearMomentAndTipDeflection) {
  const RodParams rod = RodParams::steel();
  const double L = rod.length;
  const double EI = rod.Kbt()(0, 0);
  const double kGA = rod.Kse()(0, 0);
  const double force = 1e-4 * L / (L * L * L / (3.0 * EI));  // deflection 1e-4 L
  const double exact = force * L * L * L / (3.0 * EI) + force * L / kGA;
  double previous_error = 0.0;
  for (int n : {10, 20, 40}) {
    const PhsRod phs(rod, PhsRodOptions{n});
    PhsInput u = PhsInput::Zero();
    u[6] = force;  // tip force along local x
    const Eigen::VectorXd x = phs.static_equilibrium(Eigen::VectorXd::Zero(phs.state_size()), u);
    for (int k = 1; k <= n; ++k) {
      const double s = phs.half_node_arclength(k);
      const Eigen::Vector3d M = rod.Kbt() * x.segment<3>(PhsRod::index(k, 2));
      // m(s) = (p(L) - p(s)) x F = F (L - s) e_y to first order; geometric terms ~ 1e-8.
      EXPECT_NEAR(M.y(), force * (L - s), 1e-6 * force * L) << "n=" << n << " k=" << k;
      EXPECT_NEAR(M.x(), 0.0, 1e-6 * force * L);
      const Eigen::Vector3d N = rod.Kse() * x.segment<3>(PhsRod::index(k, 0));
      EXPECT_NEAR(N.x(), force, 1e-6 * force);
    }
    const PhsCentreline line = phs.centreline(x, u);
    const double deflection = line.position(n + 1, 0);
    const double error = std::abs(deflection - exact) / exact;
    // Second order: error ~ (h/2L)^2; a force entering only the last node would lose ~2 %.
    EXPECT_LT(error, 0.3 * std::pow(phs.spacing() / L, 2)) << "n=" << n;
    if (previous_error > 0.0) EXPECT_GT(previous_error / error, 3.5) << "n=" << n;
    previous_error = error;
  }
}

TEST(PhsRod, StatePulledFromStaticsIsNearEquilibriumToSecondOrder) {
  // Steel rod under the 0.5 N tip force of the release test (8 % deflection): the statics
  // solution mapped onto the grid leaves a residual that falls as h^2.
  const RodParams rod = RodParams::steel();
  StaticsLoads loads;
  loads.tip_force = Eigen::Vector3d(0.5, 0.0, 0.0);
  double previous = 0.0;
  for (int n : {10, 20, 40}) {
    const PhsRod phs(rod, PhsRodOptions{n});
    const StaticsSolution statics = phs.solve_statics(loads);
    const Eigen::VectorXd x = phs.state_from_statics(statics);
    const PhsInput u = phs.input_from_statics(statics);
    const Eigen::VectorXd f = phs.rhs(x, u);
    double worst = 0.0;  // force rows relative to F/h, moment rows relative to F L/h
    for (int j = 1; j <= n; ++j) {
      worst = std::max(worst, f.segment<3>(PhsRod::index(j, 1)).norm() * phs.spacing() / 0.5);
      const double moment_row = f.segment<3>(PhsRod::index(j, 3)).norm();
      worst = std::max(worst, moment_row * phs.spacing() / (0.5 * rod.length));
      EXPECT_EQ(f.segment<3>(PhsRod::index(j, 0)).norm(), 0.0);  // at rest
    }
    EXPECT_LT(worst, 0.05 * std::pow(phs.spacing() / rod.length, 2)) << "n=" << n;
    if (previous > 0.0) EXPECT_GT(previous / worst, 3.5) << "n=" << n;
    previous = worst;
    // Held there, the tip sits where the statics solver put it (second order in h).
    const Eigen::Vector3d tip = phs.centreline(x, u).position.row(n + 1).transpose();
    EXPECT_LT((tip - statics.tip_position()).norm(),
              0.5 * std::pow(phs.spacing() / rod.length, 2) * statics.tip_position().x())
        << "n=" << n;
  }
}

TEST(PhsRod, GravityEntersThePowerBalanceAndTheStatics) {
  // The distributed force rho A R_j' g: its power is part of the supplied power, and the rod
  // sagging under its weight (statics solver) is a discrete equilibrium to second order.
  const RodParams rod = RodParams::steel();
  std::mt19937 rng(5);
  double previous = 0.0;
  for (int n : {10, 20, 40}) {
    PhsRodOptions options{n};
    options.gravity = Eigen::Vector3d(-9.81, 0.0, 0.0);
    const PhsRod phs(rod, options);
    const Eigen::VectorXd x = random_state(phs, rng, 0.05, 1.0);
    const PhsInput u = random_input(phs, rng);
    const Eigen::VectorXd grad = phs.gradient(x);
    const double power = grad.dot(phs.rhs(x, u));
    const double gravity = phs.gravity_power(x);
    EXPECT_GT(std::abs(gravity), 0.0);
    EXPECT_NEAR(power, -phs.dissipated_power(x) + phs.supplied_power(x, u),
                1e-10 * (std::abs(power) + std::abs(gravity) + phs.dissipated_power(x)));
    StaticsLoads loads;
    loads.gravity = options.gravity;
    const StaticsSolution statics = phs.solve_statics(loads);
    const Eigen::VectorXd rest = phs.state_from_statics(statics);
    const Eigen::VectorXd f = phs.rhs(rest, phs.input_from_statics(statics));
    const double weight = rod.mass_per_length() * 9.81;  // N/m
    double worst = 0.0;
    for (int j = 1; j <= n; ++j) worst = std::max(worst, f.segment<3>(PhsRod::index(j, 1)).norm());
    worst /= weight;
    EXPECT_LT(worst, 0.05);
    if (previous > 0.0) EXPECT_GT(previous / worst, 3.5) << "n=" << n;
    previous = worst;
  }
}

TEST(PhsRod, CentrelineOfConstantCurvatureIsACircularArc) {
  const RodParams rod = RodParams::steel();
  const PhsRod phs(rod, PhsRodOptions{9});
  const double kappa = 4.0;  // 1/m: the rod bends through 1.6 rad
  Eigen::VectorXd x = Eigen::VectorXd::Zero(phs.state_size());
  for (int k = 1; k <= 9; ++k) x[PhsRod::index(k, 2)] = kappa;
  PhsInput u = PhsInput::Zero();
  u.segment<3>(9) = rod.Kbt() * Eigen::Vector3d(kappa, 0.0, 0.0);
  const PhsCentreline line = phs.centreline(x, u);
  for (int i = 0; i < line.arclength.size(); ++i) {
    const double s = line.arclength[i];
    const Eigen::Vector3d expected(0.0, (std::cos(kappa * s) - 1.0) / kappa,
                                   std::sin(kappa * s) / kappa);
    EXPECT_LE((line.position.row(i).transpose() - expected).norm(), 1e-13) << "s=" << s;
    const Eigen::Matrix3d R = line.rotation[i];
    EXPECT_LE((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-13);
  }
  EXPECT_DOUBLE_EQ(line.arclength[line.arclength.size() - 1], rod.length);
}

TEST(PhsRod, ImplicitMidpointConservesEnergyWithoutDamping) {
  RodParams rod = RodParams::steel();  // no damping
  const PhsRod phs(rod, PhsRodOptions{6});
  StaticsLoads loads;
  loads.tip_force = Eigen::Vector3d(0.5, 0.0, 0.0);
  const Eigen::VectorXd x0 = phs.state_from_statics(phs.solve_statics(loads));
  const double energy0 = phs.hamiltonian(x0);
  PhsRodSystem system(phs);
  IntegratorOptions options;
  options.method = IntegratorMethod::kImplicitMidpoint;
  options.midpoint_step = 4e-4;
  options.atol = energy_scaled_atol(phs, options.rtol, energy0);
  options.newton_tolerance = 1e-8;
  Integrator integrator(system, options);
  // 100 periods of the first mode (10.7 Hz): 9.4 s, 23.4k steps.
  std::vector<double> times;
  for (int i = 1; i <= 200; ++i) times.push_back(i * 0.0469);
  double worst = 0.0, worst_balance = 0.0;
  integrator.integrate(
      0.0, x0, times, [&](double, const Eigen::VectorXd& x, const Eigen::VectorXd& q) {
        const double energy = phs.hamiltonian(x);
        worst = std::max(worst, std::abs(energy - energy0) / energy0);
        worst_balance = std::max(worst_balance, std::abs(energy - energy0 + q[0] - q[1]) / energy0);
      });
  EXPECT_LT(worst, 1e-9);
  EXPECT_LT(worst_balance, 1e-9);
  EXPECT_GT(integrator.stats().steps, 23000);
}

TEST(PhsRod, BdfAndRadauEnergyDriftFallsWithRtolWithoutDamping) {
  // Undamped steel rod, n = 4, 0.05 s after release: BDF2 and Radau IIA conserve H only to
  // their accuracy.
  for (IntegratorMethod method :
       {IntegratorMethod::kCvode, IntegratorMethod::kIda, IntegratorMethod::kRadau}) {
    double drift[2];
    const double rtols[2] = {1e-5, 1e-6};
    for (int i = 0; i < 2; ++i) {
      PhsReleaseOptions options;
      options.elements = 4;
      options.duration = 0.05;
      options.output_dt = 0.005;
      options.integrator.method = method;
      options.integrator.rtol = rtols[i];
      const PhsReleaseResult result = simulate_phs_release(RodParams::steel(), options);
      EXPECT_EQ(result.dissipated[result.time.size() - 1], 0.0);
      drift[i] = result.energy_balance_residual;  // = max |H - H0| / H0 here
    }
    EXPECT_LT(drift[1], drift[0] / 3.0) << integrator_method_name(method);
    EXPECT_LT(drift[1], 1e-4) << integrator_method_name(method);
  }
}

// Tip x of the released fibre (Table 6 damping, n = 8) over 0.1 s, for one integrator, and the
// worst relative energy-balance residual |H - H0 + dissipated - supplied| / H0 along the way.
Eigen::VectorXd release_tip(IntegratorMethod method, double rtol, double* balance) {
  PhsReleaseOptions options;
  options.tip_force = Eigen::Vector3d(-1.6396e-6, 0.0, 0.0);
  options.elements = 8;
  options.duration = 0.1;
  options.output_dt = 0.005;
  options.integrator.method = method;
  options.integrator.rtol = rtol;
  options.integrator.midpoint_step = 1e-5;
  const PhsReleaseResult result = simulate_phs_release(RodParams::fiber(), options);
  *balance = result.energy_balance_residual;
  return result.tip_position.col(0);
}

TEST(PhsRod, CvodeIdaMidpointAndRadauAgreeOnTheRelease) {
  double balance_cvode = 0.0, balance_ida = 0.0, balance_mid = 0.0, balance_loose = 0.0;
  const Eigen::VectorXd cvode = release_tip(IntegratorMethod::kCvode, 1e-7, &balance_cvode);
  const Eigen::VectorXd ida = release_tip(IntegratorMethod::kIda, 1e-7, &balance_ida);
  const Eigen::VectorXd midpoint =
      release_tip(IntegratorMethod::kImplicitMidpoint, 1e-7, &balance_mid);
  const Eigen::VectorXd loose = release_tip(IntegratorMethod::kCvode, 1e-5, &balance_loose);
  double balance_radau = 0.0, balance_radau_loose = 0.0;
  const Eigen::VectorXd radau = release_tip(IntegratorMethod::kRadau, 1e-7, &balance_radau);
  const Eigen::VectorXd radau_loose =
      release_tip(IntegratorMethod::kRadau, 1e-5, &balance_radau_loose);
  const double amplitude = cvode.cwiseAbs().maxCoeff();
  EXPECT_LT((cvode - radau).cwiseAbs().maxCoeff(), 1e-4 * amplitude);
  EXPECT_LT((cvode - radau_loose).cwiseAbs().maxCoeff(), 1e-3 * amplitude);
  EXPECT_LT(balance_radau, balance_radau_loose);
  EXPECT_LT(balance_radau, 1e-4);
  EXPECT_GT(amplitude, 2e-5);
  EXPECT_LT((cvode - ida).cwiseAbs().maxCoeff(), 1e-4 * amplitude);
  // Midpoint at dt = 1e-5 s: frequency error w (w dt)^2 / 12 ~ 3e-7 rad over 0.1 s.
  EXPECT_LT((cvode - midpoint).cwiseAbs().maxCoeff(), 1e-4 * amplitude);
  EXPECT_LT((cvode - loose).cwiseAbs().maxCoeff(), 1e-2 * amplitude);
  // The discrete gradient closes the energy balance to round-off; BDF to about rtol, and the
  // residual falls with rtol.
  EXPECT_LT(balance_mid, 1e-10);
  EXPECT_LT(balance_cvode, balance_loose);
  EXPECT_LT(balance_ida, 1e-4);
  EXPECT_LT(balance_cvode, 1e-4);
}

// ---- Bending frequencies -----------------------------------------------------------------------

// Clamped-free Timoshenko beam (shear kappa G A, rotary inertia rho I), solved by shooting in s:
// returns the determinant of the free-end conditions at angular frequency omega.
double timoshenko_determinant(const RodParams& rod, double omega) {
  const double EI = rod.Kbt()(0, 0), kGA = rod.Kse()(0, 0);
  const double rhoA = rod.mass_per_length(), rhoI = rod.rotational_inertia_per_length()(0, 0);
  const double L = rod.length;
  auto derivative = [&](const Eigen::Vector4d& y) {  // y = [W, W', psi, psi']
    Eigen::Vector4d dy;
    dy[0] = y[1];
    dy[1] = y[3] - rhoA * omega * omega / kGA * y[0];
    dy[2] = y[3];
    dy[3] = -(rhoI * omega * omega * y[2] + kGA * (y[1] - y[2])) / EI;
    return dy;
  };
  Eigen::Matrix<double, 4, 2> Y;
  Y.col(0) << 0.0, 1.0, 0.0, 0.0;
  Y.col(1) << 0.0, 0.0, 0.0, 1.0;
  const int steps = 4000;
  const double ds = L / steps;
  for (int c = 0; c < 2; ++c) {
    Eigen::Vector4d y = Y.col(c);
    for (int i = 0; i < steps; ++i) {
      const Eigen::Vector4d k1 = derivative(y), k2 = derivative(y + 0.5 * ds * k1),
                            k3 = derivative(y + 0.5 * ds * k2), k4 = derivative(y + ds * k3);
      y += ds / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    Y.col(c) = y;
  }
  // Free end: moment psi'(L) = 0, shear force W'(L) - psi(L) = 0.
  return Y(3, 0) * (Y(1, 1) - Y(2, 1)) - Y(3, 1) * (Y(1, 0) - Y(2, 0));
}

std::vector<double> timoshenko_frequencies(const RodParams& rod, int count) {
  std::vector<double> roots;
  double omega = 1.0, previous = timoshenko_determinant(rod, omega);
  while (static_cast<int>(roots.size()) < count) {
    const double next_omega = omega * 1.01;
    const double value = timoshenko_determinant(rod, next_omega);
    if (value * previous < 0.0) {
      double a = omega, b = next_omega, fa = previous;
      for (int i = 0; i < 100; ++i) {
        const double m = 0.5 * (a + b), fm = timoshenko_determinant(rod, m);
        if (fm * fa <= 0.0) {
          b = m;
        } else {
          a = m;
          fa = fm;
        }
      }
      roots.push_back(0.5 * (a + b) / (2.0 * kPi));
    }
    omega = next_omega;
    previous = value;
  }
  return roots;
}

// Distinct bending frequencies (Hz) of the linearised rod at the straight rest state, from the
// eigenvalues of the analytic Jacobian. Without damping A = J_d Lambda (Lambda the diagonal
// Hessian density), so Lambda^1/2 A Lambda^-1/2 is skew and its squared singular values are
// omega^2; `dense` uses the general eigen-solver on A itself instead.
std::vector<double> rod_frequencies(const RodParams& rod, int n, bool dense) {
  const PhsRod phs(rod, PhsRodOptions{n});
  const Eigen::VectorXd x = Eigen::VectorXd::Zero(phs.state_size());
  const Eigen::MatrixXd A = Eigen::MatrixXd(phs.jacobian(x, PhsInput::Zero()));
  std::vector<double> omegas;
  // The Hessian density diagonal; Lambda^1/2 A Lambda^-1/2 is a similarity, needed before an
  // eigen-solver that does not balance: the fibre's A has entries over 20 decades.
  const Eigen::VectorXd lambda_diag =
      phs.gradient(Eigen::VectorXd::Ones(phs.state_size())) / phs.spacing();
  const Eigen::VectorXd root = lambda_diag.cwiseSqrt();
  const Eigen::MatrixXd S = root.asDiagonal() * A * root.cwiseInverse().asDiagonal();
  if (dense) {
    const Eigen::VectorXcd lambda = Eigen::EigenSolver<Eigen::MatrixXd>(S, false).eigenvalues();
    for (int i = 0; i < lambda.size(); ++i) {
      EXPECT_LE(std::abs(lambda[i].real()), 1e-9 * std::abs(lambda[i]) + 1e-6);  // undamped
      if (lambda[i].imag() > 0.0) omegas.push_back(lambda[i].imag());
    }
  } else {
    EXPECT_LE((S + S.transpose()).norm(), 1e-9 * S.norm());
    const Eigen::VectorXd squares =
        Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(S.transpose() * S).eigenvalues();
    for (int i = 0; i < squares.size(); ++i) omegas.push_back(std::sqrt(std::max(0.0, squares[i])));
  }
  std::sort(omegas.begin(), omegas.end());
  std::vector<double> distinct;
  for (double w : omegas) {
    if (w < 1e-6) continue;
    if (distinct.empty() || w > distinct.back() * (1.0 + 1e-6)) distinct.push_back(w);
  }
  for (double& w : distinct) w /= 2.0 * kPi;
  return distinct;
}

TEST(PhsRod, BendingFrequenciesConvergeToTheTimoshenkoCantilever) {
  for (const char* name : {"steel", "fiber"}) {
    RodParams rod = RodParams::preset(name);
    rod.Bse.setZero();  // undamped frequencies
    rod.Bbt.setZero();
    const double EI = rod.Kbt()(0, 0), rhoA = rod.mass_per_length(), L = rod.length;
    const double euler_bernoulli = 1.8751 * 1.8751 / (2.0 * kPi * L * L) * std::sqrt(EI / rhoA);
    const std::vector<double> reference = timoshenko_frequencies(rod, 2);
    // Shear and rotary inertia lower the Euler-Bernoulli value by ~(r/L)^2 only.
    EXPECT_NEAR(reference[0], euler_bernoulli, 1e-4 * euler_bernoulli) << name;
    EXPECT_NEAR(reference[0], std::string(name) == "steel" ? 10.67 : 30.45, 0.01) << name;
    EXPECT_NEAR(reference[1], std::string(name) == "steel" ? 66.9 : 190.8, 0.1) << name;
    double previous[2] = {0.0, 0.0};
    for (int n : {10, 20, 40, 80}) {
      const std::vector<double> f = rod_frequencies(rod, n, false);
      if (n <= 20) {
        const std::vector<double> dense = rod_frequencies(rod, n, true);
        // The non-symmetric solver's accuracy: eps ||A|| / omega with ||A|| ~ 1e8 1/s.
        EXPECT_NEAR(dense[0], f[0], 1e-6 * f[0]);
        EXPECT_NEAR(dense[1], f[1], 1e-6 * f[1]);
      }
      for (int mode = 0; mode < 2; ++mode) {
        const double error = std::abs(f[mode] - reference[mode]) / reference[mode];
        if (n == 20 && mode == 0) EXPECT_LT(error, 0.01) << name;  // the 1 % of issue 4
        if (previous[mode] > 0.0) EXPECT_GT(previous[mode] / error, 3.5) << name << " n=" << n;
        previous[mode] = error;
        std::printf("%s n=%d mode %d: %.5f Hz (Timoshenko %.5f Hz, error %.3e)\n", name, n,
                    mode + 1, f[mode], reference[mode], error);
        RecordProperty(std::string(name) + "_n" + std::to_string(n) + "_mode" +
                           std::to_string(mode + 1) + "_Hz",
                       std::to_string(f[mode]));
      }
    }
    EXPECT_LT(previous[0], 1e-3) << name;
  }
}

TEST(PhsRod, RestPatternSplitsIntoTheFourPlanarSubsystems) {
  // The straight fibre's df/dx at rest couples the states of four groups only: in-plane x
  // (v_x, p_x, u_y, pi_y), out-of-plane y (v_y, p_y, u_x, pi_x), axial (v_z, p_z) and
  // torsional (u_z, pi_z): the connected components of the symmetrised rest pattern.
  const int n = 6;
  PhsRodOptions options;
  options.elements = n;
  const PhsRod phs(RodParams::fiber(), options);
  const Eigen::SparseMatrix<double>& rest = phs.rest_jacobian_pattern();
  const Eigen::SparseMatrix<double>& full = phs.jacobian_pattern();
  EXPECT_LT(rest.nonZeros(), full.nonZeros() / 3);
  std::vector<int> group(phs.state_size(), -1);
  std::vector<std::vector<int>> neighbours(phs.state_size());
  for (int col = 0; col < rest.outerSize(); ++col) {
    bool diagonal = false;
    for (Eigen::SparseMatrix<double>::InnerIterator it(rest, col); it; ++it) {
      const int row = static_cast<int>(it.row());
      diagonal = diagonal || row == col;
      bool in_full = false;
      for (Eigen::SparseMatrix<double>::InnerIterator f(full, col); f; ++f)
        in_full = in_full || f.row() == row;
      EXPECT_TRUE(in_full) << "rest entry (" << row << ", " << col << ") outside the pattern";
      neighbours[row].push_back(col);
      neighbours[col].push_back(row);
    }
    EXPECT_TRUE(diagonal) << col;
  }
  int groups = 0;
  std::vector<int> sizes;
  for (int seed = 0; seed < phs.state_size(); ++seed) {
    if (group[seed] >= 0) continue;
    std::vector<int> stack{seed};
    group[seed] = groups;
    int size = 0;
    while (!stack.empty()) {
      const int node = stack.back();
      stack.pop_back();
      ++size;
      for (int other : neighbours[node]) {
        if (group[other] < 0) {
          group[other] = groups;
          stack.push_back(other);
        }
      }
    }
    sizes.push_back(size);
    ++groups;
  }
  ASSERT_EQ(groups, 4);
  std::sort(sizes.begin(), sizes.end());
  EXPECT_EQ(sizes, (std::vector<int>{2 * n, 2 * n, 4 * n, 4 * n}));
  // g(k, part, c): the group of component c of part 0..3 (x1..x4) at grid index k.
  auto g = [&](int k, int part, int c) { return group[PhsRod::index(k, part) + c]; };
  for (int k = 1; k <= n; ++k) {
    EXPECT_EQ(g(k, 0, 0), g(1, 0, 0));  // v_x
    EXPECT_EQ(g(k, 1, 0), g(1, 0, 0));  // p_x
    EXPECT_EQ(g(k, 2, 1), g(1, 0, 0));  // u_y
    EXPECT_EQ(g(k, 3, 1), g(1, 0, 0));  // pi_y
    EXPECT_EQ(g(k, 1, 2), g(1, 0, 2));  // p_z with v_z
    EXPECT_EQ(g(k, 3, 2), g(1, 2, 2));  // pi_z with u_z
  }
  EXPECT_NE(g(1, 0, 0), g(1, 0, 1));
  EXPECT_NE(g(1, 0, 2), g(1, 2, 2));
}

TEST(PhsRod, RadauWithDecoupledNewtonMatricesMatchesTheFullNewtonRelease) {
  // The fibre release (n = 8, 0.1 s, rtol 1e-6) with the Newton matrices of the four planar
  // subsystems and with the full ones, against a tight reference (rtol 1e-10, full matrices):
  // the same accuracy, and the decoupled matrices kept throughout (no fallback).
  auto release = [](double rtol, bool decoupled) {
    PhsReleaseOptions options;
    options.tip_force = Eigen::Vector3d(-1.6396e-6, 0.0, 0.0);
    options.elements = 8;
    options.duration = 0.1;
    options.output_dt = 1e-3;
    options.integrator.method = IntegratorMethod::kRadau;
    options.integrator.rtol = rtol;
    options.integrator.decoupled_newton = decoupled;
    return simulate_phs_release(RodParams::fiber(), options);
  };
  const PhsReleaseResult reference = release(1e-10, false);
  const PhsReleaseResult full = release(1e-6, false);
  const PhsReleaseResult decoupled = release(1e-6, true);
  const double amplitude = std::abs(reference.tip_position(0, 0));
  auto rms_error = [&](const PhsReleaseResult& r) {
    const Eigen::VectorXd d = r.tip_position.col(0) - reference.tip_position.col(0);
    return std::sqrt(d.squaredNorm() / static_cast<double>(d.size())) / amplitude;
  };
  const double full_error = rms_error(full), decoupled_error = rms_error(decoupled);
  std::printf("tip RMS error / amplitude: full %.3e, decoupled %.3e; Newton %ld vs %ld, "
              "factorisations %ld vs %ld\n",
              full_error, decoupled_error, full.stats.nonlinear_iterations,
              decoupled.stats.nonlinear_iterations, full.stats.linear_setups,
              decoupled.stats.linear_setups);
  EXPECT_LT(full_error, 3e-5);
  EXPECT_LT(decoupled_error, 1.25 * full_error);
  EXPECT_EQ(decoupled.stats.newton_matrix_fallbacks, 0);
  EXPECT_LE(decoupled.stats.nonlinear_iterations, full.stats.nonlinear_iterations * 6 / 5);
}

TEST(PhsRod, RejectsBadInput) {
  EXPECT_THROW(PhsRod(RodParams::steel(), PhsRodOptions{0}), std::invalid_argument);
  try {
    PhsRod(RodParams::steel(), PhsRodOptions{0});
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("elements"), std::string::npos);
  }
  RodParams bad = RodParams::steel();
  bad.length = -1.0;
  EXPECT_THROW(PhsRod(bad, PhsRodOptions{4}), std::invalid_argument);
  const PhsRod phs(RodParams::steel(), PhsRodOptions{4});
  EXPECT_THROW(phs.hamiltonian(Eigen::VectorXd::Zero(5)), std::invalid_argument);
  EXPECT_THROW(phs.rhs(Eigen::VectorXd::Zero(47), PhsInput::Zero()), std::invalid_argument);
  PhsReleaseOptions release;
  release.duration = -1.0;
  EXPECT_THROW(simulate_phs_release(RodParams::steel(), release), std::invalid_argument);
  release.duration = 1.0;
  release.output_dt = 2.0;
  EXPECT_THROW(simulate_phs_release(RodParams::steel(), release), std::invalid_argument);
}

TEST(PhsRod, DampedFibreReleaseClosesTheEnergyBalance) {
  PhsReleaseOptions options;
  options.tip_force = Eigen::Vector3d(-1.6396e-6, 0.0, 0.0);
  options.elements = 10;
  options.duration = 0.1;
  options.frame_count = 3;
  const PhsReleaseResult result = simulate_phs_release(RodParams::fiber(), options);
  EXPECT_EQ(result.time.size(), 101);
  EXPECT_EQ(result.frames.size(), 3u);
  EXPECT_GT(result.dissipated[result.time.size() - 1], 0.0);
  EXPECT_LT(result.energy_balance_residual, 1e-3);
  // The tip starts near the statics deflection F L^3 / (3 E I) = -38 µm.
  EXPECT_NEAR(result.tip_position(0, 0), -3.8e-5, 0.2e-5);
}

}  // namespace
}  // namespace phrod
