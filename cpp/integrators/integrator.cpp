#include "phrod/integrators/integrator.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <sstream>
#include <stdexcept>

#include <cvode/cvode.h>
#include <ida/ida.h>
#include <nvector/nvector_serial.h>
#include <sunlinsol/sunlinsol_band.h>
#include <sunlinsol/sunlinsol_klu.h>
#include <sunmatrix/sunmatrix_band.h>
#include <sunmatrix/sunmatrix_sparse.h>

#include "integrators/newton_lu.hpp"
#include "phrod/core/validation.hpp"
#include "phrod/integrators/radau_iia.hpp"
#include "phrod/integrators/sundials_context.hpp"

namespace phrod {

IntegratorMethod parse_integrator_method(const std::string& name) {
  if (name == "cvode") return IntegratorMethod::kCvode;
  if (name == "ida") return IntegratorMethod::kIda;
  if (name == "midpoint") return IntegratorMethod::kImplicitMidpoint;
  if (name == "radau") return IntegratorMethod::kRadau;
  throw std::invalid_argument("integrator '" + name +
                              "' is unknown: use 'cvode', 'ida', 'midpoint' or 'radau'");
}

LinearSolverKind parse_linear_solver(const std::string& name) {
  if (name == "auto") return LinearSolverKind::kAuto;
  if (name == "klu") return LinearSolverKind::kKlu;
  if (name == "band") return LinearSolverKind::kBand;
  throw std::invalid_argument("linear_solver '" + name +
                              "' is unknown: use 'auto', 'klu' or 'band'");
}

std::string integrator_method_name(IntegratorMethod method) {
  switch (method) {
    case IntegratorMethod::kCvode: return "cvode";
    case IntegratorMethod::kIda: return "ida";
    case IntegratorMethod::kImplicitMidpoint: return "midpoint";
    case IntegratorMethod::kRadau: return "radau";
  }
  return "unknown";
}

void IntegratorOptions::validate(int system_size) const {
  require_in_range("IntegratorOptions.rtol", rtol, 1e-14, 1.0, "");
  if (atol.size() != 0) {
    if (atol.size() != system_size) {
      throw std::invalid_argument("IntegratorOptions.atol has " + std::to_string(atol.size()) +
                                  " entries; expected 0 or the system size " +
                                  std::to_string(system_size));
    }
    require_finite("IntegratorOptions.atol", atol, "state units");
    if ((atol.array() <= 0.0).any()) {
      throw std::invalid_argument("IntegratorOptions.atol has an entry <= 0 (minimum " +
                                  format_value(atol.minCoeff()) + "); every entry must be > 0");
    }
  } else {
    require_positive("IntegratorOptions.atol_scalar", atol_scalar, "state units");
  }
  require_non_negative("IntegratorOptions.max_step", max_step, "s");
  require_non_negative("IntegratorOptions.initial_step", initial_step, "s");
  require_count("IntegratorOptions.max_order", max_order, 1, 5);
  require_count("IntegratorOptions.max_steps", max_steps, 1, 1000000000000L);
  require_positive("IntegratorOptions.midpoint_step", midpoint_step, "s");
  require_in_range("IntegratorOptions.newton_tolerance", newton_tolerance, 1e-14, 1.0, "");
  require_count("IntegratorOptions.newton_max_iterations", newton_max_iterations, 1, 1000);
}

namespace {

// Messages of the SUNDIALS error handler are kept for the exception instead of printed.
void store_error_message(int, const char* module, const char* function, char* message,
                         void* user_data) {
  auto* text = static_cast<std::string*>(user_data);
  *text = std::string(module ? module : "") + "/" + (function ? function : "") + ": " +
          (message ? message : "");
}

}  // namespace

struct Integrator::Impl {
  OdeSystem& system;
  const IntegratorOptions& options;
  int size;
  int quad_size;
  SundialsContext context;
  N_Vector y = nullptr, yp = nullptr, atol = nullptr;
  SUNMatrix matrix = nullptr;
  SUNLinearSolver solver = nullptr;
  void* cvode = nullptr;
  void* ida = nullptr;
  bool initialised = false;
  std::exception_ptr callback_error;
  std::string solver_message;
  Eigen::SparseMatrix<double> jac;  // df/dx with the system's pattern
  std::vector<sunindextype> pattern_columns, pattern_rows;
  std::vector<int> diagonal;        // positions of the diagonal in jac's value array
  sunindextype upper = 0, lower = 0;
  Eigen::Index nnz = 0;
  int aug_size = 0;
  // Implicit midpoint state kept across integrate() calls: a caller that steps tick by tick (a
  // simulated rig) reuses the factorisation and the predictor instead of redoing them per call.
  bool midpoint_ready = false;
  Eigen::SparseMatrix<double> midpoint_matrix;
  // The Newton matrix's LU (banded or KLU, options.linear_solver), built on the first call.
  std::unique_ptr<internal::NewtonLu<double>> midpoint_lu;
  bool midpoint_factored = false;
  double midpoint_factored_step = 0.0;
  Eigen::VectorXd midpoint_scaling, midpoint_increment, midpoint_end_state;
  bool midpoint_have_increment = false;
  double midpoint_last_dt = 1.0;
  double midpoint_end_time = 0.0;
  std::unique_ptr<RadauIIA> radau;  // created on the first Radau call, kept across calls

