// The FMI 3.0 Co-Simulation functions of phrod's FMUs (compiled with PHROD_FMU_FMI3 into an
// FMU's FMI 3.0 binary beside fmi2_instance.cpp's helpers): the same instance, model hooks and
// value checks as the FMI 2.0 binary (fmi2_instance.hpp), behind FMI 3.0's calls. What differs:
//  - value references: FMI 3.0 has one space for all types, so an Int32 variable's is the FMI
//    2.0 Integer reference plus kInt32ReferenceBase (model_description3.cpp writes the same);
//  - the host's callbacks: a log-message callback and no memory functions, so the instance
//    carries FMI 2.0-shaped callbacks that forward the hooks' messages to it and allocate with
//    calloc/free;
//  - the resource location is a folder path, not a URI (start_values.txt is read from it);
//  - fmi3DoStep reports no event, no early return, and the step's end as the last successful
//    time.
// Every FMI 3.0 function the FMU does not provide (Model Exchange, Scheduled Execution, the
// other types, clocks, states, derivatives) is exported, logs "not supported" and returns
// fmi3Error (their signatures are fmi3FunctionTypes.h's).
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "fmi2_instance.hpp"
#include "fmi3Functions.h"

namespace phrod::fmu {
namespace {

// What an FMI 3.0 instance holds besides the model's instance (placed after it).
struct Fmi3Host {
  fmi3InstanceEnvironment environment;
  fmi3LogMessageCallback log_message;
};

std::size_t host_offset() {
  const std::size_t align = alignof(Fmi3Host);
  return (instance_size() + align - 1) / align * align;
}

// The FMI 2.0 logger the hooks call (through log_message: a "%s" format and one string),
// forwarded to the FMI 3.0 host's callback with the same status value (fmi2OK..fmi2Fatal equal
// fmi3OK..fmi3Fatal).
void forward_log(fmi2ComponentEnvironment environment, fmi2String, fmi2Status status,
                 fmi2String category, fmi2String format, ...) {
  const Fmi3Host* host = static_cast<const Fmi3Host*>(environment);
  if (!host || !host->log_message) return;
  char text[1024];
  va_list args;
  va_start(args, format);
  std::vsnprintf(text, sizeof(text), format, args);
  va_end(args);
  host->log_message(host->environment, static_cast<fmi3Status>(status), category, text);
}

void* allocate_zeroed(size_t count, size_t size) { return std::calloc(count, size); }

// The folder path as the file: URI load_start_values reads ('%' escaped so none is decoded).
std::string folder_uri(const char* path) {
  std::string uri = "file://";
  for (const char* p = path; *p; ++p) {
    if (*p == '%') {
      uri += "%25";
    } else {
      uri += *p;
    }
  }
  return uri;
}

fmi3Status as_fmi3(fmi2Status status) { return static_cast<fmi3Status>(status); }

fmi3Status unsupported(fmi3Instance component, const char* function) {
  InstanceBase* instance = static_cast<InstanceBase*>(component);
  if (!instance) return fmi3Error;
  fail(instance, "not supported by this FMU (see its modelDescription.xml capabilities)", function);
  return fmi3Error;
}

// fmi3Get/SetFloat64/Int32's arrays: scalars only, so nValues equals nValueReferences; the
// references mapped to the FMI 2.0 spaces (nullptr and a logged refusal when one is not of the
// type).
bool same_length(InstanceBase* instance, size_t references, size_t values, const char* function) {
  if (references == values) return true;
  fail(instance, "nValues = %zu differs from nValueReferences = %zu (this FMU has no arrays)",
       function, values, references);
  return false;
}

}  // namespace
}  // namespace phrod::fmu

using phrod::fmu::fail;
using phrod::fmu::InstanceBase;
using phrod::fmu::kInt32ReferenceBase;
using phrod::fmu::Mode;

