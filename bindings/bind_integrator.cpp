// Python bindings of integrator.hpp: IntegratorOptions and IntegratorStats, bound once and used
// by every binding that integrates (PhsRod.integrate, simulate_phs_release,
// simulate_closed_loop). Defaults come from the default-constructed C++ struct.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>
#include <string>

#include "bindings.hpp"
#include "phrod/integrators/integrator.hpp"

namespace py = pybind11;

namespace phrod::bindings {
namespace {

std::string linear_solver_name(LinearSolverKind kind) {
  switch (kind) {
    case LinearSolverKind::kKlu:
      return "klu";
    case LinearSolverKind::kBand:
      return "band";
    case LinearSolverKind::kAuto:
    default:
      return "auto";
  }
}

/// The size-independent checks of IntegratorOptions::validate: a per-state atol is checked
/// against its own size here and against the system's when an integrator is built.
void validate_options(const IntegratorOptions& options) {
  options.validate(static_cast<int>(options.atol.size()));
}

/// None clears the per-state tolerances; a 1-vector sets the scalar tolerance (and clears the
/// per-state ones); a longer vector sets one tolerance per state.
void set_atol(IntegratorOptions& options, const std::optional<Eigen::VectorXd>& atol) {
  if (!atol) {
    options.atol.resize(0);
  } else if (atol->size() == 1) {
    options.atol.resize(0);
    options.atol_scalar = (*atol)[0];
  } else {
    options.atol = *atol;
  }
}

}  // namespace

void bind_integrator(py::module_& module) {
  bind_stats<IntegratorStats>(
      module, "IntegratorStats",
      "Solver statistics of one integration (read-only; a Mapping: dict(stats) works).",
      std::pair{"steps", &IntegratorStats::steps},
      std::pair{"rhs_evaluations", &IntegratorStats::rhs_evaluations},
      std::pair{"jacobian_evaluations", &IntegratorStats::jacobian_evaluations},
      std::pair{"linear_setups", &IntegratorStats::linear_setups},
      std::pair{"nonlinear_iterations", &IntegratorStats::nonlinear_iterations},
      std::pair{"nonlinear_convergence_failures", &IntegratorStats::nonlinear_convergence_failures},
      std::pair{"error_test_failures", &IntegratorStats::error_test_failures},
      std::pair{"last_step", &IntegratorStats::last_step},
      std::pair{"last_order", &IntegratorStats::last_order},
      std::pair{"time_reached", &IntegratorStats::time_reached});

  py::class_<IntegratorOptions> cls(module, "IntegratorOptions",
                                    "Options of the CVODE, IDA, Radau IIA and implicit midpoint "
                                    "integrators. Every assignment is validated (ValueError, "
                                    "the options unchanged).");
  ValidatedFields<IntegratorOptions> fields(cls, validate_options);
  const IntegratorOptions defaults;
  cls.def(py::init([](const std::string& method, const std::string& linear_solver, double rtol,
                      const std::optional<Eigen::VectorXd>& atol, double atol_scalar,
                      double max_step, double initial_step, int max_order,
                      bool stability_limit_detection, long max_steps, double midpoint_step,
                      double newton_tolerance, int newton_max_iterations) {
            IntegratorOptions options;
            options.method = parse_integrator_method(method);
            options.linear_solver = parse_linear_solver(linear_solver);
            options.rtol = rtol;
            options.atol_scalar = atol_scalar;
            set_atol(options, atol);
            options.max_step = max_step;
            options.initial_step = initial_step;
            options.max_order = max_order;
            options.stability_limit_detection = stability_limit_detection;
            options.max_steps = max_steps;
            options.midpoint_step = midpoint_step;
            options.newton_tolerance = newton_tolerance;
            options.newton_max_iterations = newton_max_iterations;
            validate_options(options);
            return options;
          }),
          py::kw_only(), py::arg("method") = integrator_method_name(defaults.method),
          py::arg("linear_solver") = linear_solver_name(defaults.linear_solver),
          py::arg("rtol") = defaults.rtol, py::arg("atol") = py::none(),
          py::arg("atol_scalar") = defaults.atol_scalar, py::arg("max_step") = defaults.max_step,
          py::arg("initial_step") = defaults.initial_step,
          py::arg("max_order") = defaults.max_order,
          py::arg("stability_limit_detection") = defaults.stability_limit_detection,
          py::arg("max_steps") = defaults.max_steps,
          py::arg("midpoint_step") = defaults.midpoint_step,
          py::arg("newton_tolerance") = defaults.newton_tolerance,
          py::arg("newton_max_iterations") = defaults.newton_max_iterations,
          "Defaults: the C++ IntegratorOptions{}. method: 'cvode', 'ida', 'midpoint' or "
          "'radau'. linear_solver: 'auto' (Radau and midpoint: banded LU on narrow-band "
          "patterns such as the rod's, KLU otherwise; CVODE/IDA: KLU), 'klu' or 'band'. "
          "atol: None (energy-scaled in simulate_phs_release and simulate_closed_loop, "
          "atol_scalar otherwise), a scalar as a 1-vector (sets atol_scalar), or one per state. "
          "max_order caps the BDF order (default 2, see docs). Throws ValueError.");
  fields
      .property<std::string>(
          "method", [](const IntegratorOptions& o) { return integrator_method_name(o.method); },
          [](IntegratorOptions& o, const std::string& name) {
            o.method = parse_integrator_method(name);
          },
          "'cvode', 'ida', 'midpoint' or 'radau'.")
      .property<std::string>(
          "linear_solver",
          [](const IntegratorOptions& o) { return linear_solver_name(o.linear_solver); },
          [](IntegratorOptions& o, const std::string& name) {
            o.linear_solver = parse_linear_solver(name);
          },
          "'auto', 'klu' or 'band'.")
      .field("rtol", &IntegratorOptions::rtol, "Relative tolerance, in [1e-14, 1].")
      .property<std::optional<Eigen::VectorXd>>(
          "atol",
          [](const IntegratorOptions& o) -> std::optional<Eigen::VectorXd> {
            if (o.atol.size() == 0) return std::nullopt;
            return o.atol;
          },
          set_atol,
          "Per-state absolute tolerances, or None (then atol_scalar). Setting a 1-vector sets "
          "atol_scalar, as in the constructor.")
      .field("atol_scalar", &IntegratorOptions::atol_scalar,
             "Scalar absolute tolerance (> 0), used when atol is None.")
      .field("max_step", &IntegratorOptions::max_step, "Largest step, s; 0 = unlimited.")
      .field("initial_step", &IntegratorOptions::initial_step,
             "First step, s; 0 = the solver's estimate.")
      .field("max_order", &IntegratorOptions::max_order, "BDF order cap, 1..5.")
      .field("stability_limit_detection", &IntegratorOptions::stability_limit_detection,
             "CVODE's STALD.")
      .field("max_steps", &IntegratorOptions::max_steps, "Step budget, >= 1.")
      .field("midpoint_step", &IntegratorOptions::midpoint_step,
             "Implicit midpoint: largest step, s (> 0).")
      .field("newton_tolerance", &IntegratorOptions::newton_tolerance,
             "Implicit midpoint: Newton increment tolerance, in [1e-14, 1].")
      .field("newton_max_iterations", &IntegratorOptions::newton_max_iterations,
             "Implicit midpoint: iterations per attempt, 1..1000.");
  cls.def("validate", &IntegratorOptions::validate, py::arg("system_size"),
          "Every check, atol's size against system_size included.")
      .def("__copy__", [](const IntegratorOptions& self) { return IntegratorOptions(self); })
      .def("__deepcopy__",
           [](const IntegratorOptions& self, py::dict) { return IntegratorOptions(self); });
}

}  // namespace phrod::bindings
