"""The paper's experiments (Section IV, Table II, Fig. 2; docs/design.md, Conventions: experiments).

- Experiment 1: m = 80 kg, h = 1.8 m; demonstrations draw each R_j from {1, 10, 100, 1000, 10000},
  tests draw R_j log-uniformly in [1, 1e4]; 1-NN on log10 R.
- Experiment 2: demonstrations also draw m from {60, ..., 100} kg and h from {1.6, ..., 2.0} m, tests
  draw them uniformly in [60, 100] and [1.6, 2.0]; 1-NN on normalised (log10 R, m, h).

Every test runs the four methods, each its whole pipeline (its own human solution feeds its own robot
problem). Random draws are seeded: demonstrations from ``default_rng([seed, experiment, 0])``, tests from
``default_rng([seed, experiment, 1])``. A finished test is appended to ``results.jsonl`` at once, so an
interrupted run resumes where it stopped; once every test is done the file is rewritten in test order
(atomically, each line as it was), and the tables and the figure are made from the records sorted by
test index.
"""

from __future__ import annotations

import json
import os
import shutil
from concurrent.futures import as_completed

import numpy as np
import pinocchio

from . import __version__
from .atomic import write_atomic, write_text
from .checks import check_fields, first_difference, is_int, is_number
from .demonstration import DEMO_ARRAYS, Demonstration, situation_vector
from .engine import executor
from .errors import PinstsError
from .ilqr import Settings
from .library import SHIPPED, Library, check_settings, load_library, save_library, settings_signature
from .plan import CANDIDATES, KAPPA_HUMAN, LAMBDA_ROBOT, METHODS, Method, demonstration, plan, plan_robot
from .scene import Scene
from .situation import Situation
from .tasks.human import HumanTask
from .tasks.robot import RobotTask

R_LEVELS = (1.0, 10.0, 100.0, 1000.0, 10000.0)
MASS_LEVELS = (60.0, 70.0, 80.0, 90.0, 100.0)
HEIGHT_LEVELS = (1.6, 1.7, 1.8, 1.9, 2.0)
FIG2_ITERATION = 60  # Fig. 2 normalises by the lowest cost any method reached at this iteration
PROBLEMS = ("human", "robot")
# the robot's methods on one robot problem, the one that follows std's human solution (equal work)
SHARED = "shared_robot"
CLIP = 1e5  # Fig. 2's y-axis ends there


def _check_experiment(experiment: int) -> None:
    if experiment not in (1, 2):
        raise PinstsError(f"experiment must be 1 or 2, got {experiment}")


def distinct_situations(experiment: int) -> int:
    """How many distinct demonstration situations the experiment's levels allow (5 per variable)."""
    _check_experiment(experiment)
    return 5 ** (3 if experiment == 1 else 5)


def _check_seed(seed) -> None:
    if not is_int(seed) or seed < 0:
        raise PinstsError(f"a seed must be a non-negative whole number, got {seed!r}")


def _check_demo_count(experiment: int, count: int) -> None:
    """A library of ``count`` demonstrations must be possible: at least one, at most the levels allow."""
    if count < 1:
        raise PinstsError(f"a library needs at least one demonstration, got count={count}")
    levels = distinct_situations(experiment)
    if count > levels:
        raise PinstsError(
            f"experiment {experiment} has only {levels} distinct demonstration situations, got count={count}"
        )


def demo_situations(experiment: int, count: int, seed: int) -> list[Situation]:
    """The candidate demonstration situations, in order (discrete levels, Section IV), all distinct: a
    draw that repeats an earlier one is skipped (the solve is deterministic, so a repeat would be a copy
    of a demonstration; seed 0 of Experiment 1 drew two repeats among its first 15)."""
    levels = distinct_situations(experiment)
    if count > levels:
        raise PinstsError(f"experiment {experiment} has only {levels} distinct demonstration situations")
    _check_seed(seed)
    rng = np.random.default_rng([seed, experiment, 0])
    out, seen = [], set()
    while len(out) < count:
        R = tuple(float(r) for r in rng.choice(R_LEVELS, size=3))
        if experiment == 1:
            s = Situation(80.0, 1.8, R)
        else:
            s = Situation(float(rng.choice(MASS_LEVELS)), float(rng.choice(HEIGHT_LEVELS)), R)
        if s not in seen:
            seen.add(s)
            out.append(s)
    return out


