#pragma once
/// @file model_description.hpp
/// The modelDescription.xml writer of phrod's FMUs (FMI 2.0, Co-Simulation), from a Model's
/// table (variable_table.hpp). Each FMU's writer executable is a main() that calls it.

#include "variable_table.hpp"

namespace phrod::fmu {

/// The command line `PROGRAM OUT.xml [SOURCE_FILE...]`: writes OUT.xml for `model`, listing the
/// source files under <SourceFiles> (paths relative to the FMU's sources/ directory). Returns
/// the process's exit code (0 written, 1 cannot write, 2 usage). `PROGRAM --fmi3 OUT.xml`
/// writes the FMI 3.0 Co-Simulation description of the same table instead (Int32 references
/// offset by kInt32ReferenceBase; no source files).
int write_model_description(const Model& model, int argc, char** argv);

}  // namespace phrod::fmu
