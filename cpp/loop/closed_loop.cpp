#include "phrod/loop/closed_loop.hpp"
#include "phrod/core/constants.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include "phrod/control/control_law.hpp"
#include "phrod/core/validation.hpp"
#include "phrod/loop/reduced_model.hpp"

namespace phrod {

namespace {

// Central-difference steps: the tip position is nearly linear in the strains, so the
// truncation error is negligible and round-off ~ eps |p| / step stays near 1e-9 relative.
constexpr double kStrainStep = 1e-7;

PhsRodOptions rod_options(const ClosedLoopOptions& options) {
  PhsRodOptions rod;
  rod.elements = options.elements;
  return rod;
}

}  // namespace

void ObserverOptions::validate() const {
  require_non_negative("ObserverOptions.modal_gain", modal_gain, "1/s");
  const char* problem = noise.check();
  if (problem[0] != '\0') throw std::invalid_argument(problem);
  for (const auto* model : {&model_x, &model_y}) {
    if (*model && !(*model)->valid()) {
      throw std::invalid_argument(
          "ObserverOptions: a reduced model must be finite with exact kinematic rows "
          "(A(0,:) = e2', A(2,:) = e4', B(0) = B(2) = 0) and B(1) > 0");
    }
  }
}

void ClosedLoopOptions::validate() const {
  require_count("ClosedLoopOptions.elements", elements, 1, 10000);
  piezo.validate();
  gains.validate();
  if (controller_piezo) controller_piezo->validate();
  if (feedback == Feedback::kObserver) observer.validate();
  actuator.validate();
}

ClosedLoop::ClosedLoop(const RodParams& rod, const ClosedLoopOptions& options)
    : rod_params_(rod),
      options_(options),
      rod_((options.validate(), rod), rod_options(options)),
      tube_(options.piezo),
      controller_(options.believed_piezo(), options.gains),
      actuator_(options.actuator, options.piezo.force_factor) {
  const int n_rod = rod_.state_size();
  if (options_.feedback == Feedback::kObserver) {
    // The controller's model: given, or reduced from the plant it believes in.
    const std::optional<ReducedModel>* given[2] = {&options_.observer.model_x,
                                                   &options_.observer.model_y};
    std::optional<ClosedLoop> believed;
    for (int axis = 0; axis < 2; ++axis) {
      if (*given[axis]) {
        models_[axis] = **given[axis];
      } else {
        if (!believed) {
          ClosedLoopOptions plant = options_;
          plant.feedback = Feedback::kActuator;
          plant.piezo = options_.believed_piezo();
          plant.controller_piezo.reset();
          believed.emplace(rod_params_, plant);
        }
        models_[axis] = reduce_plant(*believed, axis).model;
      }
      if (!continuous_observer_gain(models_[axis], options_.observer.noise,
                                    observer_gains_[axis])) {
        throw std::runtime_error(
            "ClosedLoop: the observer's CARE has no solution from L = 0 (the reduced model of "
            "axis " +
            std::to_string(axis) +
            " is not Hurwitz, or Newton-Kleinman did not "
            "converge in 60 iterations)");
      }
    }
    observer_states_ = 8;
  }
  actuator_states_ = 2 * actuator_.states_per_axis();
  const int size = n_rod + 4 + observer_states_ + actuator_states_;
  rod_jacobian_ = rod_.jacobian_pattern();
  scratch_.resize(n_rod);
  // Pattern: the rod's; the tube's momentum acts on the rows of the first cell (base
  // velocity); the tube's position row on its momentum; the tube's momentum rows on
  // everything (the tip position depends on every strain).
  std::vector<Eigen::Triplet<double>> entries;
  const Eigen::SparseMatrix<double>& rod_pattern = rod_.jacobian_pattern();
  for (int column = 0; column < rod_pattern.outerSize(); ++column) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(rod_pattern, column); it; ++it) {
      entries.emplace_back(it.row(), it.col(), 1.0);
    }
  }
  const int first_cell_rows = std::min(PhsRod::kBlock, n_rod);
  for (int axis = 0; axis < 2; ++axis) {
    for (int row = 0; row < first_cell_rows; ++row)
      entries.emplace_back(row, n_rod + 2 + axis, 1.0);
    entries.emplace_back(n_rod + axis, n_rod + axis, 1.0);      // diagonal
    entries.emplace_back(n_rod + axis, n_rod + 2 + axis, 1.0);  // p' = m / M
    for (int column = 0; column < size; ++column)
      entries.emplace_back(n_rod + 2 + axis, column, 1.0);
  }
  // Observer rows: dense (y_tip); actuator rows: dense (beta).
  for (int row = n_rod + 4; row < size; ++row) {
    for (int column = 0; column < size; ++column) entries.emplace_back(row, column, 1.0);
  }
  pattern_.resize(size, size);
  pattern_.setFromTriplets(entries.begin(), entries.end(), [](double a, double) { return a; });
  pattern_.makeCompressed();
  for (int k = 0; k < pattern_.nonZeros(); ++k) pattern_.valuePtr()[k] = 0.0;
  // The Newton pattern: the rod's block at rest, everything else as in pattern_.
  const Eigen::SparseMatrix<double>& rod_rest = rod_.rest_jacobian_pattern();
  std::vector<Eigen::Triplet<double>> kept;
  std::vector<char> at_rest(static_cast<std::size_t>(n_rod), 0);  // rows of one rod column
  for (int column = 0; column < pattern_.outerSize(); ++column) {
    if (column < n_rod) {
      for (Eigen::SparseMatrix<double>::InnerIterator it(rod_rest, column); it; ++it)
        at_rest[static_cast<std::size_t>(it.row())] = 1;
    }
    for (Eigen::SparseMatrix<double>::InnerIterator it(pattern_, column); it; ++it) {
      const bool in_rod_block = it.row() < n_rod && column < n_rod;
      if (!in_rod_block || at_rest[static_cast<std::size_t>(it.row())]) {
        kept.emplace_back(it.row(), column, 1.0);
      }
    }
    if (column < n_rod) {
      for (Eigen::SparseMatrix<double>::InnerIterator it(rod_rest, column); it; ++it)
        at_rest[static_cast<std::size_t>(it.row())] = 0;
    }
  }
  newton_pattern_.resize(size, size);
  newton_pattern_.setFromTriplets(kept.begin(), kept.end());
  newton_pattern_.makeCompressed();
  for (int k = 0; k < newton_pattern_.nonZeros(); ++k) newton_pattern_.valuePtr()[k] = 0.0;
}

