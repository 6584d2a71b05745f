#include "phrod/rt/observer_law.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "phrod/core/validation.hpp"
#include "phrod/loop/closed_loop.hpp"
#include "phrod/loop/reduced_model.hpp"

namespace phrod::rt {

void configure_observer_law(EmbeddedControllerConfig& config, const ObserverLawOptions& options,
                            const RodParams& rod) {
  // The C API's bound (phrod_controller_derive_fiber_model): the model is reduced once, on the
  // host, and 200 elements take about a second.
  if (options.elements < 1 || options.elements > 200) {
    throw std::invalid_argument("--observer-elements = " + std::to_string(options.elements) +
                                " is invalid: it must be an integer in 1..200");
  }
  if (!(std::isfinite(options.modal_gain) && options.modal_gain >= 0.0)) {
    throw std::invalid_argument("--modal-gain = " + format_value(options.modal_gain) +
                                " 1/s is invalid: it must be finite and >= 0 (1/s)");
  }
  ClosedLoopOptions loop;
  loop.elements = options.elements;
  loop.piezo.stiffness = config.stiffness;
  loop.piezo.damping = config.damping;
  loop.piezo.force_factor = config.force_factor;
  // The plant's Jacobian only: the law is ignored. Its gains are those of phrod's Python
  // nominal_observer_model (Kt = bt = 1), whose model this then equals to the last bit (the
  // linearisation differences through the loop, where other gains change the round-off).
  loop.feedback = Feedback::kActuator;
  loop.gains.Kt = Eigen::Vector2d(1.0, 1.0);
  loop.gains.bt = Eigen::Vector2d(1.0, 1.0);
  ReducedModel model;
  try {
    const ClosedLoop plant(rod, loop);
    model = reduce_plant(plant, 0).model;
  } catch (const std::invalid_argument& error) {
    throw std::invalid_argument(std::string("the observer law's model: ") + error.what());
  } catch (const std::exception& error) {
    throw std::invalid_argument("--observer-elements = " + std::to_string(options.elements) +
                                " is invalid: the modal reduction of the fibre failed (" +
                                error.what() + ")");
  }
  EmbeddedControllerConfig changed = config;
  set_reduced_model(changed, model);
  changed.modal_gain = options.modal_gain;
  changed.law = EmbeddedLaw::kObserver;
  config = changed;
}

}  // namespace phrod::rt
