"""The pinsts plant expressed in Crocoddyl: the refinement's dynamics, the cross-checks and the FDDP
benchmark.

Crocoddyl is an optional dependency (``pinsts[refine]``): only ``pinsts.refine`` imports this module,
when a refinement runs.

Dynamics, the same as ``pinsts.dynamics`` (docs/design.md, Conventions)
----------------------------------------------------------
Crocoddyl's ``DifferentialActionModelFreeFwdDynamics`` takes no external force. As its maintainers
advise (loco-3d/crocoddyl issue 1416), the hand force enters through a custom actuation model whose
generalised torque already contains it::

    u   = [tau (nv), F = (Fx, Fz)]                         (nu = nv + 2)       [N m, N]
    tau_eff(x, u) = tau - b v + sum_p sign_p J_p^T F       (J_p: x, z rows of the world-aligned
                                                            Jacobian of force point p)

``DifferentialActionModelFreeFwdDynamics`` then computes ``a = ABA(q, v, tau_eff)`` and, in calcDiff,
``Fx = [ddq_dq, ddq_dv] + Minv dtau_dx`` and ``Fu = Minv dtau_du``, so the actuation must provide the
exact derivatives::

    dtau_dq = d(sum_p sign_p J_p^T F)/dq    (the kinematic Hessian contracted with F,
                                             ``pinsts.dynamics.force_torque_derivative``)
    dtau_dv = -diag(b)
    dtau_du = [I_nv, sum_p sign_p J_p^T]

Passive damping sits in the actuation too (Pinocchio's ABA has no damping). Because the world-force
term is inside ``dtau_dq``, Crocoddyl's derivatives are right without any correction of Pinocchio's
``ddq_dq`` (the pitfall of docs/design.md concerns ``fext`` only; here the force is a torque).

``IntegratedActionModelEuler`` is semi-implicit, as ours: ``dx = [v dt + a dt^2, a dt]``, then
``x+ = x (+) dx``, i.e. ``v+ = v + dt a`` and ``q+ = q (+) dt v+`` (for our revolute joints,
``nq = nv`` and ``(+)`` is plain addition). Its running cost is ``dt * l(x, u)``; the terminal cost is
not scaled. ``tests/test_crocoddyl_crosscheck.py`` checks the states to 1e-8 and ``Fx, Fu`` against
``trajectory_derivatives``' ``A, B``.

Python actuation API (crocoddyl 3.2.1)
--------------------------------------
Subclass ``crocoddyl.ActuationModelAbstract``, call ``ActuationModelAbstract.__init__(self, state, nu)``,
and override ``calc(data, x, u)`` (write into ``data.tau`` in place), ``calcDiff(data, x, u)`` (write
into ``data.dtau_dx`` (nv, nx) and ``data.dtau_du`` (nv, nu) in place) and ``commands(data, x, tau)``
(the abstract one is pure virtual). ``createData`` can be overridden with a subclass of
``crocoddyl.ActuationDataAbstract`` that carries our own ``pin.Data``: Crocoddyl's C++ calls the
Python override, so each node gets its own kinematics buffer. The terminal node calls ``calc(data, x)``
without ``u``, hence the ``u=None`` default. ``calc`` keeps the force-point Jacobians in the data
for the ``calcDiff`` that follows at the same x. The Python callbacks dominate Crocoddyl's time on
this plant (``bench_crocoddyl_dynamics.py``: about 4x the same problem with the C++
``ActuationModelFull``).

The human problem in FDDP
------------------------
``pinsts.refine.human`` builds it on this plant, term by term from a pinsts ``OCP``: full-rate controls
(``T`` control vectors, no primitives), each pinsts residual a ``crocoddyl.CostModelResidual`` with the
weight that makes both solvers minimise the same function (``2 w / dt`` on a running node, ``2 w`` on
the terminal one: Crocoddyl's activations carry a factor 1/2 and its running costs a ``dt``).
"""

from __future__ import annotations

import crocoddyl
import numpy as np

from ..dynamics import Plant, effective_torque, force_jacobians, force_torque_derivative
from ..kinematics import PLANAR


class ActuationDataForce(crocoddyl.ActuationDataAbstract):
    """Crocoddyl's actuation data plus a Pinocchio data for the force points' kinematics."""

    def __init__(self, model: ActuationModelForce):
        crocoddyl.ActuationDataAbstract.__init__(self, model)
        self.pinocchio = model.plant.create_data()
        self.x = None  # the state of the last calc, and its force-point Jacobians (P, 6, nv)
        self.J = None


