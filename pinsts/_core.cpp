// pinsts' compiled core: the per-knot loops of the solver, on Pinocchio's own C++ algorithms.
//
// Every function here has a Python twin that stays the reference (pinsts/core.py says which): the
// closed-loop rollout of a control law (control.rollout), the kinematics pass of a trajectory
// (kinematics.Workspace.kinematics), the per-knot Pinocchio calls of the dynamics' derivatives
// (dynamics.trajectory_derivatives) and of the gravity feed-forward's (control.ControlLaw.jacobians),
// and the forward sensitivity recursion of eqs. (2)-(3) (ilqr.Solver.linearise). No rigid-body
// algorithm is written here: ABA, its derivatives, the generalised gravity and its derivatives, the
// joint and frame Jacobians are Pinocchio's. The Python pin.Model and pin.Data are taken as they are
// (boost.python converters registered by `import pinocchio`).
//
// Conventions (docs/design.md): planar x-z model, x = [q, v], u = [tau, F], F = (Fx, Fz) a world-frame
// force acting with sign s_i at each force point i; semi-implicit Euler: v+ = v + dt a, q+ = q + dt v+.
// Arrays of several knots are passed stacked as 2-D row-major matrices, (K * rows, cols).

#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

#include <boost/python.hpp>
#include <boost/python/tuple.hpp>
#include <eigenpy/eigenpy.hpp>

#include <vector>

namespace bp = boost::python;
using pinocchio::Data;
using pinocchio::Model;
using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec = Eigen::VectorXd;
using Matrix6x = Eigen::Matrix<double, 6, Eigen::Dynamic>;
using RefMat = Eigen::Ref<const Mat>;
using RefVec = Eigen::Ref<const Vec>;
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

}  // namespace

// X (T+1, nx), U (T, nu) of the closed loop: the law's torques added to the open-loop controls U0 step by
// step, each step x+ = f(x, u) (control.rollout and dynamics.step).
bp::tuple rollout(const Model &model, Data &data, const RefVec &x0, const RefMat &U0, double dt,
                  const RefVec &damping, const bp::list &force_frames, const RefVec &signs,
                  const bp::object &gravity_mask, int compensate_frame, double compensate_sign,
                  const bp::object &tracking) {
  const int nv = model.nv, T = (int)U0.rows(), nx = 2 * nv;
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
  std::vector<int> frames;
  for (int i = 0; i < bp::len(force_frames); ++i) frames.push_back(bp::extract<int>(force_frames[i]));

  Mat X(T + 1, nx), U = U0;
  X.row(0) = x0.transpose();
  Matrix6x J6(6, nv);
  Eigen::Matrix<double, 2, Eigen::Dynamic> Jc(2, nv), Jf(2, nv), Jt(2, nv), Jp(2, nv);
  Vec q(nv), v(nv), u(U.cols()), tau(nv), a(nv);
  for (int t = 0; t < T; ++t) {
    q = X.row(t).head(nv).transpose();
    v = X.row(t).tail(nv).transpose();
    u = U.row(t).transpose();
    // the law (ControlLaw.apply), in its order: gravity, compensation, tracking; then the step. One
    // kinematics pass at q, after the gravity's own, serves them all (the Python path makes one per use)
    if (law.gravity) u.head(nv) += law.gravity_mask.cwiseProduct(pinocchio::computeGeneralizedGravity(model, data, q));
    pinocchio::computeJointJacobians(model, data, q);
    if (law.compensate_frame >= 0) {
      planar_jacobian(model, data, law.compensate_frame, J6, Jc);
      u.head(nv) -= (law.compensate_sign * Jc).transpose() * u.tail(2);
    }
    if (law.follower >= 0) {
      planar_jacobian(model, data, law.follower, J6, Jf);
      planar_jacobian(model, data, law.target, J6, Jt);
      const auto &pt = pinocchio::updateFramePlacement(model, data, (pinocchio::FrameIndex)law.target).translation();
      const auto &pf = pinocchio::updateFramePlacement(model, data, (pinocchio::FrameIndex)law.follower).translation();
      const Eigen::Vector2d gap(pt[0] - pf[0], pt[2] - pf[2]);
      const Eigen::Vector2d spring = law.Kp * gap + law.Kd * (Jt * v - Jf * v);
      u.head(nv) += law.tracking_mask.cwiseProduct(Jf.transpose() * spring);
    }
    U.row(t) = u.transpose();
    // the step (dynamics.acceleration): tau - b v + sum_i s_i J_i^T F, then ABA
    tau = u.head(nv) - damping.cwiseProduct(v);
    for (size_t i = 0; i < frames.size(); ++i) {
      planar_jacobian(model, data, frames[i], J6, Jp);
      tau += Jp.transpose() * (signs[i] * u.tail(2));
    }
    a = pinocchio::aba(model, data, q, v, tau);
    X.row(t + 1).tail(nv) = (v + dt * a).transpose();
    X.row(t + 1).head(nv) = (q + dt * X.row(t + 1).tail(nv).transpose()).transpose();
  }
  return bp::make_tuple(X, U);
}

