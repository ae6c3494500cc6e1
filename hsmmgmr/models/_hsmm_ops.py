"""Pure JAX kernels of the explicit-duration HSMM (docs/method.md sections 3-4).

All functions are pure, take NamedTuple pytrees of arrays and are meant to run under
:func:`hsmmgmr.models._jax.x64` (float64). The jitted entry points (``em_step``, ``estep``,
``loglik``; the filtering ones are in :mod:`._hsmm_filter`) take a static ``backend``:
``"jax"`` runs the blocked kernels below, ``"ffi"`` the same recursions compiled in C++
(:mod:`._ffi`, ``csrc/hsmm_kernel.cc``); :func:`resolve_backend` maps ``"auto"`` to the one
available.
Shapes: ``K`` states, ``D`` data dims, ``Dm = d_max``, ``T`` (padded) length, ``M`` demos.

Recursions (segment-end convention of method.md section 3: the last segment ends exactly at T)
-------------------------------------------------------------------------------------------
Write ``b_t(i)`` for the emission density, ``p_i(d)`` for the duration pmf, ``S_i(d)`` for its
survival ``sum_{d' >= d} p_i(d')``, ``start_u(i)`` for the probability mass of a segment of state
``i`` starting at ``u + 1`` (``start_0 = pi``, ``start_u(i) = sum_j alpha_u(j) A[j, i]``).

Forward. ``F_t(d, i) = start_{t-d}(i) S_i(d) prod_{s=t-d+1}^{t} b_s(i)`` is the mass of "state
``i`` at ``t``, current segment started at ``t - d + 1``"; it obeys the shift recursion

    F_t(1, i) = start_{t-1}(i) b_t(i),   F_t(d, i) = F_{t-1}(d-1, i) [S_i(d)/S_i(d-1)] b_t(i),

and ``alpha_t(i) = sum_d p_i(d)/S_i(d) F_t(d, i) = sum_d start_{t-d}(i) p_i(d) prod b`` is the
segment-end forward variable of method.md section 4. The buffer ``F_t`` is (Dm, K): O(K Dm)
state, O(K (K + Dm)) work per step. It is kept normalised: ``sum F_t = 1`` after dividing by
``c_t``; then ``log c_t`` (plus the emission offset ``m_t``) is ``log p(z_t | z_{1:t-1})``, every
entry of ``F`` lies in [0, 1], and ``log L = sum_t log c_t + log sum_i alpha_T(i)``. The
emission offset ``m_t = max_i (log b_t(i) + log pred_t(i))`` (``pred`` = predicted occupancy)
makes the dominant term exactly 1, so ``c_t >= 1``: no underflow to 0 and no division by 0.
This is the "prefix sums of log-emissions" of method.md in product form: the segment product
``prod_{s=u+1}^{t} b_s`` is carried inside ``F`` rather than formed as ``exp(C_t - C_u)``.

Backward. ``H_t(e, i) = prod_{s=t+1}^{t+e} b_s(i) beta_{t+e}(i)`` (``e = 0..Dm-1``,
``H_t(0) = beta_t``, ``beta_T = 1``) with ``H_t(e) = b_{t+1} H_{t+1}(e-1)``;
``G_t(d, i) = p_i(d) b_{t+1}(i) H_{t+1}(d-1, i)`` is the likelihood of "a segment of ``i``
covers ``t+1..t+d`` and the rest follows", ``beta*_t = sum_d G_t``, ``beta_t = A beta*_t``.
The buffer is renormalised every step (log scale carried).

Expected statistics (per demonstration, each divided by its own likelihood):
``P(segment i, start t+1, duration d) = start_t(i) G_t(d, i) / L`` is accumulated over t into
a (Dm, K) table (never a (T, K, Dm) tensor); segment starts ``start_t beta*_t / L`` and ends
``alpha_t beta_t / L`` give ``gamma_t(i) = P(state i at t)`` by a difference of cumulative sums;
transitions ``alpha_t(j) A[j, i] beta*_t(i) / L``.
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from hsmmgmr.models import _ffi
from hsmmgmr.models._hsmm_dur import duration_log_pmf, duration_mstep
from hsmmgmr.models.params import HSMMParams, HSMMTables

Array = jax.Array
LOG2PI = math.log(2.0 * math.pi)
_CLIP = 700.0  # exp(700) ~ 1e304: finite; guards the 0 * inf of pathological scalings


BACKENDS = ("jax", "ffi")


def resolve_backend(backend: str) -> str:
    """Map a user choice ``"auto" | "jax" | "ffi"`` to the kernel backend that will run.

    ``"auto"`` is ``"ffi"`` when the compiled kernel loads (:func:`._ffi.available`), else
    ``"jax"``; ``"jax"`` and ``"ffi"`` are returned as they are (``"ffi"`` raises RuntimeError
    with the reason when the extension is not available). Anything else: ValueError.
    """
    if backend == "auto":
        return "ffi" if _ffi.available() else "jax"
    _check_backend(backend)
    return backend


def _check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise ValueError(
            f"backend must be one of {BACKENDS} (or 'auto' through resolve_backend), "
            f"got {backend!r}"
        )
    if backend == "ffi" and not _ffi.available():
        raise RuntimeError(
            f"backend='ffi' requested but {_ffi.reason()}; reinstall with a C++17 compiler "
            "(pip install -e .) or use backend='jax'/'auto'"
        )


# --------------------------------------------------------------------------------------------
# Durations and emissions
# --------------------------------------------------------------------------------------------
# jitted although the kernels call it inside their own jit: called eagerly (HSMM.tables, the
# online filter) each of its ~20 primitives would be compiled on its own (~1.5 s per shape)
@partial(jax.jit, static_argnames=("d_max",))
def make_tables(params: HSMMParams, d_max: int) -> HSMMTables:
    """Chain and duration tables (pmf, hazard, continuation) used by the recursions."""
    p = jnp.exp(duration_log_pmf(params.dur_mean, params.dur_var, d_max))
    surv = jnp.cumsum(p[::-1], axis=0)[::-1]  # S(d), summed from the tail (accurate)
    pos = surv > 0
    safe = jnp.where(pos, surv, 1.0)
    hazard = jnp.where(pos, jnp.minimum(p / safe, 1.0), 0.0)
    cont = jnp.where(pos[:-1], jnp.minimum(surv[1:] / safe[:-1], 1.0), 0.0)
    return HSMMTables(params.init, params.trans, p, hazard, cont)


def chol_factors(covs: Array) -> tuple[Array, Array]:
    """Inverse Cholesky factors ``W = L^{-1}`` (K, D, D) and ``log det`` (K,)."""
    L = jnp.linalg.cholesky(covs)
    eye = jnp.broadcast_to(jnp.eye(covs.shape[-1], dtype=covs.dtype), covs.shape)
    W = jax.scipy.linalg.solve_triangular(L, eye, lower=True)
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
    return W, logdet


def gaussian_logpdf(z: Array, means: Array, covs: Array) -> Array:
    """``log N(z; mu_k, Sigma_k)`` for every component: z (..., D) -> (..., K)."""
    W, logdet = chol_factors(covs)
    K, D = means.shape
    # y = W z - W mu: one (N, D) x (D, K D) GEMM instead of a (..., K, D) difference tensor
    # and a batched product (measured 1.6x faster on CPU). Both are centred on the mean of the
    # means first so that W z and W mu stay of the size of y (no cancellation to speak of).
    c = jnp.mean(means, axis=0)
    Wz = ((z - c).reshape(-1, D) @ W.reshape(K * D, D).T).reshape(z.shape[:-1] + (K, D))
    y = Wz - jnp.einsum("ked,kd->ke", W, means - c)
    return -0.5 * (D * LOG2PI + logdet) - 0.5 * jnp.sum(y * y, axis=-1)


# --------------------------------------------------------------------------------------------
# Blocked recursions (what the EM and the batch forward use)
# --------------------------------------------------------------------------------------------
# The per-step recursions of the module docstring (tests/models/_ref_hsmm.py: forward_scan;
# csrc/hsmm_kernel.cc: the compiled backend) touch the whole (Dm, K) buffer per step, and on
# CPU each such pass costs microseconds. The blocked form below splits time into blocks of B
# steps. Inside a block only segments that STARTED (forward) / END (backward) inside the block
# are carried in a small (B, K) buffer; the contribution of the segments that were already
# running at the block boundary is a linear function of the boundary buffer, computed once per
# block as one matrix product with fixed kernels, and multiplied inside the block by a running
# per-state product of the scaled emissions. The boundary buffer is rebuilt at the block end.
# Same numbers as the per-step recursion (to rounding), ~B times fewer passes over (Dm, K).
BLOCK = 32


def block_size(d_max: int) -> int:
    """Block length of the backward kernel (the padded T must be a multiple of it)."""
    return int(min(BLOCK, d_max))


def forward_block_size(d_max: int) -> int:
    """Block length of the forward kernel: 16 when the backward uses 32 (measured faster on
    CPU: the forward's in-block work grows with the block), else the same; divides block_size."""
    B = block_size(d_max)
    return B // 2 if B == BLOCK else B


def _surv(pmf: Array) -> Array:
    return jnp.cumsum(pmf[::-1], axis=0)[::-1]


def _fwd_tables(tab: HSMMTables, B: int) -> tuple[Array, Array, Array, Array, Array | None]:
    Dm, K = tab.pmf.shape
    dt = tab.pmf.dtype
    p = tab.pmf.T
    S = _surv(tab.pmf).T
    pe = jnp.concatenate([p, jnp.zeros((K, B), dt)], axis=1)
    Se = jnp.concatenate([S, jnp.zeros((K, B), dt)], axis=1)
    idx = np.arange(Dm)[:, None] + np.arange(1, B + 1)[None, :]  # (Dm, B): index of d + tau
    pos = S > 0
    Ss = jnp.where(pos, S, 1.0)[:, :, None]
    kap = jnp.where(pos[:, :, None], jnp.minimum(pe[:, idx] / Ss, 1.0), 0.0)  # p(d+tau)/S(d)
    sig = jnp.where(pos[:, :, None], jnp.minimum(Se[:, idx] / Ss, 1.0), 0.0)  # S(d+tau)/S(d)
    KS = jnp.concatenate([sig, kap], axis=2)  # (K, Dm, 2B)
    W1 = tab.cont.T[:, None, : B - 1]  # (K, 1, B-1)
    haz = tab.hazard.T
    W2 = haz[:, None, 1:B] * W1
    sigB = sig[:, None, : Dm - B, B - 1] if Dm > B else None  # (K, 1, Dm-B)
    return KS, W1, W2, haz[:, 0:1], sigB


def forward_blocked(
    tab: HSMMTables,
    logb: Array,
    B: int,
    with_occ: bool = True,
    carry: tuple[Array, Array] | None = None,
    return_carry: bool = False,
) -> tuple:
    """Blocked scaled forward pass over a batch of padded sequences.

    logb : (M, T, K) with T a multiple of B. Returns alpha (M, T, K) (alpha_t / p(z_{1:t})),
    ell (M, T) (log p(z_t | z_{1:t-1})), occ (M, T, K) (filtered occupancy; None unless
    ``with_occ``). Internally state-major layouts (K, M, ...) keep the block contractions
    batched GEMMs. ``carry`` (:func:`._hsmm_filter.forward_carry`'s layout) continues a pass
    where an earlier call with ``return_carry`` (which appends the final carry to the
    results) stopped: the online filter's fallback runs this with T = B = 1, one tick at a
    time.
    """
    M, T, K = logb.shape
    Dm = tab.pmf.shape[0]
    nb = T // B
    dt = logb.dtype
    KS, W1, W2, haz1, sigB = _fwd_tables(tab, B)
    AT = tab.trans.T
    lbb = logb.reshape(M, nb, B, K).transpose(1, 2, 3, 0)  # (nb, B, K, M)
    lbmax = jnp.max(lbb, axis=2, keepdims=True)  # fallback scale, hoisted out of the loop
    W12 = jnp.stack([W1, W2])  # (2, K, 1, B-1)

    def inner(c, x):
        E, s, P = c  # E (K, M, B) in-block buffer (F-form, lag 1..B); s = s_{t-1} (K, M); P
        lb, lbm, q, a = x
        r = jnp.sum(E[None, ..., : B - 1] * W12, axis=-1)
        pred = P * q + s + r[0]
        m = jnp.max(lb + jnp.log(pred), axis=0, keepdims=True)
        m = jnp.where(jnp.isfinite(m), m, lbm)
        bt = jnp.exp(jnp.minimum(lb - m, _CLIP))
        cc = jnp.sum(pred * bt, axis=0, keepdims=True)
        w = jnp.where(cc > 0, bt / jnp.where(cc > 0, cc, 1.0), 0.0)
        alpha = w * (P * a + haz1 * s + r[1])
        En = jnp.concatenate([s[..., None], E[..., : B - 1] * W1], axis=-1) * w[..., None]
        Pn = jnp.minimum(P * w, 1e300)
        sn = AT @ alpha
        out = (alpha, jnp.log(cc[0]) + m[0]) + ((pred * w,) if with_occ else ())
        return (En, sn, Pn), out

    def block(c, xb):
        F, s = c  # F (K, M, Dm) normalised forward buffer at the block start; s = s_{t0}
        lb_blk, lbm_blk = xb
        # dot in the (K, M, 2B) layout, then a small transpose: ~4x faster on XLA:CPU than
        # asking the dot for the (2B, K, M) layout directly
        old = jnp.einsum("kmd,kdj->kmj", F, KS).transpose(2, 0, 1)  # (2B, K, M)
        E0 = jnp.zeros((K, M, B), dt)
        P0 = jnp.ones((K, M), dt)
        (E, s, P), outs = lax.scan(inner, (E0, s, P0), (lb_blk, lbm_blk, old[:B], old[B:]))
        if Dm > B:
            Fn = jnp.concatenate([E, F[..., : Dm - B] * sigB * P[..., None]], axis=-1)
        else:
            Fn = E[..., :Dm]
        return (Fn, s), outs

    if carry is None:  # an empty buffer and the initial state distribution
        carry = (jnp.zeros((K, M, Dm), dt), jnp.broadcast_to(tab.init[:, None], (K, M)))
    c_end, outs = lax.scan(block, carry, (lbb, lbmax))
    alpha = outs[0].transpose(3, 0, 1, 2).reshape(M, T, K)
    ell = outs[1].transpose(2, 0, 1).reshape(M, T)
    occ = outs[2].transpose(3, 0, 1, 2).reshape(M, T, K) if with_occ else None
    return (alpha, ell, occ, c_end) if return_carry else (alpha, ell, occ)


def backward_blocked(
    tab: HSMMTables, logb: Array, lengths: Array, s_hat: Array, ell: Array, lsa: Array, B: int
) -> tuple[Array, Array, Array]:
    """Blocked backward pass + expected statistics.

    logb (M, T, K) (row t = time t+1), lengths (M,), s_hat (M, T, K) start weights at
    boundaries t = 0..T-1, ell (M, T) forward log-scales ``log p(z_t | z_{1:t-1})`` (0 on
    padded rows), lsa (M,) ``log sum_i alpha_T(i)`` of the scaled forward variable at the end.
    Returns u (M, T, K) = beta*_t w_t, v (M, T, K) = beta_t w_t and dur (3, K), the moments
    ``sum_d d^k N_i(d)`` (k = 0, 1, 2) of the expected segment-duration counts, summed over
    demonstrations (the discretised-Gaussian M-step needs nothing else); ``w_t = exp(Lambda_t +
    Omega_t - log L)`` puts forward x backward on the posterior scale.

    ``Lambda_t = sum_{s<t} ell_s``, the backward log-scale ``Omega_t`` and ``log L`` are each of
    the size of ``log L`` (1e4 on the standard workload): formed apart, their sum would lose
    ``eps |log L|`` (1e-12 relative in every posterior). Since ``log L - Lambda_t = sum_{s>=t}
    ell_s + lsa``, the exponent is carried instead as ``Omega_t - sum_{s>=t} ell_s``, whose
    per-step increments and size stay O(1).

    The contribution of the segments that end beyond the block (``old`` part) to the duration
    moments is ``sum_tau g_tau sum_e H(e) (e + tau)^k p(e + tau)``, obtained from the same block
    contraction as ``beta*`` by also contracting ``e H(e)`` and ``e^2 H(e)``.
    """
    M, T, K = logb.shape
    Dm = tab.pmf.shape[0]
    nb = T // B
    dt = logb.dtype
    p = tab.pmf.T  # (K, Dm)
    pe = jnp.concatenate([p, jnp.zeros((K, B), dt)], axis=1)
    idx = np.arange(Dm)[:, None] + np.arange(1, B + 1)[None, :] - 1  # p(e + tau): (Dm, B)
    KB = pe[:, idx]  # (K, Dm, B)
    pW = p[:, None, :B]
    A = tab.trans
    ev = jnp.arange(Dm, dtype=dt)[None, None, :]
    ev2 = ev * ev
    tau = jnp.arange(1, B + 1, dtype=dt)[:, None, None]
    KB3 = jnp.concatenate([KB, ev[0, 0][:, None] * KB, ev2[0, 0][:, None] * KB], axis=-1)

    def blk(a):  # (M, T, K) -> (nb, B, K, M)
        return a.reshape(M, nb, B, K).transpose(1, 2, 3, 0)

    mB_all = jnp.max(logb, axis=-1)  # (M, T): backward emission offsets, hoisted
    bt_all = jnp.exp(logb - mB_all[..., None])
    xs = (
        blk(bt_all),
        mB_all.reshape(M, nb, B).transpose(1, 2, 0),
        blk(s_hat),
        ell.reshape(M, nb, B).transpose(1, 2, 0),
        jnp.broadcast_to(jnp.arange(T).reshape(nb, B)[:, :, None], (nb, B, M)),
    )
    Hs_init = jnp.zeros((K, M, B), dt).at[..., 0].set(1.0)
    H_end = jnp.zeros((K, M, Dm), dt).at[..., 0].set(1.0)
    finite = jnp.isfinite(lsa) & jnp.isfinite(jnp.sum(ell, axis=1))

    def inner(c, x):
        Hs, P, om, Ns = c  # Hs (K, M, B), P (K, M), om (M,) Omega - sum ell, Ns (K, M, B)
        bt, mB, s_t, ell_t, t, hold = x
        # a sequence ending inside the block (not at its right edge, which the block-level
        # reset handles) restarts the backward pass here: H_{T_m} = [1, 0, ...]
        reset = (t + 1 == lengths) & ((t + 1) % B != 0)
        Hs = jnp.where(reset[None, :, None], Hs_init, Hs)
        P = jnp.where(reset[None, :], 0.0, P)
        om = jnp.where(reset, 0.0, om)
        om_t = om + (mB - ell_t)
        P_t = P * bt
        # in-block ends (lags 1..B; the last one is always 0, kept for symmetry)
        Q = Hs * bt[..., None]
        bstar = P_t * hold + jnp.sum(Q * pW, axis=-1)
        beta = A @ bstar
        Hn = jnp.concatenate([beta[..., None], Q[..., : B - 1]], axis=-1)
        valid = (t < lengths) & finite
        lw = jnp.where(valid, om_t - lsa, -jnp.inf)
        w = jnp.exp(jnp.minimum(lw, _CLIP))[None, :]
        coef = s_t * w
        Ns = Ns + coef[..., None] * Q
        return (Hn, P_t, om_t, Ns), (bstar * w, beta * w, coef * P_t)

    def block(c, x):
        Hh, Om, Ns, Nold = c
        bt, mB, s_t, ell_t, t = x
        edge = t[B - 1] + 1 == lengths  # sequence ends exactly at this block's right edge
        Hh = jnp.where(edge[None, :, None], H_end, Hh)
        Om = jnp.where(edge, 0.0, Om)
        # the e-weights sit on the fixed kernel side (KB3): no (K, 3M, Dm) copy of H per block;
        # the (K, M, 3B) dot layout is ~2x faster than asking for (3B, K, M) (as in the forward)
        h3 = jnp.einsum("kme,keb->kmb", Hh, KB3).transpose(2, 0, 1)  # (3B, K, M), by tau - 1
        h0, h1, h2 = h3[:B], h3[B : 2 * B], h3[2 * B :]
        init = (jnp.zeros((K, M, B), dt), jnp.ones((K, M), dt), Om, Ns)
        (Hs, P, om, Ns), (u, v, g) = lax.scan(
            inner, init, (bt, mB, s_t, ell_t, t, h0[::-1]), reverse=True
        )
        g = g[::-1]  # indexed by tau - 1
        Nold = Nold + jnp.stack(
            [
                jnp.sum(g * h0, axis=0),
                jnp.sum(g * (h1 + tau * h0), axis=0),
                jnp.sum(g * (h2 + 2.0 * tau * h1 + tau * tau * h0), axis=0),
            ]
        )
        if Dm > B:
            Hn = jnp.concatenate([Hs, Hh[..., : Dm - B] * P[..., None]], axis=-1)
        else:
            Hn = Hs[..., :Dm]
        mx = jnp.max(Hn, axis=(0, 2))
        mx = jnp.where(mx > 0, mx, 1.0)
        return (Hn / mx[None, :, None], om + jnp.log(mx), Ns, Nold), (u, v)

    c0 = (
        jnp.zeros((K, M, Dm), dt).at[..., 0].set(1.0),
        jnp.zeros((M,), dt),
        jnp.zeros((K, M, B), dt),
        jnp.zeros((3, K, M), dt),
    )
    (_, _, Ns, Nold), (u, v) = lax.scan(block, c0, xs, reverse=True)
    u = u.transpose(3, 0, 1, 2).reshape(M, T, K)
    v = v.transpose(3, 0, 1, 2).reshape(M, T, K)
    d = jnp.arange(1, B + 1, dtype=dt)
    Nin = p[:, :B] * Ns.sum(1)  # (K, B) counts of in-block durations d = 1..B
    dur = Nold.sum(-1) + jnp.stack([Nin.sum(-1), (Nin * d).sum(-1), (Nin * d * d).sum(-1)])
    return u, v, dur


def estep_batch(
    tab: HSMMTables, logb: Array, lengths: Array, B: int
) -> tuple[Array, Array, Array, Array, Array]:
    """Forward-backward on a batch of padded sequences (blocked kernels).

    Returns logL (M,), gamma (M, T, K), init (K,), xi (K, K), dur (3, K) duration moments
    (statistics summed over the batch, each sequence's posterior normalised by its own
    likelihood).
    """
    M, T, K = logb.shape
    idx = jnp.arange(T)
    valid = idx[None, :] < lengths[:, None]
    alpha, ell, _ = forward_blocked(tab, logb, B // 2 if B == BLOCK else B, with_occ=False)
    ell = jnp.where(valid, ell, 0.0)
    last = lengths - 1
    a_end = jnp.take_along_axis(alpha, last[:, None, None], axis=1)[:, 0]
    lsa = jnp.log(jnp.sum(a_end, axis=-1))
    logL = jnp.sum(ell, axis=1) + lsa
    s_hat = jnp.concatenate(
        [jnp.broadcast_to(tab.init, (M, 1, K)), alpha[:, :-1] @ tab.trans], axis=1
    )
    u, v, dur = backward_blocked(tab, logb, lengths, s_hat, ell, lsa, B)
    start_at = s_hat * u
    v_next = jnp.concatenate([v[:, 1:], jnp.zeros((M, 1, K), v.dtype)], axis=1)
    endw = jnp.exp(jnp.minimum(-lsa, _CLIP))  # beta_T = 1 on the posterior scale
    v_next = jnp.where((idx[None, :] == last[:, None])[..., None], endw[:, None, None], v_next)
    end_at = jnp.where(valid[..., None], alpha * v_next, 0.0)
    gamma = jnp.cumsum(start_at, axis=1) - jnp.cumsum(end_at, axis=1) + end_at
    gamma = jnp.where(valid[..., None], jnp.clip(gamma, 0.0, 1.0), 0.0)
    xi = tab.trans * jnp.einsum("mtj,mti->ji", alpha[:, :-1], u[:, 1:])
    init = tab.init * jnp.sum(u[:, 0], axis=0)
    return logL, gamma, init, xi, dur


# --------------------------------------------------------------------------------------------
# M-step
# --------------------------------------------------------------------------------------------
def mstep(
    params: HSMMParams,
    Z: Array,
    mask: Array,
    gamma: Array,
    init: Array,
    xi: Array,
    dur: Array,
    reg_diag: Array,
    min_dur_var: Array | float,
    d_max: int,
    floor: Array | None = None,
) -> HSMMParams:
    """Re-estimate all parameters from the summed expected statistics.

    Z : (M, T, D) padded data; mask : (M, T); gamma : (M, T, K); init (K,); xi (K, K);
    dur (3, K) duration moments; reg_diag : (D,) added to every covariance diagonal;
    floor : (D,) > 0 variance floor (:func:`floor_covariances`) or None.
    """
    K = init.shape[0]
    dt = Z.dtype
    # initial probabilities
    pi = init / jnp.sum(init)
    pi = jnp.where(jnp.isfinite(pi).all(), pi, params.init)
    # transitions: zero diagonal, rows normalised, rows without counts keep the old row
    off = 1.0 - jnp.eye(K, dtype=dt)
    xi = xi * off
    rs = jnp.sum(xi, axis=1, keepdims=True)
    A = jnp.where(rs > 1e-12, xi / jnp.where(rs > 1e-12, rs, 1.0), params.trans)
    # durations
    dmu, dvar = duration_mstep(dur, params.dur_mean, params.dur_var, min_dur_var, d_max)
    # emissions
    D = Z.shape[-1]
    g = (gamma * mask[..., None]).reshape(-1, K)
    # second moments about the (masked) global data mean: one contraction, no (N, K, D, D)
    zbar = jnp.sum(Z * mask[..., None], axis=(0, 1)) / jnp.maximum(jnp.sum(mask), 1.0)
    Zc = (Z - zbar).reshape(-1, D)
    w0 = jnp.sum(g, axis=0)
    has = w0 > 1e-10
    w0s = jnp.where(has, w0, 1.0)
    mc = (g.T @ Zc) / w0s[:, None]
    # the D (D + 1) / 2 distinct products z_d z_e once, then one (K, N) x (N, D (D + 1) / 2)
    # GEMM, unpacked to (K, D, D): half the work of the full contraction (measured 1.3 -> 0.8
    # ms on the standard workload) and symmetric by construction
    iu, ju = np.triu_indices(D)
    sym = np.zeros((D, D), dtype=np.int32)
    sym[iu, ju] = sym[ju, iu] = np.arange(iu.size)
    S = jnp.take(g.T @ (Zc[:, iu] * Zc[:, ju]), sym.reshape(-1), axis=1).reshape(K, D, D)
    S = S / w0s[:, None, None]
    S = S - mc[:, :, None] * mc[:, None, :]
    mu = jnp.where(has[:, None], mc + zbar, params.means)
    S = S + jnp.diag(reg_diag)[None]  # symmetric: both triangles are the same products
    if floor is not None:
        S = floor_covariances(S, floor)
    cov = jnp.where(has[:, None, None], S, params.covs)
    return HSMMParams(pi, A, dmu, dvar, mu, cov)


def _forward(
    tab: HSMMTables, logb: Array, d_max: int, backend: str, with_occ: bool
) -> tuple[Array, Array, Array | None]:
    """(alpha, ell, occ) of padded logb (M, T, K) by the chosen backend (occ None unless
    ``with_occ`` for "jax"; the compiled kernel always returns it)."""
    if backend == "ffi":
        return _ffi.forward(logb, tab.init, tab.trans, tab.hazard, tab.cont)
    return forward_blocked(tab, logb, forward_block_size(d_max), with_occ=with_occ)


def _estep_ffi(
    tab: HSMMTables, logb: Array, lengths: Array
) -> tuple[Array, Array, Array, Array, Array]:
    """:func:`estep_batch` through the compiled kernel (one call per pass)."""
    alpha, ell, _ = _ffi.forward(logb, tab.init, tab.trans, tab.hazard, tab.cont)
    logL, gamma, u0, xi_raw, dur = _ffi.backward(
        logb, lengths, alpha, ell, tab.init, tab.trans, tab.pmf
    )
    init = tab.init * jnp.sum(u0, axis=0)
    xi = tab.trans * jnp.sum(xi_raw, axis=0)
    return logL, gamma, init, xi, jnp.sum(dur, axis=0)


def _estep_all(
    params: HSMMParams, Z: Array, lengths: Array, d_max: int, backend: str = "jax"
) -> tuple[Array, Array, Array, Array, Array, Array]:
    tab = make_tables(params, d_max)
    T = Z.shape[1]
    mask = (jnp.arange(T)[None, :] < lengths[:, None]).astype(Z.dtype)
    logb = gaussian_logpdf(Z, params.means, params.covs) * mask[..., None]
    if backend == "ffi":
        logL, gamma, init, xi, dur = _estep_ffi(tab, logb, lengths)
    else:
        logL, gamma, init, xi, dur = estep_batch(tab, logb, lengths, block_size(d_max))
    return logL, gamma, init, xi, dur, mask


@partial(jax.jit, static_argnames=("d_max", "backend"))
def em_step(
    params: HSMMParams,
    Z: Array,
    lengths: Array,
    reg_diag: Array,
    min_dur_var: Array | float,
    d_max: int,
    floor: Array | None = None,
    backend: str = "jax",
) -> tuple[HSMMParams, Array]:
    """One EM iteration: returns (new params, per-demo log-likelihood of the OLD params)."""
    _check_backend(backend)
    logL, gamma, init, xi, dur, mask = _estep_all(params, Z, lengths, d_max, backend)
    new = mstep(params, Z, mask, gamma, init, xi, dur, reg_diag, min_dur_var, d_max, floor)
    return new, logL


@partial(jax.jit, static_argnames=("d_max", "backend"))
def estep(
    params: HSMMParams, Z: Array, lengths: Array, d_max: int, backend: str = "jax"
) -> tuple[Array, Array, Array, Array, Array]:
    """E-step only (for tests): logL (M,), gamma (M, T, K), init, xi, dur."""
    _check_backend(backend)
    logL, gamma, init, xi, dur, _ = _estep_all(params, Z, lengths, d_max, backend)
    return logL, gamma, init, xi, dur


@partial(jax.jit, static_argnames=("d_max", "backend"))
def loglik(params: HSMMParams, Z: Array, lengths: Array, d_max: int, backend: str = "jax") -> Array:
    """Per-demo log-likelihoods (M,) of padded data Z (M, T, D), T a multiple of the block."""
    _check_backend(backend)
    tab = make_tables(params, d_max)
    T = Z.shape[1]
    valid = jnp.arange(T)[None, :] < lengths[:, None]
    logb = gaussian_logpdf(Z, params.means, params.covs) * valid[..., None]
    alpha, ell, _ = _forward(tab, logb, d_max, backend, with_occ=False)
    lam = jnp.sum(jnp.where(valid, ell, 0.0), axis=1)
    a_end = jnp.take_along_axis(alpha, (lengths - 1)[:, None, None], axis=1)[:, 0]
    return lam + jnp.log(jnp.sum(a_end, axis=-1))


@jax.jit  # one compile instead of one per primitive when called eagerly (HSMM.fit's start)
def floor_covariances(covs: Array, floor: Array) -> Array:
    """Raise covariances (K, D, D) to ``Sigma >= diag(floor)`` (Loewner order), floor (D,) > 0.

    In the floor-scaled coordinates ``u = x / sqrt(floor)`` every eigenvalue below 1 is raised
    to 1 and the others are kept: directions that are already wider than the floor do not move,
    and no direction (whatever its orientation) has a variance below the floor. Scale-free
    across columns of different units (rad, rad/s, Nm/rad). Takes numpy or jax arrays.
    """
    s = jnp.sqrt(floor)
    C = covs / (s[:, None] * s[None, :])
    C = 0.5 * (C + jnp.swapaxes(C, -1, -2))
    lam, V = jnp.linalg.eigh(C)
    C = jnp.einsum("...ij,...j,...kj->...ik", V, jnp.maximum(lam, 1.0), V)
    out = C * (s[:, None] * s[None, :])
    return 0.5 * (out + jnp.swapaxes(out, -1, -2))
