"""Where the per-knot work runs: the Python reference or the compiled core, chosen once, here.

A backend makes a solver's problem (``Backend.problem(ocp, extra, timer)``: ``evaluate``, ``model``,
``damped_step``, ``factor``; ``backend.python`` states the interface) and runs the kinematic loops the
tasks need (``kinematics``, ``motion_torques``, ``ik``, ``ik_path``). Two backends, each a class of its
own as mim_solvers keeps its Python SQP beside the C++ one:

- ``python`` (``backend.python.PythonBackend``): every loop in Python on Pinocchio's bindings; the
  reference, and the fallback where the core was not built;
- ``compiled`` (``backend.compiled.CompiledBackend``): the same steps in C++ (``pinsts._core``).

``choose(name)`` is the one place that decides: ``name`` if given (``"python"``, ``"compiled"`` or a
backend object), else the environment variable ``PINSTS_CORE``, else the compiled core when it was
built. The tests hold the two to 1e-12 (``tests/test_core.py``).
"""

from __future__ import annotations

import os

from .. import core
from ..errors import PinstsError
from .compiled import COMPILED, CompiledBackend, CompiledProblem
from .python import Evaluation, Model, PythonBackend, PythonProblem, Stacked, Step, Timer, timed

ENV = core.ENV  # PINSTS_CORE
NAMES = ("python", "compiled")
PYTHON = PythonBackend()

def choose(backend=None):
    """The backend to run: ``backend`` if given (a name of ``NAMES`` or a backend object), else
    ``$PINSTS_CORE`` (``python`` or ``compiled``), else the compiled core when available. Asking for the
    core where it is missing is an error; running on the Python path by default is said once (one line
    on stderr)."""
    if backend is not None and not isinstance(backend, str):
        return backend
    name = backend
    if name is None:
        choice = os.environ.get(ENV, "").strip().lower()
        if choice not in ("",) + NAMES:
            raise PinstsError(f"{ENV} must be 'python' or 'compiled', got {choice!r}")
        name = choice or None
    elif name not in NAMES:
        raise PinstsError(f"unknown backend {name!r}; choose one of {', '.join(NAMES)}")
    if name == "python":
        return PYTHON
    if not core.available():
        if name == "compiled":
            raise PinstsError(f"the compiled core is not available ({core.why()}); reinstall pinsts with a C++ compiler")
        core.say_once(f"pinsts: the compiled core is not available ({core.why()}); running on the Python path")
        return PYTHON
    return COMPILED


__all__ = [
    "COMPILED", "ENV", "NAMES", "PYTHON", "CompiledBackend", "CompiledProblem", "Evaluation", "Model", "PythonBackend", "PythonProblem", "Stacked", "Step",
    "Timer", "choose", "timed",
]
