"""The ``pinsts`` command line (docs/file-formats.md). Every command has ``--help``; ``--json`` prints one
JSON object with the command's summary on stdout. Bad input ends with a one-line error on stderr and
exit status 2, and leaves no output file behind."""

from __future__ import annotations

import os

# The solver's matrices are small (tens of columns): BLAS threads only add contention, and on a busy
# two-core machine they made a Gauss-Newton step ten times slower. Before numpy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import math
import sys

from .checks import check_writable
from .engine import WORKER_TIMEOUT_S
from .errors import PinstsError
from .ilqr import Settings
from .methods import ALL_METHODS, COUPLINGS


def _finite_float(text: str, zero_ok: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value < 0 or (value == 0 and not zero_ok):
        kind = "non-negative" if zero_ok else "positive"
        raise argparse.ArgumentTypeError(f"must be a {kind} finite number, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    return _finite_float(text, zero_ok=False)


def _nonnegative_float(text: str) -> float:
    return _finite_float(text, zero_ok=True)


def _whole_number(text: str, least: int, most: int | None = None) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if most is not None and not least <= value <= most:
        raise argparse.ArgumentTypeError(f"must be in {least}..{most}, got {value}")
    if value < least:
        kind = "a non-negative whole number" if least == 0 else f"at least {least}"
        raise argparse.ArgumentTypeError(f"must be {kind}, got {value}")
    return value


def _seed(text: str) -> int:
    return _whole_number(text, 0)


def _workers(text: str) -> int:
    return _whole_number(text, 1)


def _scheduler(text: str) -> str:
    """A Dask scheduler's address: ``[protocol://]host:port`` (tcp://, tls://, ws://, inproc://)."""
    address = text.strip()
    host, _, port = address.split("://", 1)[-1].rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"not a scheduler address (host:port): {text!r}")
    return address


def _port(text: str) -> int:
    return _whole_number(text, 0, 65535)


def _dpi(text: str) -> int:
    return _whole_number(text, 20, 600)


def _seeds(text: str) -> list[int]:
    """'0,1,2,3' -> [0, 1, 2, 3]: distinct non-negative whole numbers."""
    seeds = [_seed(part) for part in text.split(",")]
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"seeds must be distinct, got {text!r}")
    return seeds


