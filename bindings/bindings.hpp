#pragma once
// Declarations of the per-concept binding functions called by module.cpp.
#include <pybind11/pybind11.h>

namespace phrod::bindings {

void bind_params(pybind11::module_& module);
void bind_statics(pybind11::module_& module);
void bind_piezo(pybind11::module_& module);
void bind_trajectory(pybind11::module_& module);
void bind_rig(pybind11::module_& module);
void bind_phs_rod(pybind11::module_& module);
void bind_cosserat_dynamics(pybind11::module_& module);
void bind_closed_loop(pybind11::module_& module);
// Later concepts declare theirs below.
void bind_modal_observer(pybind11::module_& module);

}  // namespace phrod::bindings
