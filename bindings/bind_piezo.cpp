// Python bindings of piezo.hpp and ida_pbc.hpp (the actuator and its controller law).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include "bindings.hpp"
#include "phrod/actuator/piezo.hpp"
#include "phrod/control/ida_pbc.hpp"

namespace py = pybind11;

namespace phrod::bindings {

void bind_piezo(py::module_& module) {
  py::class_<PiezoTube>(module, "PiezoTube",
                        "PT230.94 tube, both lateral axes, as a port-Hamiltonian "
                        "mass-spring-damper (thesis eq. 36-41).")
      .def(py::init<const PiezoParams&>(), py::arg("params") = PiezoParams{})
      .def_property_readonly("params", &PiezoTube::params)
      .def("energy", &PiezoTube::energy, py::arg("position"), py::arg("momentum"),
           "H_pzt = K|p|^2/2 + |m|^2/(2M), J (eq. 38 corrected).")
      .def("velocity", &PiezoTube::velocity, py::arg("momentum"), "m/M, m/s (eq. 40).")
      .def("force_from_voltage", &PiezoTube::force_from_voltage, py::arg("voltage"), "N.")
      .def("voltage_from_force", &PiezoTube::voltage_from_force, py::arg("force"), "V.")
      .def(
          "derivative",
          [](const PiezoTube& self, const Eigen::Vector2d& position,
             const Eigen::Vector2d& momentum, const Eigen::Vector2d& actuator_force,
             const Eigen::Vector2d& rod_force) {
            Eigen::Vector2d position_rate, momentum_rate;
            self.derivative(position, momentum, actuator_force, rod_force, position_rate,
                            momentum_rate);
            return py::make_tuple(position_rate, momentum_rate);
          },
          py::arg("position"), py::arg("momentum"), py::arg("actuator_force"), py::arg("rod_force"),
          "Eq. (41): (dp/dt, dm/dt).")
      .def("state_matrix", &PiezoTube::state_matrix, "One axis: [[0, 1/M], [-K, -b/M]].")
      .def(
          "voltage_response", &PiezoTube::voltage_response, py::arg("times"), py::arg("voltage"),
          "Exact zero-order-hold response of one free axis from rest: positions (m) at times (s).");

  py::class_<IdaPbcController>(module, "IdaPbcController",
                               "IDA-PBC boundary controller of thesis eq. (61), per axis.")
      .def(py::init<const PiezoParams&, const ControllerParams&>(),
           py::arg("piezo") = PiezoParams{}, py::arg("gains") = ControllerParams{})
      .def_property_readonly("piezo", &IdaPbcController::piezo)
      .def_property("gains", &IdaPbcController::gains, &IdaPbcController::set_gains)
      .def("force", &IdaPbcController::force, py::arg("tip_position"), py::arg("target"),
           py::arg("actuator_position"), py::arg("actuator_velocity"),
           "beta = Kt (p* - p) + K p_pzt + (b - bt) q_pzt, N (eq. 61).")
      .def("voltage", &IdaPbcController::voltage, py::arg("tip_position"), py::arg("target"),
           py::arg("actuator_position"), py::arg("actuator_velocity"), "V = force_factor * beta.")
      .def("desired_hamiltonian", &IdaPbcController::desired_hamiltonian, py::arg("rod_energy"),
           py::arg("actuator_momentum"), py::arg("tip_position"), py::arg("target"),
           "H_d of eq. (58), J.");
}

}  // namespace phrod::bindings
