// The amplifier with dynamics (actuator/amplifier.hpp): its defaults reproduce the rig's
// AmplifierModel bit for bit (through SimulatedRig's output), a sine far below the bandwidth
// passes with the analytic first-order gain and phase, a fast step rises at the set slew rate,
// the limits clamp, and every bad parameter throws naming the field.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <limits>
#include <stdexcept>
#include <string>

#include "phrod/actuator/amplifier.hpp"
#include "phrod/core/constants.hpp"
#include "phrod/rig/simulated_rig.hpp"

namespace phrod {
namespace {

TEST(Amplifier, DefaultsReproduceTheRigAmplifierModelBitForBit) {
  for (const AmplifierModel& model : {AmplifierModel{}, AmplifierModel{13.7, -35.0, 120.5}}) {
    RigidFiberPlant plant(PiezoParams::pt230_94());
    SensorModel quiet;
    SimulatedRig rig(plant, 1e-4, quiet, quiet, model);
    AmplifierDynamicsParams params;
    params.gain = model.gain;
    params.output_min = model.output_min;
    params.output_max = model.output_max;
    AmplifierDynamics amplifier(params);
    for (int k = 0; k < 5000; ++k) {
      const double command = 12.0 * std::sin(0.01 * k) + 1e-3 * std::cos(7.3 * k);
      rig.output().write(command);
      EXPECT_EQ(amplifier.step(command, 1e-4), rig.tube_voltage()) << k;
    }
  }
}

TEST(Amplifier, SlowSinePassesWithTheFirstOrderGainAndPhase) {
  AmplifierDynamicsParams params;
  params.bandwidth = 5000.0;
  const double period = 1e-6;
  for (const double frequency : {50.0, 200.0, 500.0}) {
    AmplifierDynamics amplifier(params);
    const int per_cycle = static_cast<int>(std::lround(1.0 / (frequency * period)));
    double in_phase = 0.0, quadrature = 0.0;
    for (int k = 0; k < 10 * per_cycle; ++k) {
      const double t = k * period;
      const double v = amplifier.step(std::sin(2 * kPi * frequency * t), period);
      if (k >= 5 * per_cycle) {           // settled (tau = 32 us)
        const double t_end = t + period;  // the voltage at the end of the step
        in_phase += v * std::sin(2 * kPi * frequency * t_end);
        quadrature += v * std::cos(2 * kPi * frequency * t_end);
      }
    }
    const double samples = 5.0 * per_cycle;
    const double gain = 2.0 * std::hypot(in_phase, quadrature) / samples / params.gain;
    const double phase = std::atan2(quadrature, in_phase);
    const double ratio = frequency / params.bandwidth;
    // The zero-order hold adds half a step of delay.
    const double expected_phase = -std::atan(ratio) - kPi * frequency * period;
    std::cout << "[ measured ] f = " << frequency << " Hz: gain " << gain << " (analytic "
              << 1.0 / std::sqrt(1.0 + ratio * ratio) << "), phase " << phase << " (analytic "
              << expected_phase << ")\n";
    EXPECT_NEAR(gain, 1.0 / std::sqrt(1.0 + ratio * ratio), 1e-5) << frequency;
    // Beyond the half-step delay the ZOH discretisation deviates by O((omega_c T)^2 f/f_c).
    EXPECT_NEAR(phase, expected_phase, 5e-5) << frequency;
  }
}

TEST(Amplifier, FastStepIsSlewLimitedAtTheSetRate) {
  for (const double bandwidth : {std::numeric_limits<double>::infinity(), 1e6}) {
    AmplifierDynamicsParams params;
    params.slew_rate = 1e6;  // V/s: 1 V per us
    params.bandwidth = bandwidth;
    AmplifierDynamics amplifier(params);
    const double period = 1e-6;
    for (int k = 1; k <= 50; ++k) {  // 5 -> 100 V target: rises 1 V per step
      EXPECT_NEAR(amplifier.step(5.0, period), k * 1.0, 1e-9) << k;
    }
    for (int k = 0; k < 200; ++k) amplifier.step(5.0, period);
    EXPECT_NEAR(amplifier.voltage(), 100.0, 1e-6);
    EXPECT_NEAR(amplifier.step(-5.0, period), 99.0, 1e-9);  // falling at the same rate
  }
}

TEST(Amplifier, LimitsClamp) {
  AmplifierDynamicsParams params;
  params.bandwidth = 2000.0;
  params.slew_rate = 5e5;
  params.output_min = -30.0;
  params.output_max = 150.0;
  AmplifierDynamics amplifier(params);
  for (int k = 0; k < 20000; ++k) amplifier.step(50.0, 1e-5);
  EXPECT_EQ(amplifier.voltage(), 150.0);
  for (int k = 0; k < 20000; ++k) amplifier.step(-50.0, 1e-5);
  EXPECT_EQ(amplifier.voltage(), -30.0);
  const double held = amplifier.voltage();
  EXPECT_EQ(amplifier.step(std::nan(""), 1e-5), held);
  EXPECT_EQ(amplifier.step(1.0, -1.0), held);
}

void expect_invalid(const AmplifierDynamicsParams& params, const std::string& field) {
  try {
    AmplifierDynamics amplifier(params);
    ADD_FAILURE() << "no exception for " << field;
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find(field), std::string::npos) << error.what();
  }
}

TEST(Amplifier, BadParametersThrowNamingTheField) {
  AmplifierDynamicsParams params;
  params.gain = 0.0;
  expect_invalid(params, "gain");
  params = {};
  params.output_max = params.output_min;
  expect_invalid(params, "output_max");
  params = {};
  params.output_min = std::nan("");
  expect_invalid(params, "output_min");
  params = {};
  params.bandwidth = 0.0;
  expect_invalid(params, "bandwidth");
  params.bandwidth = std::nan("");
  expect_invalid(params, "bandwidth");
  params = {};
  params.slew_rate = -1.0;
  expect_invalid(params, "slew_rate");
  EXPECT_THROW(AmplifierDynamics(AmplifierDynamicsParams{}, std::nan("")), std::invalid_argument);
}

}  // namespace
}  // namespace phrod
