"""The robot problem (eq. 8) with the paper's penalty coupling beside the closed chain's contact coupling
(issue 33): for each situation, the human prediction solved once (``std``), then the robot problem of
each coupling from its cold start (``std``): iterations, convergence, whether the person ends standing
(``outcome.assess``), the largest hand-to-end-effector gap [mm] and relative velocity [mm/s] over the
knots, the RMS of the interaction force's difference from the predicted F* [N] and the solve's wall
time [s]. Both run on the default backend (the compiled core; the contact problem's since the core has
the closed chain: results/bench_coupling.txt was measured before, on the Python path).

With ``--combined``, each situation is planned whole with ``combined`` (the shipped library of
``library.default_library``; ``plan.plan``) for each coupling instead: both problems' iterations and
status, the plan's wall time and ``outcome.assess``'s reasons (the paralysed-legs corner of issue 33).

Run single-threaded::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_coupling.py [--grid] [--combined]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from pinsts.experiments import test_situations
from pinsts.ilqr import Solver, solve
from pinsts.outcome import assess
from pinsts.plan import interaction_force
from pinsts.scene import Scene
from pinsts.situation import Situation
from pinsts.tasks.human import cold_start as human_cold_start
from pinsts.tasks.human import human_problem
from pinsts.tasks.robot import RobotTask, cold_start, robot_motion_along, robot_problem

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def situations(grid: bool) -> list[Situation]:
    if grid:  # the planning grid's failing corner: paralysed legs, a few bodies
        return [Situation(m, hgt, (1e4, 1e4, R)) for m, hgt in ((60.0, 1.6), (80.0, 1.8), (100.0, 2.0)) for R in (1.0, 1e4)]
    exp2 = test_situations(2, 20, 0)[:2]
    return [Situation(80.0, 1.8, (1.0, 1.0, 1.0)), Situation(80.0, 1.8, (10.0, 300.0, 30.0)),
            Situation(80.0, 1.8, (1e4, 1e4, 1e4)), *exp2]


def loop_error(ocp, X):
    """Largest gap [m] and relative velocity [m/s] of the human's hand and the robot's end-effector."""
    plant = ocp.plant
    model, data, nv = plant.model, plant.model.createData(), plant.nv
    hand, ee = plant.force_points[0][0], plant.force_points[1][0]
    gap, slip = 0.0, 0.0
    for x in X:
        pin.forwardKinematics(model, data, x[:nv], x[nv:])
        pin.updateFramePlacements(model, data)
        gap = max(gap, np.linalg.norm(data.oMf[hand].translation - data.oMf[ee].translation))
        dv = pin.getFrameVelocity(model, data, hand, WORLD).linear - pin.getFrameVelocity(model, data, ee, WORLD).linear
        slip = max(slip, np.linalg.norm(dv))
    return gap, slip


COMBINED = [Situation(80.0, 1.8, (1.0, 1.0, 1.0)), Situation(80.0, 1.8, (10.0, 300.0, 30.0)),
            Situation(80.0, 1.8, (1e4, 1e4, 1e4)), Situation(60.0, 1.6, (1e4, 1e4, 1.0)),
            Situation(100.0, 2.0, (1e4, 1e4, 1e4)), Situation(66.0, 1.99, (1e4, 1e4, 1.0))]


def combined():
    """Each situation of ``COMBINED`` planned with ``combined`` for both couplings."""
    from pinsts.library import default_library, load_library
    from pinsts.plan import plan

    for s in COMBINED:
        predictor = load_library(default_library(s)).predictor()
        label = f"{s.mass:.0f} kg {s.height:.2f} m R=({s.weights[0]:.3g},{s.weights[1]:.3g},{s.weights[2]:.3g})"
        for coupling in ("penalty", "contact"):
            t0 = time.perf_counter()
            p = plan(s, "combined", predictor=predictor, robot_task=RobotTask(coupling=coupling))
            wall = time.perf_counter() - t0
            out = assess(p.human, p.robot)
            print(f"{label:34s} {coupling:8s} human {p.human.iterations:4d} {p.human.status:>14s}, robot "
                  f"{p.robot.iterations:4d} {p.robot.status:>14s} {wall:6.1f} s  ok={out.ok}  {'; '.join(out.reasons)[:140]}",
                  flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", action="store_true", help="the planning grid's failing subjects instead")
    parser.add_argument("--combined", action="store_true", help="plan each situation with combined instead")
    args = parser.parse_args()
    if args.combined:
        return combined()
    scene = Scene()
    r = scene.robot()
    print(f"{'situation':34s} {'coupling':8s} {'iters':>5s} {'status':>14s} {'standing':>8s} {'gap mm':>8s} "
          f"{'slip mm/s':>9s} {'F-F* RMS N':>10s} {'time s':>7s}  reasons")
    for s in situations(args.grid):
        h = scene.human(s.mass, s.height)
        hocp = human_problem(s, scene=scene, agent=h)
        hres = solve(hocp, human_cold_start(hocp))
        Q = robot_motion_along(r, h, hres.X[:, :5])
        F_star = hres.U[:, 5:]
        label = f"{s.mass:.0f} kg {s.height:.2f} m R=({s.weights[0]:.3g},{s.weights[1]:.3g},{s.weights[2]:.3g})"
        for coupling in ("penalty", "contact"):
            ocp = robot_problem(h, hocp, hres, RobotTask(coupling=coupling), scene, r=r, robot_motion=Q)
            t0 = time.perf_counter()
            res = Solver(ocp).solve(cold_start(ocp))
            wall = time.perf_counter() - t0
            out = assess(hres, res)
            gap, slip = loop_error(ocp, res.X)
            rms = float(np.sqrt(np.mean(np.sum((interaction_force(ocp, res) - F_star) ** 2, axis=1))))
            standing = not any("standing" in x or "moving" in x for x in out.reasons)
            print(f"{label:34s} {coupling:8s} {res.iterations:5d} {res.status:>14s} {str(standing):>8s} {gap * 1e3:8.4f} "
                  f"{slip * 1e3:9.4f} {rms:10.2f} {wall:7.1f}  {'; '.join(out.reasons)[:120]}", flush=True)


if __name__ == "__main__":
    main()
