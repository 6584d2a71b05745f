// Python bindings of phs_rod.hpp and integrator.hpp (the integrator options and statistics
// are only used through the rod for now, so they are bound here).
#include <pybind11/eigen.h>
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>

#include "bindings.hpp"
#include "phrod/integrators/integrator.hpp"
#include "phrod/rod/phs_rod.hpp"

namespace py = pybind11;

namespace phrod::bindings {
namespace {

py::dict stats_dict(const IntegratorStats& s) {
  py::dict d;
  d["steps"] = s.steps;
  d["rhs_evaluations"] = s.rhs_evaluations;
  d["jacobian_evaluations"] = s.jacobian_evaluations;
  d["linear_setups"] = s.linear_setups;
  d["nonlinear_iterations"] = s.nonlinear_iterations;
  d["nonlinear_convergence_failures"] = s.nonlinear_convergence_failures;
  d["error_test_failures"] = s.error_test_failures;
  d["last_step"] = s.last_step;
  d["last_order"] = s.last_order;
  d["time_reached"] = s.time_reached;
  return d;
}

PhsInput to_input(const Eigen::VectorXd& u) {
  if (u.size() != 12) {
    throw std::invalid_argument("the boundary input u must have 12 entries [q0, w0, N_tip, "
                                "M_tip]; got " + std::to_string(u.size()));
  }
  return PhsInput(u);
}

IntegratorOptions make_options(const std::string& method, double rtol,
                               const std::optional<Eigen::VectorXd>& atol, double max_step,
                               int max_order, double midpoint_step, long max_steps,
                               const std::string& linear_solver, bool stability_limit_detection,
                               double newton_tolerance) {
  IntegratorOptions options;
  options.method = parse_integrator_method(method);
  options.rtol = rtol;
  if (atol) {
    if (atol->size() == 1) {
      options.atol_scalar = (*atol)[0];
    } else {
      options.atol = *atol;
    }
  }
  options.max_step = max_step;
  options.max_order = max_order;
  options.midpoint_step = midpoint_step;
  options.max_steps = max_steps;
  options.linear_solver = parse_linear_solver(linear_solver);
  options.stability_limit_detection = stability_limit_detection;
  options.newton_tolerance = newton_tolerance;
  return options;
}

}  // namespace

void bind_phs_rod(py::module_& module) {
  py::class_<IntegratorOptions>(module, "IntegratorOptions",
                                "Options of the CVODE, IDA and implicit midpoint integrators.")
      .def(py::init([](const std::string& method, double rtol,
                       const std::optional<Eigen::VectorXd>& atol, double max_step,
                       int max_order, double midpoint_step, long max_steps,
                       const std::string& linear_solver, bool stability_limit_detection,
                       double newton_tolerance) {
             IntegratorOptions options =
                 make_options(method, rtol, atol, max_step, max_order, midpoint_step, max_steps,
                              linear_solver, stability_limit_detection, newton_tolerance);
             options.validate(options.atol.size() ? static_cast<int>(options.atol.size()) : 0);
             return options;
           }),
           py::kw_only(), py::arg("method") = "cvode", py::arg("rtol") = 1e-6,
           py::arg("atol") = py::none(), py::arg("max_step") = 0.0, py::arg("max_order") = 2,
           py::arg("midpoint_step") = 1e-4, py::arg("max_steps") = 1000000L,
           py::arg("linear_solver") = "auto", py::arg("stability_limit_detection") = false,
           py::arg("newton_tolerance") = 1e-6,
           "method: 'cvode', 'ida', 'midpoint' or 'radau'. linear_solver: 'auto' (Radau: "
           "banded LU on narrow-band patterns such as the rod's, KLU otherwise; the others: "
           "KLU), 'klu' or 'band'. atol: None (energy-scaled in "
           "simulate_phs_release, 1e-10 otherwise), a scalar as a 1-vector, or one per state. "
           "max_order caps the BDF order (default 2, see docs). Throws ValueError.")
      .def_property_readonly("method",
                             [](const IntegratorOptions& o) {
                               return integrator_method_name(o.method);
                             })
      .def_readonly("rtol", &IntegratorOptions::rtol)
      .def_readonly("max_order", &IntegratorOptions::max_order)
      .def_readonly("midpoint_step", &IntegratorOptions::midpoint_step);

  py::class_<PhsReleaseResult>(module, "PhsReleaseResult", "Outputs of simulate_phs_release (SI).")
      .def_readonly("time", &PhsReleaseResult::time, "s, (T,).")
      .def_readonly("tip_position", &PhsReleaseResult::tip_position, "m, (T, 3).")
      .def_readonly("energy", &PhsReleaseResult::energy, "H_d, J, (T,).")
      .def_readonly("dissipated", &PhsReleaseResult::dissipated, "J, (T,).")
      .def_readonly("supplied", &PhsReleaseResult::supplied, "J, (T,).")
      .def_readonly("energy_balance_residual", &PhsReleaseResult::energy_balance_residual,
                    "max |H - H0 + dissipated - supplied| / H0.")
      .def_readonly("frame_times", &PhsReleaseResult::frame_times, "s, (F,).")
      .def_readonly("frames", &PhsReleaseResult::frames, "F arrays of shape (n + 2, 3), m.")
      .def_readonly("wall_time_s", &PhsReleaseResult::wall_time_s)
      .def_property_readonly("stats",
                             [](const PhsReleaseResult& r) { return stats_dict(r.stats); });

  py::class_<PhsRod>(module, "PhsRod",
                     "Port-Hamiltonian Cosserat rod on staggered grids (thesis eqs. 18-33, "
                     "47-54). State layout x[12 (k-1) + 3 b + c], b = 0..3 for x1..x4; input "
                     "u = [q0, w0 (base frame), N_tip, M_tip (tip frame)].")
      .def(py::init([](const RodParams& rod, int elements, const Eigen::Vector3d& gravity) {
             PhsRodOptions options;
             options.elements = elements;
             options.gravity = gravity;
             return PhsRod(rod, options);
           }),
           py::arg("rod"), py::kw_only(), py::arg("elements") = 20,
           py::arg("gravity") = Eigen::Vector3d::Zero().eval())
      .def_property_readonly("elements", &PhsRod::elements)
      .def_property_readonly("state_size", &PhsRod::state_size)
      .def_property_readonly("spacing", &PhsRod::spacing, "h = L / (n + 1/2), m.")
      .def_property_readonly("rod", &PhsRod::rod)
      .def_static("index", &PhsRod::index, py::arg("k"), py::arg("block"),
                  "First index of block b (0..3: x1..x4) at grid index k (1..n).")
      .def("node_arclength", &PhsRod::node_arclength, py::arg("k"))
      .def("half_node_arclength", &PhsRod::half_node_arclength, py::arg("k"))
      .def("hamiltonian", &PhsRod::hamiltonian, py::arg("x"), "H_d(x), J (eq. 24).")
      .def("efforts", &PhsRod::efforts, py::arg("x"), "e = (N, q, M, w) per grid index.")
      .def("gradient", &PhsRod::gradient, py::arg("x"), "grad H_d = h e.")
      .def("rhs",
           [](const PhsRod& rod, const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
             return rod.rhs(x, to_input(u));
           },
           py::arg("x"), py::arg("u"), "f(x, u) = (J - R) grad H + g u (+ gravity).")
      .def("structure_matrix", &PhsRod::structure_matrix, py::arg("x"),
           "J(x), scipy.sparse, exactly skew.")
      .def("dissipation_matrix", &PhsRod::dissipation_matrix, "R, scipy.sparse, symmetric PSD.")
      .def("input_matrix",
           [](const PhsRod& rod, const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
             return rod.input_matrix(x, to_input(u));
           },
           py::arg("x"), py::arg("u"), "g(x, u), shape (N, 12).")
      .def("output",
           [](const PhsRod& rod, const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
             return Eigen::VectorXd(rod.output(x, to_input(u)));
           },
           py::arg("x"), py::arg("u"), "y = g' grad H = [-N(0), -M(0), q(L), w(L)].")
      .def("dissipated_power", &PhsRod::dissipated_power, py::arg("x"))
      .def("supplied_power",
           [](const PhsRod& rod, const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
             return rod.supplied_power(x, to_input(u));
           },
           py::arg("x"), py::arg("u"))
      .def("jacobian",
           [](const PhsRod& rod, const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
             return rod.jacobian(x, to_input(u));
           },
           py::arg("x"), py::arg("u"),
           "Analytic df/dx (scipy.sparse CSC): the linearisation used for stability analysis.")
      .def_property_readonly("jacobian_pattern", &PhsRod::jacobian_pattern)
      .def("centreline",
           [](const PhsRod& rod, const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
             const PhsCentreline line = rod.centreline(x, to_input(u));
             py::array_t<double> rotations({static_cast<py::ssize_t>(line.rotation.size()),
                                            py::ssize_t{3}, py::ssize_t{3}});
             auto r = rotations.mutable_unchecked<3>();
             for (size_t i = 0; i < line.rotation.size(); ++i)
               for (int a = 0; a < 3; ++a)
                 for (int b = 0; b < 3; ++b) r(i, a, b) = line.rotation[i](a, b);
             return py::make_tuple(line.arclength, line.position, rotations);
           },
           py::arg("x"), py::arg("u"),
           "(arclength (n+2,), position (n+2, 3), rotation (n+2, 3, 3)) from the strains.")
      .def("state_from_statics", &PhsRod::state_from_statics, py::arg("solution"))
      .def("input_from_statics",
           [](const PhsRod& rod, const StaticsSolution& s) {
             return Eigen::VectorXd(rod.input_from_statics(s));
           },
           py::arg("solution"))
      .def("solve_statics", &PhsRod::solve_statics, py::arg("loads"), py::arg("min_points") = 201,
           "StaticsSolver on a grid containing every half node.")
      .def("static_equilibrium",
           [](const PhsRod& rod, const Eigen::VectorXd& guess, const Eigen::VectorXd& u,
              double tolerance, int max_iterations) {
             return rod.static_equilibrium(guess, to_input(u), tolerance, max_iterations);
           },
           py::arg("guess"), py::arg("u"), py::arg("tolerance") = 1e-12,
           py::arg("max_iterations") = 50)
      .def(
          "integrate",
          [](const PhsRod& rod, const Eigen::VectorXd& x0, const std::vector<double>& times,
             const Eigen::VectorXd& u, const IntegratorOptions& options) {
            IntegrationResult r;
            {
              // Without the GIL while integrating only: the tuple below builds Python objects.
              py::gil_scoped_release release;
              PhsRodSystem system(rod, to_input(u));
              Integrator integrator(system, options);
              r = integrator.integrate_store(0.0, x0, times);
            }
            return py::make_tuple(r.time, r.states, r.quadratures, stats_dict(r.stats));
          },
          py::arg("x0"), py::arg("times"), py::arg("u"), py::arg("options"),
          "Integrates from t = 0 with constant input u: (time, states (T, N), quadratures "
          "(T, 2) = [dissipated, supplied] energy, stats).");

  module.def(
      "energy_scaled_atol", &energy_scaled_atol, py::arg("rod"), py::arg("rtol"),
      py::arg("energy"),
      "atol_i = rtol sqrt(2 energy / (L k_i)): equal energy per component error.");

  module.def(
      "simulate_phs_release",
      [](const RodParams& rod, const Eigen::Vector3d& tip_force, const Eigen::Vector3d& gravity,
         int elements, double duration, double output_dt, int frame_count,
         const IntegratorOptions& integrator) {
        PhsReleaseOptions options;
        options.tip_force = tip_force;
        options.gravity = gravity;
        options.elements = elements;
        options.duration = duration;
        options.output_dt = output_dt;
        options.frame_count = frame_count;
        options.integrator = integrator;
        return simulate_phs_release(rod, options);
      },
      py::arg("rod"), py::kw_only(), py::arg("tip_force"),
      py::arg("gravity") = Eigen::Vector3d::Zero().eval(), py::arg("elements") = 20,
      py::arg("duration") = 1.5, py::arg("output_dt") = 1e-3, py::arg("frame_count") = 0,
      py::arg("integrator") = IntegratorOptions{}, py::call_guard<py::gil_scoped_release>(),
      "Release test: statics under tip_force (global, N) and gravity, then released at t = 0.");
}

}  // namespace phrod::bindings
