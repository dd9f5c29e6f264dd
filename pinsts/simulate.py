"""A plan executed against a person who differs from its prediction: open-loop, or with receding-horizon
replanning of the robot controller (issue 36).

The world is the robot problem's own coupled plant (``models.coupled_plant``: the paper's penalty
coupling, the interaction force F' a control of the robot), with the real body in it, stepped by the
plant's integrator (``dynamics.step``)::

    x = [q_H, q_R, v_H, v_R],   u = [tau_H, tau_R, F']

Who decides what:

- the **person** (``Person``) applies its own feedback law, the prediction's: the posture-holding part
  ``g_H(q_H)`` (the gravity torque of its control law, ``tasks.human``: ``tau = g(q) + Psi w*``, computed
  on the predicted body: the person's law is what the prediction found, the body may differ) plus its
  predicted primitive torques ``(Psi w*)_t``, both as perturbed::

      tau_H,t = s * (g_pred(q_H,t) + [t >= n_d] (Psi w*)_{t - n_d})

  with ``s`` the per-joint strength (1 - FRACTION at a weaker joint) and ``n_d`` the delay in steps
  (before it the person holds still: its posture-holding law only);
- the **robot** (``Controller``) applies its plan's open-loop controls (its torques and F') and its
  control law (gravity, the force compensation, the Cartesian spring-damper on the hand:
  ``control.ControlLaw``, the robot problem's law on the robot's joints) at the measured state;
- the **world** (``World``) adds a push, a horizontal force on the trunk's centre of mass, as its
  generalised torque ``J_com^T F`` on the person's joints, and steps the real coupled plant.

Execution: ``open-loop`` keeps the plan's controller; ``replan`` re-solves the robot problem every
``Replanning.every`` steps from the measured state of both agents over the remaining knots
(``tail_problem``), warm-started from the previous plan shifted in time, with a fixed iteration budget,
whenever the measured state has left the current plan's predicted one (``Replanning.threshold``).

The coupling is a ``Coupling`` (``PENALTY``): the plant the world steps, the state it starts from and the
slots of u each agent owns. The closed chain (``contact.ChainPlant``) would be a second one
(docs/design.md, "Closed-loop execution").
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import pinocchio as pin

from .control import ControlLaw
from .cost import Cost
from .dynamics import Plant
from .errors import PinstsError
from .ilqr import OCP, Settings, Solver
from .models import Agent, coupled_plant
from .outcome import STILL, UPRIGHT_DEG, Outcome, assess, finite
from .plan import Plan, _agent_ranges
from .primitives import basis, project
from .solution import Solution
from .tasks.costs import ControlRegularisation, FrameTracking

JOINTS = ("ankle", "knee", "hip")  # the joints a ``JOINT-weaker`` perturbation names
PUSH_START_S = 0.6  # the push starts at this time [s]
PUSH_DURATION_S = 0.2  # and lasts this long [s]
DELAY_MAX_S = 0.5  # the longest delay [s]: a quarter of the 2 s motion (the 0.1-0.3 s, and more)
MASS_RANGE = (0.8, 1.2)  # the real body's mass over the predicted one (the issue's +-10%, and more)
PUSH_MAX_N = 300.0  # the largest push [N]: about 40% of an 80 kg body's weight
EXECUTIONS = ("open-loop", "replan")
SHIFTS = ("correction", "refit")
TRUNK_JOINT = "hip"  # the joint whose body is the trunk (its inertia's lever is the trunk's CoM)


@dataclass(frozen=True)
class Perturbation:
    """How the simulated person differs from its prediction (module docstring); the defaults change nothing.

    Attributes
    ----------
    weaker : (3,) fraction of torque lost at ankle, knee, hip, each in [0, 1)
    delay : the person holds still this long before its predicted motion starts [s], in [0, DELAY_MAX_S]
    mass : the real body's mass over the predicted one, in MASS_RANGE (segments scaled alike, same height)
    push : horizontal force on the trunk's CoM from PUSH_START_S for PUSH_DURATION_S [N], positive
        backwards (world -x: the person faces +x), |push| <= PUSH_MAX_N
    """

    weaker: tuple[float, float, float] = (0.0, 0.0, 0.0)
    delay: float = 0.0
    mass: float = 1.0
    push: float = 0.0

    def __post_init__(self):
        weaker = tuple(float(f) for f in self.weaker)
        if len(weaker) != 3 or not all(np.isfinite(f) and 0 <= f < 1 for f in weaker):
            raise PinstsError(f"a weaker joint's FRACTION must be within [0, 1), got {self.weaker!r}")
        object.__setattr__(self, "weaker", weaker)
        if not (np.isfinite(self.delay) and 0 <= self.delay <= DELAY_MAX_S):
            raise PinstsError(f"delay must be within [0, {DELAY_MAX_S:g}] s, got {self.delay!r}")
        lo, hi = MASS_RANGE
        if not (np.isfinite(self.mass) and lo <= self.mass <= hi):
            raise PinstsError(f"mass (the real body's over the predicted one) must be within [{lo:g}, {hi:g}], got {self.mass!r}")
        if not (np.isfinite(self.push) and abs(self.push) <= PUSH_MAX_N):
            raise PinstsError(f"push must be within [-{PUSH_MAX_N:g}, {PUSH_MAX_N:g}] N, got {self.push!r}")

    @property
    def strength(self) -> np.ndarray:
        """(5,) the factor on each of the person's joint torques: 1 - FRACTION on ankle, knee, hip."""
        return np.r_[1.0 - np.array(self.weaker), 1.0, 1.0]

    def delay_steps(self, dt: float) -> int:
        """The delay in whole control steps of ``dt`` [s] (rounded)."""
        return int(round(self.delay / dt))

    def push_force(self, t: float) -> np.ndarray:
        """The push (Fx, Fz) [N] in the world at time t [s] (a step acts from its start time t)."""
        on = PUSH_START_S - 1e-9 <= t < PUSH_START_S + PUSH_DURATION_S - 1e-9
        return np.array([-self.push if on else 0.0, 0.0])

    def named(self) -> dict:
        """The perturbations that change something, by their command-line names (NAME: VALUE)."""
        out = {f"{j}-weaker": f for j, f in zip(JOINTS, self.weaker) if f}
        if self.delay:
            out["delay"] = self.delay
        if self.mass != 1.0:
            out["mass"] = self.mass
        if self.push:
            out["push"] = self.push
        return out


