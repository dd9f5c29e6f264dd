// pinsts' compiled core: the per-knot loops of the solver, on Pinocchio's own C++ algorithms.
//
// Every function here has a Python twin that stays the reference (pinsts/core.py says which): the
// closed-loop rollout of a control law (control.rollout), the kinematics pass of a trajectory
// (kinematics.Workspace.kinematics), the dynamics' derivatives A, B (dynamics.trajectory_derivatives),
// the control law's Jacobians (control.ControlLaw.jacobians), the forward sensitivity recursion of eqs.
// (2)-(3) (ilqr.Solver.linearise), the cost terms and their Jacobian in w (tasks.costs: CostProgram),
// the whole linearisation in one call (linearise), the motion torques along a motion
// (dynamics.motion_torques) and the robot's IK (tasks.robot). No rigid-body algorithm is written here:
// ABA, its derivatives, RNEA, the generalised gravity and its derivatives, the centre of mass, the joint
// and frame Jacobians are Pinocchio's. The Python pin.Model and pin.Data are taken as they are
// (boost.python converters registered by `import pinocchio`).
//
// Conventions (docs/design.md): planar x-z model, x = [q, v], u = [tau, F], F = (Fx, Fz) a world-frame
// force acting with sign s_i at each force point i; semi-implicit Euler: v+ = v + dt a, q+ = q + dt v+.
// Arrays of several knots are passed stacked as 2-D row-major matrices, (K * rows, cols).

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

#include "_recursion.hpp"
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

