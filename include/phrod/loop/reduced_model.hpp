#pragma once
/// @file reduced_model.hpp
/// The reduced per-axis model of modal_observer.hpp derived from the full linearised plant
/// (port-Hamiltonian rod + tube, ClosedLoop::plant_jacobian at the straight equilibrium).
///
/// Method (modal truncation, then physical coordinates):
///  1. A = dF/dX of the plant at X = 0 (F = 0), its eigen-decomposition A = V diag(lambda) W'
///     computed on the energy-scaled matrix; input b = dX'/dF (the tube's momentum row of the
///     axis), outputs c_p = e_{p_pzt} and c_d = d(p_tip - p_pzt)/dX (central differences of
///     the reconstructed tip).
///  2. Kept modes: the two with the largest static contribution |c_p v_k w_k' b / lambda_k|
///     to the tube's position (the tube), and the complex pair with the largest static
///     contribution to the deflection among the others (the first bending mode of the axis).
///  3. With V_r, Lambda_r the kept modes, T = [c_p V_r; c_p V_r Lambda_r; c_d V_r;
///     c_d V_r Lambda_r] maps the modal state to z = [p_pzt, q_pzt, delta, delta']:
///     A_z = T Lambda_r T^-1, B_z = T W_r' b (real to round-off).
///  4. Static correction: the full model at rest has p_pzt = F / K and delta = 0 exactly (the
///     straight rod over the tube); the truncation keeps this only approximately, so A_z(1,0)
///     and A_z(3,0) are set to -K B_z(1) and -K B_z(3) (the size of the change is reported).

#include "phrod/control/modal_observer.hpp"
#include "phrod/loop/closed_loop.hpp"

namespace phrod {

struct ReducedModelReport {
  ReducedModel model;
  double first_mode_frequency_hz = 0.0;  ///< Of the kept bending pair in the full model, Hz.
  double tube_frequency_hz = 0.0;        ///< |lambda| of the kept tube pair, Hz.
  /// max(|dA(1,0)| / |A(1,0)|, |dA(3,0)| / |A(3,0)|) of the static correction.
  double static_correction = 0.0;
  /// Largest imaginary part dropped when taking A_z, B_z real (relative).
  double imaginary_residue = 0.0;
};

/// Reduces the plant of `loop` (its own tube parameters and rod; the controller is ignored)
/// for lateral axis 0 (x) or 1 (y). Throws std::invalid_argument for a bad axis and
/// std::runtime_error when the modes cannot be identified or the eigen-solver fails.
ReducedModelReport reduce_plant(const ClosedLoop& loop, int axis = 0);

}  // namespace phrod