def test_situations(experiment: int, count: int, seed: int) -> list[Situation]:
    """The test situations, in order (continuous ranges, Section IV)."""
    _check_experiment(experiment)
    _check_seed(seed)
    rng = np.random.default_rng([seed, experiment, 1])
    out = []
    for _ in range(count):
        R = tuple(float(r) for r in 10.0 ** rng.uniform(0.0, 4.0, size=3))
        if experiment == 1:
            out.append(Situation(80.0, 1.8, R))
        else:
            out.append(Situation(float(rng.uniform(60.0, 100.0)), float(rng.uniform(1.6, 2.0)), R))
    return out


def _solve_demo(args):
    situation, human_task, robot_task, settings = args
    p = plan(situation, "std", None, human_task, robot_task, settings)
    return (demonstration(p) if p.converged else None), p.summary()


JOURNAL = "pinsts-demos-journal"  # the journal's format (first line), docs/file-formats.md


def journal_path(output: str) -> str:
    """Where a library being built into ``output`` keeps its journal: ``output + '.journal'``."""
    return os.fspath(output) + ".journal"


def _journal_header(experiment: int, seed: int, signature: dict) -> dict:
    return {"format": JOURNAL, "version": 1, "experiment": experiment, "seed": seed, **signature}


def _journal_line(index: int, situation: Situation, demo) -> str:
    """One solved candidate as a JSON line: its index in the candidate stream, its situation, and the
    demonstration's arrays (None: it did not converge). JSON floats are exact (shortest repr)."""
    record = {"candidate": index, "situation": situation_vector(situation).tolist()}
    record["demo"] = None if demo is None else {k: getattr(demo, k).tolist() for k in DEMO_ARRAYS}
    return json.dumps(record) + "\n"


def read_journal(path: str, header: dict, candidates: list[Situation]) -> dict:
    """The candidates a journal holds, ``{index: Demonstration or None}`` (None: did not converge). A
    last line without its newline (torn by an interruption) is ignored; a journal of other settings
    or other candidates, or a line that is not a solved candidate, is a one-line PinstsError."""
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().split("\n")[:-1]  # after the last newline: a torn line or nothing
    except (OSError, UnicodeDecodeError) as e:
        raise PinstsError(f"cannot read {path} ({type(e).__name__})") from None
    try:
        stored = json.loads(lines[0]) if lines else None
    except (json.JSONDecodeError, RecursionError):
        stored = None
    if not isinstance(stored, dict) or stored.get("format") != JOURNAL:
        raise PinstsError(f"{path} is not a pinsts demonstration journal; remove it or use another output")
    diff = first_difference(stored, header)
    if diff is not None:
        raise PinstsError(
            f"{path} is the journal of a library with {diff[0]} = {diff[1]!r:.60}, this run has "
            f"{diff[2]!r:.60}; remove it or use another output"
        )
    out = {}
    for number, line in enumerate(lines[1:], start=2):
        try:
            r = json.loads(line)
            i = r["candidate"]
            ok = is_int(i) and 0 <= i < len(candidates)
            ok = ok and np.array_equal(r["situation"], situation_vector(candidates[i]))
            demo = r["demo"]
            if ok and demo is not None:
                demo = Demonstration(candidates[i], *(np.array(demo[k], dtype=float) for k in DEMO_ARRAYS))
                ok = all(np.all(np.isfinite(getattr(demo, k))) for k in DEMO_ARRAYS)
        except (json.JSONDecodeError, RecursionError, KeyError, TypeError, ValueError):
            ok = False
        if not ok:
            raise PinstsError(f"{path}: line {number} is not a solved candidate of this library")
        out[i] = demo
    return out


def _window(candidates: list, solved: dict, count: int) -> tuple[list[int], bool]:
    """The candidates still to solve, and whether the library is decided. The library is the first
    ``count`` candidates (in stream order) that converged; the window is the shortest prefix of the
    stream that would hold ``count`` of them if every unsolved candidate in it converged."""
    todo, possible = [], 0
    for i in range(len(candidates)):
        if i not in solved:
            todo.append(i)
        if i not in solved or solved[i] is not None:
            possible += 1
        if possible == count:
            break
    return todo, not todo


