// Python bindings of params.hpp: RodParams, PiezoParams, ControllerParams.
// Keyword constructors (defaults: the default-constructed structs) validate; every attribute
// assignment re-validates and leaves the object unchanged when the new value is invalid
// (ValidatedFields, bindings.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "bindings.hpp"
#include "phrod/core/params.hpp"

namespace py = pybind11;

namespace {

// The shortest decimal text that reads back as the same double, without an exponent for
// magnitudes from 1e-4 to 1e17 (1930, not 1.93e+03), as Python prints floats.
std::string shortest(double value) {
  char buffer[40];
  int precision = 1;
  for (; precision <= 17; ++precision) {
    std::snprintf(buffer, sizeof(buffer), "%.*g", precision, value);
    if (std::strtod(buffer, nullptr) == value) break;
  }
  if (std::isfinite(value) && value != 0.0) {
    const int exponent = static_cast<int>(std::floor(std::log10(std::abs(value))));
    if (exponent >= precision && exponent < 17) {
      std::snprintf(buffer, sizeof(buffer), "%.*g", exponent + 1, value);
    }
  }
  return buffer;
}

std::string vector_text(const Eigen::Vector3d& vector) {
  return "[" + shortest(vector[0]) + ", " + shortest(vector[1]) + ", " + shortest(vector[2]) + "]";
}

// diag(a, b, c) for a diagonal matrix, else its rows.
std::string matrix_text(const Eigen::Matrix3d& matrix) {
  const Eigen::Matrix3d diagonal = Eigen::Matrix3d(matrix.diagonal().asDiagonal());
  if (matrix == diagonal) {
    return "diag(" + shortest(matrix(0, 0)) + ", " + shortest(matrix(1, 1)) + ", " +
           shortest(matrix(2, 2)) + ")";
  }
  return "[" + vector_text(matrix.row(0).transpose()) + ", " +
         vector_text(matrix.row(1).transpose()) + ", " + vector_text(matrix.row(2).transpose()) +
         "]";
}

}  // namespace

