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

from . import core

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
    compiled : each pass in the compiled core (``pinsts.core``), else the Python loop, the reference
    """

    def __init__(self, model: pin.Model, data: pin.Data | None = None, compiled: bool = False):
        self.model = model
        self.data = model.createData() if data is None and model is not None else data
        self.compiled = compiled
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
        model, data, nv, K = self.model, self.data, self.model.nv, X.shape[0]
        if self.compiled:
            P, J = core.module().kinematics(model, data, X[:, :nv], [int(f) for f in frames])
            P, J = P.reshape(K, len(frames), 3), J.reshape(K, 6, len(frames), nv)
            Ps = {f: P[:, i].copy() for i, f in enumerate(frames)}
            return Kinematics(Ps, {f: J[:, :, i].copy() for i, f in enumerate(frames)}, self)
        P = {f: np.empty((K, 3)) for f in frames}
        J = {f: np.empty((K, 6, nv)) for f in frames}
        for t in range(K):
            pin.computeJointJacobians(model, data, X[t, :nv])
            for f in frames:
                P[f][t] = pin.updateFramePlacement(model, data, f).translation
                J[f][t] = pin.getFrameJacobian(model, data, f, WORLD)
        return Kinematics(P, J, self)
