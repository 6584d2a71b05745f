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
// (phrod_controller_set_gains, bumpless); everything else is fixed after initialisation.
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "fmi2Functions.h"
#include "phrod/control/c_api.h"
#include "variables.hpp"

namespace {

using phrod::fmu::Causality;
using phrod::fmu::Rule;
using phrod::fmu::Type;
using phrod::fmu::Variability;
using phrod::fmu::Variable;
namespace vr = phrod::fmu;

constexpr int kAxes = 2;
// Every fault bit (frozen samples and a non-finite force included), not only the first four.
constexpr std::uint32_t kFaultBits = PHROD_FAULT_MASK;

enum class Mode { kInstantiated, kInitialization, kStepping, kTerminated };

struct Instance {
  fmi2CallbackFunctions callbacks;
  char name[128];
  bool debug_logging;
  Mode mode;
  double reals[vr::kRealCount];
  fmi2Integer integers[vr::kIntegerCount];
  void* memory[kAxes];  // as allocated
  phrod_controller* axis[kAxes];
  std::uint32_t sequence;
  char message[512];
};

void log_message(Instance* instance, fmi2Status status, const char* category, const char* format,
                 ...) {
  if (!instance->callbacks.logger) return;
  if (status == fmi2OK && !instance->debug_logging) return;
  va_list args;
  va_start(args, format);
  std::vsnprintf(instance->message, sizeof(instance->message), format, args);
  va_end(args);
  // The message goes through "%s": a '%' in it is never read as a format by the host.
  instance->callbacks.logger(instance->callbacks.componentEnvironment, instance->name, status,
                             category, "%s", instance->message);
}

// Logs "function: sentence" as an error and returns fmi2Error.
fmi2Status fail(Instance* instance, const char* format, const char* function, ...) {
  if (!instance || !instance->callbacks.logger) return fmi2Error;
  char text[400];
  va_list args;
  va_start(args, function);
  std::vsnprintf(text, sizeof(text), format, args);
  va_end(args);
  log_message(instance, fmi2Error, "logStatusError", "%s: %s", function, text);
  return fmi2Error;
}

void* allocate(const fmi2CallbackFunctions* callbacks, std::size_t size) {
  return callbacks->allocateMemory ? callbacks->allocateMemory(1, size) : std::calloc(1, size);
}

void release(const fmi2CallbackFunctions* callbacks, void* memory) {
  if (!memory) return;
  if (callbacks->freeMemory) {
    callbacks->freeMemory(memory);
  } else {
    std::free(memory);
  }
}

void set_starts(Instance* instance) {
  for (const Variable& v : vr::kVariables) {
    for (int i = 0; i < v.count; ++i) {
      const double start = vr::start_value(v, i);
      if (v.type == Type::kReal) {
        instance->reals[v.value_reference + i] = start;
      } else {
        instance->integers[v.value_reference + i] = static_cast<fmi2Integer>(start);
      }
    }
  }
}

// The name of element vr of row v ("Kt", "model_a[3]") into buffer.
const char* element_name(const Variable& v, std::uint32_t reference, char* buffer,
                         std::size_t size) {
  if (v.count == 1) return v.name;
  std::snprintf(buffer, size, "%s[%u]", v.name,
                static_cast<unsigned>(reference - v.value_reference));
  return buffer;
}

// Empty when `value` obeys the row's rule, else the valid range.
const char* rule_violation(const Variable& v, double value) {
  switch (v.rule) {
    case Rule::kAnything:
      return "";
    case Rule::kFinite:
      return std::isfinite(value) ? "" : "finite";
    case Rule::kPositive:
      return std::isfinite(value) && value > 0.0 ? "" : "finite and > 0";
    case Rule::kNonNegative:
      return std::isfinite(value) && value >= 0.0 ? "" : "finite and >= 0";
    case Rule::kRange:
      return value >= v.min && value <= v.max ? "" : "in [min, max]";
  }
  return "";
}

// Whether the variable may be set in the instance's current mode; a sentence if not.
const char* settable(const Instance* instance, const Variable& v) {
  if (v.causality == Causality::kOutput) return "it is an output";
  if (instance->mode == Mode::kTerminated) return "the instance is terminated";
  if (v.causality == Causality::kParameter && v.variability == Variability::kFixed &&
      instance->mode == Mode::kStepping) {
    return "it is a fixed parameter and initialisation has ended";
  }
  return "";
}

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

Instance* as_instance(fmi2Component component) { return static_cast<Instance*>(component); }

template <typename Value>
fmi2Status set_values(fmi2Component component, const fmi2ValueReference references[], size_t count,
                      const Value values[], Type type, const char* function) {
  Instance* instance = as_instance(component);
  if (!instance) return fmi2Error;
  if (count > 0 && (!references || !values)) return fail(instance, "a NULL array", function);
  // Checked first, then assigned: a refused call changes nothing.
  for (size_t i = 0; i < count; ++i) {
    const Variable* v = vr::find_variable(type, references[i]);
    char name[64];
    if (!v) {
      return fail(instance, "value reference %u is not a variable of this type", function,
                  static_cast<unsigned>(references[i]));
    }
    const char* label = element_name(*v, references[i], name, sizeof(name));
    const char* refusal = settable(instance, *v);
    if (refusal[0] != '\0') return fail(instance, "%s cannot be set: %s", function, label, refusal);
    const double value = static_cast<double>(values[i]);
    const char* range = rule_violation(*v, value);
    if (range[0] != '\0') {
      if (v->rule == Rule::kRange) {
        return fail(instance, "%s = %.17g is invalid: it must lie in %.0f..%.0f", function, label,
                    value, v->min, v->max);
      }
      return fail(instance, "%s = %.17g is invalid: it must be %s", function, label, value, range);
    }
  }
  for (size_t i = 0; i < count; ++i) {
    if (type == Type::kReal) {
      instance->reals[references[i]] = static_cast<double>(values[i]);
    } else {
      instance->integers[references[i]] = static_cast<fmi2Integer>(values[i]);
    }
  }
  // Kt and bt set between steps take effect at the next step, bumplessly.
  if (type == Type::kReal && instance->mode == Mode::kStepping) {
    for (size_t i = 0; i < count; ++i) {
      if (references[i] != vr::kKt && references[i] != vr::kBt) continue;
      for (int a = 0; a < kAxes; ++a) {
        if (phrod_controller_set_gains(instance->axis[a], instance->reals[vr::kKt],
                                       instance->reals[vr::kBt]) != PHROD_OK) {
          return fail(instance, "%s", function, phrod_last_error());
        }
      }
      break;
    }
  }
  return fmi2OK;
}

template <typename Value>
fmi2Status get_values(fmi2Component component, const fmi2ValueReference references[], size_t count,
                      Value values[], Type type, const char* function) {
  Instance* instance = as_instance(component);
  if (!instance) return fmi2Error;
  if (count > 0 && (!references || !values)) return fail(instance, "a NULL array", function);
  for (size_t i = 0; i < count; ++i) {
    if (!vr::find_variable(type, references[i])) {
      return fail(instance, "value reference %u is not a variable of this type", function,
                  static_cast<unsigned>(references[i]));
    }
    values[i] = type == Type::kReal ? static_cast<Value>(instance->reals[references[i]])
                                    : static_cast<Value>(instance->integers[references[i]]);
  }
  return fmi2OK;
}

fmi2Status unsupported(fmi2Component component, const char* function) {
  Instance* instance = as_instance(component);
  if (!instance) return fmi2Error;
  return fail(instance, "not supported by this FMU (see its modelDescription.xml capabilities)",
              function);
}

}  // namespace

