#include "phrod/rig/two_axis_rig.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "phrod/control/two_axis_controller.hpp"
#include "phrod/core/interruption.hpp"
#include "phrod/core/validation.hpp"
#include "phrod/rig/coupled_plant.hpp"

namespace phrod {

namespace {

const AxisCoupling& validated_tube_coupling(const AxisCoupling& coupling) {
  try {
    coupling.validate();
  } catch (const std::invalid_argument& error) {
    throw std::invalid_argument(std::string(error.what()) + " (the tube's coupling)");
  }
  return coupling;
}

// The two bending planes behind the tube's coupling, each a simulated rig with its own
// sensors, amplifier and tube, sampled at the controller's period; the y rig converts its
// sensors at the ticks the x rig's clock advances the coupled plant to.
struct CoupledRigs {
  CoupledRigs(RigPlant& bending_x, RigPlant& bending_y, const TwoAxisRigOptions& options)
      : plant(bending_x, bending_y, validated_tube_coupling(options.coupling)),
        view_x(plant, 0),
        view_y(plant, 1),
        rig_x(view_x, options.controller[0].sample_period, options.tip_sensor[0],
              options.actuator_sensor[0], options.amplifier[0], options.tube[0]),
        rig_y(view_y, options.controller[0].sample_period, options.tip_sensor[1],
              options.actuator_sensor[1], options.amplifier[1], options.tube[1]) {
    plant.set_y_rig(&rig_y);
  }

