#include "phrod/control/embedded_controller.hpp"
#include "phrod/core/constants.hpp"

#include <cmath>
#include <cstdio>
#include <exception>

#include "phrod/control/control_law.hpp"

namespace phrod {

namespace {

// The message of a failed check lives here: no heap, and one per thread.
thread_local char check_message[256];

const char* invalid(const char* name, double value, const char* range) {
  std::snprintf(check_message, sizeof(check_message),
                "EmbeddedControllerConfig.%s = %.6g is invalid: it must be %s", name, value, range);
  return check_message;
}

bool positive(double value) { return std::isfinite(value) && value > 0.0; }
bool non_negative(double value) { return std::isfinite(value) && value >= 0.0; }

ObserverNoise observer_noise(const EmbeddedControllerConfig& c) {
  ObserverNoise noise;
  noise.force_noise = c.force_noise;
  noise.mode_noise = c.mode_noise;
  noise.sensor_noise = c.sensor_noise;
  noise.sample_period = c.sample_period;
  return noise;
}

// Discretisation and DARE of the observer law; false if either fails.
bool observer_design(const EmbeddedControllerConfig& c, DiscreteReducedModel& discrete,
                     ObserverGain& gain) {
  const ReducedModel model = reduced_model(c);
  return discretize(model, c.sample_period, discrete) &&
         discrete_observer_gain(discrete, model, observer_noise(c), c.sample_period, gain);
}
}  // namespace

void set_reduced_model(EmbeddedControllerConfig& config, const ReducedModel& model) noexcept {
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) config.model_a[4 * i + j] = model.A(i, j);
    config.model_b[i] = model.B[i];
  }
}

ReducedModel reduced_model(const EmbeddedControllerConfig& config) noexcept {
  ReducedModel model;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) model.A(i, j) = config.model_a[4 * i + j];
    model.B[i] = config.model_b[i];
  }
  return model;
}

const char* EmbeddedController::check(const EmbeddedControllerConfig& c) {
  if (!positive(c.sample_period))
    return invalid("sample_period", c.sample_period, "finite and > 0 (s)");
  if (!positive(c.stiffness)) return invalid("stiffness", c.stiffness, "finite and > 0 (N/m)");
  if (!non_negative(c.damping)) return invalid("damping", c.damping, "finite and >= 0 (N s/m)");
  if (!positive(c.force_factor))
    return invalid("force_factor", c.force_factor, "finite and > 0 (V/N)");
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
  if (!positive(c.amplifier_gain))
    return invalid("amplifier_gain", c.amplifier_gain, "finite and > 0");
  if (!std::isfinite(c.sensor_min)) return invalid("sensor_min", c.sensor_min, "finite (m)");
  if (!(std::isfinite(c.sensor_max) && c.sensor_max > c.sensor_min)) {
    return invalid("sensor_max", c.sensor_max, "finite and > sensor_min (m)");
  }
  if (c.max_stale_steps < 1) {
    return invalid("max_stale_steps", static_cast<double>(c.max_stale_steps), ">= 1");
  }
  if (c.max_frozen_steps < 0) {
    return invalid("max_frozen_steps", static_cast<double>(c.max_frozen_steps),
                   ">= 0 (0: no check)");
  }
  if (!positive(c.bumpless_time_constant)) {
    return invalid("bumpless_time_constant", c.bumpless_time_constant, "finite and > 0 (s)");
  }
  if (!(std::isfinite(c.safe_voltage) && c.safe_voltage >= c.voltage_min &&
        c.safe_voltage <= c.voltage_max)) {
    return invalid("safe_voltage", c.safe_voltage, "within [voltage_min, voltage_max] (V)");
  }
  if (!non_negative(c.bumpless_threshold)) {
    return invalid("bumpless_threshold", c.bumpless_threshold, "finite and >= 0 (m)");
  }
  const int law = static_cast<int>(c.law);
  if (law < 0 || law > 2) {
    return invalid("law", law, "0 (ida-pbc), 1 (collocated) or 2 (observer)");
  }
  // Every law: only the observer uses it, but a value no law could use is a wrong config.
  if (c.latency_periods < 0 || c.latency_periods > 15) {
    return invalid("latency_periods", c.latency_periods, "in 0..15");
  }
  if (c.law == EmbeddedLaw::kObserver) {
    if (!non_negative(c.modal_gain))
      return invalid("modal_gain", c.modal_gain, "finite and >= 0 (1/s)");
    const char* noise = observer_noise(c).check();
    if (noise[0] != '\0') {
      std::snprintf(check_message, sizeof(check_message), "EmbeddedControllerConfig: %s", noise);
      return check_message;
    }
    if (!reduced_model(c).valid()) {
      std::snprintf(check_message, sizeof(check_message),
                    "EmbeddedControllerConfig.model_a/model_b is invalid: the reduced model must "
                    "be finite with A row 0 = e2', row 2 = e4', B[0] = B[2] = 0 and B[1] > 0 "
                    "(set it with set_reduced_model from reduce_plant)");
      return check_message;
    }
    DiscreteReducedModel discrete;
    ObserverGain gain;
    if (!observer_design(c, discrete, gain)) {
      std::snprintf(check_message, sizeof(check_message),
                    "EmbeddedControllerConfig: the observer's DARE has no solution at "
                    "sample_period = %.6g s for this model and noise",
                    c.sample_period);
      return check_message;
    }
  }
  if (!c.compensation.is_identity()) return check_compensation(c.compensation, c.sample_period);
  return "";
}

