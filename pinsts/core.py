"""The compiled core (``pinsts/_core.cpp``): loading it, and the choice of its sensitivity kernels.

The compiled core runs the solver's per-knot loops in C++ on Pinocchio's own algorithms; the backend
``pinsts.backend.compiled`` is its only user, beside the Python reference ``pinsts.backend.python``
(``tests/test_core.py`` holds the two to 1e-12). Which one runs is decided in one place,
``pinsts.backend.choose`` (``PINSTS_CORE``: ``python`` or ``compiled``; the compiled core by default
where it was built). Where it was not (no compiler at install time), pinsts runs on the Python path and
says so once.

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


_said: set[str] = set()  # what has been said on stderr (once per process)


def say_once(message: str) -> None:
    """``message`` on stderr, once per process."""
    if message not in _said:
        _said.add(message)
        print(message, file=sys.stderr)


def why() -> str:
    """Why the compiled core does not load ("" where it does)."""
    return _WHY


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


def _dense_capsule():
    """The closed chain's dense recursion of ``pinsts._kernels`` where the other kernel is chosen, else None."""
    if _kernel_capsule() is None:
        return None
    from . import _kernels

    return getattr(_kernels, "dense_sensitivities", None)


def select_kernels(simd: bool = True) -> str:
    """Run the compiled core's sensitivity recursions (the plant's and the closed chain's dense one) on the
    AVX2/FMA kernels (``simd``: where this CPU has both and they were built) or on the core's own, for the
    rest of the process; returns ``kernels()``."""
    if _core is not None:
        _core.use_kernels(_kernel_capsule() if simd else None)
        _core.use_dense_kernel(_dense_capsule() if simd else None)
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
        say_once(f"pinsts: {SIMD_ENV} must be 'baseline' or 'avx2-fma', got {choice!r}; ignored")
    return choice != "baseline"


select_kernels(_simd_choice())  # the process's choice, once at import
