// The compiled core's shared declarations, for its three translation units (pinsts/_core.cpp: the dynamics'
// derivatives, the law's Jacobians, the sensitivities, the kinematics, the IK, the module;
// pinsts/_rollout.cpp: the closed-loop rollout; pinsts/_problem.cpp: the cost terms, the whole
// linearisation and the bound problem with its damped step), compiled side by side on two cores.
#pragma once

#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

#include <Eigen/Cholesky>
#include <Eigen/QR>

#include <boost/python.hpp>
#include <boost/python/tuple.hpp>
#include <eigenpy/eigenpy.hpp>

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace bp = boost::python;
using pinocchio::Data;
using pinocchio::Model;
using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec = Eigen::VectorXd;
using Matrix6x = Eigen::Matrix<double, 6, Eigen::Dynamic>;
using Matrix3x = Eigen::Matrix<double, 3, Eigen::Dynamic>;
using RefMat = Eigen::Ref<const Mat>;
using RefVec = Eigen::Ref<const Vec>;
using OutMat = Eigen::Ref<Mat>;  // an array written in place (a NumPy array from Python)
constexpr auto WORLD = pinocchio::LOCAL_WORLD_ALIGNED;

// (inline: one definition for both translation units)
// The (x, z) rows J (2, nv) of a frame's world-aligned Jacobian, after computeJointJacobians (J6: scratch).
inline void planar_jacobian(const Model &model, Data &data, int frame, Matrix6x &J6,
                     Eigen::Matrix<double, 2, Eigen::Dynamic> &J) {
  J6.setZero();
  pinocchio::getFrameJacobian(model, data, (pinocchio::FrameIndex)frame, WORLD, J6);
  J.row(0) = J6.row(0);
  J.row(1) = J6.row(2);
}

// The control law of control.ControlLaw, its parameters in one place.
struct Law {
  bool gravity = false;
  Vec gravity_mask;
  int compensate_frame = -1;  // the compensated force point's frame, -1 for none
  double compensate_sign = 0.0;
  int follower = -1, target = -1;  // the tracking spring-damper's frames, -1 for none
  double Kp = 0.0, Kd = 0.0;
  Vec tracking_mask;
};

inline Law make_law(const bp::object &gravity_mask, int compensate_frame, double compensate_sign, const bp::object &tracking) {
  Law law;
  if (!gravity_mask.is_none()) {
    law.gravity = true;
    law.gravity_mask = bp::extract<Vec>(gravity_mask);
  }
  law.compensate_frame = compensate_frame;
  law.compensate_sign = compensate_sign;
  if (!tracking.is_none()) {
    law.follower = bp::extract<int>(tracking[0]);
    law.target = bp::extract<int>(tracking[1]);
    law.Kp = bp::extract<double>(tracking[2]);
    law.Kd = bp::extract<double>(tracking[3]);
    law.tracking_mask = bp::extract<Vec>(tracking[4]);
  }
  return law;
}

// d(sum_p J_p^T F_p)/dq (nv, nv) for world-constant forces F_p (x, z) at points of world-aligned Jacobians
// J_p (6, nv) (dynamics.force_torque_derivative): C[j, k] = sum_p (F_p x w_j) . J_k, mirrored from its
// upper triangle, d tau_k / dq_j = C[min(j, k), max(j, k)].
// Into C (nv, nv), fxw (3, nv) its scratch (storage kept by the caller across knots).
inline void force_torque_derivative(const std::vector<Matrix6x> &J, const std::vector<Eigen::Vector2d> &F, Mat &C,
                             Matrix3x &fxw) {
  const int nv = (int)J[0].cols();
  C.setZero(nv, nv);
  fxw.resize(3, nv);
  for (size_t p = 0; p < J.size(); ++p) {
    const Eigen::Vector3d f(F[p][0], 0.0, F[p][1]);
    for (int j = 0; j < nv; ++j) fxw.col(j) = f.cross(Eigen::Vector3d(J[p].col(j).tail<3>()));
    C.noalias() += fxw.transpose() * J[p].topRows<3>();
  }
  for (int j = 0; j < nv; ++j)
    for (int k = 0; k < j; ++k) C(j, k) = C(k, j);
}

// d(J v)/dq (3, nv) of a frame origin's world velocity J v at fixed v (dynamics.point_velocity_derivative):
// column j is w_j x (sum_{k >= j} J_k v_k) + (sum_{k < j} w_k v_k) x J_j.
// Into out (3, nv), after (3, nv) its scratch.
inline void point_velocity_derivative(const Matrix6x &J, const Vec &v, Matrix3x &out, Matrix3x &after) {
  const int nv = (int)J.cols();
  after.resize(3, nv);
  out.resize(3, nv);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero(), before = Eigen::Vector3d::Zero();
  for (int j = nv - 1; j >= 0; --j) {
    sum += J.col(j).head<3>() * v[j];
    after.col(j) = sum;
  }
  for (int j = 0; j < nv; ++j) {
    const Eigen::Vector3d w = J.col(j).tail<3>(), lin = J.col(j).head<3>();
    out.col(j) = w.cross(Eigen::Vector3d(after.col(j))) + before.cross(lin);
    before += w * v[j];
  }
}

// One kinematics pass over the knots of a trajectory, shared by the steps that read it (the derivatives,
// the law's Jacobians, the cost terms): each frame's world position P[slot][t] (3) and world-aligned
// Jacobian J[slot][t] (6, nv), one computeJointJacobians per knot (the same values each step would
// compute on its own). Its storage is reused from one pass to the next.
struct Pass {
  std::vector<int> frames;
  std::vector<std::vector<Eigen::Vector3d>> P;
  std::vector<std::vector<Matrix6x>> J;

