// Python bindings of trajectory.hpp.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "bindings.hpp"
#include "phrod/core/trajectory.hpp"

namespace py = pybind11;

namespace phrod::bindings {

void bind_trajectory(py::module_& module) {
  py::enum_<Interpolation>(module, "Interpolation")
      .value("HOLD", Interpolation::kHold)
      .value("LINEAR", Interpolation::kLinear)
      .value("CUBIC", Interpolation::kCubic);
  py::enum_<SpiralTiming>(module, "SpiralTiming")
      .value("CONSTANT_ANGULAR_VELOCITY", SpiralTiming::kConstantAngularVelocity)
      .value("CONSTANT_LINEAR_VELOCITY", SpiralTiming::kConstantLinearVelocity);

  py::class_<SpiralOptions> spiral(module, "SpiralOptions",
                                   "Archimedean spiral from the centre to the final point (m, s).");
  const SpiralOptions defaults;
  spiral.def(py::init([](const Eigen::Vector2d& centre, const Eigen::Vector2d& final_point,
                         int points, double turns, double start_time, double duration,
                         SpiralTiming timing, Interpolation interpolation) {
               SpiralOptions options{centre,     final_point, points, turns,
                                     start_time, duration,    timing, interpolation};
               options.validate();
               return options;
             }),
             py::kw_only(), py::arg("centre") = defaults.centre,
             py::arg("final_point") = defaults.final_point, py::arg("points") = defaults.points,
             py::arg("turns") = defaults.turns, py::arg("start_time") = defaults.start_time,
             py::arg("duration") = defaults.duration, py::arg("timing") = defaults.timing,
             py::arg("interpolation") = defaults.interpolation);
  ValidatedFields<SpiralOptions>(spiral)
      .field("centre", &SpiralOptions::centre, "m.")
      .field("final_point", &SpiralOptions::final_point, "m.")
      .field("points", &SpiralOptions::points, "Samples, >= 2.")
      .field("turns", &SpiralOptions::turns, "> 0.")
      .field("start_time", &SpiralOptions::start_time, "s.")
      .field("duration", &SpiralOptions::duration, "s, > 0.")
      .field("timing", &SpiralOptions::timing)
      .field("interpolation", &SpiralOptions::interpolation);

  py::class_<Trajectory>(module, "Trajectory", "Desired tip trajectory p*(t) in (x, y), m.")
      .def_static("setpoint", &Trajectory::setpoint, py::arg("target"))
      .def_static("from_samples", &Trajectory::from_samples, py::arg("times"), py::arg("points"),
                  py::arg("interpolation") = Interpolation::kLinear,
                  "times (K,) s strictly increasing, points (K, 2) m, K >= 2.")
      .def_static("spiral", &Trajectory::spiral, py::arg("options") = defaults)
      .def("position", &Trajectory::position, py::arg("time"))
      .def("velocity", &Trajectory::velocity, py::arg("time"))
      .def(
          "positions",
          [](const Trajectory& self, const Eigen::VectorXd& times) {
            Eigen::Matrix<double, Eigen::Dynamic, 2> out(times.size(), 2);
            for (Eigen::Index k = 0; k < times.size(); ++k) out.row(k) = self.position(times[k]);
            return out;
          },
          py::arg("times"), "p*(t) at many times: shape (T, 2).")
      .def_property_readonly("times", &Trajectory::times)
      .def_property_readonly("points", &Trajectory::points)
      .def_property_readonly("interpolation", &Trajectory::interpolation)
      .def_property_readonly("start_time", &Trajectory::start_time)
      .def_property_readonly("end_time", &Trajectory::end_time);
}

}  // namespace phrod::bindings
