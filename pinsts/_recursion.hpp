// The forward sensitivity recursion of eqs. (2)-(3), one source for its two builds: the compiled core's
// (pinsts/_core.cpp, SSE2 like the pin wheel) and the AVX2/FMA kernels' (pinsts/_kernels.cpp). Eigen
// only, on raw row-major arrays; internal linkage, so each module keeps its own copy.
#pragma once

#include <Eigen/Core>

namespace {

using RecursionMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RecursionMap = Eigen::Map<RecursionMat>;
using RecursionConstMap = Eigen::Map<const RecursionMat>;

// With A (T nx, nx), B (T nx, nu), EPhi (T nu, nw), the law's Kx (T nv, nx) and KF (T nv, 2) (null: no
// bias), into Su ((T+1) nx, nw) and Uw (T nu, nw):
//   Uw_t = EPhi_t (+ [Kx_t Su_t + KF_t Uw_t[nv:]] on the torque rows),  Su_{t+1} = A_t Su_t + B_t Uw_t,
// the q rows by the integrator's own rule, q+ = q + dt v+ (A's and B's q rows are [I, 0] + dt times their
// v rows): half the products of the dense recursion. ``speeds`` 0: Kx's v columns are zero (the law's
// torques do not depend on v); ``forces`` 0: KF is zero; their products are skipped.
inline void sensitivity_recursion(const double *A_, const double *B_, const double *EPhi_, const double *Kx_,
                                  const double *KF_, int T, int nx, int nu, int nw, int nv, double dt, int speeds,
                                  int forces, double *Su_, double *Uw_) {
  const RecursionConstMap A(A_, T * nx, nx), B(B_, T * nx, nu), EPhi(EPhi_, T * nu, nw);
  RecursionMap Su(Su_, (T + 1) * nx, nw), Uw(Uw_, T * nu, nw);
  Uw = EPhi;
  Su.topRows(nx).setZero();
  for (int t = 0; t < T; ++t) {
    const auto Su_t = Su.block(t * nx, 0, nx, nw);
    auto Uw_t = Uw.block(t * nu, 0, nu, nw);
    if (Kx_) {
      const RecursionConstMap Kx(Kx_ + (size_t)t * nv * nx, nv, nx), KF(KF_ + (size_t)t * nv * 2, nv, 2);
      if (speeds) Uw_t.topRows(nv).noalias() += Kx * Su_t;
      else Uw_t.topRows(nv).noalias() += Kx.leftCols(nv) * Su_t.topRows(nv);
      if (forces) Uw_t.topRows(nv).noalias() += KF * Uw_t.bottomRows(nu - nv);
    }
    auto Sv = Su.block((t + 1) * nx + nv, 0, nv, nw);
    Sv.noalias() = A.block(t * nx + nv, 0, nv, nx) * Su_t;
    Sv.noalias() += B.block(t * nx + nv, 0, nv, nu) * Uw_t;
    Su.block((t + 1) * nx, 0, nv, nw) = Su_t.topRows(nv) + dt * Sv;
  }
}

}  // namespace
