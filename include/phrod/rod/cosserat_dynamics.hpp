#pragma once
/// @file cosserat_dynamics.hpp
/// Classic Cosserat rod dynamics (thesis eq. 17, §2.5), solved as in its reference [8] (Till,
/// Aloi, Rucker, IJRR 2019): the time derivatives are replaced by the implicit BDF-alpha formula
/// and, at every time step, the resulting boundary-value problem in the arclength s is solved by
/// shooting on the base wrench.
///
/// Along s in [0, L] the state is p, R, n, m (global) and q, w (local linear and angular
/// velocity). With Kelvin-Voigt damping (strain-rate damping of ref. [8])
/// @f[ n = R\,(K_{se}(v - v^*) + B_{se} v_t),\qquad m = R\,(K_{bt}(u - u^*) + B_{bt} u_t) @f]
/// the equations integrated in s are (eq. 17)
/// @f[ p_s = R v,\quad R_s = R\hat u,\quad n_s = \rho A R(\hat w q + q_t) - f, @f]
/// @f[ m_s = \rho R(\hat w J w + J w_t) - \hat p_s n - l,\quad
///     q_s = v_t - \hat u q + \hat w v,\quad w_s = u_t - \hat u w @f]
/// with f = rho A g - R C (q o |q|) (gravity and square-law drag) and l = 0.
///
/// Time discretisation (BDF-alpha): for every y in {v, u, q, w} at time t_i,
/// @f[ y_t(t_i) \approx c_0 y_i + c_1 y_{i-1} + c_2 y_{i-2} + d_1 y_t(t_{i-1}) @f]
/// with c0 = (1.5 + alpha)/(dt (1 + alpha)), c1 = -2/dt, c2 = (0.5 + alpha)/(dt (1 + alpha)),
/// d1 = alpha/(1 + alpha); alpha = -0.5 is the trapezoidal rule, alpha = 0 is BDF2.
///
/// Space discretisation: classic RK4 on `points - 1` equal intervals by default (the scheme of
/// StaticsSolver, R projected back onto SO(3) after each interval), or the explicit midpoint
/// rule or explicit Euler (SpatialScheme). The BDF-alpha history is stored at every stage, so a
/// rod at rest reproduces its static solution exactly and the spatial order is the scheme's
/// (docs/model.md). alpha = -0.5 adds no numerical damping and is only marginally stable: the
/// one-way integration in s is not energy-conserving, and on coarse grids or at small dt some
/// modes grow (steel release, 20 points, dt 2 ms: Newton fails at 0.91 s with RK4, earlier with
/// midpoint and Euler); alpha = -0.49 already damps them.
///
/// Boundary conditions: p(0), R(0), q(0) = R(0)' v_base, w(0) = R(0)' w_base are prescribed
/// (clamped base, at rest or moving); n(L) = F_tip, m(L) = M_tip at the free tip. The unknown
/// base wrench [n(0); m(0)] is found by Newton's method with the Jacobian from the variational
/// equations (refreshed when convergence slows, Broyden-updated in between), warm-started by
/// linear prediction from the last converged wrenches (a recurrence of order 8 fitted by least
/// squares over the last 40 steps, or quadratic extrapolation while that predicts worse); a step
/// that fails from the warm start is retried by continuation from the previous step's problem
/// (2, 4, ..., 64 substeps).
///
/// Multiple shooting (shooting_segments = M > 1). The implicit inertia makes the BVP in s stiff:
/// linearised, eq. (17) has the bending boundary-layer solutions exp(+-s/l) with
/// l = (EI / (rho A c0^2))^(1/4) (0.02 m on the steel rod at dt 0.25 ms), so one shot over L
/// amplifies a change of the base wrench by ~exp(L/l) (5e8 there) and Newton's basin collapses
/// (single shooting fails below dt ~0.5 ms, L/l ~14). [0, L] is then split at grid points into M
/// segments of about equal length; the unknowns are the base wrench (6) and, at the start of
/// every interior segment, R (as a rotation increment R_ref exp(hat(theta)), 3), n, m, q and w
/// (15 per interface). p needs no unknown: it enters no right-hand side of eq. (17) (p_s = R v
/// uses R and v only), so it is carried through from the previous segment's end. The residuals
/// are the continuity of R (vee of the skew part of R_start' R_end), n, m, q, w at each
/// interface and the 6 tip conditions, all scaled to forces (m / L, theta EI / L^2,
/// q EI dt / L^3, w EI dt / L^2). The segment Jacobians come from the variational equations
/// (6 tangent columns on the first segment, 15 on the others); the block-bidiagonal Newton
/// matrix, size 6 + 15 (M - 1), is factorised densely (LU with partial pivoting; condensing it
/// to the 6x6 single-shooting matrix would bring the exp(L/l) conditioning back). Newton, its
/// line search and Broyden updates, the tolerance test (the scaled correction of all unknowns,
/// interface rotations by EI / L^2 and velocities by EI dt / L^3, EI dt / L^2) and the
/// continuation fallback are those of single shooting; Broyden's update is applied to the
/// inverse (O(N^2) instead of a refactorisation). The base wrench is warm-started by the
/// predictor above, the interface states by linear extrapolation of the last two accepted
/// levels. M = 1 runs the single-shooting code unchanged (bit for bit). Measured on the steel
/// release (40 points): multiple shooting runs dt 0.25 and 0.125 ms; at dt 62.5 us and
/// alpha -0.45 the discretisation itself goes unstable (energy x990 by 13 ms at M = 8, Newton
/// then fails at ~13 ms for M = 5, 8 and 16 alike; alpha -0.3 ran the 50 ms tried), a limit of
/// the scheme, not of the solver.

