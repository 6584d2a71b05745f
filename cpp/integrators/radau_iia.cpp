#include "phrod/integrators/radau_iia.hpp"

#include "integrators/newton_lu.hpp"
#include "phrod/core/interruption.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace phrod {

namespace {

using Complex = std::complex<double>;
using ComplexSparse = Eigen::SparseMatrix<Complex>;

/// The 3-stage Radau IIA tableau and the real Schur-like form of A^-1 = T Lambda T^-1 with
/// Lambda = [[gamma, 0, 0], [0, alpha, -beta], [0, beta, alpha]].
struct Tableau {
  Eigen::Matrix3d A;
  Eigen::Vector3d c;
  Eigen::Matrix3d T, T_inverse;
  double gamma = 0.0, alpha = 0.0, beta = 0.0;
  /// Weights of the embedded (order 3) error estimate on Z_1, Z_2, Z_3.
  Eigen::Vector3d error_weights;

  Tableau() {
    const double s6 = std::sqrt(6.0);
    c << (4.0 - s6) / 10.0, (4.0 + s6) / 10.0, 1.0;
    A << (88.0 - 7.0 * s6) / 360.0, (296.0 - 169.0 * s6) / 1800.0, (-2.0 + 3.0 * s6) / 225.0,
        (296.0 + 169.0 * s6) / 1800.0, (88.0 + 7.0 * s6) / 360.0, (-2.0 - 3.0 * s6) / 225.0,
        (16.0 - s6) / 36.0, (16.0 + s6) / 36.0, 1.0 / 9.0;
    error_weights << -(13.0 + 7.0 * s6) / 3.0, (-13.0 + 7.0 * s6) / 3.0, -1.0 / 3.0;
    const Eigen::Matrix3d A_inverse = A.inverse();
    Eigen::EigenSolver<Eigen::Matrix3d> eigen(A_inverse);
    int real_index = 0, complex_index = 0;
    for (int k = 0; k < 3; ++k) {
      const Complex value = eigen.eigenvalues()[k];
      if (std::abs(value.imag()) < std::abs(eigen.eigenvalues()[real_index].imag())) real_index = k;
      if (value.imag() > eigen.eigenvalues()[complex_index].imag()) complex_index = k;
    }
    T.col(0) = eigen.eigenvectors().col(real_index).real();
    T.col(1) = eigen.eigenvectors().col(complex_index).real();
    T.col(2) = eigen.eigenvectors().col(complex_index).imag();
    T_inverse = T.inverse();
    const Eigen::Matrix3d lambda = T_inverse * A_inverse * T;
    gamma = lambda(0, 0);
    alpha = lambda(1, 1);
    beta = lambda(2, 1);
    const double off = std::abs(lambda(0, 1)) + std::abs(lambda(0, 2)) + std::abs(lambda(1, 0)) +
                       std::abs(lambda(2, 0)) + std::abs(lambda(1, 2) + beta) +
                       std::abs(lambda(2, 2) - alpha);
    if (off > 1e-10 * lambda.norm()) {
      throw std::logic_error("Radau IIA: the block form of A^-1 is not as expected");
    }
  }