def build_library(
    experiment: int,
    count: int = 15,
    seed: int = 0,
    workers: int | None = None,
    human_task: HumanTask = HumanTask(),
    robot_task: RobotTask = RobotTask(),
    settings: Settings = Settings(),
    progress: bool = False,
    scheduler: str | None = None,
    journal: str | None = None,
    stop_after: int | None = None,
) -> Library:
    """Solve the standard problems for ``count`` demonstration situations: on ``workers`` local
    processes, or on the Dask cluster at ``scheduler`` (``engine.executor``).

    The library is the first ``count`` candidates of the seeded stream (``demo_situations``) that
    converge; the others are replaced by the next ones. With ``journal`` (a path, e.g.
    ``journal_path(output)``) every solved candidate is appended to it as it finishes, and a journal
    left by an interrupted build is read first: its candidates are not solved again. The library does
    not depend on where, in which order or in how many runs its candidates were solved.
    ``stop_after``: raise KeyboardInterrupt after that many newly solved candidates (to test resuming).
    """
    _check_demo_count(experiment, count)
    _check_seed(seed)
    candidates = demo_situations(experiment, min(3 * count, distinct_situations(experiment)), seed)
    header = _journal_header(experiment, seed, settings_signature(human_task, robot_task, settings))
    solved = {}
    if journal is not None and os.path.exists(journal):
        _drop_torn_tail(journal)
        # the whole stream: a journal of a larger library holds later candidates (the stream is the same)
        stream = demo_situations(experiment, distinct_situations(experiment), seed)
        solved = {i: d for i, d in read_journal(journal, header, stream).items() if i < len(candidates)}
    todo, decided = _window(candidates, solved, count)
    new, out, bar = 0, None, None
    try:
        with executor(min(workers or os.cpu_count() or 1, count), scheduler) as pool:
            bar = _bar(count, f"demos exp{experiment}", "demo", progress, sum(d is not None for d in solved.values()))
            if journal is not None:  # opened once the workers are there (a refusal writes nothing)
                out = open(journal, "a", encoding="utf-8")
                if not solved:
                    out.truncate(0)
                    out.write(json.dumps(header) + "\n")
            while not decided:
                jobs = {pool.submit(_solve_demo, (candidates[i], human_task, robot_task, settings)): i for i in todo}
                for job in as_completed(jobs):  # each as it finishes; the library is put in order below
                    i, (demo, _) = jobs[job], job.result()
                    solved[i] = demo
                    if out is not None:
                        out.write(_journal_line(i, candidates[i], demo))
                        out.flush()
                        os.fsync(out.fileno())
                    bar.update(demo is not None)
                    new += 1
                    if stop_after is not None and new >= stop_after:
                        raise KeyboardInterrupt
                todo, decided = _window(candidates, solved, count)
    finally:
        if bar is not None:
            bar.close()
        if out is not None:
            out.close()
    chosen = [i for i in sorted(solved) if solved[i] is not None][:count]  # _window: no gap before
    if len(chosen) < count:
        raise PinstsError(f"only {len(chosen)} of {count} demonstrations converged")
    demos, last = [solved[i] for i in chosen], chosen[-1]
    meta = {
        "experiment": experiment,
        "seed": seed,
        "count": count,
        "failed_candidates": sum(solved[i] is None for i in range(last)),
        "metric": "log" if experiment == 1 else "normalised",
        **settings_signature(human_task, robot_task, settings),
        "versions": {"pinsts": __version__, "pinocchio": pinocchio.__version__, "numpy": np.__version__},
    }
    return Library(tuple(demos), meta)


def _bar(total: int, desc: str, unit: str, enabled: bool, done: int = 0):
    """A tqdm bar on stderr; ``done`` items finished before (a resumed run) do not count in its rate."""
    from tqdm import tqdm

    return tqdm(total=total, initial=done, desc=desc, unit=unit, disable=not enabled, leave=False)


def _record(r) -> dict:
    return {**r.summary(), "costs": [float(c) for c in r.costs]}


def _run_test(args) -> dict:
    index, situation, library, human_task, robot_task, settings, weights = args
    predictor = library.predictor()
    record = {
        "test": index,
        "situation": {"mass": situation.mass, "height": situation.height, "weights": list(situation.weights)},
        "methods": {},
        "ok": {},
    }
    plans = {}
    for name in METHODS:
        method = Method(name, kappa_human=weights[0], lambda_robot=weights[1], candidates=weights[2])
        p = plans[name] = plan(situation, method, predictor, human_task, robot_task, settings)
        record["methods"][name] = {"human": _record(p.human), "robot": _record(p.robot)}
        record["ok"][name] = p.outcome.ok  # the plan holds (outcome.py)
    record["neighbour"] = library.demos.index(plans["combined"].demo)  # the chosen one (plan.choose_neighbour)
    # every robot method once more, on the robot problem that follows std's human solution
    base = plans["std"]
    body = Scene().human(situation.mass, situation.height)
    record[SHARED] = {"std": record["methods"]["std"]["robot"]}
    for name in METHODS[1:]:
        p = plans[name]
        _, rres = plan_robot(body, base.human_ocp, base.human, p.method, p.neighbour, human_task, robot_task, settings)
        record[SHARED][name] = _record(rres)
    return record


