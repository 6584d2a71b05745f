#pragma once
// Internal (not installed): the Cosserat rod ODE along the arclength s, thesis eq. (17), and
// its variational equations, in one place for the shooting methods of the statics
// (statics.cpp, the time derivatives zero) and of the classic dynamics (cosserat_dynamics.cpp,
// the time derivatives discretised by BDF-alpha):
//
//   p_s = R v,   R_s = R hat(u),
//   n_s = rho A R (w x q + q_t) + R C (q o |q|) - f,
//   m_s = R (w x rho J w + rho J w_t) - p_s x n - l,
//   q_s = v_t - u x q + w x v,   w_s = u_t - u x w,
//
// with the constitutive laws eq. (13)-(14), n = R (Kse (v - v*) + Bse v_t) and
// m = R (Kbt (u - u*) + Bbt u_t), solved for v and u. With the BDF-alpha time discretisation
// y_t = c0 y + y_h (y_h the history of the stage value), v = (Kse + c0 Bse)^-1 (R' n + Kse v* -
// Bse v_h) and likewise u; the statics (q = w = 0, y_t = 0) take v = Kse^-1 R' n + v*.
//
// Header-only and allocation-free: the shooting's stage loop inlines it.

#include <Eigen/Dense>

#include "phrod/core/so3.hpp"