  Impl(OdeSystem& s, const IntegratorOptions& o) : system(s), options(o) {
    size = system.size();
    quad_size = system.quadrature_size();
    jac = system.jacobian_pattern();
    jac.makeCompressed();
    if (jac.rows() != size || jac.cols() != size) {
      throw std::invalid_argument("the system's Jacobian pattern is " +
                                  std::to_string(jac.rows()) + " x " + std::to_string(jac.cols()) +
                                  "; expected the system size " + std::to_string(size));
    }
    diagonal.assign(size, -1);
    const int* outer = jac.outerIndexPtr();
    const int* inner = jac.innerIndexPtr();
    for (int c = 0; c < size; ++c) {
      for (int p = outer[c]; p < outer[c + 1]; ++p) {
        if (inner[p] == c) diagonal[c] = p;
        upper = std::max<sunindextype>(upper, c - inner[p]);
        lower = std::max<sunindextype>(lower, inner[p] - c);
      }
      if (diagonal[c] < 0) {
        throw std::invalid_argument("the system's Jacobian pattern lacks the diagonal entry " +
                                    std::to_string(c));
      }
    }
    // CVODE and IDA (without the S variants) have no quadrature module: the quadratures are
    // appended to the state, with their own rows r(t, x) in the residual, a unit diagonal in
    // the Newton matrix (their dependence on x is left out, which does not slow the Newton
    // iteration since x does not depend on q), and tolerances that keep them out of the
    // error test.
    nnz = jac.nonZeros();
    aug_size = size + quad_size;
    pattern_columns.assign(outer, outer + size + 1);
    pattern_rows.assign(inner, inner + nnz);
    for (int i = 0; i < quad_size; ++i) {
      pattern_rows.push_back(size + i);
      pattern_columns.push_back(nnz + i + 1);
      diagonal.push_back(static_cast<int>(nnz) + i);
    }
  }

  ~Impl() {
    if (cvode) CVodeFree(&cvode);
    if (ida) IDAFree(&ida);
    if (solver) SUNLinSolFree(solver);
    if (matrix) SUNMatDestroy(matrix);
    for (N_Vector* v : {&y, &yp, &atol})
      if (*v) N_VDestroy(*v);
  }

  static Eigen::Map<Eigen::VectorXd> map(N_Vector v) {
    return Eigen::Map<Eigen::VectorXd>(N_VGetArrayPointer(v), N_VGetLength(v));
  }
  Eigen::Map<Eigen::VectorXd> states(N_Vector v) const {
    return Eigen::Map<Eigen::VectorXd>(N_VGetArrayPointer(v), size);
  }
  Eigen::Map<Eigen::VectorXd> quads(N_Vector v) const {
    return Eigen::Map<Eigen::VectorXd>(N_VGetArrayPointer(v) + size, quad_size);
  }