namespace phrod::bindings {
void bind_params(py::module_& module) {
  py::class_<RodParams> rod(module, "RodParams",
                            "Cosserat rod with a solid circular cross-section (SI units).");
  const RodParams rod_defaults;
  rod.def(py::init([](double length, double radius, double youngs_modulus, double poisson_ratio,
                      std::optional<double> shear_modulus, double density,
                      std::optional<double> shear_correction, const Eigen::Vector3d& v_star,
                      const Eigen::Vector3d& u_star, const Eigen::Matrix3d& Bse,
                      const Eigen::Matrix3d& Bbt) {
            RodParams params;
            params.length = length;
            params.radius = radius;
            params.youngs_modulus = youngs_modulus;
            params.poisson_ratio = poisson_ratio;
            params.shear_modulus = shear_modulus;
            params.density = density;
            params.shear_correction = shear_correction;
            params.v_star = v_star;
            params.u_star = u_star;
            params.Bse = Bse;
            params.Bbt = Bbt;
            params.validate();
            return params;
          }),
          py::kw_only(), py::arg("length") = rod_defaults.length,
          py::arg("radius") = rod_defaults.radius,
          py::arg("youngs_modulus") = rod_defaults.youngs_modulus,
          py::arg("poisson_ratio") = rod_defaults.poisson_ratio,
          py::arg("shear_modulus") = rod_defaults.shear_modulus,
          py::arg("density") = rod_defaults.density,
          py::arg("shear_correction") = rod_defaults.shear_correction,
          py::arg("v_star") = rod_defaults.v_star, py::arg("u_star") = rod_defaults.u_star,
          py::arg("Bse") = rod_defaults.Bse, py::arg("Bbt") = rod_defaults.Bbt,
          "All keyword arguments; defaults are the steel rod of thesis Tables 3/4. Raises "
          "ValueError naming the first invalid parameter.");
  ValidatedFields<RodParams>(rod)
      .field("length", &RodParams::length, "L, m.")
      .field("radius", &RodParams::radius, "r, m.")
      .field("youngs_modulus", &RodParams::youngs_modulus, "E, Pa.")
      .field("poisson_ratio", &RodParams::poisson_ratio, "nu, in (-1, 0.5].")
      .field("shear_modulus", &RodParams::shear_modulus,
             "G, Pa; None derives it from poisson_ratio.")
      .field("density", &RodParams::density, "rho, kg/m^3.")
      .field("shear_correction", &RodParams::shear_correction, "kappa; None gives 6(1+nu)/(7+6nu).")
      .field("v_star", &RodParams::v_star, "Rest strain v*, shape (3,).")
      .field("u_star", &RodParams::u_star, "Rest curvature u*, 1/m, shape (3,).")
      .field("Bse", &RodParams::Bse, "Shear/extension damping, shape (3, 3).")
      .field("Bbt", &RodParams::Bbt, "Bending/torsion damping, shape (3, 3).");
  rod.def("validate", &RodParams::validate)
      .def_property_readonly("area", &RodParams::area, "A, m^2.")
      .def_property_readonly("second_moment_of_area", &RodParams::second_moment_of_area, "I, m^4.")
      .def_property_readonly("effective_shear_modulus", &RodParams::effective_shear_modulus,
                             "G, Pa.")
      .def_property_readonly("effective_shear_correction", &RodParams::effective_shear_correction,
                             "kappa.")
      .def_property_readonly("area_moments", &RodParams::area_moments, "J = diag(I, I, 2I), m^4.")
      .def_property_readonly("Kse", &RodParams::Kse, "diag(kappa G A, kappa G A, E A), N.")
      .def_property_readonly("Kbt", &RodParams::Kbt, "diag(E I, E I, 2 G I), N m^2.")
      .def_property_readonly("mass_per_length", &RodParams::mass_per_length, "rho A, kg/m.")
      .def_property_readonly("rotational_inertia_per_length",
                             &RodParams::rotational_inertia_per_length, "rho J, kg m.")
      .def_static("steel", &RodParams::steel, "Steel cantilever of thesis Tables 3/4.")
      .def_static("fiber", &RodParams::fiber, "Optical fibre, Table 5, Table 6 damping.")
      .def_static("preset", &RodParams::preset, py::arg("name"), "'steel' or 'fiber'.")
      .def("__copy__", [](const RodParams& self) { return RodParams(self); })
      .def("__deepcopy__", [](const RodParams& self, py::dict) { return RodParams(self); })
      .def("__repr__", [](const RodParams& self) {
        // Every number in its shortest round-trip form, so that 62.5 and 62.6 um differ and the
        // repr names the rod exactly; the damping and the optional fields when set.
        const RodParams defaults;
        std::string text = "RodParams(length=" + shortest(self.length) +
                           ", radius=" + shortest(self.radius) +
                           ", youngs_modulus=" + shortest(self.youngs_modulus) +
                           ", poisson_ratio=" + shortest(self.poisson_ratio) +
                           ", density=" + shortest(self.density);
        if (self.shear_modulus) text += ", shear_modulus=" + shortest(*self.shear_modulus);
        if (self.shear_correction) {
          text += ", shear_correction=" + shortest(*self.shear_correction);
        }
        if (self.v_star != defaults.v_star) text += ", v_star=" + vector_text(self.v_star);
        if (self.u_star != defaults.u_star) text += ", u_star=" + vector_text(self.u_star);
        text += ", Bse=" + matrix_text(self.Bse) + ", Bbt=" + matrix_text(self.Bbt) + ")";
        return text;
      });

  py::class_<PiezoParams> piezo(module, "PiezoParams",
                                "PT230.94 piezo tube, one axis, mass-spring-damper (SI units).");
  const PiezoParams piezo_defaults;
  piezo.def(py::init([](double mass, double stiffness, double damping, double force_factor) {
              PiezoParams params{mass, stiffness, damping, force_factor};
              params.validate();
              return params;
            }),
            py::kw_only(), py::arg("mass") = piezo_defaults.mass,
            py::arg("stiffness") = piezo_defaults.stiffness,
            py::arg("damping") = piezo_defaults.damping,
            py::arg("force_factor") = piezo_defaults.force_factor,
            "Defaults: thesis Table 7 (force factor 0.7557 V/uN = 7.557e5 V/N).");
  ValidatedFields<PiezoParams>(piezo)
      .field("mass", &PiezoParams::mass, "M, kg.")
      .field("stiffness", &PiezoParams::stiffness, "K, N/m.")
      .field("damping", &PiezoParams::damping, "b, N s/m.")
      .field("force_factor", &PiezoParams::force_factor, "V/N.");
  piezo.def("validate", &PiezoParams::validate)
      .def_static("pt230_94", &PiezoParams::pt230_94, "Thesis Table 7.")
      .def("__repr__", [](const PiezoParams& self) {
        return "PiezoParams(mass=" + shortest(self.mass) +
               ", stiffness=" + shortest(self.stiffness) + ", damping=" + shortest(self.damping) +
               ", force_factor=" + shortest(self.force_factor) + ")";
      });

  py::class_<ControllerParams> controller(module, "ControllerParams",
                                          "IDA-PBC gains of thesis eq. (61), per axis (x, y).");
  const ControllerParams controller_defaults;
  controller.def(py::init([](const Eigen::Vector2d& Kt, const Eigen::Vector2d& bt) {
                   ControllerParams params{Kt, bt};
                   params.validate();
                   return params;
                 }),
                 py::kw_only(), py::arg("Kt") = controller_defaults.Kt,
                 py::arg("bt") = controller_defaults.bt);
  ValidatedFields<ControllerParams>(controller)
      .field("Kt", &ControllerParams::Kt, "N/m, shape (2,).")
      .field("bt", &ControllerParams::bt, "N s/m, shape (2,).");
  controller.def("validate", &ControllerParams::validate)
      .def_static("thesis_simulation", &ControllerParams::thesis_simulation, "Kt 50, bt 1.")
      .def_static("thesis_rig", &ControllerParams::thesis_rig, "Kt 500, bt 1.");
}

}  // namespace phrod::bindings
