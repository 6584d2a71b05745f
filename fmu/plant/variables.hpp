#pragma once
/// @file variables.hpp
/// The plant FMU's variables, in one table (the row type: fmu/common/variable_table.hpp): the
/// FMU (phrod_plant_fmu.cpp) reads its value references, start values and ranges from it, and
/// fmu/common/model_description.cpp writes modelDescription.xml from it. Value references are
/// stable: a new variable is appended to its type's list with the next free reference.
///
/// Start values: the optical fibre of RodParams::fiber() (thesis Tables 5 and 6) on the PT230.94
/// tube of PiezoParams (Table 7), 20 elements, a 1e-4 s midpoint step (the rig's sample
/// period). tests/python/test_fmu_plant.py checks them against phrod._core's presets.

#include <cstdint>

#include "variable_table.hpp"

namespace phrod::fmu::plant {

// Real value references.
enum RealReference : std::uint32_t {
  kVoltageX = 0,
  kVoltageY,
  kPushX,
  kPushY,
  kTipX,
  kTipY,
  kTubeX,
  kTubeY,
  kMaxStep,
  kLength,
  kRadius,
  kYoungsModulus,
  kPoissonRatio,
  kDensity,
  kBse,             // 3
  kBbt = kBse + 3,  // 3
  kTubeMass = kBbt + 3,
  kTubeStiffness,
  kTubeDamping,
  kForceFactor,
  kRealCount,
};

// Integer value references.
enum IntegerReference : std::uint32_t {
  kElements = 0,
  kIntegerCount,
};

// Table 6's velocity damping per unit length (RodParams::fiber()): the diagonals of Bse
// (shear x, shear y, extension; N s/m^2) and Bbt (bending x, bending y, torsion; N s).
inline constexpr double kBseStart[3] = {1.0883e-6, 9.9051e-7, 6.0282e-7};
inline constexpr double kBbtStart[3] = {4.6677e-7, 3.4323e-7, 1.3407e-6};

// The plant's three kinds of row: continuous inputs (any finite value), continuous outputs,
// fixed parameters.
constexpr Variable input(std::uint32_t reference, const char* name, const char* unit,
                         const char* description) {
  return {
      Type::kReal, reference,     1,     name,  Causality::kInput, Variability::kContinuous, unit,
      0.0,         Rule::kFinite, kNone, kNone, description};
}
constexpr Variable output(std::uint32_t reference, const char* name, const char* description) {
  return {
      Type::kReal, reference,       1,     name,  Causality::kOutput, Variability::kContinuous, "m",
      0.0,         Rule::kAnything, kNone, kNone, description};
}
constexpr Variable fixed(std::uint32_t reference, int count, const char* name, const char* unit,
                         double start, Rule rule, const char* description, double min = kNone,
                         double max = kNone, Type type = Type::kReal) {
  return {
      type, reference, count, name,       Causality::kParameter, Variability::kFixed, unit, start,
      rule, min,       max,   description};
}

inline constexpr Variable kVariables[] = {
    // Inputs, held over each communication step.
    input(kVoltageX, "voltage_x", "V", "Tube voltage on the x electrodes (the amplifier's output)"),
    input(kVoltageY, "voltage_y", "V", "Tube voltage on the y electrodes"),
    input(kPushX, "push_x", "N", "Disturbance force on the fibre's tip, x axis"),
    input(kPushY, "push_y", "N", "Disturbance force on the fibre's tip, y axis"),
    // Outputs: the state at the communication point.
    output(kTipX, "tip_x", "Lateral position of the fibre's tip, x axis"),
    output(kTipY, "tip_y", "Lateral position of the fibre's tip, y axis"),
    output(kTubeX, "tube_x", "Tube (actuator) position p_pzt, x axis"),
    output(kTubeY, "tube_y", "Tube (actuator) position p_pzt, y axis"),
    // The integrator.
    fixed(kMaxStep, 1, "max_step", "s", 1e-4, Rule::kPositive,
          "Largest implicit-midpoint step; a communication step is cut into equal steps of at "
          "most this"),
    // The rod (RodParams; the fibre of Table 5).
    fixed(kLength, 1, "length", "m", 0.05, Rule::kPositive, "Fibre length L"),
    fixed(kRadius, 1, "radius", "m", 126e-6, Rule::kPositive, "Fibre radius r"),
    fixed(kYoungsModulus, 1, "youngs_modulus", "Pa", 9e9, Rule::kPositive, "Young's modulus E"),
    fixed(kPoissonRatio, 1, "poisson_ratio", "", 0.17, Rule::kAboveMinUpToMax,
          "Poisson ratio nu (G = E / (2 (1 + nu)))", -1.0, 0.5),
    fixed(kDensity, 1, "density", "kg/m3", 1930.0, Rule::kPositive, "Fibre density rho"),
    fixed(kBse, 3, "Bse", "N.s/m2", kBseStart[0], Rule::kNonNegative,
          "Velocity damping per unit length of shear x, shear y, extension (diagonal of Bse, "
          "Table 6)"),
    fixed(kBbt, 3, "Bbt", "N.s", kBbtStart[0], Rule::kNonNegative,
          "Velocity damping per unit length of bending x, bending y, torsion (diagonal of Bbt, "
          "Table 6)"),
    // The tube (PiezoParams, Table 7).
    fixed(kTubeMass, 1, "tube_mass", "kg", 1.0e-3, Rule::kPositive, "Tube mass M"),
    fixed(kTubeStiffness, 1, "tube_stiffness", "N/m", 27.5713, Rule::kPositive, "Tube stiffness K"),
    fixed(kTubeDamping, 1, "tube_damping", "N.s/m", 0.2821, Rule::kNonNegative, "Tube damping b"),
    fixed(kForceFactor, 1, "force_factor", "V/N", 0.7557e6, Rule::kPositive,
          "Tube voltage per actuator force"),
    // Integers.
    fixed(kElements, 1, "elements", "", 20.0, Rule::kRange, "Elements of the port-Hamiltonian rod",
          1.0, 10000.0, Type::kInteger),
};

inline constexpr std::size_t kVariableRows = sizeof(kVariables) / sizeof(kVariables[0]);

/// The start value of element `index` of a row: Table 6's diagonals element by element.
inline double plant_start(const Variable& v, int index) {
  if (v.type == Type::kReal && v.value_reference == kBse) return kBseStart[index];
  if (v.type == Type::kReal && v.value_reference == kBbt) return kBbtStart[index];
  return v.start;
}

inline constexpr Model kPlantModel = {
    "phrod_plant",
    "phrod's fibre on the PT230.94 tube: per lateral axis (x, y, independent) the "
    "port-Hamiltonian rod + tube interconnection, advanced by the implicit midpoint rule",
    kVariables,
    kVariableRows,
    plant_start,
    true,
    real_start(kVariables, kVariableRows, kMaxStep),
    0.1,
    "None (this FMU issues no warnings)",
    "Initialisation (debug logging)"};

}  // namespace phrod::fmu::plant
