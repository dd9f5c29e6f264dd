"""Frame kinematics of a trajectory in one Pinocchio pass: the workspace the dynamics' derivatives,
the control law and the cost terms share.

Conventions (docs/design.md): the planar model lives in the world's x-z plane, so a frame's position
is its world translation's rows ``PLANAR`` (x, z), and its Jacobians are world-aligned (``WORLD``:
Pinocchio's LOCAL_WORLD_ALIGNED, the frame's origin velocity in world axes). Both are the one
definition of these conventions in pinsts.

A ``Workspace`` is created once per solver (the model/data pair of Pinocchio's convention: it owns the
``pin.Data`` of the plant, and of any other model a term reads, e.g. one agent's alone for its centre of
mass); ``Workspace.kinematics(X, frames)`` runs one pass over the knots of a trajectory and returns a
``Kinematics``: what every reader of that pass needs, computed once.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
PLANAR = slice(0, 3, 2)  # x and z of a 3-vector or of a Jacobian's linear rows (a view, no copy)


@dataclass(frozen=True, eq=False)
class Kinematics:
    """One pass over a trajectory: world positions and world-aligned Jacobians of some frames.

    Attributes
    ----------
    P : {frame id: (K, 3) [m]} frame origins in the world at each knot
    J : {frame id: (K, 6, nv)} world-aligned frame Jacobians (linear rows, then angular)
    workspace : the Workspace that ran the pass (its Pinocchio data, ``data_for``)
    """

    P: dict
    J: dict
    workspace: Workspace

    def data_for(self, model: pin.Model) -> pin.Data:
        """Pinocchio data for ``model`` (the plant's own, or another model's made once)."""
        return self.workspace.data_for(model)


class Workspace:
    """Pinocchio data of a plant's model (and of other models that cost terms read), reused by every
    pass over a trajectory.

    Parameters
    ----------
    model : pin.Model of the plant
    data : its pin.Data (a new one by default)
    backend : where each pass runs (a backend's ``kinematics``, ``pinsts.backend``); None: this module's
        Python loop (``frame_kinematics``), the reference
    """

    def __init__(self, model: pin.Model, data: pin.Data | None = None, backend=None):
        self.model = model
        self.data = model.createData() if data is None and model is not None else data
        self._pass = frame_kinematics if backend is None else backend.kinematics
        self._other: dict[int, tuple[pin.Model, pin.Data]] = {}

    def data_for(self, model: pin.Model) -> pin.Data:
        """The data of ``model``: the workspace's own for its model, one made on first use otherwise."""
        if model is self.model:
            return self.data
        if id(model) not in self._other:
            self._other[id(model)] = (model, model.createData())  # the model is kept: its id stays its own
        return self._other[id(model)][1]

    def kinematics(self, X: np.ndarray, frames: Iterable[int]) -> Kinematics:
        """One pass over the knots of X (K, nx): Pinocchio's joint Jacobians at each q, then the
        placement and world-aligned Jacobian of each frame in ``frames``."""
        frames = tuple(dict.fromkeys(frames))
        if not frames:  # nothing to read: no pass
            return Kinematics({}, {}, self)
        P, J = self._pass(self.model, self.data, X, frames)
        return Kinematics(P, J, self)


def frame_kinematics(model: pin.Model, data: pin.Data, X: np.ndarray, frames: tuple[int, ...]):
    """({frame: P (K, 3) [m]}, {frame: J (K, 6, nv)}): Pinocchio's joint Jacobians at each knot of X
    (K, >= nv), then each frame's placement and world-aligned Jacobian."""
    nv, K = model.nv, X.shape[0]
    P = {f: np.empty((K, 3)) for f in frames}
    J = {f: np.empty((K, 6, nv)) for f in frames}
    for t in range(K):
        pin.computeJointJacobians(model, data, X[t, :nv])
        for f in frames:
            P[f][t] = pin.updateFramePlacement(model, data, f).translation
            J[f][t] = pin.getFrameJacobian(model, data, f, WORLD)
    return P, J


_DAMPING_2X2 = 1e-8 * np.eye(2)  # of J J^T in the IK's damped pseudo-inverse


def damped_ik(model: pin.Model, data: pin.Data, tip: int, target, q, joints, pull, iterations: int) -> np.ndarray:
    """Damped least-squares IK of frame ``tip`` to ``target`` (tx, tz) [m] in the model's own frame, from q
    (nv,) on the joints ``joints`` (indices into q), the others kept; returns q [rad].

    Each iteration: q += -J^+ e + (I - J^+ J) u, with J^+ = J^T (J J^T + 1e-8 I)^-1, e the (x, z) error
    and u the null-space pull of the positions ``pull`` among the joints back to 0 (gain 0.1). The 2x2
    solve is Cramer's rule in scalars: a planned motion runs 5000 of these, and NumPy's per-call
    overhead was most of their time.
    """
    tx, tz = target
    q = np.array(q, dtype=float)
    joints, pull = list(joints), list(pull)
    n = len(joints)
    for _ in range(iterations):
        J = pin.computeFrameJacobian(model, data, q, tip, WORLD)
        p = data.oMf[tip].translation  # computeFrameJacobian has placed the frame at q
        ex, ez = p[0] - tx, p[2] - tz
        if ex * ex + ez * ez < 1e-20:
            break
        J = J[0:3:2, joints]  # rows x, z
        upright = np.zeros(n)
        upright[pull] = -0.1 * q[joints][pull]
        A = J @ J.T + _DAMPING_2X2
        b = J @ upright
        b0, b1 = ex + b[0], ez + b[1]
        det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
        y = np.array([A[1, 1] * b0 - A[0, 1] * b1, A[0, 0] * b1 - A[1, 0] * b0]) / det
        q[joints] += upright - J.T @ y
    return q


def ik_path(model: pin.Model, data: pin.Data, tip: int, base: pin.SE3, targets, q0, joints, pull, iterations: int):
    """Joint angles Q (K, nv) [rad] along the world (x, z) targets (K-1, 2) [m] of frame ``tip`` of a
    model placed at ``base``: ``damped_ik`` of each target from the previous answer, from q0."""
    Q, inverse = [np.array(q0, dtype=float)], base.inverse()
    for x, z in np.asarray(targets, dtype=float).reshape(-1, 2):
        target = inverse.act(np.array([x, 0.0, z]))[[0, 2]]
        Q.append(damped_ik(model, data, tip, target, Q[-1], joints, pull, iterations))
    return np.array(Q)
