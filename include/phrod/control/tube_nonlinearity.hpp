#pragma once
/// @file tube_nonlinearity.hpp
/// The real tube's voltage-to-force map, one axis: rate-independent hysteresis (a
/// Prandtl-Ishlinskii operator, hysteresis.hpp) followed by creep (creep.hpp) and the axis's gain,
/// between the voltage on the electrodes V and the effective voltage V_eff whose force
/// V_eff / force_factor drives the linear tube of eq. (41):
/// @f[ V_\mathrm{eff} = g \cdot \mathcal{C}[\,\Gamma[V]\,] @f]
/// (Gamma the PI operator, C the creep operator, g the axis gain). The thesis's linear tube is
/// the identity map (one play of threshold 0 and weight 1, no creep term, g = 1), the default,
/// and then every operation below is exact (bit for bit the voltage).
///
/// Discrete, at a fixed period T, for a voltage held over each period (the rig's zero-order
/// hold): the plays' update is exact for a held input; the held effective voltage is the creep
/// output's exact mean over the period (CreepOperator::mean_output), so the tube receives the
/// exact impulse of the creeping force. The map is used twice: in the simulated rig as the plant
/// (step), and in the embedded controller as the model it compensates (inverse, then step with
/// the voltage actually applied, so clamping never puts the model's memory out of step).
///
/// Compensation (exact): the inverse of the held map is the creep mean solved for its input
/// (affine), then the inverse PI operator (Kuhnen: again a PI operator, hysteresis.hpp) with
/// the states consistent with the forward operator's, computed from them at each call, and
/// divided by g. No heap, bounded time (16 plays, 8 creep terms).
///
/// In phrod_embedded: fixed size, copyable, no pointers, noexcept step and inverse.
///
/// Optional parts of the simulated tube (off by default; the rig's plant only, refused by the
/// compensation and by the continuous loop: see has_rate_dependent_part): a Bouc-Wen element
/// (bouc_wen.hpp, rate-independent) beside the PI operator, and a dielectric relaxation
/// (dielectric_relaxation.hpp, the rate-dependent part) beside them, both on the same voltage:
/// @f[ V_\mathrm{eff} = g \big( \mathcal{C}[\,\Gamma[V] - h[V]\,] - c\,(V - z) \big) . @f]
/// In parallel, their loop areas (dissipations) add exactly; the relaxation is outside the creep
/// so that both keep their exact held means.

#include "phrod/control/bouc_wen.hpp"
#include "phrod/control/creep.hpp"
#include "phrod/control/dielectric_relaxation.hpp"
#include "phrod/control/hysteresis.hpp"

namespace phrod {

struct TubeNonlinearityParams {
  PrandtlIshlinskiiParams hysteresis;     ///< V -> V; the default is one play r = 0, w = 1 (none).
  CreepParams creep;                      ///< The default has no term (no creep).
  double gain = 1.0;                      ///< g, the axis's gain on the effective voltage, > 0.
  BoucWenParams bouc_wen;                 ///< The default is off (A = 0).
  DielectricRelaxationParams relaxation;  ///< The default is off (c = 0).

  /// @throws std::invalid_argument naming the field (the operators' own checks, and a gain not
  /// finite and > 0).
  void validate() const;
  /// True for the identity map (the thesis's linear tube).
  bool is_identity() const noexcept;
  /// True when the Bouc-Wen element or the dielectric relaxation is on: the map has no exact
  /// inverse here (the compensation refuses it) and the continuous loop does not model it.
  bool has_rate_dependent_part() const noexcept {
    return !bouc_wen.is_off() || !relaxation.is_off();
  }
};

class TubeNonlinearity {
 public:
  /// At rest at 0 V (every play and creep state 0).
  /// @throws std::invalid_argument if `params` is invalid or `sample_period` not finite and > 0.
  TubeNonlinearity(const TubeNonlinearityParams& params, double sample_period);

  /// Applies `voltage` for the next period: updates the plays and the creep state and returns
  /// the effective voltage held over the period. Non-finite: the state is kept and the last
  /// effective voltage returned.
  double step(double voltage) noexcept;
  /// The effective voltage step(voltage) would return (state unchanged).
  double preview(double voltage) const noexcept;
  /// The voltage V for which step(V) returns `effective_voltage` (state unchanged): the exact
  /// inverse of the PI operator, the creep and g. Non-finite: the last voltage. A map with a
  /// Bouc-Wen element or a relaxation (has_rate_dependent_part) is not inverted: those parts
  /// are left out (the embedded controller refuses such a model).
  double inverse(double effective_voltage) const noexcept;

  /// The last effective voltage, V.
  double effective_voltage() const noexcept { return effective_voltage_; }
  /// The last voltage applied, V.
  double voltage() const noexcept { return hysteresis_.input(); }
  /// The dissipated energy in V^2: the plays' (PrandtlIshlinskii::dissipated_energy: the
  /// enclosed area of the PI output against V) plus the Bouc-Wen element's and the
  /// relaxation's (their loop areas, which add: the three act in parallel on V); divided by
  /// force_factor^2 K it is the quasi-static work lost per loop by the tube's free stroke
  /// (docs/model.md). Without the optional parts it is the plays' alone, as before.
  double dissipated_energy() const noexcept {
    return hysteresis_.dissipated_energy() + bouc_wen_.dissipated_energy() +
           relaxation_.dissipated_energy();
  }
  const TubeNonlinearityParams& params() const noexcept { return params_; }
  const PrandtlIshlinskii& hysteresis() const noexcept { return hysteresis_; }
  const CreepOperator& creep() const noexcept { return creep_; }
  const BoucWen& bouc_wen() const noexcept { return bouc_wen_; }
  const DielectricRelaxation& relaxation() const noexcept { return relaxation_; }
  bool is_identity() const noexcept { return identity_; }

 private:
  TubeNonlinearityParams params_;
  PrandtlIshlinskiiParams inverse_hysteresis_;
  PrandtlIshlinskii hysteresis_;
  CreepOperator creep_;
  BoucWen bouc_wen_;
  DielectricRelaxation relaxation_;
  double effective_voltage_ = 0.0;
  bool identity_ = true;
};

}  // namespace phrod
