// pinsts' compiled core, one of its translation units (pinsts/_core.hpp): the closed chain of the contact
// coupling (pinsts/contact.py, the Python reference): the human's hand welded to the robot's grip joint, a
// CONTACT_6D constraint in Pinocchio's constrained dynamics (proximal solver, Baumgarte stabilisation), the
// semi-implicit Euler step, the projection onto the loop in the metric W and the exact Jacobians of both.
// Its own unit: Pinocchio's constrainedDynamics is instantiated here (the pin wheel's library holds only its
// derivatives), so that only this file recompiles when it changes.
//
// Twins (contact.py): Chain::dynamics (dynamics), euler (_euler), project_q (_project_q), project (project),
// project_derivatives (project_derivatives), euler_derivatives (_euler_derivatives), the sub-steps
// (_substeps, _substep_derivatives), step (step), step_derivatives (step_derivatives), and along a
// trajectory: rollout (control.rollout with contact.ChainLaw: gravity and the state feedback K), derivatives (ChainPlant.derivatives and
// force_derivatives in one pass), law_jacobians (ChainLaw.jacobians), sensitivities
// (PythonProblem.sensitivities: the dense recursion, the projection breaking the integrator's q rows).
// No rigid-body algorithm is written here: constraintDynamics, its derivatives, the joint and frame
// Jacobians and the generalised gravity (and its derivatives) are Pinocchio's.

// Pinocchio marks its constraint API "will change": the warning says nothing here
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
#include <pinocchio/algorithm/constrained-dynamics-derivatives.hpp>
#include <pinocchio/algorithm/constrained-dynamics.hpp>

#include "_core.hpp"
#include "_dense_recursion.hpp"

namespace {

using pinocchio::RigidConstraintData;
using pinocchio::RigidConstraintModel;
using ConstraintModels = PINOCCHIO_STD_VECTOR_WITH_EIGEN_ALLOCATOR(RigidConstraintModel);
using ConstraintDatas = PINOCCHIO_STD_VECTOR_WITH_EIGEN_ALLOCATOR(RigidConstraintData);
using Mat3x = Eigen::Matrix<double, 3, Eigen::Dynamic>;
using Mat2x = Eigen::Matrix<double, 2, Eigen::Dynamic>;
using Dense = Eigen::MatrixXd;  // column-major scratch for the small solves
constexpr int PROJECTION_ITER = 20;       // contact.PROJECTION_ITER
constexpr double PROJECTION_TOL = 1e-13;  // contact.PROJECTION_TOL

// One step's results: x+ (nx), F (2) and, for the derivatives, A (nx, nx), B (nx, nu), F_x (2, nx), F_u (2, nu).
struct StepOut {
  Vec x;
  Eigen::Vector2d F;
  Dense A, B, Fx, Fu;
};

}  // namespace

// The dense recursion on the AVX2/FMA kernels of pinsts._kernels (use_dense_kernel, chosen with the core's
// other kernel by pinsts.core), else null: this module's own build.
using DenseKernel = void (*)(const double *, const double *, const double *, const double *, int, int, int, int, int,
                             double *, double *);
static DenseKernel dense_kernel = nullptr;

const double *packed(const RefMat &M, Mat &copy);  // _core.cpp

class Chain : public ChainForces {
 public:
  // model: the chain's pin.Model (contact.ClosedChain.model); weld its RigidConstraintModel; metric (nv,)
  // or None (no projection); the proximal settings (absolute = relative accuracy, mu, max_iter); the frame
  // ids of the gripper's contact frame and of the hand; the Euler sub-steps per step of dt.
  Chain(const bp::object &model, const RigidConstraintModel &weld, double dt, const RefVec &damping,
        const bp::object &metric, double accuracy, double mu, int max_iter, int gripper, int hand, int substeps)
      : model_object_(model), model_(bp::extract<const Model &>(model)()), data_(model_),
        prox_(accuracy, accuracy, mu, max_iter), damping_(damping), dt_(dt), h_(dt / substeps),
        substeps_(substeps), gripper_(gripper), hand_(hand), nv_(model_.nv), nu_(model_.nv - 1),
        nx_(2 * model_.nv) {
    if (substeps < 1) throw std::invalid_argument("Chain: substeps must be >= 1");
    if (damping.size() != nv_) throw std::invalid_argument("Chain: damping must have nv entries");
    models_.push_back(weld);
    datas_.push_back(RigidConstraintData(weld));
    pinocchio::initConstraintDynamics(model_, data_, models_, datas_);
    projection_ = !metric.is_none();
    if (projection_) {
      W_ = bp::extract<Vec>(metric)();
      if (W_.size() != nv_) throw std::invalid_argument("Chain: the metric must have nv entries");
      W_inv_ = W_.cwiseInverse();
    }
    J6g_.setZero(6, nv_);
    J6h_.setZero(6, nv_);
    J6_.assign(2, Matrix6x::Zero(6, nv_));
    F2_.resize(2);
  }

