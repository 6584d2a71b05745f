#include "integrators/band_factorization.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <type_traits>

namespace phrod::internal {

#if defined(__GNUC__)
#define PHROD_BAND_INLINE inline __attribute__((always_inline))
#else
#define PHROD_BAND_INLINE inline
#endif

namespace {

using Adjacency = std::vector<std::vector<int>>;

// The symmetrised off-diagonal pattern as adjacency lists.
Adjacency adjacency_of(const Eigen::SparseMatrix<double>& pattern) {
  const int n = static_cast<int>(pattern.cols());
  Adjacency neighbours(n);
  for (int col = 0; col < n; ++col) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(pattern, col); it; ++it) {
      const int row = static_cast<int>(it.row());
      if (row == col) continue;
      neighbours[row].push_back(col);
      neighbours[col].push_back(row);
    }
  }
  for (auto& list : neighbours) {
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
  }
  return neighbours;
}

// Breadth-first levels from `root` over the unplaced nodes; returns the last level and the
// depth. `mark` is scratch (reset on return).
int bfs_depth(const Adjacency& neighbours, const std::vector<char>& placed, int root,
              std::vector<int>& mark, std::vector<int>& last_level) {
  std::vector<int> level{root}, next;
  std::vector<int> touched{root};
  mark[root] = 1;
  int depth = 0;
  while (true) {
    next.clear();
    for (int node : level) {
      for (int other : neighbours[node]) {
        if (placed[other] || mark[other]) continue;
        mark[other] = 1;
        touched.push_back(other);
        next.push_back(other);
      }
    }
    if (next.empty()) break;
    level.swap(next);
    ++depth;
  }
  last_level = level;
  for (int node : touched) mark[node] = 0;
  return depth;
}

// Reverse Cuthill-McKee (George & Liu): each connected component from a pseudo-peripheral
// node, neighbours visited in increasing degree, the whole order reversed.
std::vector<int> reverse_cuthill_mckee(const Adjacency& neighbours) {
  const int n = static_cast<int>(neighbours.size());
  std::vector<char> placed(n, 0);
  std::vector<int> mark(n, 0), order, last_level, candidates;
  order.reserve(n);
  auto degree = [&](int node) { return neighbours[node].size(); };
  for (int seed = 0; seed < n; ++seed) {
    if (placed[seed]) continue;
    // Pseudo-peripheral root: restart from a minimum-degree node of the deepest level while
    // that makes the level structure deeper.
    int root = seed;
    int depth = bfs_depth(neighbours, placed, root, mark, last_level);
    while (true) {
      const int candidate = *std::min_element(last_level.begin(), last_level.end(),
                                              [&](int a, int b) { return degree(a) < degree(b); });
      const int candidate_depth = bfs_depth(neighbours, placed, candidate, mark, last_level);
      if (candidate_depth <= depth) break;
      root = candidate;
      depth = candidate_depth;
    }
    std::size_t head = order.size();
    order.push_back(root);
    placed[root] = 1;
    while (head < order.size()) {
      const int node = order[head++];
      candidates.clear();
      for (int other : neighbours[node]) {
        if (!placed[other]) {
          placed[other] = 1;
          candidates.push_back(other);
        }
      }
      std::stable_sort(candidates.begin(), candidates.end(),
                       [&](int a, int b) { return degree(a) < degree(b); });
      order.insert(order.end(), candidates.begin(), candidates.end());
    }
  }
  std::reverse(order.begin(), order.end());
  return order;
}

// The inner loops: y -= a s over a column segment of `width` entries, a compile-time constant
// W (the padded band width) when W > 0 so the compiler unrolls and vectorises them; the
// padding entries are zeros.
template <int W>
PHROD_BAND_INLINE void update_real(double* __restrict y, const double* __restrict a, double s,
                                   int width) {
  const int length = W > 0 ? W : width;
#pragma GCC ivdep
  for (int i = 0; i < length; ++i) y[i] -= a[i] * s;
}

