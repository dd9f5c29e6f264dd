"""A race of solves of one problem: the solve that converges in the fewest iterations is kept, the others
stopped as soon as they cannot beat it (``Method("robust")``: the cold start against the memory of
motion).

Each run is a function ``run(stop) -> ILQRResult`` that passes ``stop(iterations)`` on to its
solves (``Solver.solve(stop=...)``, counting its iterations from its first solve). The runs go on
threads of their own, the last on the caller's: the compiled core releases Python's lock in its
rollouts, linearisations and line searches, so two runs take two cores.

The outcome does not depend on the threads' timing: a run is stopped only once it has made more
iterations than a run that has converged, so the kept run is the one of the fewest iterations to
convergence whatever the threads' speeds (equal counts: the lower emulation cost, then the first run).
The race ends as soon as that is decided: a run that has already made more iterations than the winner
is not waited for (its thread ends at its next ``stop``). Only how far a stopped run got depends on
timing. Where no run converges, the race waits for every run and keeps the lowest total cost.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import replace

from .ilqr import ILQRResult

Run = Callable[[Callable[[int], bool]], ILQRResult]


class Board:
    """What the runs of a race have done (thread-safe): the fewest iterations to convergence reached so
    far (``best``), each run's iterations at its last ``stop`` and each finished run's outcome."""

    def __init__(self, names):
        self.changed = threading.Condition()
        self.best = float("inf")
        self.made = {name: 0 for name in names}
        self.finished: dict[str, ILQRResult] = {}
        self.errors: list[BaseException] = []

    def stop(self, name: str) -> Callable[[int], bool]:
        """The ``stop`` of run ``name``: True once it has made more iterations than a converged run."""
        def stop(iterations: int) -> bool:
            with self.changed:
                self.made[name] = iterations
                self.changed.notify_all()
                return iterations > self.best
        return stop

    def finish(self, name: str, result: ILQRResult | None = None, error: BaseException | None = None) -> None:
        with self.changed:
            if error is not None:
                self.errors.append(error)
            else:
                self.finished[name] = result
                self.made[name] = result.iterations
                if result.converged:
                    self.best = min(self.best, result.iterations)
            self.changed.notify_all()

    def decided(self) -> bool:
        """Whether every run has finished, or has made more iterations than the best converged one (it
        can no longer be kept, whatever it does next)."""
        return bool(self.errors) or all(n in self.finished or self.made[n] > self.best for n in self.made)


def _kept(finished: dict[str, ILQRResult], names: list[str]) -> str:
    """The name of the run to keep: the fewest iterations among the converged, then the lower emulation
    cost (in the runs' order for equal ones); with none converged, the lowest total cost."""
    order = [n for n in names if n in finished]
    converged = [n for n in order if finished[n].converged]
    if converged:
        return min(converged, key=lambda n: (finished[n].iterations, finished[n].cost, order.index(n)))
    return min(order, key=lambda n: (finished[n].total_cost, order.index(n)))


def race(runs: dict[str, Run], parallel: bool = True) -> ILQRResult:
    """Run each of ``runs`` ({name: run(stop) -> ILQRResult}, at least one) and return the result of the
    one that converges in the fewest iterations (module docstring). ``parallel=False`` runs them one
    after the other, with the same outcome.

    The kept result's ``race["kept"]`` names its run; its ``iterations`` are its own (the race's length in iterations where it converged;
    with none converged, the most any run made), ``time_s`` the race's wall time, and ``race`` holds each
    run's iterations and status (a run not waited for: ``'stopped'`` at the iterations it had made)."""
    if not runs:
        raise ValueError("a race needs at least one run")
    t0 = time.perf_counter()
    names = list(runs)
    board = Board(names)

    def go(name: str) -> None:
        try:
            result = runs[name](board.stop(name))
        except BaseException as error:  # re-raised on the caller's thread
            board.finish(name, error=error)
            return
        board.finish(name, result)

    if parallel:
        for name in names[:-1]:
            threading.Thread(target=go, args=(name,), daemon=True).start()
        go(names[-1])
        with board.changed:
            board.changed.wait_for(board.decided)
    else:
        for name in names:
            go(name)
    with board.changed:
        if board.errors:
            raise board.errors[0]
        finished, made = dict(board.finished), dict(board.made)
    name = _kept(finished, names)
    result = finished[name]
    laps = {
        n: {"iterations": finished[n].iterations, "status": finished[n].status} if n in finished
        else {"iterations": made[n], "status": "stopped"}
        for n in names
    }
    iterations = result.iterations if result.converged else max(r.iterations for r in finished.values())
    return replace(
        result, iterations=iterations, time_s=time.perf_counter() - t0, race={"kept": name, "runs": laps}
    )
