#pragma once
/// @file learning_buffer.hpp
/// The embedded side of iterative learning control over repeated frames (issue 16; the law and
/// its design are python/phrod/scenarios/learning.py): one axis's learned reference over a
/// frame and the measured error of the frame being run, and the update between frames
///
///   r_{k+1} = Q (r_k + L e_k),
///
/// with L and Q given as coefficients the host computed (IlcDesign.learning_taps and
/// IlcDesign.q_coefficients):
///  - L: a non-causal FIR, (L e)[n] = sum_j taps[j] e[n + advance - j], j = 0..count-1, the
///    frame extended beyond its ends by whole-sample mirror reflection (e[-i] = e[i],
///    e[N-1+i] = e[N-1-i]), i.e. the periodic extension of the mirrored frame of 2N-2 samples.
///    With count = 2N-2 taps (the circular impulse response of L on that grid) this is exactly
///    the Python reference's FFT of the mirrored frame; fewer taps truncate it.
///  - Q: an IIR (b, a of equal length, 1..9; a stable) run forward and backward over the frame
///    exactly as scipy.signal.filtfilt(b, a, x, padtype="even") with its default padlen
///    3 * length: the frame is extended by padlen mirrored samples at each end, each pass
///    starts from lfilter_zi's steady state scaled by the pass's first input, and the result is
///    the middle N samples. length 0: no Q (the identity).
///
/// Double-buffered, for frames that repeat back to back: the control loop reads the *active*
/// reference and records into the *open* error record; end_frame closes the record (O(1), a
/// swap, plus the frame's max and RMS error, O(N)); update writes Q (r + L e) into the
/// *pending* reference from the active one and the closed record, reading neither buffer the
/// loop uses, so it may run in a lower-priority context while the next frame runs; begin_frame
/// swaps a finished update in (O(1)). An update that has not finished by the next begin_frame
/// leaves that frame on the old reference (the learning is then one frame late, never torn).
/// Threads: update may overlap reference, record and begin_frame (disjoint buffers; the
/// finished flag is an acquire/release atomic); start it after end_frame has returned (the
/// hand-over to the update's task orders the two), and let it finish before the next
/// end_frame (refused while it runs) and load_reference/configure. The flags refuse misuse;
/// they are not a lock.
///
/// Real-time contract: nothing here allocates or throws; reference/record are O(1), end_frame
/// O(N), update O(N (count + 4 length)). Storage is fixed: kLearningMaxSamples per buffer.
/// Configuration returns a sentence naming the bad argument ("" when it is valid).

#include <atomic>
#include <cstdint>

namespace phrod {

/// The longest frame a LearningBuffer holds (samples per axis: 20 s at 1 kHz).
constexpr int kLearningMaxSamples = 20000;
/// L's taps: at most the mirrored frame's length 2N-2 (the exact circular response).
constexpr int kLearningMaxTaps = 2 * kLearningMaxSamples - 2;
/// Q's numerator and denominator: at most 9 coefficients each (order 8).
constexpr int kLearningMaxQLength = 9;
/// filtfilt's default pad, 3 * length.
constexpr int kLearningMaxPad = 3 * kLearningMaxQLength;

/// What the host computed; the arrays are the caller's and are copied by configure.
struct LearningBufferConfig {
  int samples = 0;                        ///< N, the frame's samples (> Q's pad, <= max)
  const double* learning_taps = nullptr;  ///< L's FIR taps
  int learning_tap_count = 0;             ///< 1..2N-2
  int learning_advance = 0;               ///< 0..count-1: taps[advance] multiplies e[n]
  const double* q_numerator = nullptr;    ///< Q's b (length q_length)
  const double* q_denominator = nullptr;  ///< Q's a (a[0] != 0; roots inside the unit circle)
  int q_length = 0;                       ///< 0 (no Q) or 1..9
  int window_first = 0;                   ///< the samples the frame's error is judged on
  int window_count = 0;                   ///< 0: the whole frame
};

/// The error of a closed frame over its window.
struct FrameError {
  double max_abs = 0.0;  ///< max |e|, the error's unit (m)
  double rms = 0.0;
  int samples = 0;  ///< the window's samples
};

class LearningBuffer {
 public:
  LearningBuffer() = default;
  LearningBuffer(const LearningBuffer&) = delete;
  LearningBuffer& operator=(const LearningBuffer&) = delete;

  /// "" when `config` is valid, else a sentence naming the bad argument (a string literal).
  static const char* check(const LearningBufferConfig& config);
  /// Checks and copies the filters; the references become 0 and the records empty.
  const char* configure(const LearningBufferConfig& config);
  /// Loads the active reference (N finite values); discards a pending update and the records.
  const char* load_reference(const double* values, int count);

  /// Starts a frame: swaps in a finished update (returns true when it did) and opens an empty
  /// record.
  bool begin_frame();
  /// The active reference's sample k (0 <= k < N; else NaN).
  double reference(int k) const {
    return (k >= 0 && k < samples_) ? references_[active_][k] : kNaN();
  }
  /// Records e_k. Samples come in order, 0..N-1, each once, finite: a sample out of order or
  /// not finite is refused (a sentence) and not recorded.
  const char* record(int k, double error);
  /// Closes the open record (all N samples recorded) and gives its error over the window.
  const char* end_frame(FrameError* error);
  /// pending <- Q (active + L closed): the closed record must have been run with the active
  /// reference. Allocation-free; O(N (count + 4 length)).
  const char* update();

  int samples() const { return samples_; }
  bool update_ready() const { return pending_ready_.load(std::memory_order_acquire); }
  const double* active_reference() const { return references_[active_]; }
  const double* closed_error() const { return errors_[1 - open_]; }
  /// Q's pad (3 * length; 0 without Q).
  int q_pad() const { return q_length_ == 0 ? 0 : 3 * q_length_; }

 private:
  static double kNaN();
  void filter_pass(double* values, int count) const;

  int samples_ = 0;
  int tap_count_ = 0;
  int advance_ = 0;
  int q_length_ = 0;
  int window_first_ = 0;
  int window_count_ = 0;
  double reversed_taps_[kLearningMaxTaps] = {};  // taps[count-1-i]: a forward dot product
  double q_b_[kLearningMaxQLength] = {};         // normalised by a[0]
  double q_a_[kLearningMaxQLength] = {};
  double q_zi_[kLearningMaxQLength] = {};  // lfilter_zi(b, a)
  double references_[2][kLearningMaxSamples] = {};
  double errors_[2][kLearningMaxSamples] = {};
  // The closed error mirrored over L's reach, then the Q pass's padded frame.
  double extended_[kLearningMaxSamples + kLearningMaxTaps] = {};
  double padded_[kLearningMaxSamples + 2 * kLearningMaxPad] = {};
  int active_ = 0;
  int open_ = 0;
  int next_sample_ = 0;
  bool closed_valid_ = false;
  std::uint64_t generation_ = 0;         // of the active reference
  std::uint64_t closed_generation_ = 0;  // the reference the closed record was run with
  std::atomic<bool> pending_ready_{false};
  std::atomic<bool> updating_{false};
};

}  // namespace phrod