template <int W>
PHROD_BAND_INLINE void update_complex(double* __restrict y_re, double* __restrict y_im,
                                      const double* __restrict a_re, const double* __restrict a_im,
                                      double s_re, double s_im, int width) {
  const int length = W > 0 ? W : width;
#pragma GCC ivdep
  for (int i = 0; i < length; ++i) {
    y_re[i] -= a_re[i] * s_re - a_im[i] * s_im;
    y_im[i] -= a_re[i] * s_im + a_im[i] * s_re;
  }
}

// Calls body(std::integral_constant<int, W>) for the kernel width W = width (a multiple of 4
// up to 32), or body(std::integral_constant<int, 0>) for a run-time width.
template <typename Body>
void with_width(int width, Body&& body) {
  switch (width) {
    case 4:
      body(std::integral_constant<int, 4>());
      break;
    case 8:
      body(std::integral_constant<int, 8>());
      break;
    case 12:
      body(std::integral_constant<int, 12>());
      break;
    case 16:
      body(std::integral_constant<int, 16>());
      break;
    case 20:
      body(std::integral_constant<int, 20>());
      break;
    case 24:
      body(std::integral_constant<int, 24>());
      break;
    case 28:
      body(std::integral_constant<int, 28>());
      break;
    case 32:
      body(std::integral_constant<int, 32>());
      break;
    default:
      body(std::integral_constant<int, 0>());
      break;
  }
}

int padded_width(int width) { return std::max(4, (width + 3) / 4 * 4); }

// position[old index] = new index, for order[new] = old.
std::vector<int> positions_of(const std::vector<int>& order) {
  std::vector<int> position(order.size());
  for (std::size_t index = 0; index < order.size(); ++index) {
    position[static_cast<std::size_t>(order[index])] = static_cast<int>(index);
  }
  return position;
}

}  // namespace

double BandProfile::factor_cost() const {
  return static_cast<double>(order.size()) * lower * static_cast<double>(lower + upper);
}

double BandProfile::storage() const {
  return static_cast<double>(order.size()) * (2.0 * lower + upper + 1.0);
}

BandProfile band_profile_of(const Eigen::SparseMatrix<double>& pattern, std::vector<int> order) {
  const int n = static_cast<int>(pattern.cols());
  if (static_cast<int>(order.size()) != n) {
    throw std::invalid_argument("band_profile_of: the order has " + std::to_string(order.size()) +
                                " entries for a matrix of size " + std::to_string(n));
  }
  const std::vector<int> position = positions_of(order);
  BandProfile profile;
  for (int col = 0; col < n; ++col) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(pattern, col); it; ++it) {
      const int row = position[it.row()];
      const int column = position[col];
      profile.lower = std::max(profile.lower, row - column);
      profile.upper = std::max(profile.upper, column - row);
    }
  }
  profile.order = std::move(order);
  return profile;
}

BandProfile best_band_profile(const Eigen::SparseMatrix<double>& pattern) {
  const int n = static_cast<int>(pattern.cols());
  std::vector<int> natural(n);
  std::iota(natural.begin(), natural.end(), 0);
  BandProfile best = band_profile_of(pattern, std::move(natural));
  BandProfile rcm = band_profile_of(pattern, reverse_cuthill_mckee(adjacency_of(pattern)));
  if (rcm.factor_cost() < best.factor_cost()) best = std::move(rcm);
  return best;
}

bool band_is_preferable(const BandProfile& profile, long nonzeros) {
  constexpr double kStorageLimit = 4.0;
  return profile.storage() <= kStorageLimit * static_cast<double>(nonzeros);
}

