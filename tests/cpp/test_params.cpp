// Parameter validation: every invalid field raises std::invalid_argument naming the field and
// its value; the presets carry the thesis's numbers; derived stiffnesses follow their formulas.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>

#include "phrod/core/constants.hpp"
#include "phrod/core/params.hpp"

namespace phrod {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

void ExpectInvalid(const std::function<void()>& validate, const std::string& name) {
  try {
    validate();
    FAIL() << "expected std::invalid_argument naming " << name;
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find(name), std::string::npos) << error.what();
  }
}

TEST(RodParams, PresetsAreValidAndCarryTheThesisValues) {
  const RodParams steel = RodParams::steel();
  EXPECT_NO_THROW(steel.validate());
  EXPECT_DOUBLE_EQ(steel.length, 0.4);
  EXPECT_DOUBLE_EQ(steel.radius, 1.2e-3);
  EXPECT_DOUBLE_EQ(steel.youngs_modulus, 207e9);
  EXPECT_DOUBLE_EQ(steel.density, 8000.0);
  const RodParams fiber = RodParams::fiber();
  EXPECT_NO_THROW(fiber.validate());
  EXPECT_DOUBLE_EQ(fiber.length, 0.05);
  EXPECT_DOUBLE_EQ(fiber.radius, 126e-6);
  EXPECT_DOUBLE_EQ(fiber.youngs_modulus, 9e9);
  EXPECT_DOUBLE_EQ(fiber.density, 1930.0);
  EXPECT_DOUBLE_EQ(fiber.Bse(0, 0), 1.0883e-6);
  EXPECT_DOUBLE_EQ(fiber.Bbt(2, 2), 1.3407e-6);
  EXPECT_THROW(RodParams::preset("aluminium"), std::invalid_argument);
}

TEST(RodParams, DerivedStiffnessesFollowTheirFormulas) {
  RodParams rod = RodParams::steel();
  const double area = kPi * 1.2e-3 * 1.2e-3;
  const double I = kPi * std::pow(1.2e-3, 4) / 4.0;
  const double G = 207e9 / (2.0 * 1.3);
  const double kappa = 6.0 * 1.3 / (7.0 + 6.0 * 0.3);
  EXPECT_NEAR(rod.area(), area, 1e-18);
  EXPECT_NEAR(rod.Kbt()(0, 0), 207e9 * I, 1e-12 * 207e9 * I);
  EXPECT_NEAR(rod.Kbt()(2, 2), G * 2.0 * I, 1e-12 * G * I);
  EXPECT_NEAR(rod.Kse()(0, 0), kappa * G * area, 1e-9 * G * area);
  EXPECT_NEAR(rod.Kse()(2, 2), 207e9 * area, 1e-9 * 207e9 * area);
  rod.shear_modulus = 70e9;
  rod.shear_correction = 1.0;
  EXPECT_DOUBLE_EQ(rod.Kse()(1, 1), 70e9 * area);
}

TEST(RodParams, EveryInvalidFieldIsNamed) {
  struct Case {
    std::string name;
    std::function<void(RodParams&)> spoil;
  };
  const Case cases[] = {
      {"RodParams.length", [](RodParams& r) { r.length = 0.0; }},
      {"RodParams.length", [](RodParams& r) { r.length = kNaN; }},
      {"RodParams.radius", [](RodParams& r) { r.radius = -1e-3; }},
      {"RodParams.radius", [](RodParams& r) { r.radius = kInf; }},
      {"RodParams.youngs_modulus", [](RodParams& r) { r.youngs_modulus = -2e9; }},
      {"RodParams.poisson_ratio", [](RodParams& r) { r.poisson_ratio = 0.6; }},
      {"RodParams.poisson_ratio", [](RodParams& r) { r.poisson_ratio = -1.0; }},
      {"RodParams.shear_modulus", [](RodParams& r) { r.shear_modulus = 0.0; }},
      {"RodParams.density", [](RodParams& r) { r.density = 0.0; }},
      {"RodParams.shear_correction", [](RodParams& r) { r.shear_correction = -0.5; }},
      {"RodParams.v_star", [](RodParams& r) { r.v_star.x() = kNaN; }},
      {"RodParams.v_star[2]", [](RodParams& r) { r.v_star.z() = 0.0; }},
      {"RodParams.u_star", [](RodParams& r) { r.u_star.y() = kInf; }},
      {"RodParams.Bse", [](RodParams& r) { r.Bse(0, 0) = -1e-6; }},
      {"RodParams.Bse", [](RodParams& r) { r.Bse(0, 1) = 1e-6; }},  // not symmetric
      {"RodParams.Bbt", [](RodParams& r) { r.Bbt(1, 1) = -1.0; }},
      {"RodParams.Bbt", [](RodParams& r) { r.Bbt(2, 2) = kNaN; }},
  };
  for (const Case& test : cases) {
    RodParams rod = RodParams::fiber();
    test.spoil(rod);
    ExpectInvalid([&] { rod.validate(); }, test.name);
  }
}

TEST(RodParams, IndefiniteDampingIsRejectedWithItsEigenvalue) {
  RodParams rod = RodParams::steel();
  rod.Bse << 1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0;  // eigenvalues 3, -1, 1
  try {
    rod.validate();
    FAIL();
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("positive semi-definite"), std::string::npos);
    EXPECT_NE(std::string(error.what()).find("-1"), std::string::npos) << error.what();
  }
}

TEST(PiezoParams, PresetAndEveryInvalidField) {
  const PiezoParams tube = PiezoParams::pt230_94();
  EXPECT_NO_THROW(tube.validate());
  EXPECT_DOUBLE_EQ(tube.stiffness, 27.5713);
  EXPECT_DOUBLE_EQ(tube.damping, 0.2821);
  EXPECT_DOUBLE_EQ(tube.force_factor, 0.7557e6);
  PiezoParams p = tube;
  p.mass = 0.0;
  ExpectInvalid([&] { p.validate(); }, "PiezoParams.mass");
  p = tube;
  p.stiffness = kNaN;
  ExpectInvalid([&] { p.validate(); }, "PiezoParams.stiffness");
  p = tube;
  p.damping = -0.1;
  ExpectInvalid([&] { p.validate(); }, "PiezoParams.damping");
  p = tube;
  p.force_factor = -1.0;
  ExpectInvalid([&] { p.validate(); }, "PiezoParams.force_factor");
}

TEST(ControllerParams, PresetsAndEveryInvalidField) {
  EXPECT_DOUBLE_EQ(ControllerParams::thesis_simulation().Kt.x(), 50.0);
  EXPECT_DOUBLE_EQ(ControllerParams::thesis_rig().Kt.y(), 500.0);
  EXPECT_DOUBLE_EQ(ControllerParams::thesis_rig().bt.x(), 1.0);
  ControllerParams gains;
  gains.Kt.y() = 0.0;
  ExpectInvalid([&] { gains.validate(); }, "ControllerParams.Kt[y]");
  gains = ControllerParams{};
  gains.bt.x() = -1.0;
  ExpectInvalid([&] { gains.validate(); }, "ControllerParams.bt[x]");
}

}  // namespace
}  // namespace phrod
