#include "phrod/control/tube_nonlinearity.hpp"

#include <cmath>

#include "phrod/core/validation.hpp"

namespace phrod {

void TubeNonlinearityParams::validate() const {
  hysteresis.validate();
  creep.validate();
  bouc_wen.validate();
  relaxation.validate();
  require_positive("TubeNonlinearityParams.gain", gain, "");
}

bool TubeNonlinearityParams::is_identity() const noexcept {
  return hysteresis.play_count == 1 && hysteresis.weights[0] == 1.0 && creep.term_count == 0 &&
         gain == 1.0 && !has_rate_dependent_part();
}

TubeNonlinearity::TubeNonlinearity(const TubeNonlinearityParams& params, double sample_period)
    : params_(params),
      inverse_hysteresis_(inverse_prandtl_ishlinskii(params.hysteresis)),
      hysteresis_(params.hysteresis, 0.0),
      creep_(params.creep, sample_period, 0.0),
      bouc_wen_(params.bouc_wen, 0.0),
      relaxation_(params.relaxation, sample_period, 0.0) {
  params_.validate();
  identity_ = params_.is_identity();
}

double TubeNonlinearity::preview(double voltage) const noexcept {
  if (!std::isfinite(voltage)) return effective_voltage_;
  if (identity_) return voltage;
  double stroke = hysteresis_.evaluate(voltage);
  if (!params_.bouc_wen.is_off()) stroke -= bouc_wen_.evaluate(voltage);
  double effective = creep_.mean_output(stroke);
  if (!params_.relaxation.is_off()) effective -= relaxation_.mean_loss(voltage);
  return params_.gain * effective;
}

double TubeNonlinearity::step(double voltage) noexcept {
  if (!std::isfinite(voltage)) return effective_voltage_;
  if (identity_) {
    hysteresis_.step(voltage);  // keeps voltage() and the (zero) dissipation bookkeeping
    effective_voltage_ = voltage;
    return voltage;
  }
  double stroke = hysteresis_.step(voltage);
  if (!params_.bouc_wen.is_off()) stroke -= bouc_wen_.step(voltage);
  // The mean over the coming period with the hysteresis' output held, then the state advanced.
  double effective = creep_.mean_output(stroke);
  creep_.step(stroke);
  // The relaxation beside it: its exact held mean (dielectric_relaxation.hpp).
  if (!params_.relaxation.is_off()) effective -= relaxation_.step(voltage);
  effective_voltage_ = params_.gain * effective;
  return effective_voltage_;
}

double TubeNonlinearity::inverse(double effective_voltage) const noexcept {
  if (!std::isfinite(effective_voltage)) return voltage();
  if (identity_) return effective_voltage;
  const double stroke = creep_.input_for_mean(effective_voltage / params_.gain);
  // The inverse PI operator from the states consistent with the forward one's (Kuhnen).
  return prandtl_ishlinskii_output(inverse_hysteresis_, hysteresis_.inverse_play_states(), stroke);
}

}  // namespace phrod