  /// Weights of the collocation polynomial through (0, 0), (c_i, Z_i) at tau = (t - t0)/h.
  Eigen::Vector3d interpolation_weights(double tau) const {
    Eigen::Vector3d w;
    for (int i = 0; i < 3; ++i) {
      double value = tau / c[i];
      for (int j = 0; j < 3; ++j) {
        if (j != i) value *= (tau - c[j]) / (c[i] - c[j]);
      }
      w[i] = value;
    }
    return w;
  }
};

/// out.col(k) = sum_j M(k, j) in.col(j) for the n x 3 stage arrays (out = in M').
void combine_stages(const Eigen::MatrixXd& in, const Eigen::Matrix3d& M, Eigen::MatrixXd& out) {
  const Eigen::Index n = in.rows();
  // `out` never aliases `in` (the callers pass different matrices): restrict lets it vectorise.
  const double* __restrict a = in.data();
  const double* __restrict b = a + n;
  const double* __restrict c = b + n;
  for (int k = 0; k < 3; ++k) {
    double* __restrict o = out.data() + k * n;
    const double m0 = M(k, 0), m1 = M(k, 1), m2 = M(k, 2);
    for (Eigen::Index i = 0; i < n; ++i) o[i] = m0 * a[i] + m1 * b[i] + m2 * c[i];
  }
}

const Tableau& tableau() {
  static const Tableau instance;
  return instance;
}

// Controller constants of the published RADAU5 code (its defaults).
constexpr int kNewtonMaxIterations = 7;
constexpr double kSafety = 0.9;
constexpr double kMaxIncrease = 8.0;           // h_new <= 8 h
constexpr double kMaxDecrease = 5.0;           // h_new >= h / 5
constexpr double kReuseJacobianTheta = 0.001;  // Newton contraction below which J is kept
constexpr double kKeepStepLow = 1.0;           // keep h (and the LUs) if h_new / h is in this range
constexpr double kKeepStepHigh = 1.2;
// The remembered contraction (faccon) is kept unchanged over this many steps at most while the
// Newton matrix stays the same; past it, or after a new matrix, RADAU5's decay applies.
// Measured on the fibre release (n = 20, rtol 1e-6): 10 steps took 1509 Newton iterations and
// 201 factorisations, no limit 1482 and 226 (more steps with a stale contraction end in a
// refactorisation), RADAU5's decay at every step 1760 and 186.
constexpr int kContractionMemorySteps = 10;

}  // namespace

struct RadauIIA::Impl {
  OdeSystem& system;
  bool step_memory = false;  // system.has_step_memory()
  const IntegratorOptions& options;
  int n = 0, quad_size = 0;
  Eigen::SparseMatrix<double> jac, e1;
  ComplexSparse e2;
  // The Newton matrices' pattern: the Jacobian's, or the system's newton_pattern() while
  // `decoupled`; newton_source[p] is the index into jac's values of the pattern's entry p.
  Eigen::SparseMatrix<double> newton_pattern;
  std::vector<int> newton_source;
  bool decoupled = false;
  // The Newton contraction is remembered (faccon) across steps: `factorisation_count` counts
  // factor() calls, `contraction_factorisation` is its value when the contraction was last
  // measured, `contraction_age` the steps since.
  long factorisation_count = 0, contraction_factorisation = -1;
  int contraction_age = 0;
  // The Newton matrices' LUs (banded or KLU, options.linear_solver), built once the pattern is
  // known.
  std::unique_ptr<internal::NewtonLu<double>> lu1;
  std::unique_ptr<internal::NewtonLu<Complex>> lu2;
  Eigen::VectorXd equilibration;  // D of D E D^-1, fixed between factorisations
  Eigen::VectorXd atol;           // mapped absolute tolerance
  double rtol = 0.0;              // mapped relative tolerance
  // Work arrays (allocated once).
  Eigen::MatrixXd Z, W, F, G, dW, Z_previous, quad_stages, quad_rates;
  Eigen::VectorXd f0, scale, error, work, stage_state, qdot, x_previous, q_previous, output_state,
      output_quadrature;
  Eigen::VectorXcd complex_rhs;

  // Carried across integrate() calls when a call continues the previous one.
  bool have_history = false;
  double end_time = 0.0, next_step = 0.0, h_previous = 0.0;
  Eigen::VectorXd end_state;
  double faccon = 1.0, h_accepted = 0.0, error_accepted = 1e-2;
  bool factored = false;
  double factored_step = 0.0;

