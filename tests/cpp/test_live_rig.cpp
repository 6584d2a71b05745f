// The live rig (the control desk's loop): its thread runs paced by the wall clock and stops;
// run tick by tick it reproduces the offline rig (run_simulated_rig, another code path:
// ControlLoop) bit for bit; decimation keeps every d-th tick; a gain change is bumpless; bad
// input is refused with the loop unchanged; a setpoint is reached live within the settling
// time of the offline run.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include "phrod/rig/live_rig.hpp"
#include "phrod/rig/simulated_rig.hpp"

namespace phrod {
namespace {

constexpr double kPeriod = 1e-4;

EmbeddedControllerConfig test_controller() {
  EmbeddedControllerConfig config;
  config.Kt = 50.0;  // on the rigid fibre (tip = tube) eq. (61) is the collocated law: stable
  config.bt = 1.0;
  // Shorter than the loop's time constant bt / Kt = 20 ms: with the default 20 ms the offset
  // of a gain change would decay exactly as the old loop's error, hiding the new gains.
  config.bumpless_time_constant = 0.005;
  return config;
}

LiveRigOptions test_options(int decimation) {
  LiveRigOptions options;
  options.controller = test_controller();
  options.actuator_sensor.seed = 2;  // run_simulated_rig's sensors are set apart the same way
  options.decimation = decimation;
  return options;
}

std::unique_ptr<LiveRig> rigid_rig(const LiveRigOptions& options) {
  return std::make_unique<LiveRig>(std::make_unique<RigidFiberPlant>(PiezoParams::pt230_94()),
                                   std::make_unique<RigidFiberPlant>(PiezoParams::pt230_94()),
                                   options);
}

std::string temporary_path(const char* name) {
  return ::testing::TempDir() + std::string("/") + name;
}

// The offline rig's log of a 4 µm step on x at `jump` s (the reference the live rig is held
// to); at 0 the step is the run's first setpoint, later it comes while the loop runs.
std::vector<LogRecord> offline_step(double duration, double jump, const char* name) {
  RigidFiberPlant plant(PiezoParams::pt230_94());
  RigRunOptions options;
  options.duration = duration;
  options.controller = test_controller();
  options.actuator_sensor.seed = 2;
  options.log_path = temporary_path(name);
  Eigen::VectorXd times(2);
  times << 0.0, jump;
  Eigen::Matrix<double, Eigen::Dynamic, 2> points(2, 2);
  points << 0.0, 0.0, 4e-6, 0.0;
  const Trajectory target = jump > 0.0
                                ? Trajectory::from_samples(times, points, Interpolation::kHold)
                                : Trajectory::setpoint(Eigen::Vector2d(4e-6, 0.0));
  run_simulated_rig(plant, target, options);
  return SampleLog::read(options.log_path);
}

// The time from `jump` after which |tip - target| stays within `band` (the settling time).
double settling_time(const std::vector<LogRecord>& log, double jump, double band) {
  double settled = jump;
  for (const LogRecord& record : log) {
    if (std::abs(record.tip - record.target) > band) settled = record.time + kPeriod;
  }
  return settled - jump;
}

TEST(LiveRig, ThreadRunsPacedByTheWallClockAndStops) {
  auto rig = rigid_rig(test_options(100));
  EXPECT_FALSE(rig->running());
  const auto begun = std::chrono::steady_clock::now();
  rig->start();
  EXPECT_TRUE(rig->running());
  EXPECT_TRUE(rig->state().running);
  ASSERT_TRUE(rig->wait_for_samples(20, 5.0));  // 20 samples: 0.19 s of simulated time
  const LiveRigState during = rig->state();     // read first, then the wall clock
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - begun).count();
  EXPECT_TRUE(during.running);
  // Paced: simulated time never runs ahead of the wall clock (one tick of slack).
  EXPECT_LE(during.time, wall + kPeriod);
  EXPECT_GE(during.time, 0.19);
  rig->stop();
  EXPECT_FALSE(rig->running());
  const LiveRigState stopped = rig->state();
  EXPECT_FALSE(stopped.running);
  std::this_thread::sleep_for(std::chrono::milliseconds(30));
  EXPECT_EQ(rig->state().ticks, stopped.ticks);  // the thread is gone: time stands still
  rig->drain();
  rig->start();  // and runs again
  ASSERT_TRUE(rig->wait_for_samples(2, 5.0));
  EXPECT_GT(rig->state().ticks, stopped.ticks);
  // The destructor stops the running thread.
}

TEST(LiveRig, TickByTickReproducesTheOfflineRigBitForBit) {
  const std::vector<LogRecord> offline = offline_step(0.05, 0.0, "live_rig_offline.csv");
  auto rig = rigid_rig(test_options(1));
  rig->set_setpoint(4e-6, 0.0);
  rig->run_ticks(static_cast<long long>(offline.size()));
  const std::vector<LiveSample> samples = rig->drain();
  ASSERT_EQ(samples.size(), offline.size());
  for (std::size_t k = 0; k < offline.size(); ++k) {
    ASSERT_EQ(samples[k].time, offline[k].time) << k;
    ASSERT_EQ(samples[k].tip[0], offline[k].tip) << k;
    ASSERT_EQ(samples[k].actuator[0], offline[k].actuator) << k;
    ASSERT_EQ(samples[k].target[0], offline[k].target) << k;
    ASSERT_EQ(samples[k].voltage[0], offline[k].voltage) << k;
    ASSERT_EQ(samples[k].status[0], offline[k].status) << k;
  }
  // y: the same loop at p* = 0 with its own noise, which stays around 0.
  EXPECT_LT(std::abs(samples.back().tip[1]), 0.2e-6);
  EXPECT_NE(samples.back().tip[1], samples.back().tip[0] - 4e-6);
}

TEST(LiveRig, DecimationKeepsEveryDthTick) {
  auto rig = rigid_rig(test_options(7));
  rig->run_ticks(100);
  const std::vector<LiveSample> samples = rig->drain();
  ASSERT_EQ(samples.size(), 15u);  // ticks 0, 7, ..., 98
  for (std::size_t k = 0; k < samples.size(); ++k) {
    EXPECT_EQ(samples[k].tick, static_cast<long long>(7 * k));
    EXPECT_DOUBLE_EQ(samples[k].time, 7.0 * k * kPeriod);
  }
  EXPECT_EQ(rig->state().samples, 15);
  EXPECT_TRUE(rig->drain().empty());
  // A full ring overwrites its oldest samples and counts them.
  LiveRigOptions small = test_options(1);
  small.ring_capacity = 10;
  auto ring = rigid_rig(small);
  ring->run_ticks(25);
  const std::vector<LiveSample> kept = ring->drain();
  ASSERT_EQ(kept.size(), 10u);
  EXPECT_EQ(kept.front().tick, 15);
  EXPECT_EQ(ring->state().dropped, 15);
}

TEST(LiveRig, GainChangeIsBumpless) {
  // Two identical rigs (same plant, same sensor noise); one gets new gains mid-step.
  auto changed = rigid_rig(test_options(1));
  auto reference = rigid_rig(test_options(1));
  for (auto* rig : {changed.get(), reference.get()}) {
    rig->set_setpoint(4e-6, 0.0);
    rig->run_ticks(50);  // 5 ms into the step: a large error left
  }
  const LiveSample before = changed->drain().back();
  reference->drain();
  const double error = before.target[0] - before.tip[0];
  ASSERT_GT(error, 1e-6);
  changed->set_gains(100.0, 1.0);
  EXPECT_EQ(changed->config().Kt, 100.0);
  changed->run_ticks(1);
  reference->run_ticks(1);
  const double step_changed = changed->drain().back().voltage[0];
  const double step_reference = reference->drain().back().voltage[0];
  // Without the bumpless offset the voltage would jump by force_factor * dKt * error
  // (eq. 61: beta changes by dKt (p* - p)), here > 40 V; with it the two rigs part smoothly.
  const double direct_jump = test_controller().force_factor * 50.0 * error;
  ASSERT_GT(direct_jump, 40.0);
  EXPECT_LT(std::abs(step_changed - step_reference), 0.02 * direct_jump);
  // The new gains do act: 40 ms later (eight time constants of the offset) the doubled
  // stiffness has closed more of the error (linear loop: 0.2 of the reference's).
  changed->run_ticks(400);
  reference->run_ticks(400);
  const double left_changed = 4e-6 - changed->drain().back().tip[0];
  const double left_reference = 4e-6 - reference->drain().back().tip[0];
  std::printf("error left: %g m with the new gains, %g m without\n", left_changed, left_reference);
  EXPECT_LT(left_changed, 0.5 * left_reference);
}

TEST(LiveRig, BadInputIsRefusedWithTheLoopUnchanged) {
  auto rig = rigid_rig(test_options(100));
  rig->set_setpoint(2e-6, -1e-6);
  rig->start();
  const auto expect_refused = [&](auto call, const char* name) {
    const LiveRigState before = rig->state();
    try {
      call();
      FAIL() << "accepted " << name;
    } catch (const std::invalid_argument& error) {
      EXPECT_NE(std::string(error.what()).find(name), std::string::npos) << error.what();
      EXPECT_NE(std::string(error.what()).find("must be"), std::string::npos) << error.what();
    }
    const LiveRigState after = rig->state();
    EXPECT_EQ(after.Kt, before.Kt);
    EXPECT_EQ(after.bt, before.bt);
    EXPECT_EQ(after.setpoint[0], 2e-6);
    EXPECT_EQ(after.setpoint[1], -1e-6);
    EXPECT_TRUE(after.running);
  };
  expect_refused([&]() { rig->set_gains(-1.0, 1.0); }, "Kt");
  expect_refused([&]() { rig->set_gains(0.0, 1.0); }, "Kt");
  expect_refused([&]() { rig->set_gains(std::nan(""), 1.0); }, "Kt");
  expect_refused([&]() { rig->set_gains(2e6, 1.0); }, "Kt");
  expect_refused([&]() { rig->set_gains(50.0, -0.1); }, "bt");
  expect_refused([&]() { rig->set_gains(50.0, INFINITY); }, "bt");
  expect_refused([&]() { rig->set_setpoint(1e-3, 0.0); }, "setpoint x");
  expect_refused([&]() { rig->set_setpoint(0.0, std::nan("")); }, "setpoint y");
  Eigen::VectorXd times(2);
  times << 0.0, 1.0;
  Eigen::Matrix<double, Eigen::Dynamic, 2> points(2, 2);
  points << 0.0, 0.0, 0.0, 300e-6;
  expect_refused(
      [&]() {
        rig->set_trajectory(Trajectory::from_samples(times, points, Interpolation::kLinear), false);
      },
      "trajectory point y");
  EXPECT_EQ(rig->config().Kt, 50.0);
  EXPECT_THROW(rig->configure(test_controller()), std::logic_error);  // only while stopped
  rig->stop();
  EXPECT_THROW(rig->run_ticks(-1), std::invalid_argument);
  EXPECT_THROW(rigid_rig(test_options(0)), std::invalid_argument);
}

TEST(LiveRig, SetpointIsReachedLiveWithinTheOfflineSettlingTime) {
  const double band = 0.2e-6;  // 5 % of the 4 µm step, 10 sensor-noise standard deviations
  const double jump = 0.02;    // the step comes while the loop runs (bumpless), as live
  const double settling =
      settling_time(offline_step(0.3, jump, "live_rig_settling.csv"), jump, band);
  ASSERT_GT(settling, 0.005);
  ASSERT_LT(settling, 0.2);
  auto rig = rigid_rig(test_options(10));  // a sample per ms
  rig->start();
  ASSERT_TRUE(rig->wait_for_samples(5, 5.0));
  rig->drain();
  rig->set_setpoint(4e-6, -3e-6);
  const double commanded = rig->state().time;
  const auto needed = static_cast<std::size_t>(std::ceil((settling + 0.05) / 1e-3));
  ASSERT_TRUE(rig->wait_for_samples(needed, 10.0));
  const std::vector<LiveSample> samples = rig->drain();
  rig->stop();
  int checked = 0;
  for (const LiveSample& sample : samples) {
    if (sample.time < commanded + settling) continue;
    EXPECT_NEAR(sample.tip[0], 4e-6, band) << sample.time - commanded;
    EXPECT_NEAR(sample.tip[1], -3e-6, 1.5 * band) << sample.time - commanded;  // a 3 µm step
    ++checked;
  }
  EXPECT_GE(checked, 40);
  std::printf("offline settling time %.4f s; live: %d samples after it, all within the band\n",
              settling, checked);
  EXPECT_EQ(rig->state().status_union & kFaultMask, 0u);
}

}  // namespace
}  // namespace phrod
