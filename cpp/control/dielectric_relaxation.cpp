#include "phrod/control/dielectric_relaxation.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "phrod/core/validation.hpp"

namespace phrod {

void DielectricRelaxationParams::validate() const {
  if (!(std::isfinite(fraction) && fraction >= 0.0 && fraction < 1.0)) {
    throw std::invalid_argument("DielectricRelaxationParams.fraction = " + format_value(fraction) +
                                " is invalid: it must lie in [0, 1) (1 would leave no "
                                "instantaneous response)");
  }
  if (fraction > 0.0) {
    require_positive("DielectricRelaxationParams.time_constant", time_constant, "s");
  } else {
    require_non_negative("DielectricRelaxationParams.time_constant", time_constant, "s");
  }
}

DielectricRelaxation::DielectricRelaxation(const DielectricRelaxationParams& params,
                                           double sample_period, double initial_input)
    : params_(params), state_(initial_input) {
  params_.validate();
  require_positive("DielectricRelaxation sample_period", sample_period, "s");
  require_finite("DielectricRelaxation initial_input", initial_input, "V");
  if (!params_.is_off()) {
    const double ratio = sample_period / params_.time_constant;
    advance_ = -std::expm1(-ratio);
    mean_memory_ = advance_ / ratio;
  }
}

double DielectricRelaxation::mean_loss(double input) const noexcept {
  if (!std::isfinite(input)) return last_loss_;
  // The mean of u - z(t) over the period is (u - z_0) m.
  return params_.fraction * mean_memory_ * (input - state_);
}

double DielectricRelaxation::step(double input) noexcept {
  if (!std::isfinite(input)) return last_loss_;
  last_loss_ = mean_loss(input);
  const double before = input - state_;
  state_ += advance_ * before;
  const double after = input - state_;
  dissipated_energy_ += 0.5 * params_.fraction * (before * before - after * after);
  return last_loss_;
}

}  // namespace phrod