  Impl(OdeSystem& s, const IntegratorOptions& o) : system(s), options(o) {
    n = system.size();
    quad_size = system.quadrature_size();
    jac = system.jacobian_pattern();
    step_memory = system.has_step_memory();
    jac.makeCompressed();
    for (int col = 0; col < n; ++col) {
      bool has_diagonal = false;
      for (Eigen::SparseMatrix<double>::InnerIterator it(jac, col); it; ++it) {
        if (it.row() == col) has_diagonal = true;
      }
      if (!has_diagonal) {
        throw std::invalid_argument("Radau IIA: the Jacobian pattern lacks the diagonal entry " +
                                    std::to_string(col));
      }
    }
    const Eigen::SparseMatrix<double>* sub = system.newton_pattern();
    if (options.decoupled_newton && sub != nullptr) {
      check_sub_pattern(*sub);
      decoupled = sub->nonZeros() < jac.nonZeros();
    }
    build_newton_matrices(decoupled ? *sub : jac);
    Z.setZero(n, 3);
    W.setZero(n, 3);
    F.setZero(n, 3);
    G.setZero(n, 3);
    dW.setZero(n, 3);
    Z_previous.setZero(n, 3);
    quad_stages.setZero(quad_size, 3);
    quad_rates.setZero(quad_size, 3);
    f0.setZero(n);
    scale.setZero(n);
    error.setZero(n);
    work.setZero(n);
    stage_state.setZero(n);
    output_state.setZero(n);
    output_quadrature.setZero(quad_size);
    qdot.setZero(quad_size);
    complex_rhs.setZero(n);
    equilibration = Eigen::VectorXd::Ones(n);
    rtol = 0.1 * std::pow(options.rtol, 2.0 / 3.0);
    atol = (options.atol.size() == n ? options.atol
                                     : Eigen::VectorXd::Constant(n, options.atol_scalar)) *
           (rtol / options.rtol);
  }

  // A newton_pattern() must lie inside the Jacobian's pattern and keep its diagonal.
  void check_sub_pattern(const Eigen::SparseMatrix<double>& sub) const {
    if (sub.rows() != n || sub.cols() != n || !sub.isCompressed()) {
      throw std::invalid_argument("Radau IIA: the system's newton_pattern() is not a compressed " +
                                  std::to_string(n) + " x " + std::to_string(n) + " pattern");
    }
    for (int col = 0; col < n; ++col) {
      bool has_diagonal = false;
      for (Eigen::SparseMatrix<double>::InnerIterator it(sub, col); it; ++it) {
        if (it.row() == col) has_diagonal = true;
        if (!jac_has(static_cast<int>(it.row()), col)) {
          throw std::invalid_argument("Radau IIA: the newton_pattern() entry (" +
                                      std::to_string(it.row()) + ", " + std::to_string(col) +
                                      ") is outside the Jacobian pattern");
        }
      }
      if (!has_diagonal) {
        throw std::invalid_argument("Radau IIA: the newton_pattern() lacks the diagonal entry " +
                                    std::to_string(col));
      }
    }
  }

  bool jac_has(int row, int col) const { return value_index(row, col) >= 0; }
  // The index of entry (row, col) in jac's values, or -1.
  int value_index(int row, int col) const {
    const int* inner = jac.innerIndexPtr();
    const int* begin = inner + jac.outerIndexPtr()[col];
    const int* end = inner + jac.outerIndexPtr()[col + 1];
    const int* found = std::lower_bound(begin, end, row);
    return found != end && *found == row ? static_cast<int>(found - inner) : -1;
  }

