#pragma once
/// @file phs_rod.hpp
/// The port-Hamiltonian Cosserat rod (thesis eqs. 18-33) discretised on staggered grids
/// (§4.1, eqs. 47-54), with the grid reading and errata of MODEL_NOTES.
///
/// Continuous model, local (material) frame: x1 = v - v*, x2 = rho A q, x3 = u - u*,
/// x4 = rho J w (eqs. 18-21); H = 1/2 int x1'Kse x1 + x2'x2/(rho A) + x3'Kbt x3 + x4'(rho J)^-1 x4
/// (eq. 24); e = dH/dx = (N, q, M, w) with N = Kse x1, M = Kbt x3 (eqs. 25-28) and
/// @f[ \dot x_1 = (\partial_s + \hat u) e_2 + \hat v e_4,\quad
///     \dot x_2 = (\partial_s + \hat u) e_1 - \rho A \hat w e_2 - B_{se} e_2 + R^T \rho A g, @f]
/// @f[ \dot x_3 = (\partial_s + \hat u) e_4,\quad
///     \dot x_4 = (\partial_s + \hat u) e_3 + \hat v e_1 + \hat x_4 e_4 - B_{bt} e_4. @f]
/// The gyroscopic block is hat(x4) (= -w x rho J w), skew for any J (MODEL_NOTES, eq. 33/55).
///
/// Grid: (n + 1/2) h = L. Momenta x2, x4 (velocities q, w) live on the nodes s = k h, k = 1..n;
/// node 0 is the base, whose velocity and angular velocity are inputs. Strains x1, x3 (forces
/// N, moments M) live on the half nodes s = (k - 1/2) h, k = 1..n; half node n + 1 (s = L) is
/// the tip, whose force and moment are inputs. With q_0, w_0, N_{n+1}, M_{n+1} the inputs:
/// @f[ f_{1,k} = (q_k - q_{k-1})/h + \hat u_k (q_k + q_{k-1})/2 + \hat v_k (w_k + w_{k-1})/2 @f]
/// @f[ f_{3,k} = (w_k - w_{k-1})/h + \hat u_k (w_k + w_{k-1})/2 @f]
/// @f[ f_{2,j} = (N_{j+1} - N_j)/h + (\hat u_j N_j + \hat u_{j+1} N_{j+1})/2 - \rho A \hat w_j q_j
///     - B_{se} q_j + \rho A R_j^T g @f]
/// @f[ f_{4,j} = (M_{j+1} - M_j)/h + (\hat u_j M_j + \hat u_{j+1} M_{j+1})/2
///     + (\hat v_j N_j + \hat v_{j+1} N_{j+1})/2 + \hat x_{4,j} w_j - B_{bt} w_j @f]
/// The node rows are minus the transpose of the half-node rows (one coupling block built, the
/// other its negative transpose), so the discrete J is skew for every state, and the boundary
/// values enter the averaged blocks too (u_{n+1} = u* + Kbt^-1 M_{n+1},
/// v_{n+1} = v* + Kse^-1 N_{n+1}): a static tip force gives the exact linear moment at the
/// half nodes.
///
/// Discrete port-Hamiltonian form, with H_d = h sum_k (energy densities):
/// @f[ \dot x = (J(x) - R) \nabla H_d + g(x, u) u,\quad y = g^T \nabla H_d,\quad
///     \nabla H_d = h e, @f]
/// so that dH_d/dt = -grad' R grad + y'u + P_gravity. The outputs y are (minus the base force,
/// minus the base moment, the tip velocity, the tip angular velocity), all extrapolated to the
/// boundary by the same averaged blocks.
///
/// State layout (interleaved per grid index, so the Jacobian is block-banded):
/// x[12 (k - 1) + 3 b + c] for grid index k = 1..n, block b = 0..3 (x1, x2, x3, x4), component
/// c = 0..2. Inputs u (12): [q_0; w_0] in the base frame, [N_{n+1}; M_{n+1}] in the tip's
/// material frame.
///
/// Gravity: the distributed force rho A g (g global, m/s^2) enters x2 as rho A R_j' g, with R_j
/// reconstructed from the strains and the base rotation of the options. Its dependence on the
/// strains is non-local and is left out of the analytic Jacobian (documented approximation; the
/// residual is exact, so Newton-based solvers converge to the right answer).

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <vector>

