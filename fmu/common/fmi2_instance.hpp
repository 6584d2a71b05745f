#pragma once
/// @file fmi2_instance.hpp
/// The part of an FMI 2.0 Co-Simulation instance that phrod's FMUs share: the host's callbacks,
/// the life-cycle mode, the variables' values, logging, the value checks of fmi2Set*, and
/// fmi2Instantiate's checks. fmi2_instance.cpp defines the FMI functions that are the same in
/// every FMU: all of them, the model's part in hooks each FMU defines over its own instance
/// (which starts with an InstanceBase): instance_size, attach, detach, on_reals_set,
/// exit_initialization, on_reset and do_step.

#include <cstddef>

#include "fmi2Functions.h"
#include "variable_table.hpp"

namespace phrod::fmu {

/// FMI 2.0 §4.2.4's states, as far as these FMUs tell them apart.
enum class Mode { kInstantiated, kInitialization, kStepping, kTerminated };

/// The first member of every FMU's instance (its fmi2Component points at it).
struct InstanceBase {
  const Model* model;
  fmi2CallbackFunctions callbacks;
  char name[128];
  bool debug_logging;
  Mode mode;
  double* reals;  ///< Indexed by Real value reference (the FMU's own array).
  fmi2Integer* integers;
  char message[512];
  /// The start values of a rewritten FMU (resources/start_values.txt, see load_start_values),
  /// every Real and Integer by value reference; nullptr: the table's.
  double* start_reals;
  fmi2Integer* start_integers;
};

inline InstanceBase* as_base(fmi2Component component) {
  return static_cast<InstanceBase*>(component);
}

/// Sends a formatted message to the host's logger (fmi2OK messages only with debug logging).
void log_message(InstanceBase* instance, fmi2Status status, const char* category,
                 const char* format, ...);

/// Logs "function: sentence" as an error and returns fmi2Error.
fmi2Status fail(InstanceBase* instance, const char* format, const char* function, ...);

void* allocate(const fmi2CallbackFunctions* callbacks, std::size_t size);
void release(const fmi2CallbackFunctions* callbacks, void* memory);

/// The value accessors of fmi2Get/SetReal/Integer (and of the FMI 3.0 binary's Float64/Int32):
/// the references, the mode and each value checked (a refused call changes nothing; fail's
/// message names `function`); set_reals then calls the model's on_reals_set.
fmi2Status set_reals(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                     const fmi2Real value[], const char* function);
fmi2Status set_integers(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                        const fmi2Integer value[], const char* function);
fmi2Status get_reals(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[],
                     const char* function);
fmi2Status get_integers(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                        fmi2Integer value[], const char* function);

/// Every variable at its start value (the table's, or the resources' start_values.txt).
void set_starts(InstanceBase* instance);

/// The file a rewritten FMU carries its start values in, inside its resources folder: one
/// "name value" line per scalar variable that differs from the table (`phrod fmu build
/// --robot`, which also writes them as the start attributes of modelDescription.xml, so the
/// binary and its description agree). Lines starting with '#' are comments.
inline constexpr const char* kStartValuesFile = "start_values.txt";

/// fmi2Instantiate: reads `resource_location`'s start_values.txt (a file: URI; none, or no
/// such file: the table's starts) into the instance's start arrays, each value checked by its
/// row's rule. Returns "" on success, else the sentence naming the line, the variable and the
/// valid range (in `error`).
const char* load_start_values(InstanceBase* instance, const char* resource_location, char* error,
                              std::size_t size);

// Defined by each FMU: the model's part of the FMI functions fmi2_instance.cpp defines. Each
// is given the FMI function's name for its messages (fail(instance, ..., function, ...)).

/// The FMU's model: its table and description.
const Model& this_model();

/// The size of the FMU's instance (whose first member is its InstanceBase).
std::size_t instance_size();

/// fmi2Instantiate, after the checks, on the zeroed instance: points reals and integers at the
/// instance's arrays and allocates what the model needs (through `functions`); false when out
/// of memory (having released what it allocated). Then every variable is set to its start
/// value and on_reset called.
bool attach(InstanceBase* instance, const fmi2CallbackFunctions* functions);

/// fmi2FreeInstance, before the instance's own memory is released: frees the model's.
void detach(InstanceBase* instance);

/// fmi2SetReal, after the values are stored (so a tunable parameter can take effect); its
/// status is the call's.
fmi2Status on_reals_set(InstanceBase* instance, const fmi2ValueReference references[],
                        std::size_t count, const char* function);

/// fmi2ExitInitializationMode, called in initialisation mode: builds the model from the
/// parameters; on fmi2OK the instance steps from then on.
fmi2Status exit_initialization(InstanceBase* instance, const char* function);

/// fmi2Reset (and fmi2Instantiate), after the mode is back to instantiated and every variable
/// at its start value: the model's outputs before initialisation.
void on_reset(InstanceBase* instance);

/// fmi2DoStep(time, step), called only after initialisation and before fmi2Terminate.
fmi2Status do_step(InstanceBase* instance, double time, double step, const char* function);

}  // namespace phrod::fmu