  // Copies c0 * jac + cj * I into the SUNDIALS matrix.
  void copy_jacobian(SUNMatrix target, double c0, double cj) {
    const double* values = jac.valuePtr();
    if (options.linear_solver != LinearSolverKind::kBand) {
      sunindextype* columns = SM_INDEXPTRS_S(target);
      sunindextype* rows = SM_INDEXVALS_S(target);
      double* data = SM_DATA_S(target);
      std::copy(pattern_columns.begin(), pattern_columns.end(), columns);
      std::copy(pattern_rows.begin(), pattern_rows.end(), rows);
      for (Eigen::Index p = 0; p < nnz; ++p) data[p] = c0 * values[p];
      for (int i = 0; i < quad_size; ++i) data[nnz + i] = 0.0;
      for (int c = 0; c < aug_size; ++c) data[diagonal[c]] += cj;
    } else {
      SUNMatZero(target);
      for (int c = size; c < aug_size; ++c) SUNBandMatrix_Column(target, c)[0] = cj;
      for (int c = 0; c < size; ++c) {
        double* column = SUNBandMatrix_Column(target, c);
        for (sunindextype p = pattern_columns[c]; p < pattern_columns[c + 1]; ++p) {
          const sunindextype r = pattern_rows[p];
          column[r - c] = c0 * values[p] + (r == c ? cj : 0.0);
        }
      }
    }
  }

  // ---- CVODE callbacks: never throw across the C boundary.
  static int cv_rhs(realtype t, N_Vector y, N_Vector ydot, void* data) {
    auto* self = static_cast<Impl*>(data);
    try {
      Eigen::Map<Eigen::VectorXd> out = self->states(ydot);
      self->system.rhs(t, self->states(y), out);
      if (self->quad_size > 0) {
        Eigen::Map<Eigen::VectorXd> qdot = self->quads(ydot);
        self->system.quadrature(t, self->states(y), qdot);
      }
      return map(ydot).allFinite() ? 0 : 1;  // non-finite: recoverable, the step is cut
    } catch (...) {
      self->callback_error = std::current_exception();
      return -1;
    }
  }
  static int cv_jac(realtype t, N_Vector y, N_Vector, SUNMatrix J, void* data, N_Vector,
                    N_Vector, N_Vector) {
    auto* self = static_cast<Impl*>(data);
    try {
      self->system.jacobian(t, self->states(y), self->jac);
      self->copy_jacobian(J, 1.0, 0.0);
      return 0;
    } catch (...) {
      self->callback_error = std::current_exception();
      return -1;
    }
  }
  // ---- IDA callbacks: F = x' - f(t, x).
  static int ida_res(realtype t, N_Vector y, N_Vector yp, N_Vector r, void* data) {
    auto* self = static_cast<Impl*>(data);
    try {
      const int rc = cv_rhs(t, y, r, data);
      if (rc != 0) return rc;
      map(r) = map(yp) - map(r);
      return 0;
    } catch (...) {
      self->callback_error = std::current_exception();
      return -1;
    }
  }
  static int ida_jac(realtype t, realtype cj, N_Vector y, N_Vector, N_Vector, SUNMatrix J,
                     void* data, N_Vector, N_Vector, N_Vector) {
    auto* self = static_cast<Impl*>(data);
    try {
      self->system.jacobian(t, self->states(y), self->jac);
      self->copy_jacobian(J, -1.0, cj);  // dF/dx + cj dF/dx'
      return 0;
    } catch (...) {
      self->callback_error = std::current_exception();
      return -1;
    }
  }

  void create_common() {
    y = N_VNew_Serial(aug_size, context);
    check_sundials_pointer(y, "N_VNew_Serial");
    atol = N_VNew_Serial(aug_size, context);
    check_sundials_pointer(atol, "N_VNew_Serial");
    if (options.linear_solver != LinearSolverKind::kBand) {
      matrix = SUNSparseMatrix(aug_size, aug_size, nnz + quad_size, CSC_MAT, context);
      check_sundials_pointer(matrix, "SUNSparseMatrix");
      solver = SUNLinSol_KLU(y, matrix, context);
      check_sundials_pointer(solver, "SUNLinSol_KLU");
    } else {
      matrix = SUNBandMatrix(aug_size, upper, lower, context);
      check_sundials_pointer(matrix, "SUNBandMatrix");
      solver = SUNLinSol_Band(y, matrix, context);
      check_sundials_pointer(solver, "SUNLinSol_Band");
    }
    if (options.atol.size() == size) {
      states(atol) = options.atol;
    } else {
      states(atol).setConstant(options.atol_scalar);
    }
    quads(atol).setConstant(1e100);  // quadratures stay out of the error test
  }