#include <Eigen/Dense>
#include <vector>

#include "phrod/core/params.hpp"
#include "phrod/rod/statics.hpp"

namespace phrod {

/// Integration scheme along s of the shooting method.
enum class SpatialScheme {
  kRk4,       ///< Classic RK4, 4 stages per interval, 4th order; equals StaticsSolver at rest.
  kMidpoint,  ///< Explicit midpoint rule, 2 stages, 2nd order.
  kEuler,     ///< Explicit Euler, 1 stage, 1st order (the published examples of ref. [8]).
};

/// Segment length of the automatic choice of shooting segments (shooting_segments = 0), in
/// boundary layers l = (EI / (rho A c0^2))^(1/4): a segment amplifies by at most ~exp(this).
/// Measured on the steel release (alpha -0.45): segments of ~7 l (M = 2 at dt 0.5 ms, 4 at
/// 0.125 ms) need no continuation retry; ~14 l (M = 1 at 0.5 ms, 2 at 0.125 ms) need 111 and
/// 73 retries and cost 4x and 2.4x the time per step.
constexpr double kAutomaticSegmentLayers = 8.0;

/// Options of the classic Cosserat dynamics solver.
///
/// The Kelvin-Voigt matrices are a field of these options, not RodParams::Bse/Bbt: RodParams
/// carries the port-Hamiltonian rod's velocity damping (Table 6, N s/m^2), a different model
/// with different units, which this solver never reads.
struct CosseratDynamicsOptions {
  int points = 40;          ///< Grid points along s, both ends included; in [2, 100000].
  double time_step = 2e-3;  ///< dt, s; > 0.
  double alpha = -0.48;     ///< BDF-alpha parameter, in [-0.5, 0] (see above for -0.5).
  /// Kelvin-Voigt shear/extension damping Bse (strain-rate), N s; symmetric PSD.
  Eigen::Matrix3d kelvin_voigt_shear = Eigen::Matrix3d::Zero();
  /// Kelvin-Voigt bending/torsion damping Bbt (strain-rate), N m^2 s; symmetric PSD.
  Eigen::Matrix3d kelvin_voigt_bending = Eigen::Matrix3d::Zero();
  /// Square-law drag C (local frame): distributed force -R C (q o |q|), kg/m^2; symmetric PSD.
  Eigen::Matrix3d drag = Eigen::Matrix3d::Zero();
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();  ///< g, m/s^2 (adds rho A g).
  int max_iterations = 25;  ///< Newton iterations per time step, in [1, 1000].
  /// Integration along s. Only kRk4 reproduces StaticsSolver (RK4) exactly at rest; the
  /// initial state of the others is their own static solution.
  SpatialScheme spatial_scheme = SpatialScheme::kRk4;
  /// Convergence: the Newton correction of the base wrench, |[dn(0); dm(0)/L]| (2-norm, N),
  /// is <= tolerance * force scale, the force scale being fixed at initialisation (see
  /// force_scale()). The tip residual itself is up to ~1e4 times larger (the shooting map is
  /// ill-conditioned: c0^2 rho A L amplifies), so it is not the test.
  double tolerance = 1e-9;
  /// Physical tolerance: when > 0, a time step also accepts a correction up to this fraction of
  /// its local time-discretisation error, estimated by the distance of the iterate from the
  /// quadratic extrapolation of the last three base wrenches (as predictor-corrector
  /// integrators do). The Newton error is then a fixed small fraction of the error the time
  /// step makes anyway (default 1e-4: on the steel release the tip moves 2.3e-6 m from the
  /// tolerance-only solution, 4e-4 of the time-discretisation error at dt 2 ms, for 24 % fewer
  /// shots); 0 keeps the pure `tolerance` test. In [0, 0.1].
  double time_error_fraction = 1e-4;
  /// Warm start of each step's Newton iteration by linear prediction (an order-8 recurrence
  /// fitted to the last 40 base wrenches, used while it predicts better than the quadratic
  /// extrapolation); false: quadratic extrapolation only (the earlier behaviour).
  bool linear_prediction = true;
  /// Shooting segments M along s (see the file comment): 1 = single shooting on the base
  /// wrench; M > 1 = multiple shooting with the interfaces at grid points (needed at small dt:
  /// single shooting fails on the steel rod below dt ~0.5 ms); 0 = automatic (the default), the
  /// smallest M whose segments span at most kAutomaticSegmentLayers boundary layers l (1 when
  /// one suffices, as at the default dt 2 ms on the steel rod). In [0, points - 1].
  int shooting_segments = 0;

