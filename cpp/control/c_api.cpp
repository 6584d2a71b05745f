// The C API over EmbeddedController (include/phrod/control/c_api.h), in phrod_embedded (Eigen
// only). The host-side model derivation is cpp/loop/c_api_host.cpp, in phrod_core.
#include "phrod/control/c_api.h"

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <new>

#include "control/c_api_error.hpp"
#include "phrod/control/embedded_controller.hpp"
#include "phrod/control/learning_buffer.hpp"

struct phrod_learning {
  phrod::LearningBuffer buffer;
  bool owns_memory = false;
};

static_assert(PHROD_LEARNING_MAX_SAMPLES == phrod::kLearningMaxSamples, "learning capacity");

struct phrod_controller {
  phrod::EmbeddedController controller;
  bool owns_memory;
};

// The C names of the status bits are the C++ ones (EmbeddedStatus), one by one.
static_assert(PHROD_STATUS_SATURATED == phrod::kStatusSaturated, "status bit");
static_assert(PHROD_FAULT_NONFINITE_SAMPLE == phrod::kFaultNonFiniteSample, "status bit");
static_assert(PHROD_FAULT_SAMPLE_OUT_OF_RANGE == phrod::kFaultSampleOutOfRange, "status bit");
static_assert(PHROD_FAULT_STALE_SAMPLE == phrod::kFaultStaleSample, "status bit");
static_assert(PHROD_FAULT_LATCHED == phrod::kFaultLatched, "status bit");
static_assert(PHROD_FAULT_FROZEN_SAMPLE == phrod::kFaultFrozenSample, "status bit");
static_assert(PHROD_FAULT_ACTUATOR == phrod::kFaultActuator, "status bit");
static_assert(PHROD_FAULT_LOG_WRITE == phrod::kFaultLogWrite, "status bit");
static_assert(PHROD_FAULT_NONFINITE_FORCE == phrod::kFaultNonFiniteForce, "status bit");
static_assert(PHROD_FAULT_MASK == phrod::kFaultMask, "every fault bit");

namespace {

thread_local const char* last_error = "";

}  // namespace

namespace phrod::c_api {

int fail(int code, const char* message) {
  last_error = message;
  return code;
}

void clear_error() { last_error = ""; }

}  // namespace phrod::c_api

namespace {

using phrod::c_api::fail;

phrod::EmbeddedControllerConfig to_cpp(const phrod_controller_config& c) {
  phrod::EmbeddedControllerConfig config;
  config.sample_period = c.sample_period;
  config.stiffness = c.stiffness;
  config.damping = c.damping;
  config.force_factor = c.force_factor;
  config.Kt = c.kt;
  config.bt = c.bt;
  config.velocity_cutoff_hz = c.velocity_cutoff_hz;
  config.voltage_min = c.voltage_min;
  config.voltage_max = c.voltage_max;
  config.amplifier_gain = c.amplifier_gain;
  config.sensor_min = c.sensor_min;
  config.sensor_max = c.sensor_max;
  config.max_stale_steps = c.max_stale_steps;
  config.bumpless_time_constant = c.bumpless_time_constant;
  config.safe_voltage = c.safe_voltage;
  config.law = static_cast<phrod::EmbeddedLaw>(c.law);
  config.modal_gain = c.modal_gain;
  for (int k = 0; k < 16; ++k) config.model_a[k] = c.model_a[k];
  for (int k = 0; k < 4; ++k) config.model_b[k] = c.model_b[k];
  config.force_noise = c.force_noise;
  config.mode_noise = c.mode_noise;
  config.sensor_noise = c.sensor_noise;
  config.latency_periods = c.latency_periods;
  config.bumpless_threshold = c.bumpless_threshold;
  config.max_frozen_steps = c.max_frozen_steps;
  return config;
}

int place(void* buffer, const phrod_controller_config* config, bool owns_memory,
          phrod_controller** controller) {
  const phrod::EmbeddedControllerConfig cpp_config = to_cpp(*config);
  const char* problem = phrod::EmbeddedController::check(cpp_config);
  if (problem[0] != '\0') return fail(PHROD_ERROR_INVALID_CONFIG, problem);
  *controller = new (buffer) phrod_controller{phrod::EmbeddedController(cpp_config), owns_memory};
  last_error = "";
  return PHROD_OK;
}

}  // namespace