#include "phrod/core/params.hpp"
#include "phrod/integrators/integrator.hpp"
#include "phrod/rod/statics.hpp"

namespace phrod {

/// Options of the discretised rod.
struct PhsRodOptions {
  int elements = 20;  ///< n, number of nodes (and half nodes) carrying states, 1..10000.
  /// g, m/s^2, global frame. Zero disables the distributed force port.
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();
  /// Base pose used for gravity (its rotation) and as the default for reconstruction.
  BasePose base;

  void validate() const;
};

/// The boundary inputs, see the layout of u in the file comment.
using PhsInput = Eigen::Matrix<double, 12, 1>;

/// Centreline of the rod: n + 2 points, s = 0, h, ..., n h, L.
struct PhsCentreline {
  Eigen::VectorXd arclength;                          ///< s, m, shape (n + 2).
  Eigen::Matrix<double, Eigen::Dynamic, 3> position;  ///< p(s), m, shape (n + 2, 3).
  std::vector<Eigen::Matrix3d> rotation;              ///< R(s), n + 2 matrices.
};

/// The discretised port-Hamiltonian rod. All methods are const and allocation-free except the
/// ones that return new matrices. With gravity on, rhs() and gravity_power() use an internal
/// scratch buffer: do not call them on one object from two threads at once.
class PhsRod {
 public:
  static constexpr int kBlock = 12;  ///< States per grid index.

  /// Throws std::invalid_argument for an invalid rod or options.
  explicit PhsRod(const RodParams& rod, const PhsRodOptions& options = {});

  const RodParams& rod() const { return rod_; }
  const PhsRodOptions& options() const { return options_; }
  int elements() const { return n_; }
  int state_size() const { return kBlock * n_; }
  double spacing() const { return h_; }  ///< h = L / (n + 1/2), m.
  /// s = k h of node k, 0..n.
  double node_arclength(int k) const { return k * h_; }
  /// s = (k - 1/2) h of half node k, 1..n+1.
  double half_node_arclength(int k) const { return (k - 0.5) * h_; }
  /// Index of the first component of block b (0..3 for x1..x4) at grid index k (1..n).
  static int index(int k, int block) { return kBlock * (k - 1) + 3 * block; }

  /// Discrete Hamiltonian H_d(x), eq. (24), J. Throws std::invalid_argument on a wrong size.
  double hamiltonian(const Eigen::Ref<const Eigen::VectorXd>& x) const;
  /// Co-energy densities e = (N, q, M, w) per grid index (eqs. 25-28), same layout as x.
  Eigen::VectorXd efforts(const Eigen::Ref<const Eigen::VectorXd>& x) const;
  /// grad H_d = h e.
  Eigen::VectorXd gradient(const Eigen::Ref<const Eigen::VectorXd>& x) const;

  /// f(x, u) = (J - R) grad H_d + g u + gravity, written into xdot (size state_size()).
  void rhs(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u,
           Eigen::Ref<Eigen::VectorXd> xdot) const;
  Eigen::VectorXd rhs(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u) const;

  /// J(x), sparse, exactly skew-symmetric (shape N x N).
  Eigen::SparseMatrix<double> structure_matrix(const Eigen::Ref<const Eigen::VectorXd>& x) const;
  /// R, sparse, symmetric PSD (constant; Bse and Bbt on the velocity nodes, divided by h).
  Eigen::SparseMatrix<double> dissipation_matrix() const;
  /// g(x, u), shape (N, 12): the boundary columns of the extended structure matrix.
  Eigen::MatrixXd input_matrix(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u) const;
  /// y = g' grad H_d: [-N(0); -M(0); q(L); w(L)] (local frames).
  PhsInput output(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u) const;
  /// grad' R grad = h sum (q'Bse q + w'Bbt w), W.
  double dissipated_power(const Eigen::Ref<const Eigen::VectorXd>& x) const;
  /// y'u + the power of gravity h sum rho A q_j . R_j' g, W.
  double supplied_power(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u) const;
  /// Power of gravity alone, W.
  double gravity_power(const Eigen::Ref<const Eigen::VectorXd>& x) const;