def _config(experiment, tests, seed, library_meta: dict, count: int, signature: dict, weights) -> dict:
    return {
        "experiment": experiment,
        "tests": tests,
        "seed": seed,
        "imitation": {"kappa_human": weights[0], "lambda_robot": weights[1]},
        "neighbour": {"candidates": weights[2]},  # plan.Method.candidates (None: the whole library)
        "library": {
            "experiment": library_meta.get("experiment"),
            "seed": library_meta.get("seed"),
            "count": count,
        },
        **signature,
    }


def _check_library(library: Library, experiment: int, signature: dict, name: str) -> None:
    """The one rule for libraries (``memory.check_settings``), and a library of this experiment."""
    check_settings(library, signature, name)
    if library.meta.get("experiment") not in (None, experiment):
        raise PinstsError(
            f"{name} is a library of experiment {library.meta['experiment']}, this is experiment {experiment}"
        )


def _cost(v) -> bool:
    """A cost: a number, possibly infinite (a rollout that diverged), not NaN."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v


def _problem_record(r) -> bool:
    return isinstance(r, dict) and all(
        (
            is_int(r.get("iterations")) and r["iterations"] >= 0,
            isinstance(r.get("converged"), bool),
            is_number(r.get("time_s")),
            _cost(r.get("cost")),
            isinstance(r.get("costs"), list) and len(r["costs"]) > 0 and all(_cost(c) for c in r["costs"]),
        )
    )


RECORD_TYPES = {
    "test": lambda v: is_int(v) and v >= 0,
    "situation": lambda v: (
        isinstance(v, dict)
        and is_number(v.get("mass"))
        and is_number(v.get("height"))
        and isinstance(v.get("weights"), list)
        and len(v["weights"]) == 3
        and all(is_number(r) for r in v["weights"])
    ),
    "methods": lambda v: (
        isinstance(v, dict)
        and all(
            isinstance(v.get(m), dict) and all(_problem_record(v[m].get(p)) for p in PROBLEMS)
            for m in METHODS
        )
    ),
    "neighbour": lambda v: is_int(v) and v >= 0,
}


def read_results(folder: str) -> list[dict]:
    """The finished tests of an experiment folder, sorted by test index. A last line without its newline
    (torn by an interruption: that test runs again) is ignored; any other line that is not a complete
    test record is a one-line PinstsError."""
    path = os.path.join(folder, "results.jsonl")
    if not os.path.exists(path):
        return []
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().split("\n")
    except (OSError, UnicodeDecodeError) as e:
        raise PinstsError(f"cannot read {path} ({type(e).__name__})") from None
    records = {}
    for number, line in enumerate(lines[:-1], start=1):  # lines[-1]: after the last newline
        try:
            r = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            raise PinstsError(f"{path}: line {number} is not JSON") from None
        check_fields(path, f"line {number}", r, RECORD_TYPES)
        records[r["test"]] = r
    return [records[k] for k in sorted(records)]


def _drop_torn_tail(path: str) -> None:
    """Cut a last line that an interruption left without its newline (that test runs again)."""
    if not os.path.exists(path):
        return
    with open(path, "rb+") as f:
        data = f.read()
        if data and not data.endswith(b"\n"):
            f.truncate(data.rfind(b"\n") + 1)


def _sort_by_test(path: str) -> None:
    """Rewrite a complete ``results.jsonl`` in test order, atomically (the journal is written in the
    order the tests finish; in test order two runs' files compare line by line). The lines are kept
    byte for byte."""
    with open(path, encoding="utf-8") as f:
        lines = f.read().splitlines(keepends=True)
    ordered = sorted(lines, key=lambda line: json.loads(line)["test"])
    if ordered != lines:
        write_text(path, "".join(ordered))


def _read_config(path: str) -> dict:
    try:
        with open(path, encoding="utf-8") as f:
            config = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise PinstsError(f"{path} is not a readable experiment config ({type(e).__name__})") from None
    check_fields(path, "the config", config, {"tests": lambda v: is_int(v) and v >= 1})
    return config


def _check_folder(output: str, config: dict, experiment: int, seed: int, situations) -> dict | None:
    """Check an existing experiment folder against this run before anything is written: its
    config (the same settings; at most as many tests as this run asks), its results (valid records of
    these test situations). Returns the stored config, or None for a new folder."""
    config_path = os.path.join(output, "config.json")
    if not os.path.exists(config_path):
        if os.path.exists(os.path.join(output, "results.jsonl")):
            raise PinstsError(f"{output} holds results.jsonl but no config.json; use another output folder")
        return None
    old = _read_config(config_path)
    diff = first_difference(
        {k: v for k, v in old.items() if k != "tests"}, {k: v for k, v in config.items() if k != "tests"}
    )
    if diff is not None:
        name, stored, wanted = diff
        raise PinstsError(
            f"{output} holds an experiment with {name} = {stored!r:.60}, this run has {wanted!r:.60}; "
            "use another output folder or the same settings"
        )
    if config["tests"] < old["tests"]:
        raise PinstsError(
            f"{output} holds an experiment of {old['tests']} tests; "
            f"run it with --tests {old['tests']} or more"
        )
    for r in read_results(output):
        s = r["situation"]
        if r["test"] >= old["tests"] or not np.allclose(
            [s["mass"], s["height"], *s["weights"]],
            [situations[r["test"]].mass, situations[r["test"]].height, *situations[r["test"]].weights],
            rtol=1e-12,
        ):
            raise PinstsError(f"{output}/results.jsonl: test {r['test']} is not a test of this experiment")
    return old


def _shipped_library(experiment: int, count: int, seed: int, signature: dict) -> str | None:
    """The shipped library's path if it is the one this run would build (same experiment, seed, count
    and settings), else None."""
    path = SHIPPED.get(experiment)
    if path is None or not os.path.exists(path):
        return None
    meta = load_library(path).meta
    same = (meta.get("experiment"), meta.get("seed"), meta.get("count")) == (experiment, seed, count)
    return path if same and first_difference({k: meta.get(k) for k in signature}, signature) is None else None


def run_experiment(
    experiment: int,
    output: str,
    tests: int = 100,
    demos: int = 15,
    seed: int = 0,
    workers: int | None = None,
    library: Library | None = None,
    human_task: HumanTask = HumanTask(),
    robot_task: RobotTask = RobotTask(),
    settings: Settings = Settings(),
    imitation_weights: tuple[float, float] | None = None,
    candidates: int | None = CANDIDATES,
    progress: bool = False,
    stop_after: int | None = None,
    scheduler: str | None = None,
) -> dict:
    """Run (or resume, or extend to more tests) an experiment into the folder ``output``; returns the
    summary statistics.

    Everything is checked before anything is written: the arguments, the library (the settings of
    this run, this experiment), and an existing folder's config (the same settings, at most ``tests``
    tests), library and results; a refusal names the setting that differs. Without ``library``, the
    folder's ``demos.npz`` is used, else the shipped library when it is the one this run would build,
    else one is built. ``imitation_weights`` = (kappa_human, lambda_robot) of ``plan.Method``, its
    defaults if None; ``candidates`` is ``plan.Method.candidates``. ``stop_after`` stops after that many
    newly finished tests (to test resuming). The tests (and a library built here) run on ``workers``
    local processes, or on the Dask cluster at ``scheduler`` (``engine.executor``); each finished test
    is appended as it comes, and the files are the same either way (made from the records by index).
    """
    _check_experiment(experiment)
    if not is_int(tests) or tests < 1:
        raise PinstsError(f"an experiment needs at least one test, got {tests}")
    _check_demo_count(experiment, demos)
    _check_seed(seed)
    weights = (*(imitation_weights or (KAPPA_HUMAN, LAMBDA_ROBOT)), candidates)
    Method("combined", kappa_human=weights[0], lambda_robot=weights[1], candidates=candidates)  # checks them
    signature = settings_signature(human_task, robot_task, settings)
    demos_path = os.path.join(output, "demos.npz")
    if os.path.exists(output) and not os.path.isdir(output):
        raise PinstsError(f"cannot write into {output}: it is a file")
    if library is not None:
        _check_library(library, experiment, signature, "the library")
    elif os.path.exists(demos_path):
        library = load_library(demos_path, expect=signature)
        _check_library(library, experiment, signature, demos_path)
        if len(library.demos) != demos or library.meta.get("seed") != seed:
            raise PinstsError(
                f"{demos_path} holds {len(library.demos)} demonstrations of seed {library.meta.get('seed')}, "
                f"this run asks for {demos} of seed {seed}; use another output folder"
            )
    situations = test_situations(experiment, tests, seed)
    shipped = None if library is not None else _shipped_library(experiment, demos, seed, signature)
    if shipped is not None:
        library = load_library(shipped, expect=signature)
    lib_meta = library.meta if library is not None else {"experiment": experiment, "seed": seed}
    config = _config(
        experiment,
        tests,
        seed,
        lib_meta,
        demos if library is None else len(library.demos),
        signature,
        weights,
    )
    old = _check_folder(output, config, experiment, seed, situations) if os.path.isdir(output) else None

    created = not os.path.isdir(output)
    try:
        os.makedirs(output, exist_ok=True)
        if library is None:
            journal = journal_path(demos_path)
            library = build_library(
                experiment, demos, seed, workers, human_task, robot_task, settings, progress, scheduler, journal
            )
            save_library(demos_path, library)
            os.remove(journal)
        elif shipped is not None and not os.path.exists(demos_path):
            write_atomic(demos_path, lambda tmp: shutil.copyfile(shipped, tmp), suffix=".npz")
        if old is None or old["tests"] != tests:  # a new folder, or one extended to more tests
            write_text(
                os.path.join(output, "config.json"), json.dumps(config, indent=1, sort_keys=True) + "\n"
            )
    except BaseException:
        if created and os.path.isdir(output) and not os.path.exists(journal_path(demos_path)):
            shutil.rmtree(output)  # nothing of this run is worth keeping yet: leave no empty folder
        raise

    results_path = os.path.join(output, "results.jsonl")
    _drop_torn_tail(results_path)
    done = {r["test"] for r in read_results(output)}
    todo = [i for i in range(tests) if i not in done]
    bar = _bar(tests, f"exp{experiment}", "test", progress, done=len(done))
    new = 0
    if todo and (stop_after is None or stop_after > 0):
        n_workers = min(workers or os.cpu_count() or 1, len(todo))  # never more processes than tests
        with executor(n_workers, scheduler) as pool, open(results_path, "a") as out:
            futures = [
                pool.submit(_run_test, (i, situations[i], library, human_task, robot_task, settings, weights))
                for i in todo
            ]
            for future in as_completed(futures):
                out.write(json.dumps(future.result()) + "\n")
                out.flush()
                os.fsync(out.fileno())
                bar.update(1)
                new += 1
                if stop_after is not None and new >= stop_after:
                    for f in futures:
                        f.cancel()
                    break
    bar.close()
    records = [r for r in read_results(output) if r["test"] < tests]
    stats = statistics(records)
    if len(records) == tests:
        _sort_by_test(results_path)
        write_outputs(output, records, stats, experiment)
    return {"finished": len(records), "tests": tests, **stats}


def seed_folder(output: str, seed: int) -> str:
    """Where ``run_seeds`` keeps one seed's experiment folder: ``output/seed<seed>``."""
    return os.path.join(output, f"seed{seed}")


