// phrod-rt's observer law (include/phrod/rt/observer_law.hpp, issue 19): its configuration
// refused with the flag, the value and the range; the runner over the simulated plant with the
// observer law against the offline simulated rig with the same configuration (bit for bit, both
// axes); the 4 µm step settles; and the observer's damping of the first bending mode shows
// against the collocated law at the same gains.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "phrod/rig/fiber_plant.hpp"
#include "phrod/rig/simulated_rig.hpp"
#include "phrod/rt/monotonic_clock.hpp"
#include "phrod/rt/observer_law.hpp"
#include "phrod/rt/period_log.hpp"
#include "phrod/rt/realtime_runner.hpp"
#include "phrod/rt/simulated_plant_io.hpp"

namespace phrod::rt {
namespace {

std::string temp_path(const std::string& name) {
  return ::testing::TempDir() + "phrod_rt_observer_" + std::to_string(getpid()) + "_" + name;
}

template <typename Function>
std::string refusal(Function function) {
  try {
    function();
  } catch (const std::invalid_argument& error) {
    return error.what();
  }
  return "(no exception)";
}

// The rows of a PeriodLog file (strtod of %.17g: exact).
std::vector<std::vector<double>> read_rows(const std::string& path) {
  std::ifstream file(path);
  std::string line;
  std::getline(file, line);
  EXPECT_EQ(line, PeriodLog::kHeader);
  std::vector<std::vector<double>> rows;
  while (std::getline(file, line)) {
    std::vector<double> row;
    std::stringstream fields(line);
    std::string field;
    while (std::getline(fields, field, ',')) row.push_back(std::strtod(field.c_str(), nullptr));
    rows.push_back(row);
  }
  return rows;
}

TEST(RtObserverLaw, BadOptionsAreRefusedAndLeaveTheConfigUnchanged) {
  EmbeddedControllerConfig config;
  ObserverLawOptions options;
  options.elements = 0;
  EXPECT_EQ(refusal([&] { configure_observer_law(config, options); }),
            "--observer-elements = 0 is invalid: it must be an integer in 1..200");
  options.elements = 201;
  EXPECT_EQ(refusal([&] { configure_observer_law(config, options); }),
            "--observer-elements = 201 is invalid: it must be an integer in 1..200");
  options.elements = 4;
  options.modal_gain = -1.0;
  EXPECT_EQ(refusal([&] { configure_observer_law(config, options); }),
            "--modal-gain = -1 1/s is invalid: it must be finite and >= 0 (1/s)");
  options.modal_gain = std::nan("");
  EXPECT_NE(refusal([&] { configure_observer_law(config, options); }).find("--modal-gain = nan"),
            std::string::npos);
  options.modal_gain = 50.0;
  config.stiffness = -1.0;  // a tube the fibre's model cannot be built on
  EXPECT_NE(
      refusal([&] { configure_observer_law(config, options); }).find("the observer law's model: "),
      std::string::npos);
  EXPECT_EQ(config.law, EmbeddedLaw::kIdaPbc);
  EXPECT_EQ(config.model_b[1], 0.0);  // untouched
  config.stiffness = EmbeddedControllerConfig().stiffness;
  configure_observer_law(config, options);
  EXPECT_EQ(config.law, EmbeddedLaw::kObserver);
  EXPECT_EQ(config.modal_gain, 50.0);
  EXPECT_STREQ(EmbeddedController::check(config), "");
  // The reduced model keeps the tube's static stiffness exactly (reduced_model.hpp, step 4).
  EXPECT_NEAR(reduced_model(config).stiffness(), config.stiffness, 1e-12 * config.stiffness);
}

struct LawRun {
  RunnerResult result;
  std::vector<std::vector<double>> rows;
};

LawRun run_law(const EmbeddedControllerConfig& controller, const std::string& name) {
  RunnerOptions options;
  options.controller = controller;
  options.duration = 1.0;
  SimulatedPlantOptions plant;
  SimulatedPlantIo io(plant, controller.sample_period);
  const std::string path = temp_path(name + ".csv");
  PeriodLog log(path, controller.sample_period);
  MonotonicClock clock;
  LawRun run;
  run.result = run_realtime(io, options, clock, &log, nullptr);
  EXPECT_EQ(log.finish(true), "");
  run.rows = read_rows(path);
  std::remove(path.c_str());
  return run;
}

// The deflection of the tip from the tube (the first bending mode's coordinate, as the sensors
// read it) oscillates after the step; its RMS about its mean over [t0, t1) s of an x-axis log.
double deflection_rms(const std::vector<std::vector<double>>& rows, double period, double t0,
                      double t1) {
  const auto first = static_cast<std::size_t>(t0 / period);
  const auto last = static_cast<std::size_t>(t1 / period);
  double mean = 0.0;
  for (std::size_t k = first; k < last; ++k) mean += rows[k][2] - rows[k][4];
  mean /= static_cast<double>(last - first);
  double sum = 0.0;
  for (std::size_t k = first; k < last; ++k) {
    const double d = rows[k][2] - rows[k][4] - mean;
    sum += d * d;
  }
  return std::sqrt(sum / static_cast<double>(last - first));
}

// The thesis's 4 µm step (x; y held at 0) at 2 kHz for 1 s with the observer law (Kt = 50 N/m,
// bt = 1 N s/m, g = 50 1/s, the model reduced from the fibre at n = 20, one period of latency
// compensated) on the simulated fibre (n = 10): the runner's samples equal the offline rig's
// with the same configuration on each axis, the step settles, and the first mode rings less
// than under the collocated law at the same gains.
TEST(RtObserverLaw, TheRunnerSettlesTheStepWithTheObserverLaw) {
  EmbeddedControllerConfig controller;
  controller.sample_period = 5e-4;
  controller.Kt = 50.0;
  controller.bt = 1.0;
  configure_observer_law(controller, ObserverLawOptions{});
  const LawRun observer = run_law(controller, "observer");
  EXPECT_EQ(observer.result.ticks, 2000);
  EXPECT_EQ(observer.result.fault, "");
  EXPECT_EQ(observer.result.status_union[0] & kFaultMask, 0u);
  EXPECT_EQ(observer.result.status_union[1] & kFaultMask, 0u);
  EXPECT_EQ(observer.result.delivered_after_stop[0], 0.0);
  ASSERT_EQ(observer.rows.size(), 2000u);

  SimulatedPlantOptions plant;
  for (int axis = 0; axis < 2; ++axis) {
    FiberRigPlant offline_plant(plant.rod, plant.piezo, plant.elements, 5e-4);
    RigRunOptions offline;
    offline.duration = 1.0;
    offline.controller = controller;
    offline.tip_sensor.seed = 1 + 2 * axis;
    offline.actuator_sensor.seed = 2 + 2 * axis;
    offline.log_path = temp_path("offline.csv");
    offline.axis = axis;
    run_simulated_rig(offline_plant, Trajectory::setpoint(Eigen::Vector2d(4e-6, 0.0)), offline);
    const std::vector<LogRecord> records = SampleLog::read(offline.log_path);
    ASSERT_EQ(records.size(), 2000u);
    long mismatches = 0;
    for (std::size_t k = 0; k < records.size(); ++k) {
      mismatches += observer.rows[k][2 + axis] != records[k].tip;
      mismatches += observer.rows[k][4 + axis] != records[k].actuator;
      mismatches += observer.rows[k][8 + axis] != records[k].voltage;
      mismatches += observer.rows[k][12 + axis] != static_cast<double>(records[k].status);
    }
    EXPECT_EQ(mismatches, 0) << "axis " << axis;
    std::remove(offline.log_path.c_str());
  }
  // Settled: the last 0.1 s of tip readings average within the 2 % band of the step (80 nm).
  double mean[2] = {0.0, 0.0};
  for (std::size_t k = 1800; k < 2000; ++k) {
    for (int a = 0; a < 2; ++a) mean[a] += observer.rows[k][2 + a] / 200.0;
  }
  EXPECT_NEAR(mean[0], 4e-6, 80e-9);
  EXPECT_NEAR(mean[1], 0.0, 80e-9);

  // The collocated law at the same gains leaves the first mode to its own 1.8 % damping.
  EmbeddedControllerConfig collocated = controller;
  collocated.law = EmbeddedLaw::kCollocated;
  const LawRun plain = run_law(collocated, "collocated");
  ASSERT_EQ(plain.rows.size(), 2000u);
  const double rms_observer = deflection_rms(observer.rows, 5e-4, 0.1, 0.5);
  const double rms_collocated = deflection_rms(plain.rows, 5e-4, 0.1, 0.5);
  std::printf("deflection RMS over [0.1, 0.5) s: observer %.3g m, collocated %.3g m\n",
              rms_observer, rms_collocated);
  EXPECT_LT(rms_observer, 0.5 * rms_collocated);
}

}  // namespace
}  // namespace phrod::rt
