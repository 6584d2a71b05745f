// The embedded controller: its step against a sequence computed by hand from eq. (61) and the
// filtered derivative, zero heap allocations in the step (counted), every fault path,
// saturation, bumpless changes, and configuration checks.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <string>

#include "phrod/embedded_controller.hpp"

// Count every heap allocation of the test process.
static std::atomic<long> g_allocations{0};
void* operator new(std::size_t size) {
  ++g_allocations;
  if (void* memory = std::malloc(size ? size : 1)) return memory;
  throw std::bad_alloc();
}
void operator delete(void* memory) noexcept { std::free(memory); }
void operator delete(void* memory, std::size_t) noexcept { std::free(memory); }

namespace phrod {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(EmbeddedController, StepMatchesAHandComputedSequence) {
  EmbeddedControllerConfig config;  // T = 1e-4 s, fc = 500 Hz, Kt = 500, bt = 1
  EmbeddedController controller(config);
  ASSERT_TRUE(controller.set_target(4e-6));
  const double tips[] = {0.0, 0.5e-6, 1.0e-6, 2.0e-6};
  const double actuators[] = {0.0, 1.0e-6, 3.0e-6, 4.0e-6};
  const double a = std::exp(-2.0 * kPi * 500.0 * 1e-4);
  double velocity = 0.0;
  for (int k = 0; k < 4; ++k) {
    if (k > 0) velocity = a * velocity + (1 - a) * (actuators[k] - actuators[k - 1]) / 1e-4;
    const double force = 500.0 * (4e-6 - tips[k]) + 27.5713 * actuators[k] +
                         (0.2821 - 1.0) * velocity;
    const EmbeddedOutput out = controller.step(PositionSample{tips[k], std::uint32_t(k)},
                                               PositionSample{actuators[k], std::uint32_t(k)});
    EXPECT_NEAR(out.actuator_velocity, velocity, 1e-15) << k;
    EXPECT_NEAR(out.force, force, 1e-15) << k;
    const double voltage = std::fmin(std::fmax(0.7557e6 * force, -200.0), 200.0);
    EXPECT_NEAR(out.voltage, voltage, 1e-9) << k;
    EXPECT_NEAR(out.command, voltage / 20.0, 1e-10) << k;
    EXPECT_EQ(out.status & kFaultMask, 0u);
  }
}

TEST(EmbeddedController, StepAllocatesNothing) {
  EmbeddedController controller{EmbeddedControllerConfig{}};
  controller.set_target(4e-6);
  const long before = g_allocations.load();
  double sink = 0.0;
  for (std::uint32_t k = 0; k < 100000; ++k) {
    const double t = k * 1e-4;
    sink += controller.step(PositionSample{1e-6 * std::sin(t), k},
                            PositionSample{2e-6 * std::cos(t), k}).voltage;
    if (k % 1000 == 0) controller.set_gains(400.0 + k * 1e-3, 1.0);
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(EmbeddedController, NonFiniteSampleLatchesTheSafeStateUntilReset) {
  EmbeddedController controller{EmbeddedControllerConfig{}};
  controller.set_target(4e-6);
  controller.step({0.0, 1}, {0.0, 1});
  const EmbeddedOutput fault = controller.step({std::nan(""), 2}, {0.0, 2});
  EXPECT_EQ(fault.voltage, 0.0);
  EXPECT_TRUE(fault.status & kFaultNonFiniteSample);
  EXPECT_TRUE(fault.status & kFaultLatched);
  const EmbeddedOutput still = controller.step({1e-6, 3}, {1e-6, 3});  // good samples again
  EXPECT_EQ(still.voltage, 0.0);
  EXPECT_TRUE(still.status & kFaultLatched);
  controller.reset();
  const EmbeddedOutput after = controller.step({1e-6, 4}, {1e-6, 4});
  EXPECT_EQ(after.status & kFaultMask, 0u);
  EXPECT_NE(after.voltage, 0.0);
}

TEST(EmbeddedController, OutOfRangeAndStaleSamplesFault) {
  EmbeddedControllerConfig config;
  config.max_stale_steps = 3;
  EmbeddedController controller(config);
  const EmbeddedOutput range = controller.step({300e-6, 1}, {0.0, 1});
  EXPECT_TRUE(range.status & kFaultSampleOutOfRange);
  EXPECT_EQ(range.voltage, config.safe_voltage);
  controller.reset();
  std::uint32_t status = 0;
  for (int k = 0; k < 5 && !(status & kFaultLatched); ++k) {
    // The tip sensor keeps sequence 7: its sample is never new.
    status = controller.step({1e-6, 7}, {1e-6, std::uint32_t(10 + k)}).status;
    if (k < 3) EXPECT_EQ(status & kFaultMask, 0u) << k;
  }
  EXPECT_TRUE(status & kFaultStaleSample);
}

TEST(EmbeddedController, OutputIsClampedAndFlagged) {
  EmbeddedController controller{EmbeddedControllerConfig{}};
  controller.set_target(100e-6);  // 500 N/m * 100 µm * 7.557e5 V/N = 37786 V wanted
  const EmbeddedOutput out = controller.step({0.0, 1}, {0.0, 1});
  EXPECT_EQ(out.voltage, 200.0);
  EXPECT_EQ(out.command, 10.0);
  EXPECT_TRUE(out.status & kStatusSaturated);
  EmbeddedController other{EmbeddedControllerConfig{}};
  other.set_target(-100e-6);
  EXPECT_EQ(other.step({0.0, 1}, {0.0, 1}).voltage, -200.0);
}

TEST(EmbeddedController, GainAndSetpointChangesAreBumpless) {
  EmbeddedControllerConfig config;
  config.Kt = 50.0;
  EmbeddedController controller(config);
  controller.set_target(1e-6);
  std::uint32_t k = 0;
  const double tip = 0.5e-6, actuator = 0.8e-6;
  double before = 0.0;
  for (; k < 10; ++k) before = controller.step({tip, k}, {actuator, k}).force;
  ASSERT_TRUE(controller.set_target(3e-6));
  ASSERT_TRUE(controller.set_gains(80.0, 0.5));
  const double right_after = controller.step({tip, k}, {actuator, k}).force;
  ++k;
  const double unshaped = 80.0 * (3e-6 - tip) + 27.5713 * actuator;  // velocity is 0 here
  EXPECT_NEAR(right_after, before, 1e-12);  // no jump at the change
  // After ten time constants the offset is gone: the new law holds.
  double later = 0.0;
  for (int step = 0; step < 2000; ++step, ++k) later = controller.step({tip, k}, {actuator, k}).force;
  EXPECT_NEAR(later, unshaped, 1e-4 * std::abs(unshaped));
  EXPECT_FALSE(controller.set_gains(-1.0, 0.0));
  EXPECT_FALSE(controller.set_target(std::nan("")));
  EXPECT_DOUBLE_EQ(controller.config().Kt, 80.0);
}

TEST(EmbeddedController, ConfigurationChecksNameTheField) {
  EmbeddedControllerConfig config;
  EXPECT_STREQ(EmbeddedController::check(config), "");
  config.sample_period = 0.0;
  EXPECT_NE(std::string(EmbeddedController::check(config)).find("sample_period = 0"),
            std::string::npos);
  config = EmbeddedControllerConfig{};
  config.velocity_cutoff_hz = 6000.0;  // above Nyquist at 10 kHz
  EXPECT_NE(std::string(EmbeddedController::check(config)).find("velocity_cutoff_hz"),
            std::string::npos);
  config = EmbeddedControllerConfig{};
  config.voltage_max = -300.0;
  EXPECT_NE(std::string(EmbeddedController::check(config)).find("voltage_max"), std::string::npos);
  config = EmbeddedControllerConfig{};
  config.max_stale_steps = 0;
  EXPECT_NE(std::string(EmbeddedController::check(config)).find("max_stale_steps"),
            std::string::npos);
}

}  // namespace
}  // namespace phrod