PhsInput ClosedLoop::rod_input(const Eigen::Ref<const Eigen::VectorXd>& state) const {
  PhsInput u = PhsInput::Zero();
  // Eq. (43): the tube's velocity is the rod's base velocity e_0^2 (base frame = global: the
  // tube translates the base without rotating it).
  u.head<2>() = actuator_velocity(state);
  return u;
}

Eigen::Vector2d ClosedLoop::actuator_position(
    const Eigen::Ref<const Eigen::VectorXd>& state) const {
  return state.segment<2>(rod_.state_size());
}

Eigen::Vector2d ClosedLoop::actuator_velocity(
    const Eigen::Ref<const Eigen::VectorXd>& state) const {
  return tube_.velocity(state.segment<2>(rod_.state_size() + 2));  // Eq. (40)
}

Eigen::Vector3d ClosedLoop::tip_position(const Eigen::Ref<const Eigen::VectorXd>& state) const {
  if (state.size() != state_size()) {
    throw std::invalid_argument("closed-loop state has size " + std::to_string(state.size()) +
                                ", expected " + std::to_string(state_size()));
  }
  BasePose base;
  base.position.head<2>() = actuator_position(state);
  Eigen::Vector3d position;
  Eigen::Matrix3d rotation;
  rod_.tip_pose(state.head(rod_.state_size()), rod_input(state), base, position, rotation);
  return position;
}

Eigen::Vector2d ClosedLoop::feedback_position(
    const Eigen::Ref<const Eigen::VectorXd>& state) const {
  if (options_.feedback != Feedback::kTip) return actuator_position(state);
  return tip_position(state).head<2>();
}

const ReducedModel& ClosedLoop::observer_model(int axis) const {
  if (options_.feedback != Feedback::kObserver) {
    throw std::invalid_argument(
        "observer_model: this loop has no observer (feedback != kObserver)");
  }
  require_count("axis", axis, 0, 1);
  return models_[axis];
}

const ObserverGain& ClosedLoop::observer_gain(int axis) const {
  observer_model(axis);
  return observer_gains_[axis];
}

Eigen::Vector4d ClosedLoop::observer_estimate(const Eigen::Ref<const Eigen::VectorXd>& state,
                                              int axis) const {
  observer_model(axis);
  if (state.size() != state_size()) {
    throw std::invalid_argument("closed-loop state has size " + std::to_string(state.size()) +
                                ", expected " + std::to_string(state_size()));
  }
  return state.segment<4>(plant_state_size() + 4 * axis);
}

Eigen::MatrixXd ClosedLoop::plant_linearization() const {
  Eigen::SparseMatrix<double> matrix = pattern_;
  plant_jacobian(Eigen::VectorXd::Zero(state_size()), Eigen::Vector3d::Zero(), matrix);
  return Eigen::MatrixXd(matrix).topLeftCorner(plant_state_size(), plant_state_size());
}

Eigen::Vector2d ClosedLoop::rod_base_force(const Eigen::Ref<const Eigen::VectorXd>& state) const {
  // Eq. (45): the rod's output conjugate to the base velocity, y = g' grad H.
  return rod_.output(state.head(rod_.state_size()), rod_input(state)).head<2>();
}

Eigen::Vector2d ClosedLoop::actuator_force(const Eigen::Ref<const Eigen::VectorXd>& state,
                                           const Eigen::Vector2d& target) const {
  if (options_.feedback == Feedback::kObserver) {
    // Collocated energy shaping with the estimated velocity, and the damping injection
    // -bt (q^ - g delta^) (control_law.hpp).
    const Eigen::Vector2d position = actuator_position(state);
    Eigen::Vector2d force;
    for (int axis = 0; axis < 2; ++axis) {
      const Eigen::Vector4d z = state.segment<4>(plant_state_size() + 4 * axis);
      force[axis] =
          observer_damping_force(controller_.axis_gains(axis), options_.observer.modal_gain,
                                 target[axis], position[axis], z[1], z[2]);
    }
    return force;
  }
  return controller_.force(feedback_position(state), target, actuator_position(state),
                           actuator_velocity(state));  // Eq. (61)
}

Eigen::Vector2d ClosedLoop::voltage(const Eigen::Ref<const Eigen::VectorXd>& state,
                                    const Eigen::Vector2d& target) const {
  return tube_.voltage_from_force(actuator_force(state, target));
}

PhsInput ClosedLoop::plant_input(const Eigen::Ref<const Eigen::VectorXd>& state,
                                 const Eigen::Vector3d& tip_force) const {
  PhsInput u = rod_input(state);
  if (!tip_force.isZero(0.0)) {
    // The rod's tip input is a force in the tip's material frame: N_{n+1} = R(L)' F.
    BasePose base;
    base.position.head<2>() = actuator_position(state);
    Eigen::Vector3d position;
    Eigen::Matrix3d rotation;
    rod_.tip_pose(state.head(rod_.state_size()), u, base, position, rotation);
    u.segment<3>(6) = rotation.transpose() * tip_force;
  }
  return u;
}

