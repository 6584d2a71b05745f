#pragma once
/// @file closed_loop.hpp
/// The fibre driven by the piezo tube under the IDA-PBC boundary controller: the discretised
/// port-Hamiltonian rod (phs_rod.hpp) interconnected with the tube (piezo.hpp) as in thesis
/// eq. (42)-(46) and (55), the loop closed by eq. (61) (ida_pbc.hpp).
///
/// State X = [x_rod (12 n); p_pzt (2); m_pzt (2)] (x and y axes of the tube).
/// Interconnection (power-conserving): the tube's velocity q_pzt = m_pzt / M is the rod's base
/// velocity input, q_0 = (q_pzt, 0) in the base frame (the tube translates the base; the base
/// does not rotate); the rod's conjugate output y_q0 = g_q0' grad H (the base force, first two
/// components) acts back on the tube:
/// @f[ \dot p_{pzt} = m_{pzt}/M,\qquad
///     \dot m_{pzt} = -K p_{pzt} - b\, q_{pzt} + \beta - y_{q_0} @f]
/// so that d(H_rod + H_pzt)/dt = -P_diss,rod - b |q_pzt|^2 + beta . q_pzt (tested).
/// The base position is p_pzt (the rod's centreline is reconstructed from it), and the tip
/// position p entering eq. (61) is the reconstructed p(L) (lateral components).
///
/// Feedback: eq. (61) with the tip position (non-collocated, the thesis's law), or with p
/// replaced by p_pzt (collocated: passive, stable for every positive gain), or the collocated
/// law with active damping of the first bending mode from an observer (kObserver):
/// @f[ \beta = K_t (p^* - p_{pzt}) + \hat K p_{pzt} + \hat b\, \hat q_{pzt}
///     - b_t (\hat q_{pzt} - g\, \hat\delta) @f]
/// with z^ = [p^_pzt, q^_pzt, delta^, delta^'] the continuous Kalman estimate of the reduced
/// model (modal_observer.hpp, reduced_model.hpp) from y = [p_pzt, p_tip] and beta; its 4
/// states per axis augment the state: X = [x_rod; p_pzt; m_pzt; z^_x; z^_y]. The damping
/// injection asks the tube for the velocity q_d = g delta^ (the base follows the tip's
/// deflection, which damps the mode the base excites; docs/model.md).
///
/// The real tube (ClosedLoopOptions::actuator, continuous_actuator.hpp; off by default): the
/// force on the tube is then F = V_eff / f of the actuator chain driven by beta (compensation,
/// amplifier lag, PI hysteresis, creep), instead of beta; the chain's linear states (creep
/// terms, amplifier voltage, the compensation's creep terms) trail the state,
/// X = [x_rod; p_pzt; m_pzt; (z^_x; z^_y;) a_x; a_y], and its plays' memory lives in the loop
/// (mutable: one simulation at a time per ClosedLoop object), moved at the integrator's
/// accepted steps (ClosedLoopSystem::accepted_step). The observer keeps beta as its input (the
/// force the controller believes it applies).
///
/// Jacobian: the rod block, the tube rows and the controller's gains are analytic; the two
/// dense rows of d beta / d x_rod (through the tip position, a product of exponentials of all
/// the strains) and the base-force output's dependence on the first cell are central
/// differences (relative error ~1e-9), documented in docs/model.md.

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <optional>
#include <string>
#include <vector>

#include "phrod/actuator/piezo.hpp"
#include "phrod/control/ida_pbc.hpp"
#include "phrod/control/modal_observer.hpp"
#include "phrod/core/params.hpp"
#include "phrod/core/trajectory.hpp"
#include "phrod/integrators/integrator.hpp"
#include "phrod/loop/continuous_actuator.hpp"
#include "phrod/rod/phs_rod.hpp"

namespace phrod {

/// Which position eq. (61) feeds back.
enum class Feedback {
  kTip,       ///< p = the fibre's tip (thesis eq. 61, non-collocated).
  kActuator,  ///< p = p_pzt (collocated).
  kObserver,  ///< collocated + active damping of the first mode from an observer.
};

/// The observer and the damping injection of Feedback::kObserver.
struct ObserverOptions {
  /// g, 1/s: the damping term asks for the tube velocity q_d = g delta^.
  double modal_gain = 50.0;
  ObserverNoise noise;
  /// The controller's reduced model of each axis (x, y); unset: reduced (reduce_plant) from
  /// the plant the controller believes in (this rod, the believed tube).
  std::optional<ReducedModel> model_x;
  std::optional<ReducedModel> model_y;

