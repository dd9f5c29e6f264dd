// pinsts' compiled core, one of its translation units (pinsts/_core.hpp): the cost terms (CostProgram), the
// solver's whole linearisation in one call (linearise_parsed) and a solver's problem bound once with its
// evaluations, that linearisation and its damped step (Problem). Every function here has its Python twin, the reference (pinsts/core.py says which).

#include "_core.hpp"

// control.rollout's twin: rollout_into (_rollout.cpp) on Python's arguments
bp::tuple rollout(const Model &model, Data &data, const RefVec &x0, const RefMat &U0, double dt,
                  const RefVec &damping, const bp::list &force_frames, const RefVec &signs,
                  const bp::object &gravity_mask, int compensate_frame, double compensate_sign,
                  const bp::object &tracking) {
  Mat X, U;
  rollout_into(model, data, x0, U0, dt, damping, int_list(force_frames), signs,
               make_law(gravity_mask, compensate_frame, compensate_sign, tracking), X, U);
  return bp::make_tuple(X, U);
}

// ---- the cost terms (tasks.costs, cost.Cost): residuals and their Jacobians in w ----------------------
//
// A CostProgram holds the terms of a problem's costs (the emulation cost's, then the extra's), each from
// the spec its Python twin gives (``Term.compiled_spec``, a dict) with the weight's scale s per row. It
// evaluates the weighted residuals r (m,) of a trajectory, stacked term by term, knot-major (the order of
// backend.python.PythonProblem.evaluate), and their Jacobian in the weights Jw = (Jx Su + Ju Uw) (m, nw) (the order of
// backend.python.PythonProblem.gauss_newton). The frame terms read one kinematics pass of its own over the knots they use.

namespace {

enum Kind { STATE, CONTROL, BOX, EFFORT, COM, FRAME_TRACK, ANNULUS, FRAME_BOX, FRAME_SPEED, CHAIN_FORCE };

// The one table of the term kinds: the name a spec gives (``Term.compiled_spec``'s "kind"), its case here.
// Exported as ``_core.TERM_KINDS`` (the names), so that Python numbers nothing.
const std::pair<const char *, Kind> KINDS[] = {
    {"state", STATE}, {"control", CONTROL}, {"box", BOX}, {"effort", EFFORT}, {"com", COM},
    {"frame_track", FRAME_TRACK}, {"annulus", ANNULUS}, {"frame_box", FRAME_BOX}, {"frame_speed", FRAME_SPEED},
    {"chain_force", CHAIN_FORCE},
};

Kind kind_named(const std::string &name) {
  for (const auto &[known, kind] : KINDS)
    if (name == known) return kind;
  throw std::invalid_argument("CostProgram: unknown term kind '" + name + "'");
}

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
  bp::object chain_object;                      // CHAIN_FORCE: the problem's _core.Chain, kept alive
  ChainForces *chain = nullptr;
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
      c.kind = kind_named(bp::extract<std::string>(d["kind"]));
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
        case CHAIN_FORCE:
          c.target = as_mat(d, "target");
          c.chain_object = d["chain"];
          c.chain = chain_forces(c.chain_object);
          break;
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

  // The rollout of the control law from x0 under the open-loop controls U0 (rollout_into) and its residuals
  // in one call, the cost terms' frames read from the rollout's own kinematics passes (Problem's
  // evaluations): X, U, r and (emulation cost, total cost), the same as a rollout then evaluate; inf where a
  // state is not finite (a diverged trial)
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
  // Su ((T+1) nx, nw) and Uw (T nu, nw) (backend.python.PythonProblem.gauss_newton's Jw = Jx Su + Ju Uw), on a kinematics
  // pass of its own.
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

  // The same on the kinematics ``pass`` (the fused linearisation's), only the rows whose Jacobian in w is
  // not zero (an inactive hinge's, an unweighted channel's; the Gauss-Newton model is the same): into Jw's
  // first k rows (Jw at least (rows(), nw): the caller's array, a NumPy array the solver keeps), kept (k,)
  // their residuals and index (k,) their rows in the stack. Returns k.
  int jacobian_rows(const Model &model, Data &data, const RefMat &X, const RefMat &U, const RefMat &Su,
                    const RefMat &Uw, const Pass &pass, OutMat Jw, Vec &kept, Eigen::VectorXi &index) {
    if (Jw.rows() < rows_ || Jw.cols() != Su.cols())
      throw std::invalid_argument("CostProgram: the Jacobian's array must have (rows, nw) = (" +
                                  std::to_string(rows_) + ", " + std::to_string(Su.cols()) + ")");
    Vec &r = work().r;
    r.resize(rows_);
    kinematics(model, data, X, &pass);
    // the kept rows written one after the other (row k <= i), the zero ones skipped
    index.resize(rows_);
    Rows sink{&Jw, &index};
    run(model, X, U, r, &sink, &Su, &Uw);
    const int k = sink.k;
    kept.resize(k);
    for (int i = 0; i < k; ++i) kept[i] = r[index[i]];
    index.conservativeResize(k);
    return k;
  }