  int nv() const { return nv_; }
  int nu() const { return nu_; }
  int nx() const { return nx_; }

  // --- one step -------------------------------------------------------------------------------------

  // contact.dynamics: a (nv) and the weld's wrench lam (6) under the actuated torques u (nu): tau = S^T u - b v
  void dynamics(const Vec &q, const Vec &v, const Eigen::Ref<const Vec> &u, Vec &a, Vec &lam) {
    tau_ = -damping_.cwiseProduct(v);
    tau_.head(nu_) += u;
    a = pinocchio::constraintDynamics(model_, data_, q, v, tau_, models_, datas_, prox_);
    lam = data_.lambda_c;
  }

  // contact.hand_force: F = -R_c1 lam[:3], rows x, z
  Eigen::Vector2d hand_force(const Vec &lam) const {
    const Eigen::Vector3d f = datas_[0].oMc1.rotation() * lam.head<3>();
    return Eigen::Vector2d(-f[0], -f[2]);
  }

  // contact._euler: one semi-implicit Euler sub-step of h
  void euler(const Vec &x, const Eigen::Ref<const Vec> &u, Vec &x_next, Eigen::Vector2d &F) {
    q_ = x.head(nv_);
    v_ = x.tail(nv_);
    dynamics(q_, v_, u, a_, lam_);
    x_next.resize(nx_);
    x_next.tail(nv_) = v_ + h_ * a_;
    x_next.head(nv_) = q_ + h_ * x_next.tail(nv_);
    F = hand_force(lam_);
  }

  // contact._substeps: the sub-steps of a step (no projection), the mean force
  void substeps(const Vec &x0, const Eigen::Ref<const Vec> &u, Vec &x, Eigen::Vector2d &F) {
    F.setZero();
    x = x0;
    Eigen::Vector2d F_k;
    for (int k = 0; k < substeps_; ++k) {
      euler(x, u, xs_, F_k);
      x = xs_;
      F += F_k / substeps_;
    }
  }

  // contact.step: the sub-steps, then the projection if the chain has one
  void step(const Vec &x, const Eigen::Ref<const Vec> &u, Vec &x_next, Eigen::Vector2d &F) {
    substeps(x, u, xn_, F);
    if (projection_) project(xn_, x_next);
    else x_next = xn_;
  }

  // contact._loop_world: the loop's world error phi (3) (gripper minus hand, x, z, the angle about y), its
  // Jacobian J (3, nv) and the gripper's and hand's world-aligned Jacobians (J6g_, J6h_)
  void loop_world(const Vec &q, Eigen::Vector3d &phi, Mat3x &J) {
    pinocchio::computeJointJacobians(model_, data_, q);
    const pinocchio::SE3 &g = pinocchio::updateFramePlacement(model_, data_, (pinocchio::FrameIndex)gripper_);
    const pinocchio::SE3 &hd = pinocchio::updateFramePlacement(model_, data_, (pinocchio::FrameIndex)hand_);
    const Eigen::Matrix3d R = hd.rotation().transpose() * g.rotation();
    const Eigen::Vector3d d = g.translation() - hd.translation();
    phi << d[0], d[2], std::atan2(R(0, 2), R(0, 0));
    J6g_.setZero();
    J6h_.setZero();
    pinocchio::getFrameJacobian(model_, data_, (pinocchio::FrameIndex)gripper_, WORLD, J6g_);
    pinocchio::getFrameJacobian(model_, data_, (pinocchio::FrameIndex)hand_, WORLD, J6h_);
    J.resize(3, nv_);
    J.row(0) = J6g_.row(0) - J6h_.row(0);
    J.row(1) = J6g_.row(2) - J6h_.row(2);
    J.row(2) = J6g_.row(4) - J6h_.row(4);
  }

  // contact._loop_hessian: d(J^T l)/dq (nv, nv) at fixed l (3), on the Jacobians of the last loop_world
  void loop_hessian(const Eigen::Vector3d &l, Mat &H) {
    J6_[0] = J6g_;
    J6_[1] = J6h_;
    F2_[0] = l.head<2>();
    F2_[1] = -l.head<2>();
    force_torque_derivative(J6_, F2_, H, fxw_);
  }

