"""Running the experiments: building a demonstration library (resumable through its journal), the
four methods on every test, one experiment into a folder (``run_experiment``), several seeds
(``run_seeds``).

Every test runs the four methods, each its whole pipeline (its own human solution feeds its own robot
problem), and every robot method once more on the robot problem that follows std's human solution.
The solves run on local processes or a Dask cluster (``engine.executor``); the files do not depend on
where or in which order they ran.
"""

from __future__ import annotations

import json
import os
import shutil
from concurrent.futures import as_completed
from dataclasses import asdict, replace

import numpy as np
import pinocchio

from .. import __version__
from ..atomic import write_atomic, write_text
from ..checks import first_difference, is_int
from ..engine import WORKER_TIMEOUT_S, executor
from ..errors import PinstsError
from ..ilqr import Settings, Solver
from ..library import SHIPPED, Library, check_settings, load_library, save_library, settings_signature
from ..neighbour import Neighbours
from ..methods import ALL_METHODS
from ..plan import CANDIDATES, KAPPA_HUMAN, LAMBDA_ROBOT, Method, demonstration, plan, plan_robot
from ..refine import RefineSettings, refine_human
from ..tasks.human import HumanTask, human_problem
from ..tasks.robot import RobotTask
from .design import (
    _check_demo_count,
    _check_experiment,
    _check_seed,
    demo_situations,
    distinct_situations,
    test_situations,
)
from .lock import folder_lock, hold, journal_lock
from .records import (
    SHARED,
    _check_folder,
    _config,
    _drop_torn_tail,
    _journal_header,
    _journal_line,
    _sort_by_test,
    journal_path,
    read_journal,
    read_results,
)
from .report import seed_statistics, seeds_markdown, statistics, write_outputs


def _solve_demo(args):
    """One candidate's std plan as a demonstration (None: it did not converge), with its human solution
    refined where ``refine`` (``refine.RefineSettings``) is given (the robot's stays the unrefined plan's:
    the paper's methods learn from the same demonstrations either way)."""
    situation, human_task, robot_task, settings, refine = args
    p = plan(situation, "std", None, human_task, robot_task, settings)
    if not p.converged:
        return None, p.summary()
    demo = demonstration(p)
    if refine is not None:
        human_u = _refine_demo((demo, human_task, refine))
        if human_u is None:
            return None, p.summary()
        demo = replace(demo, human_u=human_u)
    return demo, p.summary()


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
    scheduler_timeout: float = WORKER_TIMEOUT_S,
    refine: RefineSettings | None = None,
) -> Library:
    """Solve the standard problems for ``count`` demonstration situations: on ``workers`` local
    processes, or on the Dask cluster at ``scheduler`` (``engine.executor``).

    The library is the first ``count`` candidates of the seeded stream (``demo_situations``) that
    converge; the others are replaced by the next ones. With ``journal`` (a path, e.g.
    ``journal_path(output)``) every solved candidate is appended to it as it finishes, and a journal
    left by an interrupted build is read first: its candidates are not solved again. The library does
    not depend on where, in which order or in how many runs its candidates were solved.
    ``stop_after``: raise KeyboardInterrupt after that many newly solved candidates (to test resuming).
    ``scheduler_timeout``: how long the scheduler's first worker is waited for (``engine.executor``).
    ``refine``: also refine each demonstration's human solution (``Demonstration.human_u``), with these
    settings; a candidate whose refinement does not converge is replaced like one that did not converge.
    """
    _check_demo_count(experiment, count)
    _check_seed(seed)
    candidates = demo_situations(experiment, min(3 * count, distinct_situations(experiment)), seed)
    refined = None if refine is None else asdict(refine)
    header = _journal_header(experiment, seed, {**settings_signature(human_task, robot_task, settings), "refine": refined})
    solved = {}
    if journal is not None and os.path.exists(journal):
        _drop_torn_tail(journal)
        # the whole stream: a journal of a larger library holds later candidates (the stream is the same)
        stream = demo_situations(experiment, distinct_situations(experiment), seed)
        solved = {i: d for i, d in read_journal(journal, header, stream).items() if i < len(candidates)}
    todo, decided = _window(candidates, solved, count)
    new, out, bar = 0, None, None
    try:
        with executor(min(workers or os.cpu_count() or 1, count), scheduler, scheduler_timeout) as pool:
            bar = _bar(
                count, f"demos exp{experiment}", "demo", progress, sum(d is not None for d in solved.values())
            )
            if journal is not None:  # opened once the workers are there (a refusal writes nothing)
                out = open(journal, "a", encoding="utf-8")
                if not solved:
                    out.truncate(0)
                    out.write(json.dumps(header) + "\n")
            while not decided:
                jobs = {
                    pool.submit(_solve_demo, (candidates[i], human_task, robot_task, settings, refine)): i
                    for i in todo
                }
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
        "refine": refined,
        "versions": {"pinsts": __version__, "pinocchio": pinocchio.__version__, "numpy": np.__version__},
    }
    return Library(tuple(demos), meta)