  void setup_cvode(double t0, const Eigen::VectorXd& x0) {
    if (!initialised) {
      create_common();
      states(y) = x0;
      quads(y).setZero();
      cvode = CVodeCreate(CV_BDF, context);
      check_sundials_pointer(cvode, "CVodeCreate");
      check_sundials_flag(CVodeSetErrHandlerFn(cvode, store_error_message, &solver_message),
                          "CVodeSetErrHandlerFn");
      check_sundials_flag(CVodeInit(cvode, cv_rhs, t0, y), "CVodeInit");
      check_sundials_flag(CVodeSetUserData(cvode, this), "CVodeSetUserData");
      check_sundials_flag(CVodeSVtolerances(cvode, options.rtol, atol), "CVodeSVtolerances");
      check_sundials_flag(CVodeSetLinearSolver(cvode, solver, matrix), "CVodeSetLinearSolver");
      check_sundials_flag(CVodeSetJacFn(cvode, cv_jac), "CVodeSetJacFn");
      check_sundials_flag(CVodeSetMaxOrd(cvode, options.max_order), "CVodeSetMaxOrd");
      check_sundials_flag(CVodeSetStabLimDet(cvode, options.stability_limit_detection),
                          "CVodeSetStabLimDet");
      const long per_call = std::min<long>(options.max_steps, 100000000L);
      check_sundials_flag(CVodeSetMaxNumSteps(cvode, per_call), "CVodeSetMaxNumSteps");
      if (options.max_step > 0.0)
        check_sundials_flag(CVodeSetMaxStep(cvode, options.max_step), "CVodeSetMaxStep");
      initialised = true;
    } else {
      states(y) = x0;
      quads(y).setZero();
      check_sundials_flag(CVodeReInit(cvode, t0, y), "CVodeReInit");
    }
    if (options.initial_step > 0.0)
      check_sundials_flag(CVodeSetInitStep(cvode, options.initial_step), "CVodeSetInitStep");
  }

  void setup_ida(double t0, const Eigen::VectorXd& x0) {
    Eigen::VectorXd xdot(size), qdot(quad_size);
    system.rhs(t0, x0, xdot);  // consistent x'(t0) = f(t0, x0)
    if (quad_size > 0) system.quadrature(t0, x0, qdot);
    if (!initialised) {
      create_common();
      yp = N_VNew_Serial(aug_size, context);
      check_sundials_pointer(yp, "N_VNew_Serial");
      states(y) = x0;
      quads(y).setZero();
      states(yp) = xdot;
      quads(yp) = qdot;
      ida = IDACreate(context);
      check_sundials_pointer(ida, "IDACreate");
      check_sundials_flag(IDASetErrHandlerFn(ida, store_error_message, &solver_message),
                          "IDASetErrHandlerFn");
      check_sundials_flag(IDAInit(ida, ida_res, t0, y, yp), "IDAInit");
      check_sundials_flag(IDASetUserData(ida, this), "IDASetUserData");
      check_sundials_flag(IDASVtolerances(ida, options.rtol, atol), "IDASVtolerances");
      check_sundials_flag(IDASetLinearSolver(ida, solver, matrix), "IDASetLinearSolver");
      check_sundials_flag(IDASetJacFn(ida, ida_jac), "IDASetJacFn");
      check_sundials_flag(IDASetMaxOrd(ida, options.max_order), "IDASetMaxOrd");
      const long per_call = std::min<long>(options.max_steps, 100000000L);
      check_sundials_flag(IDASetMaxNumSteps(ida, per_call), "IDASetMaxNumSteps");
      if (options.max_step > 0.0)
        check_sundials_flag(IDASetMaxStep(ida, options.max_step), "IDASetMaxStep");
      initialised = true;
    } else {
      states(y) = x0;
      quads(y).setZero();
      states(yp) = xdot;
      quads(yp) = qdot;
      check_sundials_flag(IDAReInit(ida, t0, y, yp), "IDAReInit");
    }
    if (options.initial_step > 0.0)
      check_sundials_flag(IDASetInitStep(ida, options.initial_step), "IDASetInitStep");
  }

