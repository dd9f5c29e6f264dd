// The dense forward sensitivity recursion (eqs. (2)-(3) without the integrator's q-row rule), for the closed
// chain whose projection makes A and B dense: one source for its two builds, the compiled core's
// (pinsts/_chain.cpp, SSE2 like the pin wheel) and the AVX2/FMA kernels' (pinsts/_kernels.cpp). Eigen only,
// on raw row-major arrays; internal linkage, so each module keeps its own copy.
#pragma once

#include <Eigen/Core>

namespace {

using DenseRecursionMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// With A (T nx, nx), B (T nx, nu), EPhi (T nu, nw) and the law's Kx (T nu, nx) (null: no bias) of which only
// the first nq columns are read (nv: the gravity's q columns, the others zero; nx with a state feedback), into Su ((T+1) nx, nw) and
// Uw (T nu, nw):  Uw_t = EPhi_t + Kx_t Su_t,  Su_{t+1} = A_t Su_t + B_t Uw_t.
inline void dense_sensitivity_recursion(const double *A_, const double *B_, const double *EPhi_, const double *Kx_,
                                        int T, int nx, int nu, int nw, int nq, double *Su_, double *Uw_) {
  using Map = Eigen::Map<DenseRecursionMat>;
  using ConstMap = Eigen::Map<const DenseRecursionMat>;
  const ConstMap A(A_, T * nx, nx), B(B_, T * nx, nu), EPhi(EPhi_, T * nu, nw);
  Map Su(Su_, (T + 1) * nx, nw), Uw(Uw_, T * nu, nw);
  Uw = EPhi;
  Su.topRows(nx).setZero();
  for (int t = 0; t < T; ++t) {
    const auto Su_t = Su.block(t * nx, 0, nx, nw);
    auto Uw_t = Uw.block(t * nu, 0, nu, nw);
    if (Kx_) {
      const ConstMap Kx(Kx_ + (size_t)t * nu * nx, nu, nx);
      Uw_t.noalias() += Kx.leftCols(nq) * Su_t.topRows(nq);
    }
    auto next = Su.block((t + 1) * nx, 0, nx, nw);
    next.noalias() = A.block(t * nx, 0, nx, nx) * Su_t;
    next.noalias() += B.block(t * nx, 0, nx, nu) * Uw_t;
  }
}

}  // namespace