void ClosedLoop::plant_rhs(const Eigen::Ref<const Eigen::VectorXd>& state,
                           const Eigen::Vector2d& actuator_force, const Eigen::Vector3d& tip_force,
                           Eigen::Ref<Eigen::VectorXd> xdot) const {
  const int n_rod = rod_.state_size();
  if (state.size() != state_size() || xdot.size() != state_size()) {
    throw std::invalid_argument("closed-loop state has size " + std::to_string(state.size()) +
                                ", expected " + std::to_string(state_size()));
  }
  const PhsInput u = plant_input(state, tip_force);
  rod_.rhs(state.head(n_rod), u, xdot.head(n_rod));
  Eigen::Vector2d position_rate, momentum_rate;
  // Eq. (46)/(55): the tube driven by its actuation force, loaded by the rod's base force.
  tube_.derivative(actuator_position(state), state.segment<2>(n_rod + 2), actuator_force,
                   rod_.output(state.head(n_rod), u).head<2>(), position_rate, momentum_rate);
  xdot.segment<2>(n_rod) = position_rate;
  xdot.segment<2>(n_rod + 2) = momentum_rate;
  xdot.tail(observer_states_ + actuator_states_).setZero();
}

void ClosedLoop::rhs(const Eigen::Ref<const Eigen::VectorXd>& state, const Eigen::Vector2d& target,
                     Eigen::Ref<Eigen::VectorXd> xdot) const {
  const Eigen::Vector2d force = actuator_force(state, target);
  if (actuator_.is_linear()) {
    plant_rhs(state, force, Eigen::Vector3d::Zero(), xdot);
  } else {
    // The tube driven by the actuator chain's force; the chain's linear states.
    Eigen::Vector2d tube;
    for (int axis = 0; axis < 2; ++axis) {
      const double* states = state.data() + actuator_offset(axis);
      tube[axis] = actuator_.evaluate(force[axis], states, memory_[axis]).force;
    }
    plant_rhs(state, tube, Eigen::Vector3d::Zero(), xdot);
    for (int axis = 0; axis < 2; ++axis) {
      actuator_.rates(force[axis], state.data() + actuator_offset(axis), memory_[axis],
                      xdot.data() + actuator_offset(axis));
    }
  }
  if (observer_states_ == 0) return;
  // The observer: z^' = A z^ + B beta + L (y - C z^), y = [p_pzt, p_tip].
  const Eigen::Vector2d position = actuator_position(state);
  const Eigen::Vector3d tip = tip_position(state);
  const Eigen::Matrix<double, 2, 4> C = ReducedModel::C();
  for (int axis = 0; axis < 2; ++axis) {
    const int offset = plant_state_size() + 4 * axis;
    const Eigen::Vector4d z = state.segment<4>(offset);
    const Eigen::Vector2d measured(position[axis], tip[axis]);
    xdot.segment<4>(offset) = models_[axis].A * z + models_[axis].B * force[axis] +
                              observer_gains_[axis] * (measured - C * z);
  }
}

template <class Visit>
void ClosedLoop::tip_sensitivity(const Eigen::Ref<const Eigen::VectorXd>& state,
                                 Visit visit) const {
  const int n_rod = rod_.state_size();
  const PhsInput u = rod_input(state);
  const Eigen::VectorXd x = state.head(n_rod);
  Eigen::VectorXd perturbed = x;
  BasePose base;
  base.position.head<2>() = actuator_position(state);
  for (int k = 1; k <= rod_.elements(); ++k) {
    for (int block : {0, 2}) {  // x1 (shear/extension) and x3 (bending/torsion)
      for (int component = 0; component < 3; ++component) {
        const int column = PhsRod::index(k, block) + component;
        perturbed[column] = x[column] + kStrainStep;
        Eigen::Vector3d up, down;
        Eigen::Matrix3d rotation;
        rod_.tip_pose(perturbed, u, base, up, rotation);
        perturbed[column] = x[column] - kStrainStep;
        rod_.tip_pose(perturbed, u, base, down, rotation);
        perturbed[column] = x[column];
        visit(column, (up[0] - down[0]) / (2.0 * kStrainStep),
              (up[1] - down[1]) / (2.0 * kStrainStep));
      }
    }
  }
}