const char* EmbeddedController::check_compensation(const TubeNonlinearityParams& model,
                                                   double sample_period) {
  try {
    TubeNonlinearity check_model(model, sample_period);
  } catch (const std::exception& error) {
    std::snprintf(check_message, sizeof(check_message), "EmbeddedControllerConfig.compensation: %s",
                  error.what());
    return check_message;
  }
  if (model.has_rate_dependent_part()) {
    std::snprintf(check_message, sizeof(check_message),
                  "EmbeddedControllerConfig.compensation: bouc_wen.a = %.6g and "
                  "relaxation.fraction = %.6g are invalid: they must be 0 (the compensation "
                  "inverts the PI operator, the creep and the gain only)",
                  model.bouc_wen.a, model.relaxation.fraction);
    return check_message;
  }
  return "";
}

const char* EmbeddedController::set_compensation(const TubeNonlinearityParams& model) {
  const char* problem = check_compensation(model, config_.sample_period);
  if (problem[0] != '\0') return problem;
  config_.compensation = model;
  compensation_ = TubeNonlinearity(model, config_.sample_period);
  return "";
}

EmbeddedController::EmbeddedController(const EmbeddedControllerConfig& config)
    : config_(config),
      filter_coefficient_(std::exp(-2.0 * kPi * config.velocity_cutoff_hz * config.sample_period)),
      bump_decay_(std::exp(-config.sample_period / config.bumpless_time_constant)),
      compensation_(config.compensation, config.sample_period) {
  if (config_.law == EmbeddedLaw::kObserver) {
    DiscreteReducedModel discrete;
    ObserverGain gain;
    if (observer_design(config_, discrete, gain)) {  // check() guarantees it
      Ad_ = discrete.Ad;
      Bd_ = discrete.Bd;
      gain_ = gain;
    }
  }
}

DiscreteReducedModel EmbeddedController::discrete_model() const noexcept {
  DiscreteReducedModel discrete;
  discrete.Ad = Ad_;
  discrete.Bd = Bd_;
  return discrete;
}

double EmbeddedController::law(double tip, double actuator) const noexcept {
  const LawGains gains{config_.Kt, config_.bt, config_.stiffness, config_.damping};
  switch (config_.law) {
    case EmbeddedLaw::kCollocated:  // eq. (61) with p -> p_pzt
      return collocated_force(gains, target_, actuator, velocity_);
    case EmbeddedLaw::kObserver:
      // Collocated shaping with the estimated velocity and the modal damping injection.
      return observer_damping_force(gains, config_.modal_gain, target_, actuator, estimate_[1],
                                    estimate_[2]);
    case EmbeddedLaw::kIdaPbc:
    default:
      return ida_pbc_force(gains, target_, tip, actuator, velocity_);  // Eq. (61)
  }
}

