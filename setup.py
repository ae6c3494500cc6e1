"""Build of the optional compiled kernels: the HSMM recursions (``csrc/hsmm_kernel.cc``: XLA FFI
custom calls and the online step), dynamic time warping (``csrc/dtw.cc``, plain CPython) and the
impedance controller's 1 kHz loop (``csrc/impedance.cc``, plain CPython).

Everything else about the package is declared in pyproject.toml. The kernel is one C++17 file
with no dependency but the XLA FFI headers, which ship with jaxlib (``jax.ffi.include_dir()``;
jaxlib is a build requirement, so they are found in pip's isolated build environment). It is
optional: without a C++17 compiler, without the headers, or if the compilation fails, the
install still succeeds with a warning and ``hsmmgmr.models._ffi.status()`` says that the
pure-JAX kernels are in use.

Set ``HSMMGMR_NO_EXTENSION=1`` to skip the build.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

EXT_NAME = "hsmmgmr.models._hsmm_kernel"
DTW_NAME = "hsmmgmr._dtw"
LOOP_NAME = "hsmmgmr.robots._impedance"
# plain CPython extensions with a pure-Python fallback each: what the fallback is
FALLBACKS = {
    DTW_NAME: "hsmmgmr.metrics will use its numpy DTW",
    LOOP_NAME: "the rollouts will use numpy's eq. (22) and the Python 1 kHz loop",
}


def _warn(msg: str) -> None:
    print(f"hsmmgmr: {msg}; the pure-JAX HSMM kernels will be used", file=sys.stderr)


def _jaxlib_include() -> tuple[str | None, str]:
    """(include dir of jaxlib's XLA FFI headers or None, jaxlib version) without importing jax."""
    spec = importlib.util.find_spec("jaxlib")
    if spec is None or not spec.submodule_search_locations:
        return None, "none"
    inc = os.path.join(list(spec.submodule_search_locations)[0], "include")
    try:
        version = importlib.metadata.version("jaxlib")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    ok = os.path.isfile(os.path.join(inc, "xla", "ffi", "api", "ffi.h"))
    return (inc if ok else None), version


class OptionalBuildExt(build_ext):
    """build_ext whose failure (no compiler, compile error) is a warning, not an error."""

    def build_extensions(self) -> None:
        unix = self.compiler.compiler_type != "msvc"
        for ext in self.extensions:
            if unix:
                # -fopenmp-simd: vectorised reductions from `omp simd` without the OpenMP
                # runtime; hidden visibility: only PyInit is exported
                # -ffp-contract=off: no fused multiply-add, the operations round as numpy's
                ext.extra_compile_args = ["-std=c++17", "-O3", "-fopenmp-simd", "-ffp-contract=off"]
                ext.extra_compile_args += ["-fvisibility=hidden", "-Wno-attributes", "-g0"]
                ext.extra_compile_args += ["-pthread"]  # std::thread in the HSMM kernel
                ext.extra_link_args = [*ext.extra_link_args, "-pthread"]
                # jaxlib's headers as system headers: their warnings are not ours
                for inc in ext.include_dirs:
                    ext.extra_compile_args += ["-isystem", inc]
                ext.include_dirs = []
            else:
                ext.extra_compile_args = ["/std:c++17", "/O2"]
        super().build_extensions()

    def run(self) -> None:
        try:
            super().run()
        except Exception as exc:  # noqa: BLE001 - any build failure falls back to pure JAX
            _warn(f"the compiled HSMM kernel was not built ({type(exc).__name__}: {exc})")

    def build_extension(self, ext: Extension) -> None:
        try:
            super().build_extension(ext)
        except Exception as exc:  # noqa: BLE001
            if ext.name in FALLBACKS:
                print(
                    f"hsmmgmr: compiling {ext.name} failed ({type(exc).__name__}: {exc}); "
                    f"{FALLBACKS[ext.name]}",
                    file=sys.stderr,
                )
            else:
                _warn(f"compiling {ext.name} failed ({type(exc).__name__}: {exc})")


def _extensions() -> list[Extension]:
    if os.environ.get("HSMMGMR_NO_EXTENSION", "") not in ("", "0"):
        _warn("HSMMGMR_NO_EXTENSION is set, the compiled HSMM kernel is not built")
        return []
    # plain CPython, no dependency, each with a pure-Python fallback (FALLBACKS): dynamic time
    # warping of hsmmgmr.metrics; eq. (22) and the rollouts' 1 kHz stretch (MuJoCo is called
    # through the addresses of its loaded library, hsmmgmr/robots/_fastloop.py)
    dtw, loop = (
        Extension(name, sources=[src], depends=["csrc/py_buffer.h"], language="c++", optional=True)
        for name, src in ((DTW_NAME, "csrc/dtw.cc"), (LOOP_NAME, "csrc/impedance.cc"))
    )
    inc, version = _jaxlib_include()
    if inc is None:
        _warn("jaxlib's XLA FFI headers were not found at build time")
        return [dtw, loop]
    return [
        dtw,
        loop,
        Extension(
            EXT_NAME,
            sources=["csrc/hsmm_kernel.cc"],
            depends=["csrc/py_buffer.h"],
            include_dirs=[inc],
            define_macros=[("HSMMGMR_JAXLIB_VERSION", f'"{version}"')],
            language="c++",
            optional=True,
        ),
    ]


setup(ext_modules=_extensions(), cmdclass={"build_ext": OptionalBuildExt})
