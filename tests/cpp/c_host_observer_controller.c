/* A plain C program that derives the observer law's reduced model on the host
 * (phrod/loop/c_api_host.h, linked from phrod_core), then runs the embedded controller on it in
 * a static buffer: it steps, saturates and faults like the other laws
 * (c_embedded_controller.c). Exit code 0 when every check passes. */
#include <math.h>
#include <stdio.h>

#include "phrod/control/c_api.h"
#include "phrod/loop/c_api_host.h"

#include "c_check.h"

static _Alignas(64) unsigned char storage[4096];

int main(void) {
  phrod_controller_config config;
  phrod_controller* controller = NULL;
  phrod_sample tip, actuator;
  phrod_output out;

  /* The observer law: the reduced model derived on the host, then a controller in the static
   * buffer; it steps, saturates and faults like the others. */
  phrod_controller_default_config(&config);
  CHECK(config.law == PHROD_LAW_IDA_PBC && config.latency_periods == 1);
  config.law = PHROD_LAW_OBSERVER;
  config.kt = 50.0;
  CHECK(phrod_controller_init(storage, sizeof(storage), &config, &controller) ==
        PHROD_ERROR_INVALID_CONFIG); /* no model yet */
  CHECK(phrod_controller_derive_fiber_model(&config, 6) == PHROD_OK);
  CHECK(config.model_a[1] == 1.0 && config.model_b[1] > 0.0 && config.model_b[3] < 0.0);
  CHECK(phrod_controller_derive_fiber_model(&config, 0) == PHROD_ERROR_INVALID_VALUE);
  CHECK(phrod_controller_init(storage, sizeof(storage), &config, &controller) == PHROD_OK);
  tip.position = 0.0;
  actuator.position = 0.0;
  tip.sequence = 1;
  actuator.sequence = 1;
  CHECK(phrod_controller_set_target(controller, 2e-6) == PHROD_OK);
  CHECK(phrod_controller_step(controller, tip, actuator, &out) == PHROD_OK);
  /* At rest: z^ = 0, beta = Kt p* = 1e-4 N, 75.6 V. */
  CHECK(fabs(out.force - 50.0 * 2e-6) < 1e-15 && fabs(out.voltage - 0.7557e6 * 1e-4) < 1e-9);
  tip.sequence = actuator.sequence = 2;
  CHECK(phrod_controller_set_target(controller, 100e-6) == PHROD_OK); /* bumpless: no jump */
  CHECK(phrod_controller_step(controller, tip, actuator, &out) == PHROD_OK);
  CHECK(out.voltage < 100.0 && !(out.status & PHROD_STATUS_SATURATED)); /* 75.6 V + 0.5 % */
  CHECK(phrod_controller_init(storage, sizeof(storage), &config, &controller) == PHROD_OK);
  CHECK(phrod_controller_set_target(controller, 100e-6) == PHROD_OK); /* before the first step */
  CHECK(phrod_controller_step(controller, tip, actuator, &out) == PHROD_OK);
  CHECK(out.voltage == 200.0 && (out.status & PHROD_STATUS_SATURATED)); /* 3779 V wanted */
  tip.position = NAN;
  tip.sequence = actuator.sequence = 3;
  CHECK(phrod_controller_step(controller, tip, actuator, &out) == PHROD_OK);
  CHECK(out.voltage == 0.0 && (out.status & PHROD_FAULT_LATCHED));

  return c_check_report("c_host_observer_controller");
}