  void validate() const;
};

struct ClosedLoopOptions {
  int elements = 20;  ///< n of the port-Hamiltonian rod.
  PiezoParams piezo;  ///< The tube as it is (the plant).
  ControllerParams gains;
  Feedback feedback = Feedback::kTip;
  /// The tube as the controller believes it to be (its K and b cancel in eq. 61, its force
  /// factor makes the voltage); unset: the plant's. For robustness studies.
  std::optional<PiezoParams> controller_piezo;
  ObserverOptions observer;  ///< Used by Feedback::kObserver only.
  /// The real tube's actuator chain (default: the linear tube, the loop bit for bit the
  /// thesis's).
  LoopActuatorOptions actuator;

  void validate() const;
  const PiezoParams& believed_piezo() const { return controller_piezo ? *controller_piezo : piezo; }
};

/// Eigenvalues of the closed loop linearised about its equilibrium at a target.
struct StabilityReport {
  Eigen::VectorXcd eigenvalues;      ///< 1/s, sorted by decreasing real part.
  double max_real_part = 0.0;        ///< 1/s.
  double dominant_frequency_hz = 0;  ///< |Im| / (2 pi) of the eigenvalue with max real part.
  bool stable = false;               ///< max_real_part < -1e-9 * spectral radius.
};

/// What simulate_closed_loop records at an output time (ClosedLoop::sample).
struct ClosedLoopSample {
  Eigen::Vector3d tip;          ///< p(L), m.
  Eigen::Vector2d voltage;      ///< V: f beta, or the electrode voltage V_a with an actuator.
  double energy = 0.0;          ///< H_rod + H_pzt, J.
  double desired_energy = 0.0;  ///< H_d, J.
};

class ClosedLoop {
 public:
  /// Throws std::invalid_argument for an invalid rod or options.
  ClosedLoop(const RodParams& rod, const ClosedLoopOptions& options);

  const PhsRod& rod_model() const { return rod_; }
  const ClosedLoopOptions& options() const { return options_; }
  int rod_state_size() const { return rod_.state_size(); }
  /// rod + tube (+ 8 observer states with Feedback::kObserver) (+ the actuator's states).
  int state_size() const { return rod_.state_size() + 4 + observer_states_ + actuator_states_; }
  /// The actuator chain (continuous_actuator.hpp); is_linear() for the thesis's tube.
  const LoopActuator& actuator() const { return actuator_; }
  /// Index of the first actuator state of an axis.
  int actuator_offset(int axis) const {
    return plant_state_size() + observer_states_ + axis * actuator_.states_per_axis();
  }
  /// The force on the tube, N: beta, or F = V_eff / f of the actuator chain.
  Eigen::Vector2d tube_force(const Eigen::Ref<const Eigen::VectorXd>& state,
                             const Eigen::Vector2d& target) const;
  /// The actuator chain of an axis at this state (with the current memory).
  ActuatorAxisEvaluation actuator_evaluation(const Eigen::Ref<const Eigen::VectorXd>& state,
                                             const Eigen::Vector2d& target, int axis) const;
  /// The plays' memory: at rest at 0 V (the tube's history before t = 0), the dissipation 0.
  void reset_actuator_memory() const;
  /// Moves the memory to this state (the end of an accepted step).
  void update_actuator_memory(const Eigen::Ref<const Eigen::VectorXd>& state,
                              const Eigen::Vector2d& target) const;
  const ActuatorAxisMemory& actuator_memory(int axis) const;
  void set_actuator_memory(int axis, const ActuatorAxisMemory& memory) const;
  /// The plant plays' dissipated energy since the reset, both axes, J (LoopActuator).
  double hysteresis_dissipated() const;
  /// (V_a / f) . q_pzt: the power the electrode voltage would supply to a linear tube, W.
  double electrode_power(const Eigen::Ref<const Eigen::VectorXd>& state,
                         const Eigen::Vector2d& target) const;
  int plant_state_size() const { return rod_.state_size() + 4; }
  /// The controller's reduced model and continuous observer gain of an axis (kObserver only;
  /// throws std::invalid_argument otherwise).
  const ReducedModel& observer_model(int axis) const;
  const ObserverGain& observer_gain(int axis) const;
  /// The observer's estimate z^ of an axis from a state (kObserver only).
  Eigen::Vector4d observer_estimate(const Eigen::Ref<const Eigen::VectorXd>& state, int axis) const;
  /// dF/dX of the plant alone (size plant_state_size()) at its equilibrium, dense.
  Eigen::MatrixXd plant_linearization() const;