  /// Throws std::invalid_argument naming the first invalid field, its value and its range.
  void validate() const;
};

/// Newton statistics, summed since initialisation.
struct CosseratDynamicsStats {
  long steps = 0;                 ///< Time steps taken.
  long newton_iterations = 0;     ///< Newton corrections.
  long shots = 0;                 ///< Integrations along s (residual evaluations).
  long jacobian_evaluations = 0;  ///< Shots that also integrated the variational equations.
  /// Continuation passes of the fallback (a step whose Newton failed from the warm start is
  /// re-solved by walking the problem data from the last step's in 2, 4, ... substeps).
  long retries = 0;
  /// Steps whose Newton iteration started from the linear predictor (the others started from
  /// the quadratic extrapolation of the last three wrenches).
  long linear_predictions = 0;
};

/// Classic Cosserat rod dynamics with BDF-alpha in time and shooting in s.
///
/// Usage: construct, `initialize_static` (the rod held at rest by a tip wrench), set the tip
/// wrench (and the base state) that hold at the next time level, `step()`, read the outputs.
class CosseratDynamics {
 public:
  /// Throws std::invalid_argument if the rod or the options are invalid.
  CosseratDynamics(const RodParams& rod, const CosseratDynamicsOptions& options = {});

  /// Puts the rod at rest in static equilibrium under `tip_force` (N) and `tip_moment` (N m,
  /// global frame), the options' gravity and the given clamped base pose, at time t = 0. The
  /// tip wrench stays applied until set_tip_wrench changes it. Throws std::invalid_argument for
  /// invalid input and std::runtime_error when the statics does not converge.
  void initialize_static(const Eigen::Vector3d& tip_force,
                         const Eigen::Vector3d& tip_moment = Eigen::Vector3d::Zero(),
                         const BasePose& base = {});

