#pragma once
/// @file control_law.hpp
/// The boundary control laws of phrod, one function each, per lateral axis, in plain scalars:
/// the one home of the arithmetic that the simulation loop (closed_loop.hpp), the embedded step
/// (embedded_controller.hpp) and the IDA-PBC controller class (ida_pbc.hpp) evaluate.
///
/// Header-only, Eigen-free, allocation-free and noexcept: the embedded step inlines them.
///
///  - IDA-PBC, eq. (61), tip feedback (the thesis's law):
///    @f[ \beta = K_t (p^* - p) + K p_{pzt} + (b - b_t) q_{pzt} @f]
///  - collocated: eq. (61) with p -> p_pzt;
///  - observer-based active damping: collocated energy shaping with the estimated tube velocity
///    q^ and the damping injection -bt (q^ - g delta^) of the first mode's estimated deflection
///    delta^:
///    @f[ \beta = K_t (p^* - p_{pzt}) + K p_{pzt} + b \hat q - b_t (\hat q - g \hat\delta) @f]
///
/// Units: positions m, velocities m/s, Kt and K N/m, b and bt N s/m, g 1/s, beta N.

namespace phrod {

/// The gains of one axis: the shaped stiffness Kt and the injected damping bt (eq. 61) and the
/// tube's believed stiffness K and damping b (Table 7), which the law cancels.
struct LawGains {
  double Kt;         ///< N/m.
  double bt;         ///< N s/m.
  double stiffness;  ///< K of the tube, N/m.
  double damping;    ///< b of the tube, N s/m.
};

/// Eq. (61): beta = Kt (p* - p) + K p_pzt + (b - bt) q_pzt, N, with p the fed-back position
/// (the tip's in the thesis's law).
inline double ida_pbc_force(const LawGains& gains, double target, double fed_back_position,
                            double actuator_position, double actuator_velocity) noexcept {
  return gains.Kt * (target - fed_back_position) + gains.stiffness * actuator_position +
         (gains.damping - gains.bt) * actuator_velocity;  // Eq. (61)
}

/// Eq. (61) with p -> p_pzt (collocated feedback), N.
inline double collocated_force(const LawGains& gains, double target, double actuator_position,
                               double actuator_velocity) noexcept {
  return ida_pbc_force(gains, target, actuator_position, actuator_position, actuator_velocity);
}

/// The observer law: beta = Kt (p* - p_pzt) + K p_pzt + b q^ - bt (q^ - g delta^), N, with q^
/// the estimated tube velocity (m/s), delta^ the estimated first-mode deflection (m) and g the
/// modal gain (1/s).
inline double observer_damping_force(const LawGains& gains, double modal_gain, double target,
                                     double actuator_position, double velocity_estimate,
                                     double deflection_estimate) noexcept {
  return gains.Kt * (target - actuator_position) + gains.stiffness * actuator_position +
         gains.damping * velocity_estimate -
         gains.bt * (velocity_estimate - modal_gain * deflection_estimate);
}

/// The partial derivatives of eq. (61) (diagonal per axis): d beta / d p = -Kt,
/// d beta / d p_pzt = K, d beta / d q_pzt = b - bt. For analytic closed-loop Jacobians.
struct IdaPbcPartials {
  double d_fed_back_position;
  double d_actuator_position;
  double d_actuator_velocity;
};

inline IdaPbcPartials ida_pbc_partials(const LawGains& gains) noexcept {
  return IdaPbcPartials{-gains.Kt, gains.stiffness, gains.damping - gains.bt};
}

/// The partial derivatives of the observer law: d beta / d p_pzt = K - Kt and
/// d beta / d z^ = [0, b - bt, bt g, 0] for z^ = [p_pzt^, q^, delta^, delta^'].
struct ObserverLawPartials {
  double d_actuator_position;
  double d_estimate[4];
};

inline ObserverLawPartials observer_damping_partials(const LawGains& gains,
                                                     double modal_gain) noexcept {
  return ObserverLawPartials{gains.stiffness - gains.Kt,
                             {0.0, gains.damping - gains.bt, gains.bt * modal_gain, 0.0}};
}

}  // namespace phrod
