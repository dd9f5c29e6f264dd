"""Mutation score per module from mutmut's results (run ``make mutate`` first).

    .venv/bin/python tools/mutation_score.py ['pinsts.ilqr.*' ...]

Counts, for the mutants whose names match the globs (all if none), how many the tests killed (a
failing test or a timeout) and how many survived or found no test; the score is killed / checked.
Mutants listed in ``EQUIVALENT`` (name: why it cannot change behaviour) are counted apart.
"""

from __future__ import annotations

import fnmatch
import subprocess
import sys
from collections import Counter, defaultdict

# mutants that cannot change any output, with the reason (kept short: see the README)
EQUIVALENT: dict[str, str] = {}

KILLED = {"killed", "timeout", "segfault", "caught by type check"}


def results() -> dict[str, str]:
    """{mutant name: status} from ``mutmut results --all true``."""
    out = subprocess.run(
        [sys.executable, "-m", "mutmut", "results", "--all", "true"], capture_output=True, text=True, check=True
    ).stdout
    pairs = (line.strip().rsplit(": ", 1) for line in out.splitlines() if ": " in line)
    return {name: status for name, status in pairs}


def module_of(name: str) -> str:
    """'pinsts.ilqr.xǁSolverǁsolve__mutmut_3' -> 'pinsts.ilqr'."""
    return name.split(".x", 1)[0] if ".x" in name else name.rsplit(".", 1)[0]


def main(globs: list[str]) -> None:
    counts: dict[str, Counter] = defaultdict(Counter)
    survivors = []
    for name, status in sorted(results().items()):
        if globs and not any(fnmatch.fnmatch(name, g) for g in globs):
            continue
        kind = "equivalent" if name in EQUIVALENT else ("killed" if status in KILLED else status)
        counts[module_of(name)][kind] += 1
        if kind not in ("killed", "equivalent", "not checked"):
            survivors.append(f"  {name}: {status}")
    print("| module | mutants | killed | survived | no tests | equivalent | not checked | score |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for module, c in sorted(counts.items()):
        checked = c["killed"] + c["survived"] + c["no tests"]
        score = f"{100 * c['killed'] / checked:.1f}%" if checked else "-"
        print(
            f"| {module} | {sum(c.values())} | {c['killed']} | {c['survived']} | {c['no tests']} | "
            f"{c['equivalent']} | {c['not checked']} | {score} |"
        )
    if survivors:
        print("survivors (`mutmut show NAME` prints the change):")
        print("\n".join(survivors))


if __name__ == "__main__":
    main(sys.argv[1:])