def run_seeds(experiment: int, output: str, seeds, **kwargs) -> dict:
    """Run (or resume) one experiment for each of ``seeds``, each into its own folder
    (``seed_folder``; a whole ``run_experiment`` folder, resumable), then Table II over the seeds
    (``seed_statistics``) into ``output/table2.md`` and ``output/summary.json``. ``kwargs`` go to
    ``run_experiment`` (a ``library`` is used for every seed)."""
    seeds = list(seeds)
    for seed in seeds:
        _check_seed(seed)
    if not seeds or len(set(seeds)) != len(seeds):
        raise PinstsError(f"seeds must be distinct, at least one, got {seeds}")
    finished = {}
    for seed in seeds:
        finished[seed] = run_experiment(experiment, seed_folder(output, seed), seed=seed, **kwargs)["finished"]
    tests = kwargs.get("tests", 100)
    out = {"seeds": seeds, "finished": finished, "tests": tests}
    if all(n == tests for n in finished.values()):
        runs = [read_results(seed_folder(output, seed)) for seed in seeds]
        stats = seed_statistics(runs)
        write_text(os.path.join(output, "table2.md"), seeds_markdown(stats, experiment, seeds))
        write_text(os.path.join(output, "summary.json"), json.dumps(stats, indent=1, sort_keys=True) + "\n")
        out.update(stats)
    return out


