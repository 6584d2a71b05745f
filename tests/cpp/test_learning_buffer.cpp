// The embedded ILC frame buffer (control/learning_buffer.hpp) and its C API: the update
// r <- Q (r + L e) against short cases computed by hand, the double buffering, no heap in a
// frame or an update, and every refusal. Its equality with scipy's filtfilt and the Python
// reference over a real frame is tests/python/test_learning_buffer.py.
#include "phrod/control/learning_buffer.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "phrod/control/c_api.h"

namespace {

using phrod::FrameError;
using phrod::LearningBuffer;
using phrod::LearningBufferConfig;

const double kNaN = std::numeric_limits<double>::quiet_NaN();

LearningBufferConfig config_of(int samples, const std::vector<double>& taps, int advance,
                               const std::vector<double>& b = {},
                               const std::vector<double>& a = {}) {
  LearningBufferConfig config;
  config.samples = samples;
  config.learning_taps = taps.data();
  config.learning_tap_count = static_cast<int>(taps.size());
  config.learning_advance = advance;
  config.q_numerator = b.empty() ? nullptr : b.data();
  config.q_denominator = a.empty() ? nullptr : a.data();
  config.q_length = static_cast<int>(b.size());
  return config;
}

// One frame: every sample's error recorded, the record closed, the update run.
void run_frame(LearningBuffer& buffer, const std::vector<double>& error) {
  buffer.begin_frame();
  for (int k = 0; k < buffer.samples(); ++k) ASSERT_STREQ(buffer.record(k, error[k]), "");
  FrameError frame;
  ASSERT_STREQ(buffer.end_frame(&frame), "");
  ASSERT_STREQ(buffer.update(), "");
}

std::vector<double> next_reference(LearningBuffer& buffer) {
  EXPECT_TRUE(buffer.begin_frame());
  std::vector<double> values(buffer.samples());
  for (int k = 0; k < buffer.samples(); ++k) values[k] = buffer.reference(k);
  return values;
}

TEST(LearningBuffer, FirUpdateWithMirroredEdgesMatchesTheHandComputedFrame) {
  auto buffer = std::make_unique<LearningBuffer>();
  // L e [n] = e[n] + e[n-1], e[-1] = e[1] (mirror): e = 1 2 3 4 -> 3 3 5 7.
  const std::vector<double> taps = {1.0, 1.0};
  ASSERT_STREQ(buffer->configure(config_of(4, taps, 0)), "");
  const std::vector<double> reference = {10, 20, 30, 40};
  ASSERT_STREQ(buffer->load_reference(reference.data(), 4), "");
  run_frame(*buffer, {1, 2, 3, 4});
  EXPECT_EQ(next_reference(*buffer), (std::vector<double>{13, 23, 35, 47}));
  // Advance 1: L e [n] = e[n+1] + e[n], e[4] = e[2] -> 3 5 7 7.
  ASSERT_STREQ(buffer->configure(config_of(4, taps, 1)), "");
  ASSERT_STREQ(buffer->load_reference(reference.data(), 4), "");
  run_frame(*buffer, {1, 2, 3, 4});
  EXPECT_EQ(next_reference(*buffer), (std::vector<double>{13, 25, 37, 47}));
}

TEST(LearningBuffer, ZeroPhaseQIsFiltfiltWithEvenPadsByHand) {
  // Q = (1 + z^-1)/2 forward and backward, pad 6 mirrored samples, each pass from the steady
  // state (zi = 1/2) times its first input: on a ramp 0..7 the interior keeps the ramp and the
  // ends are (x[1] + 2 x[0] + x[1]) / 4 = 0.5 and (x[6] + 2 x[7] + x[6]) / 4 = 6.5.
  auto buffer = std::make_unique<LearningBuffer>();
  const std::vector<double> taps = {1.0}, b = {0.5, 0.5}, a = {1.0, 0.0};
  ASSERT_STREQ(buffer->configure(config_of(8, taps, 0, b, a)), "");
  const std::vector<double> ramp = {0, 1, 2, 3, 4, 5, 6, 7};
  ASSERT_STREQ(buffer->load_reference(ramp.data(), 8), "");
  run_frame(*buffer, std::vector<double>(8, 0.0));
  EXPECT_EQ(next_reference(*buffer), (std::vector<double>{0.5, 1, 2, 3, 4, 5, 6, 6.5}));
  // A constant passes a unit-DC-gain Q unchanged, to round-off (each pass starts in its
  // steady state): a second-order Q normalised by a[0] = 2, sum b = sum a.
  const std::vector<double> b2 = {0.5, 1.0, 0.5}, a2 = {2.0, -0.6, 0.6};
  ASSERT_STREQ(buffer->configure(config_of(12, taps, 0, b2, a2)), "");
  const std::vector<double> constant(12, 0.25);
  ASSERT_STREQ(buffer->load_reference(constant.data(), 12), "");
  run_frame(*buffer, std::vector<double>(12, 0.0));
  for (double value : next_reference(*buffer)) EXPECT_NEAR(value, 0.25, 1e-15);
}

TEST(LearningBuffer, DoubleBufferedTheLoopKeepsItsReferenceUntilBeginFrame) {
  auto buffer = std::make_unique<LearningBuffer>();
  const std::vector<double> taps = {0.5};
  ASSERT_STREQ(buffer->configure(config_of(3, taps, 0)), "");
  const std::vector<double> reference = {1, 2, 3};
  ASSERT_STREQ(buffer->load_reference(reference.data(), 3), "");
  EXPECT_FALSE(buffer->begin_frame());  // nothing pending
  for (int k = 0; k < 3; ++k) ASSERT_STREQ(buffer->record(k, 2.0), "");
  FrameError frame;
  ASSERT_STREQ(buffer->end_frame(&frame), "");
  EXPECT_EQ(frame.max_abs, 2.0);
  EXPECT_EQ(frame.rms, 2.0);
  ASSERT_STREQ(buffer->update(), "");
  EXPECT_TRUE(buffer->update_ready());
  EXPECT_EQ(buffer->reference(1), 2.0);  // the frame running now keeps the old reference
  EXPECT_STRNE(buffer->update(), "");    // one pending update at a time
  EXPECT_TRUE(buffer->begin_frame());
  EXPECT_EQ(buffer->reference(1), 3.0);
  // The closed record ran the old reference: updating from it again is refused.
  EXPECT_NE(std::string(buffer->update()).find("older reference"), std::string::npos);
  // A frame whose update is late keeps its reference (one frame late, never torn).
  for (int k = 0; k < 3; ++k) ASSERT_STREQ(buffer->record(k, 0.0), "");
  ASSERT_STREQ(buffer->end_frame(&frame), "");
  EXPECT_FALSE(buffer->begin_frame());
  EXPECT_EQ(buffer->reference(1), 3.0);
}

TEST(LearningBuffer, FrameErrorIsOverTheWindow) {
  auto buffer = std::make_unique<LearningBuffer>();
  const std::vector<double> taps = {1.0};
  LearningBufferConfig config = config_of(5, taps, 0);
  config.window_first = 1;
  config.window_count = 2;
  ASSERT_STREQ(buffer->configure(config), "");
  buffer->begin_frame();
  const double errors[5] = {100.0, 3.0, -4.0, 100.0, 100.0};
  for (int k = 0; k < 5; ++k) ASSERT_STREQ(buffer->record(k, errors[k]), "");
  FrameError frame;
  ASSERT_STREQ(buffer->end_frame(&frame), "");
  EXPECT_EQ(frame.max_abs, 4.0);
  EXPECT_DOUBLE_EQ(frame.rms, std::sqrt(12.5));
  EXPECT_EQ(frame.samples, 2);
}

TEST(LearningBuffer, AFrameAndItsUpdateAllocateNothing) {
  auto buffer = std::make_unique<LearningBuffer>();
  const int samples = 2000;
  std::vector<double> taps(2 * samples - 2), b = {0.02, 0.04, 0.02}, a = {1.0, -1.56, 0.64};
  for (size_t j = 0; j < taps.size(); ++j) taps[j] = 1.0 / (1.0 + static_cast<double>(j));
  ASSERT_STREQ(buffer->configure(config_of(samples, taps, samples - 1, b, a)), "");
  const long before = g_allocations.load();
  double sink = 0.0;
  for (int frame = 0; frame < 3; ++frame) {
    buffer->begin_frame();
    for (int k = 0; k < samples; ++k) {
      sink += buffer->reference(k);
      buffer->record(k, 1e-6 * std::sin(0.01 * k));
    }
    FrameError error;
    buffer->end_frame(&error);
    buffer->update();
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(LearningBuffer, RefusesBadConfigurationsWithASentenceNamingTheArgument) {
  const std::vector<double> taps = {1.0, 0.5}, b = {0.5, 0.5}, a = {1.0, 0.0};
  auto refused = [](const LearningBufferConfig& config, const char* name) {
    const std::string problem = LearningBuffer::check(config);
    EXPECT_NE(problem.find(name), std::string::npos) << "got: " << problem;
  };
  refused(config_of(phrod::kLearningMaxSamples + 1, taps, 0), "samples");
  refused(config_of(1, taps, 0), "samples");
  refused(config_of(8, {}, 0), "learning_tap");
  refused(config_of(3, std::vector<double>(5, 1.0), 0), "learning_tap_count");
  refused(config_of(8, taps, 2), "learning_advance");
  refused(config_of(8, {1.0, kNaN}, 0), "learning_taps");
  refused(config_of(8, taps, 0, {0.5, kNaN}, a), "q_numerator");
  refused(config_of(8, taps, 0, {0.0, 0.0}, a), "q_numerator");
  refused(config_of(8, taps, 0, b, {0.0, 1.0}), "q_denominator[0]");
  refused(config_of(8, taps, 0, b, {1.0, -1.5}), "unstable");       // pole at 1.5
  refused(config_of(8, taps, 0, b, {1.0, -2.0, 1.0}), "unstable");  // double pole at 1
  refused(config_of(6, taps, 0, b, a), "pad");                      // 6 <= 3 * 2
  refused(config_of(8, taps, 0, std::vector<double>(10, 0.1), std::vector<double>(10, 0.1)),
          "q_length");
  LearningBufferConfig window = config_of(8, taps, 0);
  window.window_first = 5;
  window.window_count = 4;
  refused(window, "window");
  EXPECT_STREQ(LearningBuffer::check(config_of(8, taps, 0, b, a)), "");
  EXPECT_STREQ(LearningBuffer::check(config_of(8, taps, 0, b, {1.0, 0.9})), "");
}

TEST(LearningBuffer, RefusesBadRecordsAndOutOfOrderCalls) {
  auto buffer = std::make_unique<LearningBuffer>();
  const std::vector<double> taps = {1.0};
  EXPECT_STRNE(buffer->update(), "");  // not configured
  ASSERT_STREQ(buffer->configure(config_of(4, taps, 0)), "");
  const std::vector<double> nan_reference = {0, kNaN, 0, 0}, short_reference = {0, 0};
  EXPECT_NE(std::string(buffer->load_reference(nan_reference.data(), 4)).find("finite"),
            std::string::npos);
  EXPECT_NE(std::string(buffer->load_reference(short_reference.data(), 2)).find("length"),
            std::string::npos);
  EXPECT_NE(std::string(buffer->update()).find("no closed frame"), std::string::npos);
  buffer->begin_frame();
  EXPECT_NE(std::string(buffer->record(1, 0.0)).find("in order"), std::string::npos);
  EXPECT_NE(std::string(buffer->record(0, kNaN)).find("finite"), std::string::npos);
  ASSERT_STREQ(buffer->record(0, 1.0), "");
  FrameError frame;
  EXPECT_NE(std::string(buffer->end_frame(&frame)).find("incomplete"), std::string::npos);
  EXPECT_TRUE(std::isnan(buffer->reference(4)));
  EXPECT_TRUE(std::isnan(buffer->reference(-1)));
}

TEST(LearningCApi, PlacedFrameUpdateAndRefusals) {
  static_assert(PHROD_LEARNING_MAX_SAMPLES == phrod::kLearningMaxSamples, "capacity");
  std::vector<unsigned char> storage(phrod_learning_size() + phrod_learning_alignment());
  void* aligned = storage.data();
  std::size_t space = storage.size();
  ASSERT_NE(std::align(phrod_learning_alignment(), phrod_learning_size(), aligned, space), nullptr);
  const double taps[2] = {1.0, 1.0};
  phrod_learning_config config{};
  config.samples = 4;
  config.learning_taps = taps;
  config.learning_tap_count = 2;
  phrod_learning* learning = nullptr;
  ASSERT_EQ(phrod_learning_init(aligned, phrod_learning_size(), &config, &learning), PHROD_OK);
  const double reference[4] = {10, 20, 30, 40}, error[4] = {1, 2, 3, 4};
  ASSERT_EQ(phrod_learning_load_reference(learning, reference, 4), PHROD_OK);
  int swapped = -1;
  ASSERT_EQ(phrod_learning_begin_frame(learning, &swapped), PHROD_OK);
  EXPECT_EQ(swapped, 0);
  for (int k = 0; k < 4; ++k) {
    double r = 0.0;
    ASSERT_EQ(phrod_learning_reference(learning, k, &r), PHROD_OK);
    EXPECT_EQ(r, reference[k]);
    ASSERT_EQ(phrod_learning_record(learning, k, error[k]), PHROD_OK);
  }
  phrod_frame_error frame{};
  ASSERT_EQ(phrod_learning_end_frame(learning, &frame), PHROD_OK);
  EXPECT_EQ(frame.max_abs_error, 4.0);
  EXPECT_DOUBLE_EQ(frame.rms_error, std::sqrt(30.0 / 4));
  ASSERT_EQ(phrod_learning_update(learning), PHROD_OK);
  ASSERT_EQ(phrod_learning_begin_frame(learning, &swapped), PHROD_OK);
  EXPECT_EQ(swapped, 1);
  double learned[4];
  ASSERT_EQ(phrod_learning_copy_reference(learning, learned, 4), PHROD_OK);
  EXPECT_EQ(std::vector<double>(learned, learned + 4), (std::vector<double>{13, 23, 35, 47}));
  // Refusals: the code and a sentence naming the argument.
  double r = 0.0;
  EXPECT_EQ(phrod_learning_reference(learning, 4, &r), PHROD_ERROR_INVALID_VALUE);
  EXPECT_NE(std::string(phrod_last_error()).find("k must"), std::string::npos);
  EXPECT_EQ(phrod_learning_record(learning, 0, kNaN), PHROD_ERROR_INVALID_VALUE);
  EXPECT_NE(std::string(phrod_last_error()).find("not finite"), std::string::npos);
  EXPECT_EQ(phrod_learning_copy_reference(learning, learned, 3), PHROD_ERROR_INVALID_VALUE);
  EXPECT_EQ(phrod_learning_update(nullptr), PHROD_ERROR_NULL_POINTER);
  config.samples = PHROD_LEARNING_MAX_SAMPLES + 1;
  EXPECT_EQ(phrod_learning_init(aligned, phrod_learning_size(), &config, &learning),
            PHROD_ERROR_INVALID_CONFIG);
  EXPECT_NE(std::string(phrod_last_error()).find("samples"), std::string::npos);
  EXPECT_EQ(phrod_learning_init(aligned, 16, &config, &learning), PHROD_ERROR_BUFFER_TOO_SMALL);
  // create/destroy (malloc, outside the loop).
  config.samples = 4;
  phrod_learning* made = nullptr;
  ASSERT_EQ(phrod_learning_create(&config, &made), PHROD_OK);
  phrod_learning_destroy(made);
}

}  // namespace