namespace {

InstanceBase* base_of(fmi3Instance instance) { return static_cast<InstanceBase*>(instance); }

fmi2CallbackFunctions callbacks_for(phrod::fmu::Fmi3Host* host) {
  fmi2CallbackFunctions callbacks{};
  callbacks.logger = phrod::fmu::forward_log;
  callbacks.allocateMemory = phrod::fmu::allocate_zeroed;
  callbacks.freeMemory = std::free;
  callbacks.stepFinished = nullptr;
  callbacks.componentEnvironment = host;
  return callbacks;
}

fmi3Instance refuse(fmi3InstanceEnvironment environment, fmi3LogMessageCallback log,
                    const char* text) {
  if (log) {
    char message[512];
    std::snprintf(message, sizeof(message), "fmi3InstantiateCoSimulation: %s", text);
    log(environment, fmi3Error, "logStatusError", message);
  }
  return nullptr;
}

// The FMI 2.0 references of an Int32 call's FMI 3.0 ones, in a bounded buffer.
constexpr size_t kMaxReferences = 256;

bool int32_references(InstanceBase* instance, const fmi3ValueReference references[], size_t count,
                      size_t values, fmi2ValueReference out[], const char* function) {
  if (!instance) return false;
  if (!phrod::fmu::same_length(instance, count, values, function)) return false;
  if (count > kMaxReferences) {
    fail(instance, "%zu value references in one call: at most %zu", function, count,
         kMaxReferences);
    return false;
  }
  if (count > 0 && !references) {
    fail(instance, "a NULL array", function);
    return false;
  }
  for (size_t i = 0; i < count; ++i) {
    if (references[i] < kInt32ReferenceBase) {
      fail(instance, "value reference %u is not an Int32 variable", function,
           static_cast<unsigned>(references[i]));
      return false;
    }
    out[i] = references[i] - kInt32ReferenceBase;
  }
  return true;
}

}  // namespace

extern "C" {

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t,
                               const fmi3String[]) {
  InstanceBase* base = base_of(instance);
  if (!base) return fmi3Error;
  base->debug_logging = loggingOn;
  return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String, fmi3String, fmi3String, fmi3Boolean,
                                          fmi3Boolean, fmi3InstanceEnvironment environment,
                                          fmi3LogMessageCallback log) {
  return refuse(environment, log, "this is a Co-Simulation FMU; Model Exchange is not provided");
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String, fmi3String, fmi3String, fmi3Boolean,
                                               fmi3Boolean, fmi3InstanceEnvironment environment,
                                               fmi3LogMessageCallback log, fmi3ClockUpdateCallback,
                                               fmi3LockPreemptionCallback,
                                               fmi3UnlockPreemptionCallback) {
  return refuse(environment, log,
                "this is a Co-Simulation FMU; Scheduled Execution is not provided");
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference[],
                                         size_t, fmi3InstanceEnvironment environment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback) {
  const phrod::fmu::Model& model = phrod::fmu::this_model();
  if (eventModeUsed || earlyReturnAllowed) {
    return refuse(environment, logMessage,
                  "eventModeUsed and earlyReturnAllowed must be false (this FMU has no events "
                  "and steps in one piece)");
  }
  char token[39];
  phrod::fmu::model_guid(model, token);
  if (!instantiationToken || std::strcmp(instantiationToken, token) != 0) {
    return refuse(environment, logMessage,
                  "the instantiationToken does not match this binary's modelDescription.xml");
  }
  const std::size_t offset = phrod::fmu::host_offset();
  void* memory = std::calloc(1, offset + sizeof(phrod::fmu::Fmi3Host));
  if (!memory) return refuse(environment, logMessage, "out of memory");
  InstanceBase* instance = static_cast<InstanceBase*>(memory);
  auto* host = reinterpret_cast<phrod::fmu::Fmi3Host*>(static_cast<char*>(memory) + offset);
  host->environment = environment;
  host->log_message = logMessage;
  instance->model = &model;
  instance->callbacks = callbacks_for(host);
  std::snprintf(instance->name, sizeof(instance->name), "%s", instanceName ? instanceName : "");
  instance->debug_logging = loggingOn;
  instance->mode = Mode::kInstantiated;
  if (!phrod::fmu::attach(instance, &instance->callbacks)) {
    std::free(memory);
    return refuse(environment, logMessage, "out of memory");
  }
  char error[400];
  const std::string uri = resourcePath ? phrod::fmu::folder_uri(resourcePath) : std::string();
  if (phrod::fmu::load_start_values(instance, uri.c_str(), error, sizeof(error))[0]) {
    fmi3FreeInstance(instance);
    return refuse(environment, logMessage, error);
  }
  phrod::fmu::set_starts(instance);
  phrod::fmu::on_reset(instance);
  return instance;
}