  // The Newton matrices and their LUs on `pattern` (jac's or a sub-pattern of it).
  void build_newton_matrices(const Eigen::SparseMatrix<double>& pattern) {
    newton_pattern = pattern;
    newton_pattern.makeCompressed();
    newton_source.resize(static_cast<std::size_t>(newton_pattern.nonZeros()));
    for (int col = 0; col < n; ++col) {
      for (int p = newton_pattern.outerIndexPtr()[col]; p < newton_pattern.outerIndexPtr()[col + 1];
           ++p) {
        newton_source[static_cast<std::size_t>(p)] =
            value_index(newton_pattern.innerIndexPtr()[p], col);
      }
    }
    e1 = newton_pattern;
    e2 = newton_pattern.cast<Complex>();
    e2.makeCompressed();
    lu1 = std::make_unique<internal::NewtonLu<double>>(newton_pattern, options.linear_solver);
    lu2 = std::make_unique<internal::NewtonLu<Complex>>(newton_pattern, options.linear_solver);
    factored = false;
  }

  // Leaves the decoupled Newton matrices for the full Jacobian pattern (for good).
  void use_full_newton_matrices(IntegratorStats& stats) {
    decoupled = false;
    build_newton_matrices(jac);
    ++stats.newton_matrix_fallbacks;
  }

  void rhs(double t, const Eigen::VectorXd& x, Eigen::Ref<Eigen::VectorXd> out,
           IntegratorStats& stats) {
    system.rhs(t, x, out);
    ++stats.rhs_evaluations;
  }

  // Error scale sc_i = atol_i + rtol |x_i|.
  void update_scale(const Eigen::VectorXd& x) { scale = atol.array() + rtol * x.array().abs(); }

  double weighted_rms(const Eigen::Ref<const Eigen::MatrixXd>& values) const {
    double sum = 0.0;
    for (int k = 0; k < values.cols(); ++k) {
      sum += (values.col(k).array() / scale.array()).square().sum();
    }
    return std::sqrt(sum / (static_cast<double>(values.rows()) * values.cols()));
  }

  // Factorises gamma/h I - J and (alpha + i beta)/h I - J, equilibrated by D = 1/scale.
  bool factor(double h, IntegratorStats& stats) {
    const Tableau& tab = tableau();
    equilibration = scale.cwiseInverse();
    const double* values = jac.valuePtr();
    double* real_values = e1.valuePtr();
    Complex* complex_values = e2.valuePtr();
    const int* outer = newton_pattern.outerIndexPtr();
    const int* inner = newton_pattern.innerIndexPtr();
    const int* source = newton_source.data();
    const double real_shift = tab.gamma / h;
    const Complex complex_shift(tab.alpha / h, tab.beta / h);
    // D E D^-1 entry by entry: (D)_row / (D)_col = scale_col / scale_row (one division per
    // column, not per entry).
    for (int col = 0; col < n; ++col) {
      const double column_scale = scale[col];
      for (int p = outer[col]; p < outer[col + 1]; ++p) {
        const int row = inner[p];
        const double ratio = column_scale * equilibration[row];
        const double entry = -values[source[p]] * ratio;
        real_values[p] = entry;
        complex_values[p] = Complex(entry, 0.0);
        if (row == col) {
          real_values[p] += real_shift;
          complex_values[p] += complex_shift;
        }
      }
    }
    const bool real_ok = lu1->factor(e1);
    const bool complex_ok = lu2->factor(e2);
    ++stats.linear_setups;
    ++factorisation_count;
    factored = real_ok && complex_ok;
    factored_step = h;
    return factored;
  }

  // x = (gamma/h I - J)^-1 b
  void solve_real(const Eigen::Ref<const Eigen::VectorXd>& b, Eigen::Ref<Eigen::VectorXd> x) {
    work = b.cwiseProduct(equilibration);
    lu1->solve(work.data());
    x = work.cwiseQuotient(equilibration);
  }

  void jacobian(double t, const Eigen::VectorXd& x, IntegratorStats& stats) {
    system.jacobian(t, x, jac);
    ++stats.jacobian_evaluations;
  }

