"""Build your own optimal control problem from pinsts' cost terms and solve it with pinsts' iLQR.

Not the paper's sit-to-stand: a human alone, no robot and no hand force, rises from a half squat
(knee -60 deg, hip 60 deg) to upright in 1.2 s, with a weak knee. The problem is assembled by hand
from the pieces ``pinsts.tasks.human.human_problem`` uses:

- the dynamics: ``pinsts.models.human`` (the Table I URDF, damping in it) and ``human_plant``;
- the control primitives: 6 RBFs per torque channel (``pinsts.primitives.basis``), on top of the
  posture-holding gravity torque (``pinsts.control.ControlLaw(gravity=...)``);
- the cost (``pinsts.cost.Cost`` of terms from ``pinsts.tasks.costs``, each with its name and
  weight, as Crocoddyl's ``addCost(name, cost, weight)``): torque effort weighted by R, an upright
  and still final state, arms down, the joint ranges as hinge-squared penalties; no hand force (the
  two force channels are not decision channels, so they stay at zero);
- the solver: ``pinsts.ilqr.solve`` (batch Gauss-Newton over the CP weights), from the cold start
  (zero weights: hold the initial posture).

    python examples/04_custom_problem.py [--knee-weight 30]
"""

from __future__ import annotations

import argparse

import numpy as np

from pinsts.control import ControlLaw
from pinsts.cost import Cost
from pinsts.ilqr import OCP, Settings, solve
from pinsts.models import human, human_plant
from pinsts.primitives import basis
from pinsts.tasks.costs import BoxPenalty, ControlRegularisation, StateTarget


def squat_to_stand(knee_weight: float, T: int = 60, dt: float = 0.02) -> OCP:
    h = human(70.0, 1.70)
    plant = human_plant(h, dt)
    nv, nx = plant.nv, plant.nx  # 5 joints; u = 5 torques + the 2 force components
    q0 = np.radians([10.0, -60.0, 60.0, 0.0, 0.0])  # half squat, arms down
    R = np.array([1.0, knee_weight, 1.0, 1.0, 1.0])
    effort = np.concatenate([1e-4 * R, [1.0, 1.0]])  # [1/(N m)^2 s]; the force stays zero anyway
    S_up = np.zeros((3, nx))
    S_up[:, :3] = np.tril(np.ones((3, 3)))  # shank, thigh, trunk angles from vertical
    S_still = np.hstack([np.zeros((nv, nv)), np.eye(nv)])
    S_q = np.hstack([np.eye(nv), np.zeros((nv, nv))])
    cost = Cost(
        (  # (name, term, weight): running terms (effort, limits) are time integrals, scaled by dt
            ("effort", ControlRegularisation(), effort),
            ("upright", StateTarget(S_up, np.zeros(3)), 1e3),  # at the final knot
            ("arms_down", StateTarget(S_q[3:], np.zeros(2)), 1e2),
            ("still", StateTarget(S_still, np.zeros(nv)), 1e3),
            ("limits", BoxPenalty(S_q, h.model.lowerPositionLimit, h.model.upperPositionLimit), 1e4),
        ),
        dt,
    )
    return OCP(
        plant=plant,
        x0=np.concatenate([q0, np.zeros(nv)]),
        Phi=basis("rbf", T, 6),
        channels=tuple(range(nv)),  # the torques are decided; the force channels stay at u0 = 0
        cost=cost,
        law=ControlLaw(gravity=np.ones(nv)),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--knee-weight", type=float, default=30.0, help="R of the knee (1 = healthy)")
    args = parser.parse_args()
    ocp = squat_to_stand(args.knee_weight)
    result = solve(ocp, np.zeros(ocp.nw), settings=Settings(max_iter=300))
    q_end = np.degrees(result.X[-1, :5])
    tau = result.U[:, :5]
    print(f"{ocp.nw} CP weights, {result.iterations} iterations, {result.status}, cost {result.cost:.4g}")
    print(f"final joint angles [deg]: {np.round(q_end, 2).tolist()}")
    peak = np.round(np.abs(tau).max(axis=0), 1).tolist()
    print(f"peak |torque| per joint [N m] (ankle, knee, hip, shoulder, elbow): {peak}")
    assert result.converged, result.status
    assert np.all(np.abs(np.cumsum(q_end[:3])) < 2.0), "did not end upright"  # within 2 deg of vertical


if __name__ == "__main__":
    main()