def _value(name: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise PinstsError(f"perturbation {name}: not a number: {text!r}") from None
    if not np.isfinite(value):
        raise PinstsError(f"perturbation {name}: not a finite number: {text!r}")
    return value


def parse_perturbations(texts) -> Perturbation:
    """``NAME=VALUE`` texts (``ankle-weaker``, ``knee-weaker``, ``hip-weaker``, ``delay``, ``mass``,
    ``push``; each at most once) as one ``Perturbation``; a bad one -> PinstsError (one line)."""
    weaker, kw, seen = [0.0, 0.0, 0.0], {}, set()
    names = [f"{j}-weaker" for j in JOINTS] + ["delay", "mass", "push"]
    for text in texts:
        name, sep, value = str(text).partition("=")
        name = name.strip()
        if not sep or name not in names:
            raise PinstsError(f"a perturbation is NAME=VALUE with NAME one of {', '.join(names)}; got {text!r}")
        if name in seen:
            raise PinstsError(f"perturbation {name} given twice")
        seen.add(name)
        v = _value(name, value)
        if name.endswith("-weaker"):
            if not 0 <= v < 1:
                raise PinstsError(f"perturbation {name}: FRACTION must be within [0, 1), got {value.strip()!r}")
            weaker[JOINTS.index(name.removesuffix("-weaker"))] = v
        else:
            kw[name] = v
    return Perturbation(tuple(weaker), **kw)


# --- the coupling: what the world steps ------------------------------------------------------------


@dataclass(frozen=True)
class Coupling:
    """How the world holds the two agents together: the plant it steps (from the real human and the
    robot), and the slots of the controls u the person and the robot own. ``PENALTY`` is the paper's
    (``models.coupled_plant``); a closed chain (``contact.ChainPlant``) would build its plant from the
    two agents and own no force slot (the force is the constraint's)."""

    name: str

    def plant(self, h: Agent, r: Agent, dt: float) -> Plant:
        if self.name != "penalty":
            raise PinstsError(f"closed-loop execution runs on the penalty coupling only, not {self.name!r}")
        return coupled_plant(h, r, dt)


PENALTY = Coupling("penalty")


# --- the person --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Person:
    """The simulated person's feedback law (module docstring).

    Attributes
    ----------
    predicted : the body of the prediction (its law's gravity torque is computed on it)
    real : the body the world moves (the predicted one with the mass perturbation)
    tau_plan : (T, 5) the predicted primitive torques (Psi w*) [N m], the robot problem's u0 human part
    perturbation : how the person differs
    dt : the step [s]
    """

    predicted: Agent
    real: Agent
    tau_plan: np.ndarray
    perturbation: Perturbation
    dt: float

    def torque(self, data: pin.Data, t: int, q_H: np.ndarray) -> np.ndarray:
        """tau_H (5,) [N m] at step t and joint angles q_H (5,) [rad]; ``data`` the predicted body's."""
        tau = pin.computeGeneralizedGravity(self.predicted.model, data, q_H).copy()  # posture holding
        k = t - self.perturbation.delay_steps(self.dt)
        if k >= 0:
            tau += self.tau_plan[k]
        return self.perturbation.strength * tau


def real_body(scene, mass: float, height: float, perturbation: Perturbation) -> Agent:
    """The person's real body: the anthropometry at ``mass * perturbation.mass`` [kg], same height."""
    return scene.human(mass * perturbation.mass, height)


# --- the robot's controller ----------------------------------------------------------------------


def robot_law(ocp: OCP) -> ControlLaw:
    """The robot problem's control law on the robot's joints only (the person's gravity torque is the
    person's own, ``Person``)."""
    gravity = np.zeros(ocp.plant.nv)
    gravity[ocp.plant.layout.robot_q] = 1.0
    return replace(ocp.law, gravity=gravity)


@dataclass(frozen=True, eq=False)
class Controller:
    """The robot executing one plan: a robot problem ``ocp`` starting at knot ``t0`` of the motion and its
    weights w; ``X`` (T'+1, nx) its predicted states (the solve's rollout)."""

    ocp: OCP
    w: np.ndarray
    t0: int
    X: np.ndarray

    @property
    def open_loop(self) -> np.ndarray:
        """The plan's open-loop controls (T', nu) (the human channels: its model of the person)."""
        return self.ocp.weights_to_controls(self.w)

    def controls(self, data: pin.Data, law: ControlLaw, t: int, x: np.ndarray, U_open: np.ndarray) -> np.ndarray:
        """The robot's controls u (nu,) at step t (of the motion) and measured state x: its torques and
        F' (the person's slots zero). ``U_open``: ``open_loop``, computed once per plan."""
        u = U_open[t - self.t0].copy()
        u[self.ocp.plant.layout.human_tau] = 0.0
        law.apply(self.ocp.plant, data, x, u)
        return u


# --- replanning --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Replanning:
    """Receding-horizon replanning of the robot problem (docs/design.md, "Closed-loop execution").

    Attributes
    ----------
    every : steps between replannings (k) [steps of dt]
    budget : Gauss-Newton iterations per replanning (a fixed small budget)
    min_steps : no replanning over fewer remaining steps than this
    threshold : replan only where the measured state is farther than this from the plan's predicted
        state at that knot (max norm, [rad, rad/s]), or where the last replanning's budget ran out
        before it converged; a world that follows its plan is never replanned
    goal : the factor on the weights of the goal terms (``GOAL_TERMS``: the person upright and still at
        T) in the replanned problem: the plan's weights trade the goal against the force's effort for
        a person who follows its prediction, and from a state off the prediction they let the person
        end 10-30 deg from vertical (docs/design.md)
    estimate : add to the replanned problem's model of the person the torque offset it missed at the
        last step (``residual_torque``: offset-free MPC's disturbance estimate), fading over the tail
        as ``exp(-(t - t0) / hold_s)`` (``hold_s`` [s]: a push ends, a weakness is estimated again
        at the next replanning)
    shift : how the previous plan is shifted in time onto the tail: ``"correction"`` (its controls over
        the tail are the tail problem's open-loop part, the new weights correct them: zero weights are
        the previous plan exactly) or ``"refit"`` (the plan's own open-loop part, and the previous
        decision controls' tail fitted on the tail's basis by least squares: the fit's residual is lost)
    n_basis : RBFs per channel over the full horizon; a tail of T' steps gets ceil(n_basis T'/T),
        at least 3 (the same temporal resolution)
    """

    every: int = 1
    budget: int = 1
    min_steps: int = 2
    threshold: float = 1e-6
    n_basis: int = 8
    goal: float = 1000.0
    estimate: bool = True
    hold_s: float = 0.2
    shift: str = "correction"

    def __post_init__(self):
        if self.shift not in SHIFTS:
            raise PinstsError(f"replanning shift must be one of {', '.join(SHIFTS)}, got {self.shift!r}")
        if not (np.isfinite(self.hold_s) and self.hold_s > 0):
            raise PinstsError(f"replanning hold_s must be a positive number, got {self.hold_s!r}")
        if not (np.isfinite(self.goal) and self.goal > 0):
            raise PinstsError(f"replanning goal must be a positive number, got {self.goal!r}")
        for name in ("every", "budget", "min_steps", "n_basis"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise PinstsError(f"replanning {name} must be a whole number of at least 1, got {value!r}")
        if not (np.isfinite(self.threshold) and self.threshold >= 0):
            raise PinstsError(f"replanning threshold must be a non-negative number, got {self.threshold!r}")

    def tail_basis(self, T: int, T_tail: int) -> int:
        return max(3, int(np.ceil(self.n_basis * T_tail / T)))


def _tail_term(term, t0: int):
    """A cost term of the robot problem over the knots t0..T: its time-indexed targets sliced."""
    if isinstance(term, FrameTracking) and term.target is not None:
        return replace(term, target=term.target[t0:])
    if isinstance(term, ControlRegularisation) and term.reference is not None:
        return replace(term, reference=term.reference[t0:])
    return term  # the others hold no time-indexed array: terminal, or running over every knot


GOAL_TERMS = ("upright", "still")  # the robot problem's terms on the person's final posture and speed


def tail_problem(full: OCP, t0: int, x0: np.ndarray, U_open: np.ndarray, n_basis: int, kind: str = "rbf",
                 goal: float = 1.0) -> OCP:
    """The robot problem ``full`` (T steps, the plan's) from the measured state x0 (nx,) at knot t0 over
    the remaining T - t0 steps: its cost's time-indexed targets sliced (the planned hand path, F*), its
    law and plant the same, ``n_basis`` basis functions of ``kind`` per channel over the tail, and the
    open-loop part ``U_open`` (T - t0, nu): the previous plan's controls over these steps, so that zero
    weights are the previous solution shifted in time (the new weights correct it). ``goal``: the factor
    on the weights of ``GOAL_TERMS`` (``Replanning.goal``)."""
    T_tail = full.T - t0
    if not 1 <= T_tail <= full.T or U_open.shape != (T_tail, full.plant.nu):
        raise PinstsError(f"a tail problem needs 0 <= t0 < T and U_open ({T_tail}, {full.plant.nu}), got t0={t0}, {U_open.shape}")
    items = tuple(
        (name, _tail_term(term, t0), weight * goal if name in GOAL_TERMS else weight)
        for name, term, weight in full.cost.items
    )
    return OCP(
        plant=full.plant, x0=np.array(x0, dtype=float), Phi=basis(kind, T_tail, n_basis), channels=full.channels,
        cost=Cost(items, full.cost.dt), u0=np.array(U_open, dtype=float), law=full.law,
    )


@dataclass(frozen=True)
class Replan:
    """One replanning: at knot ``knot``, ``iterations`` in ``time_s`` [s] (problem built and solved),
    the tail's cost before and after, its status, the state's deviation from the plan that set it off."""

    knot: int
    iterations: int
    time_s: float
    cost_before: float
    cost_after: float
    status: str
    deviation: float


def residual_torque(plant: Plant, data: pin.Data, x: np.ndarray, u_model: np.ndarray, x_next: np.ndarray) -> np.ndarray:
    """The person's torque (nh,) [N m] the robot's model missed over one step: from the state x (nx,),
    the model's controls u_model (nu,) (its law applied) and the measured next state x_next,
    ``M_H(q) (v_measured - v_model) / dt`` on the person's joints (the semi-implicit Euler step's
    ``v+ = v + dt M^-1 tau``; the two chains' mass matrix is block-diagonal)."""
    nv, human = plant.nv, plant.layout.human_q
    v_model = plant.step(data, x, u_model)[nv:]
    M = pin.crba(plant.model, data, x[:nv])
    M = np.triu(M) + np.triu(M, 1).T
    return M[human, human] @ (x_next[nv:] - v_model)[human] / plant.dt


def replan(controller: Controller, full: OCP, t0: int, x: np.ndarray, settings: Replanning,
           kind: str = "rbf", offset: np.ndarray | None = None) -> tuple[Controller, Replan]:
    """The robot problem re-solved from the measured state x at knot t0 (``tail_problem``), from the
    current plan shifted in time (``Replanning.shift``), ``settings.budget`` iterations at most; ``offset``
    (nh,) [N m]: the person's torque the current plan's model missed, added to its model over the
    tail (``Replanning.estimate``)."""
    start = time.perf_counter()
    U_open = controller.open_loop[t0 - controller.t0:].copy()
    if offset is not None:
        fade = np.exp(-np.arange(full.T - t0) * full.plant.dt / settings.hold_s)
        U_open[:, full.plant.layout.human_tau] += fade[:, None] * offset
    channels, decision = list(full.channels), None
    if settings.shift == "refit":  # the plan's own fixed part; the decision's tail fitted on the new basis
        decision = U_open[:, channels] - full.u0[t0:, channels]
        U_open[:, channels] = full.u0[t0:, channels]
    ocp = tail_problem(full, t0, x, U_open, settings.tail_basis(full.T, full.T - t0), kind, settings.goal)
    w0 = np.zeros(ocp.nw) if decision is None else project(ocp.Phi, decision)
    solver = Solver(ocp, None, Settings(max_iter=settings.budget))
    result = solver.solve(w0)
    elapsed = time.perf_counter() - start
    deviation = float(np.max(np.abs(x - controller.X[t0 - controller.t0])))
    record = Replan(t0, result.iterations, elapsed, float(result.costs[0]), result.cost, result.status, deviation)
    if not (finite(result) and np.isfinite(result.cost)):  # a replanning that diverged: the plan is kept
        return controller, replace(record, status="diverged: kept the previous plan")
    return Controller(ocp, result.w, t0, result.X), record


# --- the world and the execution ---------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class World:
    """The real coupled plant and the person in it (module docstring)."""

    plant: Plant
    person: Person
    perturbation: Perturbation

    @property
    def trunk(self) -> tuple[int, np.ndarray]:
        """The trunk's joint in the plant and its CoM in that joint's frame (3,) [m]."""
        j = self.plant.model.getJointId(TRUNK_JOINT)
        return j, self.plant.model.inertias[j].lever.copy()

    def push_torque(self, data: pin.Data, q: np.ndarray, F: np.ndarray) -> np.ndarray:
        """The generalised torque (nv,) [N m] of the world force F (Fx, Fz) [N] on the trunk's CoM at q:
        ``J_com(q)^T F``, J_com the (x, z) rows of the point's world-aligned Jacobian."""
        return trunk_com_jacobian(self, data, q).T @ F

    def step(self, data: pin.Data, t: int, x: np.ndarray, u_robot: np.ndarray, person_data: pin.Data):
        """x+ (nx,) and the applied controls u (nu,) from the robot's controls u_robot (the person's slots
        zero) at step t: the person's torque in its slots, the push's generalised torque added to them."""
        plant, nv = self.plant, self.plant.nv
        u = u_robot.copy()
        human = plant.layout.human_tau
        u[human] = self.person.torque(person_data, t, x[plant.layout.human_q])
        F = self.perturbation.push_force(t * plant.dt)
        driven = u.copy()
        if F.any():
            driven[:nv] += self.push_torque(data, x[:nv], F)
        return plant.step(data, x, driven), u


def trunk_com_jacobian(world: World, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """(2, nv) the (x, z) rows of the world-aligned Jacobian of the trunk's CoM at q."""
    j, lever = world.trunk
    model = world.plant.model
    pin.computeJointJacobians(model, data, q)
    J = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.WORLD)  # of the body's point at the world origin
    p = data.oMi[j].act(lever)
    Jp = J[:3] - pin.skew(p) @ J[3:]  # v_p = v_o + omega x p
    return Jp[[0, 2]]


def make_world(p: Plan, perturbation: Perturbation, coupling: Coupling = PENALTY) -> World:
    """The world of plan ``p`` with its person perturbed."""
    rocp = p.robot_ocp
    predicted = p.scene.human(p.situation.mass, p.situation.height)
    real = real_body(p.scene, p.situation.mass, p.situation.height, perturbation)
    plant = coupling.plant(real, p.scene.robot(), rocp.plant.dt)
    tau_plan = rocp.u0[:, rocp.plant.layout.human_tau].copy()
    return World(plant, Person(predicted, real, tau_plan, perturbation, rocp.plant.dt), perturbation)


@dataclass(frozen=True, eq=False)
class Execution:
    """A plan executed: the states X (T+1, nx) and applied controls U (T, nu) of the world (the person's
    torque in its slots, the push not in U), the perturbation, how it was executed and the replannings."""

    plan: Plan
    perturbation: Perturbation
    mode: str
    X: np.ndarray
    U: np.ndarray
    replans: tuple[Replan, ...] = ()
    replanning: Replanning | None = None
    world: World | None = field(default=None, repr=False)

    @property
    def outcome(self) -> Outcome:
        """The standing criteria (``outcome.assess``) on the executed state, with both agents' ranges."""
        plant = self.plan.robot_ocp.plant
        ranges = _agent_ranges(plant, self.X, "human_q", "person") + _agent_ranges(plant, self.X, "robot_q", "robot")
        executed = replace(self.plan.robot, X=self.X, U=self.U, converged=True)
        return assess(self.plan.human, executed, (), ranges)

    def summary(self) -> dict:
        """JSON-able: stands, why not, the final posture, the peak force and effort, the replannings."""
        out = self.outcome
        lay = self.plan.robot_ocp.plant.layout
        force = np.linalg.norm(self.U[:, lay.force], axis=1)
        times = [r.time_s for r in self.replans]
        return {
            "execute": self.mode,
            "perturbation": self.perturbation.named(),
            "stands": stands(out),
            "ok": out.ok,
            "reasons": list(out.reasons),
            "final": out.summary() | {"human_q_deg": np.degrees(self.X[-1, lay.human_q]).round(3).tolist()},
            "peak_force_N": float(force.max()),
            "peak_human_torque_N_m": np.abs(self.U[:, lay.human_tau]).max(axis=0).round(3).tolist(),
            "peak_robot_torque_N_m": np.abs(self.U[:, lay.robot_tau]).max(axis=0).round(3).tolist(),
            "replanning": None if self.replanning is None else asdict(self.replanning),
            "replans": [asdict(r) for r in self.replans],
            "replan_time_s": None if not times else {"median": float(np.median(times)), "max": float(np.max(times))},
        }

    def to_solution(self) -> Solution:
        """The simulation file: the plan's solution with the executed trajectories in its robot and
        executed-human fields, and in its meta ``simulation`` (docs/file-formats.md)."""
        s = self.plan.to_solution()
        lay = self.plan.robot_ocp.plant.layout
        summary = self.summary()
        meta = dict(s.meta)
        meta["plan"] = {"ok": meta["ok"], "reasons": meta["reasons"]}
        meta["ok"], meta["reasons"] = summary["ok"], summary["reasons"]
        meta["simulation"] = {
            **summary, "push": {"start_s": PUSH_START_S, "duration_s": PUSH_DURATION_S, "force_N": self.perturbation.push,
                                "point": "trunk CoM", "direction": "world -x for positive (backwards)"},
            "real_mass": self.plan.situation.mass * self.perturbation.mass,
        }
        json.dumps(meta)  # JSON-able before anything is written
        if not (np.all(np.isfinite(self.X)) and np.all(np.isfinite(self.U))):  # the world diverged
            meta["simulation"]["diverged"] = "the executed motion is not finite: no robot or executed arrays"
            none = dict.fromkeys(("robot_q", "robot_v", "robot_tau", "robot_force", "robot_base", "executed_human_q",
                                  "executed_human_v", "executed_human_tau"))
            return replace(s, meta=meta, **none)
        return replace(
            s, meta=meta,
            robot_q=self.X[:, lay.robot_q], robot_v=self.X[:, lay.robot_v], robot_tau=self.U[:, lay.robot_tau],
            robot_force=self.U[:, lay.force], executed_human_q=self.X[:, lay.human_q],
            executed_human_v=self.X[:, lay.human_v], executed_human_tau=self.U[:, lay.human_tau],
        )


def stands(out: Outcome) -> bool:
    """Whether the person ends standing: shank, thigh and trunk within ``outcome.UPRIGHT_DEG`` of
    vertical and every joint slower than ``outcome.STILL`` (the plan's standing criteria)."""
    segments, speed = out.segments_deg, out.max_joint_speed
    return bool(np.all(np.isfinite(segments)) and np.all(segments <= UPRIGHT_DEG) and speed < STILL)


def simulate(p: Plan, perturbation: Perturbation = Perturbation(), mode: str = "open-loop",
             replanning: Replanning = Replanning(), coupling: Coupling = PENALTY) -> Execution:
    """Execute plan ``p`` (with a robot) against the perturbed person, ``open-loop`` or ``replan``
    (module docstring)."""
    if mode not in EXECUTIONS:
        raise PinstsError(f"execute must be one of {', '.join(EXECUTIONS)}, got {mode!r}")
    if p.robot is None or p.robot_ocp is None:
        raise PinstsError("a simulation needs a plan with a robot")
    if p.robot_task.coupling != coupling.name:
        raise PinstsError(f"the plan's coupling is {p.robot_task.coupling!r}; closed-loop execution runs on {coupling.name!r}")
    world = make_world(p, perturbation, coupling)
    full = p.robot_ocp
    T, plant = full.T, world.plant
    law = robot_law(full)
    controller = Controller(full, p.robot.w, 0, p.robot.X)
    U_open = controller.open_loop
    data, rdata, hdata = plant.create_data(), full.plant.create_data(), world.person.predicted.model.createData()
    X, U = np.empty((T + 1, plant.nx)), np.empty((T, plant.nu))
    X[0] = full.x0
    replans, offset = [], None
    for t in range(T):
        x = X[t]
        if not np.all(np.isfinite(x)):
            X[t:], U[t:] = np.nan, np.nan
            break
        due = mode == "replan" and t > 0 and t % replanning.every == 0 and T - t >= replanning.min_steps
        unfinished = bool(replans) and replans[-1].status != "converged"  # the last budget did not suffice
        if due and (unfinished or np.max(np.abs(x - controller.X[t - controller.t0])) > replanning.threshold):
            controller, record = replan(controller, full, t, x, replanning, p.robot_task.basis,
                                        offset if replanning.estimate else None)
            replans.append(record)
            U_open = controller.open_loop
        u = controller.controls(rdata, law, t, x, U_open)
        X[t + 1], U[t] = world.step(data, t, x, u, hdata)
        if mode == "replan" and replanning.estimate:  # what the robot's model of the person missed
            u_model = U_open[t - controller.t0].copy()
            full.law.apply(full.plant, rdata, x, u_model)
            offset = residual_torque(full.plant, rdata, x, u_model, X[t + 1])
    return Execution(p, perturbation, mode, X, U, tuple(replans), replanning if mode == "replan" else None, world)
