// libFuzzer target of the two-axis C API (phrod_xy_controller_*; optional, built with
// -DPHROD_BUILD_FUZZERS=ON by Clang only, run by the README's test command when Clang is there):
// the input bytes pick the two axes' laws, a coupling (raw doubles: refused or accepted, never a
// crash), each axis's compensation (raw thresholds, weights, creep terms), then a sequence of
// steps with raw 8-byte samples and sequence numbers, targets and resets; aborts if a step
// returns an error or a voltage that is not finite or lies outside its axis's limits.
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "fuzz_reader.hpp"
#include "phrod/control/c_api.h"

namespace {
using phrod::fuzz::Reader;

// A tube model from the input: its counts folded into range (the values raw, for validation).
bool take_model(Reader& in, phrod_tube_model& model) {
  phrod_tube_model_identity(&model);
  std::uint8_t counts = 0;
  if (!in.take(counts)) return false;
  model.play_count = 1 + (counts & 0x7);
  model.creep_term_count = (counts >> 3) & 0x3;
  for (int k = 0; k < model.play_count; ++k) {
    if (!in.take(model.thresholds[k]) || !in.take(model.weights[k])) return false;
  }
  for (int k = 0; k < model.creep_term_count; ++k) {
    if (!in.take(model.creep_weights[k]) || !in.take(model.creep_time_constants[k])) {
      return false;
    }
  }
  return in.take(model.gain);
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Reader in{data, size};
  std::uint8_t laws = 0;
  if (!in.take(laws)) return 0;
  phrod_controller_config config[2];
  for (int axis = 0; axis < 2; ++axis) {
    phrod_controller_default_config(&config[axis]);
    config[axis].law = (laws >> axis) & 1;  // the observer law needs a host-derived model
    config[axis].max_frozen_steps = laws & 0x80 ? 5 : 0;
  }
  alignas(64) static unsigned char storage[32768];
  if (phrod_xy_controller_size() > sizeof(storage)) std::abort();
  phrod_xy_controller* controller = nullptr;
  if (phrod_xy_controller_init(storage, sizeof(storage), &config[0], &config[1], &controller) !=
      PHROD_OK) {
    std::abort();
  }
  std::uint8_t operation = 0;
  while (in.take(operation)) {
    switch (operation % 6) {
      case 0:
      case 1: {
        phrod_sample tip[2], actuator[2];
        for (int axis = 0; axis < 2; ++axis) {
          if (!in.take(tip[axis].position) || !in.take(tip[axis].sequence) ||
              !in.take(actuator[axis].position) || !in.take(actuator[axis].sequence)) {
            return 0;
          }
        }
        phrod_output output[2];
        if (phrod_xy_controller_step(controller, tip, actuator, output) != PHROD_OK) std::abort();
        for (int axis = 0; axis < 2; ++axis) {
          if (!std::isfinite(output[axis].voltage) ||
              output[axis].voltage < config[axis].voltage_min ||
              output[axis].voltage > config[axis].voltage_max) {
            std::abort();
          }
        }
        break;
      }
      case 2: {
        phrod_axis_coupling coupling;
        if (!in.take(coupling.axis_gains) || !in.take(coupling.coupling) ||
            !in.take(coupling.sensor_rotation)) {
          return 0;
        }
        phrod_controller_set_axis_coupling(controller, &coupling);
        break;
      }
      case 3: {
        phrod_tube_model model;
        std::uint8_t axis = 0;
        if (!in.take(axis) || !take_model(in, model)) return 0;
        phrod_xy_controller_set_compensation(controller, axis % 2, &model);
        break;
      }
      case 4: {
        double x = 0, y = 0;
        if (!in.take(x) || !in.take(y)) return 0;
        phrod_xy_controller_set_target(controller, x, y);
        break;
      }
      default:
        phrod_xy_controller_reset(controller);
    }
  }
  return 0;
}
