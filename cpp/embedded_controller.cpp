#include "phrod/embedded_controller.hpp"

#include <cmath>
#include <cstdio>

namespace phrod {

namespace {
constexpr double kPi = 3.14159265358979323846;

// The message of a failed check lives here: no heap, and one per thread.
thread_local char check_message[256];

const char* invalid(const char* name, double value, const char* range) {
  std::snprintf(check_message, sizeof(check_message),
                "EmbeddedControllerConfig.%s = %.6g is invalid: it must be %s", name, value,
                range);
  return check_message;
}

bool positive(double value) { return std::isfinite(value) && value > 0.0; }
bool non_negative(double value) { return std::isfinite(value) && value >= 0.0; }
}  // namespace

const char* EmbeddedController::check(const EmbeddedControllerConfig& c) {
  if (!positive(c.sample_period)) return invalid("sample_period", c.sample_period, "finite and > 0 (s)");
  if (!positive(c.stiffness)) return invalid("stiffness", c.stiffness, "finite and > 0 (N/m)");
  if (!non_negative(c.damping)) return invalid("damping", c.damping, "finite and >= 0 (N s/m)");
  if (!positive(c.force_factor)) return invalid("force_factor", c.force_factor, "finite and > 0 (V/N)");
  if (!positive(c.Kt)) return invalid("Kt", c.Kt, "finite and > 0 (N/m)");
  if (!non_negative(c.bt)) return invalid("bt", c.bt, "finite and >= 0 (N s/m)");
  if (!positive(c.velocity_cutoff_hz) || c.velocity_cutoff_hz >= 0.5 / c.sample_period) {
    std::snprintf(check_message, sizeof(check_message),
                  "EmbeddedControllerConfig.velocity_cutoff_hz = %.6g is invalid: it must lie in "
                  "(0, %.6g) Hz, below the Nyquist frequency",
                  c.velocity_cutoff_hz, 0.5 / c.sample_period);
    return check_message;
  }
  if (!std::isfinite(c.voltage_min)) return invalid("voltage_min", c.voltage_min, "finite (V)");
  if (!(std::isfinite(c.voltage_max) && c.voltage_max > c.voltage_min)) {
    return invalid("voltage_max", c.voltage_max, "finite and > voltage_min (V)");
  }
  if (!positive(c.amplifier_gain)) return invalid("amplifier_gain", c.amplifier_gain, "finite and > 0");
  if (!std::isfinite(c.sensor_min)) return invalid("sensor_min", c.sensor_min, "finite (m)");
  if (!(std::isfinite(c.sensor_max) && c.sensor_max > c.sensor_min)) {
    return invalid("sensor_max", c.sensor_max, "finite and > sensor_min (m)");
  }
  if (c.max_stale_steps < 1) {
    return invalid("max_stale_steps", static_cast<double>(c.max_stale_steps), ">= 1");
  }
  if (!positive(c.bumpless_time_constant)) {
    return invalid("bumpless_time_constant", c.bumpless_time_constant, "finite and > 0 (s)");
  }
  if (!(std::isfinite(c.safe_voltage) && c.safe_voltage >= c.voltage_min &&
        c.safe_voltage <= c.voltage_max)) {
    return invalid("safe_voltage", c.safe_voltage, "within [voltage_min, voltage_max] (V)");
  }
  return "";
}

EmbeddedController::EmbeddedController(const EmbeddedControllerConfig& config)
    : config_(config),
      filter_coefficient_(std::exp(-2.0 * kPi * config.velocity_cutoff_hz * config.sample_period)),
      bump_decay_(std::exp(-config.sample_period / config.bumpless_time_constant)) {}

double EmbeddedController::law(double tip, double actuator, double velocity) const noexcept {
  // Eq. (61): beta = Kt (p* - p) + K p_pzt + (b - bt) q_pzt.
  return config_.Kt * (target_ - tip) + config_.stiffness * actuator +
         (config_.damping - config_.bt) * velocity;
}

EmbeddedOutput EmbeddedController::step(const PositionSample& tip,
                                        const PositionSample& actuator) noexcept {
  std::uint32_t faults = 0;
  if (!std::isfinite(tip.position) || !std::isfinite(actuator.position)) {
    faults |= kFaultNonFiniteSample;
  } else if (tip.position < config_.sensor_min || tip.position > config_.sensor_max ||
             actuator.position < config_.sensor_min || actuator.position > config_.sensor_max) {
    faults |= kFaultSampleOutOfRange;
  }
  if (started_) {
    tip_stale_steps_ = tip.sequence == last_tip_sequence_ ? tip_stale_steps_ + 1 : 0;
    actuator_stale_steps_ =
        actuator.sequence == last_actuator_sequence_ ? actuator_stale_steps_ + 1 : 0;
    if (tip_stale_steps_ >= config_.max_stale_steps ||
        actuator_stale_steps_ >= config_.max_stale_steps) {
      faults |= kFaultStaleSample;
    }
  }
  last_tip_sequence_ = tip.sequence;
  last_actuator_sequence_ = actuator.sequence;
  if (faults) latched_ |= faults | kFaultLatched;
  if (latched_) {
    return EmbeddedOutput{config_.safe_voltage, config_.safe_voltage / config_.amplifier_gain,
                          0.0, velocity_, latched_};
  }

  // Filtered derivative of the tube's position: q_pzt is not measured on the rig.
  if (started_) {
    const double raw = (actuator.position - previous_actuator_) / config_.sample_period;
    velocity_ = filter_coefficient_ * velocity_ + (1.0 - filter_coefficient_) * raw;
  } else {
    velocity_ = 0.0;
    started_ = true;
  }
  previous_actuator_ = actuator.position;
  last_tip_ = tip.position;
  last_actuator_ = actuator.position;

  const double force = law(tip.position, actuator.position, velocity_) + bump_offset_;
  bump_offset_ *= bump_decay_;
  double voltage = config_.force_factor * force;
  std::uint32_t status = kStatusOk;
  if (voltage > config_.voltage_max) {
    voltage = config_.voltage_max;
    status |= kStatusSaturated;
  } else if (voltage < config_.voltage_min) {
    voltage = config_.voltage_min;
    status |= kStatusSaturated;
  }
  return EmbeddedOutput{voltage, voltage / config_.amplifier_gain, force, velocity_, status};
}

bool EmbeddedController::set_gains(double Kt, double bt) noexcept {
  if (!positive(Kt) || !non_negative(bt)) return false;
  const double before = law(last_tip_, last_actuator_, velocity_);
  config_.Kt = Kt;
  config_.bt = bt;
  if (started_) bump_offset_ += before - law(last_tip_, last_actuator_, velocity_);
  return true;
}

bool EmbeddedController::set_target(double target) noexcept {
  if (!std::isfinite(target)) return false;
  const double before = law(last_tip_, last_actuator_, velocity_);
  target_ = target;
  if (started_) bump_offset_ += before - law(last_tip_, last_actuator_, velocity_);
  return true;
}

void EmbeddedController::reset() noexcept {
  latched_ = 0;
  started_ = false;
  velocity_ = 0.0;
  bump_offset_ = 0.0;
  tip_stale_steps_ = 0;
  actuator_stale_steps_ = 0;
}

}  // namespace phrod