template <typename Scalar>
BandFactorization<Scalar>::BandFactorization(const Eigen::SparseMatrix<double>& pattern,
                                             const BandProfile& profile)
    : profile_(profile) {
  n_ = static_cast<int>(pattern.cols());
  if (static_cast<int>(profile.order.size()) != n_ || pattern.rows() != n_) {
    throw std::invalid_argument("BandFactorization: the profile does not fit the pattern");
  }
  kl_ = profile.lower;
  ku_ = profile.upper;
  // Storage: column j holds rows j - pivoted_upper_width_ .. j + lower_width_ (the diagonal at
  // offset pivoted_upper_width_), the widths padded to the kernels' multiples of 4; the rows
  // outside the matrix (above row 0, below row n - 1) are zeros the loops run over.
  lower_width_ = padded_width(kl_);
  upper_width_ = padded_width(ku_);
  pivoted_upper_width_ = padded_width(kl_ + ku_);
  diagonal_ = pivoted_upper_width_;
  leading_ = pivoted_upper_width_ + lower_width_ + 1;
  const std::vector<int> position = positions_of(profile.order);
  slot_.resize(pattern.nonZeros());
  for (int col = 0; col < n_; ++col) {
    for (int p = pattern.outerIndexPtr()[col]; p < pattern.outerIndexPtr()[col + 1]; ++p) {
      const int row = position[pattern.innerIndexPtr()[p]];
      const int column = position[col];
      if (row - column > kl_ || column - row > ku_) {
        throw std::invalid_argument("BandFactorization: an entry lies outside the profile's band");
      }
      slot_[p] = slot(row, column);
    }
  }
  const std::size_t storage = static_cast<std::size_t>(n_) * leading_;
  pivot_.assign(n_, 0);
  real_.assign(storage, 0.0);
  inverse_real_.assign(n_, 0.0);
  // The solution vector with room for the padded rows: pivoted_upper_width_ before row 0,
  // lower_width_ after row n - 1.
  work_real_.assign(n_ + pivoted_upper_width_ + lower_width_, 0.0);
  x_real_ = work_real_.data() + pivoted_upper_width_;
  if (kComplex) {
    imag_.assign(storage, 0.0);
    inverse_imag_.assign(n_, 0.0);
    work_imag_.assign(work_real_.size(), 0.0);
    x_imag_ = work_imag_.data() + pivoted_upper_width_;
  }
}