# --- statistics, Table II and Fig. 2 -------------------------------------------------------------


def problem_record(record: dict, problem: str, method: str) -> dict:
    """One solve of a test record: ``problem`` is 'human', 'robot' (each method's own pipeline) or
    ``SHARED`` (each robot method on the robot problem that follows std's human solution)."""
    if problem == SHARED:
        return record[SHARED][method]
    return record["methods"][method][problem]


def problems_of(records: list[dict]) -> tuple[str, ...]:
    """The problems the records hold: human and robot, and the shared robot problem when every record
    has it (records written before it was added do not)."""
    return PROBLEMS + ((SHARED,) if records and all(SHARED in r for r in records) else ())


def _cost_ratios(rs: list[dict], records: list[dict], problem: str) -> np.ndarray:
    """Each solve's final emulation cost over std's on the same test, for the tests where both are
    finite (a rollout that diverged from its start has an infinite cost: no ratio), or [nan] if none."""
    pairs = [(r["cost"], problem_record(rec, problem, "std")["cost"]) for r, rec in zip(rs, records)]
    ratio = np.array([c / c_std for c, c_std in pairs if np.isfinite(c) and np.isfinite(c_std) and c_std > 0])
    return ratio if ratio.size else np.array([np.nan])


def statistics(records: list[dict]) -> dict:
    """``{problem: {method: STATS}}`` with STATS as docs/file-formats.md lists them (summary.json)."""
    out = {}
    for problem in problems_of(records):
        out[problem] = {}
        for m in METHODS:
            rs = [problem_record(r, problem, m) for r in records]
            if not rs:
                continue
            it = np.array([r["iterations"] for r in rs], dtype=float)
            t = np.array([r["time_s"] for r in rs])
            ratio = _cost_ratios(rs, records, problem)
            out[problem][m] = {
                "iterations": float(it.mean()),
                "iterations_std": float(it.std()),
                "time_s": float(t.mean()),
                "time_s_std": float(t.std()),
                "converged": float(np.mean([r["converged"] for r in rs])),
                "cost_ratio": float(np.median(ratio)),
            }
    return out


