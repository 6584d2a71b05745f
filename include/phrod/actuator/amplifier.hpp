#pragma once
/// @file amplifier.hpp
/// A voltage amplifier (A400DI class) with dynamics: gain, a first-order bandwidth, a slew-rate
/// limit and output limits. Used nowhere yet; with its defaults (infinite bandwidth, no slew
/// limit) it reproduces the rig's AmplifierModel (rig/simulated_rig.hpp) bit for bit:
/// v = clamp(gain * command, output_min, output_max).
///
/// One step of length T with the command held (zero-order hold):
/// 1. the first-order lag, exact for a held input, @f$ \omega_c = 2\pi f_c @f$:
///    @f[ v_f = v + (g\,u - v)\,(1 - e^{-\omega_c T}) @f]
///    (v_f = g u exactly when f_c is infinite);
/// 2. the slew clamp: @f$ v_s = v + \mathrm{clamp}(v_f - v, -S T, S T) @f$ (v_s = v_f exactly
///    when S is infinite);
/// 3. the output limits: @f$ v \leftarrow \mathrm{clamp}(v_s, v_{min}, v_{max}) @f$.
/// The slew clamp after the exact lag is a splitting (the two are not exact together when the
/// lag would move faster than S): first order in T where the slew limit is active.

#include <limits>

namespace phrod {

struct AmplifierDynamicsParams {
  double gain = 20.0;          ///< V per command unit (A400DI: 20x).
  double output_min = -200.0;  ///< V.
  double output_max = 200.0;   ///< V.
  /// f_c, Hz, > 0 (infinite: no lag).
  double bandwidth = std::numeric_limits<double>::infinity();
  /// S, V/s, > 0 (infinite: no slew limit).
  double slew_rate = std::numeric_limits<double>::infinity();

  /// @throws std::invalid_argument naming the field, its value and the valid range: gain not
  /// finite and > 0, output_min not finite, output_max not finite and > output_min, bandwidth
  /// or slew_rate not > 0 (NaN included; +infinity allowed).
  void validate() const;
};

class AmplifierDynamics {
 public:
  /// @throws std::invalid_argument if `params` is invalid or `initial_voltage` is not finite.
  explicit AmplifierDynamics(const AmplifierDynamicsParams& params = {},
                             double initial_voltage = 0.0);

  /// Advances by `duration` s (>= 0) with `command` held and returns the output voltage, V.
  /// A non-finite command or duration, or a negative duration, holds the output.
  double step(double command, double duration) noexcept;

  double voltage() const noexcept { return voltage_; }
  const AmplifierDynamicsParams& params() const noexcept { return params_; }

 private:
  AmplifierDynamicsParams params_;
  double voltage_ = 0.0;
};

}  // namespace phrod
