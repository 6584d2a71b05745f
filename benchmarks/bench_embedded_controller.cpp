// Benchmark: latency of one embedded controller step (eq. 61 with the velocity filter and the
// safety checks), through the C API as firmware would call it. Prints the median and the worst
// of 1e6 individually timed steps, and the mean over a batch (which hides the timer's cost);
// then the batch mean of the observer law's step (Kalman update, one period of latency
// compensated, modal damping); then the ILC buffer's between-frames update
// r <- Q (r + L e) on a 10,000-sample frame (phrod_learning_update: L with all 2N-2 taps and
// with 1,024, Q a second-order Butterworth forward and backward) and its per-sample cost.
//
//   bench_embedded_controller [--smoke]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "phrod/control/c_api.h"
#include "phrod/loop/c_api_host.h"

int main(int argc, char** argv) {
  long steps = 1000000;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--smoke") == 0) steps = 1000;
  }
  alignas(64) static unsigned char storage[4096];
  phrod_controller_config config;
  phrod_controller_default_config(&config);
  phrod_controller* controller = nullptr;
  if (phrod_controller_init(storage, sizeof(storage), &config, &controller) != PHROD_OK) {
    std::fprintf(stderr, "init failed: %s\n", phrod_last_error());
    return 1;
  }
  phrod_controller_set_target(controller, 4e-6);
  using Clock = std::chrono::steady_clock;
  std::vector<double> latency_ns(static_cast<size_t>(steps));
  phrod_output out{};
  double checksum = 0.0;
  for (long k = 0; k < steps; ++k) {
    const double t = k * 1e-4;
    const phrod_sample tip{4e-6 + 1e-7 * std::sin(t), static_cast<uint32_t>(k)};
    const phrod_sample actuator{3e-6 + 1e-7 * std::cos(t), static_cast<uint32_t>(k)};
    const auto start = Clock::now();
    phrod_controller_step(controller, tip, actuator, &out);
    const auto stop = Clock::now();
    latency_ns[static_cast<size_t>(k)] =
        std::chrono::duration<double, std::nano>(stop - start).count();
    checksum += out.voltage;
  }
  const auto batch_start = Clock::now();
  for (long k = 0; k < steps; ++k) {
    const phrod_sample tip{4e-6, static_cast<uint32_t>(k)};
    const phrod_sample actuator{3e-6, static_cast<uint32_t>(k)};
    phrod_controller_step(controller, tip, actuator, &out);
    checksum += out.voltage;
  }
  const double batch_ns =
      std::chrono::duration<double, std::nano>(Clock::now() - batch_start).count() / steps;
  std::vector<double> sorted = latency_ns;
  std::sort(sorted.begin(), sorted.end());
  std::printf("bench_embedded_controller: %ld steps through the C API\n", steps);
  std::printf("  timed individually: median %.1f ns, 99.9%% %.1f ns, worst %.1f ns "
              "(includes the clock's own cost)\n",
              sorted[sorted.size() / 2], sorted[sorted.size() * 999 / 1000], sorted.back());
  std::printf("  batch mean         %.1f ns per step\n", batch_ns);
  // The observer law: the reduced model derived on the host (not timed), then the step.
  phrod_controller_config observer;
  phrod_controller_default_config(&observer);
  observer.law = PHROD_LAW_OBSERVER;
  observer.kt = 50.0;
  if (phrod_controller_derive_fiber_model(&observer, 6) != PHROD_OK ||
      phrod_controller_init(storage, sizeof(storage), &observer, &controller) != PHROD_OK) {
    std::fprintf(stderr, "observer init failed: %s\n", phrod_last_error());
    return 1;
  }
  const auto observer_start = Clock::now();
  for (long k = 0; k < steps; ++k) {
    const double t = k * 1e-4;
    const phrod_sample tip{1e-7 * std::sin(t), static_cast<uint32_t>(k)};
    const phrod_sample actuator{1e-7 * std::cos(t), static_cast<uint32_t>(k)};
    phrod_controller_step(controller, tip, actuator, &out);
    checksum += out.voltage;
  }
  const double observer_ns =
      std::chrono::duration<double, std::nano>(Clock::now() - observer_start).count() / steps;
  std::printf("  observer law: batch mean %.1f ns per step (sin/cos of the inputs included)\n",
              observer_ns);
  // The ILC buffer: a 10,000-sample frame (10 s at the 1 kHz learning grid).
  const int samples = 10000;
  alignas(64) static unsigned char learning_storage[1700000];
  std::vector<double> taps(2 * samples - 2);
  for (size_t j = 0; j < taps.size(); ++j) taps[j] = std::exp(-1e-3 * j) * std::cos(0.1 * j);
  const double q_b[3] = {0.00362168, 0.00724336, 0.00362168};  // butter(2, 20 Hz, 1 kHz)
  const double q_a[3] = {1.0, -1.82269493, 0.83718165};
  const int updates = steps < 1000000 ? 1 : 5;
  for (const int tap_count : {2 * samples - 2, 1024}) {
    phrod_learning_config learning_config{samples, taps.data(), tap_count, tap_count / 2, q_b, q_a,
                                          3,       0,           0};
    phrod_learning* learning = nullptr;
    if (phrod_learning_init(learning_storage, sizeof(learning_storage), &learning_config,
                            &learning) != PHROD_OK) {
      std::fprintf(stderr, "learning init failed: %s\n", phrod_last_error());
      return 1;
    }
    std::vector<double> update_ms;
    double sample_ns = 0.0;
    for (int u = 0; u < updates; ++u) {
      phrod_learning_begin_frame(learning, nullptr);
      const auto frame_start = Clock::now();
      for (int k = 0; k < samples; ++k) {
        double r = 0.0;
        phrod_learning_reference(learning, k, &r);
        phrod_learning_record(learning, k, 1e-7 * std::sin(0.01 * k) + 1e-3 * r);
      }
      sample_ns =
          std::chrono::duration<double, std::nano>(Clock::now() - frame_start).count() / samples;
      phrod_frame_error frame{};
      phrod_learning_end_frame(learning, &frame);
      const auto update_start = Clock::now();
      if (phrod_learning_update(learning) != PHROD_OK) {
        std::fprintf(stderr, "learning update failed: %s\n", phrod_last_error());
        return 1;
      }
      update_ms.push_back(
          std::chrono::duration<double, std::milli>(Clock::now() - update_start).count());
      checksum += frame.rms_error;
    }
    std::sort(update_ms.begin(), update_ms.end());
    std::printf("  ILC update, %d-sample frame, %d taps, order-2 Q: median %.2f ms, worst "
                "%.2f ms (%d updates); reference+record %.1f ns per sample\n",
                samples, tap_count, update_ms[update_ms.size() / 2], update_ms.back(), updates,
                sample_ns);
  }
  std::printf("  (checksum %.3g)\n", checksum);
  return 0;
}
