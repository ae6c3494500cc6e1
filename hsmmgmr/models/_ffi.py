"""Loader of the optional compiled HSMM kernel (XLA FFI custom calls on CPU).

The extension ``hsmmgmr.models._hsmm_kernel`` (source ``csrc/hsmm_kernel.cc``) is built at
install time when a C++17 compiler and the XLA FFI headers of jaxlib are available; the
install succeeds without it. :func:`available` says whether it loads and is registered with
XLA, :func:`reason` why not, and :func:`status` is the one-line statement of which backend
``backend="auto"`` selects. Setting the environment variable ``HSMMGMR_DISABLE_FFI=1`` before
the first use turns the extension off (the pure-JAX kernels then run everywhere).

:func:`forward` and :func:`backward` are the jax-callable wrappers: ``jax.ffi.ffi_call`` with an
explicit demonstration axis ``M`` and ``vmap_method="broadcast_all"`` (under :func:`jax.vmap`
every operand gets the batch axes in front, and the kernel loops over them). Both need float64
operands (:func:`hsmmgmr.models._jax.x64`) and run on CPU only.

:func:`set_num_threads` sets how many threads one batch call splits its demonstrations over
(process-wide, like ``OPENBLAS_NUM_THREADS``; the environment variable ``HSMMGMR_NUM_THREADS``
sets it at the first use). The default is 1: on VMs whose vCPUs are SMT siblings two threads
were slower, and the studies run one worker process per core. The results are the same bits
for any count.
"""

from __future__ import annotations

import importlib.metadata
import os

import jax
import jax.numpy as jnp
import numpy as np

_TARGETS = ("hsmmgmr_hsmm_forward", "hsmmgmr_hsmm_backward")
_state: tuple[bool, str] | None = None
_ENV_THREADS = "HSMMGMR_NUM_THREADS"
_threads: int | None = None  # None: not set yet (the environment's value at the first use)


def _positive_threads(n, what: str) -> int:
    if isinstance(n, str) and what == _ENV_THREADS:
        v = int(n.strip()) if n.strip().isdigit() else 0
    elif isinstance(n, (int, np.integer)) and not isinstance(n, bool):
        v = int(n)
    else:
        v = 0
    if v < 1:
        raise ValueError(
            f"{what}={n!r}: expected a positive integer (threads of the compiled HSMM kernel's "
            "batch passes; 1 is the default)"
        )
    return v


def get_num_threads() -> int:
    """Threads one batch call of the compiled kernel uses (``fit``, ``log_likelihood``,
    ``predict_proba`` over several demonstrations); 1 unless :func:`set_num_threads` or
    ``HSMMGMR_NUM_THREADS`` says otherwise."""
    global _threads
    if _threads is None:
        env = os.environ.get(_ENV_THREADS, "")
        _threads = 1 if env == "" else _positive_threads(env, _ENV_THREADS)
    return _threads


def set_num_threads(n: int) -> None:
    """Split the demonstrations of every batch call of the compiled kernel over ``n`` threads
    (process-wide; the same results for any ``n``). ValueError unless ``n`` is an integer
    >= 1. Without the compiled kernel the setting is kept and has no effect."""
    global _threads
    _threads = _positive_threads(n, "n")
    if _state is not None and _state[0]:
        from hsmmgmr.models import _hsmm_kernel

        _hsmm_kernel.set_threads(_threads)


def _smoke_test() -> str:
    """Run both calls once on a 2-state problem: "" if they run and agree with the JAX
    kernels, else what went wrong (catches an extension built against other XLA headers)."""
    from hsmmgmr.models import _hsmm_ops as ops
    from hsmmgmr.models._jax import x64
    from hsmmgmr.models.params import HSMMParams

    with x64():
        p = HSMMParams(
            jnp.array([0.6, 0.4]),
            jnp.array([[0.0, 1.0], [1.0, 0.0]]),
            jnp.array([2.0, 3.0]),
            jnp.array([1.0, 2.0]),
            jnp.array([[0.0], [1.0]]),
            jnp.array([[[1.0]], [[0.5]]]),
        )
        Z = jnp.linspace(-1.0, 2.0, 8).reshape(1, 8, 1)
        L = jnp.array([7], dtype=jnp.int32)
        ref = ops.estep(p, Z, L, d_max=4, backend="jax")
        got = ops.estep(p, Z, L, d_max=4, backend="ffi")
    for r, g in zip(ref, got, strict=True):
        r, g = np.asarray(r), np.asarray(g)
        if not np.allclose(g, r, rtol=1e-10, atol=1e-12):
            return "its results differ from the JAX kernels (built against other XLA headers?)"
    return ""


