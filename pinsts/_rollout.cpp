// pinsts' compiled core, one of its translation units (pinsts/_core.hpp): the closed-loop rollout of a
// control law (control.rollout), its Python twin the reference. Its own unit because the rollout's ABA in
// Pinocchio's WORLD convention is instantiated here (the pin wheel's library holds the LOCAL one's): most
// of the core's build time, now beside the other units' on a second core.

#include "_core.hpp"

// X (T+1, nx), U (T, nu) of the closed loop: the law's torques added to the open-loop controls U0 step by
// step, each step x+ = f(x, u) (control.rollout and dynamics.step).
// ``record``: also each knot's kinematics of its frames, from the step's own pass (the cost terms' frames:
// CostProgram::rollout_costs), and the last knot's.
void rollout_into(const Model &model, Data &data, const RefVec &x0, const RefMat &U0, double dt, const RefVec &damping,
                  const std::vector<int> &frames, const RefVec &signs, const Law &law, Mat &X, Mat &U,
                  Pass *record) {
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
