// Python bindings of the embedded controller, the hardware shim's log and the simulated rig.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <memory>

#include "bindings.hpp"
#include "phrod/control/embedded_controller.hpp"
#include "phrod/control/embedded_linearization.hpp"
#include "phrod/rig/fiber_plant.hpp"
#include "phrod/rig/hardware_shim.hpp"
#include "phrod/rig/simulated_rig.hpp"

namespace py = pybind11;

namespace phrod::bindings {
namespace {

RigRunOptions rig_options(double duration, const EmbeddedControllerConfig& controller,
                          const SensorModel& tip_sensor, const SensorModel& actuator_sensor,
                          const AmplifierModel& amplifier, const TubeNonlinearityParams& tube,
                          const Disturbance& disturbance, const std::string& log_path, int axis,
                          long long log_max_bytes, long long log_failure_after_bytes) {
  RigRunOptions options;
  options.log_max_bytes = log_max_bytes;
  options.log_failure_after_bytes = log_failure_after_bytes;
  options.tube = tube;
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

  py::class_<EmbeddedControllerConfig> config(module, "EmbeddedControllerConfig",
                                              "One axis of the embedded IDA-PBC controller (SI).");
  ValidatedFields<EmbeddedControllerConfig> config_fields(
      config, [](const EmbeddedControllerConfig& c) { checked(c); });
  config_fields.field("sample_period", &EmbeddedControllerConfig::sample_period)
      .field("stiffness", &EmbeddedControllerConfig::stiffness)
      .field("damping", &EmbeddedControllerConfig::damping)
      .field("force_factor", &EmbeddedControllerConfig::force_factor)
      .field("Kt", &EmbeddedControllerConfig::Kt)
      .field("bt", &EmbeddedControllerConfig::bt)
      .field("velocity_cutoff_hz", &EmbeddedControllerConfig::velocity_cutoff_hz)
      .field("voltage_min", &EmbeddedControllerConfig::voltage_min)
      .field("voltage_max", &EmbeddedControllerConfig::voltage_max)
      .field("amplifier_gain", &EmbeddedControllerConfig::amplifier_gain)
      .field("sensor_min", &EmbeddedControllerConfig::sensor_min)
      .field("sensor_max", &EmbeddedControllerConfig::sensor_max)
      .field("max_stale_steps", &EmbeddedControllerConfig::max_stale_steps)
      .field("max_frozen_steps", &EmbeddedControllerConfig::max_frozen_steps,
             "Fresh samples of exactly equal value before a frozen-sensor fault (0: off).")
      .field("bumpless_time_constant", &EmbeddedControllerConfig::bumpless_time_constant)
      .field("safe_voltage", &EmbeddedControllerConfig::safe_voltage)
      .field("law", &EmbeddedControllerConfig::law)
      .field("bumpless_threshold", &EmbeddedControllerConfig::bumpless_threshold)
      .field("modal_gain", &EmbeddedControllerConfig::modal_gain)
      .field("force_noise", &EmbeddedControllerConfig::force_noise)
      .field("mode_noise", &EmbeddedControllerConfig::mode_noise)
      .field("sensor_noise", &EmbeddedControllerConfig::sensor_noise)
      .field("latency_periods", &EmbeddedControllerConfig::latency_periods)
      .field("compensation", &EmbeddedControllerConfig::compensation,
             "The tube map the controller compensates (TubeNonlinearityParams; identity: none).")
      .property<ReducedModel>(
          "model", [](const EmbeddedControllerConfig& c) { return reduced_model(c); },
          [](EmbeddedControllerConfig& c, const ReducedModel& model) {
            set_reduced_model(c, model);
          },
          "The observer's reduced model (model_a, model_b).");
  config.def(py::init([config_fields](py::kwargs kwargs) {
               return config_fields.from_kwargs(kwargs, "EmbeddedControllerConfig");
             }),
             "Keyword arguments: any field (assigned in any order, then validated once); "
             "defaults: the C++ EmbeddedControllerConfig{} (Table 7 tube, §6.3 gains, 10 kHz). "
             "Every later assignment is validated too (ValueError, the config unchanged): set "
             "the observer's model before law = OBSERVER.");

  module.def(
      "linearize_embedded_step",
      [](const EmbeddedControllerConfig& config) {
        const EmbeddedStepMatrices matrices = linearize_embedded_step(config);
        return py::make_tuple(matrices.A, matrices.B, matrices.C, matrices.D);
      },
      py::arg("config"),
      "The embedded step of one axis as (A, B, C, D): c[k+1] = A c[k] + B m[k], "
      "beta[k] = C c[k] + D m[k], m = (p_pzt, p_tip) as sampled, the setpoint at 0, away from "
      "the clamp and the faults; read off the C++ step (embedded_linearization.hpp).");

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
      .def_property_readonly("observer_gain",
                             [](const EmbeddedController& self) {
                               return Eigen::MatrixXd(self.observer_gain());
                             })
      .def_property_readonly("discrete_model", [](const EmbeddedController& self) {
        const DiscreteReducedModel d = self.discrete_model();
        return py::make_tuple(Eigen::MatrixXd(d.Ad), Eigen::VectorXd(d.Bd));
      });

  // The status bits of a step, by name, and the mask of every fault (EmbeddedStatus).
  py::dict status_bits;
  status_bits["saturated"] = static_cast<std::uint32_t>(kStatusSaturated);
  status_bits["nonfinite_sample"] = static_cast<std::uint32_t>(kFaultNonFiniteSample);
  status_bits["sample_out_of_range"] = static_cast<std::uint32_t>(kFaultSampleOutOfRange);
  status_bits["stale_sample"] = static_cast<std::uint32_t>(kFaultStaleSample);
  status_bits["latched"] = static_cast<std::uint32_t>(kFaultLatched);
  status_bits["frozen_sample"] = static_cast<std::uint32_t>(kFaultFrozenSample);
  status_bits["actuator"] = static_cast<std::uint32_t>(kFaultActuator);
  status_bits["log_write"] = static_cast<std::uint32_t>(kFaultLogWrite);
  status_bits["nonfinite_force"] = static_cast<std::uint32_t>(kFaultNonFiniteForce);
  module.attr("STATUS_BITS") = status_bits;
  module.attr("FAULT_MASK") = static_cast<std::uint32_t>(kFaultMask);

  py::enum_<SensorFaultKind>(module, "SensorFaultKind")
      .value("NONE", SensorFaultKind::kNone)
      .value("DROPOUT", SensorFaultKind::kDropout, "conversions flagged invalid")
      .value("FROZEN", SensorFaultKind::kFrozen, "value and sequence number held")
      .value("STUCK", SensorFaultKind::kStuck, "value held, sequence number advancing")
      .value("SATURATED", SensorFaultKind::kSaturated, "value clipped at +-level")
      .value("LATENCY_SPIKE", SensorFaultKind::kLatencySpike, "latency + extra_latency_periods");
  py::class_<SensorFault> sensor_fault(module, "SensorFault",
                                       "A fault injected into a simulated sensor over a window.");
  const SensorFault fault_defaults;
  sensor_fault.def(py::init([](SensorFaultKind kind, double start, double duration, double level,
                               int extra_latency_periods) {
                     SensorFault fault{kind, start, duration, level, extra_latency_periods};
                     fault.validate();
                     return fault;
                   }),
                   py::kw_only(), py::arg("kind") = fault_defaults.kind,
                   py::arg("start") = fault_defaults.start,
                   py::arg("duration") = fault_defaults.duration,
                   py::arg("level") = fault_defaults.level,
                   py::arg("extra_latency_periods") = fault_defaults.extra_latency_periods);
  ValidatedFields<SensorFault>(sensor_fault)
      .field("kind", &SensorFault::kind)
      .field("start", &SensorFault::start, "s.")
      .field("duration", &SensorFault::duration, "s (0: none).")
      .field("level", &SensorFault::level, "SATURATED: clipping level, m.")
      .field("extra_latency_periods", &SensorFault::extra_latency_periods, "LATENCY_SPIKE: 1..15.");

  py::class_<SensorModel> sensor(module, "SensorModel",
                                 "Laser sensor: noise, resolution, latency.");
  const SensorModel sensor_defaults;
  sensor.def(py::init([](double noise_std, double quantum, int latency_periods, double range_min,
                         double range_max, std::uint32_t seed, const SensorFault& fault) {
               SensorModel model{noise_std, quantum, latency_periods, range_min, range_max,
                                 seed,      fault};
               model.validate();
               return model;
             }),
             py::kw_only(), py::arg("noise_std") = sensor_defaults.noise_std,
             py::arg("quantum") = sensor_defaults.quantum,
             py::arg("latency_periods") = sensor_defaults.latency_periods,
             py::arg("range_min") = sensor_defaults.range_min,
             py::arg("range_max") = sensor_defaults.range_max,
             py::arg("seed") = sensor_defaults.seed, py::arg("fault") = SensorFault{});
  ValidatedFields<SensorModel>(sensor)
      .field("noise_std", &SensorModel::noise_std, "White noise, m.")
      .field("quantum", &SensorModel::quantum, "Resolution, m (0: none).")
      .field("latency_periods", &SensorModel::latency_periods, "Whole sample periods, 0..15.")
      .field("range_min", &SensorModel::range_min, "m.")
      .field("range_max", &SensorModel::range_max, "m.")
      .field("seed", &SensorModel::seed)
      .field("fault", &SensorModel::fault, "Injected fault (SensorFault; none by default).");

  py::class_<AmplifierModel> amplifier(module, "AmplifierModel",
                                       "A400DI amplifier: gain and limits.");
  const AmplifierModel amplifier_defaults;
  amplifier.def(py::init([](double gain, double output_min, double output_max, double bandwidth,
                            double slew_rate, double fault_start, double fault_duration,
                            double fault_limit, bool overload_indicator) {
                  AmplifierModel model{gain,           output_min,  output_max,
                                       bandwidth,      slew_rate,   fault_start,
                                       fault_duration, fault_limit, overload_indicator};
                  model.validate();
                  return model;
                }),
                py::kw_only(), py::arg("gain") = amplifier_defaults.gain,
                py::arg("output_min") = amplifier_defaults.output_min,
                py::arg("output_max") = amplifier_defaults.output_max,
                py::arg("bandwidth") = amplifier_defaults.bandwidth,
                py::arg("slew_rate") = amplifier_defaults.slew_rate,
                py::arg("fault_start") = amplifier_defaults.fault_start,
                py::arg("fault_duration") = amplifier_defaults.fault_duration,
                py::arg("fault_limit") = amplifier_defaults.fault_limit,
                py::arg("overload_indicator") = amplifier_defaults.overload_indicator);
  ValidatedFields<AmplifierModel>(amplifier)
      .field("gain", &AmplifierModel::gain)
      .field("output_min", &AmplifierModel::output_min, "V.")
      .field("output_max", &AmplifierModel::output_max, "V.")
      .field("bandwidth", &AmplifierModel::bandwidth, "First-order bandwidth, Hz (inf: none).")
      .field("slew_rate", &AmplifierModel::slew_rate, "Slew-rate limit, V/s (inf: none).")
      .field("fault_start", &AmplifierModel::fault_start, "Injected saturation from, s.")
      .field("fault_duration", &AmplifierModel::fault_duration, "Its duration, s (0: none).")
      .field("fault_limit", &AmplifierModel::fault_limit, "The output saturates at +-this, V.")
      .field("overload_indicator", &AmplifierModel::overload_indicator,
             "The amplifier reports an overload to the loop (which then goes safe).");

  // Disturbance has no validate() and no bound fields: only its constructor.
  const Disturbance disturbance_defaults;
  py::class_<Disturbance>(module, "Disturbance", "A constant tip force over an interval.")
      .def(py::init([](double start, double duration, double force) {
             return Disturbance{start, duration, force};
           }),
           py::kw_only(), py::arg("start") = disturbance_defaults.start,
           py::arg("duration") = disturbance_defaults.duration,
           py::arg("force") = disturbance_defaults.force);

  py::class_<LoopStatistics>(module, "LoopStatistics")
      .def_readonly("ticks", &LoopStatistics::ticks)
      .def_readonly("overruns", &LoopStatistics::overruns)
      .def_readonly("max_lateness", &LoopStatistics::max_lateness)
      .def_readonly("mean_lateness", &LoopStatistics::mean_lateness)
      .def_readonly("status_union", &LoopStatistics::status_union)
      .def_readonly("log_records", &LoopStatistics::log_records)
      .def_readonly("log_dropped", &LoopStatistics::log_dropped)
      .def_readonly("log_error", &LoopStatistics::log_error);

  module.def(
      "read_sample_log",
      [](const std::string& path) {
        const std::vector<LogRecord> records = SampleLog::read(path);
        const py::ssize_t count = static_cast<py::ssize_t>(records.size());
        py::array_t<double> time(count), tip(count), actuator(count), target(count), voltage(count),
            command(count), lateness(count);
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

  const RigRunOptions run_defaults;
  module.def(
      "run_rigid_fiber_rig",
      [](const PiezoParams& piezo, const Trajectory& target, double duration,
         const EmbeddedControllerConfig& controller, const SensorModel& tip_sensor,
         const SensorModel& actuator_sensor, const AmplifierModel& amplifier,
         const TubeNonlinearityParams& tube, const Disturbance& disturbance,
         const std::string& log_path, int axis, long long log_max_bytes,
         long long log_failure_after_bytes) {
        RigidFiberPlant plant(piezo);
        const RigRunOptions options =
            rig_options(duration, controller, tip_sensor, actuator_sensor, amplifier, tube,
                        disturbance, log_path, axis, log_max_bytes, log_failure_after_bytes);
        Interruptible interruptible;  // Ctrl-C polled every tick; the GIL released
        return run_simulated_rig(plant, target, options);
      },
      py::kw_only(), py::arg("piezo") = PiezoParams{}, py::arg("target"), py::arg("duration"),
      py::arg("controller") = EmbeddedControllerConfig{}, py::arg("tip_sensor") = SensorModel{},
      py::arg("actuator_sensor") = SensorModel{}, py::arg("amplifier") = AmplifierModel{},
      py::arg("tube") = TubeNonlinearityParams{}, py::arg("disturbance") = Disturbance{},
      py::arg("log_path"), py::arg("axis") = run_defaults.axis,
      py::arg("log_max_bytes") = run_defaults.log_max_bytes,
      py::arg("log_failure_after_bytes") = run_defaults.log_failure_after_bytes,
      "The embedded controller on a simulated rig with a rigid fibre (tip = tube). "
      "log_max_bytes caps the log; log_failure_after_bytes >= 0 injects a write failure.");

  module.def(
      "run_fiber_rig",
      [](const RodParams& rod, const PiezoParams& piezo, const Trajectory& target, double duration,
         const EmbeddedControllerConfig& controller, const SensorModel& tip_sensor,
         const SensorModel& actuator_sensor, const AmplifierModel& amplifier,
         const TubeNonlinearityParams& tube, const Disturbance& disturbance,
         const std::string& log_path, int elements, long long log_max_bytes,
         long long log_failure_after_bytes, int axis) {
        FiberRigPlant plant(rod, piezo, elements, controller.sample_period);
        const RigRunOptions options =
            rig_options(duration, controller, tip_sensor, actuator_sensor, amplifier, tube,
                        disturbance, log_path, axis, log_max_bytes, log_failure_after_bytes);
        Interruptible interruptible;  // Ctrl-C polled every tick; the GIL released
        return run_simulated_rig(plant, target, options);
      },
      py::kw_only(), py::arg("rod") = RodParams::fiber(), py::arg("piezo") = PiezoParams{},
      py::arg("target"), py::arg("duration"), py::arg("controller") = EmbeddedControllerConfig{},
      py::arg("tip_sensor") = SensorModel{}, py::arg("actuator_sensor") = SensorModel{},
      py::arg("amplifier") = AmplifierModel{}, py::arg("tube") = TubeNonlinearityParams{},
      py::arg("disturbance") = Disturbance{}, py::arg("log_path"), py::arg("elements") = 20,
      py::arg("log_max_bytes") = run_defaults.log_max_bytes,
      py::arg("log_failure_after_bytes") = run_defaults.log_failure_after_bytes,
      py::arg("axis") = run_defaults.axis,
      "The embedded controller on a simulated rig around the port-Hamiltonian fibre on the "
      "tube, integrated by the implicit midpoint rule between ticks. axis: the trajectory's "
      "component followed (0 x, 1 y), the plant the same for both (the axes decouple).");

  module.def(
      "run_open_loop_rig",
      [](const std::string& plant_kind, const PiezoParams& piezo, const RodParams& rod,
         int elements, const Eigen::VectorXd& commands, double sample_period,
         const SensorModel& tip_sensor, const SensorModel& actuator_sensor,
         const AmplifierModel& amplifier, const TubeNonlinearityParams& tube) {
        std::unique_ptr<RigPlant> plant;
        if (plant_kind == "rigid") {
          plant = std::make_unique<RigidFiberPlant>(piezo);
        } else if (plant_kind == "fiber") {
          plant = std::make_unique<FiberRigPlant>(rod, piezo, elements, sample_period);
        } else {
          throw std::invalid_argument("plant = '" + plant_kind +
                                      "' is invalid: use 'rigid' or 'fiber'");
        }
        OpenLoopRecord record;
        {
          Interruptible interruptible;  // Ctrl-C polled every tick; the GIL released
          record = run_open_loop_rig(*plant, commands, sample_period, tip_sensor, actuator_sensor,
                                     amplifier, tube);
        }
        py::dict out;
        out["t_s"] = record.time;
        out["tip_m"] = record.tip;
        out["actuator_m"] = record.actuator;
        out["voltage_V"] = record.voltage;
        out["effective_voltage_V"] = record.effective_voltage;
        out["hysteresis_dissipation_V2"] = record.hysteresis_dissipation;
        return out;
      },
      py::kw_only(), py::arg("plant") = "rigid", py::arg("piezo") = PiezoParams{},
      py::arg("rod") = RodParams::fiber(), py::arg("elements") = 20, py::arg("commands"),
      py::arg("sample_period") = 1e-4, py::arg("tip_sensor") = SensorModel{},
      py::arg("actuator_sensor") = SensorModel{}, py::arg("amplifier") = AmplifierModel{},
      py::arg("tube") = TubeNonlinearityParams{},
      "The rig driven open loop: one amplifier command per period (held), the sensors read "
      "before each write. Returns the samples as arrays (invalid readings NaN).");
}

}  // namespace phrod::bindings