void ClosedLoop::plant_jacobian(const Eigen::Ref<const Eigen::VectorXd>& state,
                                const Eigen::Vector3d& tip_force,
                                Eigen::SparseMatrix<double>& jacobian) const {
  const int n_rod = rod_.state_size();
  if (jacobian.rows() != state_size() || jacobian.nonZeros() != pattern_.nonZeros()) {
    throw std::invalid_argument(
        "the Jacobian passed to ClosedLoop::jacobian must be a copy of jacobian_pattern()");
  }
  for (int k = 0; k < jacobian.nonZeros(); ++k) jacobian.valuePtr()[k] = 0.0;
  // A push enters through R(L)' F; its dependence on the strains is left out (documented).
  const PhsInput u = plant_input(state, tip_force);
  const Eigen::VectorXd x = state.head(n_rod);

  // The rod block, analytic.
  rod_.jacobian(x, u, rod_jacobian_);
  for (int column = 0; column < rod_jacobian_.outerSize(); ++column) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(rod_jacobian_, column); it; ++it) {
      jacobian.coeffRef(it.row(), it.col()) = it.value();
    }
  }
  const double mass = options_.piezo.mass;
  const int first_cell_rows = std::min(PhsRod::kBlock, n_rod);
  // d f_rod / d m_pzt through the base velocity: f_rod is affine in u, so a difference is exact.
  Eigen::VectorXd plus(n_rod), minus(n_rod);
  for (int axis = 0; axis < 2; ++axis) {
    const double step = 1e-6 * std::max(1.0, std::abs(u[axis]));
    PhsInput up = u, down = u;
    up[axis] += step;
    down[axis] -= step;
    rod_.rhs(x, up, plus);
    rod_.rhs(x, down, minus);
    for (int row = 0; row < first_cell_rows; ++row) {
      jacobian.coeffRef(row, n_rod + 2 + axis) = (plus[row] - minus[row]) / (2.0 * step) / mass;
    }
    jacobian.coeffRef(n_rod + axis, n_rod + 2 + axis) = 1.0 / mass;  // p' = m / M
  }
  // The tube's momentum rows: m' = -K p - b m/M + F - y_q0(X).
  for (int axis = 0; axis < 2; ++axis) {
    const int row = n_rod + 2 + axis;
    jacobian.coeffRef(row, n_rod + axis) = -options_.piezo.stiffness;
    PhsInput up = u, down = u;
    const double step = 1e-6 * std::max(1.0, std::abs(u[axis]));
    up[axis] += step;
    down[axis] -= step;
    const Eigen::Vector2d force_change =
        (rod_.output(x, up).head<2>() - rod_.output(x, down).head<2>()) / (2.0 * step) / mass;
    jacobian.coeffRef(row, n_rod + 2 + axis) += -options_.piezo.damping / mass - force_change[axis];
    jacobian.coeffRef(n_rod + 2 + (1 - axis), n_rod + 2 + axis) += -force_change[1 - axis];
  }
  // -d y_q0 / d x_rod: the base force depends on the first cell only.
  Eigen::VectorXd perturbed = x;
  for (int column = 0; column < first_cell_rows; ++column) {
    const double step = 1e-6 * std::max(1e-3, std::abs(x[column]));
    perturbed[column] = x[column] + step;
    const Eigen::Vector2d up = rod_.output(perturbed, u).head<2>();
    perturbed[column] = x[column] - step;
    const Eigen::Vector2d down = rod_.output(perturbed, u).head<2>();
    perturbed[column] = x[column];
    for (int axis = 0; axis < 2; ++axis) {
      jacobian.coeffRef(n_rod + 2 + axis, column) -= (up[axis] - down[axis]) / (2.0 * step);
    }
  }
}

void ClosedLoop::jacobian(const Eigen::Ref<const Eigen::VectorXd>& state,
                          const Eigen::Vector2d& target,
                          Eigen::SparseMatrix<double>& jacobian) const {
  jacobian_at(state, target, jacobian, false);
}

void ClosedLoop::jacobian_at(const Eigen::Ref<const Eigen::VectorXd>& state,
                             const Eigen::Vector2d& target, Eigen::SparseMatrix<double>& jacobian,
                             bool small_signal) const {
  plant_jacobian(state, Eigen::Vector3d::Zero(), jacobian);
  if (actuator_.is_linear()) {
    add_controller_partials(state, jacobian);
    return;
  }
  // The controller's partials d beta / dX, as the difference the F = beta code adds to the
  // tube's momentum rows, then chained: dF/dX = dF/dbeta d beta/dX + dF/da, and the actuator's
  // rows da'/dX = da'/dbeta d beta/dX + da'/da.
  const int size = state_size();
  const int n_rod = rod_.state_size();
  Eigen::MatrixXd plant_rows(2, size), beta_rows(2, size);
  for (int axis = 0; axis < 2; ++axis) {
    for (int column = 0; column < size; ++column) {
      plant_rows(axis, column) = jacobian.coeff(n_rod + 2 + axis, column);
    }
  }
  add_controller_partials(state, jacobian);
  const Eigen::Vector2d beta = actuator_force(state, target);
  const int n = actuator_.states_per_axis();
  std::vector<double> force_states(n), rates_beta(n), rates_states(n * n);
  for (int axis = 0; axis < 2; ++axis) {
    const int row = n_rod + 2 + axis;
    for (int column = 0; column < size; ++column) {
      beta_rows(axis, column) = jacobian.coeff(row, column) - plant_rows(axis, column);
    }
    double force_beta = 0.0;
    const int offset = actuator_offset(axis);
    actuator_.partials(beta[axis], state.data() + offset, memory_[axis], small_signal, force_beta,
                       force_states.data(), rates_beta.data(), rates_states.data());
    for (int column = 0; column < size; ++column) {
      jacobian.coeffRef(row, column) =
          plant_rows(axis, column) + force_beta * beta_rows(axis, column);
    }
    for (int j = 0; j < n; ++j) jacobian.coeffRef(row, offset + j) += force_states[j];
    for (int k = 0; k < n; ++k) {
      for (int column = 0; column < size; ++column) {
        jacobian.coeffRef(offset + k, column) = rates_beta[k] * beta_rows(axis, column);
      }
      for (int j = 0; j < n; ++j)
        jacobian.coeffRef(offset + k, offset + j) += rates_states[k * n + j];
    }
  }
}

