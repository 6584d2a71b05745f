/* A plain C program that links the phrod C API: placement in a static buffer, a step checked
 * against eq. (61) by hand, error codes, and a fault. Exit code 0 when every check passes.
 * It links phrod_embedded only (no SUNDIALS); the observer law, whose model is derived on the
 * host, is checked by c_host_observer_controller.c. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "phrod/control/c_api.h"

#include "c_check.h"

static _Alignas(64) unsigned char storage[4096];

int main(void) {
  phrod_controller_config config;
  phrod_controller_default_config(&config);
  CHECK(config.kt == 500.0 && config.bt == 1.0 && config.sample_period == 1e-4);
  CHECK(phrod_controller_size() <= sizeof(storage));
  CHECK(64 % phrod_controller_alignment() == 0);

  phrod_controller* controller = NULL;
  CHECK(phrod_controller_init(storage, sizeof(storage), &config, &controller) == PHROD_OK);
  CHECK(phrod_controller_set_target(controller, 4e-6) == PHROD_OK);
  phrod_sample tip = {1e-6, 1}, actuator = {2e-6, 1};
  phrod_output out;
  CHECK(phrod_controller_step(controller, tip, actuator, &out) == PHROD_OK);
  /* First step: no velocity estimate yet. beta = Kt (p* - p) + K p_pzt. */
  const double beta = 500.0 * (4e-6 - 1e-6) + 27.5713 * 2e-6;
  CHECK(fabs(out.force - beta) < 1e-15);
  CHECK(fabs(out.voltage - fmin(0.7557e6 * beta, 200.0)) < 1e-9);
  CHECK((out.status & PHROD_STATUS_SATURATED) != 0); /* 1175 V wanted, 200 V allowed */

  tip.position = NAN;
  tip.sequence = 2;
  actuator.sequence = 2;
  CHECK(phrod_controller_step(controller, tip, actuator, &out) == PHROD_OK);
  CHECK(out.voltage == 0.0 && (out.status & PHROD_FAULT_LATCHED));
  CHECK(phrod_controller_reset(controller) == PHROD_OK);

  /* A compensation: two plays and one creep term; a bad one is refused with a sentence. */
  phrod_tube_model model;
  phrod_tube_model_identity(&model);
  CHECK(phrod_controller_set_compensation(controller, &model) == PHROD_OK);
  model.play_count = 2;
  model.thresholds[1] = 50.0;
  model.weights[0] = 0.8;
  model.weights[1] = 0.2;
  model.creep_term_count = 1;
  model.creep_weights[0] = 0.02;
  model.creep_time_constants[0] = 1.0;
  CHECK(phrod_controller_set_compensation(controller, &model) == PHROD_OK);
  tip.position = 1e-6;
  tip.sequence = 3;
  actuator.position = 1e-6;
  actuator.sequence = 3;
  CHECK(phrod_controller_step(controller, tip, actuator, &out) == PHROD_OK);
  CHECK(out.voltage == out.voltage && out.voltage <= 200.0 && out.voltage >= -200.0);
  model.creep_time_constants[0] = -1.0;
  CHECK(phrod_controller_set_compensation(controller, &model) == PHROD_ERROR_INVALID_VALUE);
  CHECK(strstr(phrod_last_error(), "compensation") != NULL);
  model.play_count = 17;
  CHECK(phrod_controller_set_compensation(controller, &model) == PHROD_ERROR_INVALID_VALUE);
  CHECK(phrod_controller_set_compensation(NULL, &model) == PHROD_ERROR_NULL_POINTER);
  phrod_tube_model_identity(&model);
  CHECK(phrod_controller_set_compensation(controller, &model) == PHROD_OK);

  CHECK(phrod_controller_set_gains(controller, -1.0, 1.0) == PHROD_ERROR_INVALID_VALUE);
  CHECK(phrod_last_error()[0] != '\0');
  CHECK(phrod_controller_step(NULL, tip, actuator, &out) == PHROD_ERROR_NULL_POINTER);
  CHECK(phrod_controller_init(storage, 8, &config, &controller) == PHROD_ERROR_BUFFER_TOO_SMALL);

  config.sample_period = -1.0;
  phrod_controller* other = NULL;
  CHECK(phrod_controller_create(&config, &other) == PHROD_ERROR_INVALID_CONFIG);
  CHECK(other == NULL);
  printf("%s\n", phrod_last_error());
  phrod_controller_default_config(&config);
  CHECK(phrod_controller_create(&config, &other) == PHROD_OK);
  phrod_controller_destroy(other);

  /* latency_periods outside 0..15 is refused for every law (issue 21, item 11); the observer
   * law is refused here for its latency before its (unset) model is looked at. */
  {
    const int laws[3] = {PHROD_LAW_IDA_PBC, PHROD_LAW_COLLOCATED, PHROD_LAW_OBSERVER};
    const int bad[4] = {-1, 16, 99, 1000};
    for (int l = 0; l < 3; ++l) {
      for (int b = 0; b < 4; ++b) {
        phrod_controller_default_config(&config);
        config.law = laws[l];
        config.latency_periods = bad[b];
        other = NULL;
        CHECK(phrod_controller_create(&config, &other) == PHROD_ERROR_INVALID_CONFIG);
        CHECK(other == NULL);
        CHECK(strstr(phrod_last_error(), "latency_periods") != NULL);
      }
    }
    phrod_controller_default_config(&config);
    config.law = PHROD_LAW_COLLOCATED;
    config.latency_periods = 15;
    CHECK(phrod_controller_create(&config, &other) == PHROD_OK);
    phrod_controller_destroy(other);
    phrod_controller_default_config(&config);
    config.max_frozen_steps = -1;
    CHECK(phrod_controller_create(&config, &other) == PHROD_ERROR_INVALID_CONFIG);
    CHECK(strstr(phrod_last_error(), "max_frozen_steps") != NULL);
  }

  return c_check_report("c_embedded_controller");
}
