// The embedded controller (include/phrod/control/c_api.h) as an FMI 2.0 Co-Simulation FMU: two
// axes (x, y) sharing one configuration, each a phrod_controller placed in memory allocated at
// fmi2Instantiate, so fmi2DoStep allocates nothing.
//
// Life cycle (FMI 2.0 §4.2.4): parameters are set after fmi2Instantiate; fmi2ExitInitialization
// Mode builds both controllers from them with phrod_controller_init (the C API's check, its
// sentence logged on failure) and the compensation with phrod_controller_set_compensation.
// fmi2DoStep(t, h) takes the inputs set before it as this period's samples (a fresh sequence
// number each step), sets the setpoints, runs phrod_controller_step on each axis and leaves the
// results in the outputs, held over the next period. h must equal sample_period.
//
// Every value set is checked against its row of variables.hpp (fmi2Error and a logged sentence
// naming the variable, its value and the valid range); Kt and bt are tunable between steps
// (phrod_controller_set_gains, bumpless); everything else is fixed after initialisation. The
// FMI functions every phrod FMU shares (getters, setters, the unsupported ones) are in
// fmu/common/fmi2_instance.cpp.
#include <cmath>
#include <cstdint>
#include <cstring>

#include "fmi2_instance.hpp"
#include "phrod/control/c_api.h"
#include "variables.hpp"

namespace {

using phrod::fmu::fail;
using phrod::fmu::InstanceBase;
using phrod::fmu::log_message;
using phrod::fmu::Mode;
namespace vr = phrod::fmu;

constexpr int kAxes = 2;
// Every fault bit (frozen samples and a non-finite force included), not only the first four.
constexpr std::uint32_t kFaultBits = PHROD_FAULT_MASK;

struct Instance {
  InstanceBase base;  // first: the fmi2Component points at it (fmi2_instance.hpp)
  double reals[vr::kRealCount];
  fmi2Integer integers[vr::kIntegerCount];
  void* memory[kAxes];  // as allocated
  phrod_controller* axis[kAxes];
  std::uint32_t sequence;
};

phrod_controller_config configuration(const Instance* instance) {
  const double* r = instance->reals;
  const fmi2Integer* n = instance->integers;
  phrod_controller_config c;
  phrod_controller_default_config(&c);
  c.sample_period = r[vr::kSamplePeriod];
  c.stiffness = r[vr::kStiffness];
  c.damping = r[vr::kDamping];
  c.force_factor = r[vr::kForceFactor];
  c.kt = r[vr::kKt];
  c.bt = r[vr::kBt];
  c.velocity_cutoff_hz = r[vr::kVelocityCutoff];
  c.voltage_min = r[vr::kVoltageMin];
  c.voltage_max = r[vr::kVoltageMax];
  c.amplifier_gain = r[vr::kAmplifierGain];
  c.sensor_min = r[vr::kSensorMin];
  c.sensor_max = r[vr::kSensorMax];
  c.max_stale_steps = n[vr::kMaxStaleSteps];
  c.bumpless_time_constant = r[vr::kBumplessTimeConstant];
  c.safe_voltage = r[vr::kSafeVoltage];
  c.law = n[vr::kLaw];
  c.modal_gain = r[vr::kModalGain];
  for (int k = 0; k < 16; ++k) c.model_a[k] = r[vr::kModelA + k];
  for (int k = 0; k < 4; ++k) c.model_b[k] = r[vr::kModelB + k];
  c.force_noise = r[vr::kForceNoise];
  c.mode_noise = r[vr::kModeNoise];
  c.sensor_noise = r[vr::kSensorNoise];
  c.latency_periods = n[vr::kLatencyPeriods];
  c.bumpless_threshold = r[vr::kBumplessThreshold];
  return c;
}

// The compensation the parameters describe; true when it is not the identity.
bool compensation(const Instance* instance, phrod_tube_model* model) {
  const double* r = instance->reals;
  phrod_tube_model_identity(model);
  model->play_count = instance->integers[vr::kPlayCount];
  model->creep_term_count = instance->integers[vr::kCreepTermCount];
  for (int i = 0; i < 16; ++i) {
    model->thresholds[i] = r[vr::kThresholds + i];
    model->weights[i] = r[vr::kWeights + i];
  }
  for (int k = 0; k < 8; ++k) {
    model->creep_weights[k] = r[vr::kCreepWeights + k];
    model->creep_time_constants[k] = r[vr::kCreepTimeConstants + k];
  }
  model->gain = r[vr::kCompensationGain];
  return !(model->play_count == 1 && model->thresholds[0] == 0.0 && model->weights[0] == 1.0 &&
           model->creep_term_count == 0 && model->gain == 1.0);
}

// The outputs before the first step: the safe voltage, no status.
void rest_outputs(Instance* instance) {
  double* r = instance->reals;
  for (int a = 0; a < kAxes; ++a) {
    r[vr::kVoltageX + a] = r[vr::kSafeVoltage];
    r[vr::kCommandX + a] = r[vr::kSafeVoltage] / r[vr::kAmplifierGain];
    r[vr::kForceX + a] = 0.0;
    r[vr::kTubeVelocityX + a] = 0.0;
    instance->integers[vr::kStatusX + a] = 0;
  }
  instance->integers[vr::kFault] = 0;
}

// The instance an fmi2Component (or its InstanceBase, the first member) points at.
Instance* as_instance(void* component) { return static_cast<Instance*>(component); }

}  // namespace