void ClosedLoop::add_controller_partials(const Eigen::Ref<const Eigen::VectorXd>& state,
                                         Eigen::SparseMatrix<double>& jacobian) const {
  const int n_rod = rod_.state_size();
  const double mass = options_.piezo.mass;
  const ControllerParams& gains = options_.gains;
  if (options_.feedback == Feedback::kObserver) {
    const double g = options_.observer.modal_gain;
    const Eigen::Matrix<double, 2, 4> C = ReducedModel::C();
    for (int axis = 0; axis < 2; ++axis) {
      const int row = n_rod + 2 + axis;
      const int offset = plant_state_size() + 4 * axis;
      // d beta / d p_pzt = K - Kt; d beta / d z^ = [0, b - bt, bt g, 0].
      const ObserverLawPartials partials =
          observer_damping_partials(controller_.axis_gains(axis), g);
      const double d_position = partials.d_actuator_position;
      const Eigen::RowVector4d d_estimate(partials.d_estimate[0], partials.d_estimate[1],
                                          partials.d_estimate[2], partials.d_estimate[3]);
      jacobian.coeffRef(row, n_rod + axis) += d_position;
      for (int i = 0; i < 4; ++i) jacobian.coeffRef(row, offset + i) += d_estimate[i];
      // The observer's rows: A - L C + B d beta / d z^; d / d p_pzt = B (K - Kt) + L (1, 1)'
      // (the tip moves with the base); d / d x_rod = L(:, 1) d p_tip / d x_rod below.
      const ReducedModel& model = models_[axis];
      const ObserverGain& L = observer_gains_[axis];
      const Eigen::Matrix4d block = model.A - L * C + model.B * d_estimate;
      for (int i = 0; i < 4; ++i) {
        for (int j = 0; j < 4; ++j) jacobian.coeffRef(offset + i, offset + j) += block(i, j);
        jacobian.coeffRef(offset + i, n_rod + axis) += model.B[i] * d_position + L(i, 0) + L(i, 1);
      }
    }
    tip_sensitivity(state, [&](int column, double dx, double dy) {
      const double derivative[2] = {dx, dy};
      for (int axis = 0; axis < 2; ++axis) {
        const int offset = plant_state_size() + 4 * axis;
        for (int i = 0; i < 4; ++i) {
          jacobian.coeffRef(offset + i, column) += observer_gains_[axis](i, 1) * derivative[axis];
        }
      }
    });
    return;
  }
  // The controller's partials, eq. (61): d beta / d p_pzt = K - Kt (the fed-back position moves
  // with the base in both feedbacks), d beta / d m_pzt = (b - bt) / M.
  for (int axis = 0; axis < 2; ++axis) {
    const int row = n_rod + 2 + axis;
    const IdaPbcPartials partials = ida_pbc_partials(controller_.axis_gains(axis));
    jacobian.coeffRef(row, n_rod + axis) +=
        partials.d_actuator_position + partials.d_fed_back_position;
    jacobian.coeffRef(row, n_rod + 2 + axis) += partials.d_actuator_velocity / mass;
  }
  // -Kt d p_tip / d x_rod through the strains (non-collocated feedback only).
  if (options_.feedback == Feedback::kTip) {
    tip_sensitivity(state, [&](int column, double dx, double dy) {
      jacobian.coeffRef(n_rod + 2, column) -= gains.Kt[0] * dx;
      jacobian.coeffRef(n_rod + 3, column) -= gains.Kt[1] * dy;
    });
  }
}

ClosedLoopSample ClosedLoop::sample(const Eigen::Ref<const Eigen::VectorXd>& state,
                                    const Eigen::Vector2d& target) const {
  ClosedLoopSample out;
  out.tip = tip_position(state);
  const int n_rod = rod_.state_size();
  const Eigen::Vector2d fed_back = options_.feedback == Feedback::kTip
                                       ? Eigen::Vector2d(out.tip.head<2>())
                                       : actuator_position(state);
  // As actuator_force and feedback_position, with the tip computed above.
  const Eigen::Vector2d force = options_.feedback == Feedback::kObserver
                                    ? actuator_force(state, target)
                                    : controller_.force(fed_back, target, actuator_position(state),
                                                        actuator_velocity(state));  // Eq. (61)
  if (actuator_.is_linear()) {
    out.voltage = tube_.voltage_from_force(force);
  } else {
    for (int axis = 0; axis < 2; ++axis) {
      out.voltage[axis] =
          actuator_.evaluate(force[axis], state.data() + actuator_offset(axis), memory_[axis])
              .electrode_voltage;
    }
  }
  const double rod_energy = rod_.hamiltonian(state.head(n_rod));
  out.energy = rod_energy + tube_.energy(actuator_position(state), state.segment<2>(n_rod + 2));
  out.desired_energy = controller_.desired_hamiltonian(rod_energy, state.segment<2>(n_rod + 2),
                                                       fed_back, target);  // Eq. (58)
  return out;
}

double ClosedLoop::energy(const Eigen::Ref<const Eigen::VectorXd>& state) const {
  const int n_rod = rod_.state_size();
  return rod_.hamiltonian(state.head(n_rod)) +
         tube_.energy(actuator_position(state), state.segment<2>(n_rod + 2));
}

double ClosedLoop::desired_energy(const Eigen::Ref<const Eigen::VectorXd>& state,
                                  const Eigen::Vector2d& target) const {
  const int n_rod = rod_.state_size();
  return controller_.desired_hamiltonian(rod_.hamiltonian(state.head(n_rod)),
                                         state.segment<2>(n_rod + 2), feedback_position(state),
                                         target);  // Eq. (58)
}

double ClosedLoop::dissipated_power(const Eigen::Ref<const Eigen::VectorXd>& state) const {
  return rod_.dissipated_power(state.head(rod_.state_size())) +
         options_.piezo.damping * actuator_velocity(state).squaredNorm();
}

double ClosedLoop::supplied_power(const Eigen::Ref<const Eigen::VectorXd>& state,
                                  const Eigen::Vector2d& target) const {
  return tube_force(state, target).dot(actuator_velocity(state));
}