  /// Xdot = F(X, p*). Shapes: X, xdot (state_size()), target (2).
  void rhs(const Eigen::Ref<const Eigen::VectorXd>& state, const Eigen::Vector2d& target,
           Eigen::Ref<Eigen::VectorXd> xdot) const;
  /// The plant alone (rod + tube, no controller): Xdot for a given actuation force (N, per
  /// axis) and a global tip force (N, a push; it enters the rod as R(L)' F).
  void plant_rhs(const Eigen::Ref<const Eigen::VectorXd>& state,
                 const Eigen::Vector2d& actuator_force, const Eigen::Vector3d& tip_force,
                 Eigen::Ref<Eigen::VectorXd> xdot) const;
  /// d plant_rhs / dX at a fixed actuation force (the push's dependence on R(L) left out).
  void plant_jacobian(const Eigen::Ref<const Eigen::VectorXd>& state,
                      const Eigen::Vector3d& tip_force,
                      Eigen::SparseMatrix<double>& jacobian) const;
  /// dF/dX, with the pattern of jacobian_pattern().
  void jacobian(const Eigen::Ref<const Eigen::VectorXd>& state, const Eigen::Vector2d& target,
                Eigen::SparseMatrix<double>& jacobian) const;
  const Eigen::SparseMatrix<double>& jacobian_pattern() const { return pattern_; }
  /// jacobian_pattern() with the rod's block reduced to its rest pattern
  /// (PhsRod::rest_jacobian_pattern: the four planar subsystems), for Radau IIA's decoupled
  /// Newton matrices; the tube, observer and actuator entries are all kept.
  const Eigen::SparseMatrix<double>& newton_pattern() const { return newton_pattern_; }

  /// The rod's boundary input for this state: base velocity (q_pzt, 0), everything else zero.
  PhsInput rod_input(const Eigen::Ref<const Eigen::VectorXd>& state) const;
  Eigen::Vector2d actuator_position(const Eigen::Ref<const Eigen::VectorXd>& state) const;
  Eigen::Vector2d actuator_velocity(const Eigen::Ref<const Eigen::VectorXd>& state) const;
  /// p(L), m, global frame (the base at (p_pzt, 0)).
  Eigen::Vector3d tip_position(const Eigen::Ref<const Eigen::VectorXd>& state) const;
  /// The position fed back by eq. (61): the tip's (x, y) or p_pzt.
  Eigen::Vector2d feedback_position(const Eigen::Ref<const Eigen::VectorXd>& state) const;
  /// y_q0: the rod's output conjugate to the base velocity (lateral components), N.
  Eigen::Vector2d rod_base_force(const Eigen::Ref<const Eigen::VectorXd>& state) const;
  /// beta of eq. (61), N.
  Eigen::Vector2d actuator_force(const Eigen::Ref<const Eigen::VectorXd>& state,
                                 const Eigen::Vector2d& target) const;
  /// V = force_factor * beta, V.
  Eigen::Vector2d voltage(const Eigen::Ref<const Eigen::VectorXd>& state,
                          const Eigen::Vector2d& target) const;

  /// tip_position, voltage, energy and desired_energy at once, with the centreline
  /// reconstructed and H_rod evaluated once (the separate calls do each two or three times);
  /// the same arithmetic, so the same values bit for bit.
  ClosedLoopSample sample(const Eigen::Ref<const Eigen::VectorXd>& state,
                          const Eigen::Vector2d& target) const;
  /// H_rod + H_pzt, J.
  double energy(const Eigen::Ref<const Eigen::VectorXd>& state) const;
  /// H_d of eq. (58) with the fed-back position, J.
  double desired_energy(const Eigen::Ref<const Eigen::VectorXd>& state,
                        const Eigen::Vector2d& target) const;
  /// Rod dissipation + b |q_pzt|^2, W.
  double dissipated_power(const Eigen::Ref<const Eigen::VectorXd>& state) const;
  /// F . q_pzt: the power the force on the tube supplies (beta . q_pzt without an actuator), W.
  double supplied_power(const Eigen::Ref<const Eigen::VectorXd>& state,
                        const Eigen::Vector2d& target) const;

