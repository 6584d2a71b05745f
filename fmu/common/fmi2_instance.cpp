// The FMI 2.0 functions and helpers every phrod FMU shares (fmi2_instance.hpp): compiled into
// each FMU's binary, over the InstanceBase its instance starts with.
#include "fmi2_instance.hpp"

#include <cctype>
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace phrod::fmu {

void log_message(InstanceBase* instance, fmi2Status status, const char* category,
                 const char* format, ...) {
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

fmi2Status fail(InstanceBase* instance, const char* format, const char* function, ...) {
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

namespace {
// The number of value references of `type` in the model (one past the largest).
std::size_t reference_count(const Model& model, Type type) {
  std::size_t count = 0;
  for (std::size_t k = 0; k < model.rows; ++k) {
    const Variable& v = model.variables[k];
    if (v.type != type) continue;
    const std::size_t end = v.value_reference + static_cast<std::size_t>(v.count);
    if (end > count) count = end;
  }
  return count;
}

// The row and value reference of the scalar named `name` ("Kt", "model_a[3]"); nullptr if none.
const Variable* find_named(const Model& model, const char* name, std::uint32_t* reference) {
  char label[96];
  for (std::size_t k = 0; k < model.rows; ++k) {
    const Variable& v = model.variables[k];
    for (int i = 0; i < v.count; ++i) {
      const std::uint32_t vr = v.value_reference + static_cast<std::uint32_t>(i);
      if (std::strcmp(element_name(v, vr, label, sizeof(label)), name) == 0) {
        *reference = vr;
        return &v;
      }
    }
  }
  return nullptr;
}

// The local path of a file: URI ("file:///a/b", "file:/a/b", "file://localhost/a/b"), its
// %XX escapes decoded; false when it is not one.
bool uri_path(const char* uri, char* path, std::size_t size) {
  if (std::strncmp(uri, "file:", 5) != 0) return false;
  const char* p = uri + 5;
  if (std::strncmp(p, "///", 3) == 0) {
    p += 2;
  } else if (std::strncmp(p, "//localhost/", 12) == 0) {
    p += 11;
  } else if (std::strncmp(p, "//", 2) == 0) {
    return false;  // another host
  }
  std::size_t n = 0;
  for (; *p && n + 1 < size; ++p) {
    if (p[0] == '%' && std::isxdigit(static_cast<unsigned char>(p[1])) &&
        std::isxdigit(static_cast<unsigned char>(p[2]))) {
      const char hex[3] = {p[1], p[2], '\0'};
      path[n++] = static_cast<char>(std::strtol(hex, nullptr, 16));
      p += 2;
    } else {
      path[n++] = *p;
    }
  }
  path[n] = '\0';
  return *p == '\0';
}
}  // namespace

const char* load_start_values(InstanceBase* instance, const char* resource_location, char* error,
                              std::size_t size) {
  error[0] = '\0';
  if (!resource_location || resource_location[0] == '\0') return error;
  char path[4096];
  if (!uri_path(resource_location, path, sizeof(path))) return error;  // not a local folder
  const std::size_t length = std::strlen(path);
  std::snprintf(path + length, sizeof(path) - length, "%s%s",
                length > 0 && path[length - 1] == '/' ? "" : "/", kStartValuesFile);
  std::FILE* file = std::fopen(path, "r");
  if (!file) return error;  // a plain FMU: the table's start values
  const Model& model = *instance->model;
  const std::size_t reals = reference_count(model, Type::kReal);
  const std::size_t integers = reference_count(model, Type::kInteger);
  instance->start_reals =
      static_cast<double*>(allocate(&instance->callbacks, (reals ? reals : 1) * sizeof(double)));
  instance->start_integers = static_cast<fmi2Integer*>(
      allocate(&instance->callbacks, (integers ? integers : 1) * sizeof(fmi2Integer)));
  if (!instance->start_reals || !instance->start_integers) {
    std::fclose(file);
    std::snprintf(error, size, "out of memory");
    return error;
  }
  set_starts(instance);  // the table's (the start arrays are not used until filled)
  std::memcpy(instance->start_reals, instance->reals, reals * sizeof(double));
  std::memcpy(instance->start_integers, instance->integers, integers * sizeof(fmi2Integer));
  char line[256];
  int number = 0;
  while (std::fgets(line, sizeof(line), file)) {
    ++number;
    char name[96];
    double value = 0.0;
    if (line[0] == '#' || line[0] == '\n') continue;
    if (std::sscanf(line, "%95s %lf", name, &value) != 2) {
      std::snprintf(error, size, "%s line %d is not 'name value'", kStartValuesFile, number);
      break;
    }
    std::uint32_t reference = 0;
    const Variable* v = find_named(model, name, &reference);
    if (!v) {
      std::snprintf(error, size, "%s line %d: %s is not a variable of %s", kStartValuesFile, number,
                    name, model.identifier);
      break;
    }
    if (v->causality != Causality::kParameter) {
      std::snprintf(error, size, "%s line %d: %s is not a parameter", kStartValuesFile, number,
                    name);
      break;
    }
    char range_text[96];
    const char* range = rule_violation(*v, value, range_text, sizeof(range_text));
    if (range[0] == '\0' && v->type == Type::kInteger && value != std::floor(value)) {
      range = "be an integer";
    }
    if (range[0] != '\0') {
      std::snprintf(error, size, "%s line %d: %s = %.17g is invalid: it must %s", kStartValuesFile,
                    number, name, value, range);
      break;
    }
    if (v->type == Type::kReal) {
      instance->start_reals[reference] = value;
    } else {
      instance->start_integers[reference] = static_cast<fmi2Integer>(value);
    }
  }
  std::fclose(file);
  return error;
}

void set_starts(InstanceBase* instance) {
  const Model& model = *instance->model;
  if (instance->start_reals && instance->start_integers) {
    std::memcpy(instance->reals, instance->start_reals,
                reference_count(model, Type::kReal) * sizeof(double));
    std::memcpy(instance->integers, instance->start_integers,
                reference_count(model, Type::kInteger) * sizeof(fmi2Integer));
    return;
  }
  for (std::size_t k = 0; k < model.rows; ++k) {
    const Variable& v = model.variables[k];
    for (int i = 0; i < v.count; ++i) {
      const double start = start_value(model, v, i);
      if (v.type == Type::kReal) {
        instance->reals[v.value_reference + i] = start;
      } else {
        instance->integers[v.value_reference + i] = static_cast<fmi2Integer>(start);
      }
    }
  }
}

namespace {

#ifndef PHROD_FMU_FMI3
// fmi2Instantiate's refusal: logged (when there is a logger), nullptr returned.
fmi2Component refuse_instantiation(const fmi2CallbackFunctions* functions, fmi2String name,
                                   const char* text) {
  if (functions->logger) {
    functions->logger(functions->componentEnvironment, name ? name : "", fmi2Error,
                      "logStatusError", "fmi2Instantiate: %s", text);
  }
  return nullptr;
}
#endif

// Whether the variable may be set in the instance's current mode; a sentence if not.
const char* settable(const InstanceBase* instance, const Variable& v) {
  if (v.causality == Causality::kOutput) return "it is an output";
  if (instance->mode == Mode::kTerminated) return "the instance is terminated";
  if (v.causality == Causality::kParameter && v.variability == Variability::kFixed &&
      instance->mode == Mode::kStepping) {
    return "it is a fixed parameter and initialisation has ended";
  }
  return "";
}

template <typename Value>
fmi2Status set_values(fmi2Component component, const fmi2ValueReference references[], size_t count,
                      const Value values[], Type type, const char* function) {
  InstanceBase* instance = as_base(component);
  if (!instance) return fmi2Error;
  if (count > 0 && (!references || !values)) return fail(instance, "a NULL array", function);
  // Checked first, then assigned: a refused call changes nothing.
  for (size_t i = 0; i < count; ++i) {
    const Variable* v = find_variable(*instance->model, type, references[i]);
    char name[64];
    if (!v) {
      return fail(instance, "value reference %u is not a variable of this type", function,
                  static_cast<unsigned>(references[i]));
    }
    const char* label = element_name(*v, references[i], name, sizeof(name));
    const char* refusal = settable(instance, *v);
    if (refusal[0] != '\0') return fail(instance, "%s cannot be set: %s", function, label, refusal);
    const double value = static_cast<double>(values[i]);
    char range_text[96];
    const char* range = rule_violation(*v, value, range_text, sizeof(range_text));
    if (range[0] != '\0') {
      return fail(instance, "%s = %.17g is invalid: it must %s", function, label, value, range);
    }
  }
  for (size_t i = 0; i < count; ++i) {
    if (type == Type::kReal) {
      instance->reals[references[i]] = static_cast<double>(values[i]);
    } else {
      instance->integers[references[i]] = static_cast<fmi2Integer>(values[i]);
    }
  }
  return fmi2OK;
}

template <typename Value>
fmi2Status get_values(fmi2Component component, const fmi2ValueReference references[], size_t count,
                      Value values[], Type type, const char* function) {
  InstanceBase* instance = as_base(component);
  if (!instance) return fmi2Error;
  if (count > 0 && (!references || !values)) return fail(instance, "a NULL array", function);
  for (size_t i = 0; i < count; ++i) {
    if (!find_variable(*instance->model, type, references[i])) {
      return fail(instance, "value reference %u is not a variable of this type", function,
                  static_cast<unsigned>(references[i]));
    }
    values[i] = type == Type::kReal ? static_cast<Value>(instance->reals[references[i]])
                                    : static_cast<Value>(instance->integers[references[i]]);
  }
  return fmi2OK;
}

}  // namespace

fmi2Status set_reals(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                     const fmi2Real value[], const char* function) {
  const fmi2Status status = set_values(c, vr, nvr, value, Type::kReal, function);
  if (status != fmi2OK) return status;
  return on_reals_set(as_base(c), vr, nvr, function);
}

fmi2Status set_integers(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                        const fmi2Integer value[], const char* function) {
  return set_values(c, vr, nvr, value, Type::kInteger, function);
}

fmi2Status get_reals(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[],
                     const char* function) {
  return get_values(c, vr, nvr, value, Type::kReal, function);
}

fmi2Status get_integers(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                        fmi2Integer value[], const char* function) {
  return get_values(c, vr, nvr, value, Type::kInteger, function);
}

#ifndef PHROD_FMU_FMI3
namespace {

fmi2Status unsupported(fmi2Component component, const char* function) {
  InstanceBase* instance = as_base(component);
  if (!instance) return fmi2Error;
  return fail(instance, "not supported by this FMU (see its modelDescription.xml capabilities)",
              function);
}

}  // namespace
#endif
}  // namespace phrod::fmu

// The FMI 2.0 functions themselves; an FMI 3.0 binary (fmi3_instance.cpp, PHROD_FMU_FMI3) uses
// the helpers above and exports its own.
#ifndef PHROD_FMU_FMI3
using phrod::fmu::as_base;
using phrod::fmu::fail;
using phrod::fmu::InstanceBase;
using phrod::fmu::Mode;
using phrod::fmu::Type;
using phrod::fmu::unsupported;

extern "C" {

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean,
                              fmi2Boolean loggingOn) {
  using phrod::fmu::refuse_instantiation;
  if (!functions) return nullptr;
  const phrod::fmu::Model& model = phrod::fmu::this_model();
  if (fmuType != fmi2CoSimulation) {
    char text[160];
    std::snprintf(text, sizeof(text), "%s is a Co-Simulation FMU; Model Exchange is not provided",
                  model.identifier);
    return refuse_instantiation(functions, instanceName, text);
  }
  char guid[39];
  phrod::fmu::model_guid(model, guid);
  if (!fmuGUID || std::strcmp(fmuGUID, guid) != 0) {
    return refuse_instantiation(functions, instanceName,
                                "the GUID does not match this binary's modelDescription.xml");
  }
  const std::size_t size = phrod::fmu::instance_size();
  InstanceBase* instance = static_cast<InstanceBase*>(phrod::fmu::allocate(functions, size));
  if (!instance) return refuse_instantiation(functions, instanceName, "out of memory");
  std::memset(static_cast<void*>(instance), 0, size);
  instance->model = &model;
  instance->callbacks = *functions;
  std::snprintf(instance->name, sizeof(instance->name), "%s", instanceName ? instanceName : "");
  instance->debug_logging = loggingOn == fmi2True;
  instance->mode = Mode::kInstantiated;
  if (!phrod::fmu::attach(instance, functions)) {
    phrod::fmu::release(functions, instance);
    return refuse_instantiation(functions, instanceName, "out of memory");
  }
  char error[400];
  if (phrod::fmu::load_start_values(instance, fmuResourceLocation, error, sizeof(error))[0]) {
    fmi2FreeInstance(instance);
    return refuse_instantiation(functions, instanceName, error);
  }
  phrod::fmu::set_starts(instance);
  phrod::fmu::on_reset(instance);
  return instance;
}

void fmi2FreeInstance(fmi2Component c) {
  InstanceBase* instance = as_base(c);
  if (!instance) return;
  phrod::fmu::detach(instance);
  const fmi2CallbackFunctions callbacks = instance->callbacks;
  phrod::fmu::release(&callbacks, instance->start_reals);
  phrod::fmu::release(&callbacks, instance->start_integers);
  phrod::fmu::release(&callbacks, instance);
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t, const fmi2String[]) {
  InstanceBase* instance = as_base(c);
  if (!instance) return fmi2Error;
  instance->debug_logging = loggingOn == fmi2True;
  return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                               fmi2Real) {
  InstanceBase* instance = as_base(c);
  if (!instance) return fmi2Error;
  if (instance->mode != Mode::kInstantiated) {
    return fail(instance, "only allowed right after fmi2Instantiate or fmi2Reset",
                "fmi2SetupExperiment");
  }
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  InstanceBase* instance = as_base(c);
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
  InstanceBase* instance = as_base(c);
  if (!instance) return fmi2Error;
  if (instance->mode != Mode::kInitialization) {
    return fail(instance, "only allowed in initialisation mode", kFunction);
  }
  const fmi2Status status = phrod::fmu::exit_initialization(instance, kFunction);
  if (status == fmi2OK) instance->mode = Mode::kStepping;
  return status;
}

fmi2Status fmi2Reset(fmi2Component c) {
  InstanceBase* instance = as_base(c);
  if (!instance) return fmi2Error;
  instance->mode = Mode::kInstantiated;
  phrod::fmu::set_starts(instance);
  phrod::fmu::on_reset(instance);
  return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean) {
  constexpr const char* kFunction = "fmi2DoStep";
  InstanceBase* instance = as_base(c);
  if (!instance) return fmi2Error;
  if (instance->mode != Mode::kStepping) {
    return fail(instance, "only allowed after fmi2ExitInitializationMode and before fmi2Terminate",
                kFunction);
  }
  return phrod::fmu::do_step(instance, currentCommunicationPoint, communicationStepSize, kFunction);
}

fmi2Status fmi2Terminate(fmi2Component c) {
  InstanceBase* instance = as_base(c);
  if (!instance) return fmi2Error;
  instance->mode = Mode::kTerminated;
  return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
  return phrod::fmu::get_reals(c, vr, nvr, value, "fmi2GetReal");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
  return phrod::fmu::get_integers(c, vr, nvr, value, "fmi2GetInteger");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference[], size_t nvr, fmi2Boolean[]) {
  if (nvr == 0) return fmi2OK;
  return fail(as_base(c), "this FMU has no Boolean variable", "fmi2GetBoolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference[], size_t nvr, fmi2String[]) {
  if (nvr == 0) return fmi2OK;
  return fail(as_base(c), "this FMU has no String variable", "fmi2GetString");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
  return phrod::fmu::set_reals(c, vr, nvr, value, "fmi2SetReal");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
  return phrod::fmu::set_integers(c, vr, nvr, value, "fmi2SetInteger");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference[], size_t nvr,
                          const fmi2Boolean[]) {
  if (nvr == 0) return fmi2OK;
  return fail(as_base(c), "this FMU has no Boolean variable", "fmi2SetBoolean");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference[], size_t nvr,
                         const fmi2String[]) {
  if (nvr == 0) return fmi2OK;
  return fail(as_base(c), "this FMU has no String variable", "fmi2SetString");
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
#endif  // PHROD_FMU_FMI3
