"""The compiled core (``pinsts/_core.cpp``) and the choice between it and the Python path.

The compiled core runs the solver's per-knot loops in C++ on Pinocchio's own algorithms. Each
function has its Python twin, which stays the reference and the fallback (``tests/test_core.py``
holds the two to 1e-12):

=================================  ==========================================
compiled (``pinsts._core``)         Python
=================================  ==========================================
``rollout``                         ``control.rollout``
``kinematics``                      ``kinematics.Workspace.kinematics``
``derivatives``                     ``dynamics.trajectory_derivatives``
``law_jacobians``                   ``control.ControlLaw.jacobians``
``sensitivities``                   the recursion of ``ilqr.Solver.linearise``
                                    (the core's runs on ``pinsts._kernels``
                                    where the CPU has AVX2 and FMA)
``CostProgram``                     the cost terms (``tasks.costs``) of
                                    ``ilqr.Solver.evaluate`` and their
                                    Jacobian in w (``Solver.gauss_newton``)
``motion_torques``                  ``dynamics.motion_torques``
``ik``, ``ik_path``                 ``tasks.robot._ik``,
                                    ``tasks.robot.planned_robot_motion``
``Cholesky``                        NumPy's, in ``ilqr._Factor`` (the damped
                                    step and its geodesic correction)
``Problem``                         a solver's problem bound once: its
                                    ``evaluate`` (``Solver.evaluate``: the
                                    rollout and the cost terms), its
                                    ``linearise`` (``Solver.linearise``:
                                    derivatives, law, sensitivities and
                                    cost Jacobian in one call, one
                                    kinematics pass) and its
                                    ``damped_step`` (``Solver.damped_step``,
                                    ``line_search`` and
                                    ``_geodesic_acceleration``)
=================================  ==========================================

Which path runs: ``compiled=True`` / ``False`` where a function takes it (``ilqr.Solver``,
``ilqr.solve``), else the environment variable ``PINSTS_CORE`` (``python`` or ``compiled``), else the
compiled core when it was built. Where it was not (no compiler at install time), pinsts runs on the
Python path and says so once.

The core is built for SSE2, like the pin wheel it links to. On x86-64 CPUs with AVX2 and FMA its
sensitivity recursion runs on the kernels of ``pinsts._kernels`` (``pinsts/_kernels.cpp``, compiled for
them): ``kernels()`` says which (``"avx2-fma"`` or ``"baseline"``), ``PINSTS_CORE_SIMD=baseline`` keeps
the core's own, and ``select_kernels`` chooses at run time. The two round differently (fused
multiply-adds), so a solve may end an iteration apart; both match the Python path to 1e-12.
"""

from __future__ import annotations

import os
import sys

import pinocchio  # noqa: F401  (registers the pin.Model and pin.Data converters the core takes)

from .errors import PinstsError

try:
    from . import _core
except ImportError as error:  # built without a compiler, or an incompatible build
    _core = None
    _WHY = str(error)
else:
    _WHY = ""

ENV = "PINSTS_CORE"
SIMD_ENV = "PINSTS_CORE_SIMD"


def available() -> bool:
    """Whether the compiled core was built and loads."""
    return _core is not None


def use_compiled(compiled: bool | None = None) -> bool:
    """Whether to run the compiled core: ``compiled`` if given, else ``$PINSTS_CORE`` (``python`` or
    ``compiled``), else the compiled core when available. Asking for it where it is missing is an
    error; running on the Python path by default is said once (one line on stderr)."""
    if compiled is None:
        choice = os.environ.get(ENV, "").strip().lower()
        if choice not in ("", "python", "compiled"):
            raise PinstsError(f"{ENV} must be 'python' or 'compiled', got {choice!r}")
        if choice == "python":
            return False
        compiled = True if choice == "compiled" else None
    if compiled and not available():
        raise PinstsError(f"the compiled core is not available ({_WHY}); reinstall pinsts with a C++ compiler")
    if compiled is None and not available():
        _say_once(f"pinsts: the compiled core is not available ({_WHY}); running on the Python path")
    return bool(compiled) if compiled is not None else available()


_said: set[str] = set()  # what has been said on stderr (once per process)


def _say_once(message: str) -> None:
    if message not in _said:
        _said.add(message)
        print(message, file=sys.stderr)


def cost_program(costs, T: int, nx: int, nu: int):
    """The compiled twin (``_core.CostProgram``) of the costs ``costs`` (``cost.Cost``, the emulation
    cost first), or None when a term has none (``Term.compiled_spec``): those costs then run on the
    Python path."""
    specs = []
    for cost in costs:
        more = cost.compiled_specs(T, nx, nu)
        if more is None:
            return None
        specs += more
    return _core.CostProgram(specs, len(costs[0].items))


def module():
    """The compiled module ``pinsts._core`` (``available()`` first)."""
    return _core


def _kernel_capsule():
    """The sensitivity kernel of ``pinsts._kernels`` where this CPU has AVX2 and FMA and it was built
    (checked before the module, compiled for them, is loaded), else None."""
    if _core is None or not _core.cpu_has_avx2_fma():
        return None
    try:
        from . import _kernels
    except ImportError:
        return None
    return _kernels.sensitivities


def select_kernels(simd: bool = True) -> str:
    """Run the compiled core's sensitivity recursion on the AVX2/FMA kernels (``simd``: where this CPU
    has both and they were built) or on the core's own, for the rest of the process; returns
    ``kernels()``."""
    if _core is not None:
        _core.use_kernels(_kernel_capsule() if simd else None)
    return kernels()


def kernels() -> str:
    """The compiled core's sensitivity recursion in use: ``"avx2-fma"`` (``pinsts._kernels``) or
    ``"baseline"`` (the core's own, SSE2)."""
    return "avx2-fma" if _core is not None and _core.kernels_in_use() else "baseline"


def _simd_choice() -> bool:
    """``$PINSTS_CORE_SIMD``: ``baseline`` keeps the core's own recursion; unset (or ``avx2-fma``) the
    kernels where the CPU has them; anything else is said once and ignored."""
    choice = os.environ.get(SIMD_ENV, "").strip().lower()
    if choice not in ("", "baseline", "avx2-fma"):
        _say_once(f"pinsts: {SIMD_ENV} must be 'baseline' or 'avx2-fma', got {choice!r}; ignored")
    return choice != "baseline"


select_kernels(_simd_choice())  # the process's choice, once at import