extern "C" {

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t, const fmi2String[]) {
  Instance* instance = as_instance(c);
  if (!instance) return fmi2Error;
  instance->debug_logging = loggingOn == fmi2True;
  return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String, const fmi2CallbackFunctions* functions, fmi2Boolean,
                              fmi2Boolean loggingOn) {
  if (!functions) return nullptr;
  const auto refuse = [&](const char* text) -> fmi2Component {
    if (functions->logger) {
      functions->logger(functions->componentEnvironment, instanceName ? instanceName : "",
                        fmi2Error, "logStatusError", "fmi2Instantiate: %s", text);
    }
    return nullptr;
  };
  if (fmuType != fmi2CoSimulation) {
    return refuse("phrod_controller is a Co-Simulation FMU; Model Exchange is not provided");
  }
  char guid[39];
  phrod::fmu::model_guid(guid);
  if (!fmuGUID || std::strcmp(fmuGUID, guid) != 0) {
    return refuse("the GUID does not match this binary's modelDescription.xml");
  }
  Instance* instance = static_cast<Instance*>(allocate(functions, sizeof(Instance)));
  if (!instance) return refuse("out of memory");
  std::memset(instance, 0, sizeof(Instance));
  instance->callbacks = *functions;
  std::snprintf(instance->name, sizeof(instance->name), "%s", instanceName ? instanceName : "");
  instance->debug_logging = loggingOn == fmi2True;
  instance->mode = Mode::kInstantiated;
  // Each controller in its own block, aligned by hand to phrod_controller_alignment().
  const std::size_t alignment = phrod_controller_alignment();
  for (int a = 0; a < kAxes; ++a) {
    instance->memory[a] = allocate(functions, phrod_controller_size() + alignment);
    if (!instance->memory[a]) {
      for (int b = 0; b < a; ++b) release(functions, instance->memory[b]);
      release(functions, instance);
      return refuse("out of memory");
    }
  }
  set_starts(instance);
  rest_outputs(instance);
  return instance;
}

