#include "phrod/rod/cosserat_dynamics.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include "phrod/core/so3.hpp"
#include "phrod/core/validation.hpp"
#include "rod/cosserat_ode.hpp"

namespace phrod {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

void CosseratDynamicsOptions::validate() const {
  require_count("CosseratDynamicsOptions.points", points, 2, 100000);
  require_positive("CosseratDynamicsOptions.time_step", time_step, "s");
  require_in_range("CosseratDynamicsOptions.alpha", alpha, -0.5, 0.0, "");
  require_symmetric_psd("CosseratDynamicsOptions.kelvin_voigt_shear", kelvin_voigt_shear, "N s");
  require_symmetric_psd("CosseratDynamicsOptions.kelvin_voigt_bending", kelvin_voigt_bending,
                        "N m^2 s");
  require_symmetric_psd("CosseratDynamicsOptions.drag", drag, "kg/m^2");
  require_finite("CosseratDynamicsOptions.gravity", gravity, "m/s^2");
  require_count("CosseratDynamicsOptions.max_iterations", max_iterations, 1, 1000);
  // 0 = automatic; at most one segment per grid interval (the interfaces are grid points).
  require_count("CosseratDynamicsOptions.shooting_segments", shooting_segments, 0, points - 1);
  require_in_range("CosseratDynamicsOptions.tolerance", tolerance, 1e-15, 1e-2, "");
  require_in_range("CosseratDynamicsOptions.time_error_fraction", time_error_fraction, 0.0, 0.1,
                   "");
  if (spatial_scheme != SpatialScheme::kRk4 && spatial_scheme != SpatialScheme::kMidpoint &&
      spatial_scheme != SpatialScheme::kEuler) {
    throw std::invalid_argument(
        "CosseratDynamicsOptions.spatial_scheme is invalid: it must be rk4, midpoint or euler");
  }
}

namespace {

// Eq. (17) and its variational equations: cosserat_ode.hpp.
using State = internal::CosseratPoint;
template <int Cols>
using TangentOf = internal::CosseratTangent<Cols>;
using Tangent = TangentOf<6>;
/// Unknowns of an interior segment's start in multiple shooting: theta, n, m, q, w.
constexpr int kInterfaceSize = 15;
using InterfaceTangent = TangentOf<kInterfaceSize>;
using Constants = internal::CosseratOdeConstants;
using internal::mul_hat;

/// The constants of one shot from the solver's fields (c0 = 0 and the static solves at rest).
Constants shot_constants(const CosseratDynamicsOptions& options, const Eigen::Matrix3d& se_solve,
                         const Eigen::Matrix3d& bt_solve, const Eigen::Matrix3d& rhoJ,
                         const Eigen::Vector3d& Kse_vstar, const Eigen::Vector3d& Kbt_ustar,
                         double rhoA, double c0, bool has_drag) {
  Constants k;
  k.se_solve = se_solve;
  k.bt_solve = bt_solve;
  k.Bse = options.kelvin_voigt_shear;
  k.Bbt = options.kelvin_voigt_bending;
  k.C = options.drag;
  k.rhoJ = rhoJ;
  k.Kse_vstar = Kse_vstar;
  k.Kbt_ustar = Kbt_ustar;
  k.f = rhoA * options.gravity;
  k.l.setZero();
  k.v_star.setZero();  // the dynamic form carries v*, u* in the stage constants
  k.u_star.setZero();
  k.rhoA = rhoA;
  k.c0 = c0;
  k.has_drag = has_drag;
  return k;
}

void axpy(const State& y, double step, const State& k, State& out) {
  out.p = y.p + step * k.p;
  out.R = y.R + step * k.R;
  out.n = y.n + step * k.n;
  out.m = y.m + step * k.m;
  out.q = y.q + step * k.q;
  out.w = y.w + step * k.w;
}

template <int Cols>
void axpy(const TangentOf<Cols>& y, double step, const TangentOf<Cols>& k, TangentOf<Cols>& out) {
  out.dp = y.dp + step * k.dp;
  for (int j = 0; j < Cols; ++j) out.dR[j] = y.dR[j] + step * k.dR[j];
  out.dn = y.dn + step * k.dn;
  out.dm = y.dm + step * k.dm;
  out.dq = y.dq + step * k.dq;
  out.dw = y.dw + step * k.dw;
}

void add(State& y, double weight, const State& k) {
  y.p += weight * k.p;
  y.R += weight * k.R;
  y.n += weight * k.n;
  y.m += weight * k.m;
  y.q += weight * k.q;
  y.w += weight * k.w;
}

template <int Cols>
void add(TangentOf<Cols>& y, double weight, const TangentOf<Cols>& k) {
  y.dp += weight * k.dp;
  for (int j = 0; j < Cols; ++j) y.dR[j] += weight * k.dR[j];
  y.dn += weight * k.dn;
  y.dm += weight * k.dm;
  y.dq += weight * k.dq;
  y.dw += weight * k.dw;
}

/// The per-stage arrays of one integration pass along s: the BDF-alpha history and constants
/// of every stage (null at rest: the rest values are used), and the stage outputs written.
template <class Values, class StageConstants>
struct StageArrays {
  const Values* history;
  const StageConstants* constants;
  const Values& rest_history;
  const StageConstants& rest_constants;
  Values* trial;
  Eigen::Vector3d* stage_position;
};

/// Integrates eq. (17) (and, when `tangent` is set, its variational equations) over the grid
/// intervals [first, last) from the state `y` at grid point `first`, with `per_interval` stages
/// of the scheme per interval of length h; `record(i)` stores grid point i after each interval.
/// Shared by single shooting (one pass over [0, points - 1)) and every multiple-shooting
/// segment. Allocation-free.
template <class Values, class StageConstants, class TangentType, class Record>
PHROD_INLINE void integrate_intervals(const Constants& k, int per_interval, double h, int first,
                                      int last, const StageArrays<Values, StageConstants>& arrays,
                                      State& y, TangentType* tangent, Record&& record) {
  State k1, k2, k3, k4, stage;
  TangentType dk1, dk2, dk3, dk4, dstage;
  TangentType* d1 = tangent ? &dk1 : nullptr;
  TangentType* d2 = tangent ? &dk2 : nullptr;
  TangentType* d3 = tangent ? &dk3 : nullptr;
  TangentType* d4 = tangent ? &dk4 : nullptr;
  const TangentType* ds = tangent ? &dstage : nullptr;
  constexpr int kCols = decltype(TangentType::dn)::ColsAtCompileTime;
  // The residual-only shots take the inlined path; the variational shots the general one.
  auto stage_eval = [&k](const Values& history, const StageConstants& constants, const State& state,
                         State& derivative, Values& out, const TangentType* dstate,
                         TangentType* dderivative) {
    if (dderivative) {
      internal::cosserat_rhs_variation(k, history, constants, state, derivative, out, dstate,
                                       dderivative);
    } else {
      internal::cosserat_rhs(k, history, constants, state, derivative, out);
    }
  };
  const Values& rest_history = arrays.rest_history;
  const StageConstants& rest_constants = arrays.rest_constants;
  for (int interval = first; interval < last; ++interval) {
    const std::size_t base = static_cast<std::size_t>(per_interval) * interval;
    const Values* hist = arrays.history ? &arrays.history[base] : nullptr;
    const StageConstants* cst = arrays.constants ? &arrays.constants[base] : nullptr;
    Values* trial = &arrays.trial[base];
    Eigen::Vector3d* stage_position = &arrays.stage_position[base];
    // Each stage has its own BDF-alpha history (the stage values are the unknowns of the time
    // discretisation).
    stage_position[0] = y.p;
    stage_eval(hist ? hist[0] : rest_history, cst ? cst[0] : rest_constants, y, k1, trial[0],
               tangent, d1);
    if (per_interval == 1) {
      // Explicit Euler (the scheme of the published examples of ref. [8]).
      add(y, h, k1);
      if (tangent) add(*tangent, h, dk1);
    } else if (per_interval == 2) {
      // Explicit midpoint rule: stages at s_i and s_i + h/2.
      axpy(y, 0.5 * h, k1, stage);
      if (tangent) axpy(*tangent, 0.5 * h, dk1, dstage);
      stage_position[1] = stage.p;
      stage_eval(hist ? hist[1] : rest_history, cst ? cst[1] : rest_constants, stage, k2, trial[1],
                 ds, d2);
      add(y, h, k2);
      if (tangent) add(*tangent, h, dk2);
    } else {
      // Classic RK4.
      axpy(y, 0.5 * h, k1, stage);
      if (tangent) axpy(*tangent, 0.5 * h, dk1, dstage);
      stage_position[1] = stage.p;
      stage_eval(hist ? hist[1] : rest_history, cst ? cst[1] : rest_constants, stage, k2, trial[1],
                 ds, d2);
      axpy(y, 0.5 * h, k2, stage);
      if (tangent) axpy(*tangent, 0.5 * h, dk2, dstage);
      stage_position[2] = stage.p;
      stage_eval(hist ? hist[2] : rest_history, cst ? cst[2] : rest_constants, stage, k3, trial[2],
                 ds, d3);
      axpy(y, h, k3, stage);
      if (tangent) axpy(*tangent, h, dk3, dstage);
      stage_position[3] = stage.p;
      stage_eval(hist ? hist[3] : rest_history, cst ? cst[3] : rest_constants, stage, k4, trial[3],
                 ds, d4);
      const double weight = h / 6.0;
      y.p += weight * (k1.p + 2.0 * k2.p + 2.0 * k3.p + k4.p);
      y.R += weight * (k1.R + 2.0 * k2.R + 2.0 * k3.R + k4.R);
      y.n += weight * (k1.n + 2.0 * k2.n + 2.0 * k3.n + k4.n);
      y.m += weight * (k1.m + 2.0 * k2.m + 2.0 * k3.m + k4.m);
      y.q += weight * (k1.q + 2.0 * k2.q + 2.0 * k3.q + k4.q);
      y.w += weight * (k1.w + 2.0 * k2.w + 2.0 * k3.w + k4.w);
      if (tangent) {
        tangent->dp += weight * (dk1.dp + 2.0 * dk2.dp + 2.0 * dk3.dp + dk4.dp);
        for (int j = 0; j < kCols; ++j) {
          tangent->dR[j] += weight * (dk1.dR[j] + 2.0 * dk2.dR[j] + 2.0 * dk3.dR[j] + dk4.dR[j]);
        }
        tangent->dn += weight * (dk1.dn + 2.0 * dk2.dn + 2.0 * dk3.dn + dk4.dn);
        tangent->dm += weight * (dk1.dm + 2.0 * dk2.dm + 2.0 * dk3.dm + dk4.dm);
        tangent->dq += weight * (dk1.dq + 2.0 * dk2.dq + 2.0 * dk3.dq + dk4.dq);
        tangent->dw += weight * (dk1.dw + 2.0 * dk2.dw + 2.0 * dk3.dw + dk4.dw);
      }
    }
    // As StaticsSolver: project R back onto SO(3) (so3.hpp); the RK4 interval leaves R'R - I at
    // the ~1e-13 level, so one Newton-Schulz step brings it to round-off.
    orthonormalize(y.R);
    record(interval + 1);
  }
}

/// The tangents of the base-wrench unknowns at s = 0: dn = [I 0], dm = [0 I], the rest zero.
void start_base_wrench_tangent(Tangent& tangent) {
  tangent.dp.setZero();
  for (auto& dR : tangent.dR) dR.setZero();
  tangent.dn.setZero();
  tangent.dm.setZero();
  tangent.dq.setZero();
  tangent.dw.setZero();
  tangent.dn.leftCols<3>().setIdentity();
  tangent.dm.rightCols<3>().setIdentity();
}

/// Backtracking on |residual| along a Newton direction: halves the step (up to 12 times) until
/// the residual norm falls by 1e-4 of the fraction taken; `shoot_at(fraction)` evaluates the
/// residual norm at that fraction of the step. True when the residual decreased.
template <typename ShootAt>
bool backtrack_along_step(ShootAt&& shoot_at, double old_norm, double& fraction,
                          double& residual_norm) {
  for (int halving = 0; halving < 12 && !(std::isfinite(residual_norm) &&
                                          residual_norm < (1.0 - 1e-4 * fraction) * old_norm);
       ++halving) {
    fraction *= 0.5;
    residual_norm = shoot_at(fraction);
  }
  return std::isfinite(residual_norm) && residual_norm < old_norm;
}

int stages_of(SpatialScheme scheme) {
  switch (scheme) {
    case SpatialScheme::kEuler:
      return 1;
    case SpatialScheme::kMidpoint:
      return 2;
    default:
      return 4;
  }
}

std::string describe_time(double time) { return format_value(time) + " s"; }

/// Newton contraction |r_new| / |r_old| above which the Broyden-updated Jacobian is replaced
/// by a fresh variational one (measured on the steel release: 0.25 refreshes 0.7 times per
/// step, 0.5 about 0.1 times, for ~10% fewer shots overall).
constexpr double kSlowContraction = 0.5;

/// Largest number of continuation substeps of the fallback (2, 4, ..., this).
constexpr int kMaxContinuationSubsteps = 64;

/// Ridge of the linear predictor's normal equations, relative to their mean diagonal.
constexpr double kPredictorRidge = 1e-12;

/// The one Newton iteration of the shooting BVP (single and multiple shooting): each iteration
/// solves with the current (exact or Broyden-updated) Jacobian, stops when the scaled
/// correction is within the tolerance, re-linearises when a Broyden step increased the
/// residual, backtracks (backtrack_along_step) when an exact step did (or, `damped`, when it
/// did not decrease it enough), and re-linearises after a slow contraction (kSlowContraction),
/// otherwise updates the Jacobian by Broyden's rank-one formula. `Problem` supplies, for its
/// unknowns `Vector` (storage owned by the caller: no allocation here):
///   double shoot(const Vector& x, bool with_jacobian)  the residual norm at x;
///   void relinearize()              take the Jacobian of the last variational shot;
///   void save_residual()            keep the residual of the current iterate (Broyden's y);
///   void newton_step(Vector& step)  step = -J^-1 r at the current iterate;
///   double correction_norm(const Vector& step), double tolerance(const Vector& x);
///   void accept(Vector& x)          after an accepted iterate (retractions);
///   void broyden(Vector& step, double fraction)  the rank-one update along fraction * step;
///   double final_correction_norm()  |J^-1 r| after the last iteration.
/// `residual_norm` holds the residual norm at x on entry (the caller's first shot).
template <class Problem, class Vector>
bool shooting_newton(Problem& problem, Vector& x, Vector& trial, Vector& step, bool fresh,
                     bool damped, int max_iterations, int& iterations, long& total_iterations,
                     double& residual_norm, double& correction_norm) {
  for (int iteration = 0; iteration < max_iterations; ++iteration) {
    if (!std::isfinite(residual_norm)) return false;
    problem.save_residual();
    const double old_norm = residual_norm;
    problem.newton_step(step);
    if (!step.allFinite()) return false;
    correction_norm = problem.correction_norm(step);
    if (correction_norm <= problem.tolerance(x)) return true;
    ++iterations;
    ++total_iterations;
    double fraction = 1.0;
    trial = x + step;
    residual_norm = problem.shoot(trial, false);
    const bool increased = !(std::isfinite(residual_norm) && residual_norm < old_norm);
    if (increased && !fresh) {
      // The Broyden-updated Jacobian misled the step: re-linearise at the current iterate.
      residual_norm = problem.shoot(x, true);
      if (!std::isfinite(residual_norm)) return false;
      problem.relinearize();
      fresh = true;
      continue;
    }
    if (increased || (damped && residual_norm > (1.0 - 1e-4) * old_norm)) {
      // Backtracking on |residual| along the exact Newton direction.
      const auto shoot_at = [&](double taken) {
        trial = x + taken * step;
        return problem.shoot(trial, false);
      };
      if (!backtrack_along_step(shoot_at, old_norm, fraction, residual_norm)) {
        // No decrease along the Newton direction: restore the state of `x` and stop.
        residual_norm = problem.shoot(x, false);
        return false;
      }
    }
    x = trial;
    problem.accept(x);
    if (residual_norm > kSlowContraction * old_norm) {
      // Slow contraction: re-linearise at the new iterate.
      residual_norm = problem.shoot(x, true);
      if (!std::isfinite(residual_norm)) return false;
      problem.relinearize();
      fresh = true;
    } else {
      problem.broyden(step, fraction);
      fresh = false;
    }
  }
  correction_norm = problem.final_correction_norm();
  return correction_norm <= problem.tolerance(x);
}

}  // namespace

CosseratDynamics::CosseratDynamics(const RodParams& rod, const CosseratDynamicsOptions& options)
    : rod_(rod), options_(options) {
  rod_.validate();
  options_.validate();
  const double dt = options_.time_step;
  const double alpha = options_.alpha;
  c0_ = (1.5 + alpha) / (dt * (1.0 + alpha));  // BDF-alpha coefficients (ref. [8])
  c1_ = -2.0 / dt;
  c2_ = (0.5 + alpha) / (dt * (1.0 + alpha));
  d1_ = alpha / (1.0 + alpha);
  Kse_ = rod_.Kse();
  Kbt_ = rod_.Kbt();
  rhoJ_ = rod_.rotational_inertia_per_length();
  rhoA_ = rod_.mass_per_length();
  se_solve_ = (Kse_ + c0_ * options_.kelvin_voigt_shear).inverse();
  bt_solve_ = (Kbt_ + c0_ * options_.kelvin_voigt_bending).inverse();
  se_static_solve_ = Kse_.inverse();
  bt_static_solve_ = Kbt_.inverse();
  Kse_vstar_ = Kse_ * rod_.v_star;
  Kbt_ustar_ = Kbt_ * rod_.u_star;

  const int points = options_.points;
  stages_per_interval_ = stages_of(options_.spatial_scheme);
  const std::size_t stages =
      static_cast<std::size_t>(stages_per_interval_) * static_cast<std::size_t>(points - 1);
  // Quadrature weights of the stage values (sum 1 per interval): RK4 1,2,2,1 / 6; midpoint rule
  // 0,1; left rectangle rule for Euler.
  if (stages_per_interval_ == 4) {
    stage_weights_ = {1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0};
  } else if (stages_per_interval_ == 2) {
    stage_weights_ = {0.0, 1.0};
  } else {
    stage_weights_ = {1.0};
  }
  const StageValues zero{Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(),
                         Eigen::Vector3d::Zero()};
  for (auto* values : {&trial_, &current_, &previous_, &rate_, &history_}) {
    values->assign(stages, zero);
  }
  trial_stage_position_.assign(stages, Eigen::Vector3d::Zero());
  constants_.assign(stages, StageConstants{Kse_vstar_, Kbt_ustar_});
  has_drag_ = options_.drag.cwiseAbs().maxCoeff() > 0.0;
  stage_position_.assign(stages, Eigen::Vector3d::Zero());
  trial_position_.setZero(points, 3);
  trial_force_.setZero(points, 3);
  trial_moment_.setZero(points, 3);
  trial_rotation_.assign(points, Eigen::Matrix3d::Identity());
  position_ = trial_position_;
  force_ = trial_force_;
  moment_ = trial_moment_;
  rotation_ = trial_rotation_;

  // Multiple shooting: M segments of about equal length, their ends at grid points.
  segments_ = options_.shooting_segments;
  if (segments_ == 0) {
    const double layers = rod_.length / boundary_layer_length();
    segments_ = static_cast<int>(std::ceil(layers / kAutomaticSegmentLayers - 1e-12));
    segments_ = std::max(1, std::min(segments_, points - 1));
  }
  segment_start_.resize(static_cast<std::size_t>(segments_) + 1);
  for (int segment = 0; segment <= segments_; ++segment) {
    segment_start_[static_cast<std::size_t>(segment)] =
        static_cast<int>(std::lround(static_cast<double>(segment) * (points - 1) / segments_));
  }
  if (segments_ > 1) {
    const double L = rod_.length;
    const double EI = std::min(Kbt_(0, 0), Kbt_(1, 1));
    // Interface rows in force units (file comment): a rotation mismatch theta costs the moment
    // EI theta / L over the rod, a velocity mismatch the displacement it makes in one step.
    rotation_scale_ = EI / (L * L);
    velocity_scale_ = EI * dt / (L * L * L);
    angular_velocity_scale_ = EI * dt / (L * L);
    const Eigen::Index size = 6 + kInterfaceSize * (segments_ - 1);
    interface_rotation_.assign(static_cast<std::size_t>(segments_), Eigen::Matrix3d::Identity());
    previous_interface_rotation_ = interface_rotation_;
    previous_interface_values_.setZero(size);
    for (auto* vector : {&segment_unknowns_, &segment_trial_, &segment_step_, &segment_residual_,
                         &segment_old_residual_}) {
      vector->setZero(size);
    }
    segment_row_.setZero(size);
    segment_trial_jacobian_.setZero(size, size);
    segment_inverse_.setZero(size, size);
    segment_jacobian_lu_ = Eigen::PartialPivLU<Eigen::MatrixXd>(size);
  }
}

double CosseratDynamics::boundary_layer_length() const {
  // Linearised eq. (17) about the straight rod at rest: m_s = -hat(e3) n, n_s = rho A c0^2 (p
  // deflection) and EI u = m give EI p'''' + rho A c0^2 p = 0, decaying or growing over l.
  const double EI = std::min(Kbt_(0, 0), Kbt_(1, 1));
  return std::pow(EI / (rhoA_ * c0_ * c0_), 0.25);
}

Eigen::VectorXd CosseratDynamics::arclength() const {
  const int points = options_.points;
  Eigen::VectorXd s(points);
  for (int i = 0; i < points; ++i) s[i] = rod_.length * i / (points - 1);
  return s;
}

Eigen::Vector3d CosseratDynamics::tip_position() const {
  return position_.row(position_.rows() - 1).transpose();
}

Eigen::Matrix3d CosseratDynamics::tip_rotation() const { return rotation_.back(); }

void CosseratDynamics::set_tip_wrench(const Eigen::Vector3d& force, const Eigen::Vector3d& moment) {
  require_finite("tip_force", force, "N");
  require_finite("tip_moment", moment, "N m");
  tip_force_ = force;
  tip_moment_ = moment;
}

void CosseratDynamics::set_base_state(const Eigen::Vector3d& position,
                                      const Eigen::Matrix3d& rotation,
                                      const Eigen::Vector3d& linear_velocity,
                                      const Eigen::Vector3d& angular_velocity) {
  BasePose pose{position, rotation};
  pose.validate();
  require_finite("base linear_velocity", linear_velocity, "m/s");
  require_finite("base angular_velocity", angular_velocity, "rad/s");
  base_position_ = position;
  base_rotation_ = rotation;
  base_velocity_ = linear_velocity;
  base_angular_velocity_ = angular_velocity;
}

double CosseratDynamics::shoot(const Vector6d& wrench, bool with_jacobian, bool at_rest) {
  const int points = options_.points;
  const double h = rod_.length / (points - 1);
  const Constants k = shot_constants(options_, at_rest ? se_static_solve_ : se_solve_,
                                     at_rest ? bt_static_solve_ : bt_solve_, rhoJ_, Kse_vstar_,
                                     Kbt_ustar_, rhoA_, at_rest ? 0.0 : c0_, has_drag_);
  const StageValues rest_history{Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(),
                                 Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  const StageConstants rest_constants{Kse_vstar_, Kbt_ustar_};

  State y;
  y.p = base_position_;
  y.R = base_rotation_;
  y.n = wrench.head<3>();
  y.m = wrench.tail<3>();
  y.q = base_rotation_.transpose() * base_velocity_;
  y.w = base_rotation_.transpose() * base_angular_velocity_;
  Tangent dy;
  Tangent* tangent = nullptr;
  if (with_jacobian) {
    start_base_wrench_tangent(dy);
    tangent = &dy;
  }
  auto record = [&](int index) {
    trial_position_.row(index) = y.p.transpose();
    trial_rotation_[index] = y.R;
    trial_force_.row(index) = y.n.transpose();
    trial_moment_.row(index) = y.m.transpose();
  };
  record(0);

  const StageArrays<StageValues, StageConstants> arrays{at_rest ? nullptr : history_.data(),
                                                        at_rest ? nullptr : constants_.data(),
                                                        rest_history,
                                                        rest_constants,
                                                        trial_.data(),
                                                        trial_stage_position_.data()};
  integrate_intervals(k, stages_per_interval_, h, 0, points - 1, arrays, y, tangent, record);
  // Tip conditions n(L) = F_tip, m(L) = M_tip; moments scaled by 1/L to share the force unit.
  const double L = rod_.length;
  trial_residual_.head<3>() = y.n - tip_force_;
  trial_residual_.tail<3>() = (y.m - tip_moment_) / L;
  if (with_jacobian) {
    trial_jacobian_.topRows<3>() = dy.dn;
    trial_jacobian_.bottomRows<3>() = dy.dm / L;
  }
  ++stats_.shots;
  if (with_jacobian) ++stats_.jacobian_evaluations;
  return trial_residual_.norm();
}

bool CosseratDynamics::newton(Vector6d& wrench, const SolveMode& mode, int& iterations,
                              double& residual_norm, double& correction_norm) {
  const double base_tolerance = options_.tolerance * force_scale_;
  const bool want_jacobian = mode.fresh_jacobian || !has_jacobian_;
  residual_norm = shoot(wrench, want_jacobian, mode.at_rest);
  if (want_jacobian && std::isfinite(residual_norm)) {
    jacobian_ = trial_jacobian_;
    jacobian_lu_.compute(jacobian_);
    has_jacobian_ = true;
  }
  // The single-shooting problem of shooting_newton: the unknowns are the base wrench, the
  // Jacobian a 6 x 6 matrix refactorised after every update.
  struct Problem {
    CosseratDynamics& self;
    bool at_rest;
    double base_tolerance;
    Vector6d old_residual;
    double shoot(const Vector6d& x, bool with_jacobian) {
      return self.shoot(x, with_jacobian, at_rest);
    }
    void relinearize() {
      self.jacobian_ = self.trial_jacobian_;
      self.jacobian_lu_.compute(self.jacobian_);
    }
    void save_residual() { old_residual = self.trial_residual_; }
    void newton_step(Vector6d& step) const { step = -self.jacobian_lu_.solve(old_residual); }
    double correction_norm(const Vector6d& correction) const {
      const double L = self.rod_.length;
      return std::sqrt(correction.head<3>().squaredNorm() +
                       correction.tail<3>().squaredNorm() / (L * L));
    }
    // The tolerance of a time step: options.tolerance * force scale, or, with
    // time_error_fraction > 0, that fraction of the step's local time-discretisation error
    // when larger. The error is estimated, as in predictor-corrector integrators, by the
    // distance of the iterate from the quadratic extrapolation of the last three wrenches
    // (O(dt^3)).
    double tolerance(const Vector6d& iterate) const {
      if (!self.time_error_tolerance_) return base_tolerance;
      Vector6d scaled = iterate;
      scaled.tail<3>() /= self.rod_.length;
      return std::max(base_tolerance,
                      self.options_.time_error_fraction * (scaled - self.extrapolation_).norm());
    }
    void accept(Vector6d& /*x*/) const {}
    void broyden(const Vector6d& step, double fraction) {
      // Broyden's rank-one update along the step taken.
      const Vector6d taken = fraction * step;
      self.jacobian_ += (self.trial_residual_ - old_residual - self.jacobian_ * taken) *
                        taken.transpose() / taken.squaredNorm();
      self.jacobian_lu_.compute(self.jacobian_);
    }
    double final_correction_norm() const {
      return correction_norm(self.jacobian_lu_.solve(self.trial_residual_));
    }
  };
  Problem problem{*this, mode.at_rest, base_tolerance, Vector6d::Zero()};
  Vector6d trial, step;
  // fresh: the stored Jacobian is the exact one at `wrench`.
  return shooting_newton(problem, wrench, trial, step, want_jacobian, mode.damped,
                         options_.max_iterations, iterations, stats_.newton_iterations,
                         residual_norm, correction_norm);
}

void CosseratDynamics::start_interfaces_from_accepted(Eigen::VectorXd& unknowns, bool extrapolate) {
  // The warm start of the interface states: the accepted (last step's) grid state there, or,
  // with `extrapolate`, its linear extrapolation from the last two accepted levels (R along
  // the geodesic). The continuation starts from the accepted state itself (the solution of
  // the last step's problem).
  const std::size_t per_interval = static_cast<std::size_t>(stages_per_interval_);
  const bool linear = extrapolate && has_previous_interfaces_;
  for (int segment = 1; segment < segments_; ++segment) {
    const std::size_t index = static_cast<std::size_t>(segment);
    const int point = segment_start_[index];
    const Eigen::Index column = 6 + kInterfaceSize * (segment - 1);
    const StageValues& values = current_[per_interval * static_cast<std::size_t>(point)];
    const Eigen::Matrix3d& rotation = rotation_[static_cast<std::size_t>(point)];
    Eigen::Matrix<double, 12, 1> accepted;
    accepted << force_.row(point).transpose(), moment_.row(point).transpose(), values.q,
        values.w;  // stage 0 of interval `point` is the grid point
    unknowns.segment<3>(column).setZero();
    if (linear) {
      interface_rotation_[index] =
          rotation * exp_so3(log_so3(previous_interface_rotation_[index].transpose() * rotation));
      unknowns.segment<12>(column + 3) =
          2.0 * accepted - previous_interface_values_.segment<12>(column + 3);
    } else {
      interface_rotation_[index] = rotation;
      unknowns.segment<12>(column + 3) = accepted;
    }
    if (extrapolate) {
      previous_interface_rotation_[index] = rotation;
      previous_interface_values_.segment<12>(column + 3) = accepted;
    }
  }
  has_previous_interfaces_ = has_previous_interfaces_ || extrapolate;
}

void CosseratDynamics::retract_interfaces(Eigen::VectorXd& unknowns) {
  // Moves the rotation increments into the reference rotations, so that every Jacobian is
  // taken at theta = 0 (where d R / d theta_i = R_ref hat(e_i) exactly).
  for (int segment = 1; segment < segments_; ++segment) {
    const Eigen::Index column = 6 + kInterfaceSize * (segment - 1);
    Eigen::Matrix3d& reference = interface_rotation_[static_cast<std::size_t>(segment)];
    reference = (reference * exp_so3(unknowns.segment<3>(column))).eval();
    orthonormalize(reference);
    unknowns.segment<3>(column).setZero();
  }
}

double CosseratDynamics::segments_correction_norm(const Eigen::VectorXd& correction) const {
  // The single-shooting norm |[dn(0); dm(0)/L]| extended by every interface's correction in
  // the force units of its residual row.
  const double L = rod_.length;
  double sum =
      correction.head<3>().squaredNorm() + correction.segment<3>(3).squaredNorm() / (L * L);
  for (int segment = 1; segment < segments_; ++segment) {
    const Eigen::Index column = 6 + kInterfaceSize * (segment - 1);
    sum += rotation_scale_ * rotation_scale_ * correction.segment<3>(column).squaredNorm() +
           correction.segment<3>(column + 3).squaredNorm() +
           correction.segment<3>(column + 6).squaredNorm() / (L * L) +
           velocity_scale_ * velocity_scale_ * correction.segment<3>(column + 9).squaredNorm() +
           angular_velocity_scale_ * angular_velocity_scale_ *
               correction.segment<3>(column + 12).squaredNorm();
  }
  return std::sqrt(sum);
}

double CosseratDynamics::shoot_segments(const Eigen::VectorXd& unknowns, bool with_jacobian) {
  // Multiple shooting (file comment): each segment integrated from its own start state, the
  // interface continuity and tip conditions as residuals (rows: interfaces 1..M-1, 15 each,
  // then the tip, 6), the block-bidiagonal Jacobian from the variational equations.
  const int points = options_.points;
  const double h = rod_.length / (points - 1);
  const double L = rod_.length;
  const Constants k = shot_constants(options_, se_solve_, bt_solve_, rhoJ_, Kse_vstar_, Kbt_ustar_,
                                     rhoA_, c0_, has_drag_);
  const StageValues rest_history{Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(),
                                 Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  const StageConstants rest_constants{Kse_vstar_, Kbt_ustar_};
  const StageArrays<StageValues, StageConstants> arrays{
      history_.data(), constants_.data(), rest_history,
      rest_constants,  trial_.data(),     trial_stage_position_.data()};

  State y;
  auto record = [&](int index) {
    trial_position_.row(index) = y.p.transpose();
    trial_rotation_[index] = y.R;
    trial_force_.row(index) = y.n.transpose();
    trial_moment_.row(index) = y.m.transpose();
  };
  Tangent base_tangent;              // first segment: the six base-wrench directions
  InterfaceTangent segment_tangent;  // interior segments: theta, n, m, q, w at their start
  if (with_jacobian) segment_trial_jacobian_.setZero();
  const Eigen::Index tip_row = kInterfaceSize * (segments_ - 1);
  for (int segment = 0; segment < segments_; ++segment) {
    const int first = segment_start_[static_cast<std::size_t>(segment)];
    const int last = segment_start_[static_cast<std::size_t>(segment) + 1];
    const Eigen::Index column = segment == 0 ? 0 : 6 + kInterfaceSize * (segment - 1);
    if (segment == 0) {
      y.p = base_position_;
      y.R = base_rotation_;
      y.n = unknowns.head<3>();
      y.m = unknowns.segment<3>(3);
      y.q = base_rotation_.transpose() * base_velocity_;
      y.w = base_rotation_.transpose() * base_angular_velocity_;
    } else {
      // p is carried from the previous segment's end: no right-hand side of eq. (17) reads it.
      y.R = interface_rotation_[static_cast<std::size_t>(segment)] *
            exp_so3(unknowns.segment<3>(column));
      y.n = unknowns.segment<3>(column + 3);
      y.m = unknowns.segment<3>(column + 6);
      y.q = unknowns.segment<3>(column + 9);
      y.w = unknowns.segment<3>(column + 12);
    }
    record(first);
    if (segment == 0) {
      Tangent* tangent = nullptr;
      if (with_jacobian) {
        start_base_wrench_tangent(base_tangent);
        tangent = &base_tangent;
      }
      integrate_intervals(k, stages_per_interval_, h, first, last, arrays, y, tangent, record);
    } else {
      InterfaceTangent* tangent = nullptr;
      if (with_jacobian) {
        // d/d theta_i of R_ref exp(hat(theta)) at theta = 0 (the Jacobian shots are taken
        // at retracted iterates) is R hat(e_i).
        segment_tangent.dp.setZero();
        segment_tangent.dn.setZero();
        segment_tangent.dm.setZero();
        segment_tangent.dq.setZero();
        segment_tangent.dw.setZero();
        for (int j = 0; j < kInterfaceSize; ++j) segment_tangent.dR[j].setZero();
        for (int i = 0; i < 3; ++i) {
          mul_hat(y.R, Eigen::Vector3d::Unit(i), segment_tangent.dR[i]);
          segment_tangent.dn(i, 3 + i) = 1.0;
          segment_tangent.dm(i, 6 + i) = 1.0;
          segment_tangent.dq(i, 9 + i) = 1.0;
          segment_tangent.dw(i, 12 + i) = 1.0;
        }
        tangent = &segment_tangent;
      }
      integrate_intervals(k, stages_per_interval_, h, first, last, arrays, y, tangent, record);
    }
    const int columns = segment == 0 ? 6 : kInterfaceSize;
    if (segment + 1 < segments_) {
      // Continuity at the next segment's start (rows of interface segment + 1).
      const Eigen::Index row = kInterfaceSize * segment;
      const Eigen::Index next = 6 + kInterfaceSize * segment;
      const Eigen::Matrix3d start_rotation =
          interface_rotation_[static_cast<std::size_t>(segment) + 1] *
          exp_so3(unknowns.segment<3>(next));
      const Eigen::Matrix3d mismatch = start_rotation.transpose() * y.R;
      segment_residual_.segment<3>(row) = rotation_scale_ * vee(mismatch);
      segment_residual_.segment<3>(row + 3) = y.n - unknowns.segment<3>(next + 3);
      segment_residual_.segment<3>(row + 6) = (y.m - unknowns.segment<3>(next + 6)) / L;
      segment_residual_.segment<3>(row + 9) =
          velocity_scale_ * (y.q - unknowns.segment<3>(next + 9));
      segment_residual_.segment<3>(row + 12) =
          angular_velocity_scale_ * (y.w - unknowns.segment<3>(next + 12));
      if (with_jacobian) {
        // This segment's block: the end state's tangents.
        for (int j = 0; j < columns; ++j) {
          const Eigen::Matrix3d& dR = segment == 0 ? base_tangent.dR[j] : segment_tangent.dR[j];
          segment_trial_jacobian_.block<3, 1>(row, column + j) =
              rotation_scale_ * vee(start_rotation.transpose() * dR);
        }
        auto block = [&](const auto& tangent) {
          segment_trial_jacobian_.block(row + 3, column, 3, columns) = tangent.dn;
          segment_trial_jacobian_.block(row + 6, column, 3, columns) = tangent.dm / L;
          segment_trial_jacobian_.block(row + 9, column, 3, columns) = velocity_scale_ * tangent.dq;
          segment_trial_jacobian_.block(row + 12, column, 3, columns) =
              angular_velocity_scale_ * tangent.dw;
        };
        if (segment == 0)
          block(base_tangent);
        else
          block(segment_tangent);
        // The next segment's start: d vee(exp(-hat(theta)) E) / d theta = -(tr(E) I - E) / 2
        // at theta = 0 (E = R_ref' R_end), and -I for n, m, q, w.
        segment_trial_jacobian_.block<3, 3>(row, next) =
            -0.5 * rotation_scale_ * (mismatch.trace() * Eigen::Matrix3d::Identity() - mismatch);
        for (int i = 0; i < 3; ++i) {
          segment_trial_jacobian_(row + 3 + i, next + 3 + i) = -1.0;
          segment_trial_jacobian_(row + 6 + i, next + 6 + i) = -1.0 / L;
          segment_trial_jacobian_(row + 9 + i, next + 9 + i) = -velocity_scale_;
          segment_trial_jacobian_(row + 12 + i, next + 12 + i) = -angular_velocity_scale_;
        }
      }
    } else {
      // Tip conditions n(L) = F_tip, m(L) = M_tip, moments scaled by 1/L as in shoot().
      segment_residual_.segment<3>(tip_row) = y.n - tip_force_;
      segment_residual_.segment<3>(tip_row + 3) = (y.m - tip_moment_) / L;
      if (with_jacobian) {
        auto block = [&](const auto& tangent) {
          segment_trial_jacobian_.block(tip_row, column, 3, columns) = tangent.dn;
          segment_trial_jacobian_.block(tip_row + 3, column, 3, columns) = tangent.dm / L;
        };
        if (segment == 0)
          block(base_tangent);
        else
          block(segment_tangent);
      }
    }
  }
  ++stats_.shots;
  if (with_jacobian) ++stats_.jacobian_evaluations;
  return segment_residual_.norm();
}

bool CosseratDynamics::newton_segments(Eigen::VectorXd& unknowns, const SolveMode& mode,
                                       int& iterations, double& residual_norm,
                                       double& correction_norm) {
  // newton() in the space of all segment unknowns: the same driver (shooting_newton), the
  // interface rotations retracted after every accepted iterate. Broyden's update is applied to
  // the inverse (Sherman-Morrison, O(N^2)): refactorising the N x N matrix after every update
  // cost more than the shots (N = 111 at M = 8).
  const double base_tolerance = options_.tolerance * force_scale_;
  auto refresh_inverse = [this]() {
    segment_jacobian_lu_.compute(segment_trial_jacobian_);
    segment_inverse_ = segment_jacobian_lu_.inverse();
  };
  const bool want_jacobian = mode.fresh_jacobian || !has_segment_jacobian_;
  residual_norm = shoot_segments(unknowns, want_jacobian);
  if (want_jacobian && std::isfinite(residual_norm)) {
    refresh_inverse();
    has_segment_jacobian_ = true;
  }
  // The multiple-shooting problem of shooting_newton, in the members' storage (no allocation).
  struct Problem {
    CosseratDynamics& self;
    double base_tolerance;
    double shoot(const Eigen::VectorXd& x, bool with_jacobian) {
      return self.shoot_segments(x, with_jacobian);
    }
    void relinearize() {
      self.segment_jacobian_lu_.compute(self.segment_trial_jacobian_);
      self.segment_inverse_ = self.segment_jacobian_lu_.inverse();
    }
    void save_residual() { self.segment_old_residual_ = self.segment_residual_; }
    void newton_step(Eigen::VectorXd& step) const {
      step.noalias() = -self.segment_inverse_ * self.segment_old_residual_;
    }
    double correction_norm(const Eigen::VectorXd& correction) const {
      return self.segments_correction_norm(correction);
    }
    double tolerance(const Eigen::VectorXd& iterate) const {
      if (!self.time_error_tolerance_) return base_tolerance;
      Vector6d scaled = iterate.head<6>();
      scaled.tail<3>() /= self.rod_.length;
      return std::max(base_tolerance,
                      self.options_.time_error_fraction * (scaled - self.extrapolation_).norm());
    }
    void accept(Eigen::VectorXd& x) { self.retract_interfaces(x); }
    void broyden(Eigen::VectorXd& step, double fraction) {
      // Broyden's rank-one update along the step taken s, y the change of the residual:
      // H += (s - H y) s' H / (s' H y). The retraction changes the chart of the rotations by
      // O(theta), which the following updates absorb.
      step *= fraction;
      self.segment_old_residual_ = self.segment_residual_ - self.segment_old_residual_;  // y
      Eigen::VectorXd& scratch = self.segment_trial_;
      scratch.noalias() = self.segment_inverse_ * self.segment_old_residual_;  // H y
      const double denominator = step.dot(scratch);
      if (std::isfinite(denominator) && std::abs(denominator) > 0.0) {
        scratch = (step - scratch) / denominator;
        self.segment_row_.noalias() = step.transpose() * self.segment_inverse_;  // s' H
        self.segment_inverse_.noalias() += scratch * self.segment_row_;
      }
    }
    double final_correction_norm() {
      self.segment_step_.noalias() = self.segment_inverse_ * self.segment_residual_;
      return self.segments_correction_norm(self.segment_step_);
    }
  };
  Problem problem{*this, base_tolerance};
  return shooting_newton(problem, unknowns, segment_trial_, segment_step_, want_jacobian,
                         mode.damped, options_.max_iterations, iterations, stats_.newton_iterations,
                         residual_norm, correction_norm);
}

bool CosseratDynamics::solve_step(Vector6d& wrench, const SolveMode& mode, int& iterations,
                                  double& residual, double& correction) {
  // Newton's method on this step's BVP: single shooting (exactly the earlier code) or multiple
  // shooting from the predicted base wrench and the interface states (when
  // mode.warm_interfaces, the accepted ones, extrapolated in time when mode.extrapolate; else
  // those of the last solve: the continuation's substeps).
  if (segments_ == 1) return newton(wrench, mode, iterations, residual, correction);
  if (mode.warm_interfaces) start_interfaces_from_accepted(segment_unknowns_, mode.extrapolate);
  segment_unknowns_.head<6>() = wrench;
  const bool converged = newton_segments(segment_unknowns_, mode, iterations, residual, correction);
  wrench = segment_unknowns_.head<6>();
  return converged;
}

void CosseratDynamics::remember_boundary() {
  // The boundary data of the accepted level: the start of the next step's continuation.
  last_tip_force_ = tip_force_;
  last_tip_moment_ = tip_moment_;
  last_base_position_ = base_position_;
  last_base_rotation_ = base_rotation_;
  last_base_velocity_ = base_velocity_;
  last_base_angular_velocity_ = base_angular_velocity_;
}

void CosseratDynamics::accept_trial() {
  position_ = trial_position_;
  rotation_ = trial_rotation_;
  force_ = trial_force_;
  moment_ = trial_moment_;
  stage_position_.swap(trial_stage_position_);
}

double CosseratDynamics::compute_energy() const {
  const double h = rod_.length / (options_.points - 1);
  const Eigen::Vector3d rhoA_g = rhoA_ * options_.gravity;
  double energy = 0.0;
  for (std::size_t index = 0; index < current_.size(); ++index) {
    const StageValues& y = current_[index];
    const Eigen::Vector3d dv = y.v - rod_.v_star;
    const Eigen::Vector3d du = y.u - rod_.u_star;
    const double density = 0.5 * dv.dot(Kse_ * dv) + 0.5 * du.dot(Kbt_ * du) +
                           0.5 * rhoA_ * y.q.squaredNorm() + 0.5 * y.w.dot(rhoJ_ * y.w) -
                           rhoA_g.dot(stage_position_[index]);
    energy += stage_weights_[index % stage_weights_.size()] * density;
  }
  return energy * h;
}

double CosseratDynamics::compute_dissipation() const {
  const double h = rod_.length / (options_.points - 1);
  double rate = 0.0;
  for (std::size_t index = 0; index < current_.size(); ++index) {
    const StageValues& y = current_[index];
    const StageValues& yt = rate_[index];
    const double density = yt.v.dot(options_.kelvin_voigt_shear * yt.v) +
                           yt.u.dot(options_.kelvin_voigt_bending * yt.u) +
                           y.q.dot(options_.drag * y.q.cwiseProduct(y.q.cwiseAbs()));
    rate += stage_weights_[index % stage_weights_.size()] * density;
  }
  return rate * h;
}

void CosseratDynamics::initialize_static(const Eigen::Vector3d& tip_force,
                                         const Eigen::Vector3d& tip_moment, const BasePose& base) {
  require_finite("tip_force", tip_force, "N");
  require_finite("tip_moment", tip_moment, "N m");
  base.validate();
  const double L = rod_.length;
  force_scale_ = tip_force.norm() + tip_moment.norm() / L + rhoA_ * options_.gravity.norm() * L;
  if (!(force_scale_ > 0.0)) {
    force_scale_ = rod_.youngs_modulus * rod_.second_moment_of_area() / (L * L);
  }
  // The statics solver (load continuation included) gives the starting wrench; the same RK4
  // grid is then polished with this class's own shooting, in its static mode.
  StaticsOptions statics_options;
  statics_options.points = options_.points;
  StaticsSolver statics(rod_, statics_options);
  StaticsLoads loads;
  loads.tip_force = tip_force;
  loads.tip_moment = tip_moment;
  loads.gravity = options_.gravity;
  const StaticsSolution solution = statics.solve(loads, base, false);

  tip_force_ = tip_force;
  tip_moment_ = tip_moment;
  base_position_ = base.position;
  base_rotation_ = base.rotation;
  base_velocity_.setZero();
  base_angular_velocity_.setZero();
  time_ = 0.0;
  stats_ = CosseratDynamicsStats{};
  has_jacobian_ = false;
  Vector6d wrench;
  wrench << solution.base_force, solution.base_moment;
  int iterations = 0;
  double residual = 0.0;
  double correction = 0.0;
  SolveMode mode;
  mode.at_rest = true;
  mode.fresh_jacobian = true;
  mode.damped = true;
  if (!newton(wrench, mode, iterations, residual, correction)) {
    std::ostringstream message;
    message << "CosseratDynamics: the initial static equilibrium did not converge: base wrench "
               "correction "
            << format_value(correction) << " N (tolerance "
            << format_value(options_.tolerance * force_scale_) << " N), tip residual "
            << format_value(residual) << " N, after " << iterations << " Newton iterations";
    throw std::runtime_error(message.str());
  }
  // At rest: every stage value equals its previous two levels and its rate is zero, which makes
  // the BDF-alpha derivative (c0 + c1 + c2) y = 0 exact.
  current_ = trial_;
  previous_ = trial_;
  for (auto& rate : rate_) {
    rate.v.setZero();
    rate.u.setZero();
    rate.q.setZero();
    rate.w.setZero();
  }
  // The history that makes the rest state a solution: y_t = c0 y + y_h = 0.
  last_history_ = current_;
  for (auto& values : last_history_) {
    values.v *= -c0_;
    values.u *= -c0_;
    values.q *= -c0_;
    values.w *= -c0_;
  }
  remember_boundary();
  accept_trial();
  wrench_ = wrench;
  wrench_history_.assign(kPredictorOrder + kPredictorWindow, Vector6d::Zero());
  wrench_count_ = 0;
  has_linear_prediction_ = false;
  linear_prediction_error_ = extrapolation_error_ = 0.0;
  record_wrench(wrench);
  has_jacobian_ = false;  // the static Jacobian lacks the inertia terms
  has_segment_jacobian_ = false;
  has_previous_interfaces_ = false;
  energy_ = compute_energy();
  dissipation_rate_ = 0.0;
  last_iterations_ = iterations;
  initialized_ = true;
}

void CosseratDynamics::blend_problem(double theta, const std::vector<StageValues>& target,
                                     const Boundary& boundary) {
  for (std::size_t index = 0; index < history_.size(); ++index) {
    const StageValues& a = last_history_[index];
    const StageValues& b = target[index];
    StageValues& out = history_[index];
    out.v = a.v + theta * (b.v - a.v);
    out.u = a.u + theta * (b.u - a.u);
    out.q = a.q + theta * (b.q - a.q);
    out.w = a.w + theta * (b.w - a.w);
    constants_[index].se = Kse_vstar_ - options_.kelvin_voigt_shear * out.v;
    constants_[index].bt = Kbt_ustar_ - options_.kelvin_voigt_bending * out.u;
  }
  tip_force_ = last_tip_force_ + theta * (boundary.tip_force - last_tip_force_);
  tip_moment_ = last_tip_moment_ + theta * (boundary.tip_moment - last_tip_moment_);
  base_position_ = last_base_position_ + theta * (boundary.base_position - last_base_position_);
  const Eigen::Vector3d rotation_step =
      log_so3(last_base_rotation_.transpose() * boundary.base_rotation);
  base_rotation_ = last_base_rotation_ * exp_so3(theta * rotation_step);
  base_velocity_ = last_base_velocity_ + theta * (boundary.base_velocity - last_base_velocity_);
  base_angular_velocity_ = last_base_angular_velocity_ +
                           theta * (boundary.base_angular_velocity - last_base_angular_velocity_);
}

bool CosseratDynamics::continuation(Vector6d& wrench, int& iterations, double& residual,
                                    double& correction) {
  // The last step's problem (history and boundary data) has the known solution wrench_; walk
  // the problem data linearly to this step's in substeps, each Newton solve warm-started from
  // the previous one. Allocates (fallback only).
  const std::vector<StageValues> target = history_;
  const Boundary boundary{tip_force_,     tip_moment_,    base_position_,
                          base_rotation_, base_velocity_, base_angular_velocity_};
  for (int substeps = 2; substeps <= kMaxContinuationSubsteps; substeps *= 2) {
    ++stats_.retries;
    Vector6d x = wrench_;
    bool ok = true;
    for (int k = 1; k <= substeps && ok; ++k) {
      blend_problem(static_cast<double>(k) / substeps, target, boundary);
      SolveMode mode;
      mode.warm_interfaces = k == 1;
      mode.fresh_jacobian = true;
      mode.damped = true;
      ok = solve_step(x, mode, iterations, residual, correction);
    }
    if (ok) {
      wrench = x;
      return true;
    }
  }
  blend_problem(1.0, target, boundary);
  return false;
}

void CosseratDynamics::record_wrench(const Vector6d& wrench) {
  const double L = rod_.length;
  Vector6d scaled = wrench;
  scaled.tail<3>() /= L;
  if (wrench_count_ > 0) {
    // Score both predictors on the wrench they tried to predict (running averages).
    const double extrapolation_error = (extrapolation_ - scaled).norm();
    extrapolation_error_ = wrench_count_ == 1 ? extrapolation_error
                                              : 0.5 * (extrapolation_error_ + extrapolation_error);
    if (has_linear_prediction_) {
      const double linear_error = (linear_prediction_ - scaled).norm();
      linear_prediction_error_ = 0.5 * (linear_prediction_error_ + linear_error);
    }
  }
  const long capacity = static_cast<long>(wrench_history_.size());
  wrench_history_[static_cast<std::size_t>(wrench_count_ % capacity)] = scaled;
  ++wrench_count_;
}

Vector6d CosseratDynamics::predict_wrench() {
  // The warm start of Newton's method. After a release the base wrench carries the rod's
  // modes up to the Nyquist rate of the step (the second mode, 67 Hz on the steel rod, has
  // omega dt = 0.84 at dt = 2 ms), which polynomial extrapolation cannot follow (error of the
  // quadratic one: median 0.055 N on the steel release). The discrete step map is close to
  // linear and time-invariant, so every component of the wrench obeys one linear recurrence:
  // its coefficients are fitted by least squares on the recent history (linear prediction,
  // median error 5e-4 N). Both predictors are scored on every step and the one with the smaller
  // recent error is used, so a change of the boundary data that breaks the recurrence falls
  // back to the extrapolation.
  constexpr int p = kPredictorOrder;
  constexpr int M = kPredictorWindow;
  const long capacity = static_cast<long>(wrench_history_.size());
  const long K = wrench_count_;  // index of the wrench to predict
  auto at = [&](long j) -> const Vector6d& {
    return wrench_history_[static_cast<std::size_t>(j % capacity)];
  };
  // Quadratic extrapolation of the last three converged wrenches.
  if (K >= 3) {
    extrapolation_ = 3.0 * at(K - 1) - 3.0 * at(K - 2) + at(K - 3);
  } else if (K == 2) {
    extrapolation_ = 2.0 * at(K - 1) - at(K - 2);
  } else {
    extrapolation_ = at(K - 1);
  }
  const bool had_linear = has_linear_prediction_;
  has_linear_prediction_ = false;
  if (options_.linear_prediction && K >= M + p) {
    // Linear prediction w_K = sum_i a_i w_{K-i}, the coefficients shared by the six components
    // and fitted by least squares over the last M steps.
    Eigen::Matrix<double, p, p> G = Eigen::Matrix<double, p, p>::Zero();
    Eigen::Matrix<double, p, 1> b = Eigen::Matrix<double, p, 1>::Zero();
    double dots[M + p][p + 1];
    for (int a = 0; a < M + p; ++a) {
      const long index = K - M - p + a;
      for (int d = 0; d <= p && index - d >= K - capacity; ++d) {
        dots[a][d] = at(index).dot(at(index - d));
      }
    }
    // dots[a][d] = w_{K-M-p+a} . w_{K-M-p+a-d}; target j = K - M + t, t = 0..M-1.
    for (int t = 0; t < M; ++t) {
      const int aj = p + t;
      for (int i = 1; i <= p; ++i) {
        b[i - 1] += dots[aj][i];
        for (int l = i; l <= p; ++l) G(i - 1, l - 1) += dots[aj - i][l - i];
      }
    }
    G.template triangularView<Eigen::StrictlyLower>() = G.transpose();
    // A tiny ridge keeps the normal equations solvable when fewer than p/2 modes are present
    // (the recurrence is then not unique, but every solution predicts the same).
    const double ridge = kPredictorRidge * G.trace() / p;
    G.diagonal().array() += ridge;
    const Eigen::LDLT<Eigen::Matrix<double, p, p>> ldlt(G);
    const Eigen::Matrix<double, p, 1> coefficients = ldlt.solve(b);
    if (ridge > 0.0 && ldlt.info() == Eigen::Success && coefficients.allFinite()) {
      linear_prediction_.setZero();
      for (int i = 1; i <= p; ++i) linear_prediction_ += coefficients[i - 1] * at(K - i);
      has_linear_prediction_ = true;
      if (!had_linear) linear_prediction_error_ = extrapolation_error_;
    }
  }
  Vector6d scaled = extrapolation_;
  if (has_linear_prediction_ && linear_prediction_error_ <= extrapolation_error_) {
    scaled = linear_prediction_;
    ++stats_.linear_predictions;
  }
  Vector6d wrench = scaled;
  wrench.tail<3>() *= rod_.length;
  return wrench;
}

void CosseratDynamics::step() {
  if (!initialized_) {
    throw std::logic_error("CosseratDynamics::step called before initialize_static");
  }
  // History terms y_h = c1 y_{i-1} + c2 y_{i-2} + d1 y_t(t_{i-1}) of every stage value.
  for (std::size_t index = 0; index < history_.size(); ++index) {
    const StageValues& y1 = current_[index];
    const StageValues& y2 = previous_[index];
    const StageValues& yt = rate_[index];
    StageValues& out = history_[index];
    out.v = c1_ * y1.v + c2_ * y2.v + d1_ * yt.v;
    out.u = c1_ * y1.u + c2_ * y2.u + d1_ * yt.u;
    out.q = c1_ * y1.q + c2_ * y2.q + d1_ * yt.q;
    out.w = c1_ * y1.w + c2_ * y2.w + d1_ * yt.w;
    constants_[index].se = Kse_vstar_ - options_.kelvin_voigt_shear * out.v;
    constants_[index].bt = Kbt_ustar_ - options_.kelvin_voigt_bending * out.u;
  }
  Vector6d wrench = predict_wrench();
  int iterations = 0;
  double residual = 0.0;
  double correction = 0.0;
  time_error_tolerance_ = options_.time_error_fraction > 0.0 && wrench_count_ >= 3;
  SolveMode mode;  // the Broyden Jacobian carried over, undamped
  mode.warm_interfaces = true;
  mode.extrapolate = true;
  bool converged = solve_step(wrench, mode, iterations, residual, correction);
  time_error_tolerance_ = false;
  if (!converged) {
    // Fallback: continuation from the last step's problem (whose solution is known) to this one.
    converged = continuation(wrench, iterations, residual, correction);
  }
  if (!converged) {
    std::ostringstream message;
    message << "CosseratDynamics: Newton's method did not converge in the step to t = "
            << describe_time(time_ + options_.time_step) << " (dt " << options_.time_step
            << " s): base wrench correction " << format_value(correction) << " N (tolerance "
            << format_value(options_.tolerance * force_scale_) << " N), tip residual "
            << format_value(residual) << " N, after " << iterations
            << " iterations (max_iterations " << options_.max_iterations
            << " per attempt, continuation up to " << kMaxContinuationSubsteps << " substeps)";
    if (segments_ > 1) {
      // The correction is then that of all unknowns (segments_correction_norm).
      message << "; multiple shooting with " << segments_ << " segments";
    }
    throw std::runtime_error(message.str());
  }
  last_history_ = history_;
  remember_boundary();
  // Shift the time levels: y_{i-2} <- y_{i-1}, y_{i-1} <- y_i, y_t(t_i) = c0 y_i + y_h.
  previous_.swap(current_);
  current_.swap(trial_);
  for (std::size_t index = 0; index < rate_.size(); ++index) {
    const StageValues& y = current_[index];
    const StageValues& hist = history_[index];
    StageValues& out = rate_[index];
    out.v = c0_ * y.v + hist.v;
    out.u = c0_ * y.u + hist.u;
    out.q = c0_ * y.q + hist.q;
    out.w = c0_ * y.w + hist.w;
  }
  accept_trial();
  wrench_ = wrench;
  record_wrench(wrench);
  time_ += options_.time_step;
  energy_ = compute_energy();
  dissipation_rate_ = compute_dissipation();
  last_iterations_ = iterations;
  ++stats_.steps;
}

}  // namespace phrod