  // the projection's KKT matrix [W + H(lam), J^T; J, 0] (nv + 3)
  void kkt(const Eigen::Vector3d &lam, const Mat3x &J, Dense &K) {
    loop_hessian(lam, H_);
    K.setZero(nv_ + 3, nv_ + 3);
    K.topLeftCorner(nv_, nv_) = H_;
    K.topLeftCorner(nv_, nv_).diagonal() += W_;
    K.topRightCorner(nv_, 3) = J.transpose();
    K.bottomLeftCorner(3, nv_) = J;
  }

  // contact._project_q: Newton's method on W (q - q_t) + J^T lam = 0, phi = 0. Returns false (q NaN) where
  // it does not settle; J and the frame Jacobians are those of the last iterate before the last step.
  // ``guess``: a posture on the loop near the answer (the next knot of a rollout, whose projection this is),
  // the iteration started there with the multiplier of least squares on the first condition: one step
  // (below the tolerance) where it is the answer; a guess off the loop or far from q_t is not used, and a
  // warm start that does not settle starts again from q_t
  bool project_q(const Vec &q_t, Vec &q, Eigen::Vector3d &lam, Mat3x &J, const Vec *guess = nullptr) {
    if (guess && guess->allFinite() && (*guess - q_t).cwiseAbs().maxCoeff() < 0.1) {
      Eigen::Vector3d phi;
      loop_world(*guess, phi, J);
      if (phi.cwiseAbs().maxCoeff() < 1e-9) {
        const Eigen::Matrix3d JJ = J * J.transpose();
        const Eigen::Vector3d l = -JJ.partialPivLu().solve(J * W_.cwiseProduct(*guess - q_t));
        if (newton(q_t, *guess, l, q, lam, J)) return true;
      }
    }
    return newton(q_t, q_t, Eigen::Vector3d::Zero(), q, lam, J);
  }

  // the Newton iteration of project_q from (q_start, lam_start)
  bool newton(const Vec &q_t, const Vec &q_start, const Eigen::Vector3d &lam_start, Vec &q, Eigen::Vector3d &lam,
              Mat3x &J) {
    q = q_start;
    lam = lam_start;
    Eigen::Vector3d phi;
    Vec rhs(nv_ + 3), dx(nv_ + 3);
    for (int it = 0; it < PROJECTION_ITER; ++it) {
      loop_world(q, phi, J);
      kkt(lam, J, K_);
      rhs.head(nv_) = -(W_.cwiseProduct(q - q_t) + J.transpose() * lam);
      rhs.tail(3) = -phi;
      dx = K_.partialPivLu().solve(rhs);
      q += dx.head(nv_);
      lam += dx.tail(3);
      if (dx.head(nv_).cwiseAbs().maxCoeff() < PROJECTION_TOL) return true;
      if (!dx.allFinite()) break;
    }
    q.setConstant(NAN);
    J.setConstant(NAN);
    return false;
  }

  // contact.project: the posture on the loop nearest in W, the speeds with their relative velocity zero
  void project(const Vec &x, Vec &out) {
    Vec q;
    Eigen::Vector3d lam;
    Mat3x J;
    out.resize(nx_);
    if (!project_q(x.head(nv_), q, lam, J)) {
      out.setConstant(NAN);
      return;
    }
    const Eigen::Matrix3d S = (J * W_inv_.asDiagonal()) * J.transpose();
    const Vec vt = x.tail(nv_);
    const Eigen::Vector3d nu = S.partialPivLu().solve(J * vt);
    out.head(nv_) = q;
    out.tail(nv_) = vt - W_inv_.cwiseProduct(J.transpose() * nu);
  }