  // jacobian_rows on a kinematics pass of its own (over the knots the frame terms read): (k, r (k,), rows
  // (k,)), Jw's first k rows written (CompiledChainProblem.linearise: the chain's Su, Uw)
  bp::tuple nonzero_jacobian(const Model &model, Data &data, const RefMat &X, const RefMat &U, const RefMat &Su,
                             const RefMat &Uw, OutMat Jw) {
    Vec kept;
    Eigen::VectorXi index;
    int k;
    {
      WithoutGIL unlocked;
      Pass &own = scratch_;
      own.frames = frames_;
      own.run(model, data, X, (int)X.rows(), &frame_knots_);
      k = jacobian_rows(model, data, X, U, Su, Uw, own, Jw, kept, index);
    }
    return bp::make_tuple(k, kept, index);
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
  // the kinematics the last rollout_costs recorded, if its trajectory was X (nullptr otherwise)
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
      const Mat *F = nullptr, *Fx = nullptr, *Fu = nullptr;  // CHAIN_FORCE: the chain's force and its Jacobians
      if (c.kind == CHAIN_FORCE) {
        if (Jw) c.chain->force_derivatives(X.topRows(U.rows()), U, F, Fx, Fu);
        else F = &c.chain->forces(X.topRows(U.rows()), U);
      }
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
          case CHAIN_FORCE:  // F_t - reference_t (costs.ChainForce), F_x Su_t + F_u Uw_t
            for (int k = 0; k < c.m; ++k) {
              r[row + k] = c.s[k] * ((*F)(t, k) - c.target(t, k));
              if (Jw) {
                auto Jk = Jw->row(row + k);
                Jk.noalias() = (c.s[k] * Fx->row(2 * t + k)) * Su->block(t * nx, 0, nx, nw);
                Jk.noalias() += (c.s[k] * Fu->row(2 * t + k)) * Uw->block(t * nu, 0, nu, nw);
                Jw->done(row + k);
              }
            }
            break;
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
  Pass own_, scratch_;                // this program's own pass (evaluate, jacobian, rollout_costs) and the
                                      // fused linearisation's
  Mat recorded_X_;                     // the trajectory own_ holds the kinematics of (recorded_)
  bool recorded_ = false;
  const Pass *view_ = nullptr;         // the pass the frame terms read, and where its frames are in it
  std::vector<int> view_slot_;
};

int linearise_into(const Model &model, Data &data, const RefMat &X, const RefMat &U, double dt,
                   const RefVec &damping, const std::vector<int> &frames, const RefVec &signs, const Law &law,
                   const RefMat &EPhi, CostProgram &program, OutMat Jw, Vec &kept, Eigen::VectorXi &index);

// The solver's whole linearisation in one call (backend.compiled.CompiledProblem.linearise with the costs' compiled twin):
// derivatives, the law's Jacobians, the sensitivities and the cost terms' Jacobian in w, the functions
// above in turn on one kinematics pass (Pass), without handing A, B, Kx, Su or Uw back to Python.
// The rows of nonzero Jacobian (CostProgram::jacobian_rows) into Jw's first k: returns (k, r (k,), rows (k,)).
bp::tuple linearise_parsed(const Model &model, Data &data, const RefMat &X, const RefMat &U, double dt,
                           const RefVec &damping, const std::vector<int> &frames, const RefVec &signs, const Law &law,
                           const RefMat &EPhi, CostProgram &program, OutMat Jw) {
  Vec kept;
  Eigen::VectorXi index;
  int k;
  {
    WithoutGIL unlocked;  // C++ only from here to the tuple
    k = linearise_into(model, data, X, U, dt, damping, frames, signs, law, EPhi, program, Jw, kept, index);
  }
  return bp::make_tuple(k, kept, index);
}

int linearise_into(const Model &model, Data &data, const RefMat &X, const RefMat &U, double dt,
                   const RefVec &damping, const std::vector<int> &frames, const RefVec &signs, const Law &law,
                   const RefMat &EPhi, CostProgram &program, OutMat Jw, Vec &kept, Eigen::VectorXi &index) {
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
  return program.jacobian_rows(model, data, X, U, Su, Uw, pass, Jw, kept, index);
}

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

// A problem of the solver bound once (backend.compiled.CompiledProblem): the plant's step, the
// control law, x0, the bases Phi of the decision channels (OCP.weights_to_controls) and the costs' program.
// Its evaluations (PythonProblem.evaluate), its linearisation (PythonProblem.linearise) and the damped step
// (PythonProblem.damped_step: the line search of PythonProblem.line_search, the geodesic correction of
// PythonProblem.geodesic_acceleration, the damping raises), the same steps as the Python loop's, without handing
// arguments, trials and probes across at each call.
class Problem {
 public:
  // step: the plant's step and the law as backend.compiled.core_step gives them (dt, damping, force frames, their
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

