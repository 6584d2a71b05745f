#include "integrators/klu_factorization.hpp"

#include <type_traits>

namespace phrod::internal {

namespace {

// Below this estimate (min |u_ii| / max |u_ii|) the previous pivot order is abandoned.
constexpr double kRefactorConditionLimit = 1e-12;

template <typename Scalar>
constexpr bool is_complex() {
  return !std::is_same<Scalar, double>::value;
}

}  // namespace

template <typename Scalar>
KluFactorization<Scalar>::KluFactorization() {
  klu_defaults(&common_);
  // The matrices arrive equilibrated by the integrator's error weights: KLU's own row scaling
  // (and its input check) would only cost time.
  common_.scale = -1;
}

template <typename Scalar>
KluFactorization<Scalar>::~KluFactorization() {
  free_numeric();
  if (symbolic_ != nullptr) klu_free_symbolic(&symbolic_, &common_);
}

template <typename Scalar>
void KluFactorization<Scalar>::free_numeric() {
  if (numeric_ == nullptr) return;
  if constexpr (is_complex<Scalar>()) {
    klu_z_free_numeric(&numeric_, &common_);
  } else {
    klu_free_numeric(&numeric_, &common_);
  }
  numeric_ = nullptr;
}

template <typename Scalar>
bool KluFactorization<Scalar>::factor(Eigen::SparseMatrix<Scalar>& matrix) {
  int* columns = matrix.outerIndexPtr();
  int* rows = matrix.innerIndexPtr();
  double* values = reinterpret_cast<double*>(matrix.valuePtr());  // interleaved if complex
  if (symbolic_ == nullptr) {
    n_ = static_cast<int>(matrix.rows());
    symbolic_ = klu_analyze(n_, columns, rows, &common_);
    if (symbolic_ == nullptr) return false;
  }
  if (numeric_ != nullptr) {
    int ok;
    if constexpr (is_complex<Scalar>()) {
      ok = klu_z_refactor(columns, rows, values, symbolic_, numeric_, &common_) &&
           klu_z_rcond(symbolic_, numeric_, &common_);
    } else {
      ok = klu_refactor(columns, rows, values, symbolic_, numeric_, &common_) &&
           klu_rcond(symbolic_, numeric_, &common_);
    }
    if (ok && common_.rcond > kRefactorConditionLimit) {
      ++refactorisations;
      return true;
    }
    free_numeric();
  }
  if constexpr (is_complex<Scalar>()) {
    numeric_ = klu_z_factor(columns, rows, values, symbolic_, &common_);
  } else {
    numeric_ = klu_factor(columns, rows, values, symbolic_, &common_);
  }
  ++factorisations;
  return numeric_ != nullptr && common_.status == KLU_OK;
}

template <typename Scalar>
void KluFactorization<Scalar>::solve(Scalar* values) {
  double* data = reinterpret_cast<double*>(values);  // interleaved if complex
  if constexpr (is_complex<Scalar>()) {
    klu_z_solve(symbolic_, numeric_, n_, 1, data, &common_);
  } else {
    klu_solve(symbolic_, numeric_, n_, 1, data, &common_);
  }
}

template class KluFactorization<double>;
template class KluFactorization<std::complex<double>>;

}  // namespace phrod::internal
