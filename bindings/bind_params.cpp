// Python bindings of params.hpp: RodParams, PiezoParams, ControllerParams.
// Keyword constructors validate; every attribute assignment re-validates and leaves the object
// unchanged when the new value is invalid.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "bindings.hpp"
#include "phrod/core/params.hpp"

namespace py = pybind11;

namespace phrod::bindings {
namespace {

/// Binds a field whose setter validates the whole struct and rolls back on failure.
template <typename Struct, typename Field>
void validated_field(py::class_<Struct>& cls, const char* name, Field Struct::*member,
                     const char* doc) {
  cls.def_property(
      name, [member](const Struct& self) { return self.*member; },
      [member](Struct& self, const Field& value) {
        const Field previous = self.*member;
        self.*member = value;
        try {
          self.validate();
        } catch (...) {
          self.*member = previous;
          throw;
        }
      },
      doc);
}

}  // namespace

void bind_params(py::module_& module) {
  py::class_<RodParams> rod(module, "RodParams",
                            "Cosserat rod with a solid circular cross-section (SI units).");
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
          py::kw_only(), py::arg("length") = 0.4, py::arg("radius") = 1.2e-3,
          py::arg("youngs_modulus") = 207e9, py::arg("poisson_ratio") = 0.3,
          py::arg("shear_modulus") = py::none(), py::arg("density") = 8000.0,
          py::arg("shear_correction") = py::none(),
          py::arg("v_star") = Eigen::Vector3d(0.0, 0.0, 1.0),
          py::arg("u_star") = Eigen::Vector3d::Zero().eval(),
          py::arg("Bse") = Eigen::Matrix3d::Zero().eval(),
          py::arg("Bbt") = Eigen::Matrix3d::Zero().eval(),
          "All keyword arguments; defaults are the steel rod of thesis Tables 3/4. Raises "
          "ValueError naming the first invalid parameter.");
  validated_field(rod, "length", &RodParams::length, "L, m.");
  validated_field(rod, "radius", &RodParams::radius, "r, m.");
  validated_field(rod, "youngs_modulus", &RodParams::youngs_modulus, "E, Pa.");
  validated_field(rod, "poisson_ratio", &RodParams::poisson_ratio, "nu, in (-1, 0.5].");
  validated_field(rod, "shear_modulus", &RodParams::shear_modulus,
                  "G, Pa; None derives it from poisson_ratio.");
  validated_field(rod, "density", &RodParams::density, "rho, kg/m^3.");
  validated_field(rod, "shear_correction", &RodParams::shear_correction,
                  "kappa; None gives 6(1+nu)/(7+6nu).");
  validated_field(rod, "v_star", &RodParams::v_star, "Rest strain v*, shape (3,).");
  validated_field(rod, "u_star", &RodParams::u_star, "Rest curvature u*, 1/m, shape (3,).");
  validated_field(rod, "Bse", &RodParams::Bse, "Shear/extension damping, shape (3, 3).");
  validated_field(rod, "Bbt", &RodParams::Bbt, "Bending/torsion damping, shape (3, 3).");
  rod.def("validate", &RodParams::validate)
      .def_property_readonly("area", &RodParams::area, "A, m^2.")
      .def_property_readonly("second_moment_of_area", &RodParams::second_moment_of_area, "I, m^4.")
      .def_property_readonly("effective_shear_modulus", &RodParams::effective_shear_modulus,
                             "G, Pa.")
      .def_property_readonly("effective_shear_correction",
                             &RodParams::effective_shear_correction, "kappa.")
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
        return "RodParams(length=" + std::to_string(self.length) +
               ", radius=" + std::to_string(self.radius) +
               ", youngs_modulus=" + std::to_string(self.youngs_modulus) +
               ", density=" + std::to_string(self.density) + ")";
      });

  py::class_<PiezoParams> piezo(module, "PiezoParams",
                                "PT230.94 piezo tube, one axis, mass-spring-damper (SI units).");
  piezo.def(py::init([](double mass, double stiffness, double damping, double force_factor) {
              PiezoParams params{mass, stiffness, damping, force_factor};
              params.validate();
              return params;
            }),
            py::kw_only(), py::arg("mass") = 1.0e-3, py::arg("stiffness") = 27.5713,
            py::arg("damping") = 0.2821, py::arg("force_factor") = 0.7557e6,
            "Defaults: thesis Table 7 (force factor 0.7557 V/uN = 7.557e5 V/N).");
  validated_field(piezo, "mass", &PiezoParams::mass, "M, kg.");
  validated_field(piezo, "stiffness", &PiezoParams::stiffness, "K, N/m.");
  validated_field(piezo, "damping", &PiezoParams::damping, "b, N s/m.");
  validated_field(piezo, "force_factor", &PiezoParams::force_factor, "V/N.");
  piezo.def("validate", &PiezoParams::validate)
      .def_static("pt230_94", &PiezoParams::pt230_94, "Thesis Table 7.")
      .def("__repr__", [](const PiezoParams& self) {
        return "PiezoParams(mass=" + std::to_string(self.mass) +
               ", stiffness=" + std::to_string(self.stiffness) +
               ", damping=" + std::to_string(self.damping) +
               ", force_factor=" + std::to_string(self.force_factor) + ")";
      });

  py::class_<ControllerParams> controller(module, "ControllerParams",
                                          "IDA-PBC gains of thesis eq. (61), per axis (x, y).");
  controller
      .def(py::init([](const Eigen::Vector2d& Kt, const Eigen::Vector2d& bt) {
             ControllerParams params{Kt, bt};
             params.validate();
             return params;
           }),
           py::kw_only(), py::arg("Kt") = Eigen::Vector2d(50.0, 50.0),
           py::arg("bt") = Eigen::Vector2d(1.0, 1.0));
  validated_field(controller, "Kt", &ControllerParams::Kt, "N/m, shape (2,).");
  validated_field(controller, "bt", &ControllerParams::bt, "N s/m, shape (2,).");
  controller.def("validate", &ControllerParams::validate)
      .def_static("thesis_simulation", &ControllerParams::thesis_simulation, "Kt 50, bt 1.")
      .def_static("thesis_rig", &ControllerParams::thesis_rig, "Kt 500, bt 1.");
}

}  // namespace phrod::bindings