  // The statistics getters of CVODE and IDA have the same signatures: one table each.
  struct StatsGetters {
    int (*steps)(void*, long*);
    int (*rhs)(void*, long*);
    int (*jacobians)(void*, long*);
    int (*setups)(void*, long*);
    int (*iterations)(void*, long*);
    int (*convergence_failures)(void*, long*);
    int (*error_test_failures)(void*, long*);
    int (*last_step)(void*, sunrealtype*);
    int (*last_order)(void*, int*);
    int (*current_time)(void*, sunrealtype*);
  };
  static constexpr StatsGetters kCvodeGetters{
      CVodeGetNumSteps, CVodeGetNumRhsEvals, CVodeGetNumJacEvals, CVodeGetNumLinSolvSetups,
      CVodeGetNumNonlinSolvIters, CVodeGetNumNonlinSolvConvFails, CVodeGetNumErrTestFails,
      CVodeGetLastStep, CVodeGetLastOrder, CVodeGetCurrentTime};
  static constexpr StatsGetters kIdaGetters{
      IDAGetNumSteps, IDAGetNumResEvals, IDAGetNumJacEvals, IDAGetNumLinSolvSetups,
      IDAGetNumNonlinSolvIters, IDAGetNumNonlinSolvConvFails, IDAGetNumErrTestFails,
      IDAGetLastStep, IDAGetLastOrder, IDAGetCurrentTime};

  static void fill_stats(void* solver, const StatsGetters& get, IntegratorStats& stats) {
    long value = 0;
    get.steps(solver, &value);
    stats.steps = value;
    get.rhs(solver, &value);
    stats.rhs_evaluations = value;
    get.jacobians(solver, &value);
    stats.jacobian_evaluations = value;
    get.setups(solver, &value);
    stats.linear_setups = value;
    get.iterations(solver, &value);
    stats.nonlinear_iterations = value;
    get.convergence_failures(solver, &value);
    stats.nonlinear_convergence_failures = value;
    get.error_test_failures(solver, &value);
    stats.error_test_failures = value;
    get.last_step(solver, &stats.last_step);
    get.last_order(solver, &stats.last_order);
    get.current_time(solver, &stats.time_reached);
  }