  /// Fixed pattern of df/dx (dense 3x3 blocks, includes the diagonal).
  const Eigen::SparseMatrix<double>& jacobian_pattern() const { return pattern_; }
  /// The pattern of df/dx at rest (x = 0, zero inputs): its nonzero entries and the diagonal.
  /// For a straight rod with diagonal section matrices it splits into the four planar
  /// subsystems (in-plane, out-of-plane, axial, torsional); the entries it leaves out are
  /// proportional to the strains and momenta (the cross products of eqs. 29-32).
  const Eigen::SparseMatrix<double>& rest_jacobian_pattern() const { return rest_pattern_; }
  /// Analytic df/dx written into `jacobian`, which must have jacobian_pattern()'s pattern
  /// (gravity's non-local term excluded, see the file comment).
  void jacobian(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u,
                Eigen::SparseMatrix<double>& jacobian) const;
  Eigen::SparseMatrix<double> jacobian(const Eigen::Ref<const Eigen::VectorXd>& x,
                                       const PhsInput& u) const;

  /// p(s), R(s) from the strains: exact SE(3) integration of the piecewise-constant strains of
  /// the cells [(k-1)h, kh] (half node k) and the tip half cell [nh, L] (tip inputs).
  PhsCentreline centreline(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u,
                           const BasePose& base) const;
  PhsCentreline centreline(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u) const {
    return centreline(x, u, options_.base);
  }
  /// The last point of centreline() alone, p(L) (m) and R(L), without allocating (the closed
  /// loop's tip feedback evaluates it in every right-hand side).
  void tip_pose(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u, const BasePose& base,
                Eigen::Vector3d& position, Eigen::Matrix3d& rotation) const;
  /// Rotations of the nodes 0..n only (used by gravity); allocation-free into `rotations`.
  void node_rotations(const Eigen::Ref<const Eigen::VectorXd>& x, const Eigen::Matrix3d& base,
                      std::vector<Eigen::Matrix3d>& rotations) const;

  /// State from a statics solution: strains v - v*, u - u* interpolated (linearly in s) at the
  /// half nodes, momenta zero. Throws std::invalid_argument if the solution's length differs.
  Eigen::VectorXd state_from_statics(const StaticsSolution& solution) const;
  /// Tip input [N; M] in the tip frame that holds a statics solution: R(L)' n(L), R(L)' m(L).
  PhsInput input_from_statics(const StaticsSolution& solution) const;
  /// Runs StaticsSolver on a grid that contains every half node (at least `min_points` points).
  StaticsSolution solve_statics(const StaticsLoads& loads, int min_points = 201) const;

  /// Solves f(x, u) = 0 by Newton's method from `guess` (a discrete static equilibrium under
  /// the given boundary inputs; momenta come out zero). Throws std::runtime_error with the
  /// residual and iteration count when it does not converge.
  Eigen::VectorXd static_equilibrium(const Eigen::Ref<const Eigen::VectorXd>& guess,
                                     const PhsInput& u, double tolerance = 1e-12,
                                     int max_iterations = 50) const;

 private:
  void check_state(const Eigen::Ref<const Eigen::VectorXd>& x) const;
  /// The SE(3) integration of centreline(): sink(k, s_k, p_k, R_k) for k = 0..n+1.
  template <typename PointSink>
  void integrate_centreline(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u,
                            const BasePose& base, PointSink&& sink) const;
  template <typename BlockSink>
  void jacobian_blocks(const Eigen::Ref<const Eigen::VectorXd>& x, const PhsInput& u,
                       BlockSink&& sink) const;