def _weights(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(x) for x in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three numbers A,K,H, got {text!r}") from None
    if len(values) != 3 or not all(math.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected three positive finite numbers A,K,H, got {text!r}")
    return values


def _progress(enabled: bool):
    """A callback drawing one tqdm bar per problem on stderr, and a function to close them."""
    if not enabled:
        return None, lambda: None
    from tqdm import tqdm

    bars = {}

    def callback(problem, iteration, state):
        bar = bars.get(problem)
        if bar is None:
            for other in bars.values():
                other.close()
            bar = bars[problem] = tqdm(desc=f"{problem:>5} iLQR", unit="it", file=sys.stderr, leave=False)
        bar.update(1)
        bar.set_postfix_str(f"cost {state.cost:.4g}", refresh=False)

    return callback, lambda: [b.close() for b in bars.values()]


def _race_phrase(race: dict | None) -> str:
    """How a raced solve ended (``Method("robust")``), for the summary line; empty for one solve."""
    if race is None:
        return ""
    other = [f"{n} {r['status']} at {r['iterations']}" for n, r in race["runs"].items() if n != race["kept"]]
    return f" (raced: kept the {race['kept']} start's solve; {', '.join(other)})"


def _plan(args):
    """The plan of ``pinsts solve``'s arguments (shared with ``pinsts simulate``): (plan, the library
    learnt from or None, its path or None, the robot's distance [m])."""
    from dataclasses import replace

    from .ilqr import Settings
    from .library import check_refined, default_library, load_library, settings_signature
    from .plan import Method, plan
    from .refine import require as require_refine
    from .robots import DEFAULT_ROBOT, REGISTRY, check_robot
    from .scene import Scene
    from .tasks.human import HumanTask, Situation
    from .tasks.robot import RobotTask

    check_robot(args.robot)
    situation = Situation(args.mass, args.height, args.weights)
    refine = getattr(args, "refine", False)
    refine_from = getattr(args, "refine_from", "primitives")
    if refine:
        require_refine()  # one line on what to install, before any solve
    if refine_from != "primitives" and not refine:
        raise PinstsError("--refine-from is a setting of --refine: add --refine")
    method = Method(args.method, refine=refine, refine_from=refine_from, **_imitation_weights(args))
    if args.robot != DEFAULT_ROBOT and method.needs_demos:
        raise PinstsError(
            f"method {method.name!r} needs demonstrations of the {args.robot} robot; the libraries hold the "
            f"{DEFAULT_ROBOT} robot's: use --method std"
        )
    check_writable(args.output)
    distance = REGISTRY[args.robot].base_distance if args.base_distance is None else args.base_distance
    scene = Scene(base_distance=distance, assistant=args.robot)
    scene.robot()  # a missing package: one line, before any solve (the plan reuses this robot)
    settings = Settings(max_iter=args.max_iter)
    human_task, robot_task = HumanTask(), RobotTask(coupling=getattr(args, "coupling", "penalty"))
    library, library_path = None, None
    if method.needs_demos or args.library:  # a --library given with std is checked all the same
        library_path = args.library or default_library(situation)
        taught = replace(robot_task, coupling="penalty")  # the libraries' demonstrations: the paper's coupling
        library = load_library(
            library_path, expect=settings_signature(human_task, taught, settings, scene)
        )
        if method.refine and method.refine_from == "neighbour":  # from the neighbour's refined solution
            check_refined(library, library_path)
    callback, close = _progress(not args.json and sys.stderr.isatty())
    try:
        p = plan(
            situation,
            method,
            library.predictor() if method.needs_demos else None,
            human_task,
            robot_task,
            settings,
            callback=callback,
            scene=scene,
        )
    finally:
        close()
    return p, library, library_path if method.needs_demos else None, distance


def cmd_solve(args) -> dict:
    from .solution import save

    p, library, library_path, distance = _plan(args)
    method = p.method
    save(args.output, p.to_solution())
    summary = {**p.summary(), "output": args.output, "library": library_path}
    summary["neighbour"] = (
        None
        if p.demo is None
        else {
            "index": library.demos.index(p.demo),
            "mass": p.demo.situation.mass,
            "height": p.demo.situation.height,
            "weights": list(p.demo.situation.weights),
        }
    )
    summary["assistant"] = {"name": args.robot, "base_distance": distance}
    if not args.json:
        print(f"robot: {args.robot}, {distance:g} m in front of the person")
        prim = summary["refined_from"]
        if prim is not None:
            print(f"human primitives: {prim['iterations']} iterations, {prim['time_s']:.2f} s, cost {prim['cost']:.4g}; "
                  "refined over full-rate controls (FDDP):")
        for name in ("human", "robot"):
            r = summary[name]
            state = "converged" if r["converged"] else f"NOT converged ({r['status']})"
            print(
                f"{name:>5}: {state} in {r['iterations']} iterations, {r['time_s']:.2f} s, cost {r['cost']:.4g}"
                + _race_phrase(r.get("race"))
            )
        f, e = summary["final"], summary["robot_effort"]
        print(
            f"  end: shank/thigh/trunk {', '.join(f'{a:.2f}' for a in f['human_segments_from_vertical_deg'])} deg "
            f"from vertical, fastest joint {f['max_joint_speed']:.3f} rad/s; robot force "
            + ("not finite" if f["force_rms_N"] is None else f"{f['force_rms_N']:.0f} N RMS")
        )
        within = "within" if e["max_ratio"] <= 1 else "BEYOND"
        print(f"  robot torques: peak {100 * e['max_ratio']:.0f}% of the URDF effort limits ({within} them)")
        for v in p.range_violations:
            print(f"  {v.phrase()}")
        for v in p.effort_violations:
            print(f"  {v.phrase()}")
        if p.demo is not None:
            n = summary["neighbour"]
            weights = (
                f"; imitation lambda_H {p.lambda_human:.4g}, lambda_R "
                + ("none (the contact coupling's robot does not imitate)" if p.lambda_robot is None else f"{p.lambda_robot:g}")
                if method.imitation and p.lambda_human is not None
                else ""
            )
            print(
                f"  neighbour: demonstration {n['index']} of {library_path} "
                f"({n['mass']:g} kg, {n['height']:g} m, R = {', '.join(f'{r:g}' for r in n['weights'])})"
                f"{weights}"
            )
        print(f"wrote {args.output}")
    return summary


def cmd_simulate(args) -> dict:
    """``pinsts simulate``: plan as ``pinsts solve`` does, then execute the plan against a person who
    differs from its prediction (``pinsts.simulate``)."""
    from .simulate import Replanning, parse_perturbations, simulate
    from .solution import save

    perturbation = parse_perturbations(args.perturb or [])  # bad ones: one line, before any solve
    replanning = Replanning(every=args.every, budget=args.budget)
    p, _, library_path, distance = _plan(args)
    execution = simulate(p, perturbation, args.execute, replanning)
    save(args.output, execution.to_solution())
    sim = execution.summary()
    summary = {
        **sim, "ok": sim["stands"], "output": args.output, "library": library_path,
        "assistant": {"name": args.robot, "base_distance": distance},
        "plan": {k: v for k, v in p.summary().items() if k in ("method", "ok", "reasons", "human", "robot", "final")},
    }
    if not sim["stands"]:
        summary["reasons"] = [r for r in sim["reasons"] if "end" in r or "moving" in r or "diverged" in r] or sim["reasons"]
    if not args.json:
        named = ", ".join(f"{k}={v:g}" for k, v in sim["perturbation"].items()) or "none"
        plan_state = "holds" if p.outcome.ok else "does NOT hold: " + "; ".join(p.outcome.reasons)
        print(f"plan ({p.method.name}): {plan_state}")
        print(f"perturbation: {named}; executed {args.execute}")
        f = sim["final"]
        print(
            f"  end: {'stands' if sim['stands'] else 'does NOT stand'}: shank/thigh/trunk "
            f"{', '.join(f'{a:.2f}' for a in f['human_segments_from_vertical_deg'])} deg from vertical, fastest joint "
            f"{f['max_joint_speed']:.3f} rad/s; peak force {sim['peak_force_N']:.0f} N"
        )
        if sim["replans"]:
            t = sim["replan_time_s"]
            its = [r["iterations"] for r in sim["replans"]]
            print(
                f"  {len(its)} replannings ({sum(its)} iterations), median {1e3 * t['median']:.1f} ms, "
                f"longest {1e3 * t['max']:.1f} ms"
            )
        elif args.execute == "replan":
            print("  no replanning: the world followed the plan")
        print(f"wrote {args.output}")
    return summary


def cmd_robots(args) -> dict:
    """``pinsts robots``: the registry of assistants, their joints and effort limits."""
    from .robots import listing

    robots = listing()
    if not args.json:
        for r in robots:
            mark = " (default)" if r["default"] else ""
            print(f"{r['name']}{mark}: {r['description']}")
            print(f"  from {r['source']}; stands {r['base_distance']:g} m in front of the person")
            if r["available"]:
                limits = ", ".join(f"{j} {t:g}" for j, t in zip(r["joints"], r["effort_limit_N_m"]))
                print(f"  {r['mass_kg']:.1f} kg; effort limits [N m]: {limits}")
            else:
                print(f"  not available: {r['reason']}")
    return {"robots": robots}


def cmd_demos(args) -> dict:
    from .experiments.run import write_library
    from .refine import RefineSettings
    from .refine import require as require_refine

    check_writable(args.output)
    if args.refine:
        require_refine()  # one line on what to install, before any solve
    library = write_library(
        args.output,
        args.experiment,
        args.count,
        args.seed,
        args.workers,
        progress=not args.json,
        scheduler=args.scheduler,
        scheduler_timeout=args.scheduler_timeout,
        refine=RefineSettings() if args.refine else None,
    )
    summary = {
        "refined": library.refined,
        "experiment": args.experiment,
        "count": len(library.demos),
        "seed": args.seed,
        "failed_candidates": library.meta["failed_candidates"],
        "output": args.output,
    }
    if not args.json:
        print(f"wrote {args.output}: {len(library.demos)} demonstrations for experiment {args.experiment}")
    return summary


def cmd_experiment(args) -> dict:
    import time

    from .experiments.report import seeds_markdown, table2_markdown
    from .experiments.run import run_experiment, run_seeds
    from .library import load_library
    from .plan import Method

    if not args.output.strip():
        raise PinstsError("the output folder is empty")
    folder = os.path.abspath(args.output)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise PinstsError(f"cannot write into {args.output}: it is a file")
    if os.path.isdir(folder):
        if not os.access(folder, os.W_OK):
            raise PinstsError(f"cannot write into {args.output}: the folder is not writable")
    else:
        check_writable(folder)
    library = load_library(args.library) if args.library else None
    method = Method("combined", **_imitation_weights(args))
    start = time.perf_counter()
    common = dict(
        tests=args.tests,
        demos=args.demos,
        workers=args.workers,
        scheduler=args.scheduler,
        scheduler_timeout=args.scheduler_timeout,
        library=library,
        imitation_weights=(method.kappa_human, method.lambda_robot),
        candidates=method.candidates,
        progress=not args.json,
    )
    if args.seeds is not None:
        result = run_seeds(args.experiment, folder, args.seeds, **common)
    else:
        result = run_experiment(args.experiment, folder, seed=args.seed, **common)
    summary = {key: result[key] for key in result if key in ("human", "robot", "shared_robot", "seeds")}
    summary["wall_time_s"] = time.perf_counter() - start
    if not args.json:
        stats = {k: v for k, v in result.items() if k in ("human", "robot", "shared_robot")}
        if args.seeds is not None:
            print(seeds_markdown(stats, args.experiment, args.seeds) if stats else "")
            written = f"seed{{{','.join(map(str, args.seeds))}}}/ and table2.md"
        else:
            print(table2_markdown(stats, args.experiment))
            written = "table2.md, table2.csv, fig2.png, results.jsonl"
        print(f"wrote {folder}{os.sep}: {written} ({summary['wall_time_s']:.0f} s)")
    return summary


def cmd_urdf(args) -> dict:
    from .anthropometry import check_subject
    from .urdf import write_urdf

    check_subject(args.mass, args.height)
    check_writable(args.output)
    try:
        write_urdf(args.output, args.agent, args.mass, args.height)
    except OSError as e:
        raise PinstsError(f"cannot write {args.output}: {e.strerror}") from None
    summary = {"agent": args.agent, "mass": args.mass, "height": args.height, "output": args.output}
    if not args.json:
        print(f"wrote {args.output} ({args.agent}, {args.mass:g} kg, {args.height:g} m)")
    return summary


def cmd_replay(args) -> dict:
    """``pinsts replay``: the live viewer, or ``--html`` to write the page and exit."""
    from .solution import load
    from .viz import serve, write_html

    if args.html is not None:
        check_writable(args.html)  # before any work
    solution = load(args.file)
    summary = {
        "file": args.file,
        "frames": len(solution.time),
        "duration_s": float(solution.time[-1] - solution.time[0]),
    }
    if args.html is not None:
        write_html(
            solution,
            args.html,
            loop=not args.no_loop,
            human_meshes=args.human_meshes,
            curves=not args.no_curves,
        )
        summary["html"] = args.html
        if not args.json:
            print(f"wrote {args.html} ({summary['frames']} frames, {summary['duration_s']:g} s)")
        return summary

    def announce(text: str) -> None:
        print(text, file=sys.stderr if args.json else sys.stdout, flush=True)

    loop = not args.no_loop
    summary.update(
        serve(
            solution, args.port, args.duration, loop=loop, announce=announce, human_meshes=args.human_meshes
        )
    )
    return summary


def cmd_plot(args) -> dict:
    """``pinsts plot``: the solution's curves over time into one image."""
    from .solution import load
    from .viz.curves import check_image_path, plot_solution

    check_image_path(args.output)  # before any work
    solution = load(args.file)
    plot_solution(solution, args.output, dpi=args.dpi)
    summary = {"file": args.file, "output": args.output, "robot": solution.has_robot, "steps": solution.T}
    if not args.json:
        print(f"wrote {args.output}")
    return summary


def cmd_export(args) -> dict:
    """``pinsts export``: the solution's arrays as CSV or OpenSim text files in one folder."""
    from .exports import check_folder, export
    from .solution import load

    check_folder(args.output)  # before any work
    solution = load(args.file)
    paths = export(solution, args.output, args.format)
    summary = {"file": args.file, "format": args.format, "output": args.output, "files": paths}
    if not args.json:
        names = ", ".join(os.path.basename(p) for p in paths)
        print(f"wrote {args.output}{os.sep}: {names}")
    return summary


class _Help(argparse.HelpFormatter):
    """Every option's help ends with its default, unless the help already says it."""

    def _get_help_string(self, action):
        text = action.help or ""
        if (
            "default" not in text
            and not any(action.default is v for v in (None, False, argparse.SUPPRESS))
            and action.option_strings
        ):
            text += " (default: %(default)s)"
        return text


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line: ``pinsts CMD: error: ...``, exit status 2; help shows
    the defaults."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _Help)
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_imitation_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--kappa",
        type=_nonnegative_float,
        help="human imitation weight relative to the neighbour's emulation cost c_d: lambda = kappa c_d "
        "[1/(rad^2 s)] (imitation and combined; default 0.1, plan.KAPPA_HUMAN)",
    )
    p.add_argument(
        "--robot-lambda",
        type=_nonnegative_float,
        help="robot imitation weight [1/(rad^2 s)] (default 1, plan.LAMBDA_ROBOT)",
    )
    p.add_argument(
        "--candidates",
        type=_workers,
        metavar="K",
        help="the neighbour is the one of the K nearest demonstrations whose warm start costs least on this "
        "problem, one rollout each (default 12, plan.CANDIDATES; 1 is the paper's 1-NN)",
    )


def _add_seed_and_workers(p: argparse.ArgumentParser, several: bool = False) -> None:
    """--seed and --workers; with ``several``, --seeds as the alternative to --seed."""
    seeds = p.add_mutually_exclusive_group() if several else p
    seeds.add_argument("--seed", type=_seed, default=0, help="random seed, a non-negative whole number")
    if several:
        seeds.add_argument(
            "--seeds",
            type=_seeds,
            metavar="S,S,...",
            help="several seeds, each into DIR/seed<S>/ (resumable), and Table II over them in DIR/table2.md",
        )
    p.add_argument(
        "--workers",
        type=_workers,
        default=None,
        help="parallel processes (default: all cores, at most one per problem)",
    )
    p.add_argument(
        "--scheduler",
        type=_scheduler,
        metavar="ADDRESS",
        help="run the solves on the workers of this Dask scheduler (e.g. tcp://10.0.0.5:8786; "
        "pip install 'pinsts[cluster]') instead of local processes; the files are the same",
    )
    p.add_argument(
        "--scheduler-timeout",
        type=_positive_float,
        default=WORKER_TIMEOUT_S,
        metavar="SECONDS",
        help="with --scheduler: how long its first worker is waited for; without one by then, exit (status 2)",
    )


def _imitation_weights(args) -> dict:
    """The ``plan.Method`` keywords the command line set (the defaults stand for the others)."""
    weights = {"kappa_human": args.kappa, "lambda_robot": args.robot_lambda, "candidates": args.candidates}
    return {k: v for k, v in weights.items() if v is not None}


# command -> (its line in ``pinsts --help``, the description in ``pinsts COMMAND --help``)
_ABOUT = {
    "urdf": (
        "write an anthropometric URDF (Table I) for a human or the robot",
        (
            "Generate a planar five-link URDF from a total mass and height (paper Table I: "
            "segment lengths and masses in proportion, inertias scaled from the 80 kg / 1.8 m reference)."
        ),
    ),
    "solve": (
        "plan an assisted sit-to-stand: human assistance prediction, then the robot controller",
        (
            "Solve the human assistance prediction (eq. 7) and the robot controller (eq. 8) "
            "for one person by batch iLQR over control primitives, and write the solution file (.npz). "
            "Methods: std (cold start), warm (1-NN warm start), imitation (imitation term, eq. 9), "
            "combined (both); the last three use a demonstration library."
        ),
    ),
    "demos": (
        "build a demonstration library: solve the standard problems for N situations",
        (
            "Solve the standard problems (no imitation) for N seeded situations of an experiment "
            "and store situations, CP weights of both problems and projected joint angles (eq. 12)."
        ),
    ),
    "experiment": (
        "run Experiment 1 or 2 of the paper: Table II and Fig. 2",
        (
            "Run the paper's four methods (std, warm, imitation, combined) and ours (robust) on seeded test "
            "situations, appending each finished test to DIR/results.jsonl (an interrupted run resumes), then write "
            "DIR/table2.md, table2.csv and fig2.png."
        ),
    ),
    "simulate": (
        "execute a plan against a person who differs from its prediction: open-loop or replanning",
        (
            "Plan as pinsts solve does, then simulate the plan on the coupled plant against a person who differs "
            "from the prediction (--perturb: a weaker joint, a late start, another mass, a push on the trunk), the "
            "person running its own law (its predicted torques and its posture-holding gravity torque). "
            "--execute open-loop applies the robot's plan as it was made; --execute replan re-solves the robot "
            "problem from the measured state of both agents over the remaining horizon every --every steps, "
            "warm-started from the previous plan shifted in time, --budget iterations each. Writes the executed "
            "motion as a solution file (its meta holds the perturbation and the replannings; pinsts replay shows "
            "the push). Exit status 3 when the person does not end standing."
        ),
    ),
    "robots": (
        "list the assistants --robot can name, with their joints and effort limits",
        (
            "The registry of robots: anthropometric (the paper's Table I robot, the default) and talos "
            "(example-robot-data's Talos reduced to its sagittal chain, both sides mirrored)."
        ),
    ),
    "replay": (
        "show a solution in meshcat (live on 127.0.0.1, or as a self-contained HTML page)",
        (
            "Replay both agents of a solution file: human blue, robot orange, CoM spheres, the "
            "ground, a chair and the hand force as an arrow (1 m per 500 N). Without --html, serves a live "
            "meshcat viewer on 127.0.0.1 only, prints its URL and loops the motion in real time until Ctrl-C. "
            "The --html page has the curves of pinsts plot below the scene."
        ),
    ),
    "plot": (
        "draw a solution's curves: joint angles, torques per kg with their limits, the hand force",
        (
            "Draw, over time, the joint angles of the person (the human assistance prediction and the "
            "person the robot controller executes) and of the robot, their joint torques per kg of the "
            "person's body mass with the URDF effort limits, and the interaction force on the hand (the predicted F* and "
            "the robot problem's F') in % of body weight, into one image (.png, .svg or .pdf), written "
            "atomically."
        ),
    ),
    "export": (
        "export a solution as CSV files or OpenSim .mot/.sto files",
        (
            "Write the solution's arrays into the folder DIR: --format csv: knots.csv (angles, velocities), "
            "steps.csv (torques, forces), constants.csv and meta.json, units in every header, numbers "
            "that read back exactly; --format opensim: joint angles in degrees as .mot and torques and hand "
            "forces as .sto (OpenSim's plain-text Storage format; OpenSim is not needed). DIR is written "
            "whole or not at all; an earlier export's folder is replaced, any other existing folder refused."
        ),
    ),
}


def _command(sub, name: str, func) -> argparse.ArgumentParser:
    """The parser of command ``name`` (its texts from ``_ABOUT``), run by ``func(args) -> summary dict``;
    ``build_parser`` adds its ``--json``."""
    help, description = _ABOUT[name]
    p = sub.add_parser(name, help=help, description=description)
    p.set_defaults(func=func)
    return p


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="pinsts",
        description="Robot-assisted sit-to-stand by optimal control (emulation + imitation).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = _command(sub, "urdf", cmd_urdf)
    p.add_argument("--agent", choices=["human", "robot"], required=True, help="which agent")
    p.add_argument("--mass", type=float, required=True, help="total body mass [kg], 20 to 300")
    p.add_argument("--height", type=float, required=True, help="body height [m], 1.0 to 2.5")
    p.add_argument("--output", required=True, help="URDF file to write (written atomically)")

    p = _command(sub, "solve", cmd_solve)
    p.add_argument("--mass", type=float, required=True, help="body mass [kg], 60 to 100 (the planning range)")
    p.add_argument("--height", type=float, required=True, help="body height [m], 1.6 to 2.0")
    p.add_argument(
        "--weights",
        type=_weights,
        required=True,
        metavar="A,K,H",
        help="disability: torque cost weights of ankle, knee, hip, each in [1, 1e4]; 1 = healthy, 1e4 = severe",
    )
    p.add_argument(
        "--method",
        choices=list(ALL_METHODS),
        default="std",
        help="how demonstrations are used: the paper's std, warm, imitation, combined, or robust (ours: "
        "combined raced against std's cold start on a second thread, the solve of fewer iterations kept, "
        "so the memory can only shorten a solve)",
    )
    p.add_argument(
        "--library",
        help="demonstration library (.npz), for warm, imitation and combined (checked with std too); "
        "default: the shipped one, Experiment 1's for an 80 kg, 1.8 m subject, else Experiment 2's",
    )
    _add_imitation_arguments(p)
    p.add_argument(
        "--robot",
        default="anthropometric",
        help="the assistant (pinsts robots lists them): anthropometric (the paper's) or talos",
    )
    p.add_argument(
        "--coupling",
        choices=list(COUPLINGS),
        default="penalty",
        help="how the robot holds the hand in the robot controller: penalty (the paper's: the force a decision "
        "variable, tied to the hand by a spring-damper and the cost) or contact (a closed chain: the hand held "
        "by the gripper as a bilateral constraint, the force the constraint's; runs on the Python path, "
        "seconds per plan)",
    )
    p.add_argument(
        "--base-distance",
        type=_positive_float,
        default=None,
        help="robot in front of the human [m] (default: the robot's, 0.5 for anthropometric, 0.7 for talos)",
    )
    p.add_argument(
        "--max-iter",
        type=_workers,
        default=Settings.max_iter,
        help=f"iteration cap of each problem (default {Settings.max_iter}); a plan that reaches it does not hold",
    )
    p.add_argument(
        "--refine",
        action="store_true",
        help="re-solve the human prediction over full-rate controls (Crocoddyl's FDDP on the same cost, from "
        "the primitives' solution; needs pip install 'pinsts[refine]'); the robot follows the refined prediction",
    )
    p.add_argument(
        "--refine-from",
        choices=["primitives", "neighbour"],
        default="primitives",
        help="the refinement's warm start: the primitives' solution (default), or the neighbour's refined "
        "solution retargeted to this body (a library made with pinsts demos --refine)",
    )
    p.add_argument("--output", required=True, help="solution file to write (.npz, written atomically)")

    p = _command(sub, "simulate", cmd_simulate)
    p.add_argument("--mass", type=float, required=True, help="body mass [kg] of the prediction, 60 to 100")
    p.add_argument("--height", type=float, required=True, help="body height [m], 1.6 to 2.0")
    p.add_argument(
        "--weights", type=_weights, required=True, metavar="A,K,H",
        help="disability: torque cost weights of ankle, knee, hip, each in [1, 1e4]",
    )
    p.add_argument("--method", choices=list(ALL_METHODS), default="std", help="how the plan is made (as pinsts solve)")
    p.add_argument("--library", help="demonstration library (.npz), as pinsts solve")
    _add_imitation_arguments(p)
    p.add_argument("--robot", default="anthropometric", help="the assistant (pinsts robots lists them)")
    p.add_argument("--base-distance", type=_positive_float, default=None, help="robot in front of the human [m] (default: the robot's)")
    p.add_argument("--max-iter", type=_workers, default=Settings.max_iter, help="iteration cap of each problem of the plan")
    p.add_argument(
        "--perturb", action="append", metavar="NAME=VALUE",
        help="how the person differs (repeat to combine): ankle-weaker, knee-weaker, hip-weaker=FRACTION in [0, 1) "
        "(that joint's torque times 1 - FRACTION); delay=SECONDS in [0, 0.5] (holds still that long first); "
        "mass=FACTOR in [0.8, 1.2] (the real body's mass over the predicted one, same height); push=NEWTONS, "
        "|N| <= 300 (horizontal on the trunk's CoM for 0.2 s from t = 0.6 s, positive backwards); default none",
    )
    p.add_argument("--execute", choices=["open-loop", "replan"], default="replan", help="how the robot executes the plan")
    p.add_argument(
        "--every", type=_workers, default=1, metavar="K",
        help="replan every K control steps of 20 ms (default 1; docs/design.md, Closed-loop execution)",
    )
    p.add_argument("--budget", type=_workers, default=1, help="Gauss-Newton iterations per replanning (default 1)")
    p.add_argument("--output", required=True, help="simulation file to write (.npz, the solution schema, atomically)")

    p = _command(sub, "robots", cmd_robots)

    p = _command(sub, "demos", cmd_demos)
    p.add_argument("--experiment", type=int, choices=[1, 2], required=True)
    p.add_argument("--count", type=_workers, default=15, help="number of demonstrations (default 15)")
    p.add_argument(
        "--refine",
        action="store_true",
        help="also store each demonstration's human solution refined over full-rate controls (the warm start "
        "of solve --refine; needs pip install 'pinsts[refine]')",
    )
    _add_seed_and_workers(p)
    p.add_argument("--output", required=True, help="library file to write (.npz)")

    p = _command(sub, "experiment", cmd_experiment)
    p.add_argument("--experiment", type=int, choices=[1, 2], required=True)
    p.add_argument("--tests", type=_workers, default=100, help="number of test situations (default 100)")
    p.add_argument("--demos", type=_workers, default=15, help="number of demonstrations (default 15)")
    _add_seed_and_workers(p, several=True)
    p.add_argument(
        "--library",
        help="demonstration library (.npz) made with this run's settings; default: DIR/demos.npz if "
        "present, else the shipped library when it is the one this run would build, else one is built",
    )
    _add_imitation_arguments(p)
    p.add_argument("--output", required=True, metavar="DIR", help="output folder")

    p = _command(sub, "replay", cmd_replay)
    p.add_argument("file", help="solution file (.npz) from pinsts solve, or a simulation file from pinsts simulate")
    p.add_argument("--html", metavar="FILE.html", help="write an offline animated HTML page and exit")
    p.add_argument(
        "--port",
        type=_port,
        default=None,
        help="web port of the live viewer (default 7000, else any free one)",
    )
    p.add_argument(
        "--duration", type=_nonnegative_float, default=None, help="quit the live viewer after SECONDS"
    )
    p.add_argument("--no-loop", action="store_true", help="play the motion once instead of looping")
    p.add_argument(
        "--human-meshes",
        action="store_true",
        help="draw the human with example-robot-data's human_description meshes, scaled to its Table I "
        "segment lengths, instead of capsules",
    )
    p.add_argument(
        "--no-curves",
        action="store_true",
        help="with --html: leave out the curves panel below the scene (the figure of pinsts plot)",
    )
    p = _command(sub, "plot", cmd_plot)
    p.add_argument("file", help="solution file (.npz) from pinsts solve")
    p.add_argument("--output", required=True, help="image to write: .png, .svg or .pdf (written atomically)")
    p.add_argument("--dpi", type=_dpi, default=100, help="pixels per inch of a .png, 20 to 600")

    p = _command(sub, "export", cmd_export)
    p.add_argument("file", help="solution file (.npz) from pinsts solve")
    p.add_argument(
        "--format",
        choices=["csv", "opensim"],
        required=True,
        help="csv: knots.csv, steps.csv, constants.csv, meta.json; opensim: .mot (joint angles), "
        ".sto (joint torques, hand forces)",
    )
    p.add_argument(
        "--output",
        required=True,
        metavar="DIR",
        help="folder to write (created, or an earlier export's folder replaced)",
    )
    for command in sub.choices.values():  # last in every command's help
        command.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    return parser


INTERRUPTED = {
    "demos": "interrupted; the solved demonstrations are kept in OUTPUT.journal: rerun the same command to resume",
    "experiment": "interrupted; the finished tests are kept in the folder's results.jsonl: "
    "rerun the same command to resume",
    "replay": "interrupted",
}


def _join_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``--weights -1,10,10`` as ``--weights=-1,10,10``: argparse takes a value that starts with '-' and
    is not a plain number for an option, and says "expected one argument"; joined, the value reaches
    its own check and its one-line message."""
    takes_value = {
        option
        for action in parser._subparsers._group_actions[0].choices.values()
        for a in action._actions
        if a.nargs is None and a.option_strings
        for option in a.option_strings
    }
    out = []
    for arg in argv:
        if out and out[-1] in takes_value and arg[:1] == "-" and arg[1:2] in set("0123456789.,"):
            out[-1] = f"{out[-1]}={arg}"
        else:
            out.append(arg)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(_join_negative_values(parser, argv))
    try:
        summary = args.func(args)
    except PinstsError as e:
        print(f"pinsts {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"pinsts {args.command}: {INTERRUPTED.get(args.command, 'interrupted; nothing was written')}",
            file=sys.stderr,
        )
        return 130
    if getattr(args, "json", False):
        print(json.dumps(summary))
    if summary.get("ok") is False:  # a plan (a simulation) was written but does not hold (exit status 3)
        what = "the person does not end standing" if args.command == "simulate" else "the plan does not hold"
        print(
            f"pinsts {args.command}: {what}: {'; '.join(summary['reasons'])}; "
            f"wrote {summary['output']} anyway (its meta says so)",
            file=sys.stderr,
        )
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
