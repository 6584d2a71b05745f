// The C API of the on-line mode estimator (include/phrod/control/c_api.h, phrod_estimator_*),
// in phrod_embedded. Errors go through the one phrod_last_error (control/c_api_error.hpp).
#include <cstdint>
#include <cstdlib>
#include <new>

#include "control/c_api_error.hpp"
#include "phrod/control/c_api.h"
#include "phrod/control/embedded_controller.hpp"
#include "phrod/control/mode_estimator.hpp"
#include "phrod/control/model_refresh.hpp"

struct phrod_estimator {
  phrod::ModeEstimator estimator;
  bool owns_memory = false;
};

// The C names of the status bits are the C++ ones, one by one.
static_assert(PHROD_ESTIMATOR_MODE_NOT_EXCITED == phrod::kEstimatorModeNotExcited, "bit");
static_assert(PHROD_ESTIMATOR_TUBE_NOT_EXCITED == phrod::kEstimatorTubeNotExcited, "bit");
static_assert(PHROD_ESTIMATOR_MODE_NOT_RESONANT == phrod::kEstimatorModeNotResonant, "bit");
static_assert(PHROD_ESTIMATOR_TUBE_UNSTABLE == phrod::kEstimatorTubeUnstable, "bit");
static_assert(PHROD_ESTIMATOR_SAMPLE_SKIPPED == phrod::kEstimatorSampleSkipped, "bit");
static_assert(PHROD_ESTIMATOR_REJECTED == phrod::kEstimatorRejected, "bit");
static_assert(PHROD_ESTIMATOR_COVARIANCE_BOUNDED == phrod::kEstimatorCovarianceBounded, "bit");
static_assert(PHROD_ESTIMATOR_MODE_FROM_PRIOR == phrod::kEstimatorModeFromPrior, "bit");
static_assert(PHROD_ESTIMATOR_GAIN_FROM_PRIOR == phrod::kEstimatorGainFromPrior, "bit");
static_assert(PHROD_ESTIMATOR_OUT_OF_BAND == phrod::kEstimatorOutOfBand, "bit");

namespace {

using phrod::c_api::fail;

phrod::ModeEstimatorConfig to_cpp(const phrod_estimator_config& c) {
  phrod::ModeEstimatorConfig config;
  config.sample_period = c.sample_period;
  config.decimation = c.decimation;
  config.tube_decimation = c.tube_decimation;
  config.latency_periods = c.latency_periods;
  config.forgetting_factor = c.forgetting_factor;
  config.initial_covariance = c.initial_covariance;
  config.covariance_limit = c.covariance_limit;
  config.excitation_threshold = c.excitation_threshold;
  config.sensor_noise = c.sensor_noise;
  config.position_scale = c.position_scale;
  config.voltage_scale = c.voltage_scale;
  config.first_mode_hz = c.first_mode_hz;
  config.first_mode_damping_ratio = c.first_mode_damping_ratio;
  config.static_gain = c.static_gain;
  config.tube_frequency_hz = c.tube_frequency_hz;
  config.tube_damping_ratio = c.tube_damping_ratio;
  config.tube_filter_hz = c.tube_filter_hz;
  config.out_of_band_limit = c.out_of_band_limit;
  return config;
}

}  // namespace

