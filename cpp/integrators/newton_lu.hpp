#pragma once
// Internal (not installed): the LU of an integrator's Newton matrix (Radau IIA, implicit
// midpoint), banded or KLU by the rule of LinearSolverKind (integrator.hpp): kBand the band,
// kKlu KLU, kAuto the band when the pattern's band is narrow (band_is_preferable), else the
// band with a dense border when the last few states are all that widen it (the closed loop:
// bordered_band_factorization.hpp), else KLU.

#include <Eigen/Sparse>
#include <complex>
#include <memory>

#include "integrators/band_factorization.hpp"
#include "integrators/bordered_band_factorization.hpp"
#include "integrators/klu_factorization.hpp"
#include "phrod/integrators/integrator.hpp"

namespace phrod::internal {

template <typename Scalar>  // double or std::complex<double>
class NewtonLu {
 public:
  /// `pattern`: the compressed pattern of every matrix factor() will get.
  NewtonLu(const Eigen::SparseMatrix<double>& pattern, LinearSolverKind kind) {
    if (kind == LinearSolverKind::kKlu) return;
    const BandProfile profile = best_band_profile(pattern);
    if (kind == LinearSolverKind::kBand || band_is_preferable(profile, pattern.nonZeros())) {
      band_ = std::make_unique<BandFactorization<Scalar>>(pattern, profile);
      return;
    }
    const int border = bordered_band_border(pattern);
    if (border > 0)
      bordered_ = std::make_unique<BorderedBandFactorization<Scalar>>(pattern, border);
  }

  /// Factorises `matrix` (the pattern given at construction); false if singular.
  bool factor(Eigen::SparseMatrix<Scalar>& matrix) {
    if (band_) return band_->factor(matrix);
    if (bordered_) return bordered_->factor(matrix);
    return klu_.factor(matrix);
  }
  /// Solves A x = b in place (`values`: b on entry, x on return).
  void solve(Scalar* values) {
    if (band_) {
      band_->solve(values);
    } else if (bordered_) {
      bordered_->solve(values);
    } else {
      klu_.solve(values);
    }
  }
  /// The banded LU, or null when KLU or the bordered band is in use (for solve_pair).
  BandFactorization<Scalar>* band() { return band_.get(); }
  /// The bordered banded LU, or null.
  BorderedBandFactorization<Scalar>* bordered() { return bordered_.get(); }

 private:
  std::unique_ptr<BandFactorization<Scalar>> band_;
  std::unique_ptr<BorderedBandFactorization<Scalar>> bordered_;
  KluFactorization<Scalar> klu_;
};

/// The real and the complex Newton systems of Radau IIA solved together: interleaved when both
/// are banded (solve_pair of band_factorization.hpp), one after the other otherwise.
inline void solve_pair(NewtonLu<double>& real_lu, double* real_values,
                       NewtonLu<std::complex<double>>& complex_lu,
                       std::complex<double>* complex_values) {
  if (real_lu.band() != nullptr && complex_lu.band() != nullptr) {
    solve_pair(*real_lu.band(), real_values, *complex_lu.band(), complex_values);
  } else if (real_lu.bordered() != nullptr && complex_lu.bordered() != nullptr) {
    // The two cores' banded solves interleaved, each border eliminated after.
    real_lu.bordered()->begin_solve(real_values);
    complex_lu.bordered()->begin_solve(complex_values);
    solve_pair(real_lu.bordered()->core(), real_values, complex_lu.bordered()->core(),
               complex_values);
    real_lu.bordered()->finish_solve(real_values);
    complex_lu.bordered()->finish_solve(complex_values);
  } else {
    real_lu.solve(real_values);
    complex_lu.solve(complex_values);
  }
}

}  // namespace phrod::internal
