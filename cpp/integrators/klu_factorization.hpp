#pragma once
// Internal (not installed): a sparse LU of fixed pattern by SuiteSparse KLU (the solver behind
// SUNDIALS' KLU module), real or complex, for the Newton matrices of radau_iia.cpp.
//
// The pattern is analysed once (AMD ordering, measured best against COLAMD and the natural
// order on the rod); later factorisations are numeric refactorisations with the old pivot
// order, redone with pivoting when KLU's condition estimate says the old pivots have gone bad.
// (Copying the factors out for hand-written triangular solves was measured: no faster, the
// solves cost ~10 instructions per factor entry either way.)

#include <Eigen/Sparse>
#include <complex>

#include <klu.h>

namespace phrod::internal {

template <typename Scalar>  // double or std::complex<double>
class KluFactorization {
 public:
  KluFactorization();
  ~KluFactorization();
  KluFactorization(const KluFactorization&) = delete;
  KluFactorization& operator=(const KluFactorization&) = delete;

  /// Factorises `matrix` (compressed, the same pattern on every call); false if singular.
  bool factor(Eigen::SparseMatrix<Scalar>& matrix);
  /// Solves A x = b in place (`values` holds b on entry and x on return, n entries).
  void solve(Scalar* values);

  long factorisations = 0;    ///< Full factorisations (with pivoting).
  long refactorisations = 0;  ///< Numeric refactorisations with the old pivots.

 private:
  void free_numeric();

  klu_common common_;
  klu_symbolic* symbolic_ = nullptr;
  klu_numeric* numeric_ = nullptr;
  int n_ = 0;
};

}  // namespace phrod::internal