void EmbeddedController::observe(double tip, double actuator) noexcept {
  const int delay = config_.latency_periods;
  const Eigen::Vector2d measured(actuator, tip);
  const Eigen::Matrix<double, 2, 4> C = ReducedModel::C();
  if (!started_) {
    // At rest at the first samples: z^ = [p_pzt, 0, p_tip - p_pzt, 0].
    filtered_ << actuator, 0.0, tip - actuator, 0.0;
  } else {
    // The sample is of time k - s: advance the filter by one period with F[k - s - 1].
    const Vector4 predicted = Ad_ * filtered_ + Bd_ * applied_[delay];
    filtered_ = predicted + gain_ * (measured - C * predicted);
  }
  // Predict to now with the forces applied since the sample's time.
  Vector4 now = filtered_;
  for (int j = delay - 1; j >= 0; --j) now = Ad_ * now + Bd_ * applied_[j];
  estimate_ = now;
}

EmbeddedOutput EmbeddedController::step(const PositionSample& tip,
                                        const PositionSample& actuator) noexcept {
  double force = 0.0;
  EmbeddedOutput output{};
  if (!demand(tip, actuator, force, output)) return output;
  double effective = 0.0;
  output = drive(force, config_.force_factor * force, effective);
  record_applied_force(effective / config_.force_factor);
  return output;
}

EmbeddedOutput EmbeddedController::hold_safe() noexcept {
  compensation_.step(config_.safe_voltage);  // the tube's memory moves with what it is sent
  return EmbeddedOutput{config_.safe_voltage, config_.safe_voltage / config_.amplifier_gain, 0.0,
                        velocity_, latched_ | kFaultLatched};
}

bool EmbeddedController::demand(const PositionSample& tip, const PositionSample& actuator,
                                double& force_out, EmbeddedOutput& safe) noexcept {
  std::uint32_t faults = 0;
  if (!std::isfinite(tip.position) || !std::isfinite(actuator.position)) {
    faults |= kFaultNonFiniteSample;
  } else if (tip.position < config_.sensor_min || tip.position > config_.sensor_max ||
             actuator.position < config_.sensor_min || actuator.position > config_.sensor_max) {
    faults |= kFaultSampleOutOfRange;
  }
  if (started_) {
    track(tip, last_tip_sequence_, tip_stale_steps_, last_tip_value_, tip_frozen_steps_);
    track(actuator, last_actuator_sequence_, actuator_stale_steps_, last_actuator_value_,
          actuator_frozen_steps_);
    if (tip_stale_steps_ >= config_.max_stale_steps ||
        actuator_stale_steps_ >= config_.max_stale_steps) {
      faults |= kFaultStaleSample;
    }
    if (config_.max_frozen_steps > 0 && (tip_frozen_steps_ >= config_.max_frozen_steps ||
                                         actuator_frozen_steps_ >= config_.max_frozen_steps)) {
      faults |= kFaultFrozenSample;
    }
  } else {
    last_tip_sequence_ = tip.sequence;
    last_actuator_sequence_ = actuator.sequence;
    last_tip_value_ = tip.position;
    last_actuator_value_ = actuator.position;
  }
  if (faults) latched_ |= faults | kFaultLatched;
  if (latched_) {
    compensation_.step(config_.safe_voltage);  // the tube's memory moves with what it is sent
    safe = EmbeddedOutput{config_.safe_voltage, config_.safe_voltage / config_.amplifier_gain, 0.0,
                          velocity_, latched_};
    return false;
  }

  if (config_.law == EmbeddedLaw::kObserver) {
    if (!started_) {
      // Before the first step the tube is taken at rest: held by the force K p_pzt.
      for (double& force : applied_) force = config_.stiffness * actuator.position;
    }
    observe(tip.position, actuator.position);
    velocity_ = estimate_[1];
    started_ = true;
  } else if (started_) {
    // Filtered derivative of the tube's position: q_pzt is not measured on the rig.
    const double raw = (actuator.position - previous_actuator_) / config_.sample_period;
    velocity_ = filter_coefficient_ * velocity_ + (1.0 - filter_coefficient_) * raw;
  } else {
    velocity_ = 0.0;
    started_ = true;
  }
  previous_actuator_ = actuator.position;
  last_tip_ = tip.position;
  last_actuator_ = actuator.position;

  const double force = law(tip.position, actuator.position) + bump_offset_;
  if (!std::isfinite(force)) {
    // Finite gains and setpoint so large that the law overflows: no meaningful output.
    latched_ |= kFaultNonFiniteForce | kFaultLatched;
    compensation_.step(config_.safe_voltage);
    safe = EmbeddedOutput{config_.safe_voltage, config_.safe_voltage / config_.amplifier_gain,
                          force, velocity_, latched_};
    return false;
  }
  bump_offset_ *= bump_decay_;
  force_out = force;
  return true;
}