  // The start of an integrate() call: f0, the error scale and the first step (the previous
  // call's next step when `continuing`, else options.initial_step or a scale-free guess), and
  // the Jacobian and factorisations unless the previous call's are still valid.
  double start(double t, const Eigen::VectorXd& x, double span, double max_step, bool continuing,
               bool& jacobian_fresh, IntegratorStats& stats) {
    double h;
    update_scale(x);
    rhs(t, x, f0, stats);
    if (continuing) {
      h = next_step;
    } else {
      faccon = 1.0;
      contraction_factorisation = -1;
      h_accepted = 0.0;
      error_accepted = 1e-2;
      factored = false;
      if (options.initial_step > 0.0) {
        h = options.initial_step;
      } else {
        // Scale-free first guess (the implicit method tolerates a large one; the error test
        // corrects it): 1 % of the time the state needs to change by its own size.
        const double d0 = std::sqrt((x.array() / scale.array()).square().mean());
        const double d1 = std::sqrt((f0.array() / scale.array()).square().mean());
        h = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
      }
    }
    h = std::min({h, max_step, span});
    if (!factored || !continuing) {
      jacobian(t, x, stats);
      jacobian_fresh = true;
      if (!factor(h, stats)) fail("singular Newton matrix", t, h);
    }
    return h;
  }

  // Starting values of the stages: zero on the first step, else the previous step's
  // collocation polynomial extrapolated to this step; W = T^-1 Z.
  void predict_stages(double h, bool first) {
    const Tableau& tab = tableau();
    if (first) {
      Z.setZero();
    } else {
      Eigen::Matrix3d extrapolation;
      for (int i = 0; i < 3; ++i) {
        extrapolation.row(i) =
            tab.interpolation_weights(1.0 + tab.c[i] * h / h_previous).transpose();
        extrapolation(i, 2) -= 1.0;
      }
      combine_stages(Z_previous, extrapolation, Z);
    }
    combine_stages(Z, tab.T_inverse, W);
  }

  enum class NewtonOutcome {
    kConverged,
    kDiverged,  // an unexpected failure: the caller halves the step
    kTooSlow,   // would not converge within the budget: h already reduced, same J
  };

