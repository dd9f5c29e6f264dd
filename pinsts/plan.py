"""Plan an assisted sit-to-stand: the human assistance prediction (eq. 7), then the robot controller
(eq. 8), with one of the four methods of the paper (Section IV):

- ``std``: cold starts, emulation cost only;
- ``warm``: warm start from the nearest demonstration's CP weights (Section III-C); for the robot, its
  torque weights, with the force channels taken from this problem's own planned force F* (the
  neighbour's F' matched another human's F*, and would throw this human off its path);
- ``imitation``: cold start, cost plus ``lambda ||q - q_d||^2`` with ``q_d`` the nearest demonstration's
  projected joint angles (eq. 9, Section III-D); for the robot, moved onto this human's hand path
  (``tasks.robot.imitation_target``);
- ``combined``: both.

and one of ours beside them (not in the paper's Table II):

- ``robust``: ``combined`` raced against ``std``'s cold start on a second thread (``pinsts.race``), for
  each problem: the solve that converges in fewer iterations is kept, the other stopped; ``combined``'s
  solutions are first solved on without their imitation terms (``polish``), so that what it keeps is
  an optimum of the problem the user wrote down. The memory can then only shorten a solve.

Each method runs the whole pipeline: its own human solution feeds its own robot problem.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from functools import cached_property

import numpy as np
import pinocchio

from . import __version__
from .backend import Evaluation
from .cost import Cost
from .demonstration import Demonstration
from .errors import PinstsError
from .ilqr import OCP, ILQRResult, Settings, Solver, Start, solve
from .models import Agent
from .nearest import NearestNeighbour
from .neighbour import Neighbour, Neighbours
from .methods import ALL_METHODS, METHODS, ROBUST  # noqa: F401 (METHODS: plan.METHODS, as it was)
from .outcome import (
    RANGE_TOL_DEG,
    EffortViolation,
    Outcome,
    RangeViolation,
    assess,
    effort_violations,
    finite,
    range_violations,
)
from .primitives import basis, controls, project
from .race import race
from .refine import neighbour_start, refine_human
from .scene import Scene
from .situation import Situation
from .solution import Solution
from .tasks import human as human_task_module
from .tasks import robot as robot_task_module
from .tasks.costs import Imitation
from .tasks.human import HumanTask, human_problem
from .tasks.robot import RobotTask, robot_problem

REFINE_FROM = ("primitives", "neighbour")  # the refinement's warm starts (Method.refine_from)
# human imitation weight per unit of the neighbour's emulation cost [1/(rad^2 s)]: measured on 20 tests
# (Experiment 1 seed 2, Experiment 2 seeds 1 and 2), 0.1 ends within 0.1-0.8% of std's cost (median)
# where 0.2 ends 0.2-1.3% above it, in about as many iterations
KAPPA_HUMAN = 0.1
CANDIDATES = 12  # the neighbour is chosen among the predictor's 12 nearest demonstrations (Method)
PATIENCE = 40  # iterations a neighbour is given before the next is tried (Method)
ATTEMPTS = 3  # neighbours tried at most for the human problem (Method)
SCREEN = 6  # the cheapest warm starts ranked by their Gauss-Newton model's minimum (Method)
# robust: the human's combined solve hands over to the emulation cost alone at this predicted relative
# decrease (Method); measured on Experiment 1 seeds 4 and 6: 1e-5 (combined's own end) 12.8 and 13.8
# iterations in all, 1e-3 10.7 and 12.0, 1e-2 10.3 and 11.2, the same final costs
HANDOVER_TOL = 1e-2
ROBOT_POLISH_TOL = 1e-3  # robust: the robot's combined solve polished to this (Method)
LAMBDA_ROBOT = 1.0  # imitation weight of the robot problem [1/(rad^2 s)] (benchmarks/sweep_lambda.py)


@dataclass(frozen=True)
class Method:
    """How the demonstrations are used: ``warm`` start and/or ``imitation`` term (eq. 9).

    The human's imitation weight is ``lambda_H = kappa_human * c_d``, with ``c_d`` the neighbour's own
    emulation cost (ours: the paper keeps lambda "small as compared to other values in c", and c spans
    a factor of 10 over the disabilities; relative to it, the imitation pulls alike in every situation;
    the same as a constant lambda = kappa_human on the cost c / c_d). ``lambda_human`` given instead
    fixes it, the paper's constant. The robot's ``lambda_robot`` is a constant.

    The neighbour (ours; the paper takes the 1-NN): of the predictor's ``candidates`` nearest
    demonstrations (12; all of them for None), the one whose warm start costs least on this problem,
    one rollout each (``choose_neighbour``). ``candidates=1`` is the paper's 1-NN. Twelve of the shipped
    15 (measured over the four seeds of both experiments, human ``combined``, the worst seed's mean and
    99th percentile): all 15 9.3 and 39, 12 9.5 and 39, 10 9.5 and 39, 8 10.4 and 52, 6 12.0 and 62;
    each candidate less spares its retargeting and rollout, about 0.4 ms of a plan.

    A neighbour that has not brought the solve to convergence within ``patience`` iterations is given
    up for the next cheapest (ours: a stagnation test that switches instead of crawling), at most
    ``attempts`` neighbours for the human problem, the last with every iteration left; the robot
    controller falls back to its cold start. Every iteration spent counts (``solve_with_patience``);
    ``patience=None`` keeps the first neighbour to the end.

    The order in which they are tried (ours): of the ``screen`` cheapest warm starts, the one whose
    Gauss-Newton model (at its start, with its imitation term) predicts the lowest total cost at its
    minimum first (``Solver.model_minimum``: one linearisation each, no iteration). The warm start's
    own cost is a weak guide to how fast its solve converges: on the 8 slowest and 12 random tests of the
    two worst seeds, the cheapest start's combined solves took 28.4 iterations on average, the one of
    the lowest model minimum among 6 9.3, the best of the 6 8.0. Only for the methods that start from
    the neighbour (``warm``, ``combined``): ``imitation`` starts cold, where the models do not tell the
    neighbours apart (its mean rose 20.3 -> 26.7 iterations). ``screen=None`` keeps the cheapest start's
    order.

    ``refine``: the human prediction re-solved over full-rate controls after the primitives' solve
    (``pinsts.refine``: Crocoddyl's FDDP on the same cost), warm-started with the primitives' solution
    (``refine_from="primitives"``), or with the neighbour's refined solution retargeted to this body
    (``"neighbour"``: a library made with ``pinsts demos --refine``; for the methods that learn from a
    neighbour); the robot controller then follows the refined prediction. Off for the paper's methods
    (Table II). The primitives' start is the default: over the first 20 tests of each experiment it
    ended within 1% of FDDP-cold's optimum in 39 of 40, the neighbour's in 36 (sooner where it did, but
    up to 24% above where it did not; ``benchmarks/bench_refine.py``, docs/results.md).

    ``robust`` (ours): each problem's ``combined`` solve raced against its cold start (``std``'s), the
    one that converges in fewer iterations kept (``pinsts.race``; on two threads where ``parallel``).
    The human's ``combined`` solve stops early, at a predicted relative decrease of ``handover_tol``,
    and is solved on without its imitation term to ``polish_tol`` (None: the solver's own ``tol``, the
    rule every other solve stops by): what it keeps is the emulation cost's own optimum, not one the
    imitation term pulled away from (``polish``: a polish that crawls loses the race to the cold start,
    whose solution is then kept). The robot's ``combined`` solve is solved on likewise from its end, to
    ``robot_polish_tol``, for at most ``patience`` iterations (then given up, the solution kept as
    ``combined`` ended it: where the robot's cold start crawls too, Experiment 2 seed 10 test 10).
    Measured on the robot problem that follows std's human solution, Experiment 1 seed 4: without a
    polish 18 of 100 robot solves end more than 1% above the cold start's cost, at most 3.2%; polished
    to 1e-3 none, at most 0.62%, for 0.85 more iterations in the race; to the solver's 1e-5 none, for
    2.95 more (docs/design.md).
    """

    name: str = "std"
    kappa_human: float = KAPPA_HUMAN
    lambda_robot: float = LAMBDA_ROBOT
    lambda_human: float | None = None
    candidates: int | None = CANDIDATES
    patience: int | None = PATIENCE
    attempts: int = ATTEMPTS
    screen: int | None = SCREEN
    refine: bool = False
    refine_from: str = "primitives"
    handover_tol: float = HANDOVER_TOL
    polish_tol: float | None = None
    robot_polish_tol: float | None = ROBOT_POLISH_TOL
    parallel: bool = True

    def __post_init__(self):
        if self.name not in ALL_METHODS:
            raise PinstsError(f"unknown method {self.name!r}; choose one of {', '.join(ALL_METHODS)}")
        for name in ("polish_tol", "robot_polish_tol"):
            tol = getattr(self, name)
            if tol is not None and not (np.isfinite(tol) and 0 < tol < 1):
                raise PinstsError(f"{name} must be within (0, 1) or None, got {tol!r}")
        if not (np.isfinite(self.handover_tol) and 0 < self.handover_tol < 1):
            raise PinstsError(f"handover_tol must be within (0, 1), got {self.handover_tol!r}")
        if not isinstance(self.parallel, bool):
            raise PinstsError(f"parallel must be True or False, got {self.parallel!r}")
        weights = (self.kappa_human, self.lambda_robot, self.lambda_human or 0.0)
        if not all(np.isfinite(weights)) or min(weights) < 0:
            raise PinstsError(f"imitation weights must be finite and non-negative, got {weights}")
        if self.candidates is not None and (not isinstance(self.candidates, int) or self.candidates < 1):
            raise PinstsError(f"candidates must be a whole number of at least 1 or None, got {self.candidates!r}")
        if self.patience is not None and (not isinstance(self.patience, int) or self.patience < 1):
            raise PinstsError(f"patience must be a whole number of at least 1 or None, got {self.patience!r}")
        if not isinstance(self.attempts, int) or self.attempts < 1:
            raise PinstsError(f"attempts must be a whole number of at least 1, got {self.attempts!r}")
        if self.screen is not None and (not isinstance(self.screen, int) or self.screen < 1):
            raise PinstsError(f"screen must be a whole number of at least 1 or None, got {self.screen!r}")
        if not isinstance(self.refine, bool):
            raise PinstsError(f"refine must be True or False, got {self.refine!r}")
        if self.refine_from not in REFINE_FROM:
            raise PinstsError(f"refine_from must be one of {', '.join(REFINE_FROM)}, got {self.refine_from!r}")
        if self.refine_from == "neighbour" and not self.needs_demos:
            raise PinstsError(f"a refinement from the neighbour's solution needs a method that learns from one, not {self.name!r}")

    def human_lambda(self, demo_cost: float) -> float:
        """lambda_H [1/(rad^2 s)] for a neighbour of emulation cost ``demo_cost``."""
        return self.kappa_human * demo_cost if self.lambda_human is None else self.lambda_human

    @property
    def warm(self) -> bool:
        return self.name in ("warm", "combined", ROBUST)

    @property
    def imitation(self) -> bool:
        return self.name in ("imitation", "combined", ROBUST)

    @property
    def robust(self) -> bool:
        return self.name == ROBUST

    @property
    def needs_demos(self) -> bool:
        return self.name != "std"


@dataclass(frozen=True, eq=False)
class Plan:
    """Both problems solved for one situation with one method."""

    situation: Situation
    method: Method
    human_ocp: OCP
    human: ILQRResult
    robot_ocp: OCP | None
    robot: ILQRResult | None
    neighbour: Neighbour | None  # the neighbour learnt from, None for std
    human_task: HumanTask
    robot_task: RobotTask
    lambda_human: float | None = None  # the human's imitation weight used [1/(rad^2 s)], None without
    scene: Scene = Scene()
    primitives: ILQRResult | None = None  # with ``Method(refine=True)``: the primitives' solve refined into ``human``

    @property
    def demo(self) -> Demonstration | None:
        """The demonstration learnt from (the neighbour's), None for ``std``."""
        return None if self.neighbour is None else self.neighbour.demo

    @property
    def converged(self) -> bool:
        return self.human.converged and (self.robot is None or self.robot.converged)

    def robot_torques(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """The robot's joint names, its applied torques (T, nr) [N m] and its URDF effort limits (nr,)
        [N m] (a plan with a robot)."""
        plant = self.robot_ocp.plant
        joints, model = plant.layout.robot_tau, plant.model
        names = [model.names[j].removeprefix("robot/") for j in range(1, model.njoints)][joints]
        return names, self.robot.U[:, joints], model.effortLimit[joints]

    @property
    def lambda_robot(self) -> float | None:
        """The robot's imitation weight used [1/(rad^2 s)]: None without imitation, or with the contact
        coupling (its robot does not imitate, ``plan_robot``)."""
        used = self.method.imitation and self.robot_task.coupling != "contact"
        return self.method.lambda_robot if used else None

    def interaction_force(self) -> np.ndarray:
        """The force on the human's hand in the robot problem (T, 2) [N] (``interaction_force``)."""
        return self._interaction_force

    @cached_property
    def _interaction_force(self) -> np.ndarray:  # once: the chain's force is T constrained-dynamics calls
        return interaction_force(self.robot_ocp, self.robot)

    @property
    def effort_violations(self) -> list[EffortViolation]:
        """The robot joints whose torques went beyond their effort limits (none without a robot)."""
        if self.robot is None or not finite(self.robot):  # no robot, or no finite motion to judge
            return []
        names, tau, limit = self.robot_torques()
        return effort_violations(tau, limit, names, self.robot_ocp.plant.dt)

    @property
    def range_violations(self) -> list[RangeViolation]:
        """The joints that went beyond their URDF ranges by more than ``outcome.RANGE_TOL_DEG``: the
        predicted person's (the human problem's X, its plant's limits), then the executed person's and
        the robot's (the robot problem's X, the coupled plant's limits; none when its rollout is not
        finite)."""
        out = _agent_ranges(self.human_ocp.plant, self.human.X, "human_q", "predicted person")
        if self.robot is not None and finite(self.robot):
            plant, X = self.robot_ocp.plant, self.robot.X
            out += _agent_ranges(plant, X, "human_q", "person") + _agent_ranges(plant, X, "robot_q", "robot")
        return out

    @property
    def outcome(self) -> Outcome:
        """Whether the plan holds (both problems converged, the person ends standing, both agents within
        their joint ranges, the robot within its effort limits), and why not."""
        return assess(self.human, self.robot, self.effort_violations, self.range_violations)

    def summary(self) -> dict:
        """JSON-able summary of both problems, with ``ok`` and ``reasons`` (``outcome``), the imitation
        weights used, and with a robot the end state (``final``: the person's segments from vertical
        [deg], the fastest joint [rad/s], the interaction force's RMS [N]) and the robot's peak torques
        against its URDF effort limits (``robot_effort``)."""

        robot = None if self.robot is None else self.robot.summary()
        outcome = self.outcome
        method = self.method
        summary = {
            "method": method.name,
            "ok": outcome.ok,
            "reasons": list(outcome.reasons),
            "human": self.human.summary(),
            "robot": robot,
            "effort_violations": [asdict(v) for v in self.effort_violations],
            "range_violations": [asdict(v) for v in self.range_violations],
            "imitation": None if not method.imitation else {
                "kappa_human": method.kappa_human, "lambda_human": self.lambda_human, "lambda_robot": self.lambda_robot,
            },
            "final": None,
            "robot_effort": None,
            "refined_from": None if self.primitives is None else self.primitives.summary(),
        }
        if self.robot is not None:
            end = outcome.summary()
            F = self.interaction_force()
            summary["final"] = {
                "human_segments_from_vertical_deg": end["human_segments_from_vertical_deg"],
                "max_joint_speed": end["max_joint_speed"],
                "force_rms_N": float(np.sqrt(np.mean(np.sum(F ** 2, axis=1)))) if np.all(np.isfinite(F)) else None,
            }
            _, tau, limit = self.robot_torques()
            peak = np.abs(tau).max(axis=0)
            summary["robot_effort"] = {
                "peak_N_m": peak.round(3).tolist(), "limit_N_m": limit.tolist(), "max_ratio": float(np.max(peak / limit)),
            }
        return summary

    def to_solution(self) -> Solution:
        """The solution file's content (docs/file-formats.md)."""
        T, dt = self.human_ocp.T, self.human_ocp.plant.dt
        hp = self.human_ocp.plant
        summary = self.summary()
        meta = {
            "method": self.method.name,
            "ok": summary["ok"],
            "reasons": summary["reasons"],
            "range_violations": summary["range_violations"],
            "dt": dt,
            "integrator": "semi-implicit Euler: v+ = v + dt a, q+ = q + dt v+",
            "human": summary["human"],
            "robot": summary["robot"],
            "human_costs": self.human.costs.tolist(),
            "refined_from": summary["refined_from"],
            "robot_costs": None if self.robot is None or not finite(self.robot) else self.robot.costs.tolist(),
            "human_damping": self.human_ocp.plant.damping.tolist(),
            "scene": asdict(self.scene),
            "human_task": asdict(self.human_task),
            "robot_task": asdict(self.robot_task),
            "coupling": self.robot_task.coupling,
            "lambda": [self.lambda_human, self.lambda_robot],
            "kappa_human": self.method.kappa_human,
            "demo": None
            if self.demo is None
            else list(self.demo.situation.weights) + [self.demo.situation.mass, self.demo.situation.height],
            "versions": {"pinsts": __version__, "pinocchio": pinocchio.__version__, "numpy": np.__version__},
        }
        fields = dict(
            time=dt * np.arange(T + 1),
            human_q=self.human.X[:, hp.layout.human_q],
            human_v=self.human.X[:, hp.layout.human_v],
            human_tau=self.human.U[:, hp.layout.human_tau],
            force=self.human.U[:, hp.layout.force],
            mass=self.situation.mass,
            height=self.situation.height,
            weights=np.array(self.situation.weights),
            meta=meta,
        )
        if self.robot is not None and not finite(self.robot):  # a diverged rollout: nothing to store
            meta["robot_motion"] = "diverged: the robot problem's rollout is not finite; no robot arrays"
        elif self.robot is not None:
            X, U, rp = self.robot.X, self.robot.U, self.robot_ocp.plant
            meta["robot_damping"] = float(self.robot_ocp.plant.damping[-1])
            meta["base_distance"] = self.scene.base_distance
            meta["effort_violations"] = summary["effort_violations"]
            r = self.scene.robot()
            meta["assistant"] = (
                {"name": r.name, "mass": r.anthro.mass, "height": r.anthro.height} if r.source is None else r.source
            )
            base = r.base
            fields.update(
                robot_q=X[:, rp.layout.robot_q],
                robot_v=X[:, rp.layout.robot_v],
                robot_tau=U[:, rp.layout.robot_tau],
                robot_force=self.interaction_force(),
                robot_base=base.homogeneous,
                executed_human_q=X[:, rp.layout.human_q],
                executed_human_v=X[:, rp.layout.human_v],
                executed_human_tau=U[:, rp.layout.human_tau],
            )
        return Solution(**fields)


def interaction_force(ocp: OCP, result: ILQRResult) -> np.ndarray:
    """The force on the human's hand (T, 2) [N], world frame (x, z), of a robot problem's solution: the
    penalty coupling's decision F', or the closed chain's constraint force (``RobotTask(coupling=
    "contact")``; NaN where the chain diverged: no force to tell)."""
    plant, X, U = ocp.plant, result.X, result.U
    if plant.layout.force.stop > plant.layout.force.start:
        return U[:, plant.layout.force]
    if not finite(result):
        return np.full((U.shape[0], 2), np.nan)
    return plant.force(plant.create_data(), X[:-1], U)


def _agent_ranges(plant, X: np.ndarray, q: str, agent: str) -> list[RangeViolation]:
    """``range_violations`` of one agent of a plant: its joint angles ``X[:, layout.<q>]`` (K, n) [rad]
    against the plant model's position limits, its joint names without the coupled plant's ``robot/``."""
    joints, model = getattr(plant.layout, q), plant.model
    names = [model.names[j].removeprefix("robot/") for j in range(1, model.njoints)][joints]
    lower, upper = model.lowerPositionLimit[joints], model.upperPositionLimit[joints]
    return range_violations(X[:, joints], lower, upper, names, plant.dt, RANGE_TOL_DEG, agent=agent)


def joint_angle_weights(Phi_states: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Joint angles q (T+1, n) projected on a basis sampled at the T+1 knots (eq. 12)."""
    return project(Phi_states, q)


def imitation_cost(q_desired: np.ndarray, q_index, lam: float, dt: float) -> Cost:
    """The imitation term of eq. (9) as an added cost: ``lam sum_t dt ||q_t - q_desired_t||^2`` on the
    joints ``q_index`` of the state, ``q_desired`` (T+1, n) [rad], ``lam`` [1/(rad^2 s)]."""
    return Cost((("imitation", Imitation(q_desired, np.asarray(q_index)), lam),), dt)


def _imitation(ocp: OCP, qw: np.ndarray, q_index, lam: float, kind: str, n_basis: int) -> Cost:
    q_desired = controls(basis(kind, ocp.T + 1, n_basis), qw)
    return imitation_cost(q_desired, q_index, lam, ocp.plant.dt)


def demonstration_cost(demo: Demonstration, human_task: HumanTask = HumanTask(), scene: Scene = Scene()) -> float:
    """The neighbour's emulation cost c_d on its own human problem (eq. 7): its weights rolled out
    (``Neighbour.cost``; a plan keeps its neighbours')."""
    return Neighbour(demo, human_task, scene).cost


def better_start(ocp: OCP, w_warm: np.ndarray, w_cold: np.ndarray, solver: Solver | None = None) -> Evaluation:
    """The evaluation of the warm start, unless its emulation cost is higher than the cold start's (ours:
    a warm start is a guess, and one rollout tells whether it is a better one; the neighbour's weights put
    some Experiment 2 humans 3 to 6 times above the cold start's cost, and those solves ended in far worse
    optima). ``solver``: a ``Solver`` of ``ocp`` to roll them out with (its extra cost aside); a solve
    of it from the returned evaluation (``Start``) makes no rollout of its own."""
    solver = Solver(ocp) if solver is None else solver
    cold = solver.evaluate(w_cold)
    warm = solver.evaluate(w_warm)
    return warm if warm.cost <= cold.cost else cold


@dataclass(frozen=True, eq=False)
class WarmStart:
    """A candidate demonstration's warm start on a problem: its ``Neighbour``, its weights w (nw,) and
    their evaluation (rollout and emulation cost)."""

    neighbour: Neighbour
    w: np.ndarray
    evaluation: Evaluation


@dataclass(frozen=True, eq=False)
class Attempt:
    """One solve a plan may make: from the weights ``w0`` (or the ``start`` its solver has evaluated), with
    the ``extra`` cost (imitation) or None; the ``solver`` that takes it (None: one made for it), the
    neighbour it learns from and the human's imitation weight ``lambda_human`` (None without)."""

    w0: np.ndarray
    extra: Cost | None = None
    solver: Solver | None = None
    start: Start | None = None
    neighbour: Neighbour | None = None
    lambda_human: float | None = None


def _warm_starts(
    ocp: OCP, agent: Agent, candidates, human_task: HumanTask, scene: Scene = Scene(),
    neighbours: Neighbours | None = None, solver: Solver | None = None,
) -> list[WarmStart]:
    """The ``WarmStart`` of each candidate demonstration (nearest first) on ``ocp``, cheapest first: one
    rollout each, no iteration; ties keep the nearer one first. The neighbours are taken from
    ``neighbours`` (each replayed once for every plan that shares it; a new one by default).
    ``solver``: a ``Solver`` of ``ocp`` to roll them out with."""
    solver = Solver(ocp) if solver is None else solver
    neighbours = Neighbours() if neighbours is None else neighbours
    neighbours = [neighbours.get(d, human_task, scene) for d in candidates]
    starts = []
    for n in neighbours:
        w = n.warm_start(ocp, agent)
        starts.append(WarmStart(n, w, solver.evaluate(w)))
    order = np.argsort([start.evaluation.cost for start in starts], kind="stable")
    return [starts[i] for i in order]


def rank_neighbours(
    ocp: OCP, agent: Agent, candidates, human_task: HumanTask = HumanTask(), scene: Scene = Scene()
) -> list[Demonstration]:
    """The candidate demonstrations (nearest first) ordered by the emulation cost of their warm starts
    (``warm_start``) on ``ocp``, cheapest first: one rollout each, no iteration (ours); ties keep the
    nearer one first."""
    return [start.neighbour.demo for start in _warm_starts(ocp, agent, candidates, human_task, scene)]


def choose_neighbour(
    ocp: OCP, agent: Agent, candidates, human_task: HumanTask = HumanTask(), scene: Scene = Scene()
) -> Demonstration:
    """Of the candidate demonstrations (nearest first), the one whose warm start has the lowest emulation
    cost on ``ocp`` (``rank_neighbours``). Measured on 20 Experiment 2 tests (seed 1): the 1-NN's
    combined solves took 24.5 iterations on average (one 219), the cheapest of the 15 demonstrations'
    9.4 (at most 24)."""
    return rank_neighbours(ocp, agent, candidates, human_task, scene)[0]


def solve_with_patience(ocp: OCP, attempts, settings: Settings, patience: int | None, callback=None, stop=None):
    """Solve ``ocp`` from each of ``attempts`` (``Attempt``) in turn until one converges: each attempt but
    the last is given ``patience`` iterations, the last every iteration left of ``settings.max_iter``.
    Returns (index of the attempt kept, ILQRResult) where the result is the last attempt's with every
    attempt's iterations, time and cost curve counted (``costs`` joins the curves: the first attempt's,
    then each next one's after its start). An attempt with a ``solver`` is solved by it, from its
    ``start`` where it has one. ``stop(iterations)``: as ``Solver.solve``'s, with every attempt's
    iterations counted (a race, ``pinsts.race``)."""
    attempts = list(attempts)
    spent, elapsed, curves = 0, 0.0, []
    for k, attempt in enumerate(attempts):
        last = k == len(attempts) - 1 or patience is None
        budget = settings.max_iter - spent if last else min(patience, settings.max_iter - spent)
        cb = None if callback is None else (lambda i, state, base=spent: callback(base + i, state))
        st = None if stop is None else (lambda i, base=spent: stop(base + i))
        solver = attempt.solver or Solver(ocp, attempt.extra, settings)
        result = solver.solve(attempt.w0, cb, start=attempt.start, max_iter=budget, stop=st)
        spent, elapsed = spent + result.iterations, elapsed + result.time_s
        curves.append(result.costs if not curves else result.costs[1:])
        if result.converged or result.status == "stopped" or last or spent >= settings.max_iter:
            break
    ended = result.converged or result.status == "stopped"
    status = result.status if ended or spent < settings.max_iter else "max_iterations"
    return k, ILQRResult(
        w=result.w, X=result.X, U=result.U, iterations=spent, converged=result.converged, status=status,
        time_s=elapsed, cost=result.cost, costs=np.concatenate(curves), total_cost=result.total_cost,
    )


def neighbour_candidates(predictor, situation: Situation, k: int | None) -> list[Demonstration]:
    """The predictor's ``k`` nearest demonstrations when it offers them (``candidates``), else its one
    prediction (a predictor of one's own needs only ``predict``)."""
    if k != 1 and hasattr(predictor, "candidates"):
        return list(predictor.candidates(situation, k))
    return [predictor.predict(situation)]


def _human_attempt(hocp: OCP, start: WarmStart, cold: Evaluation, method: Method, task: HumanTask) -> Attempt:
    """The ``Attempt`` of the human problem learning from the neighbour of ``start`` with ``method``: from
    the warm start only when it costs no more than the cold start ``cold`` (``better_start``), with the
    imitation term where the method has it."""
    neighbour = start.neighbour
    w0 = start.w if method.warm and start.evaluation.cost <= cold.cost else cold.w
    if not method.imitation:
        return Attempt(w0, neighbour=neighbour)
    lam = method.human_lambda(neighbour.cost)
    joints = np.arange(hocp.plant.nx)[hocp.plant.layout.human_q]
    extra = _imitation(hocp, neighbour.demo.human_qw, joints, lam, task.basis, task.n_basis)
    return Attempt(w0, extra, neighbour=neighbour, lambda_human=lam)


def _screened(hocp: OCP, attempts: list[Attempt], starts: list[WarmStart], cold: Evaluation, settings: Settings):
    """The attempts each with a solver of its own and its start's model (its rollout known: costs only,
    then one linearisation), the lowest Gauss-Newton model minimum first (``Method.screen``)."""
    screened = []
    for attempt, start in zip(attempts, starts):
        solver = Solver(hocp, attempt.extra, settings)
        rolled = start.evaluation if attempt.w0 is start.w else cold
        model = solver.model_at(solver.evaluate_rollout(attempt.w0, rolled.X, rolled.U))
        screened.append(replace(attempt, solver=solver, start=model))
    order = np.argsort([a.solver.model_minimum(a.start) for a in screened], kind="stable")
    return [screened[i] for i in order]


def refinement_start(hocp: OCP, neighbour: Neighbour | None, h: Agent) -> np.ndarray | None:
    """The refinement's warm start from the neighbour (``Method(refine_from="neighbour")``): its refined
    solution retargeted to this body (``refine.neighbour_start``); None without a neighbour (the
    primitives' solution). A neighbour without a refined solution is refused in one line."""
    if neighbour is None:
        return None
    if neighbour.demo.human_u is None:
        raise PinstsError(
            "the neighbour has no refined solution: refining a plan that learns from demonstrations needs a "
            "library made with `pinsts demos --refine`, or plan with --method std"
        )
    if neighbour.demo.human_u.shape != (hocp.T, hocp.plant.nu):
        raise PinstsError(
            f"the neighbour's refined solution has {neighbour.demo.human_u.shape[0]} steps, this problem "
            f"{hocp.T}: the library was made with another horizon"
        )
    return neighbour_start(hocp, neighbour, neighbour.demo.human_u, h)


def learnt_human(
    hocp: OCP, h: Agent, situation: Situation, method: Method, predictor, human_task: HumanTask = HumanTask(),
    scene: Scene = Scene(), neighbours: Neighbours | None = None, settings: Settings = Settings(),
    callback=None, stop=None,
) -> tuple[ILQRResult, Neighbour, float | None]:
    """The human problem ``hocp`` (body ``h``) solved with a ``method`` that learns from demonstrations:
    the cheapest warm starts first (screened by their models where the method starts warm), each given
    ``patience`` iterations (``Method``). Returns the result, the neighbour kept and the imitation weight
    used (None without). ``callback(iteration, state)``; ``stop``: as ``Solver.solve``'s."""
    cold = human_task_module.cold_start(hocp)
    candidates = neighbour_candidates(predictor, situation, method.candidates)
    emulation = Solver(hocp)
    starts = _warm_starts(hocp, h, candidates, human_task, scene, neighbours, emulation)
    cold_rolled = emulation.evaluate(cold)
    screened = method.screen is not None and method.warm
    if screened:
        starts = starts[: method.screen]
    attempts = [_human_attempt(hocp, start, cold_rolled, method, human_task) for start in starts]
    if screened:  # the screened starts, the lowest model minimum first, each solved on from its model
        attempts = _screened(hocp, attempts, starts, cold_rolled, settings)
    attempts = attempts[: method.attempts]
    k, hres = solve_with_patience(hocp, attempts, settings, method.patience, callback, stop)
    return hres, attempts[k].neighbour, attempts[k].lambda_human


def polish(ocp: OCP, result: ILQRResult, settings: Settings = Settings(), tol: float | None = None, stop=None,
           callback=None, patience: int | None = None) -> ILQRResult:
    """A solution of ``ocp`` found with an imitation term (eq. 9) solved on without it, to the tolerance
    ``tol`` (None: ``settings.tol``), from its own rollout (no rollout made again): the optimum of the
    emulation cost the imitation term's pull had moved it from (ours, ``Method("robust")``). The result
    counts ``result``'s iterations, time and cost curve first; ``stop`` and ``callback`` as
    ``Solver.solve``'s, with those iterations counted.

    A polish that has not converged within ``patience`` iterations (None: every one left) is given up:
    the emulation cost alone may crawl where the imitation term held the solve (measured: a paralysed
    person's robot problem, whose cold start crawls to the iteration cap too). ``result`` is then kept as
    it was, its polish's iterations and time counted, its cost curve the polish's followed by the kept
    solution's cost."""
    spent = result.iterations
    budget = max(settings.max_iter - spent, 0)
    budget = budget if patience is None else min(budget, patience)
    settings = replace(settings, tol=settings.tol if tol is None else tol, max_iter=budget)
    solver = Solver(ocp, None, settings)
    start = Start(solver.evaluate_rollout(result.w, result.X, result.U))
    cb = None if callback is None else (lambda i, state: callback(spent + i, state))
    st = None if stop is None else (lambda i: stop(spent + i))
    p = solver.solve(start=start, callback=cb, stop=st)
    iterations, time_s = spent + p.iterations, result.time_s + p.time_s
    if p.converged or p.status == "stopped" or not result.converged:
        return replace(p, iterations=iterations, time_s=time_s, costs=np.concatenate([result.costs, p.costs[1:]]))
    curve = np.concatenate([result.costs, p.costs[1:-1], [result.cost]]) if p.iterations else result.costs
    return replace(result, iterations=iterations, time_s=time_s, costs=curve)


def _race_cold_and_memory(ocp: OCP, cold: np.ndarray, memory, method: Method, settings: Settings) -> ILQRResult:
    """``ocp`` solved from its cold start ``cold`` (``std``'s solve) on a second thread, raced against
    ``memory(stop) -> ILQRResult`` (the solve from the demonstrations, polished): the one of fewer
    iterations to convergence kept (``pinsts.race``)."""
    def cold_run(stop):
        return Solver(ocp, None, settings).solve(cold, stop=stop)

    return race({"cold": cold_run, "memory": memory}, method.parallel)


def robust_human(
    hocp: OCP, h: Agent, situation: Situation, method: Method, predictor, human_task: HumanTask = HumanTask(),
    scene: Scene = Scene(), neighbours: Neighbours | None = None, settings: Settings = Settings(), callback=None,
) -> tuple[ILQRResult, Neighbour, float | None]:
    """The human problem solved with ``Method("robust")``: ``combined``'s solve (``learnt_human``) to
    ``handover_tol``, then ``polish``, raced against the cold start. Returns the result kept, the
    neighbour the memory chose (the robot problem learns from it either way) and the imitation weight of
    the kept solve (None where the cold start won)."""
    chosen = {}

    def memory(stop):
        combined, handover = replace(method, name="combined"), replace(settings, tol=method.handover_tol)
        hres, chosen["neighbour"], chosen["lambda"] = learnt_human(
            hocp, h, situation, combined, predictor, human_task, scene, neighbours, handover, callback, stop
        )
        if not hres.converged:
            return hres
        return polish(hocp, hres, settings, method.polish_tol, stop, callback)  # a crawl loses to the cold start

    hres = _race_cold_and_memory(hocp, human_task_module.cold_start(hocp), memory, method, settings)
    return hres, chosen["neighbour"], chosen["lambda"] if hres.race["kept"] == "memory" else None


def plan(
    situation: Situation,
    method: Method | str = "std",
    predictor: NearestNeighbour | None = None,
    human_task: HumanTask = HumanTask(),
    robot_task: RobotTask = RobotTask(),
    settings: Settings = Settings(),
    with_robot: bool = True,
    callback=None,
    scene: Scene = Scene(),
    neighbours: Neighbours | None = None,
) -> Plan:
    """Solve eq. (7) and then eq. (8) for ``situation`` with ``method`` on ``scene``.

    ``predictor`` (fitted, e.g. ``Library.predictor()``) is needed by every method but ``std``.
    ``callback(problem, iteration, state)`` is called at every iteration ('human' or 'robot').
    ``neighbours``: the demonstrations' replays the plan learns from (``neighbour.Neighbours``), kept
    for the next plans that share it (an experiment's methods, a benchmark's situations); a new one by
    default.
    """
    method = Method(method) if isinstance(method, str) else method
    neighbour = None
    if method.needs_demos:
        if predictor is None:
            raise PinstsError(f"method {method.name!r} needs demonstrations (a library)")

    h = scene.human(situation.mass, situation.height)
    hocp = human_problem(situation, human_task, scene, agent=h)
    cold = human_task_module.cold_start(hocp)
    cb = None if callback is None else (lambda i, s: callback("human", i, s))
    lambda_human = None
    if not method.needs_demos:
        hres = solve(hocp, cold, None, settings, cb)
    elif method.robust:
        hres, neighbour, lambda_human = robust_human(hocp, h, situation, method, predictor, human_task, scene,
                                                     neighbours, settings, cb)
    else:
        hres, neighbour, lambda_human = learnt_human(hocp, h, situation, method, predictor, human_task, scene,
                                                     neighbours, settings, cb)
    primitives = None
    if method.refine:  # the full-rate optimum of the same problem, from the neighbour's or the primitives'
        start = refinement_start(hocp, neighbour, h) if method.refine_from == "neighbour" else None
        primitives, hres = hres, refine_human(hocp, hres, start)

    rocp = rres = None
    if with_robot:
        cb = None if callback is None else (lambda i, s: callback("robot", i, s))
        rocp, rres = plan_robot(h, hocp, hres, method, neighbour, human_task, robot_task, settings, cb, scene)
    return Plan(
        situation, method, hocp, hres, rocp, rres, neighbour, human_task, robot_task, lambda_human, scene, primitives
    )


def plan_robot(
    h: Agent,
    hocp: OCP,
    hres: ILQRResult,
    method: Method,
    neighbour: Neighbour | None,
    human_task: HumanTask = HumanTask(),
    robot_task: RobotTask = RobotTask(),
    settings: Settings = Settings(),
    callback=None,
    scene: Scene = Scene(),
) -> tuple[OCP, ILQRResult]:
    """The robot controller (eq. 8) that follows the human solution ``hres`` of ``hocp`` (body ``h``),
    solved with ``method`` and the ``neighbour`` of the human problem (None for ``std``);
    ``callback(iteration, state)``. With the contact coupling the robot learns nothing from the
    neighbour: its cold start already executes the prediction (``tasks.robot.contact_problem``), and the
    demonstrations' robot weights and motions, solved with the paper's coupling, only slowed it (13-25
    iterations from the cold start, 53-65 with their imitation term: docs/design.md)."""
    if robot_task.coupling == "contact":
        neighbour = None
    r = scene.robot()
    Q_plan = robot_task_module.robot_motion_along(r, h, hres.X[:, hocp.plant.layout.human_q])
    rocp = robot_problem(h, hocp, hres, robot_task, scene, r=r, robot_motion=Q_plan)
    cold = robot_task_module.cold_start(rocp)
    extra = None
    if neighbour is not None and method.imitation:
        demo_Q_R = controls(basis(robot_task.basis, rocp.T + 1, robot_task.n_basis), neighbour.demo.robot_qw)
        demo_plan = neighbour.robot_motion if neighbour.scene == scene else None  # kept by the neighbour
        q_desired = robot_task_module.imitation_target(r, Q_plan, neighbour.body, neighbour.Q, demo_Q_R, demo_plan)
        plant = rocp.plant
        joints = np.arange(plant.nx)[plant.layout.robot_q]
        extra = imitation_cost(q_desired, joints, method.lambda_robot, plant.dt)
    if method.robust and neighbour is not None:
        return rocp, _robust_robot(rocp, cold, extra, neighbour, method, settings, callback)
    solver = Solver(rocp, extra, settings)  # the first attempt's: a solve from the warm start goes on from its rollout
    first = Attempt(cold, extra, solver)
    if neighbour is not None and method.warm:
        warm = robot_task_module.warm_start(rocp, neighbour.demo.robot_w)
        start = Start(better_start(rocp, warm, cold, solver))
        first = Attempt(start.w, extra, solver, start)
    attempts = [first]
    if neighbour is not None:  # a neighbour that has not helped within `patience`: the cold start
        attempts.append(Attempt(cold))
    return rocp, solve_with_patience(rocp, attempts, settings, method.patience, callback)[1]


def _robust_robot(rocp: OCP, cold: np.ndarray, extra: Cost | None, neighbour: Neighbour, method: Method,
                  settings: Settings, callback=None) -> ILQRResult:
    """The robot problem solved with ``Method("robust")``: ``combined``'s solve (the neighbour's warm start
    where it costs no more than the cold start, with the imitation term ``extra``), then ``polish`` to
    ``robot_polish_tol``, raced against the cold start."""
    def memory(stop):
        solver = Solver(rocp, extra, settings)
        warm = robot_task_module.warm_start(rocp, neighbour.demo.robot_w)
        start = Start(better_start(rocp, warm, cold, solver))
        result = solver.solve(start.w, callback, start=start, stop=stop)
        if not result.converged or extra is None:
            return result
        return polish(rocp, result, settings, method.robot_polish_tol, stop, callback, method.patience)

    return _race_cold_and_memory(rocp, cold, memory, method, settings)


def demonstration(p: Plan) -> Demonstration:
    """A plan (solved with ``std``) as a demonstration: weights and projected joint angles (eq. 12)."""
    ht, rt = p.human_task, p.robot_task
    T, human_q, robot_q = p.human_ocp.T, p.human_ocp.plant.layout.human_q, p.robot_ocp.plant.layout.robot_q
    human_qw = joint_angle_weights(basis(ht.basis, T + 1, ht.n_basis), p.human.X[:, human_q])
    robot_qw = joint_angle_weights(basis(rt.basis, T + 1, rt.n_basis), p.robot.X[:, robot_q])
    return Demonstration(p.situation, p.human.w.copy(), p.robot.w.copy(), human_qw, robot_qw)