  /// Tip force F_tip (N) and moment M_tip (N m), global frame, that hold from the next step on
  /// (they are evaluated at the new time level). Throws std::invalid_argument when not finite.
  void set_tip_wrench(const Eigen::Vector3d& force, const Eigen::Vector3d& moment);

  /// Base pose and velocity (global frame: position m, rotation, linear velocity m/s, angular
  /// velocity rad/s) at the next time level. The caller keeps pose and velocity consistent.
  /// Throws std::invalid_argument for a non-rotation or non-finite input.
  void set_base_state(const Eigen::Vector3d& position, const Eigen::Matrix3d& rotation,
                      const Eigen::Vector3d& linear_velocity,
                      const Eigen::Vector3d& angular_velocity);

  /// Advances one time step dt. Throws std::logic_error before initialize_static and
  /// std::runtime_error (time, residual, iterations) when Newton does not converge.
  void step();

  double time() const { return time_; }  ///< t, s.
  Eigen::Vector3d tip_position() const;  ///< p(L), m.
  Eigen::Matrix3d tip_rotation() const;  ///< R(L).
  /// Centreline p(s_k) at the grid points, m, shape (points, 3).
  const Eigen::Matrix<double, Eigen::Dynamic, 3>& centreline() const { return position_; }
  /// Rotations R(s_k) at the grid points.
  const std::vector<Eigen::Matrix3d>& rotations() const { return rotation_; }
  /// Internal force n(s_k), N, shape (points, 3), global frame.
  const Eigen::Matrix<double, Eigen::Dynamic, 3>& internal_force() const { return force_; }
  /// Internal moment m(s_k), N m, shape (points, 3), global frame.
  const Eigen::Matrix<double, Eigen::Dynamic, 3>& internal_moment() const { return moment_; }
  /// Base wrench [n(0); m(0)] of the current state.
  Eigen::Matrix<double, 6, 1> base_wrench() const { return wrench_; }
  /// Total energy, J: elastic (1/2 (v - v*)' Kse (v - v*) + 1/2 (u - u*)' Kbt (u - u*)),
  /// kinetic (1/2 rho A q'q + 1/2 w' rho J w) and gravitational (-rho A g'p), integrated along s
  /// with the RK4 weights. The work of tip loads and of a moving base is not included.
  double energy() const { return energy_; }
  /// Power dissipated by Kelvin-Voigt damping and drag at the current state, W:
  /// int v_t' Bse v_t + u_t' Bbt u_t + q' C (q o |q|) ds.
  double dissipation_rate() const { return dissipation_rate_; }
  /// Newton iterations of the last step.
  int last_iterations() const { return last_iterations_; }
  /// The force scale of the convergence test, N: |F| + |M|/L + rho A |g| L of the holding loads
  /// at initialisation, or EI/L^2 when all vanish.
  double force_scale() const { return force_scale_; }
  const CosseratDynamicsStats& stats() const { return stats_; }
  const RodParams& rod() const { return rod_; }
  const CosseratDynamicsOptions& options() const { return options_; }
  /// Arclength of the grid points, m, shape (points).
  Eigen::VectorXd arclength() const;
  /// Shooting segments in use (options().shooting_segments, or the automatic choice for 0).
  int shooting_segments() const { return segments_; }
  /// Bending boundary-layer length of the time-discretised BVP, l = (EI / (rho A c0^2))^(1/4),
  /// m, EI the smaller bending stiffness (see the file comment).
  double boundary_layer_length() const;