def seed_statistics(runs: list[list[dict]]) -> dict:
    """Table II over several seeds: ``runs`` holds each seed's records. Returns ``{problem: {method:
    STATS}}`` where ``iterations``, ``time_s``, ``converged`` and ``cost_ratio`` are the means over seeds
    of each seed's figure (``statistics``), ``*_spread`` their standard deviation between seeds, and
    ``iterations_median``, ``iterations_p95``, ``iterations_p99``, ``iterations_max``, ``cost_ratio_p95``
    and ``capped_or_stalled`` (a count) are over the tests of all seeds pooled."""
    per_seed = [statistics(records) for records in runs]
    pooled = [r for records in runs for r in records]
    out = {}
    for problem in problems_of(pooled):
        out[problem] = {}
        for m in METHODS:
            seeds = [s[problem][m] for s in per_seed]
            rs = [problem_record(r, problem, m) for r in pooled]
            it = np.array([r["iterations"] for r in rs], dtype=float)
            ratio = _cost_ratios(rs, pooled, problem)
            stats = {}
            for key in ("iterations", "time_s", "converged", "cost_ratio"):
                values = np.array([s[key] for s in seeds])
                stats[key], stats[f"{key}_spread"] = float(values.mean()), float(values.std())
            stats.update(
                iterations_median=float(np.median(it)),
                iterations_p95=float(np.percentile(it, 95)),
                iterations_p99=float(np.percentile(it, 99)),
                iterations_max=float(it.max()),
                cost_ratio_p95=float(np.percentile(ratio, 95)),
                capped_or_stalled=int(sum(r["status"] != "converged" for r in rs)),
                tests=len(rs),
            )
            out[problem][m] = stats
    return out


TITLES = {
    "human": "Human assistance prediction",
    "robot": "The robot controller",
    SHARED: "The robot controller on std's human solution",
}
LABELS = {"std": "STD", "warm": "Only warm start", "imitation": "Only imitation", "combined": "Combined"}


def _rows(stats: dict) -> list[tuple[str, str, dict]]:
    """(problem, method, STATS) for every row of a table, problem by problem."""
    return [(problem, m, stats[problem][m]) for problem in stats for m in METHODS]


def table2_markdown(stats: dict, experiment: int) -> str:
    lines = [
        f"Experiment {experiment}: mean ± std over tests of iterations and convergence time; converged "
        "fraction; final emulation cost relative to STD (median of per-test ratios).",
        "",
        "| problem | method | # iterations | conv. time (s) | converged | cost / STD |",
        "|---|---|---|---|---|---|",
    ]
    for problem, m, s in _rows(stats):
        lines.append(
            f"| {TITLES[problem]} | {LABELS[m]} | {s['iterations']:.2f} ± {s['iterations_std']:.2f} | "
            f"{s['time_s']:.3f} ± {s['time_s_std']:.3f} | {100 * s['converged']:.0f}% | {s['cost_ratio']:.4f} |"
        )
    return "\n".join(lines) + "\n"