  /// The equilibrium at a target: the rod straight and at rest over the tube, p_pzt = p*,
  /// m_pzt = 0 (exact for every feedback: then p = p*), the observer at z^ = [p*, 0, 0, 0]
  /// (exact when the model's stiffness() is the believed K, as reduce_plant makes it).
  Eigen::VectorXd equilibrium(const Eigen::Vector2d& target) const;
  /// dF/dX at the equilibrium, dense.
  Eigen::MatrixXd linearization(const Eigen::Vector2d& target) const;
  /// Absolute tolerances per state for a motion of size `stroke` (m) against a spring
  /// `stiffness` (N/m): the rod's by energy_scaled_atol at the energy stiffness stroke^2 / 2,
  /// the tube's position by rtol stroke and its momentum by rtol stroke sqrt(K M).
  Eigen::VectorXd scaled_atol(double rtol, double stroke, double stiffness) const;
  /// sqrt of the diagonal of H_d's Hessian: the similarity scaling used for eigenvalues.
  Eigen::VectorXd energy_scaling() const;
  /// Eigenvalues of the linearisation, computed on the energy-scaled matrix. With an actuator:
  /// linearised with the small-signal slopes of the PI operators (only their zero-threshold
  /// plays move about a point of rest; docs/model.md), the creep and lag states linear.
  StabilityReport stability(const Eigen::Vector2d& target = Eigen::Vector2d::Zero()) const;

 private:
  PhsInput plant_input(const Eigen::Ref<const Eigen::VectorXd>& state,
                       const Eigen::Vector3d& tip_force) const;

  RodParams rod_params_;
  ClosedLoopOptions options_;
  PhsRod rod_;
  PiezoTube tube_;
  IdaPbcController controller_;
  /// Calls visit(column, d tip_x / d x_rod[column], d tip_y / d x_rod[column]) for every
  /// strain component (central differences of the reconstructed centreline).
  template <class Visit>
  void tip_sensitivity(const Eigen::Ref<const Eigen::VectorXd>& state, Visit visit) const;

  /// dF/dX with the actuator (plant_jacobian, then the controller's partials chained through
  /// the actuator), `small_signal`: LoopActuator::partials.
  void jacobian_at(const Eigen::Ref<const Eigen::VectorXd>& state, const Eigen::Vector2d& target,
                   Eigen::SparseMatrix<double>& jacobian, bool small_signal) const;
  /// Adds the controller's partials d beta / dX to the tube's momentum rows (and the
  /// observer's rows), as for F = beta.
  void add_controller_partials(const Eigen::Ref<const Eigen::VectorXd>& state,
                               Eigen::SparseMatrix<double>& jacobian) const;

  int observer_states_ = 0;
  LoopActuator actuator_;
  int actuator_states_ = 0;
  mutable ActuatorAxisMemory memory_[2];
  ReducedModel models_[2];
  ObserverGain observer_gains_[2];
  Eigen::SparseMatrix<double> pattern_, newton_pattern_;
  mutable Eigen::SparseMatrix<double> rod_jacobian_;
  mutable Eigen::VectorXd scratch_;
};

/// The closed loop following a trajectory, as an OdeSystem with two quadratures: the energy
/// dissipated (rod and tube) and the energy supplied by the actuator force.
class ClosedLoopSystem final : public OdeSystem {
 public:
  ClosedLoopSystem(const ClosedLoop& loop, const Trajectory& target);
  int size() const override { return loop_.state_size(); }
  void rhs(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
           Eigen::Ref<Eigen::VectorXd> xdot) override;
  const Eigen::SparseMatrix<double>& jacobian_pattern() const override {
    return loop_.jacobian_pattern();
  }
  void jacobian(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
                Eigen::SparseMatrix<double>& jacobian) override;
  const Eigen::SparseMatrix<double>* newton_pattern() const override {
    return &loop_.newton_pattern();
  }
  /// 2 (dissipated, supplied), 3 with an actuator (+ the electrode power's energy).
  int quadrature_size() const override { return loop_.actuator().is_linear() ? 2 : 3; }
  bool has_step_memory() const override { return !loop_.actuator().is_linear(); }
  /// Moves the actuator's play memory to the step's end, and sets step_limit().
  void accepted_step(double t, const Eigen::VectorXd& x) override;
  /// Across a predicted reversal of a play's input (V_a, or the compensation's s_d, per axis:
  /// the extremum of the parabola through its last three step-end values), a step short
  /// enough that the excursion the step-end memory misses, |V''| h^2 / 8, stays below
  /// reversal_tolerance(); before it, a step that ends short of it. +infinity otherwise.
  double step_limit() const override { return step_limit_; }
  /// V: default 1e-3; simulate_closed_loop sets rtol f K r (r the scan's radius).
  void set_reversal_tolerance(double volts);
  double reversal_tolerance() const { return reversal_tolerance_; }
  void quadrature(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
                  Eigen::Ref<Eigen::VectorXd> qdot) override;