  // The simplified Newton iteration of the collocation equations in the W coordinates (both
  // Newton systems solved at once); `iterations` counts its iterations, `theta` its contraction.
  NewtonOutcome solve_collocation(double t, const Eigen::VectorXd& x, double& h,
                                  double newton_tolerance, int& iterations, double& theta,
                                  IntegratorStats& stats) {
    const Tableau& tab = tableau();
    const double eps = std::numeric_limits<double>::epsilon();
    // RADAU5 lets the remembered contraction decay (faccon^0.8) at every step, so that a
    // second iteration re-measures it every few steps. While the Newton matrix is the one the
    // contraction was measured with, it is kept instead (the contraction changes only through
    // the drift of the Jacobian, which the rule of kReuseJacobianTheta watches): on the fibre
    // release one step in three took a second iteration at theta ~ 1e-4 for this decay alone.
    if (contraction_factorisation != factorisation_count ||
        ++contraction_age > kContractionMemorySteps) {
      faccon = std::pow(std::max(faccon, eps), 0.8);
    }
    theta = std::abs(kReuseJacobianTheta);
    double previous_norm = 1.0, previous_ratio = 1.0;
    iterations = 0;
    while (true) {
      if (iterations >= kNewtonMaxIterations) return NewtonOutcome::kDiverged;
      for (int i = 0; i < 3; ++i) {
        stage_state = x + Z.col(i);
        rhs(t + tab.c[i] * h, stage_state, F.col(i), stats);
      }
      ++iterations;
      ++stats.nonlinear_iterations;
      if (!F.allFinite()) return NewtonOutcome::kDiverged;
      combine_stages(F, tab.T_inverse, G);
      // Residuals: (T^-1 F) - Lambda W / h.
      G.col(0) -= (tab.gamma / h) * W.col(0);
      G.col(1) -= (tab.alpha * W.col(1) - tab.beta * W.col(2)) / h;
      G.col(2) -= (tab.beta * W.col(1) + tab.alpha * W.col(2)) / h;
      complex_rhs.real() = G.col(1).cwiseProduct(equilibration);
      complex_rhs.imag() = G.col(2).cwiseProduct(equilibration);
      // Both Newton systems at once (two independent substitution chains on the band).
      work = G.col(0).cwiseProduct(equilibration);
      internal::solve_pair(*lu1, work.data(), *lu2, complex_rhs.data());
      dW.col(0) = work.cwiseQuotient(equilibration);
      dW.col(1) = complex_rhs.real().cwiseQuotient(equilibration);
      dW.col(2) = complex_rhs.imag().cwiseQuotient(equilibration);
      const double norm = weighted_rms(dW);
      if (!std::isfinite(norm)) return NewtonOutcome::kDiverged;
      if (iterations > 1 && iterations < kNewtonMaxIterations) {
        const double ratio = norm / previous_norm;
        theta = iterations == 2 ? ratio : std::sqrt(ratio * previous_ratio);
        previous_ratio = ratio;
        if (theta < 0.99) {
          faccon = theta / (1.0 - theta);
          contraction_factorisation = factorisation_count;
          contraction_age = 0;
          const double predicted = faccon * norm *
                                   std::pow(theta, kNewtonMaxIterations - 1 - iterations) /
                                   newton_tolerance;
          if (predicted >= 1.0) {
            // It will not converge within the iteration budget: a smaller step, same J.
            const double q_newton = std::max(1e-4, std::min(20.0, predicted));
            h *= 0.8 * std::pow(q_newton, -1.0 / (4.0 + kNewtonMaxIterations - 1 - iterations));
            return NewtonOutcome::kTooSlow;
          }
        } else {
          return NewtonOutcome::kDiverged;
        }
      }
      previous_norm = std::max(norm, eps);
      W += dW;
      combine_stages(W, tab.T, Z);
      if (faccon * norm <= newton_tolerance) return NewtonOutcome::kConverged;
    }
  }

  // The embedded error estimate, filtered by (gamma/h I - J)^-1, with a second, sharper
  // estimate on the first or a rejected step (as RADAU5 does). Returns the scaled RMS error.
  double estimate_error(double t, const Eigen::VectorXd& x, double h, bool sharpen,
                        IntegratorStats& stats) {
    const Tableau& tab = tableau();
    for (int i = 0; i < n; ++i) {
      scale[i] = atol[i] + rtol * std::max(std::abs(x[i]), std::abs(x[i] + Z(i, 2)));
    }
    stage_state.noalias() = Z * (tab.error_weights / h);
    work = f0 + stage_state;
    solve_real(work, error);
    double err = std::max(std::sqrt((error.array() / scale.array()).square().mean()), 1e-10);
    if (err >= 1.0 && sharpen) {
      output_state = x + error;
      rhs(t, output_state, work, stats);
      work += stage_state;
      solve_real(work, error);
      err = std::max(std::sqrt((error.array() / scale.array()).square().mean()), 1e-10);
    }
    return err;
  }

  // The quadrature's stage increments of an accepted step: quad_stages = h Qdot A'.
  void integrate_quadrature(double t, const Eigen::VectorXd& x, double h) {
    if (quad_size == 0) return;
    const Tableau& tab = tableau();
    for (int i = 0; i < 3; ++i) {
      stage_state = x + Z.col(i);
      system.quadrature(t + tab.c[i] * h, stage_state, qdot);
      quad_rates.col(i) = qdot;
    }
    quad_stages.noalias() = h * quad_rates * tab.A.transpose();
  }

