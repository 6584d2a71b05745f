/* phrod C API, host side: the reduced fibre model that the embedded controller's observer law
 * (phrod/control/c_api.h, PHROD_LAW_OBSERVER) needs in model_a/model_b. The derivation runs the
 * port-Hamiltonian fibre's linearisation and modal reduction, which need SUNDIALS, so it is in
 * phrod_core: a host program includes this header and links phrod_core; a target links
 * phrod_embedded only and receives the derived numbers in its configuration. */
#ifndef PHROD_LOOP_C_API_HOST_H
#define PHROD_LOOP_C_API_HOST_H

#include "phrod/control/c_api.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Host side, not real time (allocates): derives model_a/model_b from the port-Hamiltonian
 * fibre (thesis Table 5/6) on the tube described by config (stiffness, damping; mass 1 g) with
 * `elements` rod elements (1..200), by modal reduction of the linearised plant. */
int phrod_controller_derive_fiber_model(phrod_controller_config* config, int elements);

#ifdef __cplusplus
}
#endif

#endif /* PHROD_LOOP_C_API_HOST_H */
