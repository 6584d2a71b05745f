// Writes an FMU's modelDescription.xml (FMI 2.0, Co-Simulation) from its Model
// (model_description.hpp): the capabilities, the units its table uses, the log categories,
// the variables and the model structure.
#include "model_description.hpp"

#include <cstdio>
#include <cstring>
#include <string>

namespace phrod::fmu {
namespace {

// The text with the XML attribute's special characters as entities.
std::string escaped(const char* text) {
  std::string out;
  for (const char* p = text; *p; ++p) {
    const char* entity = *p == '&'   ? "&amp;"
                         : *p == '<' ? "&lt;"
                         : *p == '>' ? "&gt;"
                         : *p == '"' ? "&quot;"
                                     : nullptr;
    if (entity) {
      out += entity;
    } else {
      out += *p;
    }
  }
  return out;
}

// The XML names of the enumerations, in their order (variable_table.hpp).
constexpr const char* kCausalityNames[] = {"input", "output", "parameter"};
constexpr const char* kVariabilityNames[] = {"discrete", "fixed", "tunable", "continuous"};

const char* causality(Causality c) { return kCausalityNames[static_cast<int>(c)]; }
const char* variability(Variability v) { return kVariabilityNames[static_cast<int>(v)]; }

// The units the tables use, with their SI base-unit exponents where they are integers.
struct UnitDefinition {
  const char* name;
  const char* base;
};
constexpr UnitDefinition kUnits[] = {
    {"m", "m=\"1\""},
    {"s", "s=\"1\""},
    {"V", "kg=\"1\" m=\"2\" s=\"-3\" A=\"-1\""},
    {"N", "kg=\"1\" m=\"1\" s=\"-2\""},
    {"N/m", "kg=\"1\" s=\"-2\""},
    {"N.s/m", "kg=\"1\" s=\"-1\""},
    {"V/N", "m=\"1\" s=\"-1\" A=\"-1\""},
    {"m/s", "m=\"1\" s=\"-1\""},
    {"Hz", "s=\"-1\""},
    {"1/s", "s=\"-1\""},
    {"N/sqrt(Hz)", ""},
    {"m/(s2.sqrt(Hz))", ""},
    {"kg", "kg=\"1\""},
    {"Pa", "kg=\"1\" m=\"-1\" s=\"-2\""},
    {"kg/m3", "kg=\"1\" m=\"-3\""},
    {"N.s/m2", "kg=\"1\" m=\"-1\" s=\"-1\""},
    {"N.s", "kg=\"1\" m=\"1\" s=\"-1\""},
};

bool used(const Model& model, const char* unit) {
  for (std::size_t k = 0; k < model.rows; ++k) {
    if (std::strcmp(model.variables[k].unit, unit) == 0) return true;
  }
  return false;
}

// The FMI 3.0 Co-Simulation description of the same table: one value-reference space (Int32
// references offset by kInt32ReferenceBase), typed variable elements, no source files (the
// FMI 3.0 FMU is a binary one).
int write_model_description3(const Model& model, const char* program, const char* path) {
  std::FILE* out = std::fopen(path, "w");
  if (!out) {
    std::fprintf(stderr, "%s: cannot write %s\n", program, path);
    return 1;
  }
  char token[39];
  model_guid(model, token);
  std::fprintf(out,
               "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
               "<fmiModelDescription fmiVersion=\"3.0\" modelName=\"%s\"\n"
               "  instantiationToken=\"%s\"\n"
               "  description=\"%s\"\n"
               "  generationTool=\"phrod %s\" version=\"%s\" variableNamingConvention=\"flat\">\n"
               "  <CoSimulation modelIdentifier=\"%s\" "
               "canHandleVariableCommunicationStepSize=\"%s\"\n"
               "    canBeInstantiatedOnlyOncePerProcess=\"false\" canGetAndSetFMUState=\"false\"\n"
               "    canSerializeFMUState=\"false\" providesDirectionalDerivatives=\"false\"\n"
               "    providesAdjointDerivatives=\"false\" hasEventMode=\"false\"\n"
               "    canReturnEarlyAfterIntermediateUpdate=\"false\" "
               "providesIntermediateUpdate=\"false\"/>\n"
               "  <UnitDefinitions>\n",
               model.identifier, token, escaped(model.description).c_str(), PHROD_VERSION,
               PHROD_VERSION, model.identifier, model.variable_step ? "true" : "false");
  for (const UnitDefinition& unit : kUnits) {
    if (!used(model, unit.name) && std::strcmp(unit.name, "s") != 0) continue;  // time's
    if (unit.base[0] != '\0') {
      std::fprintf(out, "    <Unit name=\"%s\"><BaseUnit %s/></Unit>\n", unit.name, unit.base);
    } else {
      std::fprintf(out, "    <Unit name=\"%s\"/>\n", unit.name);
    }
  }
  std::fprintf(out,
               "  </UnitDefinitions>\n"
               "  <LogCategories>\n"
               "    <Category name=\"logStatusError\" description=\"Refused calls and values\"/>\n"
               "    <Category name=\"logStatusWarning\" description=\"%s\"/>\n"
               "    <Category name=\"logAll\" description=\"%s\"/>\n"
               "  </LogCategories>\n"
               "  <DefaultExperiment startTime=\"0\" stopTime=\"%g\" stepSize=\"%.17g\"/>\n"
               "  <ModelVariables>\n"
               "    <Float64 name=\"time\" valueReference=\"%u\" causality=\"independent\" "
               "variability=\"continuous\" unit=\"s\"\n"
               "      description=\"Simulation time (FMI 3.0's independent variable; not get or "
               "set through this FMU)\"/>\n",
               escaped(model.warnings).c_str(), escaped(model.debug_info).c_str(), model.stop_time,
               model.step_size, kInt32ReferenceBase - 1);
  std::string outputs;
  for (Type type : {Type::kReal, Type::kInteger}) {
    for (std::size_t row = 0; row < model.rows; ++row) {
      const Variable& v = model.variables[row];
      if (v.type != type) continue;
      for (int i = 0; i < v.count; ++i) {
        const std::uint32_t reference = v.value_reference + static_cast<std::uint32_t>(i) +
                                        (type == Type::kInteger ? kInt32ReferenceBase : 0u);
        if (type == Type::kReal && reference >= kInt32ReferenceBase - 1) {
          std::fprintf(stderr, "%s: Real value reference %u reaches time's %u\n", program,
                       reference, kInt32ReferenceBase - 1);
          std::fclose(out);
          return 1;
        }
        std::string name = v.name;
        if (v.count > 1) name += "[" + std::to_string(i) + "]";
        std::string attributes;
        if (v.causality == Causality::kOutput) attributes += " initial=\"calculated\"";
        if (v.unit[0] != '\0') attributes += std::string(" unit=\"") + v.unit + "\"";
        if (type == Type::kInteger && v.rule == Rule::kRange) {
          attributes += " min=\"" + std::to_string(static_cast<long>(v.min)) + "\" max=\"" +
                        std::to_string(static_cast<long>(v.max)) + "\"";
        }
        if (v.causality != Causality::kOutput) {
          char start[40];
          if (type == Type::kReal) {
            std::snprintf(start, sizeof(start), "%.17g", start_value(model, v, i));
          } else {
            std::snprintf(start, sizeof(start), "%ld", static_cast<long>(v.start));
          }
          attributes += std::string(" start=\"") + start + "\"";
        }
        std::fprintf(out,
                     "    <%s name=\"%s\" valueReference=\"%u\" causality=\"%s\" "
                     "variability=\"%s\"%s\n      description=\"%s\"/>\n",
                     type == Type::kReal ? "Float64" : "Int32", name.c_str(), reference,
                     causality(v.causality), variability(v.variability), attributes.c_str(),
                     escaped(v.description).c_str());
        if (v.causality == Causality::kOutput) outputs += std::to_string(reference) + " ";
      }
    }
  }
  std::fprintf(out, "  </ModelVariables>\n  <ModelStructure>\n");
  for (const char* element : {"Output", "InitialUnknown"}) {
    std::size_t start = 0;
    while (start < outputs.size()) {
      const std::size_t end = outputs.find(' ', start);
      std::fprintf(out, "    <%s valueReference=\"%s\"/>\n", element,
                   outputs.substr(start, end - start).c_str());
      start = end + 1;
    }
  }
  std::fprintf(out, "  </ModelStructure>\n</fmiModelDescription>\n");
  if (std::fclose(out) != 0) {
    std::fprintf(stderr, "%s: cannot write %s\n", program, path);
    return 1;
  }
  return 0;
}

}  // namespace

int write_model_description(const Model& model, int argc, char** argv) {
  if (argc >= 3 && std::strcmp(argv[1], "--fmi3") == 0) {
    return write_model_description3(model, argv[0], argv[2]);
  }
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s OUT.xml [SOURCE_FILE...] | %s --fmi3 OUT.xml\n", argv[0],
                 argv[0]);
    return 2;
  }
  std::FILE* out = std::fopen(argv[1], "w");
  if (!out) {
    std::fprintf(stderr, "%s: cannot write %s\n", argv[0], argv[1]);
    return 1;
  }
  char guid[39];
  model_guid(model, guid);
  std::fprintf(out,
               "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
               "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"%s\"\n"
               "  guid=\"%s\"\n"
               "  description=\"%s\"\n"
               "  generationTool=\"phrod %s\" version=\"%s\" variableNamingConvention=\"flat\"\n"
               "  numberOfEventIndicators=\"0\">\n",
               model.identifier, guid, escaped(model.description).c_str(), PHROD_VERSION,
               PHROD_VERSION);
  std::fprintf(out,
               "  <CoSimulation modelIdentifier=\"%s\" "
               "canHandleVariableCommunicationStepSize=\"%s\"\n"
               "    canInterpolateInputs=\"false\" maxOutputDerivativeOrder=\"0\" "
               "canRunAsynchronuously=\"false\"\n"
               "    canBeInstantiatedOnlyOncePerProcess=\"false\" "
               "canNotUseMemoryManagementFunctions=\"false\"\n"
               "    canGetAndSetFMUstate=\"false\" canSerializeFMUstate=\"false\" "
               "providesDirectionalDerivative=\"false\">\n",
               model.identifier, model.variable_step ? "true" : "false");
  if (argc > 2) {
    std::fprintf(out, "    <SourceFiles>\n");
    for (int i = 2; i < argc; ++i) {
      std::fprintf(out, "      <File name=\"%s\"/>\n", escaped(argv[i]).c_str());
    }
    std::fprintf(out, "    </SourceFiles>\n");
  }
  std::fprintf(out, "  </CoSimulation>\n  <UnitDefinitions>\n");
  for (const UnitDefinition& unit : kUnits) {
    if (!used(model, unit.name)) continue;
    if (unit.base[0] != '\0') {
      std::fprintf(out, "    <Unit name=\"%s\"><BaseUnit %s/></Unit>\n", unit.name, unit.base);
    } else {
      std::fprintf(out, "    <Unit name=\"%s\"/>\n", unit.name);
    }
  }
  std::fprintf(out,
               "  </UnitDefinitions>\n"
               "  <LogCategories>\n"
               "    <Category name=\"logStatusError\" description=\"Refused calls and values\"/>\n"
               "    <Category name=\"logStatusWarning\" description=\"%s\"/>\n"
               "    <Category name=\"logAll\" description=\"%s\"/>\n"
               "  </LogCategories>\n"
               "  <DefaultExperiment startTime=\"0\" stopTime=\"%g\" stepSize=\"%.17g\"/>\n"
               "  <ModelVariables>\n",
               escaped(model.warnings).c_str(), escaped(model.debug_info).c_str(), model.stop_time,
               model.step_size);
  // Reals first, then Integers, in value-reference order within each type; the 1-based index
  // of each output for the ModelStructure.
  std::string outputs;
  int index = 0;
  for (Type type : {Type::kReal, Type::kInteger}) {
    for (std::size_t row = 0; row < model.rows; ++row) {
      const Variable& v = model.variables[row];
      if (v.type != type) continue;
      for (int i = 0; i < v.count; ++i) {
        ++index;
        std::string name = v.name;
        if (v.count > 1) name += "[" + std::to_string(i) + "]";
        std::fprintf(out,
                     "    <!-- %d --><ScalarVariable name=\"%s\" valueReference=\"%u\" "
                     "causality=\"%s\" variability=\"%s\"%s\n      description=\"%s\">\n",
                     index, name.c_str(), v.value_reference + i, causality(v.causality),
                     variability(v.variability),
                     v.causality == Causality::kOutput ? " initial=\"calculated\"" : "",
                     escaped(v.description).c_str());
        std::string attributes;
        if (v.unit[0] != '\0') attributes += std::string(" unit=\"") + v.unit + "\"";
        if (type == Type::kInteger && v.rule == Rule::kRange) {
          attributes += " min=\"" + std::to_string(static_cast<long>(v.min)) + "\" max=\"" +
                        std::to_string(static_cast<long>(v.max)) + "\"";
        }
        if (v.causality != Causality::kOutput) {
          char start[40];
          if (type == Type::kReal) {
            std::snprintf(start, sizeof(start), "%.17g", start_value(model, v, i));
          } else {
            std::snprintf(start, sizeof(start), "%ld", static_cast<long>(v.start));
          }
          attributes += std::string(" start=\"") + start + "\"";
        }
        std::fprintf(out, "      <%s%s/>\n    </ScalarVariable>\n",
                     type == Type::kReal ? "Real" : "Integer", attributes.c_str());
        if (v.causality == Causality::kOutput) {
          outputs += "      <Unknown index=\"" + std::to_string(index) + "\"/>\n";
        }
      }
    }
  }
  std::fprintf(out,
               "  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n%s    </Outputs>\n"
               "    <InitialUnknowns>\n%s    </InitialUnknowns>\n  </ModelStructure>\n"
               "</fmiModelDescription>\n",
               outputs.c_str(), outputs.c_str());
  if (std::fclose(out) != 0) {
    std::fprintf(stderr, "%s: cannot write %s\n", argv[0], argv[1]);
    return 1;
  }
  return 0;
}

}  // namespace phrod::fmu