  // The outputs inside (t_previous, t] of an accepted step of size h, from its collocation
  // polynomial (x_previous, q_previous: the step's start).
  void emit_outputs(double t_previous, double t, double h, const Eigen::VectorXd& x,
                    const Eigen::VectorXd& q, const std::vector<double>& output_times,
                    size_t& next_output, const IntegratorObserver& observer) {
    const Tableau& tab = tableau();
    while (next_output < output_times.size() && output_times[next_output] <= t) {
      const double t_out = output_times[next_output];
      if (observer) {
        if (t_out == t) {
          observer(t_out, x, q);
        } else {
          const Eigen::Vector3d w = tab.interpolation_weights((t_out - t_previous) / h);
          output_state.noalias() = x_previous + Z * w;
          output_quadrature = q;
          if (quad_size > 0) output_quadrature.noalias() = q_previous + quad_stages * w;
          observer(t_out, output_state, output_quadrature);
        }
      }
      ++next_output;
    }
  }

  [[noreturn]] void fail(const std::string& cause, double t, double h) const {
    std::ostringstream message;
    message.precision(10);
    message << "Radau IIA: " << cause << " at t = " << t << " s (step " << h << " s)";
    throw std::runtime_error(message.str());
  }
};

RadauIIA::RadauIIA(OdeSystem& system, const IntegratorOptions& options)
    : impl_(std::make_unique<Impl>(system, options)) {}

RadauIIA::~RadauIIA() = default;

