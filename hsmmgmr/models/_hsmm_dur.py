"""Explicit durations of the HSMM: the discretised Gaussian pmf and its exact M-step.

Durations are Gaussians ``N(mu_i, var_i)`` evaluated at the integers ``d = 1..d_max`` and
normalised (docs/method.md section 3). Pure JAX, float64 under :func:`._jax.x64`; ``K`` states,
``Dm = d_max``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax
from jax.scipy.special import logsumexp

Array = jax.Array


def duration_log_pmf(dur_mean: Array, dur_var: Array, d_max: int) -> Array:
    """(d_max, K) log of the Gaussian evaluated at d = 1..d_max and normalised (method.md §3)."""
    d = jnp.arange(1, d_max + 1, dtype=dur_mean.dtype)[:, None]
    logits = -0.5 * (d - dur_mean[None, :]) ** 2 / dur_var[None, :]
    return logits - logsumexp(logits, axis=0, keepdims=True)


def _dur_logz(mu: Array, var: Array, d: Array) -> Array:
    """log-normaliser of the discretised Gaussian on the grid d (Dm, 1): (K,)."""
    return logsumexp(-0.5 * (d - mu) ** 2 / var, axis=0)


def duration_mstep(
    mom: Array,
    old_mean: Array,
    old_var: Array,
    min_var: Array | float,
    d_max: int,
    n_newton: int = 12,
) -> tuple[Array, Array]:
    """Exact M-step of the discretised, truncated Gaussian duration (moment matching on d=1..Dm).

    ``mom`` (3, K) holds ``n_i = sum_d N_i(d)``, ``sum_d d N_i(d)``, ``sum_d d^2 N_i(d)`` of the
    expected segment-duration counts. The duration pmf ``p(d) ∝ exp(-(d-mu)^2 / (2 var))`` on
    ``d = 1..Dm`` is an exponential family in ``(d, d^2)``: these moments are its sufficient
    statistics, and its maximum-likelihood fit matches the model's first two moments ON THE
    GRID to those of the posterior duration distribution. Starting from plain moment matching
    (posterior mean and variance), a few safeguarded Newton steps in standardised natural
    parameters do that exactly, under ``var >= min_var``. The result is accepted per state only
    if it does not lower ``sum_d N(d) log p(d)`` below the old parameters' value (so EM stays
    monotone); states without counts keep their parameters.
    """
    dt = mom.dtype
    K = mom.shape[1]
    d = jnp.arange(1, d_max + 1, dtype=dt)[:, None]
    n = mom[0]
    has = n > 1e-12
    ns = jnp.where(has, n, 1.0)
    m1 = mom[1] / ns
    vpost = jnp.maximum(mom[2] / ns - m1 * m1, 0.0)
    var0 = jnp.maximum(vpost, min_var)
    s = jnp.sqrt(var0)
    u = (d - m1) / s  # (Dm, K)
    Eu2 = vpost / (s * s)  # E_q[u] = 0 by construction
    b_lo = -(s * s) / (2.0 * min_var)  # var >= min_var  <=>  b >= b_lo (b < 0)
    max_var = jnp.maximum(float(d_max) ** 2, min_var)
    b_hi = -(s * s) / (2.0 * max_var)  # var <= d_max^2 (flatter is uniform on the grid anyway)
    a = jnp.zeros((K,), dt)
    b = jnp.full((K,), -0.5, dt)
    steps = jnp.array([1.0, 0.5, 0.25, 0.125, 1.0 / 16, 1.0 / 64, 0.0], dt)[:, None]

    def obj(ca, cb):  # per-count objective E_q[log p], candidates (C, K)
        logits = ca[:, None, :] * u + cb[:, None, :] * u * u
        return cb * Eu2 - logsumexp(logits, axis=1)

    def body(_, ab):
        a, b = ab
        logits = a * u + b * u * u
        p = jax.nn.softmax(logits, axis=0)
        m_u = jnp.sum(p * u, axis=0)
        m_u2 = jnp.sum(p * u * u, axis=0)
        cu = u - m_u
        cu2 = u * u - m_u2
        h11 = jnp.sum(p * cu * cu, axis=0) + 1e-12
        h12 = jnp.sum(p * cu * cu2, axis=0)
        h22 = jnp.sum(p * cu2 * cu2, axis=0) + 1e-12
        g1 = -m_u
        g2 = Eu2 - m_u2
        det = h11 * h22 - h12 * h12
        da = (h22 * g1 - h12 * g2) / det
        db = (h11 * g2 - h12 * g1) / det
        # projected direction: if b would leave the feasible set, fix b at the bound
        bnew = b + db
        clipped = (bnew < b_lo) | (bnew > b_hi)
        da1 = g1 / h11  # 1-D Newton in a with b at the bound
        db = jnp.where(clipped, jnp.clip(bnew, b_lo, b_hi) - b, db)
        da = jnp.where(clipped, da1, da)
        da = jnp.where(jnp.isfinite(da), da, 0.0)
        db = jnp.where(jnp.isfinite(db), db, 0.0)
        ca = a[None] + steps * da[None]
        cb = jnp.clip(b[None] + steps * db[None], b_lo, b_hi)
        f = obj(ca, cb)
        f = jnp.where(jnp.isfinite(f), f, -jnp.inf)
        best = jnp.argmax(f, axis=0)
        a = jnp.take_along_axis(ca, best[None], axis=0)[0]
        b = jnp.take_along_axis(cb, best[None], axis=0)[0]
        return a, b

    # Newton converges in a few steps; once a step leaves (a, b) exactly unchanged, every later
    # step would too (it is a function of (a, b) alone), so stopping there gives the bits of
    # all n_newton steps at a fraction of their cost (each evaluates 7 candidates on (Dm, K)).
    def cond(c):
        i, moved, _ = c
        return (i < n_newton) & moved

    def step(c):
        i, _, ab = c
        a1, b1 = body(i, ab)
        moved = jnp.any((a1 != ab[0]) | (b1 != ab[1]))
        return i + 1, moved, (a1, b1)

    _, _, (a, b) = lax.while_loop(cond, step, (jnp.int32(0), jnp.bool_(True), (a, b)))
    var = jnp.clip(-(s * s) / (2.0 * b), min_var, max_var)
    # a posterior piled up at d_max drives the unconstrained mean to infinity: keep it within
    # [-d_max, 2 d_max] (the guard below rejects the step if the clipping made it worse)
    mu = jnp.clip(m1 + a * var / s, -float(d_max), 2.0 * float(d_max))

    # monotonicity guard: sum_d N(d) log p(d) = -n [vpost + (m1 - mu)^2] / (2 var) - n logZ
    def total(mu_, var_):
        return -n * (vpost + (m1 - mu_) ** 2) / (2.0 * var_) - n * _dur_logz(mu_, var_, d)

    f_new = total(mu, var)
    f_old = total(old_mean, old_var)
    take = has & jnp.isfinite(mu) & jnp.isfinite(var) & (f_new >= f_old)
    return jnp.where(take, mu, old_mean), jnp.where(take, var, old_var)
