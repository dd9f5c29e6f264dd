"""The compiled core's build (pinsts/_core.cpp), with setuptools' Extension; the project itself is
declared in pyproject.toml.

The core is compiled against the headers and libraries of the installed `pin` wheel (its cmeel prefix:
Pinocchio, boost.python, eigenpy) and Eigen from `cmeel-eigen` (build requirements in pyproject.toml).
It is optional: where it cannot be built (no C++ compiler), pinsts installs without it and runs on the
Python path (pinsts.core says so once). On x86-64 a second, small module (pinsts/_kernels.cpp: Eigen only,
compiled with -mavx2 -mfma) holds the sensitivity recursion for CPUs with AVX2 and FMA; the core is built
for SSE2 like the pin wheel it links to, whose Eigen alignment it must share. PINSTS_CORE_SIMD=baseline
at build time leaves the kernels out.
"""

import os
import platform
import sys

from setuptools import Extension, setup


def _cmeel_prefix() -> str:
    """The cmeel prefix that holds Pinocchio's headers (``.../site-packages/cmeel.prefix``)."""
    for path in sys.path:
        prefix = os.path.join(path, "cmeel.prefix")
        if os.path.isdir(os.path.join(prefix, "include", "pinocchio")):
            return prefix
    return ""


def _extensions() -> list:
    prefix = _cmeel_prefix()
    try:
        import numpy
    except ImportError:
        numpy = None
    if not prefix or numpy is None:
        print("pinsts: pin (Pinocchio) or numpy not found at build time: no compiled core", file=sys.stderr)
        return []
    lib = os.path.join(prefix, "lib")
    return _kernels(prefix) + [
        Extension(
            "pinsts._core",
            sources=["pinsts/_core.cpp"],
            include_dirs=[os.path.join(prefix, "include"), os.path.join(prefix, "include", "eigen3"), numpy.get_include()],
            define_macros=[
                ("NDEBUG", None),
                ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", None),  # Pinocchio's own interface definitions
                ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
                ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
            ],
            extra_compile_args=["-std=c++17", "-O3", "-g0"],
            library_dirs=[lib],
            runtime_library_dirs=[lib],
            libraries=["pinocchio_default", f"boost_python{sys.version_info.major}{sys.version_info.minor}", "eigenpy"],
            language="c++",
            optional=True,  # no compiler: install without it (the Python path)
        )
    ]


def _kernels(prefix: str) -> list:
    """The AVX2/FMA kernels (pinsts/_kernels.cpp) on x86-64, unless PINSTS_CORE_SIMD=baseline: Eigen only,
    compiled with -mavx2 -mfma whatever the build machine (pinsts.core loads them only on a CPU that has
    both). Optional like the core: without them the core runs its own recursion."""
    if platform.machine().lower() not in ("x86_64", "amd64") or os.environ.get("PINSTS_CORE_SIMD") == "baseline":
        return []
    return [
        Extension(
            "pinsts._kernels",
            sources=["pinsts/_kernels.cpp"],
            include_dirs=[os.path.join(prefix, "include", "eigen3")],
            define_macros=[("NDEBUG", None)],
            extra_compile_args=["-std=c++17", "-O3", "-g0", "-mavx2", "-mfma", "-fvisibility=hidden"],
            language="c++",
            optional=True,
        )
    ]


setup(ext_modules=_extensions())
