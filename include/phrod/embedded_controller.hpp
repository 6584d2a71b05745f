#pragma once
/// @file embedded_controller.hpp
/// The IDA-PBC law of thesis eq. (61) as a discrete-time controller for a rig (thesis §6.3: a
/// dSpace board reading two laser sensors and driving the tube through a DAC and a 20x
/// amplifier). One axis per instance.
///
/// Each step, at a fixed sample period T:
///  1. checks the two position samples (finite, inside the sensor range, fresh);
///  2. estimates the tube's velocity q_pzt, which the rig does not measure, by a first-order
///     filtered derivative of its position: q[k] = a q[k-1] + (1 - a) (p[k] - p[k-1]) / T with
///     a = exp(-2 pi f_c T);
///  3. computes beta = Kt (p* - p) + K p_pzt + (b - bt) q_pzt (eq. 61) plus the bumpless
///     offset, the tube voltage V = force_factor * beta, clamps it to the tube's limits and
///     returns it with the amplifier's input command V / amplifier_gain.
///
/// Real-time contract: `step` allocates nothing, throws nothing and takes no lock; all its state
/// lives in the object (caller-owned storage; the object is trivially copyable). A fault (a
/// non-finite or out-of-range sample, or a sample that has not changed its sequence number for
/// `max_stale_steps` steps) puts the output at the safe voltage (0 V) and latches a fault flag
/// until `reset`. Gain and setpoint changes between steps are bumpless: the jump they would
/// cause in beta is absorbed by an offset that decays with time constant `bumpless_time_constant`.

#include <cstdint>

namespace phrod {

/// Status bits returned by a step (several may be set).
enum EmbeddedStatus : std::uint32_t {
  kStatusOk = 0,
  kStatusSaturated = 1u << 0,         ///< The voltage was clamped to a limit this step.
  kFaultNonFiniteSample = 1u << 1,    ///< A sample was NaN or infinite.
  kFaultSampleOutOfRange = 1u << 2,   ///< A sample lay outside the sensor range.
  kFaultStaleSample = 1u << 3,        ///< A sensor's sequence number stopped advancing.
  kFaultLatched = 1u << 4,            ///< A fault is latched: output held at the safe voltage.
  kFaultMask = kFaultNonFiniteSample | kFaultSampleOutOfRange | kFaultStaleSample | kFaultLatched,
};

/// Configuration of one axis, SI units. Defaults: thesis Table 7 tube, §6.3 gains, 10 kHz.
struct EmbeddedControllerConfig {
  double sample_period = 1e-4;      ///< T, s (10 kHz).
  double stiffness = 27.5713;       ///< K of the tube, N/m (Table 7).
  double damping = 0.2821;          ///< b of the tube, N s/m (Table 7).
  double force_factor = 0.7557e6;   ///< V/N (0.7557 V/µN, docs/model.md).
  double Kt = 500.0;                ///< N/m (§6.3).
  double bt = 1.0;                  ///< N s/m (§6.3).
  double velocity_cutoff_hz = 500.0;  ///< f_c of the q_pzt filtered derivative, Hz.
  double voltage_min = -200.0;      ///< Tube voltage limits, V.
  double voltage_max = 200.0;
  double amplifier_gain = 20.0;     ///< A400DI: tube voltage / DAC command.
  double sensor_min = -200e-6;      ///< Valid sensor range, m (both sensors).
  double sensor_max = 200e-6;
  int max_stale_steps = 10;         ///< Steps without a new sample before a stale fault.
  double bumpless_time_constant = 0.02;  ///< s.
  double safe_voltage = 0.0;        ///< Output while a fault is latched, V.
};

/// One position sample with the sensor's sequence number (any counter that advances with each
/// new conversion; a repeated number means the sample is not new).
struct PositionSample {
  double position;          ///< m.
  std::uint32_t sequence;
};

struct EmbeddedOutput {
  double voltage;           ///< Tube voltage, V (after clamping).
  double command;           ///< Amplifier input (DAC output), V = voltage / amplifier_gain.
  double force;             ///< beta, N (before clamping).
  double actuator_velocity; ///< The q_pzt estimate, m/s.
  std::uint32_t status;     ///< EmbeddedStatus bits.
};

class EmbeddedController {
 public:
  /// Returns an empty string when `config` is valid, otherwise a sentence naming the first
  /// invalid field, its value and the valid range. Never throws, never allocates on success.
  static const char* check(const EmbeddedControllerConfig& config);

  /// Precondition: check(config) returned "" (the C API and the Python bindings enforce it).
  explicit EmbeddedController(const EmbeddedControllerConfig& config);

  /// One control period. No allocation, no exception, no lock.
  EmbeddedOutput step(const PositionSample& tip, const PositionSample& actuator) noexcept;

  /// Gains for the next steps (bumpless). Returns false and changes nothing if invalid.
  bool set_gains(double Kt, double bt) noexcept;
  /// Setpoint p*, m, for the next steps (bumpless). Returns false if not finite.
  bool set_target(double target) noexcept;
  /// Clears a latched fault and the filter state; the next step restarts from its samples.
  void reset() noexcept;

  const EmbeddedControllerConfig& config() const noexcept { return config_; }
  double target() const noexcept { return target_; }
  std::uint32_t latched_faults() const noexcept { return latched_; }

 private:
  double law(double tip, double actuator, double velocity) const noexcept;  // Eq. (61)

  EmbeddedControllerConfig config_;
  double filter_coefficient_;
  double target_ = 0.0;
  double previous_actuator_ = 0.0;
  double velocity_ = 0.0;
  double bump_offset_ = 0.0;
  double bump_decay_;
  double last_tip_ = 0.0;
  double last_actuator_ = 0.0;
  std::uint32_t last_tip_sequence_ = 0;
  std::uint32_t last_actuator_sequence_ = 0;
  int tip_stale_steps_ = 0;
  int actuator_stale_steps_ = 0;
  bool started_ = false;
  std::uint32_t latched_ = 0;
};

}  // namespace phrod