Eigen::Vector2d ClosedLoop::tube_force(const Eigen::Ref<const Eigen::VectorXd>& state,
                                       const Eigen::Vector2d& target) const {
  const Eigen::Vector2d beta = actuator_force(state, target);
  if (actuator_.is_linear()) return beta;
  Eigen::Vector2d force;
  for (int axis = 0; axis < 2; ++axis) {
    force[axis] =
        actuator_.evaluate(beta[axis], state.data() + actuator_offset(axis), memory_[axis]).force;
  }
  return force;
}

ActuatorAxisEvaluation ClosedLoop::actuator_evaluation(
    const Eigen::Ref<const Eigen::VectorXd>& state, const Eigen::Vector2d& target, int axis) const {
  require_count("axis", axis, 0, 1);
  if (state.size() != state_size()) {
    throw std::invalid_argument("closed-loop state has size " + std::to_string(state.size()) +
                                ", expected " + std::to_string(state_size()));
  }
  const double beta = actuator_force(state, target)[axis];
  if (actuator_.is_linear()) {
    ActuatorAxisEvaluation linear;
    linear.command_voltage = linear.electrode_voltage = linear.stroke = linear.effective_voltage =
        options_.piezo.force_factor * beta;
    linear.force = beta;
    return linear;
  }
  return actuator_.evaluate(beta, state.data() + actuator_offset(axis), memory_[axis]);
}

void ClosedLoop::reset_actuator_memory() const { memory_[0] = memory_[1] = ActuatorAxisMemory{}; }

void ClosedLoop::update_actuator_memory(const Eigen::Ref<const Eigen::VectorXd>& state,
                                        const Eigen::Vector2d& target) const {
  if (actuator_.is_linear()) return;
  const Eigen::Vector2d beta = actuator_force(state, target);
  for (int axis = 0; axis < 2; ++axis) {
    actuator_.update_memory(beta[axis], state.data() + actuator_offset(axis), memory_[axis]);
  }
}

const ActuatorAxisMemory& ClosedLoop::actuator_memory(int axis) const {
  require_count("axis", axis, 0, 1);
  return memory_[axis];
}

void ClosedLoop::set_actuator_memory(int axis, const ActuatorAxisMemory& memory) const {
  require_count("axis", axis, 0, 1);
  memory_[axis] = memory;
}

double ClosedLoop::hysteresis_dissipated() const {
  return actuator_.dissipation_joules(memory_[0].dissipated + memory_[1].dissipated,
                                      options_.piezo.stiffness);
}

double ClosedLoop::electrode_power(const Eigen::Ref<const Eigen::VectorXd>& state,
                                   const Eigen::Vector2d& target) const {
  const Eigen::Vector2d velocity = actuator_velocity(state);
  double power = 0.0;
  for (int axis = 0; axis < 2; ++axis) {
    power += actuator_evaluation(state, target, axis).electrode_voltage /
             options_.piezo.force_factor * velocity[axis];
  }
  return power;
}

Eigen::VectorXd ClosedLoop::equilibrium(const Eigen::Vector2d& target) const {
  require_finite("target", target, "m");
  Eigen::VectorXd state = Eigen::VectorXd::Zero(state_size());
  state.segment<2>(rod_.state_size()) = target;  // the straight rod over the tube at p*
  for (int axis = 0; axis < observer_states_ / 4; ++axis) {
    state[plant_state_size() + 4 * axis] = target[axis];  // z^ = [p*, 0, 0, 0]
  }
  if (!actuator_.is_linear()) {
    // The chain at rest at the equilibrium's beta (an equilibrium of the loop only when the
    // chain's static gain is 1, e.g. compensated exactly; the linearisation does not depend
    // on it: docs/model.md).
    const Eigen::Vector2d beta = actuator_force(state, target);
    for (int axis = 0; axis < 2; ++axis) {
      ActuatorAxisMemory rest;
      actuator_.rest(beta[axis], state.data() + actuator_offset(axis), rest);
    }
  }
  return state;
}

Eigen::MatrixXd ClosedLoop::linearization(const Eigen::Vector2d& target) const {
  Eigen::SparseMatrix<double> jacobian_matrix = pattern_;
  jacobian_at(equilibrium(target), target, jacobian_matrix, true);
  return Eigen::MatrixXd(jacobian_matrix);
}

Eigen::VectorXd ClosedLoop::scaled_atol(double rtol, double stroke, double stiffness) const {
  require_positive("rtol", rtol, "");
  require_positive("stroke", stroke, "m");
  require_positive("stiffness", stiffness, "N/m");
  const PiezoParams& piezo = options_.piezo;
  const int n_rod = rod_.state_size();
  Eigen::VectorXd atol(state_size());
  atol.head(n_rod) = energy_scaled_atol(rod_, rtol, 0.5 * stiffness * stroke * stroke);
  atol.segment<2>(n_rod).setConstant(rtol * stroke);
  atol.segment<2>(n_rod + 2).setConstant(rtol * stroke * std::sqrt(piezo.stiffness * piezo.mass));
  for (int axis = 0; axis < observer_states_ / 4; ++axis) {
    // Positions by rtol stroke, velocities by rtol stroke sqrt(K / M).
    const int offset = plant_state_size() + 4 * axis;
    const double velocity = rtol * stroke * std::sqrt(piezo.stiffness / piezo.mass);
    atol.segment<4>(offset) << rtol * stroke, velocity, rtol * stroke, velocity;
  }
  // The actuator's states are voltages: by rtol times the voltage of the stroke, f K stroke.
  atol.tail(actuator_states_).setConstant(rtol * stroke * piezo.force_factor * piezo.stiffness);
  return atol;
}

