#pragma once
/// @file variables.hpp
/// The controller FMU's variables, in one table (the row type: fmu/common/variable_table.hpp):
/// the FMU (phrod_controller_fmu.cpp) reads its value references, start values and ranges from
/// it, and fmu/common/model_description.cpp writes modelDescription.xml from it, so the two
/// cannot disagree. Value references are stable: a new variable is appended to its type's list
/// with the next free reference, never inserted. The arrays (count > 1) are the observer's
/// model and the compensation's plays and creep terms.

#include <cstdint>

#include "variable_table.hpp"

namespace phrod::fmu {

// Real value references.
enum RealReference : std::uint32_t {
  kTipX = 0,
  kTipY,
  kTubeX,
  kTubeY,
  kRefX,
  kRefY,
  kVoltageX,
  kVoltageY,
  kCommandX,
  kCommandY,
  kForceX,
  kForceY,
  kTubeVelocityX,
  kTubeVelocityY,
  kKt,
  kBt,
  kSamplePeriod,
  kStiffness,
  kDamping,
  kForceFactor,
  kVelocityCutoff,
  kVoltageMin,
  kVoltageMax,
  kAmplifierGain,
  kSensorMin,
  kSensorMax,
  kBumplessTimeConstant,
  kSafeVoltage,
  kBumplessThreshold,
  kModalGain,
  kForceNoise,
  kModeNoise,
  kSensorNoise,
  kModelA,                                  // 16
  kModelB = kModelA + 16,                   // 4
  kCompensationGain = kModelB + 4,          // 1
  kThresholds,                              // 16
  kWeights = kThresholds + 16,              // 16
  kCreepWeights = kWeights + 16,            // 8
  kCreepTimeConstants = kCreepWeights + 8,  // 8
  kRealCount = kCreepTimeConstants + 8,
};

// Integer value references.
enum IntegerReference : std::uint32_t {
  kStatusX = 0,
  kStatusY,
  kFault,
  kLaw,
  kMaxStaleSteps,
  kLatencyPeriods,
  kPlayCount,
  kCreepTermCount,
  kIntegerCount,
};

// Start values: the C API's defaults (phrod_controller_default_config: Table 7 tube, §6.3 gains,
// 10 kHz, eq. 61) and the identity compensation (phrod_tube_model_identity). The first
// hysteresis weight starts at 1 (kWeights is special-cased by controller_start()).
inline constexpr Variable kVariables[] = {
    // Inputs, m: the samples of this period and the setpoint.
    {Type::kReal, kTipX, 1, "tip_x", Causality::kInput, Variability::kDiscrete, "m", 0.0,
     Rule::kAnything, kNone, kNone, "Tip position sample, x axis"},
    {Type::kReal, kTipY, 1, "tip_y", Causality::kInput, Variability::kDiscrete, "m", 0.0,
     Rule::kAnything, kNone, kNone, "Tip position sample, y axis"},
    {Type::kReal, kTubeX, 1, "tube_x", Causality::kInput, Variability::kDiscrete, "m", 0.0,
     Rule::kAnything, kNone, kNone, "Tube (actuator) position sample p_pzt, x axis"},
    {Type::kReal, kTubeY, 1, "tube_y", Causality::kInput, Variability::kDiscrete, "m", 0.0,
     Rule::kAnything, kNone, kNone, "Tube (actuator) position sample p_pzt, y axis"},
    {Type::kReal, kRefX, 1, "ref_x", Causality::kInput, Variability::kDiscrete, "m", 0.0,
     Rule::kAnything, kNone, kNone, "Setpoint p*, x axis (a non-finite value keeps the last one)"},
    {Type::kReal, kRefY, 1, "ref_y", Causality::kInput, Variability::kDiscrete, "m", 0.0,
     Rule::kAnything, kNone, kNone, "Setpoint p*, y axis (a non-finite value keeps the last one)"},
    // Outputs: the step's result, held over the next period.
    {Type::kReal, kVoltageX, 1, "voltage_x", Causality::kOutput, Variability::kDiscrete, "V", 0.0,
     Rule::kAnything, kNone, kNone, "Tube voltage after clamping, x axis"},
    {Type::kReal, kVoltageY, 1, "voltage_y", Causality::kOutput, Variability::kDiscrete, "V", 0.0,
     Rule::kAnything, kNone, kNone, "Tube voltage after clamping, y axis"},
    {Type::kReal, kCommandX, 1, "command_x", Causality::kOutput, Variability::kDiscrete, "V", 0.0,
     Rule::kAnything, kNone, kNone, "Amplifier input (DAC output) = voltage_x / amplifier_gain"},
    {Type::kReal, kCommandY, 1, "command_y", Causality::kOutput, Variability::kDiscrete, "V", 0.0,
     Rule::kAnything, kNone, kNone, "Amplifier input (DAC output) = voltage_y / amplifier_gain"},
    {Type::kReal, kForceX, 1, "force_x", Causality::kOutput, Variability::kDiscrete, "N", 0.0,
     Rule::kAnything, kNone, kNone, "beta of eq. (61) before clamping, x axis"},
    {Type::kReal, kForceY, 1, "force_y", Causality::kOutput, Variability::kDiscrete, "N", 0.0,
     Rule::kAnything, kNone, kNone, "beta of eq. (61) before clamping, y axis"},
    {Type::kReal, kTubeVelocityX, 1, "tube_velocity_x", Causality::kOutput, Variability::kDiscrete,
     "m/s", 0.0, Rule::kAnything, kNone, kNone, "Estimate of the tube velocity q_pzt, x axis"},
    {Type::kReal, kTubeVelocityY, 1, "tube_velocity_y", Causality::kOutput, Variability::kDiscrete,
     "m/s", 0.0, Rule::kAnything, kNone, kNone, "Estimate of the tube velocity q_pzt, y axis"},
    // Tunable gains (bumpless between steps, both axes).
    {Type::kReal, kKt, 1, "Kt", Causality::kParameter, Variability::kTunable, "N/m", 500.0,
     Rule::kPositive, kNone, kNone, "Closed-loop stiffness Kt of eq. (61), > 0, both axes"},
    {Type::kReal, kBt, 1, "bt", Causality::kParameter, Variability::kTunable, "N.s/m", 1.0,
     Rule::kNonNegative, kNone, kNone, "Closed-loop damping bt of eq. (61), >= 0, both axes"},
    // Fixed configuration (phrod_controller_config), both axes.
    {Type::kReal, kSamplePeriod, 1, "sample_period", Causality::kParameter, Variability::kFixed,
     "s", 1e-4, Rule::kPositive, kNone, kNone,
     "Sample period T; every fmi2DoStep must advance by exactly T"},
    {Type::kReal, kStiffness, 1, "stiffness", Causality::kParameter, Variability::kFixed, "N/m",
     27.5713, Rule::kPositive, kNone, kNone, "Tube stiffness K (Table 7)"},
    {Type::kReal, kDamping, 1, "damping", Causality::kParameter, Variability::kFixed, "N.s/m",
     0.2821, Rule::kNonNegative, kNone, kNone, "Tube damping b (Table 7)"},
    {Type::kReal, kForceFactor, 1, "force_factor", Causality::kParameter, Variability::kFixed,
     "V/N", 0.7557e6, Rule::kPositive, kNone, kNone, "Tube voltage per force"},
    {Type::kReal, kVelocityCutoff, 1, "velocity_cutoff_hz", Causality::kParameter,
     Variability::kFixed, "Hz", 500.0, Rule::kPositive, kNone, kNone,
     "Cut-off of the q_pzt filtered derivative, below 1/(2T)"},
    {Type::kReal, kVoltageMin, 1, "voltage_min", Causality::kParameter, Variability::kFixed, "V",
     -200.0, Rule::kFinite, kNone, kNone, "Lower tube voltage limit"},
    {Type::kReal, kVoltageMax, 1, "voltage_max", Causality::kParameter, Variability::kFixed, "V",
     200.0, Rule::kFinite, kNone, kNone, "Upper tube voltage limit, > voltage_min"},
    {Type::kReal, kAmplifierGain, 1, "amplifier_gain", Causality::kParameter, Variability::kFixed,
     "", 20.0, Rule::kPositive, kNone, kNone, "Tube voltage per amplifier command"},
    {Type::kReal, kSensorMin, 1, "sensor_min", Causality::kParameter, Variability::kFixed, "m",
     -200e-6, Rule::kFinite, kNone, kNone, "Lower end of the valid sensor range (both sensors)"},
    {Type::kReal, kSensorMax, 1, "sensor_max", Causality::kParameter, Variability::kFixed, "m",
     200e-6, Rule::kFinite, kNone, kNone, "Upper end of the valid sensor range, > sensor_min"},
    {Type::kReal, kBumplessTimeConstant, 1, "bumpless_time_constant", Causality::kParameter,
     Variability::kFixed, "s", 0.02, Rule::kPositive, kNone, kNone,
     "Decay time of the bumpless offset after a gain change or a setpoint jump"},
    {Type::kReal, kSafeVoltage, 1, "safe_voltage", Causality::kParameter, Variability::kFixed, "V",
     0.0, Rule::kFinite, kNone, kNone, "Output while a fault is latched"},
    {Type::kReal, kBumplessThreshold, 1, "bumpless_threshold", Causality::kParameter,
     Variability::kFixed, "m", 0.5e-6, Rule::kNonNegative, kNone, kNone,
     "Setpoint jumps above this are bumpless; smaller ones act at once"},
    {Type::kReal, kModalGain, 1, "modal_gain", Causality::kParameter, Variability::kFixed, "1/s",
     50.0, Rule::kNonNegative, kNone, kNone, "Observer law: q_d = g delta^ (active damping gain)"},
    {Type::kReal, kForceNoise, 1, "force_noise", Causality::kParameter, Variability::kFixed,
     "N/sqrt(Hz)", 1e-7, Rule::kPositive, kNone, kNone,
     "Observer law: process noise on the tube force"},
    {Type::kReal, kModeNoise, 1, "mode_noise", Causality::kParameter, Variability::kFixed,
     "m/(s2.sqrt(Hz))", 1e-4, Rule::kPositive, kNone, kNone,
     "Observer law: process noise on the mode's acceleration"},
    {Type::kReal, kSensorNoise, 1, "sensor_noise", Causality::kParameter, Variability::kFixed, "m",
     20e-9, Rule::kPositive, kNone, kNone, "Observer law: per-sample sensor std"},
    {Type::kReal, kModelA, 16, "model_a", Causality::kParameter, Variability::kFixed, "", 0.0,
     Rule::kFinite, kNone, kNone,
     "Observer law: reduced model A (row-major, z = [p_pzt, q_pzt, delta, delta'], SI), from "
     "phrod.controllers.nominal_observer_model() or phrod_controller_derive_fiber_model"},
    {Type::kReal, kModelB, 4, "model_b", Causality::kParameter, Variability::kFixed, "", 0.0,
     Rule::kFinite, kNone, kNone, "Observer law: reduced model B, per N"},
    // The actuator compensation (phrod_tube_model, phrod_controller_set_compensation).
    {Type::kReal, kCompensationGain, 1, "compensation_gain", Causality::kParameter,
     Variability::kFixed, "", 1.0, Rule::kPositive, kNone, kNone,
     "Compensation: the tube's gain on the effective voltage (1: none)"},
    {Type::kReal, kThresholds, 16, "hysteresis_thresholds", Causality::kParameter,
     Variability::kFixed, "V", 0.0, Rule::kFinite, kNone, kNone,
     "Compensation: Prandtl-Ishlinskii play thresholds (the first 0, increasing)"},
    {Type::kReal, kWeights, 16, "hysteresis_weights", Causality::kParameter, Variability::kFixed,
     "", 0.0, Rule::kFinite, kNone, kNone,
     "Compensation: Prandtl-Ishlinskii weights (the first > 0, partial sums > 0; identity: "
     "1, 0, ...)"},
    {Type::kReal, kCreepWeights, 8, "creep_weights", Causality::kParameter, Variability::kFixed, "",
     0.0, Rule::kFinite, kNone, kNone, "Compensation: creep term weights"},
    {Type::kReal, kCreepTimeConstants, 8, "creep_time_constants", Causality::kParameter,
     Variability::kFixed, "s", 1.0, Rule::kPositive, kNone, kNone,
     "Compensation: creep term time constants"},
    // Integers.
    {Type::kInteger, kStatusX, 1, "status_x", Causality::kOutput, Variability::kDiscrete, "", 0.0,
     Rule::kAnything, kNone, kNone,
     "Status bits, x axis: 1 saturated, 2 non-finite sample, 4 out of range, 8 stale, 16 latched"},
    {Type::kInteger, kStatusY, 1, "status_y", Causality::kOutput, Variability::kDiscrete, "", 0.0,
     Rule::kAnything, kNone, kNone, "Status bits, y axis (as status_x)"},
    {Type::kInteger, kFault, 1, "fault", Causality::kOutput, Variability::kDiscrete, "", 0.0,
     Rule::kAnything, kNone, kNone,
     "Fault bits of both axes (status without the saturation bit); 0 when healthy"},
    {Type::kInteger, kLaw, 1, "law", Causality::kParameter, Variability::kFixed, "", 0.0,
     Rule::kRange, 0.0, 2.0, "Control law: 0 eq. (61), 1 collocated, 2 observer"},
    {Type::kInteger, kMaxStaleSteps, 1, "max_stale_steps", Causality::kParameter,
     Variability::kFixed, "", 10.0, Rule::kRange, 1.0, 1e9,
     "Steps without a new sample before a stale fault"},
    {Type::kInteger, kLatencyPeriods, 1, "latency_periods", Causality::kParameter,
     Variability::kFixed, "", 1.0, Rule::kRange, 0.0, 15.0,
     "Observer law: sensor latency compensated, periods"},
    {Type::kInteger, kPlayCount, 1, "hysteresis_play_count", Causality::kParameter,
     Variability::kFixed, "", 1.0, Rule::kRange, 1.0, 16.0,
     "Compensation: number of plays used (1 with weight 1: none)"},
    {Type::kInteger, kCreepTermCount, 1, "creep_term_count", Causality::kParameter,
     Variability::kFixed, "", 0.0, Rule::kRange, 0.0, 8.0,
     "Compensation: number of creep terms used (0: none)"},
};

inline constexpr std::size_t kVariableRows = sizeof(kVariables) / sizeof(kVariables[0]);

/// The start value of element `index` of a row: the first hysteresis weight starts at 1.
inline double controller_start(const Variable& v, int index) {
  return (v.type == Type::kReal && v.value_reference == kWeights && index == 0) ? 1.0 : v.start;
}

inline constexpr Model kControllerModel = {
    "phrod_controller",
    "phrod's embedded IDA-PBC controller (thesis eq. 61, collocated, observer), two axes; the C "
    "API phrod_controller_step at a fixed sample period",
    kVariables,
    kVariableRows,
    controller_start,
    false,
    real_start(kVariables, kVariableRows, kSamplePeriod),
    0.1,
    "Non-finite setpoints",
    "Initialisation (debug logging)"};

}  // namespace phrod::fmu
