"""Cost of the batch iLQR per iteration (issues 3 and 4), against a floor of bare Pinocchio calls.

For a standard subject (80 kg, 1.8 m, R = (1, 1, 1)) and a disabled one (R = (1, 1000, 10)), method
``std``, from the cold start, both problems: iterations, total time, time per iteration, and

- human problem (eq. 7): time per iteration / time of T bare ``pin.computeABADerivatives`` calls on the
  human model (nv = 5): the floor, one linearisation of the trajectory (target <= 3);
- robot problem (eq. 8): time per iteration / T bare calls on the coupled model (nv = 10, the plant the
  solver linearises), and / 2T bare calls on a single-agent model (nv = 5, issue 4's "2T": one call per
  agent and step);
- the robot problem with the contact coupling (the closed chain, ``RobotTask(coupling="contact")``, issue
  33): time per iteration / T bare constrained-dynamics derivative calls on the chain's model (nv = 11),
  Python calls of ``pin.constraintDynamics`` then ``pin.computeConstraintDynamicsDerivatives`` at each
  state (the derivatives need their forward pass, as ``computeABADerivatives`` runs its own), and / the
  derivatives alone (that pair less T forward passes, timed beside it). Its Python path is solved once
  (0.4-0.6 s an iteration), the compiled core ``--reps`` times.

The floors are measured in the same run, at the states of the solution, as the median of ``--reps``
blocks. A per-iteration breakdown follows, from timers around the solver's parts: the damped steps
(``damped steps``: the line-search trials and the geodesic probe, each a rollout with its cost
terms, and the step's Cholesky solves; on the compiled core one call; on the Python path the rollouts
alone are shown beside them), the linearisation (``linearisation``: the dynamics derivatives A, B, the control law's Jacobians,
the forward sensitivities Su, Uw and the residuals' Jacobian in w, Jw = Jx Su + Ju Uw; on the compiled
core one call, on the Python path the derivatives alone are shown beside it), the Gauss-Newton
assembly (Jw^T r, Jw^T Jw; on the Python path Jw too) and the rest (Cholesky solves, bookkeeping); each is a stage the solver reports to its ``timer``.
The paper reports about 0.13 s per iteration (its Section IV); ours is printed beside it.

Run single-threaded::

    OMP_NUM_THREADS=1 python benchmarks/bench_ilqr.py [--reps 3]

Both backends run side by side (``pinsts.backend``): the Python path, the reference, and the compiled core.
"""

from __future__ import annotations

import argparse
import os
import time
from collections import defaultdict

import numpy as np
import pinocchio as pin

from pinsts import contact, core
from pinsts.ilqr import Settings, Solver
from pinsts.models import coupled_plant, human, robot
from pinsts.tasks import human as human_task
from pinsts.tasks import robot as robot_task
from pinsts.tasks.human import HumanTask, Situation
from pinsts.tasks.robot import RobotTask

PAPER_S_PER_ITERATION = 0.13
SUBJECTS = {
    "standard": Situation(80.0, 1.8, (1.0, 1.0, 1.0)),
    "disabled": Situation(80.0, 1.8, (1.0, 1000.0, 10.0)),
}
PATHS = {"python": "Python path", "compiled": "compiled core"}  # pinsts.backend: both, side by side in one run
PARTS = ("damped steps", "linearisation", "Gauss-Newton assembly", "rest")


class Clock:
    """The seconds and calls of each stage of a solve (a solver's ``timer``: it changes nothing of the
    solve)."""

    def __init__(self):
        self.timers = defaultdict(float)
        self.counts = defaultdict(int)

    def __call__(self, stage: str, seconds: float) -> None:
        self.timers[stage] += seconds
        self.counts[stage] += 1