  // contact.project_derivatives: the projected state and P = d project / dx (nx, nx), by the implicit
  // function theorem on the projection's conditions
  void project_derivatives(const Vec &x, Vec &out, Dense &P, const Vec *guess = nullptr) {
    Vec q;
    Eigen::Vector3d lam;
    Mat3x J;
    out.resize(nx_);
    P.resize(nx_, nx_);
    if (!project_q(x.head(nv_), q, lam, J, guess)) {
      out.setConstant(NAN);
      P.setConstant(NAN);
      return;
    }
    const Eigen::Matrix3d S = (J * W_inv_.asDiagonal()) * J.transpose();
    const Eigen::PartialPivLU<Eigen::Matrix3d> S_lu(S);
    const Vec vt = x.tail(nv_);
    const Eigen::Vector3d nu = S_lu.solve(J * vt);
    const Vec v = vt - W_inv_.cwiseProduct(J.transpose() * nu);
    kkt(lam, J, K_);
    Dense rhs = Dense::Zero(nv_ + 3, nv_);
    rhs.topRows(nv_).diagonal() = W_;
    const Dense sol = K_.partialPivLu().solve(rhs);
    const Dense dq = sol.topRows(nv_);
    loop_hessian(nu, H_);  // H(nu)
    Mat3x D = Mat3x::Zero(3, nv_), dg, dh, after;
    point_velocity_derivative(J6g_, v, dg, after);
    point_velocity_derivative(J6h_, v, dh, after);
    D.row(0) = dg.row(0) - dh.row(0);
    D.row(1) = dg.row(2) - dh.row(2);
    const Mat3x JW = J * W_inv_.asDiagonal();
    const Mat3x inner = S_lu.solve(D - JW * H_);
    const Dense dv_dq = -(W_inv_.asDiagonal() * (H_ + J.transpose() * inner));
    out.head(nv_) = q;
    out.tail(nv_) = v;
    P.setZero();
    P.topLeftCorner(nv_, nv_) = dq;
    P.bottomLeftCorner(nv_, nv_) = dv_dq * dq;
    P.bottomRightCorner(nv_, nv_) = Dense::Identity(nv_, nv_) - W_inv_.asDiagonal() * (J.transpose() * S_lu.solve(J));
  }

  // contact._euler_derivatives: one Euler sub-step and its exact Jacobians, from Pinocchio's
  // computeConstraintDynamicsDerivatives, the damping and the integrator's chain rule; the force's turn
  // with the grip's body, dF/dq += w_y (F_z, -F_x)
  void euler_derivatives(const Vec &x, const Eigen::Ref<const Vec> &u, StepOut &o) {
    const int nv = nv_, nu = nu_;
    q_ = x.head(nv);
    v_ = x.tail(nv);
    dynamics(q_, v_, u, a_, lam_);
    pinocchio::computeConstraintDynamicsDerivatives(model_, data_, models_, datas_, prox_);
    const auto &ddq_dtau = data_.ddq_dtau;
    o.A.resize(nx_, nx_);
    o.B.resize(nx_, nu);
    o.A.block(nv, 0, nv, nv) = h_ * data_.ddq_dq;
    o.A.block(nv, nv, nv, nv) = h_ * (data_.ddq_dv - ddq_dtau * damping_.asDiagonal());
    o.A.block(nv, nv, nv, nv).diagonal().array() += 1.0;
    o.A.topRows(nv) = h_ * o.A.bottomRows(nv);
    o.A.block(0, 0, nv, nv).diagonal().array() += 1.0;
    o.B.bottomRows(nv) = h_ * ddq_dtau.leftCols(nu);
    o.B.topRows(nv) = h_ * o.B.bottomRows(nv);

    o.F = hand_force(lam_);
    const Eigen::Matrix3d &Rc = datas_[0].oMc1.rotation();
    Eigen::Matrix<double, 2, 3> R;
    R.row(0) = Rc.row(0);
    R.row(1) = Rc.row(2);
    J6g_.setZero();
    pinocchio::getFrameJacobian(model_, data_, (pinocchio::FrameIndex)gripper_, WORLD, J6g_);
    const Eigen::Vector2d turn(o.F[1], -o.F[0]);
    const auto lam_q = data_.dlambda_dq.topRows(3);
    const Mat3x lam_v = data_.dlambda_dv.topRows(3) - data_.dlambda_dtau.topRows(3) * damping_.asDiagonal();
    o.Fx.resize(2, nx_);
    o.Fx.leftCols(nv) = turn * J6g_.row(4) - R * lam_q;
    o.Fx.rightCols(nv) = -R * lam_v;
    o.Fu = -R * data_.dlambda_dtau.topRows(3).leftCols(nu);
    o.x.resize(nx_);
    o.x.tail(nv) = v_ + h_ * a_;
    o.x.head(nv) = q_ + h_ * o.x.tail(nv);
  }

  // contact._substep_derivatives: the sub-steps and their chain rule (no projection)
  void substep_derivatives(const Vec &x0, const Eigen::Ref<const Vec> &u, StepOut &o) {
    if (substeps_ == 1) {
      euler_derivatives(x0, u, o);
      return;
    }
    const double n = substeps_;
    Dense A = Dense::Identity(nx_, nx_), B = Dense::Zero(nx_, nu_);
    o.F.setZero();
    o.Fx.setZero(2, nx_);
    o.Fu.setZero(2, nu_);
    Vec x = x0;
    for (int k = 0; k < substeps_; ++k) {
      euler_derivatives(x, u, sub_);
      x = sub_.x;
      o.F += sub_.F / n;
      o.Fx += sub_.Fx * A / n;
      o.Fu += (sub_.Fx * B + sub_.Fu) / n;
      B = sub_.A * B + sub_.B;
      A = sub_.A * A;
    }
    o.x = x;
    o.A = A;
    o.B = B;
  }