EmbeddedOutput EmbeddedController::drive(double force, double effective_demand,
                                         double& effective_applied) noexcept {
  // The effective voltage asked for; with a compensation, the voltage that produces it.
  double voltage = effective_demand;
  if (!compensation_.is_identity()) voltage = compensation_.inverse(voltage);
  if (!std::isfinite(voltage)) {
    // A decoupling or a compensation that overflowed (validation bounds both: the last line of
    // defence, never a NaN on the wire): the safe voltage, latched as a non-finite force.
    latched_ |= kFaultNonFiniteForce | kFaultLatched;
    effective_applied = compensation_.step(config_.safe_voltage);
    return EmbeddedOutput{config_.safe_voltage, config_.safe_voltage / config_.amplifier_gain,
                          force, velocity_, latched_};
  }
  std::uint32_t status = kStatusOk;
  if (voltage > config_.voltage_max) {
    voltage = config_.voltage_max;
    status |= kStatusSaturated;
  } else if (voltage < config_.voltage_min) {
    voltage = config_.voltage_min;
    status |= kStatusSaturated;
  }
  effective_applied = compensation_.step(voltage);
  return EmbeddedOutput{voltage, voltage / config_.amplifier_gain, force, velocity_, status};
}

void EmbeddedController::record_applied_force(double force) noexcept {
  if (config_.law != EmbeddedLaw::kObserver) return;
  // The observer is told the force actually applied (after the clamp, through the model).
  for (int j = 15; j > 0; --j) applied_[j] = applied_[j - 1];
  applied_[0] = force;
}

void EmbeddedController::track(const PositionSample& sample, std::uint32_t& newest,
                               int& stale_steps, double& value, int& frozen_steps) noexcept {
  // Newer than the newest seen, modulo 2^32: a wrapped counter still advances.
  const bool fresh = static_cast<std::int32_t>(sample.sequence - newest) > 0;
  if (!fresh) {
    ++stale_steps;
    return;
  }
  stale_steps = 0;
  newest = sample.sequence;
  frozen_steps = sample.position == value ? frozen_steps + 1 : 0;
  value = sample.position;
}

bool EmbeddedController::trip(std::uint32_t faults) noexcept {
  const std::uint32_t external = faults & kFaultExternalMask;
  if (!external) return false;
  latched_ |= external | kFaultLatched;
  return true;
}

bool EmbeddedController::set_gains(double Kt, double bt) noexcept {
  if (!positive(Kt) || !non_negative(bt)) return false;
  const double before = law(last_tip_, last_actuator_);
  config_.Kt = Kt;
  config_.bt = bt;
  if (started_) bump_offset_ += before - law(last_tip_, last_actuator_);
  return true;
}

bool EmbeddedController::set_target(double target) noexcept {
  if (!std::isfinite(target)) return false;
  const double before = law(last_tip_, last_actuator_);
  const bool jump = std::abs(target - target_) > config_.bumpless_threshold;
  target_ = target;
  if (started_ && jump) bump_offset_ += before - law(last_tip_, last_actuator_);
  return true;
}

void EmbeddedController::reset() noexcept {
  latched_ = 0;
  started_ = false;
  velocity_ = 0.0;
  bump_offset_ = 0.0;
  tip_stale_steps_ = 0;
  actuator_stale_steps_ = 0;
  tip_frozen_steps_ = 0;
  actuator_frozen_steps_ = 0;
}

}  // namespace phrod