def seeds_markdown(stats: dict, experiment: int, seeds) -> str:
    """Table II over seeds (``seed_statistics``) as markdown."""
    lines = [
        f"Experiment {experiment}, seeds {', '.join(str(s) for s in seeds)}: iterations and time are the mean "
        "over seeds of each seed's mean, ± the spread (standard deviation) between seeds; median, 95th and "
        "99th percentile and maximum over every test of every seed; cost / STD: the mean over seeds of the "
        "median per-test ratio, and the 95th percentile of all tests' ratios.",
        "",
        "| problem | method | iterations | median | p95 | p99 | max | not converged | time [s] | cost / STD (p95) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for problem, m, s in _rows(stats):
        lines.append(
            f"| {TITLES[problem]} | {LABELS[m]} | {s['iterations']:.2f} ± {s['iterations_spread']:.2f} | "
            f"{s['iterations_median']:.0f} | {s['iterations_p95']:.0f} | {s['iterations_p99']:.0f} | "
            f"{s['iterations_max']:.0f} | {s['capped_or_stalled']} of {s['tests']} | "
            f"{s['time_s']:.3f} ± {s['time_s_spread']:.3f} | {s['cost_ratio']:.4f} ({s['cost_ratio_p95']:.3f}) |"
        )
    return "\n".join(lines) + "\n"


def table2_csv(stats: dict) -> str:
    rows = ["problem,method,iterations,iterations_std,time_s,time_s_std,converged,cost_ratio"]
    for problem, m, s in _rows(stats):
        rows.append(
            f"{problem},{m},{s['iterations']:.4f},{s['iterations_std']:.4f},{s['time_s']:.5f},"
            f"{s['time_s_std']:.5f},{s['converged']:.4f},{s['cost_ratio']:.6f}"
        )
    return "\n".join(rows) + "\n"


def normalised_cost_curves(records: list[dict], problem: str, n: int = FIG2_ITERATION) -> dict:
    """Fig. 2's curves: per test, each method's emulation cost at iterations 0..n (a converged run
    keeps its final cost), divided by the lowest value any method reached at iteration n; then the
    mean over tests. A test where a method's cost is still not finite at iteration n (its rollout
    diverged from the start and never recovered) is left out. Returns {method: (n+1,) array}."""
    curves = {m: [] for m in METHODS}
    for r in records:
        padded = {}
        for m in METHODS:
            c = np.array(r["methods"][m][problem]["costs"], dtype=float)
            padded[m] = np.concatenate([c, np.full(max(0, n + 1 - len(c)), c[-1])])[: n + 1]
        if not all(np.isfinite(p[n]) for p in padded.values()):
            continue
        lowest = min(p[n] for p in padded.values())
        for m in METHODS:
            curves[m].append(padded[m] / lowest)
    # no test left: NaN curves (nothing to draw), not np.mean's scalar NaN of an empty list
    return {m: np.mean(v, axis=0) if v else np.full(n + 1, np.nan) for m, v in curves.items()}


def draw_fig2(rows: list[tuple[int, list[dict]]], path: str) -> None:
    """Fig. 2: one row per experiment, human (left) and robot (right), mean normalised cost (log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), 2, figsize=(10, 3.6 * len(rows)), squeeze=False)
    for (experiment, records), row in zip(rows, axes):
        for problem, ax in zip(PROBLEMS, row):
            curves = normalised_cost_curves(records, problem)
            for m in METHODS:
                ax.semilogy(np.arange(len(curves[m])), curves[m], label=LABELS[m])
            title = "human assistance prediction" if problem == "human" else "robot controller"
            ax.set_title(f"Experiment {experiment}: {title}")
            ax.set_xlabel("iteration")
            ax.set_ylabel(f"mean normalised cost (÷ lowest at it. {FIG2_ITERATION})")
            ax.grid(True, which="both", alpha=0.3)
            top = max(float(np.max(c)) for c in curves.values())
            if top > CLIP:  # a diverged warm start would flatten every other curve
                ax.set_ylim(top=CLIP)
                ax.text(
                    0.98,
                    0.95,
                    f"clipped at {CLIP:.0e} (max {top:.0e})",
                    transform=ax.transAxes,
                    ha="right",
                    va="top",
                    fontsize=8,
                )
        row[0].legend()
    fig.tight_layout()
    try:
        write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), suffix=".png")
    finally:
        plt.close(fig)


def write_outputs(folder: str, records: list[dict], stats: dict, experiment: int) -> None:
    """table2.md, table2.csv, fig2.png and summary.json in ``folder``."""
    write_text(os.path.join(folder, "table2.md"), table2_markdown(stats, experiment))
    write_text(os.path.join(folder, "table2.csv"), table2_csv(stats))
    write_text(os.path.join(folder, "summary.json"), json.dumps(stats, indent=1, sort_keys=True) + "\n")
    draw_fig2([(experiment, records)], os.path.join(folder, "fig2.png"))
