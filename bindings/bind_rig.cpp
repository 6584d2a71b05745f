// Python bindings of the embedded controller, the hardware shim's log and the simulated rig.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "bindings.hpp"
#include "phrod/control/embedded_controller.hpp"
#include "phrod/rig/fiber_plant.hpp"
#include "phrod/rig/hardware_shim.hpp"
#include "phrod/rig/simulated_rig.hpp"

namespace py = pybind11;

namespace phrod::bindings {
namespace {

RigRunOptions rig_options(double duration, const EmbeddedControllerConfig& controller,
                          const SensorModel& tip_sensor, const SensorModel& actuator_sensor,
                          const AmplifierModel& amplifier, const Disturbance& disturbance,
                          const std::string& log_path, int axis) {
  RigRunOptions options;
  options.duration = duration;
  options.controller = controller;
  options.tip_sensor = tip_sensor;
  options.actuator_sensor = actuator_sensor;
  options.amplifier = amplifier;
  options.disturbance = disturbance;
  options.log_path = log_path;
  options.axis = axis;
  return options;
}

EmbeddedControllerConfig checked(const EmbeddedControllerConfig& config) {
  const char* problem = EmbeddedController::check(config);
  if (problem[0] != '\0') throw std::invalid_argument(problem);
  return config;
}

}  // namespace

void bind_rig(py::module_& module) {
  py::enum_<EmbeddedLaw>(module, "EmbeddedLaw")
      .value("IDA_PBC", EmbeddedLaw::kIdaPbc, "eq. (61) with the tip position")
      .value("COLLOCATED", EmbeddedLaw::kCollocated, "eq. (61) with p_pzt")
      .value("OBSERVER", EmbeddedLaw::kObserver, "collocated + observer-based modal damping");

  py::class_<EmbeddedControllerConfig>(module, "EmbeddedControllerConfig",
                                       "One axis of the embedded IDA-PBC controller (SI).")
      .def(py::init([](py::kwargs kwargs) {
             EmbeddedControllerConfig config;
             py::object self = py::cast(&config, py::return_value_policy::reference);
             for (auto item : kwargs) {
               const std::string name = py::str(item.first);
               if (!py::hasattr(self, name.c_str())) {
                 throw std::invalid_argument("EmbeddedControllerConfig has no field '" + name +
                                             "'");
               }
               self.attr(name.c_str()) = item.second;
             }
             return checked(config);
           }),
           "Keyword arguments: any field; defaults: Table 7 tube, §6.3 gains, 10 kHz.")
      .def_readwrite("sample_period", &EmbeddedControllerConfig::sample_period)
      .def_readwrite("stiffness", &EmbeddedControllerConfig::stiffness)
      .def_readwrite("damping", &EmbeddedControllerConfig::damping)
      .def_readwrite("force_factor", &EmbeddedControllerConfig::force_factor)
      .def_readwrite("Kt", &EmbeddedControllerConfig::Kt)
      .def_readwrite("bt", &EmbeddedControllerConfig::bt)
      .def_readwrite("velocity_cutoff_hz", &EmbeddedControllerConfig::velocity_cutoff_hz)
      .def_readwrite("voltage_min", &EmbeddedControllerConfig::voltage_min)
      .def_readwrite("voltage_max", &EmbeddedControllerConfig::voltage_max)
      .def_readwrite("amplifier_gain", &EmbeddedControllerConfig::amplifier_gain)
      .def_readwrite("sensor_min", &EmbeddedControllerConfig::sensor_min)
      .def_readwrite("sensor_max", &EmbeddedControllerConfig::sensor_max)
      .def_readwrite("max_stale_steps", &EmbeddedControllerConfig::max_stale_steps)
      .def_readwrite("bumpless_time_constant", &EmbeddedControllerConfig::bumpless_time_constant)
      .def_readwrite("safe_voltage", &EmbeddedControllerConfig::safe_voltage)
      .def_readwrite("law", &EmbeddedControllerConfig::law)
      .def_readwrite("bumpless_threshold", &EmbeddedControllerConfig::bumpless_threshold)
      .def_readwrite("modal_gain", &EmbeddedControllerConfig::modal_gain)
      .def_readwrite("force_noise", &EmbeddedControllerConfig::force_noise)
      .def_readwrite("mode_noise", &EmbeddedControllerConfig::mode_noise)
      .def_readwrite("sensor_noise", &EmbeddedControllerConfig::sensor_noise)
      .def_readwrite("latency_periods", &EmbeddedControllerConfig::latency_periods)
      .def_property(
          "model", [](const EmbeddedControllerConfig& c) { return reduced_model(c); },
          [](EmbeddedControllerConfig& c, const ReducedModel& model) {
            set_reduced_model(c, model);
          },
          "The observer's reduced model (model_a, model_b).");

  py::class_<EmbeddedController>(module, "EmbeddedController")
      .def(py::init([](const EmbeddedControllerConfig& config) {
             return EmbeddedController(checked(config));
           }),
           py::arg("config") = EmbeddedControllerConfig{})
      .def(
          "step",
          [](EmbeddedController& self, double tip, std::uint32_t tip_sequence, double actuator,
             std::uint32_t actuator_sequence) {
            const EmbeddedOutput out = self.step(PositionSample{tip, tip_sequence},
                                                 PositionSample{actuator, actuator_sequence});
            py::dict result;
            result["voltage"] = out.voltage;
            result["command"] = out.command;
            result["force"] = out.force;
            result["actuator_velocity"] = out.actuator_velocity;
            result["status"] = out.status;
            return result;
          },
          py::arg("tip"), py::arg("tip_sequence"), py::arg("actuator"),
          py::arg("actuator_sequence"))
      .def("set_gains", &EmbeddedController::set_gains, py::arg("Kt"), py::arg("bt"))
      .def("set_target", &EmbeddedController::set_target, py::arg("target"))
      .def("reset", &EmbeddedController::reset)
      .def_property_readonly("config", &EmbeddedController::config)
      .def_property_readonly("latched_faults", &EmbeddedController::latched_faults)
      .def_property_readonly("estimate", &EmbeddedController::estimate)
      .def_property_readonly("observer_gain", [](const EmbeddedController& self) {
        return Eigen::MatrixXd(self.observer_gain());
      })
      .def_property_readonly("discrete_model", [](const EmbeddedController& self) {
        const DiscreteReducedModel d = self.discrete_model();
        return py::make_tuple(Eigen::MatrixXd(d.Ad), Eigen::VectorXd(d.Bd));
      });

  py::class_<SensorModel>(module, "SensorModel", "Laser sensor: noise, resolution, latency.")
      .def(py::init([](double noise_std, double quantum, int latency_periods, double range_min,
                       double range_max, std::uint32_t seed) {
             SensorModel model{noise_std, quantum, latency_periods, range_min, range_max, seed};
             model.validate();
             return model;
           }),
           py::kw_only(), py::arg("noise_std") = 20e-9, py::arg("quantum") = 10e-9,
           py::arg("latency_periods") = 1, py::arg("range_min") = -200e-6,
           py::arg("range_max") = 200e-6, py::arg("seed") = 1)
      .def_readwrite("noise_std", &SensorModel::noise_std)
      .def_readwrite("quantum", &SensorModel::quantum)
      .def_readwrite("latency_periods", &SensorModel::latency_periods)
      .def_readwrite("seed", &SensorModel::seed);

  py::class_<AmplifierModel>(module, "AmplifierModel", "A400DI amplifier: gain and limits.")
      .def(py::init([](double gain, double output_min, double output_max) {
             AmplifierModel model{gain, output_min, output_max};
             model.validate();
             return model;
           }),
           py::kw_only(), py::arg("gain") = 20.0, py::arg("output_min") = -200.0,
           py::arg("output_max") = 200.0);

  py::class_<Disturbance>(module, "Disturbance", "A constant tip force over an interval.")
      .def(py::init([](double start, double duration, double force) {
             return Disturbance{start, duration, force};
           }),
           py::kw_only(), py::arg("start") = 0.0, py::arg("duration") = 0.0,
           py::arg("force") = 0.0);

  py::class_<LoopStatistics>(module, "LoopStatistics")
      .def_readonly("ticks", &LoopStatistics::ticks)
      .def_readonly("overruns", &LoopStatistics::overruns)
      .def_readonly("max_lateness", &LoopStatistics::max_lateness)
      .def_readonly("mean_lateness", &LoopStatistics::mean_lateness)
      .def_readonly("status_union", &LoopStatistics::status_union);

  module.def(
      "read_sample_log",
      [](const std::string& path) {
        const std::vector<LogRecord> records = SampleLog::read(path);
        const py::ssize_t count = static_cast<py::ssize_t>(records.size());
        py::array_t<double> time(count), tip(count), actuator(count), target(count),
            voltage(count), command(count), lateness(count);
        py::array_t<std::uint32_t> status(count);
        for (py::ssize_t k = 0; k < count; ++k) {
          const LogRecord& r = records[static_cast<size_t>(k)];
          time.mutable_at(k) = r.time;
          tip.mutable_at(k) = r.tip;
          actuator.mutable_at(k) = r.actuator;
          target.mutable_at(k) = r.target;
          voltage.mutable_at(k) = r.voltage;
          command.mutable_at(k) = r.command;
          lateness.mutable_at(k) = r.lateness;
          status.mutable_at(k) = r.status;
        }
        py::dict log;
        log["t_s"] = time;
        log["tip_m"] = tip;
        log["actuator_m"] = actuator;
        log["target_m"] = target;
        log["voltage_V"] = voltage;
        log["command_V"] = command;
        log["lateness_s"] = lateness;
        log["status"] = status;
        return log;
      },
      py::arg("path"), "A sample log as arrays (a torn last record is skipped).");

  module.def(
      "run_rigid_fiber_rig",
      [](const PiezoParams& piezo, const Trajectory& target, double duration,
         const EmbeddedControllerConfig& controller, const SensorModel& tip_sensor,
         const SensorModel& actuator_sensor, const AmplifierModel& amplifier,
         const Disturbance& disturbance, const std::string& log_path, int axis) {
        RigidFiberPlant plant(piezo);
        const RigRunOptions options = rig_options(duration, controller, tip_sensor,
                                                  actuator_sensor, amplifier, disturbance,
                                                  log_path, axis);
        py::gil_scoped_release release;
        return run_simulated_rig(plant, target, options);
      },
      py::kw_only(), py::arg("piezo") = PiezoParams{}, py::arg("target"),
      py::arg("duration"), py::arg("controller") = EmbeddedControllerConfig{},
      py::arg("tip_sensor") = SensorModel{}, py::arg("actuator_sensor") = SensorModel{},
      py::arg("amplifier") = AmplifierModel{}, py::arg("disturbance") = Disturbance{},
      py::arg("log_path"), py::arg("axis") = 0,
      "The embedded controller on a simulated rig with a rigid fibre (tip = tube).");

  module.def(
      "run_fiber_rig",
      [](const RodParams& rod, const PiezoParams& piezo, const Trajectory& target,
         double duration, const EmbeddedControllerConfig& controller,
         const SensorModel& tip_sensor, const SensorModel& actuator_sensor,
         const AmplifierModel& amplifier, const Disturbance& disturbance,
         const std::string& log_path, int elements) {
        FiberRigPlant plant(rod, piezo, elements, controller.sample_period);
        const RigRunOptions options = rig_options(duration, controller, tip_sensor,
                                                  actuator_sensor, amplifier, disturbance,
                                                  log_path, 0);
        py::gil_scoped_release release;
        return run_simulated_rig(plant, target, options);
      },
      py::kw_only(), py::arg("rod") = RodParams::fiber(), py::arg("piezo") = PiezoParams{},
      py::arg("target"), py::arg("duration"), py::arg("controller") = EmbeddedControllerConfig{},
      py::arg("tip_sensor") = SensorModel{}, py::arg("actuator_sensor") = SensorModel{},
      py::arg("amplifier") = AmplifierModel{}, py::arg("disturbance") = Disturbance{},
      py::arg("log_path"), py::arg("elements") = 20,
      "The embedded controller on a simulated rig around the port-Hamiltonian fibre on the "
      "tube (x axis), integrated by the implicit midpoint rule between ticks.");
}

}  // namespace phrod::bindings