  [[noreturn]] void fail(const char* function, int flag, const IntegratorStats& stats) {
    if (callback_error) {
      std::exception_ptr error = callback_error;
      callback_error = nullptr;
      std::rethrow_exception(error);
    }
    std::ostringstream message;
    message << function << " failed with flag " << flag << " at t = " << stats.time_reached
            << " s (last step " << stats.last_step << " s, " << stats.steps << " steps)";
    if (!solver_message.empty()) message << ": " << solver_message;
    throw std::runtime_error(message.str());
  }
};

Integrator::Integrator(OdeSystem& system, const IntegratorOptions& options)
    : system_(system), options_(options) {
  options_.validate(system.size());
}

Integrator::~Integrator() = default;

Eigen::VectorXd Integrator::integrate(double t0, const Eigen::VectorXd& x0,
                                      const std::vector<double>& output_times,
                                      const IntegratorObserver& observer) {
  const int size = system_.size();
  if (x0.size() != size) {
    throw std::invalid_argument("x0 has " + std::to_string(x0.size()) +
                                " entries; expected the system size " + std::to_string(size));
  }
  require_finite("x0", x0, "state units");
  require_finite("t0", t0, "s");
  if (output_times.empty()) throw std::invalid_argument("output_times is empty");
  double previous = t0;
  for (size_t i = 0; i < output_times.size(); ++i) {
    const double t = output_times[i];
    require_finite("output_times[" + std::to_string(i) + "]", t, "s");
    if (t < previous || (i > 0 && t <= previous)) {
      throw std::invalid_argument("output_times must increase from t0 = " + format_value(t0) +
                                  " s; entry " + std::to_string(i) + " is " + format_value(t) +
                                  " s");
    }
    previous = t;
  }
  if (!impl_) impl_ = std::make_unique<Impl>(system_, options_);
  Impl& impl = *impl_;
  stats_ = IntegratorStats{};
  stats_.time_reached = t0;
  const int quad_size = impl.quad_size;
  Eigen::VectorXd state = x0;
  Eigen::VectorXd quad = Eigen::VectorXd::Zero(quad_size);

  size_t first = 0;
  if (output_times[0] == t0) {
    if (observer) observer(t0, state, quad);
    first = 1;
  }

  if (options_.method == IntegratorMethod::kCvode || options_.method == IntegratorMethod::kIda) {
    const bool cvode = options_.method == IntegratorMethod::kCvode;
    if (cvode) {
      impl.setup_cvode(t0, x0);
    } else {
      impl.setup_ida(t0, x0);
    }
    const char* function = cvode ? "CVode" : "IDASolve";
    for (size_t i = first; i < output_times.size(); ++i) {
      double reached = t0;
      const int flag =
          cvode ? CVode(impl.cvode, output_times[i], impl.y, &reached, CV_NORMAL)
                : IDASolve(impl.ida, output_times[i], &reached, impl.y, impl.yp, IDA_NORMAL);
      Impl::fill_stats(cvode ? impl.cvode : impl.ida,
                       cvode ? Impl::kCvodeGetters : Impl::kIdaGetters, stats_);
      if (flag < 0) impl.fail(function, flag, stats_);
      if (stats_.steps > options_.max_steps) {
        impl.fail((std::string(function) + " (step budget IntegratorOptions.max_steps)").c_str(),
                  -1, stats_);
      }
      state = impl.states(impl.y);
      quad = impl.quads(impl.y);
      if (observer) observer(output_times[i], state, quad);
    }
    return state;
  }

  if (options_.method == IntegratorMethod::kRadau) {
    if (first == output_times.size()) return state;
    if (!impl.radau) impl.radau = std::make_unique<RadauIIA>(system_, options_);
    return impl.radau->integrate(t0, x0, std::vector<double>(output_times.begin() + first,
                                                              output_times.end()),
                                 observer, stats_);
  }

  // ---- Implicit midpoint with modified Newton ---------------------------------------------------
  Eigen::SparseMatrix<double>& jac = impl.jac;
  if (!impl.midpoint_ready) {
    impl.midpoint_matrix = jac;
    impl.midpoint_matrix.makeCompressed();
    impl.midpoint_lu =
        std::make_unique<internal::NewtonLu<double>>(impl.midpoint_matrix, options_.linear_solver);
    impl.midpoint_scaling = Eigen::VectorXd::Ones(size);
    impl.midpoint_increment = Eigen::VectorXd::Zero(size);
    impl.midpoint_ready = true;
  }
  Eigen::SparseMatrix<double>& newton_matrix = impl.midpoint_matrix;
  internal::NewtonLu<double>& lu = *impl.midpoint_lu;
  bool& factored = impl.midpoint_factored;
  double& factored_step = impl.midpoint_factored_step;
  Eigen::VectorXd next(size), mid(size), residual(size), delta(size), weights(size);
  Eigen::VectorXd& scaling = impl.midpoint_scaling;
  Eigen::VectorXd qdot(quad_size);
  Eigen::VectorXd& increment = impl.midpoint_increment;
  // The predictor carries over only when this call continues the last one.
  bool& have_increment = impl.midpoint_have_increment;
  have_increment = have_increment && t0 == impl.midpoint_end_time &&
                   impl.midpoint_end_state.size() == size && x0 == impl.midpoint_end_state;
  double& last_dt = impl.midpoint_last_dt;
  const Eigen::VectorXd atol = options_.atol.size() == size
                                   ? options_.atol
                                   : Eigen::VectorXd::Constant(size, options_.atol_scalar);
  auto factor = [&](double t_mid, double dt) {
    system_.jacobian(t_mid, mid, jac);
    ++stats_.jacobian_evaluations;
    // Equilibrate with the error weights W: factor W (I - dt/2 J) W^-1, whose entries are
    // dimensionless; the states span many orders of magnitude (strains against momenta).
    scaling = weights;
    const double* values = jac.valuePtr();
    double* target = newton_matrix.valuePtr();
    const int* outer = newton_matrix.outerIndexPtr();
    const int* inner = newton_matrix.innerIndexPtr();
    for (int c = 0; c < size; ++c) {
      for (int p = outer[c]; p < outer[c + 1]; ++p) {
        const int r = inner[p];
        target[p] = (r == c ? 1.0 : 0.0) - 0.5 * dt * values[p] * scaling[r] / scaling[c];
      }
    }
    const bool factorised = lu.factor(newton_matrix);
    ++stats_.linear_setups;
    if (!factorised) {
      std::ostringstream message;
      message << "implicit midpoint: the Newton matrix is singular at t = " << stats_.time_reached
              << " s (step " << dt << " s)";
      throw std::runtime_error(message.str());
    }
    factored = true;
    factored_step = dt;
  };

  double t = t0;
  for (size_t i = first; i < output_times.size(); ++i) {
    const double target_time = output_times[i];
    const long substeps =
        std::max(1L, static_cast<long>(std::ceil((target_time - t) / options_.midpoint_step -
                                                 1e-9)));
    const double start = t;
    for (long m = 1; m <= substeps; ++m) {
      const double t_next = m == substeps ? target_time
                                          : start + (target_time - start) * m / substeps;
      const double dt = t_next - t;
      const double t_mid = t + 0.5 * dt;
      weights = 1.0 / (options_.rtol * state.array().abs() + atol.array());
      if (!factored || std::abs(dt - factored_step) > 0.05 * factored_step) {
        mid = state;
        factor(t_mid, dt);
      }
      bool converged = false;
      bool fresh = false;
      int iterations = 0;
      double last_norm = 0.0;
      for (int attempt = 0; attempt < 2 && !converged; ++attempt) {
        // Predictor: the previous step's increment (the explicit Euler step would be useless
        // on the stiff waves, where dt |lambda| >> 1).
        next = state;
        if (have_increment) next += (dt / last_dt) * increment;
        last_norm = 0.0;
        for (iterations = 1; iterations <= options_.newton_max_iterations; ++iterations) {
          mid = 0.5 * (state + next);
          system_.rhs(t_mid, mid, residual);
          ++stats_.rhs_evaluations;
          ++stats_.nonlinear_iterations;
          residual = next - state - dt * residual;
          residual.array() *= scaling.array();
          delta = residual;
          lu.solve(delta.data());
          delta.array() /= scaling.array();
          next -= delta;
          const double norm = std::sqrt((delta.array() * weights.array()).square().mean());
          if (!std::isfinite(norm)) break;
          if (norm <= options_.newton_tolerance) {
            converged = true;
            break;
          }
          if (iterations > 1 && norm > 0.9 * last_norm) break;  // not contracting
          last_norm = norm;
        }
        if (!converged) {
          ++stats_.nonlinear_convergence_failures;
          if (fresh) break;
          mid = 0.5 * (state + next);
          if (!next.allFinite()) mid = state;
          factor(t_mid, dt);
          fresh = true;
        }
      }
      if (!converged) {
        std::ostringstream message;
        message << "implicit midpoint: Newton did not converge at t = " << t << " s (step " << dt
                << " s) after " << iterations << " iterations with a fresh Jacobian; last "
                << "weighted increment " << last_norm << " (tolerance "
                << options_.newton_tolerance << ")";
        throw std::runtime_error(message.str());
      }
      // A step that needed many iterations asks for a fresh Jacobian next time.
      if (iterations > 4) factored = false;
      mid = 0.5 * (state + next);
      if (quad_size > 0) {
        system_.quadrature(t_mid, mid, qdot);
        quad += dt * qdot;  // midpoint rule: exact discrete energy balance
      }
      increment = next - state;
      last_dt = dt;
      have_increment = true;
      state = next;
      t = t_next;
      ++stats_.steps;
      stats_.last_step = dt;
      stats_.last_order = 2;
      stats_.time_reached = t;
      if (stats_.steps > options_.max_steps) {
        std::ostringstream message;
        message << "implicit midpoint: the step budget max_steps = " << options_.max_steps
                << " is exhausted at t = " << t << " s (step " << dt << " s)";
        throw std::runtime_error(message.str());
      }
    }
    if (observer) observer(target_time, state, quad);
  }
  impl.midpoint_end_time = t;
  impl.midpoint_end_state = state;
  return state;
}

IntegrationResult Integrator::integrate_store(double t0, const Eigen::VectorXd& x0,
                                              const std::vector<double>& output_times) {
  IntegrationResult result;
  const long T = static_cast<long>(output_times.size());
  result.time.resize(T);
  result.states.resize(T, system_.size());
  result.quadratures.resize(T, system_.quadrature_size());
  long row = 0;
  integrate(t0, x0, output_times,
            [&](double t, const Eigen::VectorXd& x, const Eigen::VectorXd& q) {
              result.time[row] = t;
              result.states.row(row) = x.transpose();
              if (q.size() > 0) result.quadratures.row(row) = q.transpose();
              ++row;
            });
  result.stats = stats_;
  return result;
}

}  // namespace phrod