 private:
  struct StageValues {
    Eigen::Vector3d v, u, q, w;
  };
  /// Per-stage constants of one time step: Kse v* - Bse v_h and Kbt u* - Bbt u_h.
  struct StageConstants {
    Eigen::Vector3d se, bt;
  };
  /// How one Newton solve of a step's boundary-value problem starts and iterates.
  struct SolveMode {
    bool at_rest = false;          ///< The static problem (c0 = 0, no history): the initial state.
    bool fresh_jacobian = false;   ///< Linearise at the start (else reuse the Broyden Jacobian).
    bool damped = false;           ///< Backtrack on any insufficient decrease, not only on a rise.
    bool warm_interfaces = false;  ///< Multiple shooting: interfaces from the accepted level,
    bool extrapolate = false;      ///< extrapolated in time (else those of the last solve).
  };
  double shoot(const Eigen::Matrix<double, 6, 1>& wrench, bool with_jacobian, bool at_rest);
  bool newton(Eigen::Matrix<double, 6, 1>& wrench, const SolveMode& mode, int& iterations,
              double& residual_norm, double& correction_norm);
  /// Boundary data of one time level.
  struct Boundary {
    Eigen::Vector3d tip_force, tip_moment, base_position;
    Eigen::Matrix3d base_rotation;
    Eigen::Vector3d base_velocity, base_angular_velocity;
  };
  void blend_problem(double theta, const std::vector<StageValues>& target,
                     const Boundary& boundary);
  bool continuation(Eigen::Matrix<double, 6, 1>& wrench, int& iterations, double& residual,
                    double& correction);
  void accept_trial();
  void remember_boundary();
  // Multiple shooting (segments_ > 1): the shot of all segments from the unknowns x =
  // [n(0); m(0); per interface theta, n, m, q, w] (the rotations relative to
  // interface_rotation_), its Newton iteration, the interface warm start from the accepted
  // grid state, and the retraction theta -> interface_rotation_.
  double shoot_segments(const Eigen::VectorXd& unknowns, bool with_jacobian);
  bool newton_segments(Eigen::VectorXd& unknowns, const SolveMode& mode, int& iterations,
                       double& residual_norm, double& correction_norm);
  void start_interfaces_from_accepted(Eigen::VectorXd& unknowns, bool extrapolate);
  void retract_interfaces(Eigen::VectorXd& unknowns);
  double segments_correction_norm(const Eigen::VectorXd& correction) const;
  bool solve_step(Eigen::Matrix<double, 6, 1>& wrench, const SolveMode& mode, int& iterations,
                  double& residual, double& correction);
  double compute_energy() const;
  double compute_dissipation() const;

  RodParams rod_;
  CosseratDynamicsOptions options_;
  bool initialized_ = false;
  double time_ = 0.0;
  double c0_ = 0.0, c1_ = 0.0, c2_ = 0.0, d1_ = 0.0;
  Eigen::Matrix3d Kse_, Kbt_, rhoJ_;
  double rhoA_ = 0.0;
  Eigen::Matrix3d se_solve_, bt_solve_;                // (Kse + c0 Bse)^-1, (Kbt + c0 Bbt)^-1
  Eigen::Matrix3d se_static_solve_, bt_static_solve_;  // Kse^-1, Kbt^-1
  Eigen::Vector3d Kse_vstar_, Kbt_ustar_;
  double force_scale_ = 1.0;

  // Boundary data at the new time level.
  Eigen::Vector3d tip_force_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d tip_moment_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d base_position_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d base_rotation_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d base_velocity_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d base_angular_velocity_ = Eigen::Vector3d::Zero();

