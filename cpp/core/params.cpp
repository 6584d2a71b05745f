#include "phrod/core/params.hpp"
#include "phrod/core/constants.hpp"

#include <cmath>
#include <stdexcept>

#include "phrod/core/validation.hpp"

namespace phrod {

void RodParams::validate() const {
  require_positive("RodParams.length", length, "m");
  require_positive("RodParams.radius", radius, "m");
  require_positive("RodParams.youngs_modulus", youngs_modulus, "Pa");
  // A Poisson ratio outside (-1, 0.5] makes the isotropic elastic energy indefinite.
  if (!(std::isfinite(poisson_ratio) && poisson_ratio > -1.0 && poisson_ratio <= 0.5)) {
    throw std::invalid_argument("RodParams.poisson_ratio = " + format_value(poisson_ratio) +
                                " is invalid: it must lie in (-1, 0.5]");
  }
  if (shear_modulus) require_positive("RodParams.shear_modulus", *shear_modulus, "Pa");
  require_positive("RodParams.density", density, "kg/m^3");
  if (shear_correction) {
    require_in_range("RodParams.shear_correction", *shear_correction, 1e-3, 10.0, "");
  }
  require_finite("RodParams.v_star", v_star, "");
  if (!(v_star.z() > 0.0)) {
    throw std::invalid_argument("RodParams.v_star[2] = " + format_value(v_star.z()) +
                                " is invalid: the rest axial stretch must be > 0");
  }
  require_finite("RodParams.u_star", u_star, "1/m");
  require_symmetric_psd("RodParams.Bse", Bse, "");
  require_symmetric_psd("RodParams.Bbt", Bbt, "");
}

double RodParams::area() const { return kPi * radius * radius; }

double RodParams::second_moment_of_area() const {
  return kPi * radius * radius * radius * radius / 4.0;
}

double RodParams::effective_shear_modulus() const {
  return shear_modulus ? *shear_modulus : youngs_modulus / (2.0 * (1.0 + poisson_ratio));
}

double RodParams::effective_shear_correction() const {
  // Cowper (1966) for a solid circular section.
  return shear_correction ? *shear_correction
                          : 6.0 * (1.0 + poisson_ratio) / (7.0 + 6.0 * poisson_ratio);
}

Eigen::Matrix3d RodParams::area_moments() const {
  const double I = second_moment_of_area();
  return Eigen::Vector3d(I, I, 2.0 * I).asDiagonal();
}

Eigen::Matrix3d RodParams::Kse() const {
  const double shear_stiffness = effective_shear_correction() * effective_shear_modulus() * area();
  return Eigen::Vector3d(shear_stiffness, shear_stiffness, youngs_modulus * area()).asDiagonal();
}

Eigen::Matrix3d RodParams::Kbt() const {
  const double I = second_moment_of_area();
  const double bending = youngs_modulus * I;
  return Eigen::Vector3d(bending, bending, effective_shear_modulus() * 2.0 * I).asDiagonal();
}

double RodParams::mass_per_length() const { return density * area(); }

Eigen::Matrix3d RodParams::rotational_inertia_per_length() const {
  return density * area_moments();
}

RodParams RodParams::steel() {
  RodParams rod;  // The defaults are the steel rod of Tables 3/4.
  rod.poisson_ratio = 0.3;
  return rod;
}

RodParams RodParams::fiber() {
  RodParams rod;
  rod.length = 0.05;         // 5 cm (thesis abstract, §5.4).
  rod.radius = 126e-6;       // Table 5.
  rod.youngs_modulus = 9e9;  // Table 5.
  rod.density = 1930.0;      // Table 5.
  rod.poisson_ratio = 0.17;  // Not given; fused silica. See docs/model.md.
  // Table 6: velocity damping per unit length acting on q and w (port-Hamiltonian rod).
  rod.Bse = Eigen::Vector3d(1.0883e-6, 9.9051e-7, 6.0282e-7).asDiagonal();
  rod.Bbt = Eigen::Vector3d(4.6677e-7, 3.4323e-7, 1.3407e-6).asDiagonal();
  return rod;
}

RodParams RodParams::preset(const std::string& name) {
  if (name == "steel") return steel();
  if (name == "fiber" || name == "fibre") return fiber();
  throw std::invalid_argument("rod preset '" + name + "' is unknown: use 'steel' or 'fiber'");
}

void PiezoParams::validate() const {
  require_positive("PiezoParams.mass", mass, "kg");
  require_positive("PiezoParams.stiffness", stiffness, "N/m");
  require_non_negative("PiezoParams.damping", damping, "N s/m");
  require_positive("PiezoParams.force_factor", force_factor, "V/N");
}

PiezoParams PiezoParams::pt230_94() { return PiezoParams{}; }

void ControllerParams::validate() const {
  for (int axis = 0; axis < 2; ++axis) {
    const std::string suffix = axis == 0 ? "[x]" : "[y]";
    require_positive("ControllerParams.Kt" + suffix, Kt[axis], "N/m");
    require_non_negative("ControllerParams.bt" + suffix, bt[axis], "N s/m");
  }
}

ControllerParams ControllerParams::thesis_simulation() { return ControllerParams{}; }

ControllerParams ControllerParams::thesis_rig() {
  ControllerParams gains;
  gains.Kt = Eigen::Vector2d(500.0, 500.0);
  return gains;
}

}  // namespace phrod