Eigen::VectorXd ClosedLoop::energy_scaling() const {
  // sqrt of the Hessian of H_d per state: in these coordinates a port-Hamiltonian matrix
  // (J - R) Q becomes Q^1/2 (J - R) Q^1/2, skew plus negative semi-definite, whose eigenvalues
  // are well conditioned. Unscaled, the fibre's matrix spans 1e-16..1e16 and a dense
  // eigen-solver returns eigenvalues off by 1e6 (measured).
  const int n_rod = rod_.state_size();
  const double h = rod_.spacing();
  const Eigen::Vector3d shear = rod_params_.Kse().diagonal();
  const Eigen::Vector3d bending = rod_params_.Kbt().diagonal();
  const Eigen::Vector3d inertia = rod_params_.rotational_inertia_per_length().diagonal();
  Eigen::VectorXd scaling(state_size());
  for (int k = 1; k <= rod_.elements(); ++k) {
    for (int c = 0; c < 3; ++c) {
      scaling[PhsRod::index(k, 0) + c] = std::sqrt(h * shear[c]);
      scaling[PhsRod::index(k, 1) + c] = std::sqrt(h / rod_params_.mass_per_length());
      scaling[PhsRod::index(k, 2) + c] = std::sqrt(h * bending[c]);
      scaling[PhsRod::index(k, 3) + c] = std::sqrt(h / inertia[c]);
    }
  }
  for (int axis = 0; axis < 2; ++axis) {
    scaling[n_rod + axis] = std::sqrt(options_.gains.Kt[axis] + options_.piezo.stiffness);
    scaling[n_rod + 2 + axis] = std::sqrt(1.0 / options_.piezo.mass);
  }
  for (int axis = 0; axis < observer_states_ / 4; ++axis) {
    // The estimates scaled like the quantities they estimate: positions as p_pzt, velocities
    // as m_pzt / M.
    const int offset = plant_state_size() + 4 * axis;
    const double position = std::sqrt(options_.gains.Kt[axis] + options_.piezo.stiffness);
    const double velocity = std::sqrt(options_.piezo.mass);
    scaling.segment<4>(offset) << position, velocity, position, velocity;
  }
  // The actuator's voltages (no part of H_d): scaled as a tenth of the positions they produce
  // (V / (f K)). The eigenvalues do not depend on it; the eigenvectors' energy shares, which
  // tell bending modes from others (analysis/stability.py), then stay with the rod and the
  // tube, and the creep's own modes keep theirs in the voltages.
  const PiezoParams& piezo = options_.piezo;
  scaling.tail(actuator_states_)
      .setConstant(0.1 * std::sqrt(options_.gains.Kt.maxCoeff() + piezo.stiffness) /
                   (piezo.force_factor * piezo.stiffness));
  return scaling;
}

StabilityReport ClosedLoop::stability(const Eigen::Vector2d& target) const {
  const Eigen::VectorXd scaling = energy_scaling();
  const Eigen::MatrixXd A = scaling.asDiagonal() * linearization(target) *
                            scaling.cwiseInverse().asDiagonal();  // same eigenvalues
  Eigen::EigenSolver<Eigen::MatrixXd> solver(A, false);
  if (solver.info() != Eigen::Success) {
    throw std::runtime_error("stability: the eigenvalue iteration did not converge");
  }
  StabilityReport report;
  std::vector<std::complex<double>> values(solver.eigenvalues().data(),
                                           solver.eigenvalues().data() + A.rows());
  std::sort(values.begin(), values.end(),
            [](const auto& a, const auto& b) { return a.real() > b.real(); });
  report.eigenvalues = Eigen::Map<Eigen::VectorXcd>(values.data(), values.size());
  report.max_real_part = values.front().real();
  report.dominant_frequency_hz = std::abs(values.front().imag()) / (2.0 * kPi);
  double radius = 0.0;
  for (const auto& value : values) radius = std::max(radius, std::abs(value));
  report.stable = report.max_real_part < -1e-12 * radius;
  return report;
}

ClosedLoopSystem::ClosedLoopSystem(const ClosedLoop& loop, const Trajectory& target)
    : loop_(loop), target_(target) {}

void ClosedLoopSystem::rhs(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
                           Eigen::Ref<Eigen::VectorXd> xdot) {
  loop_.rhs(x, target_.position(t), xdot);
}

void ClosedLoopSystem::jacobian(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
                                Eigen::SparseMatrix<double>& jacobian) {
  loop_.jacobian(x, target_.position(t), jacobian);
}

void ClosedLoopSystem::quadrature(double t, const Eigen::Ref<const Eigen::VectorXd>& x,
                                  Eigen::Ref<Eigen::VectorXd> qdot) {
  qdot[0] = loop_.dissipated_power(x);
  qdot[1] = loop_.supplied_power(x, target_.position(t));
  if (qdot.size() > 2) qdot[2] = loop_.electrode_power(x, target_.position(t));
}

void ClosedLoopSystem::set_reversal_tolerance(double volts) {
  require_positive("reversal_tolerance", volts, "V");
  reversal_tolerance_ = volts;
}