void fmi3FreeInstance(fmi3Instance component) {
  InstanceBase* instance = base_of(component);
  if (!instance) return;
  phrod::fmu::detach(instance);
  std::free(instance->start_reals);
  std::free(instance->start_integers);
  std::free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance component, fmi3Boolean, fmi3Float64,
                                       fmi3Float64, fmi3Boolean, fmi3Float64) {
  InstanceBase* instance = base_of(component);
  if (!instance) return fmi3Error;
  if (instance->mode != Mode::kInstantiated) {
    fail(instance, "only allowed right after fmi3InstantiateCoSimulation or fmi3Reset",
         "fmi3EnterInitializationMode");
    return fmi3Error;
  }
  instance->mode = Mode::kInitialization;
  return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance component) {
  constexpr const char* kFunction = "fmi3ExitInitializationMode";
  InstanceBase* instance = base_of(component);
  if (!instance) return fmi3Error;
  if (instance->mode != Mode::kInitialization) {
    fail(instance, "only allowed in initialisation mode", kFunction);
    return fmi3Error;
  }
  const fmi2Status status = phrod::fmu::exit_initialization(instance, kFunction);
  if (status == fmi2OK) instance->mode = Mode::kStepping;
  return phrod::fmu::as_fmi3(status);
}

fmi3Status fmi3Terminate(fmi3Instance component) {
  InstanceBase* instance = base_of(component);
  if (!instance) return fmi3Error;
  instance->mode = Mode::kTerminated;
  return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance component) {
  InstanceBase* instance = base_of(component);
  if (!instance) return fmi3Error;
  instance->mode = Mode::kInstantiated;
  phrod::fmu::set_starts(instance);
  phrod::fmu::on_reset(instance);
  return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance component, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
  constexpr const char* kFunction = "fmi3DoStep";
  InstanceBase* instance = base_of(component);
  if (!instance) return fmi3Error;
  if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
  if (terminateSimulation) *terminateSimulation = fmi3False;
  if (earlyReturn) *earlyReturn = fmi3False;
  if (lastSuccessfulTime) *lastSuccessfulTime = currentCommunicationPoint;
  if (instance->mode != Mode::kStepping) {
    fail(instance, "only allowed after fmi3ExitInitializationMode and before fmi3Terminate",
         kFunction);
    return fmi3Error;
  }
  const fmi2Status status =
      phrod::fmu::do_step(instance, currentCommunicationPoint, communicationStepSize, kFunction);
  if (lastSuccessfulTime && (status == fmi2OK || status == fmi2Warning)) {
    *lastSuccessfulTime = currentCommunicationPoint + communicationStepSize;
  }
  return phrod::fmu::as_fmi3(status);
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
  constexpr const char* kFunction = "fmi3GetFloat64";
  if (!phrod::fmu::same_length(base_of(instance), nValueReferences, nValues, kFunction)) {
    return fmi3Error;
  }
  return phrod::fmu::as_fmi3(
      phrod::fmu::get_reals(instance, valueReferences, nValueReferences, values, kFunction));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
  constexpr const char* kFunction = "fmi3SetFloat64";
  if (!phrod::fmu::same_length(base_of(instance), nValueReferences, nValues, kFunction)) {
    return fmi3Error;
  }
  return phrod::fmu::as_fmi3(
      phrod::fmu::set_reals(instance, valueReferences, nValueReferences, values, kFunction));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
  constexpr const char* kFunction = "fmi3GetInt32";
  fmi2ValueReference references[kMaxReferences];
  if (!int32_references(base_of(instance), valueReferences, nValueReferences, nValues, references,
                        kFunction)) {
    return fmi3Error;
  }
  return phrod::fmu::as_fmi3(
      phrod::fmu::get_integers(instance, references, nValueReferences, values, kFunction));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
  constexpr const char* kFunction = "fmi3SetInt32";
  fmi2ValueReference references[kMaxReferences];
  if (!int32_references(base_of(instance), valueReferences, nValueReferences, nValues, references,
                        kFunction)) {
    return fmi3Error;
  }
  return phrod::fmu::as_fmi3(
      phrod::fmu::set_integers(instance, references, nValueReferences, values, kFunction));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
  return phrod::fmu::unsupported(instance, "fmi3EnterEventMode");
}

fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3Float32[],
                          size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetFloat32");
}

fmi3Status fmi3GetInt8(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3Int8[],
                       size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetInt8");
}

fmi3Status fmi3GetUInt8(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3UInt8[],
                        size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetUInt8");
}

fmi3Status fmi3GetInt16(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3Int16[],
                        size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetInt16");
}

fmi3Status fmi3GetUInt16(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3UInt16[],
                         size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetUInt16");
}

fmi3Status fmi3GetUInt32(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3UInt32[],
                         size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetUInt32");
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3Int64[],
                        size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetInt64");
}

fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3UInt64[],
                         size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetUInt64");
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3Boolean[],
                          size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetBoolean");
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3String[],
                         size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetString");
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference[], size_t, size_t[],
                         fmi3Binary[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3Clock[]) {
  return phrod::fmu::unsupported(instance, "fmi3GetClock");
}

fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference[], size_t,
                          const fmi3Float32[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetFloat32");
}

fmi3Status fmi3SetInt8(fmi3Instance instance, const fmi3ValueReference[], size_t, const fmi3Int8[],
                       size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetInt8");
}

fmi3Status fmi3SetUInt8(fmi3Instance instance, const fmi3ValueReference[], size_t,
                        const fmi3UInt8[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetUInt8");
}

fmi3Status fmi3SetInt16(fmi3Instance instance, const fmi3ValueReference[], size_t,
                        const fmi3Int16[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetInt16");
}

fmi3Status fmi3SetUInt16(fmi3Instance instance, const fmi3ValueReference[], size_t,
                         const fmi3UInt16[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetUInt16");
}

fmi3Status fmi3SetUInt32(fmi3Instance instance, const fmi3ValueReference[], size_t,
                         const fmi3UInt32[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetUInt32");
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference[], size_t,
                        const fmi3Int64[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetInt64");
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference[], size_t,
                         const fmi3UInt64[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetUInt64");
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference[], size_t,
                          const fmi3Boolean[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetBoolean");
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference[], size_t,
                         const fmi3String[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetString");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference[], size_t, const size_t[],
                         const fmi3Binary[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetBinary");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference[], size_t,
                        const fmi3Clock[]) {
  return phrod::fmu::unsupported(instance, "fmi3SetClock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference, size_t*) {
  return phrod::fmu::unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference, size_t[],
                                       fmi3ValueReference[], size_t[], fmi3DependencyKind[],
                                       size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState*) {
  return phrod::fmu::unsupported(instance, "fmi3GetFMUState");
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState) {
  return phrod::fmu::unsupported(instance, "fmi3SetFMUState");
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState*) {
  return phrod::fmu::unsupported(instance, "fmi3FreeFMUState");
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState, size_t*) {
  return phrod::fmu::unsupported(instance, "fmi3SerializedFMUStateSize");
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState, fmi3Byte[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SerializeFMUState");
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte[], size_t, fmi3FMUState*) {
  return phrod::fmu::unsupported(instance, "fmi3DeserializeFMUState");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                        const fmi3ValueReference[], size_t, const fmi3Float64[],
                                        size_t, fmi3Float64[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                    const fmi3ValueReference[], size_t, const fmi3Float64[], size_t,
                                    fmi3Float64[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
  return phrod::fmu::unsupported(instance, "fmi3EnterConfigurationMode");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
  return phrod::fmu::unsupported(instance, "fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                  fmi3Float64[], fmi3IntervalQualifier[]) {
  return phrod::fmu::unsupported(instance, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                   fmi3UInt64[], fmi3UInt64[], fmi3IntervalQualifier[]) {
  return phrod::fmu::unsupported(instance, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t,
                               fmi3Float64[]) {
  return phrod::fmu::unsupported(instance, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                fmi3UInt64[], fmi3UInt64[]) {
  return phrod::fmu::unsupported(instance, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                  const fmi3Float64[]) {
  return phrod::fmu::unsupported(instance, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                   const fmi3UInt64[], const fmi3UInt64[]) {
  return phrod::fmu::unsupported(instance, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t,
                               const fmi3Float64[]) {
  return phrod::fmu::unsupported(instance, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                const fmi3UInt64[], const fmi3UInt64[]) {
  return phrod::fmu::unsupported(instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
  return phrod::fmu::unsupported(instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean*, fmi3Boolean*, fmi3Boolean*,
                                    fmi3Boolean*, fmi3Boolean*, fmi3Float64*) {
  return phrod::fmu::unsupported(instance, "fmi3UpdateDiscreteStates");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
  return phrod::fmu::unsupported(instance, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean, fmi3Boolean*,
                                       fmi3Boolean*) {
  return phrod::fmu::unsupported(instance, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64) {
  return phrod::fmu::unsupported(instance, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t*) {
  return phrod::fmu::unsupported(instance, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t*) {
  return phrod::fmu::unsupported(instance, "fmi3GetNumberOfContinuousStates");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
  return phrod::fmu::unsupported(instance, "fmi3EnterStepMode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                    const fmi3Int32[], fmi3Float64[], size_t) {
  return phrod::fmu::unsupported(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference, fmi3Float64) {
  return phrod::fmu::unsupported(instance, "fmi3ActivateModelPartition");
}

}  // extern "C"