namespace {

// The (x, z) rows J (2, nv) of a frame's world-aligned Jacobian, after computeJointJacobians (J6: scratch).
void planar_jacobian(const Model &model, Data &data, int frame, Matrix6x &J6,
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

Law make_law(const bp::object &gravity_mask, int compensate_frame, double compensate_sign, const bp::object &tracking) {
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
void force_torque_derivative(const std::vector<Matrix6x> &J, const std::vector<Eigen::Vector2d> &F, Mat &C,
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
void point_velocity_derivative(const Matrix6x &J, const Vec &v, Matrix3x &out, Matrix3x &after) {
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
std::vector<int> step_frames(const std::vector<int> &force_frames, const Law &law) {
  std::vector<int> out = force_frames;
  for (int f : {law.compensate_frame, law.follower, law.target})
    if (f >= 0) out.push_back(f);
  return out;
}

std::vector<int> int_list(const bp::list &list) {
  std::vector<int> out;
  for (int i = 0; i < bp::len(list); ++i) out.push_back(bp::extract<int>(list[i]));
  return out;
}

}  // namespace

// X (T+1, nx), U (T, nu) of the closed loop: the law's torques added to the open-loop controls U0 step by
// step, each step x+ = f(x, u) (control.rollout and dynamics.step).
// ``record``: also each knot's kinematics of its frames, from the step's own pass (the cost terms' frames:
// CostProgram::evaluate_rollout), and the last knot's.
void rollout_into(const Model &model, Data &data, const RefVec &x0, const RefMat &U0, double dt, const RefVec &damping,
                  const std::vector<int> &frames, const RefVec &signs, const Law &law, Mat &X, Mat &U,
                  Pass *record = nullptr) {
  const int nv = model.nv, T = (int)U0.rows(), nx = 2 * nv;

  // each frame the step reads, once: the force points', the compensated one's, the spring-damper's
  Pass step;  // (its frame list only)
  for (int f : step_frames(frames, law)) step.add(f);
  const std::vector<int> &unique = step.frames;
  std::vector<int> force_slot;
  for (int f : frames) force_slot.push_back(step.slot(f));
  const int comp = law.compensate_frame >= 0 ? step.slot(law.compensate_frame) : -1;
  const int fol = law.follower >= 0 ? step.slot(law.follower) : -1, tar = law.follower >= 0 ? step.slot(law.target) : -1;
  std::vector<Eigen::Matrix<double, 2, Eigen::Dynamic>> Jp(unique.size(), Eigen::Matrix<double, 2, Eigen::Dynamic>(2, nv));
  std::vector<int> recorded_slot;  // where the record holds each of them (-1: not recorded)
  for (int f : unique) recorded_slot.push_back(record ? record->slot(f) : -1);

  X.resize(T + 1, nx);
  U = U0;
  X.row(0) = x0.transpose();
  Matrix6x J6(6, nv);
  Vec q(nv), v(nv), u(U.cols()), tau(nv), a(nv);
  if (record) record->reset(T + 1, nv);
  for (int t = 0; t < T; ++t) {
    q = X.row(t).head(nv).transpose();
    v = X.row(t).tail(nv).transpose();
    u = U.row(t).transpose();
    // the law (ControlLaw.apply), in its order: gravity, compensation, tracking; then the step. One
    // kinematics pass at q serves them all (the Python path makes one per use); the generalised gravity
    // is the gradient of the potential energy, g(q) = -m J_com(q)^T g0, from that pass's placements
    // (Pinocchio's jacobianCenterOfMass without q: one backward pass instead of RNEA's two)
    pinocchio::computeJointJacobians(model, data, q);
    if (law.gravity) {
      const Matrix3x &Jcom = pinocchio::jacobianCenterOfMass(model, data, false);
      u.head(nv) -= law.gravity_mask.cwiseProduct(data.mass[0] * (Jcom.transpose() * model.gravity.linear()));
    }
    if (record) record->record(model, data, t);
    for (size_t i = 0; i < unique.size(); ++i) {
      const int slot = recorded_slot[i];
      if (slot >= 0) {  // the recorded Jacobian's (x, z) rows, the same numbers
        Jp[i].row(0) = record->J[slot][t].row(0);
        Jp[i].row(1) = record->J[slot][t].row(2);
      } else {
        planar_jacobian(model, data, unique[i], J6, Jp[i]);
      }
    }
    if (comp >= 0) u.head(nv) -= (law.compensate_sign * Jp[comp]).transpose() * u.tail(2);
    if (fol >= 0) {
      const auto &Jf = Jp[fol], &Jt = Jp[tar];
      const auto &pt = pinocchio::updateFramePlacement(model, data, (pinocchio::FrameIndex)law.target).translation();
      const auto &pf = pinocchio::updateFramePlacement(model, data, (pinocchio::FrameIndex)law.follower).translation();
      const Eigen::Vector2d gap(pt[0] - pf[0], pt[2] - pf[2]);
      const Eigen::Vector2d spring = law.Kp * gap + law.Kd * (Jt * v - Jf * v);
      u.head(nv) += law.tracking_mask.cwiseProduct(Jf.transpose() * spring);
    }
    U.row(t) = u.transpose();
    // the step (dynamics.acceleration): tau - b v + sum_i s_i J_i^T F, then ABA
    tau = u.head(nv) - damping.cwiseProduct(v);
    for (size_t i = 0; i < frames.size(); ++i) tau += Jp[force_slot[i]].transpose() * (signs[i] * u.tail(2));
    a = pinocchio::aba(model, data, q, v, tau, pinocchio::Convention::WORLD);
    X.row(t + 1).tail(nv) = (v + dt * a).transpose();
    X.row(t + 1).head(nv) = (q + dt * X.row(t + 1).tail(nv).transpose()).transpose();
  }
  if (record) {
    pinocchio::computeJointJacobians(model, data, X.row(T).head(nv).transpose());
    record->record(model, data, T);
  }
}

bp::tuple rollout(const Model &model, Data &data, const RefVec &x0, const RefMat &U0, double dt,
                  const RefVec &damping, const bp::list &force_frames, const RefVec &signs,
                  const bp::object &gravity_mask, int compensate_frame, double compensate_sign,
                  const bp::object &tracking) {
  Mat X, U;
  rollout_into(model, data, x0, U0, dt, damping, int_list(force_frames), signs,
               make_law(gravity_mask, compensate_frame, compensate_sign, tracking), X, U);
  return bp::make_tuple(X, U);
}


// M(q) a + C(q, v) v at each knot (T, nv) (dynamics.motion_torques): Pinocchio's RNEA at (Q, V, A) (T, nv)
// less its generalised gravity.
Mat motion_torques(const Model &model, Data &data, const RefMat &Q, const RefMat &V, const RefMat &A) {
  const int nv = model.nv, T = (int)A.rows();
  Mat tau(T, nv);
  Vec q(nv);
  for (int t = 0; t < T; ++t) {
    q = Q.row(t).transpose();
    tau.row(t) = pinocchio::rnea(model, data, q, V.row(t).transpose(), A.row(t).transpose()).transpose();
    tau.row(t) -= pinocchio::computeGeneralizedGravity(model, data, q).transpose();
  }
  return tau;
}

// One kinematics pass (kinematics.Workspace.kinematics): P (K, 3 n_frames), J (K * 6, nv n_frames),
// frame f's placement in columns 3f..3f+2 of P's row t, its world-aligned Jacobian in rows 6t..6t+5,
// columns f nv .. (f+1) nv of J.
bp::tuple kinematics(const Model &model, Data &data, const RefMat &Q, const bp::list &frame_list) {
  const int nv = model.nv, K = (int)Q.rows();
  const std::vector<int> frames = int_list(frame_list);
  const int nf = (int)frames.size();
  Pass pass;
  for (int f : frames) pass.add(f);
  pass.run(model, data, Q, K);
  Mat P(K, 3 * nf), J(6 * K, nv * nf);
  for (int f = 0; f < nf; ++f) {
    const int slot = pass.slot(frames[f]);
    for (int t = 0; t < K; ++t) {
      P.block(t, 3 * f, 1, 3) = pass.P[slot][t].transpose();
      J.block(6 * t, f * nv, 6, nv) = pass.J[slot][t];
    }
  }
  return bp::make_tuple(P, J);
}

// The exact Jacobians of the step along a trajectory (dynamics.trajectory_derivatives, eq. 1): A (T nx, nx),
// B (T nx, nu) at (X[t], U[t]). Per knot: the force points' Jacobians, Pinocchio's ABA derivatives at the
// effective torque tau - b v + J^T F, the world-force term M^-1 dJ^T F/dq, the damping and the integrator:
//   dv+/dx = dt [a_q, a_v] + [0, I]     dv+/du = dt [M^-1, M^-1 J^T]     dq+/d. = dt dv+/d. (+ [I, 0])
void derivatives_into(const Model &model, Data &data, const RefMat &X, const RefMat &U, double dt,
                      const RefVec &damping, const std::vector<int> &frames, const RefVec &signs, Mat &A, Mat &B,
                      const Pass &pass) {
  const int nv = model.nv, T = (int)U.rows(), nx = 2 * nv, nu = nv + 2;
  const size_t np = frames.size();
  A.resize(T * nx, nx);
  B.resize(T * nx, nu);
  Mat Minv(nv, nv), a_q(nv, nv), a_v(nv, nv), C(nv, nv);
  Matrix3x fxw(3, nv);
  std::vector<Matrix6x> Jp(np, Matrix6x::Zero(6, nv));
  std::vector<Eigen::Vector2d> Fp(np);
  Eigen::Matrix<double, 2, Eigen::Dynamic> JF(2, nv);
  Vec q(nv), v(nv), tau(nv);
  for (int t = 0; t < T; ++t) {
    q = X.row(t).head(nv).transpose();
    v = X.row(t).segment(nv, nv).transpose();
    const Eigen::Vector2d F = U.row(t).tail(2).transpose();
    JF.setZero();
    for (size_t i = 0; i < np; ++i) {
      Jp[i] = pass.jacobian(frames[i], t);
      JF.row(0) += signs[i] * Jp[i].row(0);
      JF.row(1) += signs[i] * Jp[i].row(2);
      Fp[i] = signs[i] * F;
    }
    tau = U.row(t).head(nv).transpose() - damping.cwiseProduct(v) + JF.transpose() * F;
    pinocchio::computeABADerivatives(model, data, q, v, tau);
    data.Minv.triangularView<Eigen::StrictlyLower>() = data.Minv.transpose().triangularView<Eigen::StrictlyLower>();
    Minv = data.Minv;
    a_q = data.ddq_dq;
    force_torque_derivative(Jp, Fp, C, fxw);
    a_q.noalias() += Minv * C;  // the world-force term
    a_v = data.ddq_dv - Minv * damping.asDiagonal();           // tau_eff = tau - b v
    auto At = A.block(t * nx, 0, nx, nx);
    auto Bt = B.block(t * nx, 0, nx, nu);
    At.block(nv, 0, nv, nv) = dt * a_q;
    At.block(nv, nv, nv, nv) = dt * a_v + Mat::Identity(nv, nv);
    Bt.block(nv, 0, nv, nv) = dt * Minv;
    Bt.block(nv, nv, nv, 2) = dt * (Minv * JF.transpose());
    At.topRows(nv) = dt * At.bottomRows(nv);
    At.block(0, 0, nv, nv) += Mat::Identity(nv, nv);
    Bt.topRows(nv) = dt * Bt.bottomRows(nv);
  }
}

bp::tuple derivatives(const Model &model, Data &data, const RefMat &X, const RefMat &U, double dt,
                      const RefVec &damping, const bp::list &force_frames, const RefVec &signs) {
  const std::vector<int> frames = int_list(force_frames);
  Pass pass;
  for (int f : frames) pass.add(f);
  pass.run(model, data, X, (int)U.rows());
  Mat A, B;
  derivatives_into(model, data, X, U, dt, damping, frames, signs, A, B, pass);
  return bp::make_tuple(A, B);
}

// How the control law's bias moves the torques along a trajectory (control.ControlLaw.jacobians):
// Kx (T nv, nx) = dtau/dx and KF (T nv, 2) = dtau/dF, from the gravity feed-forward, the force
// compensation -s J_c^T F and the Cartesian spring-damper J_f^T (Kp gap + Kd gap_dot), masked.
void law_into(const Model &model, Data &data, const RefMat &X, const RefMat &U, const Law &law, Mat &Kx, Mat &KF,
              const Pass &pass) {
  const int nv = model.nv, T = (int)U.rows(), nx = 2 * nv;
  Kx.setZero(T * nv, nx);
  KF.setZero(T * nv, 2);
  Eigen::MatrixXd dg(nv, nv);
  Matrix6x Jf = Matrix6x::Zero(6, nv), Jt = Matrix6x::Zero(6, nv);
  // storage kept across the knots: one force point's Jacobian and force, the products' results
  std::vector<Matrix6x> one(1, Matrix6x::Zero(6, nv));
  std::vector<Eigen::Vector2d> one_force(1);
  Mat C(nv, nv), dtau_dq(nv, nv), dtau_dv(nv, nv);
  Matrix3x fxw(3, nv), dvf(3, nv), dvt(3, nv), after(3, nv);
  Eigen::Matrix<double, 2, Eigen::Dynamic> Jf2(2, nv), gapJ(2, nv), dgap(2, nv), G(2, nv);
  Vec q(nv), v(nv);
  for (int t = 0; t < T; ++t) {
    q = X.row(t).head(nv).transpose();
    v = X.row(t).segment(nv, nv).transpose();
    auto Kq = Kx.block(t * nv, 0, nv, nv);
    auto Kv = Kx.block(t * nv, nv, nv, nv);
    if (law.gravity) {
      dg.setZero();
      pinocchio::computeGeneralizedGravityDerivatives(model, data, q, dg);
      Kq = law.gravity_mask.asDiagonal() * dg;
    }
    if (law.compensate_frame >= 0) {
      const Matrix6x &Jc = one[0] = pass.jacobian(law.compensate_frame, t);
      one_force[0] = law.compensate_sign * U.row(t).tail(2).transpose();
      force_torque_derivative(one, one_force, C, fxw);
      Kq -= C;
      KF.block(t * nv, 0, nv, 1) -= law.compensate_sign * Jc.row(0).transpose();
      KF.block(t * nv, 1, nv, 1) -= law.compensate_sign * Jc.row(2).transpose();
    }
    if (law.follower >= 0) {
      Jf = pass.jacobian(law.follower, t);
      Jt = pass.jacobian(law.target, t);
      const Eigen::Vector3d &pf = pass.position(law.follower, t), &pt = pass.position(law.target, t);
      Jf2.row(0) = Jf.row(0);
      Jf2.row(1) = Jf.row(2);
      gapJ.row(0) = Jt.row(0) - Jf.row(0);
      gapJ.row(1) = Jt.row(2) - Jf.row(2);
      const Eigen::Vector2d gap(pt[0] - pf[0], pt[2] - pf[2]);
      const Eigen::Vector2d force = law.Kp * gap + law.Kd * (gapJ * v);
      point_velocity_derivative(Jf, v, dvf, after);
      point_velocity_derivative(Jt, v, dvt, after);
      dgap.row(0) = dvt.row(0) - dvf.row(0);
      dgap.row(1) = dvt.row(2) - dvf.row(2);
      one[0] = Jf;
      one_force[0] = force;
      force_torque_derivative(one, one_force, dtau_dq, fxw);
      G = law.Kp * gapJ + law.Kd * dgap;
      dtau_dq.noalias() += Jf2.transpose() * G;
      dtau_dv.noalias() = Jf2.transpose() * (law.Kd * gapJ);
      Kq += law.tracking_mask.asDiagonal() * dtau_dq;
      Kv += law.tracking_mask.asDiagonal() * dtau_dv;
    }
  }
}

bp::tuple law_jacobians(const Model &model, Data &data, const RefMat &X, const RefMat &U,
                        const bp::object &gravity_mask, int compensate_frame, double compensate_sign,
                        const bp::object &tracking) {
  const Law law = make_law(gravity_mask, compensate_frame, compensate_sign, tracking);
  Pass pass;  // the compensated frame's and the spring-damper's
  pass.add(law.compensate_frame);
  if (law.follower >= 0) {
    pass.add(law.follower);
    pass.add(law.target);
  }
  pass.run(model, data, X, (int)U.rows());
  Mat Kx, KF;
  law_into(model, data, X, U, law, Kx, KF, pass);
  return bp::make_tuple(Kx, KF);
}

// The recursion below on the AVX2/FMA kernels of pinsts._kernels (pinsts/_kernels.cpp), where pinsts.core
// handed them over (use_kernels: the CPU has both), else null. One choice per process.
using SensitivityKernel = void (*)(const double *, const double *, const double *, const double *, const double *,
                                   int, int, int, int, int, double, int, int, double *, double *);
SensitivityKernel sensitivity_kernel = nullptr;

// use_kernels(capsule or None): the kernels of pinsts._kernels from now on, or (None) the core's own
void use_kernels(const bp::object &capsule) {
  if (capsule.is_none()) {
    sensitivity_kernel = nullptr;
    return;
  }
  void *p = PyCapsule_GetPointer(capsule.ptr(), "pinsts._kernels.sensitivities");
  if (!p) bp::throw_error_already_set();
  sensitivity_kernel = reinterpret_cast<SensitivityKernel>(p);
}

bool kernels_in_use() { return sensitivity_kernel != nullptr; }

// Whether this CPU runs the kernels of pinsts._kernels (AVX2 and FMA), asked before that module is loaded.
bool cpu_has_avx2_fma() {
#if defined(__x86_64__) || defined(__i386__)
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

// M's entries packed row-major: M's own storage, or a packed copy of it into ``copy``.
const double *packed(const RefMat &M, Mat &copy) {
  if (M.outerStride() == M.cols()) return M.data();
  copy = M;
  return copy.data();
}

// The forward sensitivities of eqs. (2)-(3) (ilqr.Solver.linearise; _recursion.hpp): with A (T * nx, nx),
// B (T * nx, nu), EPhi (T * nu, nw), and the law's Kx (T * nv, nx), KF (T * nv, 2) (null: no bias),
// Su ((T+1) * nx, nw) and Uw (T * nu, nw). Where Kx's v columns are all zero (no spring-damper) or KF is
// (no compensation), their products are skipped. On the kernels of pinsts._kernels where they are in
// use, else this module's own build of the same recursion.
void sensitivities_into(const RefMat &A, const RefMat &B, const RefMat &EPhi, const Mat *Kx, const Mat *KF, int nv,
                        double dt, Mat &Su, Mat &Uw) {
  const int nx = (int)A.cols(), nu = (int)B.cols(), nw = (int)EPhi.cols(), T = (int)(A.rows() / nx);
  const bool biased = Kx != nullptr;
  const bool speeds = biased && (Kx->rightCols(nx - nv).array() != 0.0).any();
  const bool forces = biased && (KF->array() != 0.0).any();
  Mat A_copy, B_copy, EPhi_copy;  // the recursion reads packed row-major arrays
  const double *a = packed(A, A_copy), *b = packed(B, B_copy), *e = packed(EPhi, EPhi_copy);
  Su.resize((T + 1) * nx, nw);
  Uw.resize(T * nu, nw);
  const auto recursion = sensitivity_kernel ? sensitivity_kernel : &sensitivity_recursion;
  recursion(a, b, e, biased ? Kx->data() : nullptr, biased ? KF->data() : nullptr, T, nx, nu, nw, nv, dt, speeds,
            forces, Su.data(), Uw.data());
}

bp::tuple sensitivities(const RefMat &A, const RefMat &B, const RefMat &EPhi, const bp::object &Kx_obj,
                        const bp::object &KF_obj, int nv, double dt) {
  Mat Su, Uw, Kx, KF;
  const bool biased = !Kx_obj.is_none();
  if (biased) {
    Kx = bp::extract<Mat>(Kx_obj);
    KF = bp::extract<Mat>(KF_obj);
  }
  sensitivities_into(A, B, EPhi, biased ? &Kx : nullptr, biased ? &KF : nullptr, nv, dt, Su, Uw);
  return bp::make_tuple(Su, Uw);
}

// The robot's damped least-squares IK (tasks.robot._ik): from q0 (nv,), on the joints ``joints`` (the
// others kept), the end-effector ``tip`` to (tx, tz) in the robot's own frame, the joints ``pull`` (indices
// into ``joints``) pulled back to 0 in the null space (gain 0.1); at most ``iterations`` steps.
Vec ik_impl(const Model &model, Data &data, int tip, double tx, double tz, const Vec &q0, const std::vector<int> &joints,
            const std::vector<int> &pull, int iterations) {
  const int nv = model.nv, n = (int)joints.size();
  Vec q = q0, upright(n);
  Matrix6x J6(6, nv);
  Eigen::Matrix<double, 2, Eigen::Dynamic> J(2, n);
  for (int it = 0; it < iterations; ++it) {
    J6.setZero();
    pinocchio::computeFrameJacobian(model, data, q, (pinocchio::FrameIndex)tip, WORLD, J6);
    const auto &p = data.oMf[tip].translation();
    const double ex = p[0] - tx, ez = p[2] - tz;
    if (ex * ex + ez * ez < 1e-20) break;
    for (int k = 0; k < n; ++k) {
      J(0, k) = J6(0, joints[k]);
      J(1, k) = J6(2, joints[k]);
    }
    upright.setZero();
    for (int k : pull) upright[k] = -0.1 * q[joints[k]];
    Eigen::Matrix2d A = J * J.transpose();
    A(0, 0) += 1e-8;
    A(1, 1) += 1e-8;
    const Eigen::Vector2d b = J * upright;
    const double b0 = ex + b[0], b1 = ez + b[1];
    const double det = A(0, 0) * A(1, 1) - A(0, 1) * A(1, 0);
    const Eigen::Vector2d y((A(1, 1) * b0 - A(0, 1) * b1) / det, (A(0, 0) * b1 - A(1, 0) * b0) / det);
    const Vec dq = upright - J.transpose() * y;
    for (int k = 0; k < n; ++k) q[joints[k]] += dq[k];
  }
  return q;
}

Vec ik(const Model &model, Data &data, int tip, double tx, double tz, const RefVec &q0, const bp::list &joint_list,
       const bp::list &pull_list, int iterations) {
  return ik_impl(model, data, tip, tx, tz, q0, int_list(joint_list), int_list(pull_list), iterations);
}

// The robot's planned motion (tasks.robot.planned_robot_motion): from q0, the IK of each world target
// (K, 2) (x, z) [m] in turn, each started from the previous answer, the target taken into the robot's own
// frame by its base placement. Returns Q (K + 1, nv), q0 first.
Mat ik_path(const Model &model, Data &data, int tip, const pinocchio::SE3 &base, const RefMat &targets,
            const RefVec &q0, const bp::list &joint_list, const bp::list &pull_list, int iterations) {
  const std::vector<int> joints = int_list(joint_list), pull = int_list(pull_list);
  const pinocchio::SE3 inverse = base.inverse();
  Mat Q(targets.rows() + 1, model.nv);
  Q.row(0) = q0.transpose();
  Vec q = q0;
  for (int k = 0; k < targets.rows(); ++k) {
    const Eigen::Vector3d p = inverse.act(Eigen::Vector3d(targets(k, 0), 0.0, targets(k, 1)));
    q = ik_impl(model, data, tip, p[0], p[2], q, joints, pull, iterations);
    Q.row(k + 1) = q.transpose();
  }
  return Q;
}


// ---- the cost terms (tasks.costs, cost.Cost): residuals and their Jacobians in w ----------------------
//
// A CostProgram holds the terms of a problem's costs (the emulation cost's, then the extra's), each from
// the spec its Python twin gives (``Term.compiled_spec``, a dict) with the weight's scale s per row. It
// evaluates the weighted residuals r (m,) of a trajectory, stacked term by term, knot-major (the order of
// ilqr.Solver.evaluate), and their Jacobian in the weights Jw = (Jx Su + Ju Uw) (m, nw) (the order of
// ilqr.Solver.gauss_newton). The frame terms read one kinematics pass of its own over the knots they use.

namespace {

enum Kind { STATE = 0, CONTROL = 1, BOX = 2, EFFORT = 3, COM = 4, FRAME_TRACK = 5, ANNULUS = 6, FRAME_BOX = 7,
            FRAME_SPEED = 8 };

// numpy's logaddexp(0, z), the softplus, in its own arithmetic (npy_logaddexp)
inline double softplus(double z) {
  if (z == 0.0) return M_LN2;
  const double tmp = -z;
  if (tmp > 0) return std::log1p(std::exp(-tmp));
  if (tmp <= 0) return z + std::log1p(std::exp(tmp));
  return tmp;  // NaN
}

inline double sigmoid(double z) { return 0.5 * (1.0 + std::tanh(0.5 * z)); }

inline double clip(double y, double lo, double hi) { return std::min(std::max(y, lo), hi); }

// costs._softplus_hinge (eps > 0) or the hinge y - clip(y, lo, hi) (eps = 0): the residual and its slope
inline void hinge(double y, double lo, double hi, double eps, double &r, double &slope) {
  if (eps > 0) {
    const double above = (y - hi) / eps, below = (lo - y) / eps;
    r = eps * (softplus(above) - softplus(below));
    slope = sigmoid(above) + sigmoid(below);
  } else {
    r = y - clip(y, lo, hi);
    slope = r != 0.0 ? 1.0 : 0.0;
  }
}

struct CostTerm {
  int kind = STATE, m = 0;
  std::vector<int> knots;
  Vec s;                                        // the weight's scale per residual row (m,)
  Mat S;                                        // STATE, BOX: (m, nx)
  std::vector<std::vector<std::pair<int, double>>> S_rows;  // S's nonzeros, row by row
  Mat target;                                   // STATE: (K, m); CONTROL: (T, nu); FRAME_TRACK: (T+1, 2)
  Vec lower, upper;                             // BOX, COM, FRAME_BOX, ANNULUS: (inner, outer)
  double eps = 0.0;                             // BOX, EFFORT: the softplus width
  int frame = -1, other = -1;                   // frame terms: their kinematics slots
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  std::vector<int> channels;                    // EFFORT
  Vec limit;                                    // EFFORT
  bp::object model_object;                      // COM: the agent's own model, kept alive
  const Model *model = nullptr;
  std::shared_ptr<Data> data;
  int q_start = 0;
};

Mat as_mat(const bp::dict &d, const char *key) { return bp::extract<Mat>(d[key]); }
Vec as_vec(const bp::dict &d, const char *key) { return bp::extract<Vec>(d[key]); }
std::vector<int> as_ints(const bp::dict &d, const char *key) {
  const bp::object o = d[key];
  std::vector<int> out;
  for (int i = 0; i < bp::len(o); ++i) out.push_back(bp::extract<int>(o[i]));
  return out;
}

}  // namespace

// Where CostProgram::run writes the Jacobian's rows: each at its own row of Jw, a zero row set to zero
// (``index`` null); or only the nonzero rows, one after the other, their rows in the stack in ``index``
// (the kept rows of CostProgram::jacobian_rows: a row is kept where it is not exactly zero).
struct Rows {
  OutMat *Jw;
  Eigen::VectorXi *index = nullptr;
  int k = 0;  // the rows kept so far
  // the row the stack's row i is computed into
  Eigen::Block<OutMat, 1, Eigen::Dynamic, true> row(int i) { return Jw->row(index ? k : i); }
  void zero(int i) {  // row i is zero by construction
    if (!index) Jw->row(i).setZero();
  }
  void done(int i) {  // row i was computed into row(i): kept if it is not zero
    if (index && (Jw->row(k).array() != 0.0).any()) (*index)[k++] = i;
  }
};

class CostProgram {
 public:
  // specs: the terms' dicts in summing order; n_emulation: how many of them make the emulation cost
  CostProgram(const bp::list &specs, int n_emulation) : n_emulation_(n_emulation) {
    for (int i = 0; i < bp::len(specs); ++i) {
      const bp::dict d = bp::extract<bp::dict>(specs[i]);
      CostTerm c;
      c.kind = bp::extract<int>(d["kind"]);
      c.knots = as_ints(d, "knots");
      c.s = as_vec(d, "scale");
      c.m = (int)c.s.size();
      switch (c.kind) {
        case STATE:
        case BOX:
          c.S = as_mat(d, "S");
          for (int row = 0; row < c.S.rows(); ++row) {
            c.S_rows.emplace_back();
            for (int j = 0; j < c.S.cols(); ++j)
              if (c.S(row, j) != 0.0) c.S_rows.back().emplace_back(j, c.S(row, j));
          }
          if (c.kind == STATE) c.target = as_mat(d, "target");
          else {
            c.lower = as_vec(d, "lower");
            c.upper = as_vec(d, "upper");
            c.eps = bp::extract<double>(d["eps"]);
          }
          break;
        case CONTROL: c.target = as_mat(d, "target"); break;
        case EFFORT:
          c.channels = as_ints(d, "channels");
          c.limit = as_vec(d, "limit");
          c.eps = bp::extract<double>(d["eps"]);
          break;
        case COM:
          c.model_object = d["model"];
          c.model = &bp::extract<const Model &>(c.model_object)();
          c.data = std::make_shared<Data>(*c.model);
          c.q_start = bp::extract<int>(d["q_start"]);
          c.lower = as_vec(d, "lower");
          c.upper = as_vec(d, "upper");
          break;
        case FRAME_TRACK:
          c.frame = slot(bp::extract<int>(d["frame"]));
          c.other = bp::extract<int>(d["other"]);
          if (c.other >= 0) c.other = slot(c.other);
          else c.target = as_mat(d, "target");
          break;
        case ANNULUS:
          c.frame = slot(bp::extract<int>(d["frame"]));
          c.centre = as_vec(d, "centre");
          c.lower = as_vec(d, "lower");
          c.upper = as_vec(d, "upper");
          break;
        case FRAME_BOX:
          c.frame = slot(bp::extract<int>(d["frame"]));
          c.lower = as_vec(d, "lower");
          c.upper = as_vec(d, "upper");
          break;
        case FRAME_SPEED: c.frame = slot(bp::extract<int>(d["frame"])); break;
        default: throw std::invalid_argument("CostProgram: unknown term kind");
      }
      if (c.frame >= 0)
        for (int t : c.knots) frame_knots_.push_back(t);
      rows_ += (int)c.knots.size() * c.m;
      terms_.push_back(std::move(c));
    }
    std::sort(frame_knots_.begin(), frame_knots_.end());
    frame_knots_.erase(std::unique(frame_knots_.begin(), frame_knots_.end()), frame_knots_.end());
  }

  // The weighted residuals r (m,) at (X, U), with the emulation cost and the total (sums of r^2).
  bp::tuple evaluate(const Model &model, Data &data, const RefMat &X, const RefMat &U) {
    Vec r(rows_);
    kinematics(model, data, X);
    run(model, X, U, r, nullptr, nullptr, nullptr);
    const Eigen::Vector2d sums = costs(r);
    return bp::make_tuple(r, sums[0], sums[1]);
  }

  // The rollout of the control law from x0 under the open-loop controls U0 (the function rollout) and
  // its residuals in one call, the cost terms' frames read from the rollout's own kinematics passes:
  // (X, U, r, emulation cost, total cost), the same as rollout then evaluate; the costs are inf where a state
  // is not finite (a diverged trial).
  bp::tuple evaluate_rollout(const Model &model, Data &data, const RefVec &x0, const RefMat &U0, double dt,
                             const RefVec &damping, const bp::list &force_frames, const RefVec &signs,
                             const bp::object &gravity_mask, int compensate_frame, double compensate_sign,
                             const bp::object &tracking) {
    Mat X, U;
    Vec r;
    const Eigen::Vector2d sums = rollout_costs(model, data, x0, U0, dt, damping, int_list(force_frames), signs,
                                               make_law(gravity_mask, compensate_frame, compensate_sign, tracking),
                                               X, U, r);
    return bp::make_tuple(X, U, r, sums[0], sums[1]);
  }

  // evaluate_rollout's work on parsed arguments: X, U, r and (emulation cost, total cost), inf where a
  // state is not finite
  Eigen::Vector2d rollout_costs(const Model &model, Data &data, const RefVec &x0, const RefMat &U0, double dt,
                                const RefVec &damping, const std::vector<int> &frames, const RefVec &signs,
                                const Law &law, Mat &X, Mat &U, Vec &r) {
    // the rollout records every frame a linearisation at X reads (linearise: the same pass)
    own_.frames = frames_;
    for (int f : step_frames(frames, law)) own_.add(f);
    rollout_into(model, data, x0, U0, dt, damping, frames, signs, law, X, U, &own_);
    recorded_X_ = X;
    recorded_ = true;
    r.resize(rows_);
    kinematics(model, data, X, &own_);
    run(model, X, U, r, nullptr, nullptr, nullptr);
    if (!X.allFinite()) return Eigen::Vector2d(INFINITY, INFINITY);  // a diverged rollout
    return costs(r);
  }

  // The weighted residuals r (m,) and their Jacobian in the weights Jw (m, nw), from the sensitivities
  // Su ((T+1) nx, nw) and Uw (T nu, nw) (ilqr.Solver.gauss_newton's Jw = Jx Su + Ju Uw).
  // ``pass``: the frames' kinematics already computed (the fused linearisation's), else its own
  bp::tuple jacobian(const Model &model, Data &data, const RefMat &X, const RefMat &U, const RefMat &Su,
                     const RefMat &Uw) {
    Vec r(rows_);
    Mat Jw(rows_, Su.cols());
    OutMat out(Jw);
    kinematics(model, data, X);
    Rows sink{&out};
    run(model, X, U, r, &sink, &Su, &Uw);
    return bp::make_tuple(Jw, r);
  }

  // The same, only the rows whose Jacobian in w is not zero (an inactive hinge's, an unweighted
  // channel's): (Jw (k, nw), r (k,), their indices (k,) in the stack). The Gauss-Newton model is the same.
  // Into Jw (at least rows(), nw), its first k rows: the caller's array (a NumPy array the solver keeps).
  bp::tuple jacobian_rows(const Model &model, Data &data, const RefMat &X, const RefMat &U, const RefMat &Su,
                          const RefMat &Uw, const Pass &pass, OutMat Jw) {
    if (Jw.rows() < rows_ || Jw.cols() != Su.cols())
      throw std::invalid_argument("CostProgram: the Jacobian's array must have (rows, nw) = (" +
                                  std::to_string(rows_) + ", " + std::to_string(Su.cols()) + ")");
    Vec &r = work().r;
    r.resize(rows_);
    kinematics(model, data, X, &pass);
    // the kept rows written one after the other (row k <= i), the zero ones skipped
    Eigen::VectorXi index(rows_);
    Rows sink{&Jw, &index};
    run(model, X, U, r, &sink, &Su, &Uw);
    const int k = sink.k;
    Vec kept(k);
    for (int i = 0; i < k; ++i) kept[i] = r[index[i]];
    return bp::make_tuple(k, kept, Eigen::VectorXi(index.head(k)));
  }

  int rows() const { return rows_; }
  const std::vector<int> &frames() const { return frames_; }
  Pass &scratch() { return scratch_; }  // a pass's storage for the fused linearisation, reused
  // the fused linearisation's arrays, kept from one call to the next by each thread for every program it
  // runs (a fresh allocation of these sizes, hundreds of kB, is pages freshly mapped by the system: the
  // page faults cost a robot linearisation up to half its time, varying from one process to the next)
  struct Work {
    Mat A, B, Kx, KF, Su, Uw;
    Vec r;
  };
  static Work &work() {
    static thread_local Work w;
    return w;
  }
  // the kinematics the last evaluate_rollout recorded, if its trajectory was X (nullptr otherwise)
  const Pass *recorded(const RefMat &X) const {
    return recorded_ && recorded_X_.rows() == X.rows() && recorded_X_.cols() == X.cols() && recorded_X_ == X ? &own_
                                                                                                           : nullptr;
  }

 private:
  // (emulation cost, total cost): the sums of r^2 over the emulation terms' rows and over all
  Eigen::Vector2d costs(const Vec &r) const {
    double cost = 0.0, total = 0.0;
    int row = 0;
    for (size_t i = 0; i < terms_.size(); ++i) {
      const int n = (int)terms_[i].knots.size() * terms_[i].m;
      const double c = r.segment(row, n).squaredNorm();
      ((int)i < n_emulation_ ? cost : total) += c;
      row += n;
    }
    return Eigen::Vector2d(cost, cost + total);
  }

  int slot(int frame) {
    for (size_t i = 0; i < frames_.size(); ++i)
      if (frames_[i] == frame) return (int)i;
    frames_.push_back(frame);
    return (int)frames_.size() - 1;
  }

  // the frames' kinematics the frame terms read: the caller's pass (with these frames among its own), or
  // this program's own, over the knots the frame terms read
  void kinematics(const Model &model, Data &data, const RefMat &X, const Pass *pass = nullptr) {
    if (!pass) {
      recorded_ = false;
      own_.frames = frames_;
      own_.run(model, data, X, (int)X.rows(), &frame_knots_);
      pass = &own_;
    }
    view_ = pass;
    view_slot_.clear();
    for (int f : frames_) view_slot_.push_back(pass->slot(f));
  }

  const Eigen::Vector3d &P(int slot, int t) const { return view_->P[view_slot_[slot]][t]; }
  const Matrix6x &J(int slot, int t) const { return view_->J[view_slot_[slot]][t]; }

  // Every term's rows: r, and with Jw (not null) their Jacobian in w.
  void run(const Model &model, const RefMat &X, const RefMat &U, Vec &r, Rows *Jw, const RefMat *Su,
           const RefMat *Uw) const {
    const int nv = model.nv, nx = 2 * nv, nu = (int)U.cols();
    const int nw = Jw ? (int)Jw->Jw->cols() : 0;
    int row = 0;
    Eigen::Matrix<double, 2, Eigen::Dynamic> Jq(2, nv), Jv(2, nv);
    for (const CostTerm &c : terms_) {
      for (size_t i = 0; i < c.knots.size(); ++i) {
        const int t = c.knots[i];
        const auto x = X.row(t);
        // Su_t = dx_t/dw (nx, nw), its q rows first; Uw_t = du_t/dw (nu, nw)
        auto Su_t = [&](int j) { return Su->row(t * nx + j); };
        auto Uw_t = [&](int j) { return Uw->row(t * nu + j); };
        switch (c.kind) {
          case STATE:  // S x_t - target
            for (int k = 0; k < c.m; ++k) {
              double y = 0.0;
              for (const auto &[j, a] : c.S_rows[k]) y += a * x[j];
              r[row + k] = c.s[k] * (y - c.target(i, k));
              if (Jw) {
                auto Jk = Jw->row(row + k);
                Jk.setZero();
                for (const auto &[j, a] : c.S_rows[k]) Jk += (c.s[k] * a) * Su_t(j);
                Jw->done(row + k);
              }
            }
            break;
          case BOX:  // hinge(S x_t) outside [lower, upper]
            for (int k = 0; k < c.m; ++k) {
              double y = 0.0, rk, slope;
              for (const auto &[j, a] : c.S_rows[k]) y += a * x[j];
              hinge(y, c.lower[k], c.upper[k], c.eps, rk, slope);
              r[row + k] = c.s[k] * rk;
              if (Jw) {
                if (slope != 0.0) {
                  auto Jk = Jw->row(row + k);
                  Jk.setZero();
                  for (const auto &[j, a] : c.S_rows[k]) Jk += (c.s[k] * slope * a) * Su_t(j);
                  Jw->done(row + k);
                } else {
                  Jw->zero(row + k);  // an inactive hinge's row is zero
                }
              }
            }
            break;
          case CONTROL:  // u_t - reference_t
            for (int k = 0; k < c.m; ++k) {
              r[row + k] = c.s[k] * (U(t, k) - c.target(t, k));
              if (Jw) {
                Jw->row(row + k) = c.s[k] * Uw_t(k);
                Jw->done(row + k);
              }
            }
            break;
          case EFFORT:  // softplus hinge of u_t / limit outside [-1, 1]
            for (int k = 0; k < c.m; ++k) {
              const int ch = c.channels[k];
              double rk, slope;
              hinge(U(t, ch) / c.limit[k], -1.0, 1.0, c.eps, rk, slope);
              r[row + k] = c.s[k] * rk;
              if (Jw) {
                if (slope != 0.0) {
                  Jw->row(row + k) = (c.s[k] * (slope / c.limit[k])) * Uw_t(ch);
                  Jw->done(row + k);
                } else {
                  Jw->zero(row + k);  // inside the limits
                }
              }
            }
            break;
          case COM: {  // dynamics.center_of_mass's x outside [lower, upper]
            const int n = c.model->nv;
            const Vec q = x.segment(c.q_start, n).transpose();
            const Eigen::Vector3d com = pinocchio::centerOfMass(*c.model, *c.data, q);
            const double m_moving = c.data->mass[0], root = c.model->inertias[0].mass();
            const double total = m_moving + root;
            const double cx = (m_moving * com[0] + root * c.model->inertias[0].lever()[0]) / total;
            const double rk = cx - clip(cx, c.lower[0], c.upper[0]);
            r[row] = c.s[0] * rk;
            if (Jw) {
              if (rk != 0.0) {  // the CoM's Jacobian only where the hinge is active (its row is zero elsewhere)
                const Matrix3x Jc = pinocchio::jacobianCenterOfMass(*c.model, *c.data, q);
                auto J0 = Jw->row(row);
                J0.setZero();
                for (int j = 0; j < n; ++j) J0 += (c.s[0] * ((m_moving / total) * Jc(0, j))) * Su_t(c.q_start + j);
                Jw->done(row);
              } else {
                Jw->zero(row);
              }
            }
            break;
          }
          case FRAME_TRACK:
          case ANNULUS:
          case FRAME_BOX:
          case FRAME_SPEED:
            frame_term(c, t, X, nv, r.data() + row, Jw ? &Jq : nullptr, Jv);
            if (Jw) {
              const auto Sq = Su->block(t * nx, 0, nv, nw), Sv = Su->block(t * nx + nv, 0, nv, nw);
              for (int k = 0; k < c.m; ++k) {
                if (c.kind != FRAME_SPEED && Jq.row(k).isZero(0.0)) {  // an inactive bound's row is zero
                  Jw->zero(row + k);
                  continue;
                }
                auto Jk = Jw->row(row + k);
                Jk.noalias() = (c.s[k] * Jq.row(k)) * Sq;
                if (c.kind == FRAME_SPEED) Jk.noalias() += (c.s[k] * Jv.row(k)) * Sv;
                Jw->done(row + k);
              }
            }
            for (int k = 0; k < c.m; ++k) r[row + k] *= c.s[k];
            break;
        }
        row += c.m;
      }
    }
  }

  // A frame term's unweighted rows at knot t into r (m); with Jq, their Jacobian in q (m, nv) and, for the
  // frame speed, in v (Jv).
  void frame_term(const CostTerm &c, int t, const RefMat &X, int nv, double *r,
                  Eigen::Matrix<double, 2, Eigen::Dynamic> *Jq, Eigen::Matrix<double, 2, Eigen::Dynamic> &Jv) const {
    const Eigen::Vector3d &p = P(c.frame, t);
    const Matrix6x &J = this->J(c.frame, t);
    switch (c.kind) {
      case FRAME_TRACK:  // p_frame - target_t, or p_frame - p_other
        if (c.other < 0) {
          r[0] = p[0] - c.target(t, 0);
          r[1] = p[2] - c.target(t, 1);
          if (Jq) {
            Jq->row(0) = J.row(0);
            Jq->row(1) = J.row(2);
          }
        } else {
          const Eigen::Vector3d d = p - P(c.other, t);
          r[0] = d[0];
          r[1] = d[2];
          if (Jq) {
            const Matrix6x &J2 = this->J(c.other, t);
            Jq->row(0) = J.row(0) - J2.row(0);
            Jq->row(1) = J.row(2) - J2.row(2);
          }
        }
        break;
      case ANNULUS: {  // the distance to the centre outside [inner, outer]
        const double dx = p[0] - c.centre[0], dz = p[2] - c.centre[1];
        const double dist = std::hypot(dx, dz);
        r[0] = dist - clip(dist, c.lower[0], c.upper[0]);
        if (Jq) {
          Jq->row(0).setZero();
          if (r[0] != 0.0) Jq->row(0) = (dx / dist) * J.row(0) + (dz / dist) * J.row(2);
        }
        break;
      }
      case FRAME_BOX:  // (x, z) outside [lower, upper]
        for (int k = 0; k < 2; ++k) {
          const double y = p[2 * k];
          r[k] = y - clip(y, c.lower[k], c.upper[k]);
          if (Jq) {
            if (r[k] != 0.0) Jq->row(k) = J.row(2 * k);
            else Jq->row(k).setZero();
          }
        }
        break;
      case FRAME_SPEED: {  // J(q) v, and d(J v)/dq (dynamics.point_velocity_derivative)
        const Vec v = X.row(t).tail(nv).transpose();
        r[0] = J.row(0).dot(v);
        r[1] = J.row(2).dot(v);
        if (Jq) {
          Jv.row(0) = J.row(0);
          Jv.row(1) = J.row(2);
          Matrix3x dv, after;
          point_velocity_derivative(J, v, dv, after);
          Jq->row(0) = dv.row(0);
          Jq->row(1) = dv.row(2);
        }
        break;
      }
    }
  }

  int n_emulation_ = 0, rows_ = 0;
  std::vector<CostTerm> terms_;
  std::vector<int> frames_, frame_knots_;
  Pass own_, scratch_;                // this program's own pass (evaluate, jacobian, evaluate_rollout) and the
                                      // fused linearisation's
  Mat recorded_X_;                     // the trajectory own_ holds the kinematics of (recorded_)
  bool recorded_ = false;
  const Pass *view_ = nullptr;         // the pass the frame terms read, and where its frames are in it
  std::vector<int> view_slot_;
};

// The solver's whole linearisation in one call (ilqr.Solver.linearise with the costs' compiled twin):
// derivatives, the law's Jacobians, the sensitivities and the cost terms' Jacobian in w, the functions
// above in turn on one kinematics pass (Pass), without handing A, B, Kx, Su or Uw back to Python.
// The rows of nonzero Jacobian (CostProgram::jacobian_rows) into Jw's first k: returns (k, r (k,), rows (k,)).
bp::tuple linearise_parsed(const Model &model, Data &data, const RefMat &X, const RefMat &U, double dt,
                           const RefVec &damping, const std::vector<int> &frames, const RefVec &signs, const Law &law,
                           const RefMat &EPhi, CostProgram &program, OutMat Jw) {
  const int nv = model.nv, T = (int)U.rows();
  const bool biased = law.gravity || law.compensate_frame >= 0 || law.follower >= 0;
  // one kinematics pass for every step: the force points', the law's, the costs'; the one the rollout of X
  // recorded if X is the program's last evaluation (the solver's accepted trial), else a pass of its own
  std::vector<int> needed = step_frames(frames, law);
  for (int f : program.frames()) needed.push_back(f);
  const Pass *recorded = program.recorded(X);
  for (int f : needed)
    if (recorded && recorded->slot(f) < 0) recorded = nullptr;
  if (!recorded) {
    Pass &own = program.scratch();
    own.frames.clear();
    for (int f : needed) own.add(f);
    own.run(model, data, X, T + 1);
  }
  const Pass &pass = recorded ? *recorded : program.scratch();
  auto &[A, B, Kx, KF, Su, Uw, r] = program.work();
  derivatives_into(model, data, X.topRows(T), U, dt, damping, frames, signs, A, B, pass);
  if (biased) law_into(model, data, X, U, law, Kx, KF, pass);
  sensitivities_into(A, B, EPhi, biased ? &Kx : nullptr, biased ? &KF : nullptr, nv, dt, Su, Uw);
  return program.jacobian_rows(model, data, X, U, Su, Uw, pass, Jw);
}

bp::tuple linearise(const Model &model, Data &data, const RefMat &X, const RefMat &U, double dt, const RefVec &damping,
                    const bp::list &force_frames, const RefVec &signs, const bp::object &gravity_mask,
                    int compensate_frame, double compensate_sign, const bp::object &tracking, const RefMat &EPhi,
                    CostProgram &program, OutMat Jw) {
  return linearise_parsed(model, data, X, U, dt, damping, int_list(force_frames), signs,
                          make_law(gravity_mask, compensate_frame, compensate_sign, tracking), EPhi, program, Jw);
}

// The Cholesky factor of a symmetric positive definite H (n, n) for several right-hand sides (the
// Levenberg-Marquardt step and its geodesic correction, ilqr._Factor): Eigen's LLT; ``ok`` is False
// where H is not numerically positive definite (the caller then solves by least squares).
class Cholesky {
 public:
  explicit Cholesky(const RefMat &H) : llt_(Eigen::MatrixXd(H)) {}
  bool ok() const { return llt_.info() == Eigen::Success; }
  Vec solve(const RefVec &b) const { return llt_.solve(b); }

 private:
  Eigen::LLT<Eigen::MatrixXd> llt_;
};

// The solver's settings the damped step reads (ilqr.Settings), in one place.
struct StepSettings {
  double alpha_min = 1.0 / 64, backtrack = 0.5, armijo = 1e-4, mu_raise = 10.0, mu_after_raise = 1e-6;
  int max_damping_raises = 8;
  bool geodesic = true;
  double geodesic_h = 0.1, geodesic_ratio = 0.75;
};

// One evaluation: the weights w, the closed loop's X, U, the weighted residuals r and the two sums.
struct Trial {
  Vec w, r;
  Mat U0, X, U;
  double cost = INFINITY, total = INFINITY;
};

// A problem of the solver bound once (ilqr.Solver with the costs' compiled twin): the plant's step, the
// control law, x0, the bases Phi of the decision channels (OCP.weights_to_controls) and the costs' program.
// Its evaluations (Solver.evaluate), its linearisation (Solver.linearise) and the damped step
// (Solver.damped_step: the line search of Solver.line_search, the geodesic correction of
// Solver._geodesic_acceleration, the damping raises), the same steps as the Python loop's, without handing
// arguments, trials and probes across at each call.
class Problem {
 public:
  // step: the plant's step and the law as control.core_step gives them (dt, damping, force frames, their
  // signs, gravity mask, compensated frame, its sign, tracking)
  Problem(const bp::object &model, const bp::object &data, const RefVec &x0, const RefMat &Phi,
          const bp::list &channels, const bp::object &u0, const bp::tuple &step, const RefMat &EPhi,
          const bp::object &program)
      : model_object_(model), data_object_(data), program_object_(program),
        model_(bp::extract<const Model &>(model)()), data_(bp::extract<Data &>(data)()),
        program_(bp::extract<CostProgram &>(program)()), x0_(x0), Phi_(Phi), channels_(int_list(channels)),
        dt_(bp::extract<double>(step[0])), damping_(bp::extract<Vec>(step[1])()),
        frames_(int_list(bp::extract<bp::list>(step[2]))), signs_(bp::extract<Vec>(step[3])()),
        law_(make_law(step[4], bp::extract<int>(step[5]), bp::extract<double>(step[6]), step[7])), EPhi_(EPhi) {
    const int nu = (int)(EPhi.rows() / Phi.rows());
    has_u0_ = !u0.is_none();
    u0_ = has_u0_ ? Mat(bp::extract<Mat>(u0)) : Mat::Zero(Phi.rows(), nu);
  }

  // set_settings(alpha_min, backtrack, armijo, mu_raise, mu_after_raise, max_damping_raises, geodesic,
  // geodesic_h, geodesic_ratio)
  void set_settings(double alpha_min, double backtrack, double armijo, double mu_raise, double mu_after_raise,
                    int max_damping_raises, bool geodesic, double geodesic_h, double geodesic_ratio) {
    s_ = StepSettings{alpha_min, backtrack, armijo, mu_raise, mu_after_raise, max_damping_raises, geodesic,
                      geodesic_h, geodesic_ratio};
  }

  // (X, U, r, emulation cost, total cost) of the weights w (nw,): Solver.evaluate
  bp::tuple evaluate(const RefVec &w) {
    evaluate_into(w, probe_);
    return bp::make_tuple(probe_.X, probe_.U, probe_.r, probe_.cost, probe_.total);
  }

  // U0 (T, nu), the open-loop controls of the weights w (nw,) (OCP.weights_to_controls, in this core's own
  // arithmetic: its sums may round apart from NumPy's product)
  Mat open_loop(const RefVec &w) const {
    Mat U0;
    controls(w, U0);
    return U0;
  }

  // (k, r (k,), rows (k,)) with Jw's first k rows written: Solver.linearise(X, U, sensitivities=False)
  bp::tuple linearise(const RefMat &X, const RefMat &U, OutMat Jw) {
    return linearise_parsed(model_, data_, X, U, dt_, damping_, frames_, signs_, law_, EPhi_, program_, Jw);
  }

  // The damped step from the current weights w (their residuals r (m,) and total cost) along the
  // Gauss-Newton model gw (nw,), Hw (nw, nw), the damping's scaling D (nw, nw), the Jacobian Jw (k, nw) of
  // the residuals' rows ``rows`` (k,), at damping mu: (accepted, alpha, mu, evaluations, w, X, U, r, cost,
  // total), the last six None where no step was accepted.
  bp::tuple damped_step(const RefVec &w, const RefVec &r, double total, const RefVec &gw, const RefMat &Hw,
                        const RefMat &D, const RefMat &Jw, const Eigen::Ref<const Eigen::VectorXi> &rows, double mu) {
    int evaluations = 0;
    double alpha = 1.0;
    for (int raise = 0; raise <= s_.max_damping_raises; ++raise) {
      if (line_search(w, r, total, gw, Hw, D, Jw, rows, mu, alpha, evaluations)) {
        const Trial &t = trial_;
        return bp::make_tuple(true, alpha, mu, evaluations, t.w, t.X, t.U, t.r, t.cost, t.total);
      }
      mu = std::max(mu * s_.mu_raise, s_.mu_after_raise);
    }
    const bp::object none;
    return bp::make_tuple(false, alpha, mu, evaluations, none, none, none, none, none, none);
  }

 private:
  // U0 (T, nu): Phi W in the decision channels (w[k * nc + c]: basis k of channel c), zero elsewhere, plus u0
  void controls(const RefVec &w, Mat &U0) const {
    const int T = (int)Phi_.rows(), nb = (int)Phi_.cols(), nc = (int)channels_.size();
    U0.setZero(T, u0_.cols());
    for (int t = 0; t < T; ++t)
      for (int c = 0; c < nc; ++c) {
        double u = 0.0;
        for (int k = 0; k < nb; ++k) u += Phi_(t, k) * w[k * nc + c];
        U0(t, channels_[c]) = u;
      }
    if (has_u0_) U0 += u0_;
  }

  void evaluate_into(const RefVec &w, Trial &out) {
    out.w = w;
    controls(out.w, out.U0);
    const Eigen::Vector2d sums =
        program_.rollout_costs(model_, data_, x0_, out.U0, dt_, damping_, frames_, signs_, law_, out.X, out.U, out.r);
    const bool finite = std::isfinite(sums[1]);
    out.cost = finite ? sums[0] : INFINITY;
    out.total = finite ? sums[1] : INFINITY;
  }

  // H's factor: Eigen's Cholesky (as Cholesky), least squares (minimum norm) where H is not positive definite
  struct Factor {
    explicit Factor(const Eigen::MatrixXd &H) : llt(H) {
      if (llt.info() != Eigen::Success) cod.compute(H);
      ok = llt.info() == Eigen::Success;
    }
    Vec solve(const Vec &b) const { return ok ? Vec(llt.solve(b)) : Vec(cod.solve(b)); }
    Eigen::LLT<Eigen::MatrixXd> llt;
    Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod;
    bool ok = false;
  };

  // Solver.line_search: the step v of damping mu with its geodesic correction a, backtracked until the
  // Armijo condition holds (the accepted trial in trial_)
  bool line_search(const RefVec &w, const RefVec &r, double total, const RefVec &gw, const RefMat &Hw,
                   const RefMat &D, const RefMat &Jw, const Eigen::Ref<const Eigen::VectorXi> &rows, double mu,
                   double &alpha, int &evaluations) {
    const Factor M(Eigen::MatrixXd(Hw + mu * D));  // factored once for the step and its geodesic correction
    const Vec v = M.solve(-gw);
    Vec a;
    const bool corrected = s_.geodesic && geodesic(w, r, Jw, rows, v, M, a, evaluations);
    const double slope = 2.0 * gw.dot(v);  // d c / d alpha at alpha = 0 (c = sum r^2)
    Vec step(v.size());
    alpha = 1.0;
    while (alpha >= s_.alpha_min) {
      step = alpha * v;
      if (corrected) step += (0.5 * (alpha * alpha)) * a;
      evaluate_into(w + step, trial_);
      ++evaluations;
      if (trial_.total <= total + s_.armijo * alpha * slope) return true;
      alpha *= s_.backtrack;
    }
    return false;
  }

  // Solver._geodesic_acceleration: r_vv ~ (2/h) ((r(w + h v) - r(w)) / h - Jw v) on the rows Jw holds,
  // a = -M^-1 Jw^T r_vv, used only where 2 |a| <= ratio |v|
  bool geodesic(const RefVec &w, const RefVec &r, const RefMat &Jw, const Eigen::Ref<const Eigen::VectorXi> &rows,
                const Vec &v, const Factor &M, Vec &a, int &evaluations) {
    const double h = s_.geodesic_h;
    evaluate_into(w + h * v, probe_);
    ++evaluations;
    if (!std::isfinite(probe_.total)) return false;
    const int k = (int)rows.size();
    Vec dr(k);
    for (int i = 0; i < k; ++i) dr[i] = probe_.r[rows[i]] - r[rows[i]];
    const Vec r_vv = (2.0 / h) * (dr / h - Jw * v);
    a = M.solve(-(Jw.transpose() * r_vv));
    return 2.0 * a.norm() <= s_.geodesic_ratio * v.norm();
  }

  bp::object model_object_, data_object_, program_object_;  // kept alive
  const Model &model_;
  Data &data_;
  CostProgram &program_;
  const Vec x0_;
  const Mat Phi_;
  const std::vector<int> channels_;
  Mat u0_;
  bool has_u0_ = false;
  const double dt_;
  const Vec damping_;
  const std::vector<int> frames_;
  const Vec signs_;
  const Law law_;
  const Mat EPhi_;
  StepSettings s_;
  Trial probe_, trial_;
};

BOOST_PYTHON_MODULE(_core) {
  eigenpy::enableEigenPy();
  eigenpy::enableEigenPySpecific<Mat>();
  bp::def("rollout", &rollout,
          "rollout(model, data, x0, U0, dt, damping, force_frames, signs, gravity_mask, compensate_frame, "
          "compensate_sign, tracking) -> (X, U)");
  bp::def("motion_torques", &motion_torques, "motion_torques(model, data, Q, V, A) -> (T, nv)");
  bp::def("kinematics", &kinematics, "kinematics(model, data, Q, frames) -> (P, J), stacked");
  bp::def("ik", &ik, "ik(model, data, tip, tx, tz, q0, joints, pull, iterations) -> q");
  bp::def("ik_path", &ik_path, "ik_path(model, data, tip, base, targets, q0, joints, pull, iterations) -> Q");
  bp::def("sensitivities", &sensitivities, "sensitivities(A, B, EPhi, Kx, KF, nv, dt) -> (Su, Uw), stacked");
  bp::def("derivatives", &derivatives,
          "derivatives(model, data, X, U, dt, damping, force_frames, signs) -> (A, B), stacked");
  bp::def("law_jacobians", &law_jacobians,
          "law_jacobians(model, data, X, U, gravity_mask, compensate_frame, compensate_sign, tracking) -> (Kx, KF)");
  bp::class_<CostProgram, boost::noncopyable>(
      "CostProgram", "CostProgram(specs, n_emulation): a problem's cost terms (Term.compiled_spec dicts)",
      bp::init<bp::list, int>())
      .def("evaluate", &CostProgram::evaluate, "evaluate(model, data, X, U) -> (r, emulation cost, total cost)")
      .def("evaluate_rollout", &CostProgram::evaluate_rollout,
           "evaluate_rollout(model, data, x0, U0, dt, damping, force_frames, signs, gravity_mask, compensate_frame, "
           "compensate_sign, tracking) -> (X, U, r, emulation cost, total cost)")
      .def("jacobian", &CostProgram::jacobian, "jacobian(model, data, X, U, Su, Uw) -> (Jw, r), stacked")
      .add_property("rows", &CostProgram::rows);
  bp::class_<Cholesky>("Cholesky", "Cholesky(H): H = L L^T, for solve(b)", bp::init<const RefMat &>())
      .add_property("ok", &Cholesky::ok)
      .def("solve", &Cholesky::solve, "solve(b) -> H^-1 b");
  bp::def("use_kernels", &use_kernels,
          "use_kernels(capsule or None): the sensitivity kernel of pinsts._kernels from now on, or the core's own");
  bp::def("kernels_in_use", &kernels_in_use, "kernels_in_use() -> whether pinsts._kernels' kernel runs");
  bp::def("cpu_has_avx2_fma", &cpu_has_avx2_fma, "cpu_has_avx2_fma() -> whether this CPU runs pinsts._kernels");
  bp::def("linearise", &linearise,
          "linearise(model, data, X, U, dt, damping, force_frames, signs, gravity_mask, compensate_frame, "
          "compensate_sign, tracking, EPhi, program, Jw) -> (k, r, rows): Jw's first k rows written");
  bp::class_<Problem, boost::noncopyable>(
      "Problem",
      "Problem(model, data, x0, Phi, channels, u0, step, EPhi, program): a solver's problem bound once "
      "(step: control.core_step's tuple)",
      bp::init<const bp::object &, const bp::object &, const RefVec &, const RefMat &, const bp::list &,
               const bp::object &, const bp::tuple &, const RefMat &, const bp::object &>())
      .def("set_settings", &Problem::set_settings,
           "set_settings(alpha_min, backtrack, armijo, mu_raise, mu_after_raise, max_damping_raises, geodesic, "
           "geodesic_h, geodesic_ratio)")
      .def("controls", &Problem::open_loop, "controls(w) -> U0 (T, nu), the open-loop controls of w")
      .def("evaluate", &Problem::evaluate, "evaluate(w) -> (X, U, r, emulation cost, total cost)")
      .def("linearise", &Problem::linearise, "linearise(X, U, Jw) -> (k, r, rows): Jw's first k rows written")
      .def("damped_step", &Problem::damped_step,
           "damped_step(w, r, total, gw, Hw, D, Jw, rows, mu) -> (accepted, alpha, mu, evaluations, w, X, U, r, "
           "cost, total)");
}
