#pragma once
/// @file dielectric_relaxation.hpp
/// The tube's rate-dependent part: a Debye-type dielectric relaxation (Debye, "Polar
/// Molecules", 1929; Jonscher, "Dielectric Relaxation in Solids", 1983): a fraction c of the
/// tube's response to the voltage builds up with a time constant tau instead of at once.
/// Off by default (c = 0). In phrod_embedded: fixed size, no heap, noexcept step.
///
/// The branch lags the voltage V and takes from the effective voltage the part not yet built
/// up, q = c (V - z):
/// @f[ \dot z = (V - z)/\tau, \qquad V_\mathrm{eff} \mathrel{-}= q = c\,(V - z) , @f]
/// so a step of V gives (1 - c) of its response at once and the rest with tau; a sine of
/// angular frequency omega loses c omega tau / sqrt(1 + omega^2 tau^2) of its amplitude, phase
/// shifted: the loop of V_eff against V is an ellipse whose width grows with the rate. This is
/// the part of the model that is not rate-independent (the PI operator, the Bouc-Wen element
/// and the creep's loop shape at a given rate are; the creep is rate-dependent too, but at
/// seconds, not at the scan's milliseconds).
///
/// Exact for a voltage u held over the period T (the rig's zero-order hold), with
/// a = 1 - exp(-T/tau) and m = (tau/T) a: z <- z + a (u - z), and the branch's held mean over
/// the period is c m (u - z) (z at the period's start), so the tube gets the exact impulse.
///
/// Dissipation (V^2, the map's loop area as PrandtlIshlinskii::dissipated_energy): the branch
/// is V_eff = -c V + c z (plus the parallel parts), so oint V dV_eff over a closed loop gains
/// c oint V dz = c oint (V - z) dz = c tau int (dz/dt)^2 dt >= 0; over one held period it is
/// exactly c ((u - z_0)^2 - (u - z_1)^2) / 2, booked per step.

namespace phrod {

struct DielectricRelaxationParams {
  double fraction = 0.0;       ///< c, dimensionless, in [0, 1): 0 is off.
  double time_constant = 0.0;  ///< tau, s: > 0 when c > 0.

  /// @throws std::invalid_argument naming the field, its value and the valid range.
  void validate() const;
  bool is_off() const noexcept { return fraction == 0.0; }
};

class DielectricRelaxation {
 public:
  /// At rest at `initial_input` (z = it).
  /// @throws std::invalid_argument if `params` is invalid, `sample_period` is not finite and
  /// > 0, or `initial_input` is not finite.
  DielectricRelaxation(const DielectricRelaxationParams& params, double sample_period,
                       double initial_input = 0.0);

  /// The branch's mean q over the next period if `input` is held over it (state unchanged).
  double mean_loss(double input) const noexcept;
  /// Holds `input` over one period: returns the period's mean q, advances z, books the
  /// dissipation. Non-finite: the state is kept, the last mean returned.
  double step(double input) noexcept;

  double state() const noexcept { return state_; }
  const DielectricRelaxationParams& params() const noexcept { return params_; }
  /// c tau int (dz/dt)^2 dt since construction, V^2.
  double dissipated_energy() const noexcept { return dissipated_energy_; }

 private:
  DielectricRelaxationParams params_;
  double advance_ = 0.0;      // a
  double mean_memory_ = 0.0;  // m
  double state_ = 0.0;        // z
  double last_loss_ = 0.0;
  double dissipated_energy_ = 0.0;
};

}  // namespace phrod