  // Per RK4 stage (4 per interval): values of the last shot, the accepted values, their
  // previous two time levels, the time derivative at the last level, and the history term.
  std::vector<StageValues> trial_, current_, previous_, rate_, history_;
  std::vector<Eigen::Vector3d> trial_stage_position_, stage_position_;  // p at each stage
  std::vector<StageConstants> constants_;
  // The history and boundary data of the last accepted step (continuation fallback).
  std::vector<StageValues> last_history_;
  Eigen::Vector3d last_tip_force_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d last_tip_moment_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d last_base_position_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d last_base_rotation_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d last_base_velocity_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d last_base_angular_velocity_ = Eigen::Vector3d::Zero();
  bool has_drag_ = false;
  int stages_per_interval_ = 4;
  std::vector<double> stage_weights_;
  // Grid outputs of the last shot (trial_) and of the accepted state.
  Eigen::Matrix<double, Eigen::Dynamic, 3> trial_position_, trial_force_, trial_moment_;
  std::vector<Eigen::Matrix3d> trial_rotation_;
  Eigen::Matrix<double, Eigen::Dynamic, 3> position_, force_, moment_;
  std::vector<Eigen::Matrix3d> rotation_;
  double trial_energy_ = 0.0, trial_dissipation_ = 0.0;
  double energy_ = 0.0, dissipation_rate_ = 0.0;

  // Newton state.
  Eigen::Matrix<double, 6, 1> trial_residual_;
  Eigen::Matrix<double, 6, 6> trial_jacobian_;
  Eigen::Matrix<double, 6, 6> jacobian_;
  Eigen::PartialPivLU<Eigen::Matrix<double, 6, 6>> jacobian_lu_;
  bool has_jacobian_ = false;
  Eigen::Matrix<double, 6, 1> wrench_ = Eigen::Matrix<double, 6, 1>::Zero();
  // Warm start by linear prediction (see predict_wrench): the last converged wrenches (scaled,
  // [n; m/L]) in a ring buffer, and the running errors of the two predictors. Order and window
  // measured on the steel release (median one-step error 5e-4 N for p 8, M 40; 1.9e-3 N for
  // p 6; 1.7e-4 N for p 16 at twice the fitting cost).
  static constexpr int kPredictorOrder = 8;    // p, recurrence order
  static constexpr int kPredictorWindow = 40;  // M, steps of the least-squares fit
  Eigen::Matrix<double, 6, 1> predict_wrench();
  void record_wrench(const Eigen::Matrix<double, 6, 1>& wrench);
  std::vector<Eigen::Matrix<double, 6, 1>> wrench_history_;
  long wrench_count_ = 0;
  bool has_linear_prediction_ = false;
  bool time_error_tolerance_ = false;  // the main Newton solve of step() uses tolerance_at
  Eigen::Matrix<double, 6, 1> linear_prediction_, extrapolation_;
  double linear_prediction_error_ = 0.0, extrapolation_error_ = 0.0;
  int last_iterations_ = 0;
  CosseratDynamicsStats stats_;

  // Multiple shooting state (sized in the constructor; unused when segments_ == 1).
  int segments_ = 1;
  std::vector<int> segment_start_;  // grid index of each segment's start, and points - 1 last
  std::vector<Eigen::Matrix3d> interface_rotation_;  // R_ref of each segment start (0 unused)
  // Residual scale factors of the interface rows (file comment): theta, q and w to force units.
  double rotation_scale_ = 0.0, velocity_scale_ = 0.0, angular_velocity_scale_ = 0.0;
  Eigen::VectorXd segment_unknowns_, segment_trial_, segment_step_;
  Eigen::VectorXd segment_residual_, segment_old_residual_;
  Eigen::RowVectorXd segment_row_;
  // The Jacobian of the last variational shot, its LU factors and the Broyden-updated inverse.
  Eigen::MatrixXd segment_trial_jacobian_, segment_inverse_;
  Eigen::PartialPivLU<Eigen::MatrixXd> segment_jacobian_lu_;
  bool has_segment_jacobian_ = false;
  // The interface states of the previous accepted level (the warm start's extrapolation).
  std::vector<Eigen::Matrix3d> previous_interface_rotation_;
  Eigen::VectorXd previous_interface_values_;
  bool has_previous_interfaces_ = false;
};

}  // namespace phrod
