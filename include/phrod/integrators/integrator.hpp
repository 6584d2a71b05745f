#pragma once
/// @file integrator.hpp
/// Time integration of stiff ODE systems x' = f(t, x) with a sparse Jacobian of fixed pattern,
/// behind one interface:
///  - CVODE (variable-step BDF, Newton, KLU sparse or band direct solver, analytic Jacobian),
///  - IDA on the residual form F(t, x, x') = x' - f(t, x) = 0 (BDF, same linear solvers),
///  - Radau IIA (3 stages, order 5, L-stable, variable step; radau_iia.hpp), with sparse real
///    and complex LU factorisations of the system's pattern,
///  - the implicit midpoint rule x+ = x + dt f(t + dt/2, (x + x+)/2), solved by a modified
///    Newton iteration with a sparse LU. For a quadratic Hamiltonian and f = (J - R) dH/dx + g u
///    it is a discrete gradient method: H(x+) - H(x) = dt dH/dx(x_mid)' f(x_mid) exactly, so
///    the discrete energy balance closes to the Newton tolerance.
///
/// Optional quadratures q' = r(t, x) (for example the dissipated and the supplied energy) are
/// integrated alongside: appended to the CVODE/IDA state (plain CVODE and IDA have no quadrature
/// module), kept out of the error test and with their x-dependence left out of the Newton
/// matrix; by the midpoint rule q+ = q + dt r(t_mid, x_mid) for the implicit midpoint stepper.
///
/// Stiffness (docs/model.md, "Time integrators": the BDF order cap): lightly damped
/// high-frequency waves sit next to the imaginary axis, where BDF of order 3-5 is not stable; the
/// default caps the BDF order at 2 (A-stable), the choice measured best on the fibre release.

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

namespace phrod {

/// An ODE system x' = f(t, x) of fixed size with a sparse Jacobian df/dx of fixed pattern.
/// Implementations may keep scratch space (the methods are not const) and must not throw
/// across the integrator for recoverable conditions; any exception thrown is caught by the
/// integrator, stops it, and is re-thrown to its caller.
class OdeSystem {
 public:
  virtual ~OdeSystem() = default;
  /// Number of states.
  virtual int size() const = 0;
  /// xdot = f(t, x). Shapes: x and xdot (size()).
  virtual void rhs(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
                   Eigen::Ref<Eigen::VectorXd> xdot) = 0;
  /// The structural pattern of df/dx (compressed, column-major). It must contain the diagonal.
  virtual const Eigen::SparseMatrix<double>& jacobian_pattern() const = 0;
  /// Writes df/dx at (t, x) into `jacobian`, which has the pattern of jacobian_pattern().
  virtual void jacobian(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
                        Eigen::SparseMatrix<double>& jacobian) = 0;
  /// Optional: a sub-pattern of jacobian_pattern() (compressed, with the diagonal) holding the
  /// entries of df/dx that are not small couplings, or null (the default: none). The rod's is
  /// the pattern of df/dx at rest, where its in-plane, out-of-plane, axial and torsional states
  /// decouple (at the fibre's strains the dropped couplings are ~1e-4 of the kept entries).
  /// Radau IIA builds its Newton matrices on it (IntegratorOptions::decoupled_newton): a
  /// simplified Newton iteration with an approximate matrix converges to the same collocation
  /// solution, a little slower; it takes the full pattern when the contraction is poor.
  virtual const Eigen::SparseMatrix<double>* newton_pattern() const { return nullptr; }
  /// Number of quadratures (0 by default).
  virtual int quadrature_size() const { return 0; }
  /// q' = r(t, x), shape (quadrature_size()).
  virtual void quadrature(double /*t*/, const Eigen::Ref<const Eigen::VectorXd>& /*x*/,
                          Eigen::Ref<Eigen::VectorXd> /*qdot*/) {}
  /// True when rhs() has a memory that accepted_step() moves (the closed loop's play
  /// operators): CVODE and IDA then advance one step at a time (stopping at the output times).
  virtual bool has_step_memory() const { return false; }
  /// Called by every integrator after each accepted step, with the state at the step's end
  /// (after the outputs inside the step were reported, so that they saw the memory the step
  /// was computed with). Never called for a rejected step. Default: nothing.
  virtual void accepted_step(double /*t*/, const Eigen::VectorXd& /*x*/) {}
  /// The largest next step the system allows after accepted_step (the error bound of its
  /// memory, e.g. a short step across a play's reversal), s; +infinity: none. Radau IIA,
  /// CVODE and IDA honour it; the implicit midpoint rule keeps its fixed step.
  virtual double step_limit() const { return std::numeric_limits<double>::infinity(); }
};

/// The time integrators of phrod.
enum class IntegratorMethod {
  kCvode,             ///< CVODE BDF with Newton and a direct sparse (or band) solver.
  kIda,               ///< IDA BDF on F(t, x, x') = x' - f(t, x).
  kImplicitMidpoint,  ///< Fixed-step implicit midpoint with modified Newton.
  kRadau              ///< Variable-step Radau IIA, 3 stages, order 5 (radau_iia.hpp).
};

/// Direct linear solver of the Newton matrices.
enum class LinearSolverKind {
  /// The default: KLU for CVODE and IDA; for Radau IIA and the implicit midpoint rule phrod's
  /// banded LU when the pattern has a narrow band (natural or reverse Cuthill-McKee order, band
  /// storage at most 4x the pattern's nonzeros, as on the rod), else the band with a dense
  /// border when at most 40 trailing states widen it (the closed loop's tube and observer:
  /// Schur complement), KLU otherwise.
  kAuto,
  kKlu,  ///< SuiteSparse KLU on the CSC Jacobian (symbolic analysis reused).
  /// A banded LU: SUNLinSol_Band for CVODE and IDA (natural order, bandwidths from the
  /// pattern, partial pivoting); phrod's own for Radau IIA (real and complex) and the midpoint
  /// rule (threshold partial pivoting, in the better of the natural and the reverse
  /// Cuthill-McKee order).
  kBand
};

/// Parses "auto", "klu" or "band"; throws std::invalid_argument otherwise.
LinearSolverKind parse_linear_solver(const std::string& name);

/// Parses "cvode", "ida", "midpoint" or "radau"; throws std::invalid_argument otherwise.
IntegratorMethod parse_integrator_method(const std::string& name);
/// "cvode", "ida", "midpoint" or "radau".
std::string integrator_method_name(IntegratorMethod method);

/// Options of all integrators (documented defaults).
struct IntegratorOptions {
  IntegratorMethod method = IntegratorMethod::kCvode;
  LinearSolverKind linear_solver = LinearSolverKind::kAuto;
  /// Relative tolerance (CVODE/IDA/Radau; midpoint: weights of the Newton test).
  double rtol = 1e-6;
  /// Absolute tolerance per state (size of the system), or empty to use `atol_scalar`.
  Eigen::VectorXd atol;
  double atol_scalar = 1e-10;  ///< Scalar absolute tolerance, used when `atol` is empty.
  double max_step = 0.0;       ///< Largest step, s; 0 = unlimited (CVODE/IDA).
  double initial_step = 0.0;   ///< First step, s; 0 = the solver's estimate.
  /// BDF order cap for CVODE and IDA, 1..5. Default 2: BDF2 is A-stable, orders 3-5 are not
  /// stable next to the imaginary axis where the rod's lightly damped waves live.
  int max_order = 2;
  bool stability_limit_detection = false;  ///< CVODE's STALD (useful only with max_order > 2).
  /// Step budget over one integrate() call (CVODE/IDA also stop after this many steps between
  /// two output times). The fibre release takes ~2e4 steps.
  long max_steps = 1000000;
  double midpoint_step = 1e-4;  ///< Implicit midpoint: largest step, s (shortened to hit outputs).
  /// Implicit midpoint: Newton stops when the weighted RMS norm of the increment, with weights
  /// 1 / (rtol |x| + atol), is below this value.
  double newton_tolerance = 1e-6;
  int newton_max_iterations = 12;  ///< Implicit midpoint: iterations per attempt.
  /// Radau IIA: Newton matrices on the system's newton_pattern() when it offers one (fewer
  /// flops per factorisation and solve), falling back to the full Jacobian pattern for the
  /// rest of the run when a Newton iteration on a fresh Jacobian contracts by more than 1e-3
  /// per iteration or fails. false: always the full pattern.
  bool decoupled_newton = true;