  CoupledPlant plant;
  CoupledPlant::View view_x, view_y;
  SimulatedRig rig_x, rig_y;
};

}  // namespace

TwoAxisRigRecord run_two_axis_rig(RigPlant& bending_x, RigPlant& bending_y,
                                  const Trajectory& target, const TwoAxisRigOptions& options) {
  require_positive("duration", options.duration, "s");
  const char* problem =
      TwoAxisController::check(options.controller[0], options.controller[1], options.decoupling);
  if (problem[0] != '\0') {
    throw std::invalid_argument(std::string(problem) +
                                (std::string(problem).rfind("AxisCoupling", 0) == 0
                                     ? " (the controller's decoupling)"
                                     : ""));
  }
  const double period = options.controller[0].sample_period;
  CoupledRigs coupled(bending_x, bending_y, options);
  const CoupledPlant& plant = coupled.plant;
  SimulatedRig &rig_x = coupled.rig_x, &rig_y = coupled.rig_y;
  SimulatedRig* rigs[2] = {&rig_x, &rig_y};
  TwoAxisController controller(options.controller[0], options.controller[1], options.decoupling);
  const TrajectoryAxisSchedule schedules[2] = {TrajectoryAxisSchedule(target, 0),
                                               TrajectoryAxisSchedule(target, 1)};

  // The tick arithmetic of ControlLoop::run (hardware_shim.cpp), so each axis matches a
  // one-axis run to the bit.
  const long ticks = static_cast<long>(std::floor(options.duration / period + 1e-9));
  TwoAxisRigRecord record;
  record.time.reserve(static_cast<size_t>(ticks));
  for (int i = 0; i < 2; ++i) {
    for (auto* column : {&record.target[i], &record.tip[i], &record.actuator[i],
                         &record.true_tip[i], &record.voltage[i]}) {
      column->reserve(static_cast<size_t>(ticks));
    }
    record.status[i].reserve(static_cast<size_t>(ticks));
  }
  LoopStatistics& statistics = record.statistics;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const auto finish = [&]() {
    for (int i = 0; i < 2; ++i) {
      const EmbeddedControllerConfig& c = controller.axis(i).config();
      rigs[i]->output().write(c.safe_voltage / c.amplifier_gain);
    }
  };
  try {
    const double start = rig_x.clock().now();
    for (long k = 0; k < ticks; ++k) {
      check_interruption();
      const double due = start + static_cast<double>(k) * period;
      rig_x.clock().sleep_until(due);  // advances both bending planes
      rig_y.clock().sleep_until(due);  // converts the y sensors at the same ticks
      const double time = due - start;
      PositionSample tip[2], actuator[2];
      SensorReading tip_reading[2], actuator_reading[2];
      double wanted[2];
      for (int i = 0; i < 2; ++i) {
        tip_reading[i] = rigs[i]->tip_sensor().read();
        actuator_reading[i] = rigs[i]->actuator_sensor().read();
        tip[i] = PositionSample{tip_reading[i].valid ? tip_reading[i].position : nan,
                                tip_reading[i].sequence};
        actuator[i] = PositionSample{actuator_reading[i].valid ? actuator_reading[i].position : nan,
                                     actuator_reading[i].sequence};
        wanted[i] = schedules[i].target(time);
        if (wanted[i] != controller.axis(i).target()) controller.axis(i).set_target(wanted[i]);
      }
      TwoAxisOutput out = controller.step(tip, actuator);
      bool overloaded = false;
      for (int i = 0; i < 2; ++i) {
        rigs[i]->output().write(out.axis[i].command);
        overloaded = overloaded || rigs[i]->output().overloaded();
      }
      if (overloaded) {
        // An amplifier cannot deliver: both axes safe at once.
        for (int i = 0; i < 2; ++i) {
          EmbeddedController& axis = controller.axis(i);
          axis.trip(kFaultActuator);
          const double safe = axis.config().safe_voltage;
          rigs[i]->output().write(safe / axis.config().amplifier_gain);
          out.axis[i].status |= axis.latched_faults();
          out.axis[i].voltage = safe;
          out.axis[i].command = safe / axis.config().amplifier_gain;
        }
      }
      ++statistics.ticks;
      record.time.push_back(time);
      for (int i = 0; i < 2; ++i) {
        statistics.status_union |= out.axis[i].status;
        record.target[i].push_back(wanted[i]);
        record.tip[i].push_back(tip_reading[i].position);
        record.actuator[i].push_back(actuator_reading[i].position);
        record.true_tip[i].push_back(plant.sensed(i, true));
        record.voltage[i].push_back(out.axis[i].voltage);
        record.status[i].push_back(out.axis[i].status);
      }
    }
  } catch (...) {
    finish();
    throw;
  }
  finish();
  return record;
}

TwoAxisRigRecord run_open_loop_two_axis_rig(
    RigPlant& bending_x, RigPlant& bending_y,
    const Eigen::Matrix<double, Eigen::Dynamic, 2>& commands, const TwoAxisRigOptions& options) {
  if (commands.rows() == 0) {
    throw std::invalid_argument(
        "run_open_loop_two_axis_rig commands is empty: give one row (x, y) per period");
  }
  require_finite("run_open_loop_two_axis_rig commands", Eigen::MatrixXd(commands), "V");
  const double period = options.controller[0].sample_period;
  require_positive("sample_period", period, "s");
  CoupledRigs coupled(bending_x, bending_y, options);
  const CoupledPlant& plant = coupled.plant;
  SimulatedRig &rig_x = coupled.rig_x, &rig_y = coupled.rig_y;
  SimulatedRig* rigs[2] = {&rig_x, &rig_y};
  TwoAxisRigRecord record;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (Eigen::Index k = 0; k < commands.rows(); ++k) {
    check_interruption();
    const double tick = static_cast<double>(k) * period;
    rig_x.clock().sleep_until(tick);
    rig_y.clock().sleep_until(tick);
    record.time.push_back(tick);
    for (int i = 0; i < 2; ++i) {
      const SensorReading tip = rigs[i]->tip_sensor().read();
      const SensorReading tube = rigs[i]->actuator_sensor().read();
      record.target[i].push_back(nan);
      record.tip[i].push_back(tip.valid ? tip.position : nan);
      record.actuator[i].push_back(tube.valid ? tube.position : nan);
      record.true_tip[i].push_back(plant.sensed(i, true));
    }
    for (int i = 0; i < 2; ++i) {
      rigs[i]->output().write(commands(k, i));
      record.voltage[i].push_back(rigs[i]->tube_voltage());
      record.status[i].push_back(0);
    }
  }
  record.statistics.ticks = static_cast<long>(commands.rows());
  return record;
}

}  // namespace phrod