void ClosedLoopSystem::accepted_step(double t, const Eigen::VectorXd& x) {
  const Eigen::Vector2d goal = target_.position(t);
  loop_.update_actuator_memory(x, goal);
  if (history_ > 0 && !(t > times_[2])) return;  // the same end twice (an output at a step end)
  // Shift the history and add this step's end.
  times_[0] = times_[1];
  times_[1] = times_[2];
  times_[2] = t;
  inputs_.col(0) = inputs_.col(1);
  inputs_.col(1) = inputs_.col(2);
  for (int axis = 0; axis < 2; ++axis) {
    const ActuatorAxisEvaluation e = loop_.actuator_evaluation(x, goal, axis);
    inputs_(axis, 2) = e.electrode_voltage;
    inputs_(2 + axis, 2) = e.wanted_stroke;
  }
  history_ = std::min(history_ + 1, 3);
  step_limit_ = std::numeric_limits<double>::infinity();
  if (history_ < 3) return;
  const double h1 = times_[2] - times_[1], h0 = times_[1] - times_[0];
  for (int k = 0; k < 4; ++k) {
    // The parabola through the three points: its slope at the newest and its curvature.
    const double d1 = (inputs_(k, 2) - inputs_(k, 1)) / h1;
    const double d0 = (inputs_(k, 1) - inputs_(k, 0)) / h0;
    const double curvature = 2.0 * (d1 - d0) / (h0 + h1);
    const double slope = d1 + 0.5 * curvature * h1;
    if (!(curvature != 0.0) || slope * curvature >= 0.0) continue;  // moving away from one
    const double to_reversal = -slope / curvature;
    const double short_step = std::sqrt(8.0 * reversal_tolerance_ / std::abs(curvature));
    step_limit_ =
        std::min(step_limit_,
                 to_reversal > short_step ? std::max(short_step, 0.5 * to_reversal) : short_step);
  }
}

ClosedLoopResult simulate_closed_loop(const ClosedLoop& loop, const Trajectory& target,
                                      double duration, double output_dt,
                                      const IntegratorOptions& integrator,
                                      const Eigen::VectorXd& initial_state,
                                      double divergence_radius) {
  require_positive("duration", duration, "s");
  require_positive("divergence_radius", divergence_radius, "m");
  require_positive("output_dt", output_dt, "s");
  Eigen::VectorXd start = initial_state;
  if (start.size() == 0) {
    start = Eigen::VectorXd::Zero(loop.state_size());
  } else if (start.size() != loop.state_size()) {
    throw std::invalid_argument("initial_state has size " + std::to_string(start.size()) +
                                ", expected " + std::to_string(loop.state_size()));
  }
  require_finite("initial_state", start, "");
  const long outputs = static_cast<long>(std::floor(duration / output_dt + 1e-9));
  std::vector<double> times;
  times.reserve(static_cast<size_t>(outputs) + 1);
  times.push_back(0.0);
  for (long k = 1; k <= outputs; ++k) times.push_back(k * output_dt);
  if (times.back() < duration - 1e-12 * duration) times.push_back(duration);

  ClosedLoopResult result;
  const Eigen::Index count = static_cast<Eigen::Index>(times.size());
  result.time.resize(count);
  result.tip.resize(count, 2);
  result.target.resize(count, 2);
  result.actuator_position.resize(count, 2);
  result.actuator_velocity.resize(count, 2);
  result.voltage.resize(count, 2);
  result.energy.resize(count);
  result.desired_energy.resize(count);
  result.dissipated.resize(count);
  result.supplied.resize(count);
  result.electrode_supplied = Eigen::VectorXd::Zero(count);
  result.hysteresis_dissipated = Eigen::VectorXd::Zero(count);
  result.effective_voltage = Eigen::Matrix<double, Eigen::Dynamic, 2>::Zero(count, 2);
  loop.reset_actuator_memory();  // the tube at rest at 0 V before t = 0
  Eigen::Index row = 0;
  ClosedLoopSystem system(loop, target);
  IntegratorOptions options = integrator;
  double radius = 1e-6;
  for (Eigen::Index k = 0; k < target.points().rows(); ++k) {
    radius = std::max(radius, target.points().row(k).norm());
  }
  if (options.atol.size() == 0) {
    options.atol = loop.scaled_atol(options.rtol, radius, loop.options().gains.Kt.maxCoeff());
  }
  if (!loop.actuator().is_linear()) {
    // A reversal may cost the plays rtol times the voltage of the scan's radius.
    const PiezoParams& piezo = loop.options().piezo;
    system.set_reversal_tolerance(options.rtol * piezo.force_factor * piezo.stiffness * radius);
  }
  Integrator solver(system, options);
  const auto started = std::chrono::steady_clock::now();
  result.final_state = solver.integrate(
      0.0, start, times, [&](double t, const Eigen::VectorXd& x, const Eigen::VectorXd& q) {
        const Eigen::Vector2d goal = target.position(t);
        const ClosedLoopSample sample = loop.sample(x, goal);
        result.time[row] = t;
        result.tip.row(row) = sample.tip.head<2>().transpose();
        const double error = (result.tip.row(row).transpose() - goal).norm();
        if (!(error <= divergence_radius)) {
          throw std::runtime_error(
              "simulate_closed_loop: the closed loop diverged: tip error " + format_value(error) +
              " m > divergence_radius " + format_value(divergence_radius) +
              " m at t = " + format_value(t) + " s (an unstable gain? see phrod stability)");
        }
        result.target.row(row) = goal.transpose();
        result.actuator_position.row(row) = loop.actuator_position(x).transpose();
        result.actuator_velocity.row(row) = loop.actuator_velocity(x).transpose();
        result.voltage.row(row) = sample.voltage.transpose();
        result.energy[row] = sample.energy;
        result.desired_energy[row] = sample.desired_energy;
        result.dissipated[row] = q.size() > 0 ? q[0] : 0.0;
        result.supplied[row] = q.size() > 1 ? q[1] : 0.0;
        if (q.size() > 2) {
          result.electrode_supplied[row] = q[2];
          result.hysteresis_dissipated[row] = loop.hysteresis_dissipated();
          for (int axis = 0; axis < 2; ++axis) {
            result.effective_voltage(row, axis) =
                loop.actuator_evaluation(x, goal, axis).effective_voltage;
          }
        }
        ++row;
      });
  if (row != count) {
    throw std::runtime_error("simulate_closed_loop: the integrator reported " +
                             std::to_string(row) + " outputs, expected " + std::to_string(count));
  }
  result.wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  result.stats = solver.stats();
  return result;
}

}  // namespace phrod