class ActuationModelForce(crocoddyl.ActuationModelAbstract):
    """``tau_eff = u[:nv] - b v + sum_p sign_p J_p^T u[nv:]`` (nv,) and its exact derivatives.

    Parameters
    ----------
    state : crocoddyl.StateMultibody of ``plant.model``
    plant : pinsts Plant (force points, their signs, damping ``b`` (nv,))
    """

    def __init__(self, state: crocoddyl.StateMultibody, plant: Plant):
        crocoddyl.ActuationModelAbstract.__init__(self, state, plant.nu)
        self.plant = plant
        self.nv = plant.nv
        self.signs = plant.signs

    def createData(self) -> ActuationDataForce:
        return ActuationDataForce(self)

    def calc(self, data: ActuationDataForce, x: np.ndarray, u: np.ndarray | None = None) -> None:
        if u is None:  # terminal node: no actuation
            return
        nv = self.nv
        data.x, data.J = x.copy(), force_jacobians(self.plant, data.pinocchio, x[:nv])
        data.tau[:] = effective_torque(self.plant, x[:nv], x[nv:], u, data.J)

    def calcDiff(self, data: ActuationDataForce, x: np.ndarray, u: np.ndarray | None = None) -> None:
        if u is None:
            return
        nv = self.nv
        if data.x is None or not np.array_equal(data.x, x):  # calcDiff without calc at this x
            data.x, data.J = x.copy(), force_jacobians(self.plant, data.pinocchio, x[:nv])
        J = data.J
        data.dtau_dx[:, :nv] = force_torque_derivative(J, self.signs[:, None] * u[None, nv:])
        data.dtau_dx[:, nv:] = -np.diag(self.plant.damping)
        data.dtau_du[:, :nv] = np.eye(nv)
        data.dtau_du[:, nv:] = np.einsum("p,pcj->jc", self.signs, J[:, PLANAR])

    def commands(self, data: ActuationDataForce, x: np.ndarray, tau: np.ndarray) -> None:
        """Controls producing ``tau`` with zero force: ``u = [tau + b v, 0]``."""
        nv = self.nv
        data.u[:nv] = tau + self.plant.damping * x[nv:]
        data.u[nv:] = 0.0


def action_models(
    plant: Plant,
    running_costs: crocoddyl.CostModelSum | None = None,
    terminal_costs: crocoddyl.CostModelSum | None = None,
):
    """Running and terminal ``IntegratedActionModelEuler`` (step ``plant.dt``) of the plant.

    Empty cost sums when none are given (the costs come in phase 2). Returns (state, actuation,
    running, terminal).
    """
    state = crocoddyl.StateMultibody(plant.model)
    actuation = ActuationModelForce(state, plant)
    if running_costs is None:
        running_costs = crocoddyl.CostModelSum(state, actuation.nu)
    if terminal_costs is None:
        terminal_costs = crocoddyl.CostModelSum(state, actuation.nu)
    running = crocoddyl.IntegratedActionModelEuler(
        free_fwd_dynamics(state, actuation, running_costs), plant.dt
    )
    terminal = crocoddyl.IntegratedActionModelEuler(free_fwd_dynamics(state, actuation, terminal_costs), 0.0)
    return state, actuation, running, terminal


def free_fwd_dynamics(state, actuation, costs) -> crocoddyl.DifferentialActionModelFreeFwdDynamics:
    """``DifferentialActionModelFreeFwdDynamics`` forced onto its armature path (armature = 0).

    With crocoddyl 3.2.1 and pin 4.1.0 (cmeel wheels), the default path, ``pinocchio::aba`` as
    instantiated inside libcrocoddyl, returns the acceleration WITHOUT gravity (exactly
    ``aba`` of the model with ``gravity = 0``), while its calcDiff (``computeABADerivatives``) does
    include it. Setting ``armature`` (even to zeros) switches calc to ``computeAllTerms`` + Cholesky,
    which is right to ~1e-12 and also fills ``com[0]`` and ``Jcom`` for a CoM residual.
    ``tests/test_crocoddyl_crosscheck.py`` keeps a canary on the default path.
    """
    dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, costs)
    dam.armature = np.zeros(state.nv)
    return dam


def shooting_problem(plant: Plant, x0: np.ndarray, T: int, running_costs=None, terminal_costs=None):
    """``crocoddyl.ShootingProblem(x0, [running] * T, terminal)``.

    The cmeel wheel of crocoddyl 3.2.1 is built without multithreading, so the problem runs
    single-threaded (setting ``nthreads`` only prints a warning).
    """
    _, _, running, terminal = action_models(plant, running_costs, terminal_costs)
    problem = crocoddyl.ShootingProblem(np.asarray(x0, dtype=float), [running] * T, terminal)
    return problem


def croco_rollout(problem: crocoddyl.ShootingProblem, U: np.ndarray) -> np.ndarray:
    """States X (T+1, nx) of Crocoddyl's ``problem.rollout`` under controls U (T, nu)."""
    return np.array(problem.rollout([np.asarray(u, dtype=float) for u in U]))


def croco_derivatives(problem: crocoddyl.ShootingProblem, X: np.ndarray, U: np.ndarray):
    """``problem.calc`` + ``problem.calcDiff`` at (X, U); returns Fx (T, nx, nx), Fu (T, nx, nu)."""
    xs = [np.asarray(x, dtype=float) for x in X]
    us = [np.asarray(u, dtype=float) for u in U]
    problem.calc(xs, us)
    problem.calcDiff(xs, us)
    Fx = np.array([d.Fx for d in problem.runningDatas])
    Fu = np.array([d.Fu for d in problem.runningDatas])
    return Fx, Fu


def com_bounds_for_crocoddyl(model, lb: float, ub: float) -> tuple[float, float, float]:
    """Map bounds on the whole-body CoM x [m] (root link included, as pinsts) to bounds on Pinocchio's
    moving-body CoM x (what ``ResidualModelCoMPosition`` sees), with the weight scale to apply.

    Returns (lb_moving, ub_moving, weight_scale).
    """
    root = model.inertias[0]
    m_mov = sum(model.inertias[j].mass for j in range(1, model.njoints))
    m_tot = m_mov + root.mass
    offset = root.mass * root.lever[0]
    return (lb * m_tot - offset) / m_mov, (ub * m_tot - offset) / m_mov, (m_mov / m_tot) ** 2
