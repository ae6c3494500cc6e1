"""Loader of the optional compiled HSMM kernel (XLA FFI custom calls on CPU).

The extension ``hsmmgmr.models._hsmm_kernel`` is built at install time when a C++17 compiler
is available. When it is missing (or fails to load) every kernel still runs in pure JAX:
:func:`available` says whether the extension can be used and :func:`reason` why not;
:func:`status` is the one-line statement of which backend ``"auto"`` selects.
"""

from __future__ import annotations

_REASON = "the compiled HSMM kernel (hsmmgmr.models._hsmm_kernel) is not built yet"


def available() -> bool:
    """True when the compiled kernel is importable and registered with XLA."""
    return False


def reason() -> str:
    """Why :func:`available` is False ("" when it is True)."""
    return "" if available() else _REASON


def status() -> str:
    """One line: which HSMM backend ``backend="auto"`` uses, and why."""
    if available():
        return "hsmmgmr HSMM backend: ffi (compiled CPU kernel)"
    return f"hsmmgmr HSMM backend: jax (pure JAX fallback; {reason()})"
