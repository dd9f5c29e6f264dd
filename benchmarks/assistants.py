"""Feasibility of the assistants: can this robot help this person stand within its effort limits?

For each robot of the registry (``pinsts robots``: the paper's ``anthropometric`` robot and ``talos``),
each person of a grid (mass 60 to 100 kg, the height scaled with the mass from 1.6 to 2.0 m) and each
disability R (``--weights``), plans with ``std`` (both problems from a cold start, each robot at its own
default distance) and records whether the plan holds (both problems converged, the person ends standing,
every robot torque within its URDF effort limit: ``Plan.outcome``), each robot joint's peak |tau| over
its limit, and both problems' iterations. Then, per robot and R, the heaviest person whose plan holds.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/assistants.py --output results/assistants.md

writes the markdown tables (``results/assistants.md``) and the rows as JSON next to it
(``results/assistants.json``), atomically; ``--masses``, ``--weights`` and ``--robots`` narrow the grid.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pinsts.atomic import write_text  # noqa: E402
from pinsts.errors import PinstsError  # noqa: E402
from pinsts.plan import plan  # noqa: E402
from pinsts.robots import REGISTRY  # noqa: E402
from pinsts.scene import Scene  # noqa: E402
from pinsts.situation import PLANNING_HEIGHT, PLANNING_MASS, Situation  # noqa: E402

MASSES = (60.0, 70.0, 80.0, 90.0, 100.0)  # [kg]
WEIGHTS = ((1.0, 1.0, 1.0), (10.0, 300.0, 30.0), (1000.0, 1000.0, 1000.0))  # R = (ankle, knee, hip)


def height_for(mass: float) -> float:
    """The height [m] scaled with the mass [kg]: linear from (60 kg, 1.6 m) to (100 kg, 2.0 m)."""
    (m0, m1), (h0, h1) = PLANNING_MASS, PLANNING_HEIGHT
    return round(h0 + (h1 - h0) * (mass - m0) / (m1 - m0), 3)


def run(robot: str, mass: float, weights: tuple[float, float, float]) -> dict:
    """One plan: the person (mass [kg], its scaled height), disability R = ``weights``, with ``robot``.
    Returns a JSON-able row: holds, reasons, peak torque / limit per joint, iterations, time [s]."""
    scene = Scene(base_distance=REGISTRY[robot].base_distance, assistant=robot)
    situation = Situation(mass, height_for(mass), weights)
    start = time.perf_counter()
    p = plan(situation, "std", scene=scene)
    elapsed = time.perf_counter() - start
    names, tau, limit = p.robot_torques()
    outcome = p.outcome
    return {
        "robot": robot,
        "mass_kg": mass,
        "height_m": situation.height,
        "weights": list(weights),
        "holds": outcome.ok,
        "converged": p.converged,
        "standing": not any("standing" in r or "still moving" in r for r in outcome.reasons),
        "within_limits": not p.effort_violations,
        "reasons": list(outcome.reasons),
        "peak_ratio": {n: float(r) for n, r in zip(names, np.abs(tau).max(axis=0) / limit)},
        "human_iterations": p.human.iterations,
        "robot_iterations": p.robot.iterations,
        "time_s": elapsed,
    }


def worst(row: dict) -> float:
    """The row's largest peak |tau| / limit; inf when a torque is not finite (a rollout diverged)."""
    ratios = np.array(list(row["peak_ratio"].values()))
    return float(ratios.max()) if np.all(np.isfinite(ratios)) else float("inf")


def _r(weights) -> str:
    return "(" + ", ".join(f"{w:g}" for w in weights) + ")"