Eigen::VectorXd RadauIIA::integrate(double t0, const Eigen::VectorXd& x0,
                                    const std::vector<double>& output_times,
                                    const IntegratorObserver& observer, IntegratorStats& stats) {
  Impl& s = *impl_;
  const IntegratorOptions& options = s.options;
  const int n = s.n;
  const double t_end = output_times.back();
  const double eps = std::numeric_limits<double>::epsilon();
  // Newton stops when its predicted remaining error is below 3 % of the error tolerance (the
  // cap of the published code's default; CVODE's equivalent coefficient is 0.1). Measured on
  // the fibre release (n = 20, rtol 1e-6): 1.3 iterations per step instead of 1.74 with
  // min(0.03, sqrt(rtol')), the tip error unchanged (7.3e-6), 12 % fewer instructions.
  const double newton_tolerance = std::max(10.0 * eps / s.rtol, 0.03);
  const double max_step = options.max_step > 0.0 ? options.max_step : t_end - t0;
  const double cfac = kSafety * (1 + 2 * kNewtonMaxIterations);

  Eigen::VectorXd x = x0;
  Eigen::VectorXd q = Eigen::VectorXd::Zero(s.quad_size);
  double t = t0;
  size_t next_output = 0;
  while (next_output < output_times.size() && output_times[next_output] <= t0) ++next_output;

  const bool continuing =
      s.have_history && t0 == s.end_time && s.end_state.size() == n && x0 == s.end_state;
  bool first = !continuing;
  bool jacobian_fresh = false;
  double h = s.start(t, x, t_end - t0, max_step, continuing, jacobian_fresh, stats);

  bool reject = false;
  bool last = false;
  double theta = 1.0;
  long steps_this_call = 0;
  const double h_min = 16.0 * eps * std::max(1.0, std::abs(t_end));

  while (t < t_end) {
    check_interruption();
    if (h < h_min) {
      std::ostringstream cause;
      cause << "the step size fell below " << h_min << " s (" << stats.error_test_failures
            << " error-test and " << stats.nonlinear_convergence_failures
            << " Newton failures so far)";
      s.fail(cause.str(), t, h);
    }
    if (t + 1.0001 * h >= t_end) {
      h = t_end - t;
      last = true;
    }
    if (s.factored_step != h || !s.factored) {
      if (!s.factor(h, stats)) {
        h *= 0.5;
        reject = true;
        last = false;
        continue;
      }
    }
    s.predict_stages(h, first);
    int newton = 0;
    const Impl::NewtonOutcome outcome =
        s.solve_collocation(t, x, h, newton_tolerance, newton, theta, stats);
    // On a fresh Jacobian the full Newton matrix contracts by far less than 1e-3 (the rule that
    // keeps J): a poorer contraction, or a failure, with the decoupled matrix is the dropped
    // couplings' doing, so the full matrix takes over and the step is redone with it (its
    // factorisation at the top of the loop; the error estimate needs it too).
    if (s.decoupled && jacobian_fresh &&
        (outcome != Impl::NewtonOutcome::kConverged || theta > kReuseJacobianTheta)) {
      s.use_full_newton_matrices(stats);
      last = false;
      continue;
    }
    if (outcome != Impl::NewtonOutcome::kConverged) {
      ++stats.nonlinear_convergence_failures;
      if (outcome == Impl::NewtonOutcome::kDiverged) h *= 0.5;  // unexpected: halve the step
      reject = true;
      last = false;
      if (!jacobian_fresh) {
        s.jacobian(t, x, stats);
        jacobian_fresh = true;
      }
      s.factored = false;
      if (++steps_this_call > 4 * options.max_steps) s.fail("Newton keeps failing", t, h);
      continue;
    }

    const double err = s.estimate_error(t, x, h, first || reject, stats);
    const double fac = std::min(kSafety, cfac / (newton + 2 * kNewtonMaxIterations));
    double quot = std::max(1.0 / kMaxIncrease, std::min(kMaxDecrease, std::pow(err, 0.25) / fac));
    double h_new = h / quot;

    if (err < 1.0) {
      // Accepted.
      if (!first) {
        // Predictive step control (Gustafsson).
        double gustafsson =
            (s.h_accepted / h) * std::pow(err * err / s.error_accepted, 0.25) / kSafety;
        gustafsson = std::max(1.0 / kMaxIncrease, std::min(kMaxDecrease, gustafsson));
        quot = std::max(quot, gustafsson);
        h_new = h / quot;
      }
      s.h_accepted = h;
      s.error_accepted = std::max(1e-2, err);
      first = false;
      s.integrate_quadrature(t, x, h);
      s.x_previous = x;
      s.q_previous = q;
      const double t_previous = t;
      x += s.Z.col(2);
      if (s.quad_size > 0) q += s.quad_stages.col(2);
      t = last ? t_end : t + h;
      ++stats.steps;
      ++steps_this_call;
      stats.last_step = h;
      stats.last_order = 5;
      stats.time_reached = t;
      s.Z_previous = s.Z;
      s.h_previous = h;
      s.emit_outputs(t_previous, t, h, x, q, output_times, next_output, observer);
      if (s.step_memory) s.system.accepted_step(t, x);
      if (stats.steps > options.max_steps) {
        s.fail("the step budget max_steps = " + std::to_string(options.max_steps) + " is exhausted",
               t, h);
      }
      h_new = std::min(h_new, max_step);
      if (s.step_memory) h_new = std::min(h_new, s.system.step_limit());
      if (reject) h_new = std::min(h_new, h);
      if (last) {
        s.next_step = h_new;
        break;
      }
      s.rhs(t, x, s.f0, stats);
      reject = false;
      jacobian_fresh = false;
      const double ratio = h_new / h;
      if (theta <= kReuseJacobianTheta && ratio >= kKeepStepLow && ratio <= kKeepStepHigh) {
        continue;  // same h, same Jacobian, same factorisations
      }
      h = h_new;
      s.update_scale(x);
      if (theta > kReuseJacobianTheta) {
        s.jacobian(t, x, stats);
        jacobian_fresh = true;
      }
      s.factored = false;
    } else {
      // Rejected by the error test.
      ++stats.error_test_failures;
      reject = true;
      last = false;
      h = first ? 0.1 * h : h_new;
      if (!jacobian_fresh) {
        s.jacobian(t, x, stats);
        jacobian_fresh = true;
      }
      s.update_scale(x);
      s.factored = false;
    }
  }
  s.have_history = !first;
  s.end_time = t;
  s.end_state = x;
  return x;
}

}  // namespace phrod
