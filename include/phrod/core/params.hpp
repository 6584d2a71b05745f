#pragma once
/// @file params.hpp
/// Physical parameters of the rod, the piezo tube actuator and the IDA-PBC controller, with the
/// named presets of the thesis (Tables 3-7, §6.2, §6.3). All quantities are SI.
///
/// The structs are plain aggregates so that they can be built field by field; every model that
/// takes one calls `validate()` first, and the Python bindings validate on construction and on
/// every assignment.

#include <Eigen/Dense>
#include <optional>
#include <string>

namespace phrod {

/// Cosserat rod with a solid circular cross-section.
///
/// Derived quantities (thesis Table 2):
/// @f[ A = \pi r^2,\quad I = \pi r^4/4,\quad J = \mathrm{diag}(I, I, 2I) @f]
/// @f[ K_{se} = \mathrm{diag}(\kappa G A, \kappa G A, E A),\quad
///     K_{bt} = \mathrm{diag}(E I, E I, G\,2I) @f]
/// The thesis prints Kse without a shear correction factor; phrod applies kappa (default: the
/// Cowper value for a solid circle, 6(1+nu)/(7+6nu)), see docs/model.md.
struct RodParams {
  double length = 0.4;            ///< L, m.
  double radius = 1.2e-3;         ///< r, m.
  double youngs_modulus = 207e9;  ///< E, Pa.
  double poisson_ratio = 0.3;     ///< nu, dimensionless; gives G = E / (2 (1 + nu)).
  /// G, Pa. When set it overrides the value derived from poisson_ratio.
  std::optional<double> shear_modulus;
  double density = 8000.0;  ///< rho, kg/m^3.
  /// kappa, dimensionless. When unset: 6(1+nu)/(7+6nu) (Cowper, solid circular section).
  std::optional<double> shear_correction;
  Eigen::Vector3d v_star = Eigen::Vector3d(0.0, 0.0, 1.0);  ///< Rest shear/extension strain v*.
  Eigen::Vector3d u_star = Eigen::Vector3d::Zero();         ///< Rest curvature u*, 1/m.
  /// Bse: damping of shear and extension. Units depend on the damping model that uses it:
  /// N s/m^2 for velocity damping per unit length (the port-Hamiltonian rod, Table 6), N s for
  /// Kelvin-Voigt strain-rate damping (the classic Cosserat model of thesis ref. [8]).
  Eigen::Matrix3d Bse = Eigen::Matrix3d::Zero();
  /// Bbt: damping of bending and torsion. N s for velocity damping per unit length (Table 6),
  /// N m^2 s for Kelvin-Voigt strain-rate damping.
  Eigen::Matrix3d Bbt = Eigen::Matrix3d::Zero();

  /// Throws std::invalid_argument naming the first invalid field, its value and the valid range.
  void validate() const;

  double area() const;                                    ///< A, m^2.
  double second_moment_of_area() const;                   ///< I, m^4.
  double effective_shear_modulus() const;                 ///< G, Pa.
  double effective_shear_correction() const;              ///< kappa.
  Eigen::Matrix3d area_moments() const;                   ///< J = diag(I, I, 2I), m^4.
  Eigen::Matrix3d Kse() const;                            ///< Shear/extension stiffness, N.
  Eigen::Matrix3d Kbt() const;                            ///< Bending/torsion stiffness, N m^2.
  double mass_per_length() const;                         ///< rho A, kg/m.
  Eigen::Matrix3d rotational_inertia_per_length() const;  ///< rho J, kg m.

  /// Steel validation cantilever (thesis Tables 3/4): L 0.4 m, r 1.2 mm, E 207 GPa, rho 8000.
  static RodParams steel();
  /// Optical fibre (thesis Table 5) with the identified damping of Table 6.
  static RodParams fiber();
  /// Preset by name: "steel" or "fiber". Throws std::invalid_argument for any other name.
  static RodParams preset(const std::string& name);
};

/// PT230.94 piezoelectric tube, one lateral axis, as a mass-spring-damper (thesis eq. 36-41).
///
/// Table 7 was identified in µm and µN. Mass, stiffness and damping have the same value in
/// those units and in SI (µN/µm = N/m); the force factor does not: V = 0.7557 V/µN * F, that is
/// 7.557e5 V/N in SI. See docs/model.md.
struct PiezoParams {
  double mass = 1.0e-3;            ///< M, kg.
  double stiffness = 27.5713;      ///< K, N/m.
  double damping = 0.2821;         ///< b, N s/m.
  double force_factor = 0.7557e6;  ///< V per N of actuator force (0.7557 V/µN), V/N.

  void validate() const;
  /// Table 7 values.
  static PiezoParams pt230_94();
};

/// IDA-PBC gains of thesis eq. (61), per lateral axis (x, y).
struct ControllerParams {
  Eigen::Vector2d Kt = Eigen::Vector2d(50.0, 50.0);  ///< Tip stiffness gain, N/m.
  Eigen::Vector2d bt = Eigen::Vector2d(1.0, 1.0);    ///< Damping gain, N s/m.

  void validate() const;
  /// §6.2 simulation gains: Kt = 50, bt = 1.
  static ControllerParams thesis_simulation();
  /// §6.3 rig gains: Kt = 500, bt = 1.
  static ControllerParams thesis_rig();
};

}  // namespace phrod