  // contact.step_derivatives: the sub-steps' and the projection's chain rule: A = P A, B = P B
  // (``guess``: project_q's, the posture the step is known to end near)
  void step_derivatives(const Vec &x, const Eigen::Ref<const Vec> &u, StepOut &o, const Vec *guess = nullptr) {
    substep_derivatives(x, u, o);
    if (!projection_) return;
    Vec xp;
    project_derivatives(o.x, xp, P_, guess);
    o.x = xp;
    // P = [Pqq, 0; Pvq, Pvv]: its zero block skipped
    const int nv = nv_;
    PA_.resize(nx_, nx_);
    PB_.resize(nx_, nu_);
    PA_.topRows(nv).noalias() = P_.topLeftCorner(nv, nv) * o.A.topRows(nv);
    PA_.bottomRows(nv).noalias() = P_.bottomLeftCorner(nv, nv) * o.A.topRows(nv);
    PA_.bottomRows(nv).noalias() += P_.bottomRightCorner(nv, nv) * o.A.bottomRows(nv);
    PB_.topRows(nv).noalias() = P_.topLeftCorner(nv, nv) * o.B.topRows(nv);
    PB_.bottomRows(nv).noalias() = P_.bottomLeftCorner(nv, nv) * o.B.topRows(nv);
    PB_.bottomRows(nv).noalias() += P_.bottomRightCorner(nv, nv) * o.B.bottomRows(nv);
    o.A.swap(PA_);
    o.B.swap(PB_);
  }

  // --- along a trajectory ----------------------------------------------------------------------------

  // control.rollout with contact.ChainLaw: X (T+1, nx), U (T, nu) and F (T, 2), u_t = U0_t + gravity g(q_t)[:nu]
  // - K x_t (gravity: a mask (nu,), or empty for none; K (nu, nx), or empty for none). A state that is not
  // finite ends it: the rest NaN.
  void rollout_into(const RefVec &x0, const RefMat &U0, const Vec &gravity, const Mat &K, Mat &X, Mat &U, Mat &F) {
    const int T = (int)U0.rows();
    X.resize(T + 1, nx_);
    U = U0;
    F.resize(T, 2);
    X.row(0) = x0.transpose();
    Vec x = x0, x_next(nx_), u(nu_);
    Eigen::Vector2d Ft;
    for (int t = 0; t < T; ++t) {
      if (!x.allFinite()) {
        X.bottomRows(T - t).setConstant(NAN);
        U.bottomRows(T - t).setConstant(NAN);
        F.bottomRows(T - t).setConstant(NAN);
        break;
      }
      u = U.row(t).transpose();
      if (gravity.size()) u += gravity.cwiseProduct(pinocchio::computeGeneralizedGravity(model_, data_, x.head(nv_)).head(nu_));
      if (K.size()) u.noalias() -= K * x;
      U.row(t) = u.transpose();
      step(x, u, x_next, Ft);
      F.row(t) = Ft.transpose();
      X.row(t + 1) = x_next.transpose();
      x = x_next;
    }
    remember(X, U, F);
  }

  // (K: the law's state feedback (nu, nx) or None)
  bp::tuple rollout(const RefVec &x0, const RefMat &U0, const bp::object &gravity, const bp::object &K_obj) {
    check(x0.size() == nx_ && U0.cols() == nu_, "rollout: x0 (nx,) and U0 (T, nu)");
    const Vec g = gravity.is_none() ? Vec() : Vec(bp::extract<Vec>(gravity)());
    const Mat K = feedback(K_obj);
    Mat X, U, F;
    {
      WithoutGIL unlocked;
      rollout_into(x0, U0, g, K, X, U, F);
    }
    return bp::make_tuple(X, U, F);
  }

