/* A plain C program that links the on-line estimator's C API from phrod_embedded alone, as
 * firmware would: placement in static memory, a known discrete mode and tube recovered from
 * their simulated response (decimation 1), the estimate read back, a refusal, a reset.
 * Exit code 0 when all pass. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "phrod/control/c_api.h"

#include "c_check.h"

static _Alignas(64) unsigned char storage[1 << 16];

/* The step response of the tube (pair f, zeta, static gain g) at t. */
static double step_response(double f, double zeta, double g, double t) {
  const double w = 2.0 * 3.14159265358979323846 * f;
  const double sigma = zeta * w, wd = w * sqrt(1.0 - zeta * zeta);
  return g * (1.0 - exp(-sigma * t) * (cos(wd * t) + sigma / wd * sin(wd * t)));
}

/* z^2 - a1 z - a2 with the roots exp(s T) of the pair (f, zeta). */
static void pair(double f, double zeta, double period, double* a1, double* a2) {
  const double w = 2.0 * 3.14159265358979323846 * f;
  const double radius = exp(-zeta * w * period);
  *a1 = 2.0 * radius * cos(w * sqrt(1.0 - zeta * zeta) * period);
  *a2 = -radius * radius;
}

int main(void) {
  CHECK(phrod_estimator_size() <= sizeof(storage));
  CHECK(64 % phrod_estimator_alignment() == 0);
  phrod_estimator_config config;
  phrod_estimator_default_config(&config);
  config.sample_period = 1e-3;
  config.decimation = 1;
  config.tube_decimation = 1;
  config.latency_periods = 0;
  config.forgetting_factor = 1.0;
  config.sensor_noise = 0.0;
  config.excitation_threshold = 0.0; /* no monitor: the recovery is the point */
  config.initial_covariance = 1e10;
  config.covariance_limit = 1e12;
  config.first_mode_hz = 25.0;
  config.tube_frequency_hz = 40.0;
  config.tube_damping_ratio = 0.3;
  config.tube_filter_hz = 20.0; /* below the tube's pair: the filter's discretisation is small */
  phrod_estimator* estimator = NULL;

  phrod_estimator_config bad = config;
  bad.forgetting_factor = 0.2;
  CHECK(phrod_estimator_init(storage, sizeof(storage), &bad, &estimator) ==
        PHROD_ERROR_INVALID_CONFIG);
  CHECK(strstr(phrod_last_error(), "forgetting_factor") != NULL);
  CHECK(estimator == NULL);
  CHECK(phrod_estimator_init(storage, sizeof(storage), &config, &estimator) == PHROD_OK);

  /* The tube 26 Hz, zeta 0.6, 5e-8 m/V (continuous, its voltage held over each period: the
   * sampled response p[k] = a1 p[k-1] + a2 p[k-2] + h1 u[k-1] + h2 u[k-2], h1 = s(T),
   * h2 = s(2T) - (1 + a1) s(T) from its step response s); the mode 40 Hz, zeta 0.02; a
   * pseudo-random voltage. */
  double a1, a2, c1, c2;
  pair(26.0, 0.6, 1e-3, &a1, &a2);
  pair(40.0, 0.02, 1e-3, &c1, &c2);
  const double h1 = step_response(26.0, 0.6, 5e-8, 1e-3);
  const double h2 = step_response(26.0, 0.6, 5e-8, 2e-3) - (1.0 + a1) * h1;
  double p0 = 0, p1 = 0, d0 = 0, d1 = 0, previous = 0, older = 0;
  unsigned state = 12345u;
  for (int k = 0; k < 3000; ++k) {
    const double p = a1 * p0 + a2 * p1 + h1 * previous + h2 * older;
    const double d = c1 * d0 + c2 * d1 - 0.3 * (p - 2.0 * p0 + p1);
    p1 = p0;
    p0 = p;
    d1 = d0;
    d0 = d;
    state = state * 1664525u + 1013904223u;
    const double voltage = 40.0 * ((double)(state >> 8) / 16777216.0 - 0.5);
    CHECK(phrod_estimator_step(estimator, voltage, p, p + d, NULL) == PHROD_OK);
    older = previous;
    previous = voltage;
  }
  phrod_estimate estimate;
  CHECK(phrod_estimator_read(estimator, &estimate) == PHROD_OK);
  CHECK(fabs(estimate.first_mode_hz / 40.0 - 1.0) < 1e-6);
  CHECK(fabs(estimate.first_mode_damping_ratio / 0.02 - 1.0) < 1e-6);
  /* The tube from its filtered equation: to its discretisation at 1 kHz (a few 1e-4). */
  CHECK(fabs(estimate.static_gain / 5e-8 - 1.0) < 1e-3);
  CHECK((estimate.status & (PHROD_ESTIMATOR_MODE_FROM_PRIOR | PHROD_ESTIMATOR_GAIN_FROM_PRIOR)) ==
        0);
  CHECK(phrod_estimator_reset(estimator) == PHROD_OK);
  CHECK(phrod_estimator_read(estimator, &estimate) == PHROD_OK);
  CHECK(estimate.first_mode_hz == 25.0);
  CHECK((estimate.status & PHROD_ESTIMATOR_MODE_FROM_PRIOR) != 0);
  CHECK(phrod_estimator_read(estimator, NULL) == PHROD_ERROR_NULL_POINTER);

  return c_check_report("c_estimator");
}