def _load() -> tuple[bool, str]:
    global _state
    if _state is not None:
        return _state
    if os.environ.get("HSMMGMR_DISABLE_FFI", "") not in ("", "0"):
        _state = (False, "the compiled HSMM kernel is disabled by HSMMGMR_DISABLE_FFI")
        return _state
    if not hasattr(jax, "ffi") or not hasattr(jax.ffi, "ffi_call"):
        _state = (False, f"jax {jax.__version__} has no jax.ffi (needs jax >= 0.4.38)")
        return _state
    try:
        from hsmmgmr.models import _hsmm_kernel
    except ImportError as exc:
        _state = (
            False,
            "the compiled HSMM kernel (hsmmgmr.models._hsmm_kernel) is not built or does not "
            f"load ({exc}); reinstall with a C++17 compiler: pip install -e .",
        )
        return _state
    if not hasattr(_hsmm_kernel, "online_predict"):
        _state = (
            False,
            "the compiled HSMM kernel is from an older hsmmgmr (no online prediction); rebuild it: "
            "pip install -e .",
        )
        return _state
    try:
        for name, capsule in _hsmm_kernel.handlers().items():
            jax.ffi.register_ffi_target(name, capsule, platform="cpu")
    except Exception as exc:  # registration is jaxlib's business: report, do not crash
        _state = (False, f"registering the compiled HSMM kernel with XLA failed: {exc}")
        return _state
    # an extension built against the headers of another jaxlib may still work (the FFI is
    # ABI-versioned), but is only trusted after one checked call
    built = _hsmm_kernel.build_info().get("jaxlib", "unknown")
    try:
        running = importlib.metadata.version("jaxlib")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover
        running = "unknown"
    if hasattr(_hsmm_kernel, "set_threads"):  # a bad HSMMGMR_NUM_THREADS raises here, each time
        _hsmm_kernel.set_threads(get_num_threads())
    _state = (True, "")
    if built != running:
        try:
            why = _smoke_test()
        except Exception as exc:
            why = f"a test call failed ({type(exc).__name__}: {exc})"
        if why:
            _state = (
                False,
                f"the compiled HSMM kernel was built against jaxlib {built} and jaxlib "
                f"{running} is running: {why}; reinstall: pip install -e .",
            )
    return _state


def available() -> bool:
    """True when the compiled kernel is importable and registered with XLA."""
    return _load()[0]


def reason() -> str:
    """Why :func:`available` is False ("" when it is True)."""
    return _load()[1]


def status() -> str:
    """One line: which HSMM backend ``backend="auto"`` uses, and why."""
    if available():
        return "hsmmgmr HSMM backend: ffi (compiled CPU kernel, hsmmgmr.models._hsmm_kernel)"
    return f"hsmmgmr HSMM backend: jax (pure-JAX kernels; {reason()})"


def _require() -> None:
    if not available():
        raise RuntimeError(f"the HSMM FFI kernel cannot be used: {reason()}")


def kernel():
    """The extension module itself (its ``online_new`` / ``online_reset`` / ``online_step``
    run the online filter's step); RuntimeError when it is not available."""
    _require()
    from hsmmgmr.models import _hsmm_kernel

    return _hsmm_kernel


def _f64(name: str, x):
    if x.dtype != jnp.float64:
        raise TypeError(
            f"{name}: the compiled HSMM kernel needs float64, got {x.dtype} "
            "(call it inside hsmmgmr.models._jax.x64())"
        )
    return x


def forward(logb, init, trans, hazard, cont):
    """Scaled forward pass (the recursion of :func:`._hsmm_ops.forward_blocked`).

    Parameters
    ----------
    logb : (M, T, K) log-emission densities (padded rows are harmless).
    init : (K,), trans : (K, K), hazard : (d_max, K), cont : (d_max - 1, K) tables
        (:func:`._hsmm_ops.make_tables`).

    Returns
    -------
    alpha : (M, T, K) ``alpha_t / p(z_{1:t})``; ell : (M, T) ``log p(z_t | z_{1:t-1})``;
    occ : (M, T, K) predicted occupancy times the scaled emission (filtered, unnormalised).
    """
    _require()
    args = [
        _f64(n, a)
        for n, a in zip(
            ("logb", "init", "trans", "hazard", "cont"),
            (logb, init, trans, hazard, cont),
            strict=True,
        )
    ]
    f64 = jnp.float64
    out = (
        jax.ShapeDtypeStruct(logb.shape, f64),
        jax.ShapeDtypeStruct(logb.shape[:-1], f64),
        jax.ShapeDtypeStruct(logb.shape, f64),
    )
    call = jax.ffi.ffi_call(_TARGETS[0], out, vmap_method="broadcast_all")
    return call(*args)


def backward(logb, lengths, alpha, ell, init, trans, pmf):
    """Backward pass and expected statistics of every demonstration.

    Parameters
    ----------
    logb : (M, T, K); lengths : (M,) integer valid lengths (>= 1); alpha, ell : the outputs of
    :func:`forward`; init (K,), trans (K, K), pmf (d_max, K).

    Returns
    -------
    logL : (M,) log-likelihoods; gamma : (M, T, K) ``P(state i at t | z)`` (0 on padded rows);
    u0 : (M, K) ``beta*_0`` on the posterior scale (the initial counts are ``init * u0``);
    xi_raw : (M, K, K) ``sum_t alpha_t(j) beta*_{t+1}(i)`` (the transition counts are
    ``trans * xi_raw``); dur : (M, 3, K) moments ``sum_d d^k N_i(d)``, k = 0, 1, 2, of the
    expected segment-duration counts.
    """
    _require()
    args = [
        _f64("logb", logb),
        lengths.astype(jnp.int32),
        _f64("alpha", alpha),
        _f64("ell", ell),
        _f64("init", init),
        _f64("trans", trans),
        _f64("pmf", pmf),
    ]
    M, T, K = logb.shape[-3:]
    lead = logb.shape[:-3]
    f64 = jnp.float64
    out = (
        jax.ShapeDtypeStruct(lead + (M,), f64),
        jax.ShapeDtypeStruct(logb.shape, f64),
        jax.ShapeDtypeStruct(lead + (M, K), f64),
        jax.ShapeDtypeStruct(lead + (M, K, K), f64),
        jax.ShapeDtypeStruct(lead + (M, 3, K), f64),
    )
    call = jax.ffi.ffi_call(_TARGETS[1], out, vmap_method="broadcast_all")
    return call(*args)
