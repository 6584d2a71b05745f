#include "phrod/loop/continuous_actuator.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "phrod/core/constants.hpp"
#include "phrod/core/validation.hpp"

namespace phrod {

namespace {

// A map's own check, its message prefixed with the option that holds it.
void validate_map(const char* name, const TubeNonlinearityParams& map) {
  try {
    map.validate();
  } catch (const std::invalid_argument& error) {
    throw std::invalid_argument(std::string(name) + ": " + error.what());
  }
  if (map.has_rate_dependent_part()) {
    throw std::invalid_argument(
        std::string(name) + ": bouc_wen.a = " + format_value(map.bouc_wen.a) +
        " and relaxation.fraction = " + format_value(map.relaxation.fraction) +
        " are invalid: they must be 0 (the continuous loop models the "
        "PI operator, the creep and the gain; the sampled rig models "
        "the Bouc-Wen element and the relaxation)");
  }
}

// The play of threshold r with memory m moved by x (its straight path): clamp(m, x - r, x + r).
inline double play(double memory, double input, double threshold) {
  return std::max(input - threshold, std::min(input + threshold, memory));
}

// A play moves with its input at this point (the clamp is active): the zero-threshold play
// always; the others when the input is at or beyond the edge of the play's band.
inline bool play_moves(double memory, double input, double threshold) {
  return input - threshold >= memory || input + threshold <= memory;
}

// sum_i w_i clamp(m_i, x - r_i, x + r_i) and the slope of the moving plays.
double pi_output(const PrandtlIshlinskiiParams& params,
                 const std::array<double, kMaxPlayOperators>& memory, double input, double& slope) {
  double output = 0.0;
  slope = 0.0;
  for (int i = 0; i < params.play_count; ++i) {
    output += params.weights[i] * play(memory[i], input, params.thresholds[i]);
    if (play_moves(memory[i], input, params.thresholds[i])) slope += params.weights[i];
  }
  return output;
}

}  // namespace

void LoopActuatorOptions::validate() const {
  validate_map("LoopActuatorOptions.tube", tube);
  if (!(amplifier_bandwidth > 0.0)) {  // NaN fails too
    throw std::invalid_argument(
        "LoopActuatorOptions.amplifier_bandwidth = " + format_value(amplifier_bandwidth) +
        " Hz is invalid: it must be > 0 (or +infinity: no lag)");
  }
  if (compensation) validate_map("LoopActuatorOptions.compensation", *compensation);
}

bool LoopActuatorOptions::is_linear() const noexcept {
  return tube.is_identity() && !std::isfinite(amplifier_bandwidth) &&
         (!compensation || compensation->is_identity());
}

struct LoopActuator::Chain {
  double wanted_stroke = 0.0;  // s_d, the compensation's PI input
  double inverse_slope = 1.0;  // dV_cmd / ds_d
  double model_stroke = 0.0;   // s_m = Gamma_c[V_a], the believed stroke of the applied voltage
  double model_slope = 1.0;    // ds_m / dV_a
  double command = 0.0;        // V_cmd
  double electrode = 0.0;      // V_a
  double stroke = 0.0;         // s
  double plant_slope = 1.0;    // ds / dV_a
  double effective = 0.0;      // V_eff
};

LoopActuator::LoopActuator(const LoopActuatorOptions& options, double force_factor)
    : options_(options), force_factor_(force_factor) {
  options_.validate();
  require_positive("force_factor", force_factor, "V/N");
  linear_ = options_.is_linear();
  compensated_ = options_.compensation && !options_.compensation->is_identity();
  if (compensated_) inverse_ = inverse_prandtl_ishlinskii(options_.compensation->hysteresis);
  lag_ = std::isfinite(options_.amplifier_bandwidth);
  omega_c_ = lag_ ? 2.0 * kPi * options_.amplifier_bandwidth : 0.0;
  plant_creep_ = options_.tube.creep.term_count;
  model_creep_ = compensated_ ? options_.compensation->creep.term_count : 0;
  states_per_axis_ = linear_ ? 0 : plant_creep_ + (lag_ ? 1 : 0) + model_creep_;
}

LoopActuator::Chain LoopActuator::chain(double beta, const double* a,
                                        const ActuatorAxisMemory& memory) const {
  Chain c;
  const double wanted = force_factor_ * beta;  // V = f beta, the linear tube's voltage
  if (compensated_) {
    const TubeNonlinearityParams& model = *options_.compensation;
    const double* model_states = a + plant_creep_ + (lag_ ? 1 : 0);
    // The creep's exact continuous inverse (instantaneous gain 1), then the inverse PI.
    c.wanted_stroke = wanted / model.gain;
    for (int k = 0; k < model_creep_; ++k)
      c.wanted_stroke -= model.creep.weights[k] * model_states[k];
    // The inverse's states consistent with the model's (hysteresis.hpp, Kuhnen):
    // y'_j = W_j y_j + sum_{i>j} w_i y_i, from the model's plays, which follow V_a.
    const PrandtlIshlinskiiParams& forward = model.hysteresis;
    std::array<double, kMaxPlayOperators> inverse_states{};
    double tail = 0.0;  // sum_{i>j} w_i y_i
    for (int j = forward.play_count - 1; j >= 0; --j) {
      double partial = 0.0;
      for (int i = 0; i <= j; ++i) partial += forward.weights[i];
      inverse_states[j] = partial * memory.inverse[j] + tail;
      tail += forward.weights[j] * memory.inverse[j];
    }
    c.command = pi_output(inverse_, inverse_states, c.wanted_stroke, c.inverse_slope);
  } else {
    c.wanted_stroke = wanted;
    c.command = wanted;
  }
  c.electrode = lag_ ? a[plant_creep_] : c.command;
  const TubeNonlinearityParams& tube = options_.tube;
  c.stroke = pi_output(tube.hysteresis, memory.plant, c.electrode, c.plant_slope);
  if (compensated_) {
    c.model_stroke =
        pi_output(options_.compensation->hysteresis, memory.inverse, c.electrode, c.model_slope);
  }
  double creeping = c.stroke;
  for (int k = 0; k < plant_creep_; ++k) creeping += tube.creep.weights[k] * a[k];
  c.effective = tube.gain * creeping;
  return c;
}

ActuatorAxisEvaluation LoopActuator::evaluate(double beta, const double* states,
                                              const ActuatorAxisMemory& memory) const {
  const Chain c = chain(beta, states, memory);
  ActuatorAxisEvaluation out;
  out.wanted_stroke = c.wanted_stroke;
  out.command_voltage = c.command;
  out.electrode_voltage = c.electrode;
  out.stroke = c.stroke;
  out.effective_voltage = c.effective;
  out.force = c.effective / force_factor_;
  return out;
}

void LoopActuator::rates(double beta, const double* a, const ActuatorAxisMemory& memory,
                         double* rates) const {
  const Chain c = chain(beta, a, memory);
  const CreepParams& creep = options_.tube.creep;
  for (int k = 0; k < plant_creep_; ++k) rates[k] = (c.stroke - a[k]) / creep.time_constants[k];
  int offset = plant_creep_;
  if (lag_) rates[offset++] = omega_c_ * (c.command - c.electrode);
  for (int k = 0; k < model_creep_; ++k) {
    rates[offset + k] =
        (c.model_stroke - a[offset + k]) / options_.compensation->creep.time_constants[k];
  }
}

void LoopActuator::partials(double beta, const double* a, const ActuatorAxisMemory& memory,
                            bool small_signal, double& force_beta, double* force_states,
                            double* rates_beta, double* rates_states) const {
  const int n = states_per_axis_;
  const Chain c = chain(beta, a, memory);
  const double inverse_slope = small_signal && compensated_ ? inverse_.weights[0] : c.inverse_slope;
  const double plant_slope = small_signal ? options_.tube.hysteresis.weights[0] : c.plant_slope;
  const double model_slope =
      !compensated_ ? 0.0
                    : (small_signal ? options_.compensation->hysteresis.weights[0] : c.model_slope);
  const TubeNonlinearityParams& tube = options_.tube;
  const int lag_index = plant_creep_;
  const int model_offset = plant_creep_ + (lag_ ? 1 : 0);
  const double model_gain = compensated_ ? options_.compensation->gain : 1.0;
  // d s_d / d beta, d s_d / d z^_k; d V_cmd / d (.) = inverse_slope d s_d / d (.).
  const double wanted_beta = force_factor_ / model_gain;
  const double command_scale = compensated_ ? inverse_slope : 1.0;
  const double command_beta = command_scale * wanted_beta;
  std::fill(force_states, force_states + n, 0.0);
  std::fill(rates_beta, rates_beta + n, 0.0);
  std::fill(rates_states, rates_states + n * n, 0.0);
  // d V_a / d (beta, a): through V_cmd without the lag, the state itself with it.
  double electrode_beta = lag_ ? 0.0 : command_beta;
  double electrode_states[64] = {};  // n <= 8 + 1 + 8
  if (lag_) {
    electrode_states[lag_index] = 1.0;
  } else {
    for (int k = 0; k < model_creep_; ++k) {
      electrode_states[model_offset + k] = -command_scale * options_.compensation->creep.weights[k];
    }
  }
  // ds / d(.) = plant_slope d V_a / d(.); F = g (s + sum c_k z_k) / f.
  const double force_scale = tube.gain / force_factor_;
  force_beta = force_scale * plant_slope * electrode_beta;
  for (int j = 0; j < n; ++j) force_states[j] = force_scale * plant_slope * electrode_states[j];
  for (int k = 0; k < plant_creep_; ++k) force_states[k] += force_scale * tube.creep.weights[k];
  // z_k' = (s - z_k) / tau_k.
  for (int k = 0; k < plant_creep_; ++k) {
    const double rate = 1.0 / tube.creep.time_constants[k];
    rates_beta[k] = rate * plant_slope * electrode_beta;
    for (int j = 0; j < n; ++j) rates_states[k * n + j] = rate * plant_slope * electrode_states[j];
    rates_states[k * n + k] -= rate;
  }
  // V_a' = omega_c (V_cmd - V_a).
  if (lag_) {
    rates_beta[lag_index] = omega_c_ * command_beta;
    rates_states[lag_index * n + lag_index] = -omega_c_;
    for (int k = 0; k < model_creep_; ++k) {
      rates_states[lag_index * n + model_offset + k] =
          -omega_c_ * command_scale * options_.compensation->creep.weights[k];
    }
  }
  // z^_k' = (s_m - z^_k) / tau'_k, s_m = Gamma_c[V_a]: d s_m = model_slope d V_a.
  for (int k = 0; k < model_creep_; ++k) {
    const CreepParams& model = options_.compensation->creep;
    const int row = model_offset + k;
    const double rate = 1.0 / model.time_constants[k];
    rates_beta[row] = rate * model_slope * electrode_beta;
    for (int j = 0; j < n; ++j)
      rates_states[row * n + j] = rate * model_slope * electrode_states[j];
    rates_states[row * n + row] -= rate;
  }
}

void LoopActuator::update_memory(double beta, const double* states,
                                 ActuatorAxisMemory& memory) const {
  const Chain c = chain(beta, states, memory);
  const PrandtlIshlinskiiParams& plant = options_.tube.hysteresis;
  for (int i = 0; i < plant.play_count; ++i) {
    const double moved = play(memory.plant[i], c.electrode, plant.thresholds[i]);
    // The play's dissipation w_i r_i |dy_i| (hysteresis.hpp).
    memory.dissipated += plant.weights[i] * plant.thresholds[i] * std::abs(moved - memory.plant[i]);
    memory.plant[i] = moved;
  }
  if (compensated_) {
    // The model's plays follow the voltage applied, as the embedded controller's model does.
    const PrandtlIshlinskiiParams& model = options_.compensation->hysteresis;
    for (int j = 0; j < model.play_count; ++j) {
      memory.inverse[j] = play(memory.inverse[j], c.electrode, model.thresholds[j]);
    }
  }
}

void LoopActuator::rest(double beta, double* states, ActuatorAxisMemory& memory) const {
  memory = ActuatorAxisMemory{};
  if (linear_) return;
  // Every play at rest at the command V_cmd = V_a (a state the chain reaches after a long hold
  // at one voltage); the creep settled on the strokes there.
  double command = force_factor_ * beta;
  const auto total = [](const PrandtlIshlinskiiParams& p) {
    double sum = 0.0;
    for (int i = 0; i < p.play_count; ++i) sum += p.weights[i];
    return sum;
  };
  if (compensated_) {
    // The command whose believed static effect is the wanted voltage: g_c (1 + sum c'_k) W_c V.
    const TubeNonlinearityParams& model = *options_.compensation;
    double static_gain = 1.0;
    for (int k = 0; k < model_creep_; ++k) static_gain += model.creep.weights[k];
    command /= model.gain * static_gain * total(model.hysteresis);
    const double model_stroke = total(model.hysteresis) * command;
    for (int k = 0; k < model_creep_; ++k) {
      states[plant_creep_ + (lag_ ? 1 : 0) + k] = model_stroke;
    }
    memory.inverse.fill(command);
  }
  if (lag_) states[plant_creep_] = command;
  memory.plant.fill(command);
  for (int k = 0; k < plant_creep_; ++k) states[k] = total(options_.tube.hysteresis) * command;
}

}  // namespace phrod
