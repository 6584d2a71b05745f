// Python bindings of the x-y coupling (control/axis_coupling.hpp), the two-axis embedded
// controller (control/two_axis_controller.hpp) and the two-axis simulated rig
// (rig/two_axis_rig.hpp).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <memory>
#include <vector>

#include "bindings.hpp"
#include "phrod/control/axis_coupling.hpp"
#include "phrod/control/two_axis_controller.hpp"
#include "phrod/rig/fiber_plant.hpp"
#include "phrod/rig/two_axis_rig.hpp"

namespace py = pybind11;

namespace phrod::bindings {
namespace {

template <typename T>
py::array_t<T> as_array(const std::vector<T>& values) {
  py::array_t<T> out(static_cast<py::ssize_t>(values.size()));
  for (size_t k = 0; k < values.size(); ++k)
    out.mutable_at(static_cast<py::ssize_t>(k)) = values[k];
  return out;
}

// One rig plant per bending direction, of the kind the caller names ('fiber' or 'rigid').
std::array<std::unique_ptr<RigPlant>, 2> bending_planes(const std::string& plant_kind,
                                                        const RodParams& rod,
                                                        const PiezoParams& piezo, int elements,
                                                        double sample_period) {
  std::array<std::unique_ptr<RigPlant>, 2> planes;
  for (auto& plane : planes) {
    if (plant_kind == "fiber") {
      plane = std::make_unique<FiberRigPlant>(rod, piezo, elements, sample_period);
    } else if (plant_kind == "rigid") {
      plane = std::make_unique<RigidFiberPlant>(piezo);
    } else {
      throw std::invalid_argument("plant = '" + plant_kind +
                                  "' is invalid: use 'fiber' or 'rigid'");
    }
  }
  return planes;
}

py::dict record_dict(const TwoAxisRigRecord& record) {
  py::dict out;
  out["t_s"] = as_array(record.time);
  const char* axes[2] = {"x", "y"};
  for (int i = 0; i < 2; ++i) {
    const std::string a = axes[i];
    out[py::str("target_" + a + "_m")] = as_array(record.target[i]);
    out[py::str("tip_" + a + "_m")] = as_array(record.tip[i]);
    out[py::str("actuator_" + a + "_m")] = as_array(record.actuator[i]);
    out[py::str("true_tip_" + a + "_m")] = as_array(record.true_tip[i]);
    out[py::str("voltage_" + a + "_V")] = as_array(record.voltage[i]);
    out[py::str("status_" + a)] = as_array(record.status[i]);
  }
  out["statistics"] = record.statistics;
  return out;
}

}  // namespace

void bind_two_axis_rig(py::module_& module) {
  py::class_<AxisCoupling> coupling(
      module, "AxisCoupling",
      "The tube's x-y coupling: d = R(theta) C diag(g) v (axis gains g, coupling C, sensor "
      "rotation theta, rad). The default is the identity (no coupling).");
  coupling.def(py::init([](const Eigen::Vector2d& axis_gains, const Eigen::Matrix2d& matrix,
                           double sensor_rotation) {
                 AxisCoupling value;
                 value.axis_gains = axis_gains;
                 value.coupling = matrix;
                 value.sensor_rotation = sensor_rotation;
                 value.validate();
                 return value;
               }),
               py::kw_only(), py::arg("axis_gains") = Eigen::Vector2d::Ones().eval(),
               py::arg("coupling") = Eigen::Matrix2d::Identity().eval(),
               py::arg("sensor_rotation") = 0.0);
  ValidatedFields<AxisCoupling>(coupling)
      .field("axis_gains", &AxisCoupling::axis_gains, "g_x, g_y > 0.")
      .field("coupling", &AxisCoupling::coupling, "C, 2x2, invertible.")
      .field("sensor_rotation", &AxisCoupling::sensor_rotation, "theta, rad, in [-pi, pi].");
  coupling.def("apply", &AxisCoupling::apply, py::arg("inputs"), "d = R(theta) C diag(g) v.")
      .def("inverse", &AxisCoupling::inverse, py::arg("displacement"),
           "v = diag(1/g) C^-1 R(-theta) d.")
      .def_property_readonly("is_identity",
                             [](const AxisCoupling& self) { return is_identity(self); });

  module.def(
      "run_fiber_rig_xy",
      [](const RodParams& rod, const PiezoParams& piezo, const Trajectory& target, double duration,
         const std::array<EmbeddedControllerConfig, 2>& controllers,
         const std::array<SensorModel, 2>& tip_sensors,
         const std::array<SensorModel, 2>& actuator_sensors,
         const std::array<AmplifierModel, 2>& amplifiers,
         const std::array<TubeNonlinearityParams, 2>& tubes, const AxisCoupling& plant_coupling,
         const AxisCoupling& decoupling, int elements, const std::string& plant_kind) {
        TwoAxisRigOptions options;
        options.duration = duration;
        options.controller = controllers;
        options.tip_sensor = tip_sensors;
        options.actuator_sensor = actuator_sensors;
        options.amplifier = amplifiers;
        options.tube = tubes;
        options.coupling = plant_coupling;
        options.decoupling = decoupling;
        auto planes =
            bending_planes(plant_kind, rod, piezo, elements, controllers[0].sample_period);
        TwoAxisRigRecord record;
        {
          Interruptible interruptible;  // Ctrl-C polled every tick; the GIL released
          record = run_two_axis_rig(*planes[0], *planes[1], target, options);
        }
        return record_dict(record);
      },
      py::kw_only(), py::arg("rod") = RodParams::fiber(), py::arg("piezo") = PiezoParams{},
      py::arg("target"), py::arg("duration"),
      py::arg("controllers") = std::array<EmbeddedControllerConfig, 2>{},
      py::arg("tip_sensors") = std::array<SensorModel, 2>{},
      py::arg("actuator_sensors") = std::array<SensorModel, 2>{},
      py::arg("amplifiers") = std::array<AmplifierModel, 2>{},
      py::arg("tubes") = std::array<TubeNonlinearityParams, 2>{},
      py::arg("coupling") = AxisCoupling{}, py::arg("decoupling") = AxisCoupling{},
      py::arg("elements") = 20, py::arg("plant") = "fiber",
      "The two-axis embedded controller on the coupled two-axis rig (rig/two_axis_rig.hpp): "
      "one plant per bending direction ('fiber' or 'rigid'), the tube's coupling, the "
      "controller's decoupling. Returns the per-period record as arrays (t_s, target_x_m, "
      "tip_x_m, actuator_x_m, true_tip_x_m, voltage_x_V, status_x and the same for y) and "
      "'statistics'.");

  module.def(
      "run_open_loop_rig_xy",
      [](const RodParams& rod, const PiezoParams& piezo,
         const Eigen::Matrix<double, Eigen::Dynamic, 2>& commands, double sample_period,
         const std::array<SensorModel, 2>& tip_sensors,
         const std::array<SensorModel, 2>& actuator_sensors,
         const std::array<AmplifierModel, 2>& amplifiers,
         const std::array<TubeNonlinearityParams, 2>& tubes, const AxisCoupling& plant_coupling,
         int elements, const std::string& plant_kind) {
        TwoAxisRigOptions options;
        options.controller[0].sample_period = sample_period;
        options.tip_sensor = tip_sensors;
        options.actuator_sensor = actuator_sensors;
        options.amplifier = amplifiers;
        options.tube = tubes;
        options.coupling = plant_coupling;
        auto planes = bending_planes(plant_kind, rod, piezo, elements, sample_period);
        TwoAxisRigRecord record;
        {
          Interruptible interruptible;
          record = run_open_loop_two_axis_rig(*planes[0], *planes[1], commands, options);
        }
        return record_dict(record);
      },
      py::kw_only(), py::arg("rod") = RodParams::fiber(), py::arg("piezo") = PiezoParams{},
      py::arg("commands"), py::arg("sample_period") = 1e-4,
      py::arg("tip_sensors") = std::array<SensorModel, 2>{},
      py::arg("actuator_sensors") = std::array<SensorModel, 2>{},
      py::arg("amplifiers") = std::array<AmplifierModel, 2>{},
      py::arg("tubes") = std::array<TubeNonlinearityParams, 2>{},
      py::arg("coupling") = AxisCoupling{}, py::arg("elements") = 20, py::arg("plant") = "rigid",
      "The two-axis rig driven open loop: one row of amplifier commands (x, y) per period, "
      "held; the sensors read before each write. The record as run_fiber_rig_xy's.");
}

}  // namespace phrod::bindings