def _refine_demo(args):
    """A demonstration's human solution refined (its full-rate controls), None if FDDP did not converge."""
    demo, human_task, refine = args
    ocp = human_problem(demo.situation, human_task)
    refined = refine_human(ocp, Solver(ocp).evaluate(demo.human_w), settings=refine)
    return refined.open_loop if refined.converged else None


def refine_library(
    library: Library, refine: RefineSettings = RefineSettings(), workers: int | None = None,
    human_task: HumanTask = HumanTask(),
) -> Library:
    """``library`` with each demonstration's human solution refined (``Demonstration.human_u``, as
    ``build_library(refine=...)`` stores it), its other arrays as they are: the paper's methods learn from
    it exactly as before. Raises PinstsError if a refinement does not converge."""
    jobs = [(demo, human_task, refine) for demo in library.demos]
    with executor(min(workers or os.cpu_count() or 1, len(jobs))) as pool:
        refined = list(pool.map(_refine_demo, jobs))
    if any(u is None for u in refined):
        raise PinstsError(f"the refinement of {sum(u is None for u in refined)} demonstrations did not converge")
    demos = tuple(replace(demo, human_u=u) for demo, u in zip(library.demos, refined))
    return Library(demos, {**library.meta, "refine": asdict(refine)})


def write_library(output: str, experiment: int, count: int = 15, seed: int = 0, *args, **kwargs) -> Library:
    """Build a library (``build_library``; ``args`` and ``kwargs`` after ``seed`` go to it) into the file
    ``output``, resumable through its journal (``journal_path(output)``), which is removed once the
    library is written. The build holds the journal's lock (``lock.journal_lock``) from the start to the
    end: a second build into the same ``output`` is refused at once."""
    _check_demo_count(experiment, count)
    _check_seed(seed)
    journal = journal_path(output)
    with hold(journal_lock(journal), output):
        library = build_library(experiment, count, seed, *args, journal=journal, **kwargs)
        save_library(output, library)
        os.remove(journal)  # the library is written: nothing left to resume
    return library


def _bar(total: int, desc: str, unit: str, enabled: bool, done: int = 0):
    """A tqdm bar on stderr; ``done`` items finished before (a resumed run) do not count in its rate."""
    from tqdm import tqdm

    return tqdm(total=total, initial=done, desc=desc, unit=unit, disable=not enabled, leave=False)


def _record(r) -> dict:
    return {**r.summary(), "costs": [float(c) for c in r.costs]}


def _run_test(args) -> dict:
    index, situation, library, human_task, robot_task, settings, weights = args
    predictor = library.predictor()
    neighbours = Neighbours()  # the four methods' plans replay each demonstration once between them
    record = {
        "test": index,
        "situation": {"mass": situation.mass, "height": situation.height, "weights": list(situation.weights)},
        "methods": {},
        "ok": {},
    }
    plans = {}
    for name in ALL_METHODS:
        method = Method(name, kappa_human=weights[0], lambda_robot=weights[1], candidates=weights[2])
        p = plans[name] = plan(situation, method, predictor, human_task, robot_task, settings, neighbours=neighbours)
        record["methods"][name] = {"human": _record(p.human), "robot": _record(p.robot)}
        record["ok"][name] = p.outcome.ok  # the plan holds (outcome.py)
    record["neighbour"] = library.demos.index(
        plans["combined"].demo
    )  # the chosen one (plan.choose_neighbour)
    # every robot method once more, on the robot problem that follows std's human solution
    base = plans["std"]
    body = base.scene.human(situation.mass, situation.height)  # the plan's own body (the scene keeps it)
    record[SHARED] = {"std": record["methods"]["std"]["robot"]}
    for name in ALL_METHODS[1:]:
        p = plans[name]
        _, rres = plan_robot(
            body, base.human_ocp, base.human, p.method, p.neighbour, human_task, robot_task, settings
        )
        record[SHARED][name] = _record(rres)
    return record


