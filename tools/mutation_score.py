"""Mutation score per module from mutmut's results, and seeded samples of mutants to run.

    .venv/bin/python tools/mutation_score.py ['pinsts.ilqr.*' ...]             # the score table
    .venv/bin/python tools/mutation_score.py --names 40 ['pinsts.ilqr.*' ...]    # a sample: 40 per module
    .venv/bin/python tools/mutation_score.py --sample 40 ['pinsts.ilqr.*' ...]   # that sample's table

For the mutants whose names match the globs (all if none): how many the tests killed (a failing test
or a timeout), how many survived or found no test; the score is killed / checked, over the mutants
checked so far (``make mutate`` runs them). ``EQUIVALENT`` lists mutants that cannot change any
output, with the reason; they are counted apart. ``--names N`` prints N names per module drawn with
a fixed seed (generating the mutants first if needed), for when a full run does not fit the time;
``--sample N`` scores that sample alone.
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

MUTANTS = Path("mutants")
KILLED = {1, 3, 36, -24, 24, 152, 255, -11, -9, 37}  # a failing test, a timeout, a crash
STATUS = {0: "survived", 5: "no tests", 33: "no tests", None: "not checked"}

# mutants that cannot change any output: name -> why
EQUIVALENT: dict[str, str] = {
    "pinsts.dynamics.x_center_of_mass__mutmut_14": "jacobianCenterOfMass without q reuses the kinematics "
    "centerOfMass(q) has just computed",
    "pinsts.nearest.xǁNearestNeighbourǁ_features__mutmut_6": "S[:, 2:6] of a 5-column S is S[:, 2:5]",
    "pinsts.nearest.xǁNearestNeighbourǁfit__mutmut_3": "dtype=None: situation rows are floats already",
    "pinsts.nearest.xǁNearestNeighbourǁfit__mutmut_20": "centring the 'log' features too: a translation "
    "leaves Euclidean distances unchanged",
    "pinsts.experiments.x_run_experiment__mutmut_151": "the progress bar's unit label (stderr, only with "
    "--progress)",
    "pinsts.experiments.x_build_library__mutmut_33": "the progress bar disabled (stderr display only)",
    "pinsts.experiments.x_build_library__mutmut_10": "another pool size: the solves do not depend on it",
    "pinsts.experiments.x_draw_fig2__mutmut_3": "matplotlib backend names are case-insensitive",
    "pinsts.experiments.x_draw_fig2__mutmut_94": "no .png suffix on the temporary name: format='png' is given",
    "pinsts.experiments.x_draw_fig2__mutmut_104": "no format: savefig infers png from the .png temporary name",
}


def exit_codes(globs: list[str]) -> dict[str, int | None]:
    """{mutant name: mutmut's exit code or None} of the generated mutants matching the globs."""
    out = {}
    for meta in sorted(MUTANTS.glob("**/*.py.meta")):
        for name, code in json.loads(meta.read_text())["exit_code_by_key"].items():
            if not globs or any(fnmatch.fnmatch(name, g) for g in globs):
                out[name] = code
    return out


def module_of(name: str) -> str:
    """'pinsts.ilqr.xǁSolverǁsolve__mutmut_3' -> 'pinsts.ilqr'."""
    return name.split(".x", 1)[0]


def status(name: str, code: int | None) -> str:
    if name in EQUIVALENT:
        return "equivalent"
    return "killed" if code in KILLED else STATUS.get(code, "suspicious")


def score_table(globs: list[str], only: list[str] | None = None) -> str:
    counts: dict[str, Counter] = defaultdict(Counter)
    survivors = []
    codes = exit_codes(globs)
    for name, code in codes.items() if only is None else ((n, codes[n]) for n in only):
        s = status(name, code)
        counts[module_of(name)][s] += 1
        if s in ("survived", "no tests", "suspicious"):
            survivors.append(f"  {name}: {s}")
    lines = [
        "| module | mutants | checked | killed | survived | no tests | equivalent | score |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for module, c in sorted(counts.items()):
        checked = c["killed"] + c["survived"] + c["no tests"] + c["suspicious"]
        score = f"{100 * c['killed'] / checked:.1f}%" if checked else "-"
        lines.append(
            f"| {module} | {sum(c.values())} | {checked} | {c['killed']} | {c['survived']} | {c['no tests']} | "
            f"{c['equivalent']} | {score} |"
        )
    if survivors:
        lines += ["survivors (`mutmut show NAME` prints the change):", *survivors]
    return "\n".join(lines)


def generate() -> None:
    """Create mutants/ as ``mutmut run`` does before it runs anything."""
    from mutmut.__main__ import create_mutants, store_lines_covered_by_tests
    from mutmut.utils.file_utils import copy_also_copy_files, copy_src_dir, setup_source_paths

    MUTANTS.mkdir(exist_ok=True)
    with contextlib.redirect_stdout(sys.stderr):  # stdout carries the names
        copy_src_dir()
        copy_also_copy_files()
        setup_source_paths()
        store_lines_covered_by_tests()
        create_mutants(1)


def sample(n: int, globs: list[str], seed: int = 20) -> list[str]:
    """n mutant names per module (all of a smaller module), drawn with a fixed seed."""
    if not any(MUTANTS.glob("**/*.py.meta")):
        generate()
    by_module = defaultdict(list)
    for name in exit_codes(globs):
        by_module[module_of(name)].append(name)
    rng = np.random.default_rng(seed)
    picked = []
    for module in sorted(by_module):
        names = sorted(by_module[module])
        picked += [names[i] for i in sorted(rng.permutation(len(names))[:n])]
    return picked


def main(args: list[str]) -> None:
    if args[:1] == ["--names"]:
        print(" ".join(sample(int(args[1]), args[2:])))
    elif args[:1] == ["--sample"]:
        print(score_table(args[2:], sample(int(args[1]), args[2:])))
    else:
        print(score_table(args))


if __name__ == "__main__":
    main(sys.argv[1:])