// One kinematics pass (kinematics.Workspace.kinematics): P (K, 3 n_frames), J (K * 6, nv n_frames),
// frame f's placement in columns 3f..3f+2 of P's row t, its world-aligned Jacobian in rows 6t..6t+5,
// columns f nv .. (f+1) nv of J.
bp::tuple kinematics(const Model &model, Data &data, const RefMat &Q, const bp::list &frame_list) {
  const int nv = model.nv, K = (int)Q.rows(), nf = (int)bp::len(frame_list);
  std::vector<int> frames;
  for (int i = 0; i < nf; ++i) frames.push_back(bp::extract<int>(frame_list[i]));
  Mat P(K, 3 * nf), J(6 * K, nv * nf);
  Matrix6x J6(6, nv);
  for (int t = 0; t < K; ++t) {
    pinocchio::computeJointJacobians(model, data, Q.row(t).head(nv).transpose());
    for (int f = 0; f < nf; ++f) {
      P.block(t, 3 * f, 1, 3) =
          pinocchio::updateFramePlacement(model, data, (pinocchio::FrameIndex)frames[f]).translation().transpose();
      J6.setZero();
      pinocchio::getFrameJacobian(model, data, (pinocchio::FrameIndex)frames[f], WORLD, J6);
      J.block(6 * t, f * nv, 6, nv) = J6;
    }
  }
  return bp::make_tuple(P, J);
}

// Pinocchio's ABA derivatives at each knot (dynamics.trajectory_derivatives): ddq_dq, ddq_dv and Minv,
// each (T * nv, nv), at Q, V, TAU (T, nv).
bp::tuple aba_derivatives(const Model &model, Data &data, const RefMat &Q, const RefMat &V, const RefMat &TAU) {
  const int nv = model.nv, T = (int)Q.rows();
  Mat dq(T * nv, nv), dv(T * nv, nv), Minv(T * nv, nv);
  for (int t = 0; t < T; ++t) {
    pinocchio::computeABADerivatives(model, data, Q.row(t).transpose(), V.row(t).transpose(), TAU.row(t).transpose());
    data.Minv.triangularView<Eigen::StrictlyLower>() = data.Minv.transpose().triangularView<Eigen::StrictlyLower>();
    dq.block(t * nv, 0, nv, nv) = data.ddq_dq;
    dv.block(t * nv, 0, nv, nv) = data.ddq_dv;
    Minv.block(t * nv, 0, nv, nv) = data.Minv;
  }
  return bp::make_tuple(dq, dv, Minv);
}

// d g(q) / dq at each knot (T * nv, nv) (control.ControlLaw.jacobians' gravity feed-forward).
Mat gravity_derivatives(const Model &model, Data &data, const RefMat &Q) {
  const int nv = model.nv, T = (int)Q.rows();
  Mat out(T * nv, nv);
  Eigen::MatrixXd dg(nv, nv);
  for (int t = 0; t < T; ++t) {
    dg.setZero();
    pinocchio::computeGeneralizedGravityDerivatives(model, data, Q.row(t).transpose(), dg);
    out.block(t * nv, 0, nv, nv) = dg;
  }
  return out;
}