  // ChainPlant.derivatives and force_derivatives in one pass: A (T nx, nx), B (T nx, nu), F (T, 2),
  // F_x (T 2, nx), F_u (T 2, nu) at (X[t], U[t])
  void derivatives_into(const RefMat &X, const RefMat &U, Mat &A, Mat &B, Mat &F, Mat &Fx, Mat &Fu) {
    const int T = (int)U.rows();
    A.resize(T * nx_, nx_);
    B.resize(T * nx_, nu_);
    F.resize(T, 2);
    Fx.resize(2 * T, nx_);
    Fu.resize(2 * T, nu_);
    Vec x(nx_), u(nu_), next(nv_);
    for (int t = 0; t < T; ++t) {
      x = X.row(t).transpose();
      u = U.row(t).transpose();
      const bool known = X.rows() > t + 1;  // the knot the step ends at: the projection's warm start
      if (known) next = X.row(t + 1).head(nv_).transpose();
      step_derivatives(x, u, out_, known ? &next : nullptr);
      A.block(t * nx_, 0, nx_, nx_) = out_.A;
      B.block(t * nx_, 0, nx_, nu_) = out_.B;
      F.row(t) = out_.F.transpose();
      Fx.block(2 * t, 0, 2, nx_) = out_.Fx;
      Fu.block(2 * t, 0, 2, nu_) = out_.Fu;
    }
    remember(X, U, F);
    derived_ = true;
    Fx_ = Fx;
    Fu_ = Fu;
  }

  bp::tuple derivatives(const RefMat &X, const RefMat &U) {
    check(X.cols() == nx_ && U.cols() == nu_ && X.rows() >= U.rows(), "derivatives: X (T(+1), nx), U (T, nu)");
    Mat A, B, F, Fx, Fu;
    {
      WithoutGIL unlocked;
      derivatives_into(X, U, A, B, F, Fx, Fu);
    }
    return bp::make_tuple(A, B, F, Fx, Fu);
  }

  // the force alone along a trajectory (ChainPlant.force): F (T, 2)
  Mat force(const RefMat &X, const RefMat &U) {
    check(X.cols() == nx_ && U.cols() == nu_ && X.rows() >= U.rows(), "force: X (T(+1), nx), U (T, nu)");
    return forces(X, U);
  }

  // ChainLaw.jacobians: Kx (T nu, nx), the gravity's q columns masked by ``gravity`` (nu,), less K (or None)
  Mat law_jacobians(const RefMat &X, const RefMat &U, const RefVec &gravity, const bp::object &K_obj) {
    const Mat K = feedback(K_obj);
    Mat Kx;
    {
      WithoutGIL unlocked;
      law_into(X, U, gravity, K, Kx);
    }
    return Kx;
  }

  void law_into(const RefMat &X, const RefMat &U, const Eigen::Ref<const Vec> &gravity, const Mat &K, Mat &Kx) {
    const int T = (int)U.rows();
    Kx.setZero(T * nu_, nx_);
    Eigen::MatrixXd dg(nv_, nv_);
    for (int t = 0; t < T; ++t) {
      dg.setZero();
      pinocchio::computeGeneralizedGravityDerivatives(model_, data_, X.row(t).head(nv_).transpose(), dg);
      Kx.block(t * nu_, 0, nu_, nv_) = gravity.asDiagonal() * dg.topRows(nu_);
      if (K.size()) Kx.block(t * nu_, 0, nu_, nx_) -= K;
    }
  }

  // the law's state feedback K (nu, nx) from Python, or empty for None
  Mat feedback(const bp::object &K_obj) const {
    if (K_obj.is_none()) return Mat();
    Mat K = bp::extract<Mat>(K_obj);
    check(K.rows() == nu_ && K.cols() == nx_, "the law's K must be (nu, nx)");
    return K;
  }

  // PythonProblem.sensitivities, dense (the projection's q rows are not the integrator's q + dt v+):
  // Uw_t = EPhi_t + Kx_t Su_t, Su_{t+1} = A_t Su_t + B_t Uw_t. Kx (T nu, nx) or None (no bias).
  // (the law's Kx has q columns only, the gravity's: their product alone; _dense_recursion.hpp, on the AVX2/FMA
  // kernels of pinsts._kernels where they are in use)
  // (nq: Kx's columns read: nv where the law has only its gravity, nx with a state feedback)
  static void sensitivities_into(const RefMat &A, const RefMat &B, const RefMat &EPhi, const Mat *Kx, int nq, Mat &Su,
                                 Mat &Uw) {
    const int nx = (int)A.cols(), nu = (int)B.cols(), nw = (int)EPhi.cols(), T = (int)(A.rows() / nx);
    Mat A_copy, B_copy, EPhi_copy;  // the recursion reads packed row-major arrays
    const double *a = packed(A, A_copy), *b = packed(B, B_copy), *e = packed(EPhi, EPhi_copy);
    Su.resize((T + 1) * nx, nw);
    Uw.resize(T * nu, nw);
    const auto recursion = dense_kernel ? dense_kernel : &dense_sensitivity_recursion;
    recursion(a, b, e, Kx ? Kx->data() : nullptr, T, nx, nu, nw, nq, Su.data(), Uw.data());
  }