namespace phrod::internal {

// The small helpers of the stage loop must be inlined (GCC kept them out of line at -O3).
#if defined(__GNUC__)
#define PHROD_INLINE inline __attribute__((always_inline))
#else
#define PHROD_INLINE inline
#endif

/// A point of the shooting integration: p, R, n, m (global), q, w (local) of eq. (17).
struct CosseratPoint {
  Eigen::Vector3d p, n, m, q, w;
  Eigen::Matrix3d R;
};

/// Derivative of a CosseratPoint along `Cols` directions (variational equations): the six
/// base-wrench directions of single shooting and of the first segment, or the 15 start-state
/// directions (theta, n, m, q, w) of an interior segment in multiple shooting.
template <int Cols>
struct CosseratTangent {
  Eigen::Matrix<double, 3, Cols> dp, dn, dm, dq, dw;
  Eigen::Matrix3d dR[Cols];
};

/// Constant data of one integration pass of eq. (17).
struct CosseratOdeConstants {
  Eigen::Matrix3d se_solve, bt_solve;  // (Kse + c0 Bse)^-1, (Kbt + c0 Bbt)^-1 (Kse^-1, Kbt^-1)
  Eigen::Matrix3d Bse, Bbt, C, rhoJ;
  Eigen::Vector3d Kse_vstar, Kbt_ustar;
  Eigen::Vector3d f;  // distributed force, N/m (rho A g, plus the applied one in statics)
  Eigen::Vector3d l;  // distributed moment, N m/m (statics only; the dynamics has l = 0)
  Eigen::Vector3d v_star, u_star;  // the statics' form of eq. (13)-(14)
  double rhoA, c0;
  bool has_drag;
};

/// The form of eq. (17): with the time derivatives (the dynamics) or without (the statics:
/// q = w = 0, and n_s = -f exactly).
enum class CosseratOdeForm { kDynamic, kStatic };

/// The values of eq. (17) at one point that the variational equations reuse.
struct CosseratTerms {
  Eigen::Vector3d v, u;
  Eigen::Vector3d Jw;       // rho J w
  Eigen::Vector3d linear;   // w x q + q_t
  Eigen::Vector3d drag;     // C (q o |q|)
  Eigen::Vector3d angular;  // w x rho J w + rho J w_t
};

/// A x for a 3x3 A, written out so that the compiler inlines it in the stage loop.
PHROD_INLINE Eigen::Vector3d mul(const Eigen::Matrix3d& a, const Eigen::Vector3d& x) {
  return Eigen::Vector3d(a(0, 0) * x[0] + a(0, 1) * x[1] + a(0, 2) * x[2],
                         a(1, 0) * x[0] + a(1, 1) * x[1] + a(1, 2) * x[2],
                         a(2, 0) * x[0] + a(2, 1) * x[1] + a(2, 2) * x[2]);
}

/// A' x for a 3x3 A.
PHROD_INLINE Eigen::Vector3d mul_transposed(const Eigen::Matrix3d& a, const Eigen::Vector3d& x) {
  return Eigen::Vector3d(a(0, 0) * x[0] + a(1, 0) * x[1] + a(2, 0) * x[2],
                         a(0, 1) * x[0] + a(1, 1) * x[1] + a(2, 1) * x[2],
                         a(0, 2) * x[0] + a(1, 2) * x[1] + a(2, 2) * x[2]);
}

/// R hat(u) column by column: R (u x e_j), 18 products instead of a 3x3 product.
PHROD_INLINE void mul_hat(const Eigen::Matrix3d& r, const Eigen::Vector3d& u,
                          Eigen::Matrix3d& out) {
  out.col(0) = u[2] * r.col(1) - u[1] * r.col(2);
  out.col(1) = u[0] * r.col(2) - u[2] * r.col(0);
  out.col(2) = u[1] * r.col(0) - u[0] * r.col(1);
}

/// Eq. (17): the derivative `ys` along s at the point `y`, given the stage's BDF-alpha history
/// (`history.v, u, q, w`: y_h) and constants (`constants.se, bt`: Kse v* - Bse v_h,
/// Kbt u* - Bbt u_h); the stage values v, u, q, w go to `out` and, when `terms` is given, the
/// terms the variational equations reuse to `terms`. kStatic ignores history, constants, q and
/// w. The residual-only shots (terms = nullptr, the cost that matters) keep every intermediate
/// in registers.
template <CosseratOdeForm Form = CosseratOdeForm::kDynamic, class History, class StageConstants,
          class Values>
PHROD_INLINE void cosserat_rhs(const CosseratOdeConstants& k, const History& history,
                               const StageConstants& constants, const CosseratPoint& y,
                               CosseratPoint& ys, Values& out, CosseratTerms* terms = nullptr) {
  if constexpr (Form == CosseratOdeForm::kStatic) {
    static_cast<void>(history);  // no time derivatives
    static_cast<void>(constants);
    // The statics' arithmetic (Eigen's products), bit for bit that of the former statics.
    const Eigen::Matrix3d Rt = y.R.transpose();
    const Eigen::Vector3d v = k.se_solve * (Rt * y.n) + k.v_star;  // Eq. (13) at rest
    const Eigen::Vector3d u = k.bt_solve * (Rt * y.m) + k.u_star;  // Eq. (14) at rest
    ys.p = y.R * v;                                                // Eq. (17): p_s = R v
    ys.R = y.R * hat(u);                                           // Eq. (17): R_s = R u^
    ys.n = -k.f;                                                   // Eq. (17): n_s = -f
    ys.m = -ys.p.cross(y.n) - k.l;                                 // Eq. (17): m_s = -p_s x n - l
    out.v = v;
    out.u = u;
    if (terms) {
      terms->v = v;
      terms->u = u;
    }
  } else {
    const Eigen::Vector3d local_n = mul_transposed(y.R, y.n);
    const Eigen::Vector3d local_m = mul_transposed(y.R, y.m);
    const Eigen::Vector3d v =
        mul(k.se_solve, local_n + constants.se);  // Eq. (13), v_t = c0 v + v_h
    const Eigen::Vector3d u =
        mul(k.bt_solve, local_m + constants.bt);  // Eq. (14), u_t = c0 u + u_h
    const Eigen::Vector3d vt = k.c0 * v + history.v;
    const Eigen::Vector3d ut = k.c0 * u + history.u;
    const Eigen::Vector3d qt = k.c0 * y.q + history.q;
    const Eigen::Vector3d wt = k.c0 * y.w + history.w;
    const Eigen::Vector3d Jw = mul(k.rhoJ, y.w);
    const Eigen::Vector3d inertial = y.w.cross(y.q) + qt;
    Eigen::Vector3d linear = k.rhoA * inertial;
    Eigen::Vector3d drag = Eigen::Vector3d::Zero();
    if (k.has_drag) {
      drag = mul(k.C, y.q.cwiseProduct(y.q.cwiseAbs()));
      linear += drag;
    }
    const Eigen::Vector3d angular = y.w.cross(Jw) + mul(k.rhoJ, wt);
    ys.p = mul(y.R, v);                          // Eq. (17): p_s = R v
    mul_hat(y.R, u, ys.R);                       // Eq. (17): R_s = R u^
    ys.n = mul(y.R, linear) - k.f;               // Eq. (17): n_s, f = rho A g - R C (q o |q|)
    ys.m = mul(y.R, angular) - ys.p.cross(y.n);  // Eq. (17): m_s (l = 0)
    ys.q = vt - u.cross(y.q) + y.w.cross(v);     // Eq. (17): q_s
    ys.w = ut - u.cross(y.w);                    // Eq. (17): w_s
    out.v = v;
    out.u = u;
    out.q = y.q;
    out.w = y.w;
    if (terms) {
      terms->v = v;
      terms->u = u;
      terms->Jw = Jw;
      terms->linear = inertial;
      terms->drag = drag;
      terms->angular = angular;
    }
  }
}

/// Eq. (17) and its variational equations along the tangents `dy` -> `dys` (the Jacobian
/// shots): the linearisation of cosserat_rhs about `y`, from the terms it computed.
template <CosseratOdeForm Form = CosseratOdeForm::kDynamic, class History, class StageConstants,
          class Values, int Cols>
void cosserat_rhs_variation(const CosseratOdeConstants& k, const History& history,
                            const StageConstants& constants, const CosseratPoint& y,
                            CosseratPoint& ys, Values& out, const CosseratTangent<Cols>* dy,
                            CosseratTangent<Cols>* dys) {
  CosseratTerms terms;
  cosserat_rhs<Form>(k, history, constants, y, ys, out, &terms);
  const Eigen::Matrix3d Rt = y.R.transpose();
  const Eigen::Vector3d& v = terms.v;
  const Eigen::Vector3d& u = terms.u;
  const Eigen::Matrix3d u_hat = hat(u);
  const Eigen::Matrix<double, 3, Cols> Rt_dn = Rt * dy->dn;
  const Eigen::Matrix<double, 3, Cols> Rt_dm = Rt * dy->dm;
  // dv = (Kse + c0 Bse)^-1 (dR' n + R' dn), du = (Kbt + c0 Bbt)^-1 (dR' m + R' dm).
  if constexpr (Form == CosseratOdeForm::kStatic) {
    for (int j = 0; j < Cols; ++j) {
      const Eigen::Matrix3d& dR = dy->dR[j];
      const Eigen::Vector3d dv = k.se_solve * (dR.transpose() * y.n + Rt_dn.col(j));
      const Eigen::Vector3d du = k.bt_solve * (dR.transpose() * y.m + Rt_dm.col(j));
      const Eigen::Vector3d dps = dR * v + y.R * dv;
      dys->dp.col(j) = dps;
      dys->dR[j] = dR * u_hat + y.R * hat(du);
      dys->dn.col(j).setZero();
      dys->dm.col(j) = -(dps.cross(y.n) + ys.p.cross(dy->dn.col(j)));
    }
  } else {
    const Eigen::Vector3d two_abs_q = 2.0 * y.q.cwiseAbs();
    for (int j = 0; j < Cols; ++j) {
      const Eigen::Matrix3d& dR = dy->dR[j];
      const Eigen::Vector3d dq = dy->dq.col(j);
      const Eigen::Vector3d dw = dy->dw.col(j);
      const Eigen::Vector3d dn = dy->dn.col(j);
      const Eigen::Vector3d dv = k.se_solve * (dR.transpose() * y.n + Rt_dn.col(j));
      const Eigen::Vector3d du = k.bt_solve * (dR.transpose() * y.m + Rt_dm.col(j));
      const Eigen::Vector3d dps = dR * v + y.R * dv;
      dys->dp.col(j) = dps;
      dys->dR[j] = dR * u_hat + y.R * hat(du);
      const Eigen::Vector3d ddrag =
          k.has_drag ? Eigen::Vector3d(k.C * two_abs_q.cwiseProduct(dq)) : Eigen::Vector3d::Zero();
      const Eigen::Vector3d dlinear = dw.cross(y.q) + y.w.cross(dq) + k.c0 * dq;
      dys->dn.col(j) = dR * (k.rhoA * terms.linear + terms.drag) + y.R * (k.rhoA * dlinear + ddrag);
      const Eigen::Vector3d dJw = k.rhoJ * dw;
      const Eigen::Vector3d dangular = dw.cross(terms.Jw) + y.w.cross(dJw) + k.c0 * dJw;
      dys->dm.col(j) = dR * terms.angular + y.R * dangular - dps.cross(y.n) - ys.p.cross(dn);
      dys->dq.col(j) = k.c0 * dv - du.cross(y.q) - u.cross(dq) + dw.cross(v) + y.w.cross(dv);
      dys->dw.col(j) = k.c0 * du - du.cross(y.w) - u.cross(dw);
    }
  }
}

}  // namespace phrod::internal