namespace phrod::fmu {

// Kt and bt set between steps take effect at the next step, bumplessly.
fmi2Status on_reals_set(InstanceBase* base, const fmi2ValueReference references[],
                        std::size_t count, const char* function) {
  Instance* instance = as_instance(base);
  if (instance->base.mode != Mode::kStepping) return fmi2OK;
  for (std::size_t i = 0; i < count; ++i) {
    if (references[i] != kKt && references[i] != kBt) continue;
    for (int a = 0; a < kAxes; ++a) {
      if (phrod_controller_set_gains(instance->axis[a], instance->reals[kKt],
                                     instance->reals[kBt]) != PHROD_OK) {
        return fail(base, "%s", function, phrod_last_error());
      }
    }
    break;
  }
  return fmi2OK;
}

// Builds both controllers from the parameters (the C API's checks).
fmi2Status exit_initialization(InstanceBase* base, const char* function) {
  Instance* instance = as_instance(base);
  const phrod_controller_config config = configuration(instance);
  phrod_tube_model model;
  const bool compensated = compensation(instance, &model);
  const std::size_t alignment = phrod_controller_alignment();
  for (int a = 0; a < kAxes; ++a) {
    const std::uintptr_t address = reinterpret_cast<std::uintptr_t>(instance->memory[a]);
    void* aligned = reinterpret_cast<void*>((address + alignment - 1) / alignment * alignment);
    if (phrod_controller_init(aligned, phrod_controller_size(), &config, &instance->axis[a]) !=
        PHROD_OK) {
      return fail(&instance->base, "the parameters are not a valid controller: %s", function,
                  phrod_last_error());
    }
    if (compensated && phrod_controller_set_compensation(instance->axis[a], &model) != PHROD_OK) {
      return fail(&instance->base, "the compensation parameters are invalid: %s", function,
                  phrod_last_error());
    }
    const double target = instance->reals[vr::kRefX + a];
    if (std::isfinite(target)) phrod_controller_set_target(instance->axis[a], target);
  }
  instance->sequence = 0;
  rest_outputs(instance);
  log_message(&instance->base, fmi2OK, "logAll", "initialised: law %d, sample period %.17g s",
              static_cast<int>(config.law), config.sample_period);
  return fmi2OK;
}

// The controllers are re-made at the next initialisation.
void on_reset(InstanceBase* base) {
  Instance* instance = as_instance(base);
  for (phrod_controller*& axis : instance->axis) axis = nullptr;
  rest_outputs(instance);
}

// One controller step per axis with this period's samples; h must be the sample period.
fmi2Status do_step(InstanceBase* base, double currentCommunicationPoint,
                   double communicationStepSize, const char* function) {
  Instance* instance = as_instance(base);
  double* r = instance->reals;
  const double period = r[vr::kSamplePeriod];
  // The step must be the controller's period (to a few ulps of the host's own arithmetic).
  if (!(std::fabs(communicationStepSize - period) <= 1e-9 * period)) {
    return fail(&instance->base,
                "communicationStepSize = %.17g s at t = %.17g s is refused: this FMU steps only "
                "at its sample period %.17g s",
                function, communicationStepSize, currentCommunicationPoint, period);
  }
  fmi2Status status = fmi2OK;
  const std::uint32_t sequence = ++instance->sequence;
  std::uint32_t faults = 0;
  for (int a = 0; a < kAxes; ++a) {
    const double target = r[vr::kRefX + a];
    if (!std::isfinite(target)) {
      log_message(&instance->base, fmi2Warning, "logStatusWarning",
                  "%s: ref_%c = %g is not finite; the last setpoint is kept", function, "xy"[a],
                  target);
      status = fmi2Warning;
    } else {
      phrod_controller_set_target(instance->axis[a], target);
    }
    phrod_output output;
    phrod_controller_step(instance->axis[a], phrod_sample{r[vr::kTipX + a], sequence},
                          phrod_sample{r[vr::kTubeX + a], sequence}, &output);
    r[vr::kVoltageX + a] = output.voltage;
    r[vr::kCommandX + a] = output.command;
    r[vr::kForceX + a] = output.force;
    r[vr::kTubeVelocityX + a] = output.actuator_velocity;
    instance->integers[vr::kStatusX + a] = static_cast<fmi2Integer>(output.status);
    faults |= output.status & kFaultBits;
  }
  instance->integers[vr::kFault] = static_cast<fmi2Integer>(faults);
  return status;
}

const Model& this_model() { return kControllerModel; }

std::size_t instance_size() { return sizeof(Instance); }

// Each controller in its own block, aligned by hand to phrod_controller_alignment().
bool attach(InstanceBase* base, const fmi2CallbackFunctions* functions) {
  Instance* instance = as_instance(base);
  instance->base.reals = instance->reals;
  instance->base.integers = instance->integers;
  const std::size_t alignment = phrod_controller_alignment();
  for (int a = 0; a < kAxes; ++a) {
    instance->memory[a] = allocate(functions, phrod_controller_size() + alignment);
    if (!instance->memory[a]) {
      for (int b = 0; b < a; ++b) release(functions, instance->memory[b]);
      return false;
    }
  }
  return true;
}

// The controllers live in instance->memory (placed by phrod_controller_init): nothing else.
void detach(InstanceBase* base) {
  Instance* instance = as_instance(base);
  for (void* memory : instance->memory) release(&base->callbacks, memory);
}

}  // namespace phrod::fmu