// The forward sensitivities of eqs. (2)-(3) (ilqr.Solver.linearise): with A (T * nx, nx), B (T * nx, nu),
// EPhi (T * nu, nw), and the law's Kx (T * nv, nx), KF (T * nv, 2) (None: no bias),
//   Uw_t = EPhi_t (+ [Kx_t Su_t + KF_t Uw_t[nv:]] on the torque rows),  Su_{t+1} = A_t Su_t + B_t Uw_t.
// Returns Su ((T+1) * nx, nw) and Uw (T * nu, nw).
bp::tuple sensitivities(const RefMat &A, const RefMat &B, const RefMat &EPhi, const bp::object &Kx_obj,
                        const bp::object &KF_obj, int nv) {
  const int nx = (int)A.cols(), nu = (int)B.cols(), nw = (int)EPhi.cols(), T = (int)(A.rows() / nx);
  const bool biased = !Kx_obj.is_none();
  Mat Kx, KF;
  if (biased) {
    Kx = bp::extract<Mat>(Kx_obj);
    KF = bp::extract<Mat>(KF_obj);
  }
  Mat Su = Mat::Zero((T + 1) * nx, nw), Uw = EPhi;
  for (int t = 0; t < T; ++t) {
    auto Su_t = Su.block(t * nx, 0, nx, nw);
    auto Uw_t = Uw.block(t * nu, 0, nu, nw);
    if (biased) {
      const Mat bias = Kx.block(t * nv, 0, nv, nx) * Su_t + KF.block(t * nv, 0, nv, 2) * Uw_t.bottomRows(nu - nv);
      Uw_t.topRows(nv) += bias;
    }
    Su.block((t + 1) * nx, 0, nx, nw) = A.block(t * nx, 0, nx, nx) * Su_t + B.block(t * nx, 0, nx, nu) * Uw_t;
  }
  return bp::make_tuple(Su, Uw);
}

// The robot's damped least-squares IK (tasks.robot._ik): from q0 (nv,), on the joints ``joints`` (the
// others kept), the end-effector ``tip`` to (tx, tz) in the robot's own frame, the joints ``pull`` (indices
// into ``joints``) pulled back to 0 in the null space (gain 0.1); at most ``iterations`` steps.
Vec ik(const Model &model, Data &data, int tip, double tx, double tz, const RefVec &q0, const bp::list &joint_list,
       const bp::list &pull_list, int iterations) {
  const int nv = model.nv, n = (int)bp::len(joint_list);
  std::vector<int> joints, pull;
  for (int i = 0; i < n; ++i) joints.push_back(bp::extract<int>(joint_list[i]));
  for (int i = 0; i < bp::len(pull_list); ++i) pull.push_back(bp::extract<int>(pull_list[i]));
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

BOOST_PYTHON_MODULE(_core) {
  eigenpy::enableEigenPy();
  eigenpy::enableEigenPySpecific<Mat>();
  bp::def("rollout", &rollout,
          "rollout(model, data, x0, U0, dt, damping, force_frames, signs, gravity_mask, compensate_frame, "
          "compensate_sign, tracking) -> (X, U)");
  bp::def("kinematics", &kinematics, "kinematics(model, data, Q, frames) -> (P, J), stacked");
  bp::def("aba_derivatives", &aba_derivatives, "aba_derivatives(model, data, Q, V, TAU) -> (ddq_dq, ddq_dv, Minv)");
  bp::def("gravity_derivatives", &gravity_derivatives, "gravity_derivatives(model, data, Q) -> (T * nv, nv)");
  bp::def("ik", &ik, "ik(model, data, tip, tx, tz, q0, joints, pull, iterations) -> q");
  bp::def("sensitivities", &sensitivities, "sensitivities(A, B, EPhi, Kx, KF, nv) -> (Su, Uw), stacked");
}
