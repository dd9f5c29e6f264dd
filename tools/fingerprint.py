"""Fingerprint of the planner's numbers, to show that a change preserves them bit for bit.

Runs ``make demo``'s plan (``pinsts solve --mass 75 --height 1.75 --weights 10,300,30 --method
combined``) and a 10-test run of each experiment (seed 0, the shipped libraries), then prints every
iteration count and every cost in hexadecimal (``float.hex``: exact) and their SHA-256. Two commits
whose fingerprints are equal gave bit-identical iterations and costs.

    python tools/fingerprint.py OUT_DIR [--tests 10] [--seed 0]

This is the project's one bit-for-bit check, and it is run by hand, on one machine: the test suite
compares with committed records only what holds on any CPU (``tests/test_golden.py``: statuses and
iteration counts exactly, costs to a tolerance), since another CPU or path rounds differently. To
show that a change (say a restructuring) moves no number, fingerprint both commits on the same
machine, path and environment (e.g. both with ``PINSTS_CORE=python``, or both on the compiled core):

    git worktree add /tmp/before BASE_COMMIT      # (copy the built pinsts/*.so into it for the core)
    PYTHONPATH=/tmp/before python tools/fingerprint.py /tmp/fp-before
    PYTHONPATH=. python tools/fingerprint.py /tmp/fp-after
    diff /tmp/fp-before/fingerprint.json /tmp/fp-after/fingerprint.json   # empty: bit-identical

The printed SHA-256 lines are equal exactly when the two files are.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os

import numpy as np

from pinsts.cli import main as pinsts


def _hex(x):
    if isinstance(x, float):
        return float(x).hex()
    if isinstance(x, dict):
        return {k: _hex(v) for k, v in sorted(x.items())}
    if isinstance(x, list):
        return [_hex(v) for v in x]
    return x


def _untimed(x):
    """x without its wall times (every key naming a time) and a race's account of its runs (``race``:
    where the solve not kept stopped depends on the threads' speeds), which no two runs share; the kept
    solve's iterations and costs stay."""
    if isinstance(x, dict):
        return {k: _untimed(v) for k, v in x.items() if "time" not in k and k != "race"}
    if isinstance(x, list):
        return [_untimed(v) for v in x]
    return x


def solve_numbers(path: str) -> dict:
    with np.load(path, allow_pickle=False) as f:
        meta = json.loads(str(f["meta"]))
        arrays = {k: f[k] for k in f.files if k != "meta"}
    keep = {k: meta[k] for k in ("human", "robot", "human_costs", "robot_costs", "ok", "reasons")}
    keep = _untimed(keep)
    keep["arrays_sha256"] = hashlib.sha256(b"".join(arrays[k].tobytes() for k in sorted(arrays))).hexdigest()
    return keep


def experiment_numbers(folder: str) -> list:
    rows = []
    with open(os.path.join(folder, "results.jsonl")) as f:
        for line in f:
            record = json.loads(line)
            rows.append(_untimed(record))
    return sorted(rows, key=lambda r: r.get("test", 0))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--tests", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    solution = os.path.join(a.out, "solution.npz")
    code = pinsts(["solve", "--mass", "75", "--height", "1.75", "--weights", "10,300,30",
                   "--method", "combined", "--output", solution])
    numbers = {"solve": solve_numbers(solution), "solve_exit": code}
    for e in (1, 2):
        folder = os.path.join(a.out, f"exp{e}")
        pinsts(["experiment", "--experiment", str(e), "--tests", str(a.tests), "--seed", str(a.seed),
                "--workers", "2", "--output", folder, "--json"])
        numbers[f"exp{e}"] = experiment_numbers(folder)
    text = json.dumps(_hex(numbers), indent=1, sort_keys=True)
    with open(os.path.join(a.out, "fingerprint.json"), "w") as f:
        f.write(text)
    print(hashlib.sha256(text.encode()).hexdigest())


if __name__ == "__main__":
    main()
