#include "phrod/loop/reduced_model.hpp"
#include "phrod/core/constants.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <complex>
#include <stdexcept>
#include <vector>

#include "phrod/core/validation.hpp"

namespace phrod {

namespace {

constexpr double kTipStep = 1e-10;  // the tip is linear at this scale (strains, momenta, m)

// One eigenvalue with the modes that share it (the x and y bending modes are degenerate): its
// contribution to the response to the input is v_eff / (s - lambda), v_eff = sum_j v_j (w_j' b).
struct ModeGroup {
  std::complex<double> value;
  Eigen::VectorXcd response;  // v_eff, in the original coordinates
  double position_weight = 0.0;
  double deflection_weight = 0.0;
};

}  // namespace

ReducedModelReport reduce_plant(const ClosedLoop& loop, int axis) {
  require_count("axis", axis, 0, 1);
  const int n_rod = loop.rod_state_size();
  const int size = n_rod + 4;  // the plant's states (an observer's, if any, are not the plant's)
  const Eigen::VectorXd state = Eigen::VectorXd::Zero(loop.state_size());
  Eigen::SparseMatrix<double> jacobian = loop.jacobian_pattern();
  loop.plant_jacobian(state, Eigen::Vector3d::Zero(), jacobian);
  const Eigen::MatrixXd A = Eigen::MatrixXd(jacobian).topLeftCorner(size, size);
  const Eigen::VectorXd scaling = loop.energy_scaling().head(size);

  // Input and outputs of the axis.
  Eigen::VectorXd b = Eigen::VectorXd::Zero(size);
  b[n_rod + 2 + axis] = 1.0;  // F enters the tube's momentum balance
  Eigen::RowVectorXd c_position = Eigen::RowVectorXd::Zero(size);
  c_position[n_rod + axis] = 1.0;
  Eigen::RowVectorXd c_deflection(size);
  Eigen::VectorXd perturbed = state;
  for (int column = 0; column < size; ++column) {
    perturbed[column] = kTipStep;
    const double up = loop.tip_position(perturbed)[axis] - perturbed[n_rod + axis];
    perturbed[column] = -kTipStep;
    const double down = loop.tip_position(perturbed)[axis] - perturbed[n_rod + axis];
    perturbed[column] = 0.0;
    c_deflection[column] = (up - down) / (2.0 * kTipStep);
  }

  // Eigen-decomposition in energy coordinates: A = S^-1 (V L V^-1) S.
  const Eigen::MatrixXd scaled = scaling.asDiagonal() * A * scaling.cwiseInverse().asDiagonal();
  Eigen::EigenSolver<Eigen::MatrixXd> solver(scaled, true);
  if (solver.info() != Eigen::Success) {
    throw std::runtime_error("reduce_plant: the eigenvalue iteration did not converge");
  }
  const Eigen::VectorXcd values = solver.eigenvalues();
  const Eigen::MatrixXcd vectors = solver.eigenvectors();
  const Eigen::VectorXcd modal_input =
      vectors.partialPivLu().solve((scaling.cwiseProduct(b)).cast<std::complex<double>>());

  std::vector<ModeGroup> groups;
  std::vector<bool> used(static_cast<size_t>(size), false);
  const Eigen::VectorXcd inverse_scaling = scaling.cwiseInverse().cast<std::complex<double>>();
  for (int j = 0; j < size; ++j) {
    if (used[static_cast<size_t>(j)]) continue;
    ModeGroup group;
    group.value = values[j];
    group.response = Eigen::VectorXcd::Zero(size);
    for (int k = j; k < size; ++k) {
      if (!used[static_cast<size_t>(k)] &&
          std::abs(values[k] - values[j]) <= 1e-6 * std::abs(values[j])) {
        used[static_cast<size_t>(k)] = true;
        group.response += vectors.col(k) * modal_input[k];
      }
    }
    group.response = inverse_scaling.cwiseProduct(group.response);
    const double magnitude = std::max(std::abs(group.value), 1e-300);
    group.position_weight =
        std::abs((c_position.cast<std::complex<double>>() * group.response)(0)) / magnitude;
    group.deflection_weight =
        std::abs((c_deflection.cast<std::complex<double>>() * group.response)(0)) / magnitude;
    groups.push_back(group);
  }
  if (groups.size() < 4) throw std::runtime_error("reduce_plant: fewer than 4 distinct modes");

  // The tube: the two groups with the largest static contribution to p_pzt.
  std::vector<int> order(groups.size());
  for (size_t k = 0; k < order.size(); ++k) order[k] = static_cast<int>(k);
  std::sort(order.begin(), order.end(),
            [&](int a, int c) { return groups[a].position_weight > groups[c].position_weight; });
  std::vector<int> kept = {order[0], order[1]};
  const auto conjugate_of = [&](int index) {
    int best = -1;
    double distance = 1e300;
    for (int k = 0; k < static_cast<int>(groups.size()); ++k) {
      if (k == index) continue;
      const double gap = std::abs(groups[k].value - std::conj(groups[index].value));
      if (gap < distance) {
        distance = gap;
        best = k;
      }
    }
    return distance <= 1e-6 * std::abs(groups[index].value) ? best : -1;
  };
  // The first bending mode: the complex pair with the largest static contribution to delta.
  int bending = -1;
  for (int k = 0; k < static_cast<int>(groups.size()); ++k) {
    if (k == kept[0] || k == kept[1] || groups[k].value.imag() <= 0.0) continue;
    if (bending < 0 || groups[k].deflection_weight > groups[bending].deflection_weight) bending = k;
  }
  const int partner = bending >= 0 ? conjugate_of(bending) : -1;
  if (bending < 0 || partner < 0) {
    throw std::runtime_error("reduce_plant: no complex bending pair found in the plant's modes");
  }
  kept.push_back(bending);
  kept.push_back(partner);

  // T maps the kept modal state (each mode's input coefficient 1) to z.
  Eigen::Matrix4cd T;
  Eigen::Vector4cd lambda;
  for (int column = 0; column < 4; ++column) {
    const ModeGroup& group = groups[static_cast<size_t>(kept[static_cast<size_t>(column)])];
    lambda[column] = group.value;
    const std::complex<double> position =
        (c_position.cast<std::complex<double>>() * group.response)(0);
    const std::complex<double> deflection =
        (c_deflection.cast<std::complex<double>>() * group.response)(0);
    T(0, column) = position;
    T(1, column) = position * group.value;
    T(2, column) = deflection;
    T(3, column) = deflection * group.value;
  }
  const Eigen::Matrix4cd Az = T * lambda.asDiagonal() * T.inverse();
  const Eigen::Vector4cd Bz = T * Eigen::Vector4cd::Ones();

  ReducedModelReport report;
  ReducedModel& model = report.model;
  model.A = Az.real();
  model.B = Bz.real();
  report.imaginary_residue =
      std::max(Az.imag().cwiseAbs().maxCoeff() / Az.real().cwiseAbs().maxCoeff(),
               Bz.imag().cwiseAbs().maxCoeff() / Bz.real().cwiseAbs().maxCoeff());
  // Kinematic rows exact: p' = q, delta' = delta-dot, no direct force on the positions.
  model.A.row(0) << 0.0, 1.0, 0.0, 0.0;
  model.A.row(2) << 0.0, 0.0, 0.0, 1.0;
  model.B[0] = 0.0;
  model.B[2] = 0.0;
  // Static correction: at rest p_pzt = F / K and delta = 0 (the straight rod over the tube).
  const double stiffness = loop.options().piezo.stiffness;
  const double new10 = -stiffness * model.B[1];
  const double new30 = -stiffness * model.B[3];
  report.static_correction = std::max(std::abs(new10 - model.A(1, 0)) / std::abs(model.A(1, 0)),
                                      std::abs(new30 - model.A(3, 0)) / std::abs(model.A(3, 0)));
  model.A(1, 0) = new10;
  model.A(3, 0) = new30;
  report.tube_frequency_hz = std::abs(lambda[0]) / (2.0 * kPi);
  report.first_mode_frequency_hz = std::abs(lambda[2]) / (2.0 * kPi);
  if (!model.valid()) throw std::runtime_error("reduce_plant: the reduced model is not finite");
  return report;
}

}  // namespace phrod