  bp::tuple sensitivities(const RefMat &A, const RefMat &B, const RefMat &EPhi, const bp::object &Kx_obj) {
    const bool biased = !Kx_obj.is_none();
    const Mat Kx = biased ? Mat(bp::extract<Mat>(Kx_obj)) : Mat();
    Mat Su, Uw;
    {
      WithoutGIL unlocked;
      sensitivities_into(A, B, EPhi, biased ? &Kx : nullptr, biased && (Kx.rightCols(nv_).array() != 0.0).any() ? nx_ : nv_, Su, Uw);
    }
    return bp::make_tuple(Su, Uw);
  }

  // The derivatives, the law's Jacobians and the sensitivities in one call (CompiledChainProblem.linearise):
  // (Su ((T+1) nx, nw), Uw (T nu, nw)) at the trajectory X (T+1, nx), U (T, nu); gravity (nu,) or None. The
  // force's Jacobians stay here for the cost program's chain_force term.
  bp::tuple linearise(const RefMat &X, const RefMat &U, const RefMat &EPhi, const bp::object &gravity,
                      const bp::object &K_obj) {
    check(X.cols() == nx_ && U.cols() == nu_ && X.rows() == U.rows() + 1 && EPhi.rows() == U.rows() * nu_,
          "linearise: X (T+1, nx), U (T, nu), EPhi (T nu, nw)");
    const bool biased = !gravity.is_none();
    const Vec g = biased ? Vec(bp::extract<Vec>(gravity)()) : Vec();
    const Mat K = feedback(K_obj);
    Mat Su, Uw;
    {
      WithoutGIL unlocked;
      Mat &A = lin_A_, &B = lin_B_, F, Fx, Fu;
      derivatives_into(X, U, A, B, F, Fx, Fu);
      if (biased) law_into(X, U, g, K, lin_Kx_);
      sensitivities_into(A, B, EPhi, biased ? &lin_Kx_ : nullptr, K.size() ? nx_ : nv_, Su, Uw);
    }
    return bp::make_tuple(Su, Uw);
  }

  // single-step twins, for the tests
  bp::tuple py_step(const RefVec &x, const RefVec &u) {
    Vec xn;
    Eigen::Vector2d F;
    step(x, u, xn, F);
    return bp::make_tuple(xn, Vec(F));
  }
  Vec py_project(const RefVec &x) {
    Vec out;
    project(x, out);
    return out;
  }
  bp::tuple py_project_derivatives(const RefVec &x) {
    Vec out;
    Dense P;
    project_derivatives(x, out, P);
    return bp::make_tuple(out, Mat(P));
  }
  bp::tuple py_step_derivatives(const RefVec &x, const RefVec &u) {
    StepOut o;
    step_derivatives(x, u, o);
    return bp::make_tuple(o.x, Vec(o.F), Mat(o.A), Mat(o.B), Mat(o.Fx), Mat(o.Fu));
  }

  // --- ChainForces (the cost program's chain_force term) ---------------------------------------------
  // the forces of the last rollout or derivatives where (X, U) is that trajectory, else computed anew

  const Mat &forces(const RefMat &X, const RefMat &U) override {
    if (!same(X, U)) {
      const int T = (int)U.rows();
      Mat F(T, 2);
      Vec x(nx_), xn, u(nu_);
      Eigen::Vector2d Ft;
      for (int t = 0; t < T; ++t) {
        x = X.row(t).transpose();
        u = U.row(t).transpose();
        substeps(x, u, xn, Ft);
        F.row(t) = Ft.transpose();
      }
      remember(X.topRows(std::min<Eigen::Index>(X.rows(), T + 1)), U, F);
    }
    return F_;
  }

  void force_derivatives(const RefMat &X, const RefMat &U, const Mat *&F, const Mat *&Fx, const Mat *&Fu) override {
    if (!same(X, U) || !derived_) {
      const int T = (int)U.rows();
      Mat Fm(T, 2), Fxm(2 * T, nx_), Fum(2 * T, nu_);
      Vec x(nx_), u(nu_);
      for (int t = 0; t < T; ++t) {  // the force is the sub-steps': the projection does not change it
        x = X.row(t).transpose();
        u = U.row(t).transpose();
        substep_derivatives(x, u, out_);
        Fm.row(t) = out_.F.transpose();
        Fxm.block(2 * t, 0, 2, nx_) = out_.Fx;
        Fum.block(2 * t, 0, 2, nu_) = out_.Fu;
      }
      remember(X.topRows(std::min<Eigen::Index>(X.rows(), T + 1)), U, Fm);
      derived_ = true;
      Fx_ = Fxm;
      Fu_ = Fum;
    }
    F = &F_;
    Fx = &Fx_;
    Fu = &Fu_;
  }

