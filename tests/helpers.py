"""Test helpers: central finite differences and an ``assert_numdiff`` that prints the residual."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def numdiff(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian (m, n) of ``fun`` (n,) -> (m,) at ``x``, step ``eps * max(1, |x_i|)``."""
    x = np.asarray(x, dtype=float)
    f0 = np.atleast_1d(fun(x))
    jac = np.empty((f0.size, x.size))
    for i in range(x.size):
        h = eps * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        jac[:, i] = (np.atleast_1d(fun(xp)) - np.atleast_1d(fun(xm))) / (2.0 * h)
    return jac


def relative_error(analytic: np.ndarray, reference: np.ndarray) -> float:
    """``|analytic - reference| / max(|reference|, tiny)`` in the Frobenius norm."""
    return float(np.linalg.norm(analytic - reference) / max(np.linalg.norm(reference), 1e-300))


def assert_numdiff(
    analytic: np.ndarray,
    fun: Callable[[np.ndarray], np.ndarray],
    x: np.ndarray,
    *,
    rtol: float,
    atol: float = 0.0,
    eps: float = 1e-6,
    label: str = "",
) -> None:
    """Assert ``|analytic - FD| <= rtol |FD| + atol`` (Frobenius), FD by central differences of ``fun`` at x."""
    fd = numdiff(fun, x, eps=eps)
    assert analytic.shape == fd.shape, f"{label}: shape {analytic.shape} != finite differences {fd.shape}"
    residual = float(np.linalg.norm(analytic - fd))
    bound = rtol * float(np.linalg.norm(fd)) + atol
    assert residual <= bound, (
        f"{label}: |analytic - FD| = {residual:.3e} > {bound:.3e} "
        f"(|FD| = {np.linalg.norm(fd):.3e}, relative {relative_error(analytic, fd):.3e}, "
        f"worst entry {np.unravel_index(np.argmax(np.abs(analytic - fd)), fd.shape)})"
    )


def run_cli(*args, timeout: float = 300):
    """``python -m pinsts.cli ARGS`` in a subprocess, its stdout and stderr captured as text."""
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "pinsts.cli", *args], capture_output=True, text=True, timeout=timeout)


PREPARED = ["afile", "existing_folder"]  # what every case folder holds before the run


def prepare_case_folder(folder) -> None:
    """A case folder with a regular file and an empty folder, for the bad-output-path cases."""
    folder.mkdir()
    (folder / "afile").write_text("a regular file\n")
    (folder / "existing_folder").mkdir()


def run_parallel(commands: dict, timeout: float) -> dict:
    """Run ``pinsts ARGS`` for every {name: (args, cwd)} at once, each in its own process.
    Returns {name: (returncode, stdout, stderr)}."""
    import subprocess
    import sys

    procs = {
        name: subprocess.Popen(
            [sys.executable, "-m", "pinsts.cli", *args],
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, (args, cwd) in commands.items()
    }
    results = {}
    for name, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=timeout)
        results[name] = (proc.returncode, stdout, stderr)
    return results


def run_cli_cases(command: str, cases: dict, root, output_of, timeout: float) -> dict:
    """Run ``pinsts <command> ARGS --output OUT`` for every case at once, each in its own folder
    (``prepare_case_folder``).

    ``cases``: {name: (args, rel)}; ``output_of(folder, rel)`` gives the --output value. Returns
    {name: (folder, output, returncode, stdout, stderr)}.
    """
    commands, places = {}, {}
    for i, (name, (args, rel)) in enumerate(cases.items()):
        folder = root / f"case{i}"
        prepare_case_folder(folder)
        output = output_of(folder, rel)
        commands[name] = ([command, *args, "--output", output], None)
        places[name] = (folder, output)
    return {name: (*places[name], *run) for name, run in run_parallel(commands, timeout).items()}


def without_timing(records: list[dict]) -> list[dict]:
    """Experiment records (``results.jsonl``) without what a rerun may change: every solve's ``time_s``,
    and in a race (``Method("robust")``) where the solve it did not keep stopped; the kept solve and its
    figures stay."""
    import json

    records = json.loads(json.dumps(records))
    for r in records:
        solves = [*(p for m in r["methods"].values() for p in m.values()), *r.get("shared_robot", {}).values()]
        for solve in solves:
            solve.pop("time_s")
            race = solve.get("race")
            if race is not None:
                race["runs"] = {name: run for name, run in race["runs"].items() if name == race["kept"]}
    return records
