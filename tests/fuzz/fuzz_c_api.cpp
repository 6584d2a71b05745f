// libFuzzer target of the C API (optional; built with -DPHROD_BUILD_FUZZERS=ON by Clang only):
// the input bytes pick the law, then a sequence of operations (step with raw 8-byte doubles and
// sequence numbers, set_gains, set_target, reset) on one controller; aborts if a step returns
// a non-finite voltage or one outside [voltage_min, voltage_max].
//
//   cmake -S . -B build/fuzz -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang \
//     -DPHROD_EMBEDDED_ONLY=ON -DPHROD_BUILD_FUZZERS=ON && cmake --build build/fuzz
//   build/fuzz/phrod_fuzz_c_api -max_total_time=60
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "fuzz_reader.hpp"
#include "phrod/control/c_api.h"

using phrod::fuzz::Reader;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Reader in{data, size};
  std::uint8_t law = 0;
  if (!in.take(law)) return 0;
  phrod_controller_config config;
  phrod_controller_default_config(&config);
  config.law = law % 2;  // the observer law needs a derived model: the harness covers it
  config.max_frozen_steps = law & 0x80 ? 5 : 0;
  alignas(64) static unsigned char storage[8192];
  phrod_controller* controller = nullptr;
  if (phrod_controller_init(storage, sizeof(storage), &config, &controller) != PHROD_OK) {
    std::abort();
  }
  std::uint8_t operation = 0;
  while (in.take(operation)) {
    double a = 0, b = 0;
    std::uint32_t s = 0, t = 0;
    switch (operation % 4) {
      case 0: {
        if (!in.take(a) || !in.take(s) || !in.take(b) || !in.take(t)) return 0;
        phrod_output out;
        if (phrod_controller_step(controller, phrod_sample{a, s}, phrod_sample{b, t}, &out) !=
                PHROD_OK ||
            !std::isfinite(out.voltage) || out.voltage < config.voltage_min ||
            out.voltage > config.voltage_max) {
          std::abort();
        }
        break;
      }
      case 1:
        if (!in.take(a) || !in.take(b)) return 0;
        phrod_controller_set_gains(controller, a, b);
        break;
      case 2:
        if (!in.take(a)) return 0;
        phrod_controller_set_target(controller, a);
        break;
      default:
        phrod_controller_reset(controller);
    }
  }
  return 0;
}
