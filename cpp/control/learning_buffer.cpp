// The ILC frame buffer and its between-frames update (learning_buffer.hpp). Nothing here
// allocates: every buffer is a member of fixed size.
#include "phrod/control/learning_buffer.hpp"

#include <cmath>
#include <limits>

namespace phrod {
namespace {

bool all_finite(const double* values, int count) {
  for (int i = 0; i < count; ++i) {
    if (!std::isfinite(values[i])) return false;
  }
  return true;
}

// Schur-Cohn step-down: the polynomial a[0] z^n + ... + a[n] has every root inside the unit
// circle iff each reflection coefficient of the recursion has magnitude < 1.
bool denominator_stable(const double* a, int length) {
  double current[kLearningMaxQLength];
  for (int i = 0; i < length; ++i) current[i] = a[i] / a[0];
  for (int order = length - 1; order >= 1; --order) {
    const double k = current[order];
    if (!(std::fabs(k) < 1.0)) return false;
    double next[kLearningMaxQLength];
    const double scale = 1.0 - k * k;
    for (int i = 0; i < order; ++i) next[i] = (current[i] - k * current[order - i]) / scale;
    for (int i = 0; i < order; ++i) current[i] = next[i];
  }
  return true;
}

// Whole-sample mirror reflection of index i onto 0..n-1 (period 2n-2), as the mirrored frame.
int reflect(long i, int n) {
  const long period = 2L * n - 2;
  long m = i % period;
  if (m < 0) m += period;
  return static_cast<int>(m <= n - 1 ? m : period - m);
}

}  // namespace

double LearningBuffer::kNaN() { return std::numeric_limits<double>::quiet_NaN(); }

const char* LearningBuffer::check(const LearningBufferConfig& c) {
  if (c.samples < 2 || c.samples > kLearningMaxSamples) {
    return "samples (the frame's length) must lie in 2..20000 (kLearningMaxSamples): a longer "
           "frame does not fit the buffer";
  }
  if (!c.learning_taps) return "learning_taps (L's FIR taps) is NULL";
  if (c.learning_tap_count < 1 || c.learning_tap_count > 2 * c.samples - 2) {
    return "learning_tap_count must lie in 1..2*samples-2 (the mirrored frame's length)";
  }
  if (c.learning_advance < 0 || c.learning_advance >= c.learning_tap_count) {
    return "learning_advance must lie in 0..learning_tap_count-1";
  }
  if (!all_finite(c.learning_taps, c.learning_tap_count)) {
    return "learning_taps holds a value that is not finite";
  }
  if (c.q_length < 0 || c.q_length > kLearningMaxQLength) {
    return "q_length must be 0 (no Q) or lie in 1..9 (order 0..8)";
  }
  if (c.q_length > 0) {
    if (!c.q_numerator || !c.q_denominator) return "q_numerator or q_denominator is NULL";
    if (!all_finite(c.q_numerator, c.q_length) || !all_finite(c.q_denominator, c.q_length)) {
      return "q_numerator or q_denominator holds a value that is not finite";
    }
    if (c.q_denominator[0] == 0.0) return "q_denominator[0] must not be 0";
    bool numerator_zero = true;
    for (int i = 0; i < c.q_length; ++i) numerator_zero = numerator_zero && c.q_numerator[i] == 0;
    if (numerator_zero) return "q_numerator is all zeros: Q would erase the reference";
    if (!denominator_stable(c.q_denominator, c.q_length)) {
      return "q_denominator is unstable: a root lies on or outside the unit circle";
    }
    if (c.samples <= 3 * c.q_length) {
      return "samples must exceed Q's pad 3*q_length (filtfilt's default padlen)";
    }
  }
  if (c.window_first < 0 || c.window_count < 0 || c.window_first + c.window_count > c.samples) {
    return "window_first and window_count must lie in the frame: 0 <= first, 0 <= count, "
           "first + count <= samples (count 0: the whole frame)";
  }
  return "";
}

const char* LearningBuffer::configure(const LearningBufferConfig& c) {
  const char* problem = check(c);
  if (problem[0] != '\0') return problem;
  samples_ = c.samples;
  tap_count_ = c.learning_tap_count;
  advance_ = c.learning_advance;
  for (int i = 0; i < tap_count_; ++i) reversed_taps_[i] = c.learning_taps[tap_count_ - 1 - i];
  q_length_ = c.q_length;
  if (q_length_ > 0) {
    const double a0 = c.q_denominator[0];
    for (int i = 0; i < q_length_; ++i) {
      q_b_[i] = c.q_numerator[i] / a0;
      q_a_[i] = c.q_denominator[i] / a0;
    }
    // lfilter_zi: solve (I - companion(a)^T) zi = b[1:] - a[1:] b[0] (order n = length - 1),
    // Gaussian elimination with partial pivoting on n <= 8 unknowns.
    const int n = q_length_ - 1;
    double m[kLearningMaxQLength][kLearningMaxQLength + 1] = {};
    for (int i = 0; i < n; ++i) {
      m[i][i] = 1.0;
      m[i][0] += q_a_[i + 1];
      if (i + 1 < n) m[i][i + 1] = -1.0;
      m[i][n] = q_b_[i + 1] - q_a_[i + 1] * q_b_[0];
    }
    for (int col = 0; col < n; ++col) {
      int pivot = col;
      for (int r = col + 1; r < n; ++r) {
        if (std::fabs(m[r][col]) > std::fabs(m[pivot][col])) pivot = r;
      }
      for (int k = 0; k <= n; ++k) {
        const double t = m[col][k];
        m[col][k] = m[pivot][k];
        m[pivot][k] = t;
      }
      for (int r = col + 1; r < n; ++r) {
        const double f = m[r][col] / m[col][col];
        for (int k = col; k <= n; ++k) m[r][k] -= f * m[col][k];
      }
    }
    for (int i = n - 1; i >= 0; --i) {
      double s = m[i][n];
      for (int k = i + 1; k < n; ++k) s -= m[i][k] * q_zi_[k];
      q_zi_[i] = s / m[i][i];
    }
  }
  window_first_ = c.window_count == 0 ? 0 : c.window_first;
  window_count_ = c.window_count == 0 ? c.samples : c.window_count;
  for (auto& reference : references_) {
    for (int k = 0; k < samples_; ++k) reference[k] = 0.0;
  }
  active_ = 0;
  open_ = 0;
  next_sample_ = 0;
  closed_valid_ = false;
  ++generation_;
  pending_ready_.store(false, std::memory_order_release);
  return "";
}

const char* LearningBuffer::load_reference(const double* values, int count) {
  if (samples_ == 0) return "load_reference: the buffer is not configured";
  if (!values) return "load_reference: the reference is NULL";
  if (count != samples_) return "load_reference: the reference's length is not the frame's";
  if (!all_finite(values, count)) {
    return "load_reference: the reference holds a value that is not finite";
  }
  if (updating_.load(std::memory_order_acquire)) {
    return "load_reference: an update is running; load between updates";
  }
  for (int k = 0; k < count; ++k) references_[active_][k] = values[k];
  pending_ready_.store(false, std::memory_order_release);
  closed_valid_ = false;
  next_sample_ = 0;
  ++generation_;
  return "";
}

bool LearningBuffer::begin_frame() {
  next_sample_ = 0;
  if (!pending_ready_.load(std::memory_order_acquire)) return false;
  active_ = 1 - active_;
  ++generation_;
  pending_ready_.store(false, std::memory_order_release);
  return true;
}

const char* LearningBuffer::record(int k, double error) {
  if (k != next_sample_) {
    return "record: samples must be recorded in order, each once (0..samples-1 after "
           "begin_frame)";
  }
  if (!std::isfinite(error)) return "record: the error is not finite";
  errors_[open_][k] = error;
  ++next_sample_;
  return "";
}

const char* LearningBuffer::end_frame(FrameError* error) {
  if (samples_ == 0) return "end_frame: the buffer is not configured";
  if (next_sample_ != samples_) {
    return "end_frame: the frame's record is incomplete (fewer than samples recorded)";
  }
  if (updating_.load(std::memory_order_acquire)) {
    return "end_frame: the previous update is still reading the closed record";
  }
  open_ = 1 - open_;
  closed_valid_ = true;
  closed_generation_ = generation_;
  next_sample_ = 0;
  const double* closed = errors_[1 - open_];
  double peak = 0.0, squares = 0.0;
  for (int k = window_first_; k < window_first_ + window_count_; ++k) {
    peak = std::fmax(peak, std::fabs(closed[k]));
    squares += closed[k] * closed[k];
  }
  if (error) *error = FrameError{peak, std::sqrt(squares / window_count_), window_count_};
  return "";
}

void LearningBuffer::filter_pass(double* x, int count) const {
  // scipy.signal.lfilter's direct form II transposed, from the state zi * x[0].
  const int n = q_length_ - 1;
  double z[kLearningMaxQLength];
  const double x0 = x[0];
  for (int i = 0; i < n; ++i) z[i] = q_zi_[i] * x0;
  for (int t = 0; t < count; ++t) {
    const double xt = x[t];
    const double yt = z[0] + q_b_[0] * xt;
    for (int i = 0; i + 1 < n; ++i) z[i] = z[i + 1] + xt * q_b_[i + 1] - yt * q_a_[i + 1];
    if (n > 0) z[n - 1] = xt * q_b_[n] - yt * q_a_[n];
    x[t] = yt;
  }
}

const char* LearningBuffer::update() {
  if (samples_ == 0) return "update: the buffer is not configured";
  if (!closed_valid_) return "update: no closed frame (end_frame first)";
  if (closed_generation_ != generation_) {
    return "update: the closed frame ran an older reference than the active one";
  }
  if (pending_ready_.load(std::memory_order_acquire)) {
    return "update: an update is already pending (begin_frame takes it)";
  }
  bool idle = false;
  if (!updating_.compare_exchange_strong(idle, true, std::memory_order_acq_rel)) {
    return "update: another update is running";
  }
  const int n = samples_;
  const double* reference = references_[active_];
  const double* error = errors_[1 - open_];
  // extended_[m] = e[reflect(m - (count - 1 - advance))]: then (L e)[n] is the forward dot
  // product of the reversed taps with extended_[n .. n + count - 1].
  const int behind = tap_count_ - 1 - advance_;
  const int span = n + tap_count_ - 1;
  for (int m = 0; m < span; ++m) extended_[m] = error[reflect(m - behind, n)];
  const int pad = q_pad();
  double* sum = padded_ + pad;
  for (int t = 0; t < n; ++t) {
    double learned = 0.0;
    const double* window = extended_ + t;
    for (int j = 0; j < tap_count_; ++j) learned += reversed_taps_[j] * window[j];
    sum[t] = reference[t] + learned;
  }
  double* pending = references_[1 - active_];
  if (q_length_ == 0) {
    for (int t = 0; t < n; ++t) pending[t] = sum[t];
  } else {
    // filtfilt(b, a, x, padtype="even", padlen=3*length): mirror pad, forward, backward.
    for (int i = 0; i < pad; ++i) {
      padded_[i] = sum[pad - i];
      padded_[pad + n + i] = sum[n - 2 - i];
    }
    const int total = n + 2 * pad;
    filter_pass(padded_, total);
    for (int i = 0, j = total - 1; i < j; ++i, --j) {
      const double t = padded_[i];
      padded_[i] = padded_[j];
      padded_[j] = t;
    }
    filter_pass(padded_, total);
    for (int t = 0; t < n; ++t) pending[t] = padded_[total - 1 - pad - t];
  }
  updating_.store(false, std::memory_order_release);
  pending_ready_.store(true, std::memory_order_release);
  return "";
}

}  // namespace phrod