extern "C" {

void phrod_estimator_default_config(phrod_estimator_config* config) {
  if (!config) return;
  const phrod::ModeEstimatorConfig d;
  *config = phrod_estimator_config{d.sample_period,
                                   d.decimation,
                                   d.tube_decimation,
                                   d.latency_periods,
                                   d.forgetting_factor,
                                   d.initial_covariance,
                                   d.covariance_limit,
                                   d.excitation_threshold,
                                   d.sensor_noise,
                                   d.position_scale,
                                   d.voltage_scale,
                                   d.first_mode_hz,
                                   d.first_mode_damping_ratio,
                                   d.static_gain,
                                   d.tube_frequency_hz,
                                   d.tube_damping_ratio,
                                   d.tube_filter_hz,
                                   d.out_of_band_limit};
}

size_t phrod_estimator_size(void) { return sizeof(phrod_estimator); }

size_t phrod_estimator_alignment(void) { return alignof(phrod_estimator); }

int phrod_estimator_init(void* buffer, size_t size, const phrod_estimator_config* config,
                         phrod_estimator** estimator) {
  if (!buffer || !config || !estimator) {
    return fail(PHROD_ERROR_NULL_POINTER, "phrod_estimator_init: a pointer argument is NULL");
  }
  if (size < sizeof(phrod_estimator)) {
    return fail(PHROD_ERROR_BUFFER_TOO_SMALL,
                "phrod_estimator_init: the buffer is smaller than phrod_estimator_size()");
  }
  if (reinterpret_cast<std::uintptr_t>(buffer) % alignof(phrod_estimator) != 0) {
    return fail(PHROD_ERROR_INVALID_VALUE,
                "phrod_estimator_init: the buffer is not aligned to phrod_estimator_alignment()");
  }
  const phrod::ModeEstimatorConfig cpp_config = to_cpp(*config);
  const char* problem = cpp_config.check();
  if (problem[0] != '\0') return fail(PHROD_ERROR_INVALID_CONFIG, problem);
  phrod_estimator* placed = new (buffer) phrod_estimator;
  placed->estimator.configure(cpp_config);
  *estimator = placed;
  phrod::c_api::clear_error();
  return PHROD_OK;
}

int phrod_estimator_create(const phrod_estimator_config* config, phrod_estimator** estimator) {
  if (!config || !estimator) {
    return fail(PHROD_ERROR_NULL_POINTER, "phrod_estimator_create: a pointer argument is NULL");
  }
  void* memory = std::malloc(sizeof(phrod_estimator));
  if (!memory) return fail(PHROD_ERROR_OUT_OF_MEMORY, "phrod_estimator_create: out of memory");
  const int status = phrod_estimator_init(memory, sizeof(phrod_estimator), config, estimator);
  if (status != PHROD_OK) {
    std::free(memory);
    return status;
  }
  (*estimator)->owns_memory = true;
  return PHROD_OK;
}

void phrod_estimator_destroy(phrod_estimator* estimator) {
  if (!estimator || !estimator->owns_memory) return;
  estimator->~phrod_estimator();
  std::free(estimator);
}

int phrod_estimator_step(phrod_estimator* estimator, double voltage, double tube, double tip,
                         uint32_t* status) {
  if (!estimator) return fail(PHROD_ERROR_NULL_POINTER, "phrod_estimator_step: NULL");
  const std::uint32_t bits = estimator->estimator.step(voltage, tube, tip);
  if (status) *status = bits;
  return PHROD_OK;
}

int phrod_estimator_read(const phrod_estimator* estimator, phrod_estimate* estimate) {
  if (!estimator || !estimate) {
    return fail(PHROD_ERROR_NULL_POINTER, "phrod_estimator_read: a pointer argument is NULL");
  }
  const phrod::ModeEstimate& e = estimator->estimator.estimate();
  *estimate = phrod_estimate{e.first_mode_hz,
                             e.first_mode_hz_standard_error,
                             e.first_mode_damping_ratio,
                             e.first_mode_damping_ratio_standard_error,
                             e.static_gain,
                             e.static_gain_standard_error,
                             e.tube_frequency_hz,
                             e.tube_damping_ratio,
                             e.mode_excitation,
                             e.tube_excitation,
                             e.mode_updates,
                             e.tube_updates,
                             e.steps,
                             e.status,
                             e.out_of_band_share};
  return PHROD_OK;
}

int phrod_estimator_reset(phrod_estimator* estimator) {
  if (!estimator) return fail(PHROD_ERROR_NULL_POINTER, "phrod_estimator_reset: NULL");
  estimator->estimator.reset();
  return PHROD_OK;
}

int phrod_estimator_refresh_config(const phrod_estimator* estimator,
                                   phrod_controller_config* config) {
  if (!estimator || !config) {
    return fail(PHROD_ERROR_NULL_POINTER,
                "phrod_estimator_refresh_config: a pointer argument is NULL");
  }
  const phrod::ModeEstimate& e = estimator->estimator.estimate();
  phrod::ReducedModel model;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) model.A(i, j) = config->model_a[4 * i + j];
    model.B[i] = config->model_b[i];
  }
  if (!model.valid()) {
    return fail(PHROD_ERROR_INVALID_VALUE,
                "phrod_estimator_refresh_config: config's model_a/model_b is not a valid reduced "
                "model (derive it with phrod_controller_derive_fiber_model)");
  }
  const bool mode_known = (e.status & phrod::kEstimatorModeFromPrior) == 0;
  const bool gain_known = (e.status & phrod::kEstimatorGainFromPrior) == 0;
  const double stiffness = gain_known ? 1.0 / (config->force_factor * e.static_gain) : 0.0;
  if (gain_known && !(stiffness > 0.0 && stiffness < 1e300)) {
    return fail(PHROD_ERROR_INVALID_VALUE,
                "phrod_estimator_refresh_config: config->force_factor must be > 0 (V/N)");
  }
  phrod::ReducedModel refreshed;
  if (!phrod::refresh_reduced_model(model, mode_known ? e.first_mode_hz : 0.0,
                                    e.first_mode_damping_ratio, stiffness, refreshed)) {
    return fail(PHROD_ERROR_INVALID_VALUE,
                "phrod_estimator_refresh_config: the model could not be moved to the estimate "
                "(the iteration on the bending pair did not converge)");
  }
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) config->model_a[4 * i + j] = refreshed.A(i, j);
    config->model_b[i] = refreshed.B[i];
  }
  if (gain_known) config->stiffness = stiffness;
  phrod::c_api::clear_error();
  return PHROD_OK;
}

}  // extern "C"
