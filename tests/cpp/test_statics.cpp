// Statics by shooting, against closed forms: the Timoshenko cantilever under a small tip load,
// uniform torsion, the rigid equilibrium of the base wrench, the orthonormality of R(s), warm
// starts, and the failure message when Newton cannot converge.
#include <gtest/gtest.h>

#include <cmath>

#include "phrod/core/so3.hpp"
#include "phrod/rod/statics.hpp"

namespace phrod {
namespace {

TEST(Statics, SmallTipLoadMatchesTimoshenkoCantilever) {
  for (const char* name : {"steel", "fiber"}) {
    const RodParams rod = RodParams::preset(name);
    const double EI = rod.Kbt()(0, 0);
    const double kGA = rod.Kse()(0, 0);
    const double L = rod.length;
    // A load giving a deflection of 1e-4 L keeps the geometric nonlinearity below 1e-8.
    const double force = 1e-4 * L / (L * L * L / (3.0 * EI));
    StaticsSolver solver(rod, StaticsOptions{100});
    StaticsLoads loads;
    loads.tip_force = Eigen::Vector3d(force, 0.0, 0.0);
    const StaticsSolution solution = solver.solve(loads);
    const double expected = force * L * L * L / (3.0 * EI) + force * L / kGA;
    EXPECT_NEAR(solution.tip_position().x(), expected, 1e-6 * expected) << name;
    EXPECT_NEAR(solution.tip_position().y(), 0.0, 1e-12 * L) << name;
    // The internal moment is the linear m(s) = F (L - s) about y, to first order.
    for (int i = 0; i < solution.arclength.size(); i += 11) {
      const double s = solution.arclength[i];
      EXPECT_NEAR(solution.internal_moment(i, 1), force * (L - s), 1e-5 * force * L) << name;
    }
  }
}

TEST(Statics, TorsionTwistsByMLOverGIp) {
  const RodParams rod = RodParams::steel();
  const double torsional_stiffness =
      rod.effective_shear_modulus() * 2.0 * rod.second_moment_of_area();
  const double moment = 0.05;  // N m
  StaticsSolver solver(rod, StaticsOptions{50});
  StaticsLoads loads;
  loads.tip_moment = Eigen::Vector3d(0.0, 0.0, moment);
  const StaticsSolution solution = solver.solve(loads);
  const Eigen::Vector3d twist = log_so3(solution.tip_rotation());
  const double expected = moment * rod.length / torsional_stiffness;
  EXPECT_NEAR(twist.z(), expected, 1e-10 * expected);
  EXPECT_NEAR(twist.head<2>().norm(), 0.0, 1e-12);
  EXPECT_NEAR(solution.tip_position().head<2>().norm(), 0.0, 1e-14);
}

TEST(Statics, LargeLoadKeepsRotationsOrthonormalAndBaseWrenchInEquilibrium) {
  const RodParams rod = RodParams::steel();
  StaticsSolver solver(rod, StaticsOptions{100});
  StaticsLoads loads;
  loads.tip_force = Eigen::Vector3d(5.0, -2.0, 1.0);
  loads.tip_moment = Eigen::Vector3d(0.01, 0.02, -0.03);
  loads.gravity = Eigen::Vector3d(0.0, 0.0, -9.81);
  const StaticsSolution solution = solver.solve(loads);
  for (const Eigen::Matrix3d& R : solution.rotation) {
    EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-14);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-14);
  }
  // Global balance of the whole rod: n(0) = F + rho A g L, m(0) = M + p(L) x F + int p x f ds.
  const Eigen::Vector3d f = rod.mass_per_length() * loads.gravity;
  EXPECT_LT((solution.base_force - (loads.tip_force + f * rod.length)).norm(), 1e-10);
  Eigen::Vector3d moment = loads.tip_moment + solution.tip_position().cross(loads.tip_force);
  const int N = static_cast<int>(solution.arclength.size());
  for (int i = 0; i + 1 < N; ++i) {  // trapezoid rule: O(h^2), ample at N = 100
    const double ds = solution.arclength[i + 1] - solution.arclength[i];
    const Eigen::Vector3d a = solution.position.row(i).transpose();
    const Eigen::Vector3d b = solution.position.row(i + 1).transpose();
    moment += 0.5 * ds * (a.cross(f) + b.cross(f));
  }
  EXPECT_LT((solution.base_moment - moment).norm(), 1e-5 * moment.norm());
  EXPECT_LT(solution.residual, 1e-11);
}

TEST(Statics, WarmStartConvergesInFewerIterations) {
  StaticsSolver solver(RodParams::steel(), StaticsOptions{100});
  StaticsLoads loads;
  loads.tip_force = Eigen::Vector3d(5.0, 0.0, 0.0);
  const StaticsSolution cold = solver.solve(loads, BasePose{}, false);
  loads.tip_force.x() = 5.01;
  const StaticsSolution warm = solver.solve(loads, BasePose{}, true);
  EXPECT_LT(warm.iterations, cold.iterations);
  EXPECT_LE(warm.iterations, 3);
}

TEST(Statics, RotatedAndTranslatedBaseGivesTheTransformedShape) {
  const RodParams rod = RodParams::steel();
  StaticsSolver solver(rod, StaticsOptions{60});
  StaticsLoads loads;
  loads.tip_force = Eigen::Vector3d(2.0, 0.0, 0.0);
  const StaticsSolution reference = solver.solve(loads);
  BasePose base;
  base.rotation = exp_so3(Eigen::Vector3d(0.3, -0.7, 1.1));
  base.position = Eigen::Vector3d(0.1, 0.2, -0.3);
  StaticsLoads rotated_loads;
  rotated_loads.tip_force = base.rotation * loads.tip_force;
  const StaticsSolution moved = solver.solve(rotated_loads, base, false);
  const Eigen::Vector3d expected = base.position + base.rotation * reference.tip_position();
  EXPECT_LT((moved.tip_position() - expected).norm(), 1e-12);
}

TEST(Statics, NonConvergenceRaisesWithResidualAndIterations) {
  StaticsOptions options{100};
  options.max_iterations = 1;
  options.max_load_steps = 1;
  StaticsSolver solver(RodParams::steel(), options);
  StaticsLoads loads;
  loads.tip_force = Eigen::Vector3d(5.0, 0.0, 0.0);
  try {
    solver.solve(loads);
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find("did not converge"), std::string::npos) << message;
    EXPECT_NE(message.find("residual"), std::string::npos) << message;
    EXPECT_NE(message.find("1 iterations"), std::string::npos) << message;
  }
}

TEST(Statics, InvalidInputIsNamed) {
  EXPECT_THROW(StaticsSolver(RodParams::steel(), StaticsOptions{1}), std::invalid_argument);
  StaticsSolver solver(RodParams::steel());
  StaticsLoads loads;
  loads.tip_force.x() = std::nan("");
  try {
    solver.solve(loads);
    FAIL();
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("tip_force[0]"), std::string::npos) << error.what();
  }
  BasePose base;
  base.rotation(0, 0) = 2.0;
  EXPECT_THROW(solver.solve(StaticsLoads{}, base), std::invalid_argument);
}

}  // namespace
}  // namespace phrod
