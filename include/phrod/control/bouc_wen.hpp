#pragma once
/// @file bouc_wen.hpp
/// The Bouc-Wen hysteresis element of a piezo actuator (Bouc 1967, Wen 1976; the survey of
/// Ismail, Ikhouane & Rodellar, "The hysteresis Bouc-Wen model, a survey", Arch. Comput. Methods
/// Eng. 16, 2009; its piezo form V_eff = V - h of Low & Guo, J. MEMS 4, 1995 and Rakotondrabe,
/// IEEE Trans. Autom. Sci. Eng. 8, 2011), an alternative to (or a part beside) the
/// Prandtl-Ishlinskii operator in the tube's map (tube_nonlinearity.hpp). In phrod_embedded:
/// fixed size, no heap, noexcept step, bounded time.
///
/// The hysteretic voltage h (V) obeys the classic form
/// @f[ \dot h = A \dot V - \beta |\dot V|\,|h|^{n-1} h - \gamma \dot V |h|^n , @f]
/// and the element's output is -h (the map subtracts it: V_eff = Gamma[V] - h). The right-hand
/// side is homogeneous of degree one in dV/dt, so h depends on the path of V and not on its
/// speed: **the Bouc-Wen element is rate-independent**, as the PI operator is. It is integrated
/// in V along the straight path between two samples (the input's value is held between them,
/// the rig's zero-order hold): dh/dV = A - beta s |h|^(n-1) h - gamma |h|^n, s the sign of the
/// step. For n = 1 the path is piecewise linear in h and the update is **exact** (an
/// exponential in V on each side of h = 0, split where h crosses 0); for n > 1 it is RK4 in V
/// with sub-steps of at most 0.02 / L volts (L = n (beta + |gamma|) h_max^(n-1), the largest
/// |d(dh/dV)/dh|), at most kBoucWenMaxSubsteps per sample.
///
/// Bounds (from rest, h = 0): |h| <= h_max = (A / (beta + gamma))^(1/n) on every path. On
/// loading (s h > 0) the slope dh/dV falls from A to 0; after a reversal it is A + (beta -
/// gamma)|h|^n, at most 2 A beta / (beta + gamma): the map V - h is strictly increasing when
/// that is below the PI operator's smallest slope w_0 (documented, not required).
///
/// Dissipation. With the stored energy E = h^2 / (2 A) (the element's elastic part: with beta =
/// gamma = 0 it is linear, h = A V, and dissipates nothing), the dissipated energy
/// D = int h dV - E obeys
/// @f[ dD = \frac{|h|^{n+1}}{A} \big(\beta |dV| + \gamma\, \mathrm{sgn}(h)\, dV\big) \ge 0 @f]
/// when |gamma| <= beta (required: the element is passive), and over a closed loop
/// D = oint h dV = oint V d(V - h), the loop area of the map's output against its input, in V^2
/// (as PrandtlIshlinskii::dissipated_energy). Booked per sample from the exact (n = 1) or RK4
/// integral of h dV along the step.

namespace phrod {

/// The most RK4 sub-steps one sample's update may take (n > 1; n = 1 is exact in closed form).
constexpr int kBoucWenMaxSubsteps = 4096;

struct BoucWenParams {
  double a = 0.0;         ///< A, dimensionless: dh/dV at h = 0. 0: the element is off (h = 0).
  double beta = 0.0;      ///< beta, V^-n: >= |gamma|, and > 0 when A > 0.
  double gamma = 0.0;     ///< gamma, V^-n: -beta < gamma <= beta.
  double exponent = 1.0;  ///< n, dimensionless, in [1, 8].

  /// @throws std::invalid_argument naming the field, its value and the valid range: A not
  /// finite or < 0 or > 10, n outside [1, 8], beta not finite or < 0, gamma not finite or
  /// outside (-beta, beta], beta = 0 with A > 0 (h unbounded).
  void validate() const;
  /// True when A = 0: h stays 0 from rest, the element contributes nothing.
  bool is_off() const noexcept { return a == 0.0; }
  /// h_max = (A / (beta + gamma))^(1/n), V (0 when off).
  double bound() const noexcept;
};

class BoucWen {
 public:
  /// At rest: h = 0 at the input `initial_input`.
  /// @throws std::invalid_argument if `params` is invalid or `initial_input` is not finite.
  explicit BoucWen(const BoucWenParams& params, double initial_input = 0.0);

  /// Moves the input to `input` along the straight path from the last one and returns h.
  /// Non-finite: the state is kept and the last h returned. Accumulates the dissipation.
  double step(double input) noexcept;
  /// The h that step(input) would give, the state unchanged.
  double evaluate(double input) const noexcept;

  double hysteretic_voltage() const noexcept { return h_; }
  double input() const noexcept { return input_; }
  const BoucWenParams& params() const noexcept { return params_; }
  /// D, V^2, since construction (see the file's comment).
  double dissipated_energy() const noexcept { return dissipated_energy_; }
  void reset_dissipated_energy() noexcept { dissipated_energy_ = 0.0; }

 private:
  struct Move {
    double h;         // h at the path's end
    double integral;  // int h dV along the path
  };
  Move move(double from, double to) const noexcept;

  BoucWenParams params_;
  double input_ = 0.0;
  double h_ = 0.0;
  double dissipated_energy_ = 0.0;
  double lipschitz_ = 0.0;  // L of the RK4 sub-step rule (n > 1)
};

}  // namespace phrod
