// The host-side half of the C API (include/phrod/loop/c_api_host.h): the observer law's reduced
// model derived from the port-Hamiltonian fibre. It runs the closed loop's linearisation and
// modal reduction, which need SUNDIALS, so it is in phrod_core and the embedded C API
// (cpp/control/c_api.cpp) stays in phrod_embedded without it.
#include "phrod/loop/c_api_host.h"

#include <exception>

#include "control/c_api_error.hpp"
#include "phrod/control/embedded_controller.hpp"
#include "phrod/loop/closed_loop.hpp"
#include "phrod/loop/reduced_model.hpp"

namespace {

using phrod::c_api::fail;

}  // namespace

extern "C" {

int phrod_controller_derive_fiber_model(phrod_controller_config* config, int elements) {
  if (!config) {
    return fail(PHROD_ERROR_NULL_POINTER, "phrod_controller_derive_fiber_model: config is NULL");
  }
  if (elements < 1 || elements > 200) {
    return fail(PHROD_ERROR_INVALID_VALUE,
                "phrod_controller_derive_fiber_model: elements must lie in 1..200");
  }
  try {
    phrod::ClosedLoopOptions options;
    options.elements = elements;
    options.piezo.stiffness = config->stiffness;
    options.piezo.damping = config->damping;
    options.piezo.force_factor = config->force_factor;
    options.feedback = phrod::Feedback::kActuator;
    const phrod::ClosedLoop plant(phrod::RodParams::fiber(), options);
    phrod::EmbeddedControllerConfig cpp_config;
    phrod::set_reduced_model(cpp_config, phrod::reduce_plant(plant, 0).model);
    for (int k = 0; k < 16; ++k) config->model_a[k] = cpp_config.model_a[k];
    for (int k = 0; k < 4; ++k) config->model_b[k] = cpp_config.model_b[k];
  } catch (const std::exception&) {
    return fail(PHROD_ERROR_INVALID_CONFIG,
                "phrod_controller_derive_fiber_model: the tube parameters are invalid or the "
                "modal reduction failed");
  }
  phrod::c_api::clear_error();
  return PHROD_OK;
}

}  // extern "C"