template <typename Scalar>
bool BandFactorization<Scalar>::factor(const Eigen::SparseMatrix<Scalar>& matrix) {
  std::fill(real_.begin(), real_.end(), 0.0);
  if constexpr (kComplex) std::fill(imag_.begin(), imag_.end(), 0.0);
  const Scalar* values = matrix.valuePtr();
  for (std::size_t p = 0; p < slot_.size(); ++p) {
    if constexpr (kComplex) {
      real_[slot_[p]] = values[p].real();
      imag_[slot_[p]] = values[p].imag();
    } else {
      real_[slot_[p]] = values[p];
    }
  }
  ++factorisations;
  double* __restrict re = real_.data();
  double* __restrict im = kComplex ? imag_.data() : nullptr;
  // Column-oriented elimination with threshold partial pivoting. A row interchange at step j
  // widens the upper band to at most kl + ku; `last_column` is the last column the
  // interchanges so far have reached.
  int last_column = std::min(ku_, n_ - 1);
  bool interchanged = false;
  bool ok = true;
  with_width(lower_width_, [&](auto width_constant) {
    constexpr int W = decltype(width_constant)::value;
    for (int j = 0; j < n_; ++j) {
      const int below = std::min(kl_, n_ - 1 - j);
      const int diagonal = slot(j, j);
      int pivot_offset = 0;
      double largest = 0.0;
      for (int r = 0; r <= below; ++r) {
        const double candidate =
            std::abs(re[diagonal + r]) + (kComplex ? std::abs(im[diagonal + r]) : 0.0);
        if (candidate > largest) {
          largest = candidate;
          pivot_offset = r;
        }
      }
      if (!(largest > 0.0) || !std::isfinite(largest)) {
        ok = false;
        return;
      }
      // Keep the diagonal unless it is below pivot_threshold of the largest candidate: without
      // interchanges U stays inside the original upper band.
      const double diagonal_magnitude =
          std::abs(re[diagonal]) + (kComplex ? std::abs(im[diagonal]) : 0.0);
      if (diagonal_magnitude >= pivot_threshold * largest) pivot_offset = 0;
      pivot_[j] = j + pivot_offset;
      if (pivot_offset != 0) {
        ++interchanges;
        interchanged = true;
        last_column = std::max(last_column, std::min(j + ku_ + pivot_offset, n_ - 1));
        for (int col = j; col <= last_column; ++col) {
          const int a = slot(j, col), b = slot(j + pivot_offset, col);
          std::swap(re[a], re[b]);
          if constexpr (kComplex) std::swap(im[a], im[b]);
        }
      } else {
        last_column = std::max(last_column, std::min(j + ku_, n_ - 1));
      }
      // 1 / pivot, kept for the solves; the multipliers l = column / pivot.
      double inverse_re, inverse_im = 0.0;
      if constexpr (kComplex) {
        const double denominator = re[diagonal] * re[diagonal] + im[diagonal] * im[diagonal];
        inverse_re = re[diagonal] / denominator;
        inverse_im = -im[diagonal] / denominator;
        inverse_imag_[j] = inverse_im;
      } else {
        inverse_re = 1.0 / re[diagonal];
      }
      inverse_real_[j] = inverse_re;
      if (below == 0) continue;
      double* __restrict multiplier_re = re + diagonal + 1;
      double* __restrict multiplier_im = kComplex ? im + diagonal + 1 : nullptr;
      for (int r = 0; r < below; ++r) {
        if constexpr (kComplex) {
          const double a = multiplier_re[r], b = multiplier_im[r];
          multiplier_re[r] = a * inverse_re - b * inverse_im;
          multiplier_im[r] = a * inverse_im + b * inverse_re;
        } else {
          multiplier_re[r] *= inverse_re;
        }
      }
      // Rank-one update of the rows below j in the columns the band (and the interchanges)
      // reach; the padded rows below n - 1 have zero multipliers.
      for (int col = j + 1; col <= last_column; ++col) {
        const int pivot_row = slot(j, col);
        const double value_re = re[pivot_row];
        if constexpr (kComplex) {
          const double value_im = im[pivot_row];
          if (value_re == 0.0 && value_im == 0.0) continue;
          update_complex<W>(re + pivot_row + 1, im + pivot_row + 1, multiplier_re, multiplier_im,
                            value_re, value_im, below);
        } else {
          if (value_re == 0.0) continue;
          update_real<W>(re + pivot_row + 1, multiplier_re, value_re, below);
        }
      }
    }
  });
  solve_upper_width_ = interchanged ? pivoted_upper_width_ : upper_width_;
  return ok;
}

template <typename Scalar>
void BandFactorization<Scalar>::load(const Scalar* values) {
  const std::vector<int>& order = profile_.order;
  for (int i = 0; i < n_; ++i) {
    if constexpr (kComplex) {
      x_real_[i] = values[order[i]].real();
      x_imag_[i] = values[order[i]].imag();
    } else {
      x_real_[i] = values[order[i]];
    }
  }
}

template <typename Scalar>
void BandFactorization<Scalar>::store(Scalar* values) {
  const std::vector<int>& order = profile_.order;
  for (int i = 0; i < n_; ++i) {
    if constexpr (kComplex) {
      values[order[i]] = Scalar(x_real_[i], x_imag_[i]);
    } else {
      values[order[i]] = x_real_[i];
    }
  }
  // The padded rows must be zero again for the next solve.
  const int front = pivoted_upper_width_;
  std::fill(work_real_.begin(), work_real_.begin() + front, 0.0);
  std::fill(work_real_.begin() + front + n_, work_real_.end(), 0.0);
  if constexpr (kComplex) {
    std::fill(work_imag_.begin(), work_imag_.begin() + front, 0.0);
    std::fill(work_imag_.begin() + front + n_, work_imag_.end(), 0.0);
  }
}

