#include "phrod/actuator/amplifier.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "phrod/core/validation.hpp"

namespace phrod {

namespace {
void require_positive_or_infinite(const std::string& name, double value, const std::string& unit) {
  if (!(value > 0.0)) {  // NaN fails too
    throw std::invalid_argument(name + " = " + format_value(value) + " " + unit +
                                " is invalid: it must be > 0 (or +infinity: no limit)");
  }
}
}  // namespace

void AmplifierDynamicsParams::validate() const {
  require_positive("AmplifierDynamicsParams.gain", gain, "");
  require_finite("AmplifierDynamicsParams.output_min", output_min, "V");
  if (!(std::isfinite(output_max) && output_max > output_min)) {
    throw std::invalid_argument(
        "AmplifierDynamicsParams.output_max = " + format_value(output_max) +
        " V is invalid: it must be finite and > output_min = " + format_value(output_min) + " V");
  }
  require_positive_or_infinite("AmplifierDynamicsParams.bandwidth", bandwidth, "Hz");
  require_positive_or_infinite("AmplifierDynamicsParams.slew_rate", slew_rate, "V/s");
}

AmplifierDynamics::AmplifierDynamics(const AmplifierDynamicsParams& params, double initial_voltage)
    : params_(params), voltage_(initial_voltage) {
  params_.validate();
  require_finite("AmplifierDynamics initial_voltage", initial_voltage, "V");
}

double AmplifierDynamics::step(double command, double duration) noexcept {
  if (!std::isfinite(command) || !std::isfinite(duration) || duration < 0.0) return voltage_;
  constexpr double kTwoPi = 6.28318530717958647692;
  const double target = params_.gain * command;
  // 1. The first-order lag, exact for the held command (none when the bandwidth is infinite).
  double lagged = target;
  if (std::isfinite(params_.bandwidth)) {
    lagged = voltage_ + (target - voltage_) * -std::expm1(-kTwoPi * params_.bandwidth * duration);
  }
  // 2. The slew-rate clamp (none when the slew rate is infinite).
  double slewed = lagged;
  if (std::isfinite(params_.slew_rate)) {
    const double max_change = params_.slew_rate * duration;
    slewed = voltage_ + std::clamp(lagged - voltage_, -max_change, max_change);
  }
  // 3. The output limits, as AmplifierModel: clamp(gain * command, min, max).
  voltage_ = std::clamp(slewed, params_.output_min, params_.output_max);
  return voltage_;
}

}  // namespace phrod
