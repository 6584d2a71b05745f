// The shim and the simulated rig: the control loop over a rigid-fibre rig settles on the
// target (collocated, so stable), the sensors' noise, quantisation and latency are what their
// models say, a push is rejected, overruns are counted on a slow clock, and the sample log
// survives a torn last record.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <numeric>
#include <string>

#include "phrod/rig/hardware_shim.hpp"
#include "phrod/rig/simulated_rig.hpp"

namespace phrod {
namespace {

class ConstantTarget final : public TargetSchedule {
 public:
  explicit ConstantTarget(double value) : value_(value) {}
  double target(double) const override { return value_; }

 private:
  double value_;
};

std::string temporary_path(const char* name) {
  return ::testing::TempDir() + std::string("/") + name;
}

TEST(SimulatedRig, RigidFiberLoopSettlesOnTheTarget) {
  RigidFiberPlant plant(PiezoParams::pt230_94());
  SensorModel quiet;
  quiet.noise_std = 0.0;
  quiet.quantum = 0.0;
  SimulatedRig rig(plant, 1e-4, quiet, quiet);
  EmbeddedController controller{EmbeddedControllerConfig{}};
  ControlLoop loop(controller, rig.tip_sensor(), rig.actuator_sensor(), rig.output(), rig.clock());
  const LoopStatistics stats = loop.run(0.5, ConstantTarget(4e-6), nullptr);
  EXPECT_EQ(stats.ticks, 5000);
  EXPECT_EQ(stats.overruns, 0);
  EXPECT_EQ(stats.status_union & kFaultMask, 0u);
  // tip = p_pzt: equilibrium Kt (p* - p) + K p - K p = 0 gives p = p* exactly.
  EXPECT_NEAR(plant.tip_position(), 4e-6, 1e-10);
}

TEST(SimulatedRig, SensorNoiseQuantisationAndLatency) {
  RigidFiberPlant plant(PiezoParams::pt230_94());
  SensorModel sensor;
  sensor.noise_std = 20e-9;
  sensor.quantum = 10e-9;
  sensor.latency_periods = 3;
  SimulatedRig rig(plant, 1e-4, sensor, sensor);
  std::vector<double> readings;
  std::vector<std::uint32_t> sequences;
  for (int k = 1; k <= 4000; ++k) {
    rig.clock().sleep_until(k * 1e-4);
    const SensorReading reading = rig.tip_sensor().read();
    readings.push_back(reading.position);
    sequences.push_back(reading.sequence);
  }
  const double mean = std::accumulate(readings.begin(), readings.end(), 0.0) / readings.size();
  double variance = 0.0;
  for (double r : readings) variance += (r - mean) * (r - mean);
  variance /= readings.size() - 1;
  // Quantisation adds quantum^2/12 to the noise variance.
  EXPECT_NEAR(std::sqrt(variance), std::sqrt(400e-18 + 100e-18 / 12.0), 1.5e-9);
  for (double r : readings) EXPECT_NEAR(std::remainder(r, 10e-9), 0.0, 1e-15);
  // Sequence numbers lag the conversions by the latency: 16 initial conversions, 3 behind.
  EXPECT_EQ(sequences.back(), 16u + 4000u - 3u);
}

TEST(SimulatedRig, PushIsRejected) {
  RigidFiberPlant plant(PiezoParams::pt230_94());
  SimulatedRig rig(plant, 1e-4);
  rig.set_disturbance(Disturbance{0.2, 0.05, -1e-3});  // pushes the tip by tens of µm
  EmbeddedController controller{EmbeddedControllerConfig{}};
  ControlLoop loop(controller, rig.tip_sensor(), rig.actuator_sensor(), rig.output(), rig.clock());
  const std::string path = temporary_path("push.csv");
  {
    SampleLog log(path, 100);
    loop.run(0.8, ConstantTarget(6e-6), &log);
  }
  const std::vector<LogRecord> records = SampleLog::read(path);
  ASSERT_EQ(records.size(), 8000u);
  double lowest = 1.0;
  for (const LogRecord& r : records) lowest = std::fmin(lowest, r.tip);
  EXPECT_LT(lowest, 0.0);                         // the push moved the tip below zero
  EXPECT_NEAR(records.back().tip, 6e-6, 0.1e-6);  // and the loop recovered
}

class SlowClock final : public Clock {
 public:
  double now() override { return time_ += 0.6e-4; }  // each look at the clock costs 60 µs
  void sleep_until(double time) override {
    if (time_ < time) time_ = time;
  }

 private:
  double time_ = 0.0;
};

TEST(ControlLoop, OverrunsAreCounted) {
  RigidFiberPlant plant(PiezoParams::pt230_94());
  SimulatedRig rig(plant, 1e-4);
  SlowClock clock;
  EmbeddedController controller{EmbeddedControllerConfig{}};
  ControlLoop loop(controller, rig.tip_sensor(), rig.actuator_sensor(), rig.output(), clock);
  const LoopStatistics stats = loop.run(0.01, ConstantTarget(0.0), nullptr);
  EXPECT_GT(stats.overruns, 0);
  EXPECT_GT(stats.max_lateness, 0.0);
  EXPECT_THROW(loop.run(0.0, ConstantTarget(0.0), nullptr), std::invalid_argument);
}

TEST(SampleLog, ReaderToleratesATruncatedLastRecord) {
  const std::string path = temporary_path("torn.csv");
  {
    SampleLog log(path, 1);
    for (int k = 0; k < 5; ++k) log.append(LogRecord{k * 1e-4, 1e-6 * k, 0, 0, 0, 0, 0, 0});
  }
  {
    std::ofstream torn(path, std::ios::app);
    torn << "0.0005,5e-06,0,0";  // a crash in the middle of a record
  }
  const std::vector<LogRecord> records = SampleLog::read(path);
  ASSERT_EQ(records.size(), 5u);
  EXPECT_DOUBLE_EQ(records[4].tip, 4e-6);
  std::ofstream(temporary_path("not_a_log.csv")) << "a,b\n1,2\n";
  EXPECT_THROW(SampleLog::read(temporary_path("not_a_log.csv")), std::runtime_error);
}

}  // namespace
}  // namespace phrod
