"""Float64 JAX without touching the user's global configuration.

The HSMM kernels need float64 (log-likelihoods of long demonstrations, 1e-9 checks against
brute force). Flipping ``jax_enable_x64`` globally at import time would change the dtype of
every other JAX array in the user's program, so this package never does that. Instead every
public call that runs a kernel is wrapped in :func:`x64`, JAX's own thread-local context
manager ``jax.enable_x64(True)`` (public in JAX >= 0.6; older JAX: ``jax.experimental.enable_x64``).
Inside the context, jit traces and compiles float64 kernels (the x64 flag is part of JAX's
trace context and therefore of the jit cache key); outside it nothing changes. Results are
returned to the caller as numpy float64 arrays.
"""

from __future__ import annotations

import contextlib

import jax


def x64() -> contextlib.AbstractContextManager:
    """Context manager enabling float64 in JAX for the enclosed block only (thread-local).

    Returns
    -------
    A context manager (JAX's ``enable_x64(True)``; a no-op one on a JAX without it).
    """
    ctx = getattr(jax, "enable_x64", None)
    if ctx is not None and callable(ctx):
        try:
            return ctx(True)
        except TypeError:  # pragma: no cover - very old signatures
            pass
    try:  # pragma: no cover - JAX < 0.6
        from jax.experimental import enable_x64

        return enable_x64(True)
    except ImportError:  # pragma: no cover
        return contextlib.nullcontext()
