"""Filtering kernels of the HSMM (docs/method.md section 4): the filtered state probabilities
from the position columns, for a whole sequence (``forward_h``, ``end_state_prob``; jitted
with a static ``backend`` like the kernels of :mod:`._hsmm_ops`) and one control tick at a time
(``forward_carry``, ``forward_tick``: the pure-JAX path of
:class:`hsmmgmr.models.online.ForwardRecursion`). Every pass here is
:func:`._hsmm_ops.forward_blocked` or the compiled kernel; nothing re-implements the recursion.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from hsmmgmr.models._hsmm_ops import (
    _check_backend,
    _forward,
    forward_blocked,
    gaussian_logpdf,
    make_tables,
)
from hsmmgmr.models.params import HSMMParams, HSMMTables

Array = jax.Array

__all__ = ["end_state_prob", "forward_carry", "forward_h", "forward_predict", "forward_tick"]


def forward_carry(tab: HSMMTables, M: int) -> tuple[Array, Array]:
    """The forward pass's state before the first step, for :func:`forward_blocked`'s
    ``carry``: the normalised buffer F (K, M, Dm) (empty) and the start weights s (K, M)."""
    Dm, K = tab.pmf.shape
    F0 = jnp.zeros((K, M, Dm), tab.pmf.dtype)
    s0 = jnp.broadcast_to(tab.init[:, None], (K, M))
    return F0, s0


@jax.jit
def forward_tick(
    tab: HSMMTables, lb: Array, carry: tuple[Array, Array]
) -> tuple[Array, Array, tuple[Array, Array]]:
    """One online step of :func:`forward_blocked` (T = B = 1, one sequence): lb (K,) ->
    (occupancy (K,), log p(z_t | z_{1:t-1}), next carry). The online filter's pure-JAX path
    (the compiled one is ``online_step`` of ``csrc/hsmm_kernel.cc``)."""
    _, ell, occ, c = forward_blocked(tab, lb[None, None, :], 1, True, carry, True)
    return occ[0, 0], ell[0, 0], c


@partial(jax.jit, static_argnames=("n",))
def forward_predict(tab: HSMMTables, carry: tuple[Array, Array], n: int) -> Array:
    """(n, K) predicted occupancy ``P(s_{t+tau} = i | z_1..z_t)``, tau = 1..n, from the online
    carry (method.md §4): :func:`forward_tick` continued with every log-emission 0 (no
    observation ahead); the carry is not changed (it is a value). Rows normalised to sum 1
    (all 0 where no state can go on)."""
    K = tab.init.shape[0]
    lb = jnp.zeros((K,), tab.init.dtype)

    def body(c, _):
        occ, _, c = forward_tick(tab, lb, c)
        return c, occ

    _, occ = jax.lax.scan(body, carry, None, length=n)
    tot = jnp.sum(occ, axis=1, keepdims=True)
    return jnp.where(tot > 0, occ / jnp.where(tot > 0, tot, 1.0), 0.0)


@partial(jax.jit, static_argnames=("d_max", "backend"))
def forward_h(
    init: Array,
    trans: Array,
    dur_mean: Array,
    dur_var: Array,
    means: Array,
    covs: Array,
    X: Array,
    d_max: int,
    backend: str = "jax",
) -> Array:
    """Filtered state probabilities h (T, K) of X (T, Din), emissions (means, covs) on the input
    dims: ``h_t(i) = P(s_t = i | x_1..x_t)`` (method.md §4, duration survival, not the pmf).

    A row with no mass left (every state's density underflowed) is NaN; the caller raises."""
    _check_backend(backend)
    params = HSMMParams(init, trans, dur_mean, dur_var, means, covs)
    tab = make_tables(params, d_max)
    logb = gaussian_logpdf(X, means, covs)[None]
    _, _, occ = _forward(tab, logb, d_max, backend, with_occ=True)
    occ = occ[0]
    tot = jnp.sum(occ, axis=1, keepdims=True)
    return jnp.where(tot > 0, occ / jnp.where(tot > 0, tot, 1.0), jnp.nan)


@partial(jax.jit, static_argnames=("d_max", "backend"))
def end_state_prob(
    init: Array,
    trans: Array,
    dur_mean: Array,
    dur_var: Array,
    means: Array,
    covs: Array,
    X: Array,
    length: int | Array,
    d_max: int,
    backend: str = "jax",
) -> Array:
    """(K,) P(the last segment, ending exactly at sample ``length``, is state i | x_1..x_T):
    the normalised segment-end alpha_T of method.md §3-4 (the smoothed state at the end)."""
    _check_backend(backend)
    params = HSMMParams(init, trans, dur_mean, dur_var, means, covs)
    tab = make_tables(params, d_max)
    logb = gaussian_logpdf(X, means, covs)[None]
    alpha, _, _ = _forward(tab, logb, d_max, backend, with_occ=False)
    a = alpha[0, length - 1]
    return a / jnp.sum(a)
