#include "phrod/control/bouc_wen.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "phrod/core/validation.hpp"

namespace phrod {

namespace {

// The RK4 sub-step's length times L (n > 1): the local error is ~ (0.02)^5 / 120 of h.
constexpr double kSubstepScale = 0.02;

double sign_of(double value) { return value > 0.0 ? 1.0 : (value < 0.0 ? -1.0 : 0.0); }

}  // namespace

void BoucWenParams::validate() const {
  require_in_range("BoucWenParams.a", a, 0.0, 10.0, "");
  require_in_range("BoucWenParams.exponent", exponent, 1.0, 8.0, "");
  require_non_negative("BoucWenParams.beta", beta, "V^-n");
  require_finite("BoucWenParams.gamma", gamma, "V^-n");
  if (a > 0.0 && !(beta > 0.0)) {
    throw std::invalid_argument("BoucWenParams.beta = " + format_value(beta) +
                                " V^-n is invalid: it must be > 0 when a > 0 (h is unbounded "
                                "otherwise)");
  }
  const bool lower_ok = a > 0.0 ? gamma > -beta : gamma >= -beta;
  if (!(lower_ok && gamma <= beta)) {
    throw std::invalid_argument("BoucWenParams.gamma = " + format_value(gamma) +
                                " V^-n is invalid: it must lie in (-beta, beta] = (" +
                                format_value(-beta) + ", " + format_value(beta) +
                                "] (|gamma| <= beta: the element dissipates; gamma > -beta: h "
                                "is bounded)");
  }
}

double BoucWenParams::bound() const noexcept {
  if (is_off()) return 0.0;
  return std::pow(a / (beta + gamma), 1.0 / exponent);
}

BoucWen::BoucWen(const BoucWenParams& params, double initial_input)
    : params_(params), input_(initial_input) {
  params_.validate();
  require_finite("BoucWen initial_input", initial_input, "V");
  if (!params_.is_off()) {
    lipschitz_ = params_.exponent * (params_.beta + std::abs(params_.gamma)) *
                 std::pow(params_.bound(), params_.exponent - 1.0);
  }
}

BoucWen::Move BoucWen::move(double from, double to) const noexcept {
  Move result{h_, 0.0};
  if (params_.is_off() || !(to != from)) return result;
  const double s = sign_of(to - from);
  const double a = params_.a, beta = params_.beta, gamma = params_.gamma;
  double remaining = std::abs(to - from);
  double h = h_;
  if (params_.exponent == 1.0) {
    // dh/du = s A - k h on each side of h = 0 (u the path length, dV = s du), k = beta + gamma
    // sgn(h) s: exact exponentials, at most two pieces (h crosses 0 at most once, towards the
    // sign of s A).
    for (int piece = 0; piece < 2 && remaining > 0.0; ++piece) {
      const double side = h != 0.0 ? sign_of(h) : s;
      const double k = beta + gamma * side * s;
      double length = remaining;
      bool crosses = false;
      if (side != s) {
        const double to_zero = k > 0.0 ? std::log1p(-h * k / (s * a)) / k : std::abs(h) / a;
        if (to_zero < remaining) {
          length = to_zero;
          crosses = true;
        }
      }
      double end, integral;
      if (k > 0.0) {
        const double h_inf = s * a / k;
        const double decay = std::expm1(-k * length);  // e^{-k u} - 1, in (-1, 0]
        end = h + (h - h_inf) * decay;
        integral = h_inf * length - (h - h_inf) * decay / k;
      } else {
        end = h + s * a * length;
        integral = h * length + 0.5 * s * a * length * length;
      }
      result.integral += s * integral;
      h = crosses ? 0.0 : end;
      remaining -= length;
      if (!crosses) break;
    }
    result.h = h;
    return result;
  }
  // n > 1: RK4 in u on (h, int h dV).
  const double n = params_.exponent;
  const int substeps = static_cast<int>(std::clamp(
      std::ceil(remaining * lipschitz_ / kSubstepScale), 1.0, double(kBoucWenMaxSubsteps)));
  const double du = remaining / substeps;
  const auto slope = [&](double x) {
    const double magnitude = std::pow(std::abs(x), n - 1.0);
    return s * a - beta * magnitude * x - gamma * s * magnitude * std::abs(x);
  };
  double integral = 0.0;
  for (int i = 0; i < substeps; ++i) {
    const double k1 = slope(h);
    const double k2 = slope(h + 0.5 * du * k1);
    const double k3 = slope(h + 0.5 * du * k2);
    const double k4 = slope(h + du * k3);
    // int h du over the sub-step by the same stages (Simpson's weights on the stage values).
    integral +=
        du / 6.0 * (h + 2.0 * (h + 0.5 * du * k1) + 2.0 * (h + 0.5 * du * k2) + (h + du * k3));
    h += du / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }
  result.h = h;
  result.integral = s * integral;
  return result;
}

double BoucWen::evaluate(double input) const noexcept {
  if (!std::isfinite(input)) return h_;
  return move(input_, input).h;
}

double BoucWen::step(double input) noexcept {
  if (!std::isfinite(input)) return h_;
  if (params_.is_off()) {
    input_ = input;
    return h_;
  }
  const Move moved = move(input_, input);
  dissipated_energy_ += moved.integral - (moved.h * moved.h - h_ * h_) / (2.0 * params_.a);
  h_ = moved.h;
  input_ = input;
  return h_;
}

}  // namespace phrod