def _check_library(library: Library, experiment: int, signature: dict, name: str) -> None:
    """The one rule for libraries (``library.check_settings``), and a library of this experiment."""
    check_settings(library, signature, name)
    if library.meta.get("experiment") not in (None, experiment):
        raise PinstsError(
            f"{name} is a library of experiment {library.meta['experiment']}, this is experiment {experiment}"
        )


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
    scheduler_timeout: float = WORKER_TIMEOUT_S,
) -> dict:
    """Run (or resume, or extend to more tests) an experiment into the folder ``output``; returns the
    summary statistics.

    The run holds the folder's lock (``lock.folder_lock``) from the start: a folder another run is
    writing is refused at once. Everything is checked before anything else is written: the arguments,
    the library (the settings of this run, this experiment), and an existing folder's config (the same
    settings, at most ``tests`` tests), library and results; a refusal names the setting that differs
    (and removes the folder if this run made it). Without ``library``, the folder's ``demos.npz`` is
    used, else the shipped library when it is the one this run would build, else one is built.
    ``imitation_weights`` = (kappa_human, lambda_robot) of ``plan.Method``, its defaults if None;
    ``candidates`` is ``plan.Method.candidates``. ``stop_after`` stops after that many newly finished
    tests (to test resuming). The tests (and a library built here) run on ``workers`` local processes,
    or on the Dask cluster at ``scheduler`` (``engine.executor``; its first worker waited for at most
    ``scheduler_timeout`` seconds); each finished test is appended as it comes, and the files are the same either way (made from the records by index).
    """
    weights = _check_run(experiment, tests, demos, seed, imitation_weights, candidates)
    tasks = (human_task, robot_task, settings)
    where = (workers, scheduler, scheduler_timeout)  # where the solves run (engine.executor)
    if os.path.exists(output) and not os.path.isdir(output):
        raise PinstsError(f"cannot write into {output}: it is a file")
    created = not os.path.isdir(output)
    _make_folder(output)
    with hold(folder_lock(output), output):
        try:
            library, situations = _prepare_folder(
                output, experiment, tests, demos, seed, library, tasks, weights, progress, where
            )
        except BaseException:
            if created and os.path.isdir(output) and not os.path.exists(journal_path(_demos_path(output))):
                shutil.rmtree(output)  # nothing of this run is worth keeping yet: leave no empty folder
            raise
        job = (library, *tasks, weights)
        _run_tests(output, experiment, situations, job, where, progress, stop_after)
        return _finish(output, experiment, tests)


def _make_folder(output: str) -> None:
    """Make the folder ``output`` (and its parents) if it is not there."""
    try:
        os.makedirs(output, exist_ok=True)
    except OSError as e:
        raise PinstsError(f"cannot write into {output}: {e.strerror}") from None


def _check_run(experiment, tests, demos, seed, imitation_weights, candidates) -> tuple:
    """The arguments of ``run_experiment`` checked; returns the weights (kappa_human, lambda_robot,
    candidates) of the methods."""
    _check_experiment(experiment)
    if not is_int(tests) or tests < 1:
        raise PinstsError(f"an experiment needs at least one test, got {tests}")
    _check_demo_count(experiment, demos)
    _check_seed(seed)
    weights = (*(imitation_weights or (KAPPA_HUMAN, LAMBDA_ROBOT)), candidates)
    Method("combined", kappa_human=weights[0], lambda_robot=weights[1], candidates=candidates)  # checks them
    return weights


def _demos_path(output: str) -> str:
    return os.path.join(output, "demos.npz")


def _find_library(output, experiment, demos, seed, library, signature) -> tuple[Library | None, str | None]:
    """The library of the run, checked: the one given, else the folder's ``demos.npz``, else the shipped
    one when it is the one this run would build (then also its path), else None (one is to be built)."""
    demos_path = _demos_path(output)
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
    shipped = None if library is not None else _shipped_library(experiment, demos, seed, signature)
    if shipped is not None:
        library = load_library(shipped, expect=signature)
    return library, shipped


