#pragma once
/// @file observer_law.hpp
/// phrod-rt's observer law (--law observer): the embedded controller's collocated law with
/// active damping of the first bending mode from its Kalman observer (embedded_controller.hpp,
/// EmbeddedLaw::kObserver). The observer needs the reduced model of the plant the controller
/// believes in (model_a, model_b); the runner derives it at start-up, on the host, from the
/// port-Hamiltonian fibre (thesis Tables 5/6) on the tube the configuration describes
/// (stiffness, damping, force factor), linearised and reduced by reduce_plant
/// (reduced_model.hpp), as the Python rig's nominal_observer_model and the C API's
/// phrod_controller_derive_fiber_model do. Configuration time only: it allocates and takes
/// milliseconds; the loop's step then allocates nothing (the constructor designs the filter).

#include "phrod/control/embedded_controller.hpp"
#include "phrod/core/params.hpp"

namespace phrod::rt {

struct ObserverLawOptions {
  int elements = 20;         ///< --observer-elements: the fibre's elements for the model, 1..200.
  double modal_gain = 50.0;  ///< --modal-gain: g, 1/s (the damping asks for q_d = g delta^).
};

/// Sets `config` to the observer law with `options`' modal gain and the reduced model (x axis;
/// y is the same by symmetry) of `rod` on config's tube. Throws std::invalid_argument naming
/// --observer-elements or --modal-gain with its value and range, or naming the tube's field
/// when the reduction fails; `config` is unchanged on a throw.
void configure_observer_law(EmbeddedControllerConfig& config, const ObserverLawOptions& options,
                            const RodParams& rod = RodParams::fiber());

}  // namespace phrod::rt