 private:
  static void check(bool ok, const char *what) {
    if (!ok) throw std::invalid_argument(std::string("Chain.") + what);
  }

  // the trajectory whose forces F_ (and, with derived_, F_x, F_u) this chain holds
  void remember(const Eigen::Ref<const Mat> &X, const Eigen::Ref<const Mat> &U, const Mat &F) {
    X_ = X.topRows(std::min<Eigen::Index>(X.rows(), U.rows()));
    U_ = U;
    F_ = F;
    derived_ = false;
  }
  bool same(const RefMat &X, const RefMat &U) const {
    const int T = (int)U.rows();
    return X_.rows() == T && U_.rows() == T && X.rows() >= T && U_.cols() == U.cols() && X_.cols() == X.cols() &&
           X_ == X.topRows(T) && U_ == U;
  }

  bp::object model_object_;  // kept alive
  const Model &model_;
  Data data_;
  ConstraintModels models_;
  ConstraintDatas datas_;
  pinocchio::ProximalSettings prox_;
  const Vec damping_;
  Vec W_, W_inv_;
  bool projection_ = false;
  const double dt_, h_;
  const int substeps_, gripper_, hand_, nv_, nu_, nx_;
  // scratch kept across calls
  Vec tau_, q_, v_, a_, lam_, xs_, xn_;
  Matrix6x J6g_, J6h_;
  std::vector<Matrix6x> J6_;
  std::vector<Eigen::Vector2d> F2_;
  Mat H_;
  Matrix3x fxw_;
  Dense K_, P_, PA_, PB_;
  StepOut out_, sub_;
  // the last trajectory's forces (ChainForces)
  Mat X_, U_, F_, Fx_, Fu_;
  bool derived_ = false;
  Mat lin_A_, lin_B_, lin_Kx_;  // the one-call linearisation's arrays, kept
};

ChainForces *chain_forces(const bp::object &chain) { return &bp::extract<Chain &>(chain)(); }

// use_dense_kernel(capsule or None): the dense recursion of pinsts._kernels from now on, or the core's own
void use_dense_kernel(const bp::object &capsule) {
  if (capsule.is_none()) {
    dense_kernel = nullptr;
    return;
  }
  void *p = PyCapsule_GetPointer(capsule.ptr(), "pinsts._kernels.dense_sensitivities");
  if (!p) bp::throw_error_already_set();
  dense_kernel = reinterpret_cast<DenseKernel>(p);
}

void export_chain() {
  bp::def("use_dense_kernel", &use_dense_kernel,
          "use_dense_kernel(capsule or None): the closed chain's dense recursion of pinsts._kernels, or the core's own");
  bp::class_<Chain, boost::noncopyable>(
      "Chain",
      "Chain(model, weld, dt, damping, metric, accuracy, mu, max_iter, gripper, hand, substeps): the closed "
      "chain of contact.ClosedChain (metric None: no projection)",
      bp::init<const bp::object &, const RigidConstraintModel &, double, const RefVec &, const bp::object &, double,
               double, int, int, int, int>())
      .add_property("nv", &Chain::nv)
      .add_property("nu", &Chain::nu)
      .add_property("nx", &Chain::nx)
      .def("step", &Chain::py_step, "step(x, u) -> (x+, F): contact.step")
      .def("project", &Chain::py_project, "project(x) -> x on the loop: contact.project")
      .def("project_derivatives", &Chain::py_project_derivatives, "project_derivatives(x) -> (x, P)")
      .def("step_derivatives", &Chain::py_step_derivatives, "step_derivatives(x, u) -> (x+, F, A, B, F_x, F_u)")
      .def("rollout", &Chain::rollout, "rollout(x0, U0, gravity or None, K or None) -> (X, U, F)")
      .def("derivatives", &Chain::derivatives, "derivatives(X, U) -> (A, B, F, F_x, F_u), stacked")
      .def("force", &Chain::force, "force(X, U) -> F (T, 2)")
      .def("law_jacobians", &Chain::law_jacobians, "law_jacobians(X, U, gravity, K or None) -> Kx (T nu, nx)")
      .def("sensitivities", &Chain::sensitivities, "sensitivities(A, B, EPhi, Kx or None) -> (Su, Uw), stacked")
      .def("linearise", &Chain::linearise, "linearise(X, U, EPhi, gravity or None, K or None) -> (Su, Uw), stacked");
}