template <typename Scalar>
template <int W>
PHROD_BAND_INLINE void BandFactorization<Scalar>::forward_column(int j) {
  // L y = P b: the interchange of step j, then column j of L (the padded rows below n - 1 have
  // zero multipliers).
  double* __restrict x_re = x_real_;
  const int p = pivot_[j];
  if (p != j) std::swap(x_re[j], x_re[p]);
  const int first = slot(j + 1, j);
  if constexpr (kComplex) {
    double* __restrict x_im = x_imag_;
    if (p != j) std::swap(x_im[j], x_im[p]);
    update_complex<W>(x_re + j + 1, x_im + j + 1, real_.data() + first, imag_.data() + first,
                      x_re[j], x_im[j], lower_width_);
  } else {
    update_real<W>(x_re + j + 1, real_.data() + first, x_re[j], lower_width_);
  }
}

template <typename Scalar>
template <int W>
PHROD_BAND_INLINE void BandFactorization<Scalar>::backward_column(int j) {
  // U x = y: x_j = y_j / u_jj, then column j of U over the upper band this factorisation has.
  double* __restrict x_re = x_real_;
  const int width = W > 0 ? W : solve_upper_width_;
  const int first = slot(j - width, j);
  if constexpr (kComplex) {
    double* __restrict x_im = x_imag_;
    const double a = x_re[j], b = x_im[j];
    const double v_re = a * inverse_real_[j] - b * inverse_imag_[j];
    const double v_im = a * inverse_imag_[j] + b * inverse_real_[j];
    x_re[j] = v_re;
    x_im[j] = v_im;
    update_complex<W>(x_re + j - width, x_im + j - width, real_.data() + first,
                      imag_.data() + first, v_re, v_im, width);
  } else {
    const double v = x_re[j] * inverse_real_[j];
    x_re[j] = v;
    update_real<W>(x_re + j - width, real_.data() + first, v, width);
  }
}

template <typename Scalar>
void BandFactorization<Scalar>::solve(Scalar* values) {
  load(values);
  with_width(lower_width_, [&](auto width_constant) {
    constexpr int W = decltype(width_constant)::value;
    for (int j = 0; j + 1 < n_; ++j) forward_column<W>(j);
  });
  with_width(solve_upper_width_, [&](auto width_constant) {
    constexpr int W = decltype(width_constant)::value;
    for (int j = n_ - 1; j >= 0; --j) backward_column<W>(j);
  });
  store(values);
}

void solve_pair(BandFactorization<double>& real_lu, double* real_values,
                BandFactorization<std::complex<double>>& complex_lu,
                std::complex<double>* complex_values) {
  if (real_lu.n_ != complex_lu.n_ || real_lu.lower_width_ != complex_lu.lower_width_ ||
      real_lu.solve_upper_width_ != complex_lu.solve_upper_width_) {
    real_lu.solve(real_values);
    complex_lu.solve(complex_values);
    return;
  }
  // The two substitutions interleaved column by column: each is a chain of dependent column
  // updates (latency-bound), and the two chains are independent, so the processor overlaps
  // them. Each system's arithmetic is that of its own solve().
  const int n = real_lu.n_;
  real_lu.load(real_values);
  complex_lu.load(complex_values);
  with_width(real_lu.lower_width_, [&](auto width_constant) {
    constexpr int W = decltype(width_constant)::value;
    for (int j = 0; j + 1 < n; ++j) {
      real_lu.forward_column<W>(j);
      complex_lu.forward_column<W>(j);
    }
  });
  with_width(real_lu.solve_upper_width_, [&](auto width_constant) {
    constexpr int W = decltype(width_constant)::value;
    for (int j = n - 1; j >= 0; --j) {
      real_lu.backward_column<W>(j);
      complex_lu.backward_column<W>(j);
    }
  });
  real_lu.store(real_values);
  complex_lu.store(complex_values);
}

template class BandFactorization<double>;
template class BandFactorization<std::complex<double>>;

}  // namespace phrod::internal
