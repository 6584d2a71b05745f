#pragma once
/// @file radau_iia.hpp
/// The 3-stage Radau IIA collocation method (order 5, L-stable, stiffly accurate) with variable
/// step size, for x' = f(t, x) with a sparse Jacobian of fixed pattern. It is the integrator of
/// choice for the rod's lightly damped bending waves: BDF2 (CVODE capped at order 2) needs
/// ~400 steps per period of the fibre's 30 Hz mode at rtol 1e-6 (its local error is
/// (2/9) (w h)^3), BDF3-5 are not stable next to the imaginary axis, and Radau IIA is both
/// A-stable and of order 5.
///
/// Method (Hairer & Wanner, Solving ODEs II, §IV.8; written here from the equations):
///  - stages Z_i = X_i - x0 solve Z = h (A (x) I) F(Z), solved by a simplified Newton iteration
///    in the coordinates W = (T^-1 (x) I) Z that block-diagonalise A^-1 = T Lambda T^-1: one
///    real system (gamma/h I - J) and one complex system ((alpha + i beta)/h I - J) of the
///    system's size, both sparse LU factorised (pattern analysed once, equilibrated by the
///    error weights);
///  - an embedded error estimate of order 3, filtered by (gamma/h I - J)^-1 so that it stays
///    bounded on stiff components; step control with the predictive (Gustafsson) controller;
///  - Jacobian and factorisations reused across steps while the Newton iteration contracts fast
///    and the step size changes little;
///  - output times by the collocation polynomial (dense output, no step shortening), which also
///    gives the Newton starting values of the next step;
///  - tolerances as in CVODE (weights 1 / (rtol |x| + atol)), mapped for the order-3 estimate as
///    in the published RADAU5 code: rtol' = 0.1 rtol^(2/3), atol' = atol rtol'/rtol;
///  - quadratures q' = r(t, x) by the method's own quadrature: q1 = q0 + h sum_j a_3j r(X_j)
///    (exact for polynomials of degree 4), outside the error test.

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <memory>
#include <vector>

#include "phrod/integrators/integrator.hpp"

namespace phrod {

/// Radau IIA stepper for one OdeSystem (Integrator dispatches IntegratorMethod::kRadau to it).
/// Its factorisations persist across integrate() calls. Not copyable.
class RadauIIA {
 public:
  /// The system must outlive the stepper; `options` are validated by the caller.
  RadauIIA(OdeSystem& system, const IntegratorOptions& options);
  ~RadauIIA();
  RadauIIA(const RadauIIA&) = delete;
  RadauIIA& operator=(const RadauIIA&) = delete;

  /// Integrates from (t0, x0, q = 0) through `output_times` (increasing, > t0; validated by the
  /// caller), calling `observer` at each and accumulating `stats`. Returns the final state.
  /// Throws std::runtime_error with the time reached, the step size and the cause when the step
  /// size underflows, Newton fails repeatedly, or the step budget is exhausted.
  Eigen::VectorXd integrate(double t0, const Eigen::VectorXd& x0,
                            const std::vector<double>& output_times,
                            const IntegratorObserver& observer, IntegratorStats& stats);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace phrod
