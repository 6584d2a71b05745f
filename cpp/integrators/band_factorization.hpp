#pragma once
// Internal (not installed): a banded LU with threshold partial pivoting (the column algorithm of
// LAPACK's xGBTF2/xGBTRS, written here from its description in Golub & Van Loan, §4.3.5), real
// or complex, for Newton matrices whose pattern has a narrow band after a symmetric reordering.
//
// Why: the rod's Jacobian is block-tridiagonal on its grid (12 states per grid index) and its
// Newton matrices are small (12 n). KLU spends ~10 instructions per factor entry on index
// chasing; on a band the factors are dense columns, the inner loops have a fixed length (the
// band width padded to a multiple of 4, a compile-time constant) and vectorise.
//
// Pivoting: the diagonal is kept unless it is below pivot_threshold (1e-3) of its column's
// largest candidate, which bounds the multipliers by 1e3. Plain partial pivoting interchanges
// ~60 % of the rows of the rod's Newton matrices (their off-diagonal wave terms ~ c/h exceed
// the shift gamma/h) and so doubles U's band; with the threshold, 1 interchange in 198
// factorisations of the fibre release, the same Newton iterations. Why elimination on the
// diagonal is safe there: the shifted matrices sI - (J - R) Q (Re s > 0, Q the Hessian, diagonal
// for sections with diagonal stiffness and inertia) are similar by the diagonal Q^(1/2) to
// sI - Q^(1/2) (J - R) Q^(1/2), whose Hermitian part Re(s) I + Q^(1/2) R Q^(1/2) is positive
// definite: its pivots without interchanges never vanish, and a diagonal similarity (and the
// integrator's equilibration) leaves the pivots unchanged.
//
// The band is found once from the pattern: the natural order, or the reverse Cuthill-McKee order
// of the symmetrised pattern, whichever needs fewer factorisation flops (the rod: kl = ku = 11
// by RCM, 11 and 17 in the natural interleaved order).

#include <Eigen/Sparse>
#include <complex>
#include <type_traits>
#include <vector>

namespace phrod::internal {

/// A symmetric reordering and the bandwidths it gives.
struct BandProfile {
  std::vector<int> order;  ///< order[new index] = old index.
  int lower = 0;           ///< kl: entries (i, j) of the reordered matrix have i - j <= kl.
  int upper = 0;           ///< ku: j - i <= ku.
  /// n kl (kl + ku): the multiply-adds of the factorisation with pivoting (an upper bound).
  double factor_cost() const;
  /// n (2 kl + ku + 1): entries of the band storage with room for pivoting fill.
  double storage() const;
};

/// Bandwidths of `pattern` in the order `order` (order[new] = old).
BandProfile band_profile_of(const Eigen::SparseMatrix<double>& pattern, std::vector<int> order);
/// The natural order or reverse Cuthill-McKee, whichever has the smaller factor_cost().
BandProfile best_band_profile(const Eigen::SparseMatrix<double>& pattern);
/// The rule of LinearSolverKind::kAuto: the band when its storage is at most 4 times the
/// pattern's nonzeros (the rod: 2.3x; a pattern with a dense row or column, as the closed
/// loop's tube and observer states make, has a band of the matrix size: n / 10 or more).
bool band_is_preferable(const BandProfile& profile, long nonzeros);

template <typename Scalar>
class BandFactorization;

/// real_lu.solve(real_values) and complex_lu.solve(complex_values) at once, interleaved (the
/// Newton iteration of Radau IIA solves one real and one complex system with the same band).
/// Factorisations of different shapes fall back to the two solves one after the other.
void solve_pair(BandFactorization<double>& real_lu, double* real_values,
                BandFactorization<std::complex<double>>& complex_lu,
                std::complex<double>* complex_values);

template <typename Scalar>  // double or std::complex<double>
class BandFactorization {
 public:
  /// Prepares the band storage for matrices with the (compressed) pattern `pattern`, reordered
  /// by `profile`.
  BandFactorization(const Eigen::SparseMatrix<double>& pattern, const BandProfile& profile);
  BandFactorization(const BandFactorization&) = delete;  // holds pointers into its own storage
  BandFactorization& operator=(const BandFactorization&) = delete;

  /// Factorises `matrix` (the pattern given at construction, compressed); false if a pivot is
  /// exactly zero (singular matrix).
  bool factor(const Eigen::SparseMatrix<Scalar>& matrix);
  /// Solves A x = b in place (`values` holds b on entry and x on return, n entries).
  void solve(Scalar* values);

  int size() const { return n_; }
  const BandProfile& profile() const { return profile_; }
  long factorisations = 0;
  long interchanges = 0;
  /// Threshold partial pivoting: the diagonal is kept as the pivot unless it is smaller than
  /// this fraction of the largest candidate in its column (1: partial pivoting).
  double pivot_threshold = 1e-3;

 private:
  friend void solve_pair(BandFactorization<double>&, double*,
                         BandFactorization<std::complex<double>>&, std::complex<double>*);
  static constexpr bool kComplex = !std::is_same<Scalar, double>::value;
  // Storage index of entry (row, col) of the band.
  int slot(int row, int col) const { return diagonal_ + row - col + col * leading_; }
  // The steps of solve() (and of solve_pair, which interleaves two of them): the right-hand
  // side into the padded work vector in the profile's order, one column of the forward and of
  // the backward substitution (W: the kernels' compile-time width, 0 for a run-time one), and
  // the solution back in the caller's order.
  void load(const Scalar* values);
  template <int W>
  void forward_column(int j);
  template <int W>
  void backward_column(int j);
  void store(Scalar* values);

  BandProfile profile_;
  int n_ = 0, kl_ = 0, ku_ = 0;
  // Widths padded to multiples of 4: of L, of U without and with interchanges, and the one
  // the last factorisation needs in the solves.
  int lower_width_ = 0, upper_width_ = 0, pivoted_upper_width_ = 0, solve_upper_width_ = 0;
  int diagonal_ = 0;        // row of the diagonal in the band storage: pivoted_upper_width_
  int leading_ = 0;         // pivoted_upper_width_ + lower_width_ + 1
  std::vector<int> slot_;   // band storage index of each value of the sparse pattern
  std::vector<int> pivot_;  // row interchanged with row j at step j
  // Complex values are stored split (real and imaginary arrays) so that the inner loops are
  // plain real arithmetic the compiler vectorises (std::complex products are not).
  std::vector<double> real_, imag_, inverse_real_, inverse_imag_, work_real_, work_imag_;
  // x_i of the solves: work_*[pivoted_upper_width_ + i] (the padding around stays zero).
  double* x_real_ = nullptr;
  double* x_imag_ = nullptr;
};

}  // namespace phrod::internal