  /// Throws std::invalid_argument naming the invalid field.
  void validate(int system_size) const;
};

/// Solver statistics, accumulated over one integrate() call.
struct IntegratorStats {
  long steps = 0;
  long rhs_evaluations = 0;
  long jacobian_evaluations = 0;
  long linear_setups = 0;  ///< Factorisations of the Newton matrix.
  long nonlinear_iterations = 0;
  long nonlinear_convergence_failures = 0;
  long error_test_failures = 0;
  /// Radau IIA: 1 when it left the decoupled Newton matrices for the full ones (0 when it kept
  /// them, or had none). Not in the Python bindings' stats.
  long newton_matrix_fallbacks = 0;
  double last_step = 0.0;  ///< s.
  int last_order = 0;
  double time_reached = 0.0;  ///< s.
};

/// Called at every output time with (t, x(t), q(t)).
using IntegratorObserver =
    std::function<void(double t, const Eigen::VectorXd& state, const Eigen::VectorXd& quadrature)>;

/// States stored at the output times by Integrator::integrate_store.
struct IntegrationResult {
  Eigen::VectorXd time;         ///< s, shape (T).
  Eigen::MatrixXd states;       ///< shape (T, N).
  Eigen::MatrixXd quadratures;  ///< shape (T, Q).
  IntegratorStats stats;
};

/// One integrator for one OdeSystem. SUNDIALS memory is created on the first integrate() call
/// and re-initialised (not re-created) on later calls. Not copyable.
class Integrator {
 public:
  /// Throws std::invalid_argument for invalid options (the system must outlive the integrator).
  Integrator(OdeSystem& system, const IntegratorOptions& options = {});
  ~Integrator();
  Integrator(const Integrator&) = delete;
  Integrator& operator=(const Integrator&) = delete;

  /// Integrates from (t0, x0, q0 = 0) through the increasing `output_times` (all > t0, or the
  /// first may equal t0), calling `observer` at each. Returns the final state.
  /// Throws std::invalid_argument for bad times or x0, std::runtime_error when the solver
  /// fails (with its flag, the time reached and the last step size).
  Eigen::VectorXd integrate(double t0, const Eigen::VectorXd& x0,
                            const std::vector<double>& output_times,
                            const IntegratorObserver& observer = {});

  /// integrate() storing every output.
  IntegrationResult integrate_store(double t0, const Eigen::VectorXd& x0,
                                    const std::vector<double>& output_times);

  /// Statistics of the last integrate() call.
  const IntegratorStats& stats() const { return stats_; }
  const IntegratorOptions& options() const { return options_; }

 private:
  struct Impl;
  OdeSystem& system_;
  IntegratorOptions options_;
  IntegratorStats stats_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace phrod
