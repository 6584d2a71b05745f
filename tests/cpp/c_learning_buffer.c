/* A plain C program that links the phrod ILC buffer's C API from phrod_embedded alone, as
 * firmware would: placement in static memory, two frames of a 1-tap-plus-advance L and a
 * first-order zero-phase Q checked by hand, and the refusals. Exit code 0 when all pass. */
#include <math.h>
#include <stdio.h>

#include "phrod/control/c_api.h"

#include "c_check.h"

static _Alignas(64) unsigned char storage[1700000];

int main(void) {
  CHECK(phrod_learning_size() <= sizeof(storage));
  CHECK(64 % phrod_learning_alignment() == 0);
  /* L e [n] = e[n+1] (advance 1; e[N] = e[N-2]), Q = (1 + z^-1)/2 forward and backward. */
  const double taps[2] = {1.0, 0.0};
  const double b[2] = {0.5, 0.5}, a[2] = {1.0, 0.0};
  phrod_learning_config config = {8, taps, 2, 1, b, a, 2, 0, 0};
  phrod_learning* learning = NULL;
  CHECK(phrod_learning_init(storage, sizeof(storage), &config, &learning) == PHROD_OK);
  const double zero[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  CHECK(phrod_learning_load_reference(learning, zero, 8) == PHROD_OK);
  /* Frame 0: r = 0, e = k, so r + L e = 1 2 3 4 5 6 7 6; the zero-phase Q is then
   * (x[n-1] + 2 x[n] + x[n+1]) / 4 with the frame mirrored at its ends. */
  int swapped = 0;
  CHECK(phrod_learning_begin_frame(learning, &swapped) == PHROD_OK && swapped == 0);
  for (int k = 0; k < 8; ++k) {
    double r = -1.0;
    CHECK(phrod_learning_reference(learning, k, &r) == PHROD_OK && r == 0.0);
    CHECK(phrod_learning_record(learning, k, (double)k) == PHROD_OK);
  }
  phrod_frame_error frame;
  CHECK(phrod_learning_end_frame(learning, &frame) == PHROD_OK);
  CHECK(frame.max_abs_error == 7.0 && frame.samples == 8);
  CHECK(fabs(frame.rms_error - sqrt(140.0 / 8.0)) < 1e-15);
  CHECK(phrod_learning_update(learning) == PHROD_OK);
  CHECK(phrod_learning_begin_frame(learning, &swapped) == PHROD_OK && swapped == 1);
  /* x = 1 2 3 4 5 6 7 6, x[-1] = x[1] = 2, x[8] = x[6] = 7:
   * (2+2+2)/4 = 1.5, (1+4+3)/4 = 2, 3, 4, 5, (5+12+7)/4 = 6, (6+14+6)/4 = 6.5, (7+12+7)/4 = 6.5 */
  const double expected[8] = {1.5, 2, 3, 4, 5, 6, 6.5, 6.5};
  double learned[8];
  CHECK(phrod_learning_copy_reference(learning, learned, 8) == PHROD_OK);
  for (int k = 0; k < 8; ++k) CHECK(fabs(learned[k] - expected[k]) < 1e-14);

  /* Refusals, each with a sentence. */
  phrod_learning_config bad = config;
  bad.samples = PHROD_LEARNING_MAX_SAMPLES + 1;
  CHECK(phrod_learning_init(storage, sizeof(storage), &bad, &learning) ==
        PHROD_ERROR_INVALID_CONFIG);
  CHECK(phrod_last_error()[0] != '\0');
  const double unstable[2] = {1.0, -1.01};
  bad = config;
  bad.q_denominator = unstable;
  CHECK(phrod_learning_init(storage, sizeof(storage), &bad, &learning) ==
        PHROD_ERROR_INVALID_CONFIG);
  CHECK(phrod_learning_record(learning, 3, 0.0) == PHROD_ERROR_INVALID_VALUE);
  CHECK(phrod_learning_record(learning, 0, NAN) == PHROD_ERROR_INVALID_VALUE);
  CHECK(phrod_learning_init(NULL, 0, &config, &learning) == PHROD_ERROR_NULL_POINTER);

  return c_check_report("c_learning_buffer");
}
