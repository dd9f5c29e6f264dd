// pinsts' compiled core: the per-knot loops of the solver, on Pinocchio's own C++ algorithms.
//
// Every function here has a Python twin that stays the reference (pinsts/core.py says which): the
// closed-loop rollout of a control law (control.rollout), the kinematics pass of a trajectory
// (kinematics.Workspace.kinematics), the dynamics' derivatives A, B (dynamics.trajectory_derivatives),
// the control law's Jacobians (control.ControlLaw.jacobians), the forward sensitivity recursion of eqs.
// (2)-(3) (backend.python.PythonProblem.sensitivities), the cost terms and their Jacobian in w (tasks.costs: CostProgram),
// the whole linearisation in one call (linearise), a solver's problem bound once with its damped step
// (Problem), the motion torques along a motion (dynamics.motion_torques) and the robot's IK (tasks.robot).
// Three translation units share _core.hpp: this one (the derivatives, the law's Jacobians, the recursion,
// the kinematics, the IK, the module), _rollout.cpp (the rollout) and _problem.cpp (the cost terms, the
// linearisation in one call, the bound problem), so that two cores build them side by side. No rigid-body algorithm is written here:
// ABA, its derivatives, RNEA, the generalised gravity and its derivatives, the centre of mass, the joint
// and frame Jacobians are Pinocchio's. The Python pin.Model and pin.Data are taken as they are
// (boost.python converters registered by `import pinocchio`).
//
// Conventions (docs/design.md): planar x-z model, x = [q, v], u = [tau, F], F = (Fx, Fz) a world-frame
// force acting with sign s_i at each force point i; semi-implicit Euler: v+ = v + dt a, q+ = q + dt v+.
// Arrays of several knots are passed stacked as 2-D row-major matrices, (K * rows, cols).

#include "_core.hpp"
#include "_recursion.hpp"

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

// The forward sensitivities of eqs. (2)-(3) (backend.python.PythonProblem.sensitivities; _recursion.hpp): with A (T * nx, nx),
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


BOOST_PYTHON_MODULE(_core) {
  eigenpy::enableEigenPy();
  eigenpy::enableEigenPySpecific<Mat>();
  bp::def("motion_torques", &motion_torques, "motion_torques(model, data, Q, V, A) -> (T, nv)");
  bp::def("kinematics", &kinematics, "kinematics(model, data, Q, frames) -> (P, J), stacked");
  bp::def("ik", &ik, "ik(model, data, tip, tx, tz, q0, joints, pull, iterations) -> q");
  bp::def("ik_path", &ik_path, "ik_path(model, data, tip, base, targets, q0, joints, pull, iterations) -> Q");
  bp::def("sensitivities", &sensitivities, "sensitivities(A, B, EPhi, Kx, KF, nv, dt) -> (Su, Uw), stacked");
  bp::def("derivatives", &derivatives,
          "derivatives(model, data, X, U, dt, damping, force_frames, signs) -> (A, B), stacked");
  bp::def("law_jacobians", &law_jacobians,
          "law_jacobians(model, data, X, U, gravity_mask, compensate_frame, compensate_sign, tracking) -> (Kx, KF)");
  bp::class_<Cholesky>("Cholesky", "Cholesky(H): H = L L^T, for solve(b)", bp::init<const RefMat &>())
      .add_property("ok", &Cholesky::ok)
      .def("solve", &Cholesky::solve, "solve(b) -> H^-1 b");
  bp::def("use_kernels", &use_kernels,
          "use_kernels(capsule or None): the sensitivity kernel of pinsts._kernels from now on, or the core's own");
  bp::def("kernels_in_use", &kernels_in_use, "kernels_in_use() -> whether pinsts._kernels' kernel runs");
  bp::def("cpu_has_avx2_fma", &cpu_has_avx2_fma, "cpu_has_avx2_fma() -> whether this CPU runs pinsts._kernels");
  export_problem();
  export_chain();
}
