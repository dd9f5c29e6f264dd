"""Plans at the full-rate optimum: the human assistance prediction (eq. 7, the same cost) re-solved over
full-rate controls by Crocoddyl's FDDP, warm-started from a primitives' solution or from a neighbour's
refined one (``Method(refine=True)``, ``pinsts solve --refine``).

The primitives restrict the controls to ``n_basis`` weights per channel: their optimum is the best plan
in that space, not the problem's (over 40 situations of the two experiments the primitives' optimum is
1.06-2.44 times FDDP's over the T full-rate controls, on the same cost; docs/results.md). The refinement starts where the primitives' solve ended, its controls and its rollout
as states, so FDDP begins on the right motion instead of from the posture-holding cold start; the
problem is ``refine.human.croco_problem``, built term by term from the pinsts ``OCP`` (its cost checked
equal to pinsts' to 1e-8, ``tests/test_crocoddyl_cost.py``).

Crocoddyl is optional (``pip install 'pinsts[refine]'``): this module imports it only when a refinement
runs, and says in one line what to install where it is missing (``require``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control import rollout
from ..errors import PinstsError
from ..ilqr import OCP, ILQRResult, Solver

INSTALL = "pip install 'pinsts[refine]'"


@dataclass(frozen=True)
class RefineSettings:
    """FDDP's settings: at most ``max_iter`` iterations; stop where the decrease its local model expects
    from a full step is below ``th_stop`` (absolute, Crocoddyl's rule ``|d1 + d2 / 2| < th_stop``)."""

    max_iter: int = 500
    th_stop: float = 1e-9


def available() -> bool:
    """Whether Crocoddyl can be imported (the optional dependency: imported here, where it is asked for)."""
    try:
        import crocoddyl  # noqa: F401
    except ImportError:
        return False
    return True


def require() -> None:
    """One line saying what to install where Crocoddyl is missing (a ``PinstsError``)."""
    if not available():
        raise PinstsError(f"refining a plan needs Crocoddyl, which is not installed: {INSTALL}")


def primitives_start(ocp: OCP, result: ILQRResult) -> np.ndarray:
    """Crocoddyl's controls u (T, nu) of a solution of ``ocp``: its applied controls less the control
    law's gravity feed-forward (``human.applied_to_croco``), the refinement's warm start."""
    from .human import applied_to_croco

    return applied_to_croco(ocp, result.X, result.U)


def refine_human(
    ocp: OCP, result: ILQRResult, u0: np.ndarray | None = None, settings: RefineSettings = RefineSettings()
) -> ILQRResult:
    """The human problem ``ocp`` re-solved over full-rate controls by FDDP from ``u0`` (T, nu) (Crocoddyl's
    controls: the torques beyond the gravity feed-forward, and the force), by default the primitives'
    solution ``result`` (``primitives_start``).

    Returns an ``ILQRResult``: the pinsts rollout X, U of FDDP's controls (its ``open_loop``), FDDP's
    iterations, status and wall time, its cost curve (``costs``: the same function as pinsts', to 1e-8),
    and pinsts' emulation cost of the final rollout; ``w`` stays the primitives' solution's.
    """
    require()
    from .human import croco_problem, solve_fddp

    u0 = primitives_start(ocp, result) if u0 is None else np.asarray(u0, dtype=float)
    problem = croco_problem(ocp)
    solver, trace, converged, wall = solve_fddp(problem, u0, maxiter=settings.max_iter, th_stop=settings.th_stop)
    u = np.array(solver.us)
    X, U = rollout(ocp.plant, ocp.law, ocp.plant.create_data(), ocp.x0, u)
    final = Solver(ocp).evaluate_rollout(result.w, X, U)
    iterations = len(trace.costs) - 1
    status = "converged" if converged else ("max_iterations" if iterations >= settings.max_iter else "stalled")
    return ILQRResult(
        w=result.w, X=X, U=U, iterations=iterations, converged=bool(converged), status=status, time_s=wall,
        cost=final.cost, costs=np.array(trace.costs), total_cost=final.total, open_loop=u,
    )


def neighbour_start(ocp: OCP, neighbour, u_demo: np.ndarray, agent) -> np.ndarray:
    """The refinement's warm start from a neighbour's refined solution: its full-rate controls u_demo
    (T, nu) (Crocoddyl's, on its own problem ``neighbour.problem``) as they are for its own body, else
    corrected for ``agent`` along the motion they make, as the primitives' warm start is
    (``tasks.human.retarget``, here at full rate): ``u + (tau_agent - tau_demo)`` on the torque channels,
    ``tau = M a + C v - J^T F`` (``tasks.human.inertial_torques``)."""
    from ..tasks.human import inertial_torques, same_body

    u = np.array(u_demo, dtype=float)
    if same_body(neighbour.demo.situation, agent):
        return u
    demo_ocp = neighbour.problem
    X, U = rollout(demo_ocp.plant, demo_ocp.law, demo_ocp.plant.create_data(), demo_ocp.x0, u)
    layout, dt = demo_ocp.plant.layout, demo_ocp.plant.dt
    Q, F = X[:, layout.human_q], U[:, layout.force]
    u[:, layout.human_tau] += inertial_torques(agent, Q, dt, F) - inertial_torques(neighbour.body, Q, dt, F)
    return u
