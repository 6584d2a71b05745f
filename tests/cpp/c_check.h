/* The check macro and the report of the plain C test programs (tests/cpp/c_*.c): each counts
 * its checks, prints the failures with their line, and exits 1 when any failed. A header for
 * C programs only: it keeps its counters static in the one file that includes it. */
#ifndef PHROD_TESTS_C_CHECK_H
#define PHROD_TESTS_C_CHECK_H

#include <stdio.h>

static int c_check_passed = 0, c_check_failed = 0;

#define CHECK(condition)                                                            \
  do {                                                                              \
    if (condition) {                                                                \
      ++c_check_passed;                                                             \
    } else {                                                                        \
      ++c_check_failed;                                                             \
      fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #condition); \
    }                                                                               \
  } while (0)

/* Prints "<program>: P checks passed, F failed" and returns the exit code (0 when all passed). */
static int c_check_report(const char* program) {
  printf("%s: %d checks passed, %d failed\n", program, c_check_passed, c_check_failed);
  return c_check_failed == 0 ? 0 : 1;
}

#endif /* PHROD_TESTS_C_CHECK_H */