 private:
  const ClosedLoop& loop_;
  Trajectory target_;
  double reversal_tolerance_ = 1e-3;
  double step_limit_ = std::numeric_limits<double>::infinity();
  // The last three step ends (time, and the play inputs V_a x, V_a y, s_d x, s_d y).
  int history_ = 0;
  double times_[3] = {};
  Eigen::Matrix<double, 4, 3> inputs_ = Eigen::Matrix<double, 4, 3>::Zero();
};

/// Time series of a closed-loop run (SI), at the output times.
struct ClosedLoopResult {
  Eigen::VectorXd time;                                        ///< s, (T).
  Eigen::Matrix<double, Eigen::Dynamic, 2> tip;                ///< p(L) x, y, m, (T, 2).
  Eigen::Matrix<double, Eigen::Dynamic, 2> target;             ///< p*, m, (T, 2).
  Eigen::Matrix<double, Eigen::Dynamic, 2> actuator_position;  ///< m, (T, 2).
  Eigen::Matrix<double, Eigen::Dynamic, 2> actuator_velocity;  ///< m/s, (T, 2).
  Eigen::Matrix<double, Eigen::Dynamic, 2> voltage;            ///< V, (T, 2).
  Eigen::VectorXd energy;                                      ///< H_rod + H_pzt, J.
  Eigen::VectorXd desired_energy;                              ///< H_d, J.
  Eigen::VectorXd dissipated;                                  ///< J, cumulative.
  Eigen::VectorXd supplied;                                    ///< J, cumulative.
  /// With an actuator (zeros without): the energy the electrode voltage supplies,
  /// integral of (V_a / f) . q_pzt, and the plant plays' dissipation, J, cumulative.
  Eigen::VectorXd electrode_supplied;
  Eigen::VectorXd hysteresis_dissipated;
  /// V_eff of the tube map, V, (T, 2) (zeros without an actuator; then it is the voltage).
  Eigen::Matrix<double, Eigen::Dynamic, 2> effective_voltage;
  Eigen::VectorXd final_state;
  IntegratorStats stats;
  double wall_time_s = 0.0;
};

/// Default |p - p*| (m) beyond which simulate_closed_loop stops an unstable loop.
inline constexpr double kDefaultDivergenceRadius = 1e-3;

/// Integrates the closed loop from `initial_state` over [0, duration], with outputs every
/// `output_dt`. An empty initial state starts the rod straight and at rest with the tube at the
/// origin. When `integrator.atol` is empty, absolute tolerances are scaled per component to the
/// scan: the rod's by energy_scaled_atol at the energy Kt r^2 / 2 (r the largest target radius,
/// at least 1 µm), the tube's position by rtol r and its momentum by rtol r sqrt(K M).
/// With an actuator (options().actuator), the plays' memory starts at rest at 0 V and moves at
/// the accepted steps, and a reversal's step (ClosedLoopSystem::step_limit) keeps its loss
/// below rtol f K r volts.
/// An unstable loop is stopped, not left to crawl: std::runtime_error as soon as an output has
/// |p - p*| > divergence_radius (m). Throws std::invalid_argument for bad input and
/// std::runtime_error (with the integrator's diagnostics) when integration fails.
ClosedLoopResult simulate_closed_loop(const ClosedLoop& loop, const Trajectory& target,
                                      double duration, double output_dt,
                                      const IntegratorOptions& integrator,
                                      const Eigen::VectorXd& initial_state = {},
                                      double divergence_radius = kDefaultDivergenceRadius);

}  // namespace phrod