def timed_solve(ocp, w0, reps: int, backend: str):
    """Solve ``reps`` times on the backend (``python`` or ``compiled``); the run with the median wall time:
    (result, {part: s}, rollouts, linearisations)."""
    runs = []
    for _ in range(reps):
        clock = Clock()
        solver = Solver(ocp, settings=Settings(), backend=backend, timer=clock)
        result = solver.solve(w0)
        t = clock.timers
        parts = {
            "damped steps": t["damped steps"],
            "linearisation": t["linearisation"],
            "Gauss-Newton assembly": t["Gauss-Newton assembly"],
        }
        parts["rest"] = result.time_s - sum(parts.values())
        parts["rollouts"] = t["rollouts"]  # within the damped steps (the Python path's only)
        parts["derivatives"] = t["derivatives"]  # within the linearisation (the Python path's only)
        runs.append((result, parts, solver.evaluations, clock.counts["linearisation"]))
    runs.sort(key=lambda run: run[0].time_s)
    return runs[len(runs) // 2]


def aba_derivatives_time(model, X: np.ndarray, U: np.ndarray, calls: int, reps: int) -> float:
    """Median seconds of ``calls`` bare pin.computeABADerivatives at the trajectory's states."""
    data = model.createData()
    nv = model.nv
    T = U.shape[0]
    Q, V, tau = X[:, :nv], X[:, nv : 2 * nv], U[:, :nv]
    samples = []
    for _ in range(reps + 1):  # the first block warms up
        start = time.perf_counter()
        for i in range(calls):
            t = i % T
            pin.computeABADerivatives(model, data, Q[t], V[t], tau[t])
        samples.append(time.perf_counter() - start)
    return float(np.median(samples[1:]))


def constrained_derivatives_time(chain, X: np.ndarray, U: np.ndarray, calls: int, reps: int) -> tuple[float, float]:
    """Median seconds of ``calls`` bare pin.constraintDynamics + pin.computeConstraintDynamicsDerivatives
    pairs at the trajectory's states (the chain's proximal settings and damping), and of the forward
    passes alone."""
    cd = chain.create_data()
    model, data, nv, T = chain.model, cd.data, chain.nv, U.shape[0]
    args = [(X[t, :nv].copy(), X[t, nv:].copy(), contact._torque(chain, X[t, nv:], U[t])) for t in range(T)]

    def block(derivatives: bool) -> float:
        start = time.perf_counter()
        for i in range(calls):
            q, v, tau = args[i % T]
            pin.constraintDynamics(model, data, q, v, tau, cd.models, cd.datas, cd.prox)
            if derivatives:
                pin.computeConstraintDynamicsDerivatives(model, data, cd.models, cd.datas, cd.prox)
        return time.perf_counter() - start

    pairs, forward = [], []
    for _ in range(reps + 1):  # the first block warms up; the two kinds interleaved
        pairs.append(block(True))
        forward.append(block(False))
    return float(np.median(pairs[1:])), float(np.median(forward[1:]))


def report_problem(label, result, parts, rollouts, derivatives, floors):
    it = max(result.iterations, 1)
    per_it = result.time_s / it
    state = "converged" if result.converged else f"NOT converged ({result.status})"
    print(
        f"  {label}: {result.iterations} iterations, {state}, {result.time_s:.2f} s total, {1e3 * per_it:.1f} ms/iteration"
    )
    for name, floor in floors:
        print(f"      / {name} ({1e3 * floor:.2f} ms): {per_it / floor:.1f}x")
    print(
        f"      paper: {PAPER_S_PER_ITERATION:.2f} s/iteration; ours {1e3 * per_it:.1f} ms = "
        f"{PAPER_S_PER_ITERATION / per_it:.1f}x faster ({rollouts / it:.1f} evaluations and "
        f"{derivatives / it:.1f} linearisations per iteration)"
    )
    print(
        "      per iteration: "
        + ", ".join(
            f"{p} {1e3 * parts[p] / it:.2f} ms ({100 * parts[p] / result.time_s:.0f}%)" for p in PARTS
        )
        + (f"; rollouts alone {1e3 * parts['rollouts'] / it:.2f} ms" if parts["rollouts"] else "")
        + (f", derivatives alone {1e3 * parts['derivatives'] / it:.2f} ms" if parts["derivatives"] else "")
    )
    return per_it


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=3, help="solves per problem (median kept)")
    args = parser.parse_args()
    if os.environ.get("OMP_NUM_THREADS") != "1":
        print("note: run with OMP_NUM_THREADS=1 for comparable figures")
    print(
        f"pin {pin.__version__}, numpy {np.__version__}, method std, cold start, median of {args.reps} solves; "
        f"the compiled core's sensitivity recursion: {core.kernels()}"
    )
    for name, situation in SUBJECTS.items():
        print(f"\n{name}: {situation.mass:g} kg, {situation.height:g} m, R = {situation.weights}")
        h = human(situation.mass, situation.height)
        hocp = human_task.human_problem(situation, HumanTask(), agent=h)
        per_iteration = {}
        for backend in PATHS:
            hres, hparts, hroll, hder = timed_solve(hocp, human_task.cold_start(hocp), args.reps, backend)
            T = hocp.T
            floor_h = aba_derivatives_time(h.model, hres.X, hres.U, T, 51)
            per_iteration["human", backend] = report_problem(
                f"human (eq. 7), {PATHS[backend]}", hres, hparts, hroll, hder,
                [(f"T = {T} ABA derivatives, nv = 5", floor_h)],
            )

            r = robot()
            rocp = robot_task.robot_problem(h, hocp, hres, RobotTask(), r=r)
            rres, rparts, rroll, rder = timed_solve(rocp, robot_task.cold_start(rocp), args.reps, backend)
            coupled = coupled_plant(h, r, hocp.plant.dt).model
            floor_c = aba_derivatives_time(coupled, rres.X[:, np.r_[0:10, 10:20]], rres.U, T, 51)
            # 2T calls on one agent's model (the robot's, nv = 5), at the robot's states
            XR = np.hstack([rres.X[:, 5:10], rres.X[:, 15:20]])
            floor_2t = aba_derivatives_time(r.model, XR, rres.U[:, 5:10], 2 * T, 51)
            per_iteration["robot", backend] = report_problem(
                f"robot (eq. 8), {PATHS[backend]}",
                rres,
                rparts,
                rroll,
                rder,
                [
                    (f"T = {T} ABA derivatives, coupled nv = 10", floor_c),
                    (f"2T = {2 * T} ABA derivatives, one agent nv = 5", floor_2t),
                ],
            )
            cocp = robot_task.robot_problem(h, hocp, hres, RobotTask(coupling="contact"), r=r)
            reps = args.reps if backend == "compiled" else 1
            cres, cparts, croll, cder = timed_solve(cocp, robot_task.cold_start(cocp), reps, backend)
            pair, forward = constrained_derivatives_time(cocp.plant.chain, cres.X, cres.U, T, 51)
            per_iteration["contact", backend] = report_problem(
                f"robot (eq. 8), contact coupling, {PATHS[backend]}", cres, cparts, croll, cder,
                [
                    (f"T = {T} constraintDynamics + derivatives, chain nv = 11", pair),
                    (f"T = {T} computeConstraintDynamicsDerivatives alone", pair - forward),
                ],
            )
        for problem in ("human", "robot", "contact"):
            ratio = per_iteration[problem, "compiled"] / per_iteration[problem, "python"]
            print(f"  {problem}: compiled core / Python path, time per iteration: {ratio:.2f}")


if __name__ == "__main__":
    main()
