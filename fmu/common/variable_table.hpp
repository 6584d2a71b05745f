#pragma once
/// @file variable_table.hpp
/// What phrod's FMUs (fmu/controller, fmu/plant) share about their variables: the row type of
/// a variable table, the description of a model (its name, capabilities and table), and what is
/// computed from a table: the element names, the value checks, the lookup by value reference
/// and the GUID. Each FMU and its modelDescription.xml writer read the same table, so the two
/// cannot disagree.
///
/// Each row is one quantity; a row with count > 1 is an array of count scalar variables
/// "name[0]" .. "name[count - 1]" with consecutive value references. Reals and Integers have
/// their own value-reference spaces (FMI 2.0 §2.2.7).

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>

namespace phrod::fmu {

enum class Type { kReal, kInteger };
enum class Causality { kInput, kOutput, kParameter };
/// kTunable parameters may change between steps; kFixed ones only before the end of
/// initialisation. kDiscrete inputs and outputs change at communication points only (a sampled
/// controller); kContinuous ones are a continuous-time model's (the plant's).
enum class Variability { kDiscrete, kFixed, kTunable, kContinuous };
/// The check fmi2SetReal/fmi2SetInteger apply to one value (a whole configuration is checked by
/// the model when initialisation ends). kAnything: inputs whose non-finite values are the
/// model's to handle. kRange: min <= value <= max; kAboveMinUpToMax: min < value <= max.
enum class Rule { kAnything, kFinite, kPositive, kNonNegative, kRange, kAboveMinUpToMax };

struct Variable {
  Type type;
  std::uint32_t value_reference;  ///< Of the first element.
  int count;                      ///< 1 for a scalar.
  const char* name;
  Causality causality;
  Variability variability;
  const char* unit;  ///< "" when dimensionless or mixed.
  double start;      ///< Of every element (a model's start_value hook may differ per element).
  Rule rule;
  double min;  ///< kRange, kAboveMinUpToMax (and written as min/max for Integers), else unused.
  double max;
  const char* description;
};

constexpr double kNone = 0.0;

/// FMI 3.0 has one value-reference space for every type: an FMU's FMI 3.0 binary and
/// description give an Integer (Int32) row its FMI 2.0 reference plus this base (every table's
/// Reals stay below it).
constexpr std::uint32_t kInt32ReferenceBase = 1000;

/// One FMU: its table and what its modelDescription.xml says besides the variables.
struct Model {
  const char* identifier;  ///< modelName and modelIdentifier (the binary's name).
  const char* description;
  const Variable* variables;
  std::size_t rows;
  /// The start value of element `index` of a row; nullptr: the row's start.
  double (*start_of)(const Variable& v, int index);
  bool variable_step;      ///< canHandleVariableCommunicationStepSize.
  double step_size;        ///< DefaultExperiment stepSize, s.
  double stop_time;        ///< DefaultExperiment stopTime, s.
  const char* warnings;    ///< What the logStatusWarning category holds.
  const char* debug_info;  ///< What the logAll category holds.
};

/// The start value of element `index` of a row.
inline double start_value(const Model& model, const Variable& v, int index) {
  return model.start_of ? model.start_of(v, index) : v.start;
}

/// The row holding value reference `vr` of type `type`, or nullptr.
inline const Variable* find_variable(const Model& model, Type type, std::uint32_t vr) {
  for (std::size_t k = 0; k < model.rows; ++k) {
    const Variable& v = model.variables[k];
    if (v.type == type && vr >= v.value_reference &&
        vr < v.value_reference + static_cast<std::uint32_t>(v.count)) {
      return &v;
    }
  }
  return nullptr;
}

/// The start value of a scalar Real of the table (0 when there is none).
constexpr double real_start(const Variable* rows, std::size_t count, std::uint32_t vr) {
  for (std::size_t k = 0; k < count; ++k) {
    if (rows[k].type == Type::kReal && rows[k].value_reference == vr) return rows[k].start;
  }
  return 0.0;
}

/// The name of element `reference` of row v ("Kt", "model_a[3]") into buffer.
inline const char* element_name(const Variable& v, std::uint32_t reference, char* buffer,
                                std::size_t size) {
  if (v.count == 1) return v.name;
  std::snprintf(buffer, size, "%s[%u]", v.name,
                static_cast<unsigned>(reference - v.value_reference));
  return buffer;
}

/// Empty when `value` obeys the row's rule, else the valid range as a sentence's end ("finite
/// and > 0", "in 0..2"); `buffer` holds the ranges written with the row's bounds.
inline const char* rule_violation(const Variable& v, double value, char* buffer, std::size_t size) {
  switch (v.rule) {
    case Rule::kAnything:
      return "";
    case Rule::kFinite:
      return std::isfinite(value) ? "" : "be finite";
    case Rule::kPositive:
      return std::isfinite(value) && value > 0.0 ? "" : "be finite and > 0";
    case Rule::kNonNegative:
      return std::isfinite(value) && value >= 0.0 ? "" : "be finite and >= 0";
    case Rule::kRange:
      if (value >= v.min && value <= v.max) return "";
      std::snprintf(buffer, size, "lie in %.17g..%.17g", v.min, v.max);
      return buffer;
    case Rule::kAboveMinUpToMax:
      if (value > v.min && value <= v.max) return "";
      std::snprintf(buffer, size, "lie in (%.17g, %.17g]", v.min, v.max);
      return buffer;
  }
  return "";
}

/// The GUID of a table (FNV-1a over every row but the descriptions): an FMU and its
/// modelDescription.xml compute it from the same rows, so a binary built from another table
/// refuses to instantiate.
/// Writes "{xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx}" and its terminating NUL into `out` (39 chars).
inline void model_guid(const Model& model, char out[39]) {
  std::uint64_t hash[2] = {14695981039346656037ull, 1099511628211ull * 31ull};
  const auto mix = [&hash](const void* data, std::size_t size) {
    const unsigned char* bytes = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < size; ++i) {
      for (std::uint64_t& h : hash) h = (h ^ bytes[i]) * 1099511628211ull;
    }
    hash[1] = (hash[1] << 7) | (hash[1] >> 57);
  };
  const auto mix_text = [&mix](const char* text) { mix(text, std::strlen(text) + 1); };
  for (std::size_t k = 0; k < model.rows; ++k) {
    const Variable& v = model.variables[k];
    const int fields[] = {static_cast<int>(v.type),
                          static_cast<int>(v.value_reference),
                          v.count,
                          static_cast<int>(v.causality),
                          static_cast<int>(v.variability),
                          static_cast<int>(v.rule)};
    mix(fields, sizeof(fields));
    mix_text(v.name);
    mix_text(v.unit);
    const double numbers[] = {v.start, v.min, v.max};
    mix(numbers, sizeof(numbers));
  }
  std::snprintf(out, 39, "{%08x-%04x-%04x-%04x-%012llx}", static_cast<unsigned>(hash[0] >> 32),
                static_cast<unsigned>((hash[0] >> 16) & 0xffff),
                static_cast<unsigned>(hash[0] & 0xffff), static_cast<unsigned>(hash[1] >> 48),
                static_cast<unsigned long long>(hash[1] & 0xffffffffffffull));
}

}  // namespace phrod::fmu