extern "C" {

void phrod_controller_default_config(phrod_controller_config* config) {
  if (!config) return;
  const phrod::EmbeddedControllerConfig d;
  *config = phrod_controller_config{d.sample_period,
                                    d.stiffness,
                                    d.damping,
                                    d.force_factor,
                                    d.Kt,
                                    d.bt,
                                    d.velocity_cutoff_hz,
                                    d.voltage_min,
                                    d.voltage_max,
                                    d.amplifier_gain,
                                    d.sensor_min,
                                    d.sensor_max,
                                    d.max_stale_steps,
                                    d.bumpless_time_constant,
                                    d.safe_voltage,
                                    static_cast<int>(d.law),
                                    d.modal_gain,
                                    {},
                                    {},
                                    d.force_noise,
                                    d.mode_noise,
                                    d.sensor_noise,
                                    d.latency_periods,
                                    d.bumpless_threshold,
                                    d.max_frozen_steps};
}

size_t phrod_controller_size(void) { return sizeof(phrod_controller); }

size_t phrod_controller_alignment(void) { return alignof(phrod_controller); }

int phrod_controller_init(void* buffer, size_t size, const phrod_controller_config* config,
                          phrod_controller** controller) {
  if (!buffer || !config || !controller) {
    return fail(PHROD_ERROR_NULL_POINTER, "phrod_controller_init: a pointer argument is NULL");
  }
  if (size < sizeof(phrod_controller)) {
    return fail(PHROD_ERROR_BUFFER_TOO_SMALL,
                "phrod_controller_init: the buffer is smaller than phrod_controller_size()");
  }
  if (reinterpret_cast<std::uintptr_t>(buffer) % alignof(phrod_controller) != 0) {
    return fail(PHROD_ERROR_INVALID_VALUE, "phrod_controller_init: the buffer is not aligned to "
                                           "phrod_controller_alignment()");
  }
  return place(buffer, config, false, controller);
}

int phrod_controller_create(const phrod_controller_config* config, phrod_controller** controller) {
  if (!config || !controller) {
    return fail(PHROD_ERROR_NULL_POINTER, "phrod_controller_create: a pointer argument is NULL");
  }
  void* memory = std::malloc(sizeof(phrod_controller));
  if (!memory) return fail(PHROD_ERROR_OUT_OF_MEMORY, "phrod_controller_create: out of memory");
  const int status = place(memory, config, true, controller);
  if (status != PHROD_OK) std::free(memory);
  return status;
}

void phrod_controller_destroy(phrod_controller* controller) {
  if (!controller || !controller->owns_memory) return;
  controller->~phrod_controller();
  std::free(controller);
}

int phrod_controller_step(phrod_controller* controller, phrod_sample tip, phrod_sample actuator,
                          phrod_output* output) {
  if (!controller || !output) {
    return fail(PHROD_ERROR_NULL_POINTER, "phrod_controller_step: a pointer argument is NULL");
  }
  const phrod::EmbeddedOutput result =
      controller->controller.step(phrod::PositionSample{tip.position, tip.sequence},
                                  phrod::PositionSample{actuator.position, actuator.sequence});
  *output = phrod_output{result.voltage, result.command, result.force, result.actuator_velocity,
                         result.status};
  return PHROD_OK;
}

int phrod_controller_set_gains(phrod_controller* controller, double kt, double bt) {
  if (!controller) return fail(PHROD_ERROR_NULL_POINTER, "phrod_controller_set_gains: NULL");
  if (!controller->controller.set_gains(kt, bt)) {
    return fail(PHROD_ERROR_INVALID_VALUE,
                "phrod_controller_set_gains: kt must be finite and > 0, bt finite and >= 0");
  }
  return PHROD_OK;
}

int phrod_controller_set_target(phrod_controller* controller, double target) {
  if (!controller) return fail(PHROD_ERROR_NULL_POINTER, "phrod_controller_set_target: NULL");
  if (!controller->controller.set_target(target)) {
    return fail(PHROD_ERROR_INVALID_VALUE, "phrod_controller_set_target: target must be finite");
  }
  return PHROD_OK;
}

void phrod_tube_model_identity(phrod_tube_model* model) {
  if (!model) return;
  std::memset(model, 0, sizeof(*model));
  model->play_count = 1;
  model->weights[0] = 1.0;
  model->creep_term_count = 0;
  model->gain = 1.0;
}

int phrod_controller_set_compensation(phrod_controller* controller, const phrod_tube_model* model) {
  if (!controller || !model) {
    return fail(PHROD_ERROR_NULL_POINTER,
                "phrod_controller_set_compensation: a pointer argument is NULL");
  }
  if (model->play_count < 1 || model->play_count > phrod::kMaxPlayOperators ||
      model->creep_term_count < 0 || model->creep_term_count > phrod::kMaxCreepTerms) {
    return fail(PHROD_ERROR_INVALID_VALUE,
                "phrod_controller_set_compensation: play_count must lie in 1..16 and "
                "creep_term_count in 0..8");
  }
  phrod::TubeNonlinearityParams params;
  params.hysteresis.play_count = model->play_count;
  for (int i = 0; i < model->play_count; ++i) {
    params.hysteresis.thresholds[i] = model->thresholds[i];
    params.hysteresis.weights[i] = model->weights[i];
  }
  params.creep.term_count = model->creep_term_count;
  for (int k = 0; k < model->creep_term_count; ++k) {
    params.creep.weights[k] = model->creep_weights[k];
    params.creep.time_constants[k] = model->creep_time_constants[k];
  }
  params.gain = model->gain;
  // The sentence lives in the controller's per-thread check buffer: kept, never freed.
  const char* problem = controller->controller.set_compensation(params);
  if (problem[0] != '\0') return fail(PHROD_ERROR_INVALID_VALUE, problem);
  phrod::c_api::clear_error();
  return PHROD_OK;
}

int phrod_controller_reset(phrod_controller* controller) {
  if (!controller) return fail(PHROD_ERROR_NULL_POINTER, "phrod_controller_reset: NULL");
  controller->controller.reset();
  return PHROD_OK;
}

namespace {

phrod::LearningBufferConfig to_cpp(const phrod_learning_config& c) {
  phrod::LearningBufferConfig config;
  config.samples = c.samples;
  config.learning_taps = c.learning_taps;
  config.learning_tap_count = c.learning_tap_count;
  config.learning_advance = c.learning_advance;
  config.q_numerator = c.q_numerator;
  config.q_denominator = c.q_denominator;
  config.q_length = c.q_length;
  config.window_first = c.window_first;
  config.window_count = c.window_count;
  return config;
}

int learning_status(const char* problem, int code) {
  if (problem[0] != '\0') return fail(code, problem);
  phrod::c_api::clear_error();
  return PHROD_OK;
}

}  // namespace

size_t phrod_learning_size(void) { return sizeof(phrod_learning); }

size_t phrod_learning_alignment(void) { return alignof(phrod_learning); }

int phrod_learning_init(void* buffer, size_t size, const phrod_learning_config* config,
                        phrod_learning** learning) {
  if (!buffer || !config || !learning) {
    return fail(PHROD_ERROR_NULL_POINTER, "phrod_learning_init: a pointer argument is NULL");
  }
  if (size < sizeof(phrod_learning)) {
    return fail(PHROD_ERROR_BUFFER_TOO_SMALL,
                "phrod_learning_init: the buffer is smaller than phrod_learning_size()");
  }
  if (reinterpret_cast<std::uintptr_t>(buffer) % alignof(phrod_learning) != 0) {
    return fail(PHROD_ERROR_INVALID_VALUE,
                "phrod_learning_init: the buffer is not aligned to phrod_learning_alignment()");
  }
  const phrod::LearningBufferConfig cpp_config = to_cpp(*config);
  const char* problem = phrod::LearningBuffer::check(cpp_config);
  if (problem[0] != '\0') return fail(PHROD_ERROR_INVALID_CONFIG, problem);
  phrod_learning* placed = new (buffer) phrod_learning;
  placed->buffer.configure(cpp_config);
  *learning = placed;
  phrod::c_api::clear_error();
  return PHROD_OK;
}

int phrod_learning_create(const phrod_learning_config* config, phrod_learning** learning) {
  if (!config || !learning) {
    return fail(PHROD_ERROR_NULL_POINTER, "phrod_learning_create: a pointer argument is NULL");
  }
  void* memory = std::malloc(sizeof(phrod_learning));
  if (!memory) return fail(PHROD_ERROR_OUT_OF_MEMORY, "phrod_learning_create: out of memory");
  const int status = phrod_learning_init(memory, sizeof(phrod_learning), config, learning);
  if (status != PHROD_OK) {
    std::free(memory);
    return status;
  }
  (*learning)->owns_memory = true;
  return PHROD_OK;
}

void phrod_learning_destroy(phrod_learning* learning) {
  if (!learning || !learning->owns_memory) return;
  learning->~phrod_learning();
  std::free(learning);
}

int phrod_learning_load_reference(phrod_learning* learning, const double* reference, int count) {
  if (!learning) return fail(PHROD_ERROR_NULL_POINTER, "phrod_learning_load_reference: NULL");
  return learning_status(learning->buffer.load_reference(reference, count),
                         PHROD_ERROR_INVALID_VALUE);
}

int phrod_learning_begin_frame(phrod_learning* learning, int* swapped) {
  if (!learning) return fail(PHROD_ERROR_NULL_POINTER, "phrod_learning_begin_frame: NULL");
  const bool did = learning->buffer.begin_frame();
  if (swapped) *swapped = did ? 1 : 0;
  return PHROD_OK;
}

int phrod_learning_reference(const phrod_learning* learning, int k, double* reference) {
  if (!learning || !reference) {
    return fail(PHROD_ERROR_NULL_POINTER, "phrod_learning_reference: a pointer argument is NULL");
  }
  if (k < 0 || k >= learning->buffer.samples()) {
    return fail(PHROD_ERROR_INVALID_VALUE, "phrod_learning_reference: k must lie in 0..samples-1");
  }
  *reference = learning->buffer.reference(k);
  return PHROD_OK;
}

int phrod_learning_record(phrod_learning* learning, int k, double error) {
  if (!learning) return fail(PHROD_ERROR_NULL_POINTER, "phrod_learning_record: NULL");
  return learning_status(learning->buffer.record(k, error), PHROD_ERROR_INVALID_VALUE);
}

int phrod_learning_end_frame(phrod_learning* learning, phrod_frame_error* error) {
  if (!learning) return fail(PHROD_ERROR_NULL_POINTER, "phrod_learning_end_frame: NULL");
  phrod::FrameError frame;
  const char* problem = learning->buffer.end_frame(&frame);
  if (problem[0] == '\0' && error) {
    *error = phrod_frame_error{frame.max_abs, frame.rms, frame.samples};
  }
  return learning_status(problem, PHROD_ERROR_INVALID_VALUE);
}

int phrod_learning_update(phrod_learning* learning) {
  if (!learning) return fail(PHROD_ERROR_NULL_POINTER, "phrod_learning_update: NULL");
  return learning_status(learning->buffer.update(), PHROD_ERROR_INVALID_VALUE);
}

int phrod_learning_copy_reference(const phrod_learning* learning, double* reference, int count) {
  if (!learning || !reference) {
    return fail(PHROD_ERROR_NULL_POINTER,
                "phrod_learning_copy_reference: a pointer argument is NULL");
  }
  if (count != learning->buffer.samples()) {
    return fail(PHROD_ERROR_INVALID_VALUE,
                "phrod_learning_copy_reference: count must be the frame's samples");
  }
  const double* active = learning->buffer.active_reference();
  for (int k = 0; k < count; ++k) reference[k] = active[k];
  return PHROD_OK;
}

const char* phrod_last_error(void) { return last_error; }

}  // extern "C"