def markdown(rows: list[dict], command: str, seconds: float) -> str:
    """The full table (one row per plan) and the heaviest person each robot helps, per R."""
    lines = [
        "# Assistants: feasibility over people and disabilities",
        "",
        f"`{command}` ({seconds:.0f} s, one process). `std` method, each robot at its default distance",
        "(anthropometric 0.5 m, talos 0.7 m). *holds*: both problems converged, the person ends standing",
        "and every robot torque stays within its URDF effort limit (`Plan.outcome`). Peak |tau| / limit per",
        "robot joint (base to tip: ankle, knee, hip, shoulder or torso, elbow); iterations human / robot.",
        "",
        "## Heaviest person helped",
        "",
        "| R | " + " | ".join(dict.fromkeys(r["robot"] for r in rows)) + " |",
        "|---|" + "---|" * len(dict.fromkeys(r["robot"] for r in rows)),
    ]
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    for weights in dict.fromkeys(tuple(r["weights"]) for r in rows):
        cells = []
        for robot in robots:
            ok = [r for r in rows if r["robot"] == robot and tuple(r["weights"]) == weights and r["holds"]]
            best = max(ok, key=lambda r: r["mass_kg"]) if ok else None
            if best is None:  # how far the nearest plan is: its largest peak / limit, at which joint
                mine = [r for r in rows if r["robot"] == robot and tuple(r["weights"]) == weights]
                near = min(mine, key=worst)
                if np.isfinite(worst(near)):
                    joint = max(near["peak_ratio"], key=near["peak_ratio"].get)
                    ratio = near["peak_ratio"][joint]
                    cells.append(f"none (nearest: {near['mass_kg']:g} kg, {ratio:.2f} x its {joint} limit)")
                else:
                    cells.append("none (the robot's first rollout diverges for every mass)")
            else:
                cells.append(f"{best['mass_kg']:g} kg, {best['height_m']:g} m")
        lines.append(f"| {_r(weights)} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Every plan",
        "",
        "| robot | mass [kg] | height [m] | R | holds | converged | standing | peak / limit | max | iterations | time [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if np.isfinite(worst(r)):
            ratios, top = ", ".join(f"{n} {v:.2f}" for n, v in r["peak_ratio"].items()), f"{worst(r):.2f}"
        else:
            ratios, top = "the robot's first rollout diverged (NaN torques)", "-"
        lines.append(
            f"| {r['robot']} | {r['mass_kg']:g} | {r['height_m']:g} | {_r(r['weights'])} | "
            f"{'yes' if r['holds'] else '**no**'} | {'yes' if r['converged'] else 'no'} | "
            f"{'yes' if r['standing'] else 'no'} | {ratios} | {top} | "
            f"{r['human_iterations']} / {r['robot_iterations']} | {r['time_s']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of numbers: {text!r}") from None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default=",".join(REGISTRY), help="comma-separated (default: all)")
    parser.add_argument("--masses", type=_floats, default=MASSES, help="kg, comma-separated")
    parser.add_argument(
        "--weights", action="append", type=_floats, help="one R = a,k,h (repeat; default: 1s, 10,300,30, 1000s)"
    )
    parser.add_argument("--output", default=os.path.join("results", "assistants.md"), help="markdown to write")
    args = parser.parse_args()
    try:
        robots = args.robots.split(",")
        for robot in robots:
            if robot not in REGISTRY:
                raise PinstsError(f"unknown robot {robot!r}; choose among {', '.join(REGISTRY)}")
        for m in args.masses:  # the planning range, checked up front
            if not PLANNING_MASS[0] <= m <= PLANNING_MASS[1]:
                raise PinstsError(f"mass must be within the planning range {list(PLANNING_MASS)} kg, got {m:g}")
        grid = [tuple(w) for w in (args.weights or WEIGHTS)]
        for w in grid:
            if len(w) != 3:
                raise PinstsError(f"R needs 3 numbers (ankle, knee, hip), got {len(w)}")
            Situation(args.masses[0], height_for(args.masses[0]), w)
        folder = os.path.dirname(os.path.abspath(args.output))
        if not os.path.isdir(folder):
            raise PinstsError(f"folder {folder} does not exist")
    except PinstsError as e:
        sys.exit(f"assistants: error: {e}")
    start = time.perf_counter()
    rows = []
    for robot in robots:
        for weights in grid:
            for mass in args.masses:
                row = run(robot, mass, weights)
                rows.append(row)
                print(
                    f"{robot:>14} {mass:5g} kg R={_r(weights):<16} holds={row['holds']!s:5} "
                    f"max ratio {worst(row):.2f} "
                    f"it {row['human_iterations']}/{row['robot_iterations']}",
                    flush=True,
                )
    seconds = time.perf_counter() - start
    command = "python benchmarks/assistants.py " + " ".join(sys.argv[1:])
    write_text(os.path.splitext(args.output)[0] + ".json", json.dumps(rows, indent=1) + "\n")
    write_text(args.output, markdown(rows, command.strip(), seconds))
    print(f"wrote {args.output} ({seconds:.0f} s)")


if __name__ == "__main__":
    main()
