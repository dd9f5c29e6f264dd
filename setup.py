"""The compiled core's build (pinsts/_core.cpp, pinsts/_rollout.cpp, pinsts/_problem.cpp, pinsts/_chain.cpp), with setuptools' Extension; the project itself is
declared in pyproject.toml.

The core (four translation units, pinsts/_rollout.cpp, _chain.cpp, _core.cpp and _problem.cpp, compiled side by side) is
compiled against the headers and libraries of the installed `pin` wheel (its cmeel prefix:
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
from concurrent.futures import ThreadPoolExecutor

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class ParallelBuildExt(build_ext):
    """``build_ext`` that compiles the extensions side by side and each one's sources in parallel, one
    compiler process per source, as many at once as there are CPUs (the core's three translation units
    take about 85, 55 and 35 s here, the kernels 10 s; setuptools alone would compile them one after the
    other). The objects and the links are setuptools' own."""

    def finalize_options(self):
        super().finalize_options()
        if not self.parallel:
            self.parallel = os.cpu_count() or 1

    def build_extension(self, ext):
        compiler = self.compiler
        serial = compiler.compile

        def compile(sources, output_dir=None, macros=None, include_dirs=None, debug=0, extra_preargs=None,
                    extra_postargs=None, depends=None):
            macros, objects, extra_postargs, pp_opts, build = compiler._setup_compile(
                output_dir, macros, include_dirs, sources, depends, extra_postargs
            )
            cc_args = compiler._get_cc_args(pp_opts, debug, extra_preargs)

            def one(obj):
                src, src_ext = build[obj]
                compiler._compile(obj, src, src_ext, cc_args, extra_postargs, pp_opts)

            with ThreadPoolExecutor(max(1, min(len(objects), os.cpu_count() or 1))) as pool:
                list(pool.map(one, objects))
            return objects

        compiler.compile = compile
        try:
            super().build_extension(ext)
        finally:
            compiler.compile = serial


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
            sources=["pinsts/_rollout.cpp", "pinsts/_chain.cpp", "pinsts/_core.cpp", "pinsts/_problem.cpp"],  # the largest first, side by side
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


setup(ext_modules=_extensions(), cmdclass={"build_ext": ParallelBuildExt})