  // (X, U, r, emulation cost, total cost) of the weights w (nw,): PythonProblem.evaluate
  bp::tuple evaluate(const RefVec &w) {
    {
      WithoutGIL unlocked;
      evaluate_into(w, probe_);
    }
    return bp::make_tuple(probe_.X, probe_.U, probe_.r, probe_.cost, probe_.total);
  }

  // U0 (T, nu), the open-loop controls of the weights w (nw,) (OCP.weights_to_controls, in this core's own
  // arithmetic: its sums may round apart from NumPy's product)
  Mat open_loop(const RefVec &w) const {
    Mat U0;
    controls(w, U0);
    return U0;
  }

  // (k, r (k,), rows (k,)) with Jw's first k rows written: CompiledProblem.linearise(X, U, sensitivities=False)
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
    bool accepted = false;
    {
      WithoutGIL unlocked;
      for (int raise = 0; raise <= s_.max_damping_raises && !accepted; ++raise) {
        accepted = line_search(w, r, total, gw, Hw, D, Jw, rows, mu, alpha, evaluations);
        if (!accepted) mu = std::max(mu * s_.mu_raise, s_.mu_after_raise);
      }
    }
    if (accepted) {
      const Trial &t = trial_;
      return bp::make_tuple(true, alpha, mu, evaluations, t.w, t.X, t.U, t.r, t.cost, t.total);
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

  // H's factor: the Cholesky factor (Cholesky), least squares (minimum norm) where H is not positive definite
  struct Factor {
    explicit Factor(const Eigen::MatrixXd &H) : llt(H) {
      if (!llt.ok()) cod.compute(H);
    }
    Vec solve(const Vec &b) const { return llt.ok() ? llt.solve(b) : Vec(cod.solve(b)); }
    Cholesky llt;
    Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod;
  };

  // PythonProblem.line_search: the step v of damping mu with its geodesic correction a, backtracked until the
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

  // PythonProblem.geodesic_acceleration: r_vv ~ (2/h) ((r(w + h v) - r(w)) / h - Jw v) on the rows Jw holds,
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

void export_problem() {
  bp::list kinds;
  for (const auto &entry : KINDS) kinds.append(entry.first);
  bp::scope().attr("TERM_KINDS") = bp::tuple(kinds);
  bp::def("rollout", &rollout,
          "rollout(model, data, x0, U0, dt, damping, force_frames, signs, gravity_mask, compensate_frame, "
          "compensate_sign, tracking) -> (X, U)");
  bp::class_<CostProgram, boost::noncopyable>(
      "CostProgram", "CostProgram(specs, n_emulation): a problem's cost terms (Term.compiled_spec dicts)",
      bp::init<bp::list, int>())
      .def("evaluate", &CostProgram::evaluate, "evaluate(model, data, X, U) -> (r, emulation cost, total cost)")
      .def("jacobian", &CostProgram::jacobian, "jacobian(model, data, X, U, Su, Uw) -> (Jw, r), stacked")
      .def("nonzero_jacobian", &CostProgram::nonzero_jacobian,
           "nonzero_jacobian(model, data, X, U, Su, Uw, Jw) -> (k, r, rows): Jw's first k rows written")
      .add_property("rows", &CostProgram::rows);
  bp::class_<Problem, boost::noncopyable>(
      "Problem",
      "Problem(model, data, x0, Phi, channels, u0, step, EPhi, program): a solver's problem bound once "
      "(step: backend.compiled.core_step's tuple)",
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