void fmi2FreeInstance(fmi2Component c) {
  Instance* instance = as_instance(c);
  if (!instance) return;
  const fmi2CallbackFunctions callbacks = instance->callbacks;
  // The controllers live in instance->memory (placed by phrod_controller_init): nothing to free.
  for (void* memory : instance->memory) release(&callbacks, memory);
  release(&callbacks, instance);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                               fmi2Real) {
  Instance* instance = as_instance(c);
  if (!instance) return fmi2Error;
  if (instance->mode != Mode::kInstantiated) {
    return fail(instance, "only allowed right after fmi2Instantiate or fmi2Reset",
                "fmi2SetupExperiment");
  }
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  Instance* instance = as_instance(c);
  if (!instance) return fmi2Error;
  if (instance->mode != Mode::kInstantiated) {
    return fail(instance, "only allowed right after fmi2Instantiate or fmi2Reset",
                "fmi2EnterInitializationMode");
  }
  instance->mode = Mode::kInitialization;
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  constexpr const char* kFunction = "fmi2ExitInitializationMode";
  Instance* instance = as_instance(c);
  if (!instance) return fmi2Error;
  if (instance->mode != Mode::kInitialization) {
    return fail(instance, "only allowed in initialisation mode", kFunction);
  }
  const phrod_controller_config config = configuration(instance);
  phrod_tube_model model;
  const bool compensated = compensation(instance, &model);
  const std::size_t alignment = phrod_controller_alignment();
  for (int a = 0; a < kAxes; ++a) {
    const std::uintptr_t address = reinterpret_cast<std::uintptr_t>(instance->memory[a]);
    void* aligned = reinterpret_cast<void*>((address + alignment - 1) / alignment * alignment);
    if (phrod_controller_init(aligned, phrod_controller_size(), &config, &instance->axis[a]) !=
        PHROD_OK) {
      return fail(instance, "the parameters are not a valid controller: %s", kFunction,
                  phrod_last_error());
    }
    if (compensated && phrod_controller_set_compensation(instance->axis[a], &model) != PHROD_OK) {
      return fail(instance, "the compensation parameters are invalid: %s", kFunction,
                  phrod_last_error());
    }
    const double target = instance->reals[vr::kRefX + a];
    if (std::isfinite(target)) phrod_controller_set_target(instance->axis[a], target);
  }
  instance->sequence = 0;
  rest_outputs(instance);
  instance->mode = Mode::kStepping;
  log_message(instance, fmi2OK, "logAll", "initialised: law %d, sample period %.17g s",
              static_cast<int>(config.law), config.sample_period);
  return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
  Instance* instance = as_instance(c);
  if (!instance) return fmi2Error;
  instance->mode = Mode::kTerminated;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  Instance* instance = as_instance(c);
  if (!instance) return fmi2Error;
  instance->mode = Mode::kInstantiated;
  for (phrod_controller*& axis : instance->axis) axis = nullptr;
  set_starts(instance);
  rest_outputs(instance);
  return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
  return get_values(c, vr, nvr, value, Type::kReal, "fmi2GetReal");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
  return get_values(c, vr, nvr, value, Type::kInteger, "fmi2GetInteger");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference[], size_t nvr, fmi2Boolean[]) {
  if (nvr == 0) return fmi2OK;
  return fail(as_instance(c), "this FMU has no Boolean variable", "fmi2GetBoolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference[], size_t nvr, fmi2String[]) {
  if (nvr == 0) return fmi2OK;
  return fail(as_instance(c), "this FMU has no String variable", "fmi2GetString");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
  return set_values(c, vr, nvr, value, Type::kReal, "fmi2SetReal");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
  return set_values(c, vr, nvr, value, Type::kInteger, "fmi2SetInteger");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference[], size_t nvr,
                          const fmi2Boolean[]) {
  if (nvr == 0) return fmi2OK;
  return fail(as_instance(c), "this FMU has no Boolean variable", "fmi2SetBoolean");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference[], size_t nvr,
                         const fmi2String[]) {
  if (nvr == 0) return fmi2OK;
  return fail(as_instance(c), "this FMU has no String variable", "fmi2SetString");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate*) {
  return unsupported(c, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate) {
  return unsupported(c, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate*) {
  return unsupported(c, "fmi2FreeFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate, size_t*) {
  return unsupported(c, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate, fmi2Byte[], size_t) {
  return unsupported(c, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte[], size_t, fmi2FMUstate*) {
  return unsupported(c, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference[], size_t,
                                        const fmi2ValueReference[], size_t, const fmi2Real[],
                                        fmi2Real[]) {
  return unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference[], size_t,
                                       const fmi2Integer[], const fmi2Real[]) {
  return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference[], size_t,
                                        const fmi2Integer[], fmi2Real[]) {
  return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean) {
  constexpr const char* kFunction = "fmi2DoStep";
  Instance* instance = as_instance(c);
  if (!instance) return fmi2Error;
  if (instance->mode != Mode::kStepping) {
    return fail(instance, "only allowed after fmi2ExitInitializationMode and before fmi2Terminate",
                kFunction);
  }
  double* r = instance->reals;
  const double period = r[vr::kSamplePeriod];
  // The step must be the controller's period (to a few ulps of the host's own arithmetic).
  if (!(std::fabs(communicationStepSize - period) <= 1e-9 * period)) {
    return fail(instance,
                "communicationStepSize = %.17g s at t = %.17g s is refused: this FMU steps only "
                "at its sample period %.17g s",
                kFunction, communicationStepSize, currentCommunicationPoint, period);
  }
  fmi2Status status = fmi2OK;
  const std::uint32_t sequence = ++instance->sequence;
  std::uint32_t faults = 0;
  for (int a = 0; a < kAxes; ++a) {
    const double target = r[vr::kRefX + a];
    if (!std::isfinite(target)) {
      log_message(instance, fmi2Warning, "logStatusWarning",
                  "fmi2DoStep: ref_%c = %g is not finite; the last setpoint is kept", "xy"[a],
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

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind, fmi2Status*) {
  return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind, fmi2Real*) {
  return unsupported(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind, fmi2Integer*) {
  return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind, fmi2Boolean*) {
  return unsupported(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind, fmi2String*) {
  return unsupported(c, "fmi2GetStringStatus");
}

}  // extern "C"