  int slot(int frame) const {
    for (size_t i = 0; i < frames.size(); ++i)
      if (frames[i] == frame) return (int)i;
    return -1;
  }
  void add(int frame) {
    if (frame >= 0 && slot(frame) < 0) frames.push_back(frame);
  }
  void reset(int K, int nv) {
    P.resize(frames.size());
    J.resize(frames.size());
    for (size_t f = 0; f < frames.size(); ++f) {
      P[f].resize(K);
      J[f].resize(K, Matrix6x::Zero(6, nv));
      for (Matrix6x &Jt : J[f]) Jt.setZero();  // getFrameJacobian fills the support's columns only
    }
  }
  // knot t's frames, after computeJointJacobians at its q
  void record(const Model &model, Data &data, int t) {
    for (size_t f = 0; f < frames.size(); ++f) {
      P[f][t] = pinocchio::updateFramePlacement(model, data, (pinocchio::FrameIndex)frames[f]).translation();
      pinocchio::getFrameJacobian(model, data, (pinocchio::FrameIndex)frames[f], WORLD, J[f][t]);
    }
  }
  // the pass over the knots 0..K-1 of X, or over ``knots`` only
  void run(const Model &model, Data &data, const RefMat &X, int K, const std::vector<int> *knots = nullptr) {
    const int nv = model.nv;
    reset(K, nv);
    if (frames.empty()) return;
    const int n = knots ? (int)knots->size() : K;
    for (int i = 0; i < n; ++i) {
      const int t = knots ? (*knots)[i] : i;
      pinocchio::computeJointJacobians(model, data, X.row(t).head(nv).transpose());
      record(model, data, t);
    }
  }
  const Matrix6x &jacobian(int frame, int t) const { return J[slot(frame)][t]; }
  const Eigen::Vector3d &position(int frame, int t) const { return P[slot(frame)][t]; }
};

// The frames a step of the closed loop reads: the force points', then the law's (the compensated one, the
// spring-damper's follower and target), those it has.
inline std::vector<int> step_frames(const std::vector<int> &force_frames, const Law &law) {
  std::vector<int> out = force_frames;
  for (int f : {law.compensate_frame, law.follower, law.target})
    if (f >= 0) out.push_back(f);
  return out;
}

inline std::vector<int> int_list(const bp::list &list) {
  std::vector<int> out;
  for (int i = 0; i < bp::len(list); ++i) out.push_back(bp::extract<int>(list[i]));
  return out;
}


// The Cholesky factor of a symmetric positive definite H (n, n) for several right-hand sides (the
// Levenberg-Marquardt step and its geodesic correction, ilqr._Factor): Eigen's LLT; ``ok`` is False
// where H is not numerically positive definite (the caller then solves by least squares).
class Cholesky {
 public:
  explicit Cholesky(const RefMat &H) : llt_(Eigen::MatrixXd(H)) {}
  explicit Cholesky(const Eigen::MatrixXd &H) : llt_(H) {}
  bool ok() const { return llt_.info() == Eigen::Success; }
  Vec solve(const RefVec &b) const { return llt_.solve(b); }

 private:
  Eigen::LLT<Eigen::MatrixXd> llt_;
};

// Python's lock let go for the scope's C++ work (no Python object touched in it), so that solvers on other
// threads run meanwhile (a Dask worker's threads, a user's pool; a plan itself screens its starts on one
// thread: two gave 6.0 against 6.3 ms). Taken back on leaving the scope, an exception's way too.
class WithoutGIL {
 public:
  WithoutGIL() : state_(PyEval_SaveThread()) {}
  ~WithoutGIL() { PyEval_RestoreThread(state_); }
  WithoutGIL(const WithoutGIL &) = delete;
  WithoutGIL &operator=(const WithoutGIL &) = delete;

 private:
  PyThreadState *state_;
};

// Defined in _rollout.cpp.
void rollout_into(const Model &model, Data &data, const RefVec &x0, const RefMat &U0, double dt, const RefVec &damping,
                  const std::vector<int> &frames, const RefVec &signs, const Law &law, Mat &X, Mat &U,
                  Pass *record = nullptr);

// Defined in _core.cpp, read by _problem.cpp.
void derivatives_into(const Model &model, Data &data, const RefMat &X, const RefMat &U, double dt,
                      const RefVec &damping, const std::vector<int> &frames, const RefVec &signs, Mat &A, Mat &B,
                      const Pass &pass);
void law_into(const Model &model, Data &data, const RefMat &X, const RefMat &U, const Law &law, Mat &Kx, Mat &KF,
              const Pass &pass);
void sensitivities_into(const RefMat &A, const RefMat &B, const RefMat &EPhi, const Mat *Kx, const Mat *KF, int nv,
                        double dt, Mat &Su, Mat &Uw);

// The closed chain's force on the human's hand along a trajectory (X (T(+1), nx), U (T, nu)), for the cost
// program's chain_force term: F (T, 2) and its Jacobians F_x (T 2, nx), F_u (T 2, nu) (the last rollout's or
// derivatives' where (X, U) is their trajectory). Defined in _chain.cpp (class Chain).
struct ChainForces {
  virtual ~ChainForces() = default;
  virtual const Mat &forces(const RefMat &X, const RefMat &U) = 0;
  virtual void force_derivatives(const RefMat &X, const RefMat &U, const Mat *&F, const Mat *&Fx, const Mat *&Fu) = 0;
};
ChainForces *chain_forces(const bp::object &chain);  // a Python _core.Chain's
void export_chain();                                  // the module's Chain (_chain.cpp)

// The module's rollout, CostProgram, linearise and Problem (defined in _problem.cpp), called by the
// module's definition.
void export_problem();