  RodParams rod_;
  PhsRodOptions options_;
  int n_;
  double h_;
  double rho_a_;
  Eigen::Matrix3d Kse_, Kbt_, Kse_inverse_, Kbt_inverse_, rho_j_inverse_, Bse_, Bbt_;
  Eigen::SparseMatrix<double> pattern_, rest_pattern_;
  std::vector<int> block_slots_;  ///< Offsets into the value array, 9 per Jacobian block.
  mutable std::vector<Eigen::Matrix3d> rotation_scratch_;
};

/// The rod as an OdeSystem with constant boundary inputs, and two quadratures:
/// q0 = dissipated energy int grad'R grad dt, q1 = supplied energy int (y'u + P_gravity) dt.
class PhsRodSystem : public OdeSystem {
 public:
  PhsRodSystem(const PhsRod& rod, const PhsInput& input = PhsInput::Zero());
  int size() const override { return rod_.state_size(); }
  void rhs(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
           Eigen::Ref<Eigen::VectorXd> xdot) override;
  const Eigen::SparseMatrix<double>& jacobian_pattern() const override {
    return rod_.jacobian_pattern();
  }
  void jacobian(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
                Eigen::SparseMatrix<double>& jacobian) override;
  /// The rod's rest_jacobian_pattern(): Radau IIA's decoupled Newton matrices.
  const Eigen::SparseMatrix<double>* newton_pattern() const override {
    return &rod_.rest_jacobian_pattern();
  }
  int quadrature_size() const override { return 2; }
  void quadrature(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
                  Eigen::Ref<Eigen::VectorXd> qdot) override;
  void set_input(const PhsInput& input) { input_ = input; }
  const PhsInput& input() const { return input_; }

 private:
  const PhsRod& rod_;
  PhsInput input_;
};

/// Absolute tolerances scaled to the energy: atol_i = rtol sqrt(2 energy / (L k_i)), where k_i
/// is the Hessian density of component i (Kse, 1/(rho A), Kbt, (rho J)^-1 diagonals), so that
/// every component's error carries the same energy. `energy` > 0, J.
Eigen::VectorXd energy_scaled_atol(const PhsRod& rod, double rtol, double energy);

/// A release test: held by a global tip force (statics), then released at t = 0.
struct PhsReleaseOptions {
  Eigen::Vector3d tip_force = Eigen::Vector3d(0.5, 0.0, 0.0);  ///< N, global frame.
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();           ///< m/s^2, global frame.
  int elements = 20;
  double duration = 1.5;         ///< s.
  double output_dt = 1e-3;       ///< s.
  int frame_count = 0;           ///< Centreline frames stored, evenly spread over the outputs.
  IntegratorOptions integrator;  ///< atol empty: energy_scaled_atol(rtol, H(0)).

  void validate() const;
};

/// Outputs of simulate_phs_release (SI).
struct PhsReleaseResult {
  Eigen::VectorXd time;                                          ///< s, (T).
  Eigen::Matrix<double, Eigen::Dynamic, 3> tip_position;         ///< m, (T, 3).
  Eigen::VectorXd energy;                                        ///< H_d, J, (T).
  Eigen::VectorXd dissipated;                                    ///< J, (T).
  Eigen::VectorXd supplied;                                      ///< J, (T).
  double energy_balance_residual = 0.0;                          ///< max |H - H0 + D - S| / H0.
  Eigen::VectorXd frame_times;                                   ///< s, (F).
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, 3>> frames;  ///< F of (n + 2, 3).
  IntegratorStats stats;
  double wall_time_s = 0.0;  ///< Integration alone (statics excluded).
};

/// Runs the release: statics with the tip force (and gravity), state_from_statics, then the
/// integrator with zero boundary inputs (clamped base, free tip) and gravity.
PhsReleaseResult simulate_phs_release(const RodParams& rod, const PhsReleaseOptions& options);

}  // namespace phrod