def _prepare_folder(output, experiment, tests, demos, seed, library, tasks, weights, progress, where):
    """Check the folder against this run (``records.check_folder``), then give it its library (built
    here, or the shipped one copied) and its config; returns the library and the test situations."""
    signature = settings_signature(*tasks)
    library, shipped = _find_library(output, experiment, demos, seed, library, signature)
    lib_meta = library.meta if library is not None else {"experiment": experiment, "seed": seed}
    count = demos if library is None else len(library.demos)
    config = _config(experiment, tests, seed, lib_meta, count, signature, weights)
    situations = test_situations(experiment, tests, seed)
    old = _check_folder(output, config)
    demos_path = _demos_path(output)
    if library is None:
        workers, scheduler, timeout = where
        library = write_library(
            demos_path,
            experiment,
            demos,
            seed,
            workers,
            *tasks,
            progress,
            scheduler,
            scheduler_timeout=timeout,
        )
    elif shipped is not None and not os.path.exists(demos_path):
        write_atomic(demos_path, lambda tmp: shutil.copyfile(shipped, tmp), suffix=".npz")
    if old is None or old["tests"] != tests:  # a new folder, or one extended to more tests
        write_text(os.path.join(output, "config.json"), json.dumps(config, indent=1, sort_keys=True) + "\n")
    return library, situations


def _run_tests(output, experiment, situations, job, where, progress, stop_after) -> None:
    """Run the tests of ``situations`` not yet in the folder's ``results.jsonl``, appending each record
    as it finishes; ``job`` = (library, human_task, robot_task, settings, weights) of ``_run_test``,
    ``where`` = (workers, scheduler, scheduler_timeout) of ``engine.executor``."""
    results_path = os.path.join(output, "results.jsonl")
    _drop_torn_tail(results_path)
    done = {r["test"] for r in read_results(output)}
    todo = [i for i in range(len(situations)) if i not in done]
    bar = _bar(len(situations), f"exp{experiment}", "test", progress, done=len(done))
    new = 0
    if todo and (stop_after is None or stop_after > 0):
        workers, scheduler, timeout = where
        n_workers = min(workers or os.cpu_count() or 1, len(todo))  # never more processes than tests
        with executor(n_workers, scheduler, timeout) as pool, open(results_path, "a") as out:
            futures = [pool.submit(_run_test, (i, situations[i], *job)) for i in todo]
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


def _finish(output: str, experiment: int, tests: int) -> dict:
    """The statistics of the folder's records; once every test is done, ``results.jsonl`` in test order
    and Table II, Fig. 2 and the summary written."""
    records = read_results(output)
    stats = statistics(records)
    if len(records) == tests:
        _sort_by_test(os.path.join(output, "results.jsonl"))
        write_outputs(output, records, stats, experiment)
    return {"finished": len(records), "tests": tests, **stats}


def seed_folder(output: str, seed: int) -> str:
    """Where ``run_seeds`` keeps one seed's experiment folder: ``output/seed<seed>``."""
    return os.path.join(output, f"seed{seed}")


def run_seeds(experiment: int, output: str, seeds, **kwargs) -> dict:
    """Run (or resume) one experiment for each of ``seeds``, each into its own folder
    (``seed_folder``; a whole ``run_experiment`` folder, resumable), then Table II over the seeds
    (``seed_statistics``) into ``output/table2.md`` and ``output/summary.json``. ``kwargs`` go to
    ``run_experiment`` (a ``library`` is used for every seed). The run holds the lock of ``output``
    (``lock.folder_lock``) from the start, and each seed's run the lock of its own folder."""
    seeds = list(seeds)
    for seed in seeds:
        _check_seed(seed)
    if not seeds or len(set(seeds)) != len(seeds):
        raise PinstsError(f"seeds must be distinct, at least one, got {seeds}")
    _make_folder(output)
    with hold(folder_lock(output), output):  # each seed's run holds its own folder's lock too
        return _run_seeds(experiment, output, seeds, **kwargs)


def _run_seeds(experiment: int, output: str, seeds: list, **kwargs) -> dict:
    """``run_seeds`` once it holds the lock of ``output``."""
    finished = {}
    for seed in seeds:
        finished[seed] = run_experiment(experiment, seed_folder(output, seed), seed=seed, **kwargs)[
            "finished"
        ]
    tests = kwargs.get("tests", 100)
    out = {"seeds": seeds, "finished": finished, "tests": tests}
    if all(n == tests for n in finished.values()):
        runs = [read_results(seed_folder(output, seed)) for seed in seeds]
        stats = seed_statistics(runs)
        write_text(os.path.join(output, "table2.md"), seeds_markdown(stats, experiment, seeds))
        write_text(os.path.join(output, "summary.json"), json.dumps(stats, indent=1, sort_keys=True) + "\n")
        out.update(stats)
    return out
