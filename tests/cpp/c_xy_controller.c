/* A plain C program over the two-axis C API (phrod_xy_controller): with the identity coupling
 * each axis steps exactly as its own phrod_controller; a coupling decouples (the electrode
 * voltages are diag(1/g) C^-1 R(-theta) of the one-axis voltages, checked by hand); bad
 * couplings are refused with a sentence naming the field. Exit code 0 when every check passes.
 * Links phrod_embedded only. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "phrod/control/c_api.h"

#include "c_check.h"

static _Alignas(64) unsigned char pair_storage[1 << 16];
static _Alignas(64) unsigned char storage_x[1 << 15];
static _Alignas(64) unsigned char storage_y[1 << 15];

int main(void) {
  phrod_controller_config config;
  phrod_controller_default_config(&config);
  config.kt = 5.0; /* small voltages: nothing saturates */
  CHECK(phrod_xy_controller_size() <= sizeof(pair_storage));
  CHECK(64 % phrod_xy_controller_alignment() == 0);
  phrod_xy_controller* pair = NULL;
  phrod_controller *x = NULL, *y = NULL;
  CHECK(phrod_xy_controller_init(pair_storage, sizeof(pair_storage), &config, &config, &pair) ==
        PHROD_OK);
  CHECK(phrod_controller_init(storage_x, sizeof(storage_x), &config, &x) == PHROD_OK);
  CHECK(phrod_controller_init(storage_y, sizeof(storage_y), &config, &y) == PHROD_OK);
  CHECK(phrod_xy_controller_set_target(pair, 2e-6, -1e-6) == PHROD_OK);
  CHECK(phrod_controller_set_target(x, 2e-6) == PHROD_OK);
  CHECK(phrod_controller_set_target(y, -1e-6) == PHROD_OK);

  int identical = 1;
  for (unsigned k = 1; k <= 50; ++k) {
    const double drift = 1e-10 * k; /* slow: the velocity term stays small, nothing clamps */
    phrod_sample tip[2] = {{1e-6 + drift, k}, {-0.5e-6 - drift, k}};
    phrod_sample actuator[2] = {{0.8e-6 + drift, k}, {-0.4e-6 - drift, k}};
    phrod_output both[2], one_x, one_y;
    CHECK(phrod_xy_controller_step(pair, tip, actuator, both) == PHROD_OK);
    phrod_controller_step(x, tip[0], actuator[0], &one_x);
    phrod_controller_step(y, tip[1], actuator[1], &one_y);
    identical = identical && both[0].voltage == one_x.voltage && both[1].voltage == one_y.voltage &&
                both[0].status == one_x.status && both[1].status == one_y.status;
  }
  CHECK(identical);

  /* A coupling: the voltages become diag(1/g) C^-1 R(-theta) of the uncoupled ones. */
  phrod_axis_coupling coupling;
  phrod_axis_coupling_identity(&coupling);
  CHECK(coupling.axis_gains[0] == 1.0 && coupling.coupling[3] == 1.0);
  coupling.axis_gains[0] = 1.1;
  coupling.axis_gains[1] = 0.9;
  coupling.coupling[1] = 0.05;
  coupling.coupling[2] = -0.03;
  coupling.sensor_rotation = 0.02;
  CHECK(phrod_controller_set_axis_coupling(pair, &coupling) == PHROD_OK);
  {
    const double drift = 1e-10 * 51;
    phrod_sample tip[2] = {{1e-6 + drift, 51}, {-0.5e-6 - drift, 51}};
    phrod_sample actuator[2] = {{0.8e-6 + drift, 51}, {-0.4e-6 - drift, 51}};
    phrod_output both[2], one_x, one_y;
    CHECK(phrod_xy_controller_step(pair, tip, actuator, both) == PHROD_OK);
    phrod_controller_step(x, tip[0], actuator[0], &one_x);
    phrod_controller_step(y, tip[1], actuator[1], &one_y);
    const double c = cos(0.02), s = sin(0.02);
    const double bx = c * one_x.voltage + s * one_y.voltage;
    const double by = -s * one_x.voltage + c * one_y.voltage;
    const double det = 1.0 * 1.0 - 0.05 * -0.03;
    const double ux = (1.0 * bx - 0.05 * by) / det / 1.1;
    const double uy = (0.03 * bx + 1.0 * by) / det / 0.9;
    CHECK(fabs(both[0].voltage - ux) <= 1e-12 * fabs(ux));
    CHECK(fabs(both[1].voltage - uy) <= 1e-12 * fabs(uy));
    CHECK(fabs(one_x.voltage) < 150.0 && fabs(one_y.voltage) < 150.0); /* nothing clamped */
    CHECK(fabs(both[0].voltage - one_x.voltage) > 1e-3);               /* the decoupling did act */
  }

  /* Bad couplings: refused with the field named, the controller unchanged. */
  coupling.sensor_rotation = 4.0;
  CHECK(phrod_controller_set_axis_coupling(pair, &coupling) == PHROD_ERROR_INVALID_VALUE);
  CHECK(strstr(phrod_last_error(), "sensor_rotation") != NULL);
  coupling.sensor_rotation = 0.0;
  coupling.axis_gains[1] = 0.0;
  CHECK(phrod_controller_set_axis_coupling(pair, &coupling) == PHROD_ERROR_INVALID_VALUE);
  CHECK(strstr(phrod_last_error(), "axis_gains[1]") != NULL);
  coupling.axis_gains[1] = 1.0;
  coupling.coupling[0] = 1.0;
  coupling.coupling[1] = 2.0;
  coupling.coupling[2] = 0.5;
  coupling.coupling[3] = 1.0;
  CHECK(phrod_controller_set_axis_coupling(pair, &coupling) == PHROD_ERROR_INVALID_VALUE);
  CHECK(strstr(phrod_last_error(), "AxisCoupling.coupling") != NULL);
  CHECK(phrod_controller_set_axis_coupling(NULL, &coupling) == PHROD_ERROR_NULL_POINTER);
  config.kt = -1.0;
  CHECK(phrod_xy_controller_init(pair_storage, sizeof(pair_storage), &config, &config, &pair) ==
        PHROD_ERROR_INVALID_CONFIG);
  CHECK(strstr(phrod_last_error(), "x: EmbeddedControllerConfig.Kt") != NULL);

  return c_check_report("c_xy_controller");
}
