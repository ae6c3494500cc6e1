"""Independent plain-Python references for the HSMM tests (no code shared with the package).

* :func:`brute_force_loglik` enumerates every segmentation of 1..T into consecutive segments
  (duration <= d_max, no two neighbours in the same state, last one ending exactly at T) and
  sums their probabilities (method.md §3), in log-space with scipy.
* :func:`naive_forward` evaluates method.md §4 literally:
  ``alpha_t(i) = sum_{d=1}^{min(d_max, t)} start_{t-d}(i) p_i(d) prod_{s=t-d+1}^{t} N(x_s)`` with
  ``start_0 = pi`` and ``start_u(i) = sum_j alpha_u(j) A[j, i]``, in log-space, O(T^2 K); with
  ``survival=True`` it returns the filtered state probability of §4,
  ``h_t(i) ∝ sum_d start_{t-d}(i) S_i(d) prod N(x_s)``, ``S_i(d) = sum_{d' >= d} p_i(d')``.
* :func:`forward_scan` is the per-step scaled forward recursion of
  ``hsmmgmr/models/_hsmm_ops.py`` (the ``F_t`` shift recursion of its docstring) in plain
  ``lax.scan`` form: the reference the blocked JAX kernel and the compiled kernel are checked
  against step by step (it reads the package's duration tables, nothing else).
* :func:`brute_force_filtered` enumerates every right-censored segmentation of 1..t (the last
  segment still running at t, so it lasts AT LEAST its observed length: weight ``S(d)``) and
  sums them per state of the last segment: ``P(s_t = i | x_1..x_t)`` from the definition.
* :func:`brute_force_predicted` does the same for segmentations of 1..t+tau whose emissions
  are those of x_1..x_t only: ``P(s_{t+tau} = i | x_1..x_t)`` (the predicted occupancy).
* :func:`brute_force_censored_loglik` sums the segmentations of :func:`brute_force_filtered`
  over every state of the last one: ``log p(x_1..x_t)``, the online filter's accumulated
  log-normaliser.
* :func:`naive_log_norm` is the same ``log p(x_1..x_t)`` from :func:`naive_forward`'s
  survival-weighted log-space recursion (no enumeration: long sequences).
"""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np
import pytest
from jax import lax
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from tests._kernels import skip_if_excused

# the kernel backends a test runs on: "ffi" always, skipped only under the switch that runs
# the suite without the compiled kernel (tests/_kernels.py); a missing kernel without it fails
BACKENDS = ["jax", pytest.param("ffi", marks=skip_if_excused("hsmm"))]


def duration_log_pmf(mu, var, d_max):
    d = np.arange(1, d_max + 1)
    out = np.empty((len(mu), d_max))
    for i in range(len(mu)):
        lg = -0.5 * (d - mu[i]) ** 2 / var[i]
        out[i] = lg - logsumexp(lg)
    return out  # (K, d_max)


def log_emissions(x, means, covs):
    return np.array(
        [multivariate_normal(means[i], covs[i]).logpdf(x).reshape(-1) for i in range(len(means))]
    ).T  # (T, K)


def compositions(T, d_max):
    """All tuples of positive durations <= d_max summing to T."""
    if T == 0:
        yield ()
        return
    for d in range(1, min(d_max, T) + 1):
        for rest in compositions(T - d, d_max):
            yield (d,) + rest


def _segmentations(T, K, d_max):
    """Every (states, durations) segmentation of 1..T, no two neighbours in the same state."""
    for durs in compositions(T, d_max):
        n = len(durs)
        for states in itertools.product(range(K), repeat=n):
            if all(states[k] != states[k + 1] for k in range(n - 1)):
                yield states, durs


def _segmentation_logp(states, durs, lpi, lA, lb, lp_done, lp_last):
    """log prob of one segmentation: completed segments weighed by ``lp_done``, the last one
    by ``lp_last`` (pmf for a segment ending at T, survival for one still running)."""
    t = 0
    s = lpi[states[0]]
    n = len(durs)
    for k, (st, d) in enumerate(zip(states, durs, strict=True)):
        if k > 0:
            s += lA[states[k - 1], st]
        s += (lp_last if k == n - 1 else lp_done)[st, d - 1] + lb[t : t + d, st].sum()
        t += d
    return s


def brute_force_loglik(x, pi, A, mu_d, var_d, means, covs, d_max):
    x = np.atleast_2d(x)
    T = x.shape[0]
    K = len(pi)
    lb = log_emissions(x, means, covs)
    lp = duration_log_pmf(mu_d, var_d, d_max)
    with np.errstate(divide="ignore"):
        lpi, lA = np.log(pi), np.log(A)
    terms = [
        _segmentation_logp(st, du, lpi, lA, lb, lp, lp) for st, du in _segmentations(T, K, d_max)
    ]
    return logsumexp(terms)


def naive_forward(x, pi, A, mu_d, var_d, means, covs, d_max, survival=False, log_norm=False):
    """Normalised segment-end alpha_t (T, K) of method.md §4, or with ``survival`` the
    filtered state probabilities h_t (emissions given on the columns of x); with
    ``survival`` and ``log_norm`` the (T,) log of their normaliser, ``log p(x_1..x_t)``."""
    x = np.atleast_2d(x)
    T = x.shape[0]
    K = len(pi)
    lb = log_emissions(x, means, covs)
    lp = duration_log_pmf(mu_d, var_d, d_max)
    with np.errstate(divide="ignore"):
        lpi, lA = np.log(pi), np.log(A)
    log_alpha = np.full((T + 1, K), -np.inf)
    log_start = np.full((T + 1, K), -np.inf)
    log_h = np.full((T + 1, K), -np.inf)
    ls = log_survival(lp)
    log_start[0] = lpi
    for t in range(1, T + 1):
        for i in range(K):
            terms = []
            for d in range(1, min(d_max, t) + 1):
                terms.append(log_start[t - d, i] + lp[i, d - 1] + lb[t - d : t, i].sum())
            log_alpha[t, i] = logsumexp(terms)
            if survival:
                surv = [
                    log_start[t - d, i] + ls[i, d - 1] + lb[t - d : t, i].sum()
                    for d in range(1, min(d_max, t) + 1)
                ]
                log_h[t, i] = logsumexp(surv)
        for i in range(K):
            log_start[t, i] = logsumexp([log_alpha[t, j] + lA[j, i] for j in range(K)])
    la = log_h[1:] if survival else log_alpha[1:]
    if log_norm:
        if not survival:
            raise ValueError("log_norm needs survival=True (the segment-end alpha is not it)")
        return logsumexp(la, axis=1)
    return np.exp(la - logsumexp(la, axis=1, keepdims=True))


def naive_log_norm(x, pi, A, mu_d, var_d, means, covs, d_max):
    """(T,) ``log p(x_1..x_t)`` from the survival-weighted recursion of :func:`naive_forward`."""
    return naive_forward(x, pi, A, mu_d, var_d, means, covs, d_max, survival=True, log_norm=True)


def log_survival(lp):
    """(K, d_max) log S_i(d) = log sum_{d' >= d} p_i(d') from the log pmf (K, d_max)."""
    return np.array([[logsumexp(row[d:]) for d in range(row.size)] for row in lp])


def _censored_log_joint(x, pi, A, mu_d, var_d, means, covs, d_max, beta=1.0):
    """(T, K) ``log p(x_1..x_t, s_t = i)``: the log of the sum over every right-censored
    segmentation of 1..t (completed segments weighed by the pmf, the running last one, of state
    i, by the survival ``S(d)``); ``beta``: every emission density raised to that power."""
    x = np.atleast_2d(x)
    T = x.shape[0]
    K = len(pi)
    lb = beta * log_emissions(x, means, covs)
    lp = duration_log_pmf(mu_d, var_d, d_max)
    ls = log_survival(lp)
    with np.errstate(divide="ignore"):
        lpi, lA = np.log(pi), np.log(A)
    out = np.full((T, K), -np.inf)
    for t in range(1, T + 1):
        terms = [[] for _ in range(K)]
        for st, du in _segmentations(t, K, d_max):
            # completed segments: pmf; the running (last) one: survival
            terms[st[-1]].append(_segmentation_logp(st, du, lpi, lA, lb, lp, ls))
        out[t - 1] = [logsumexp(tt) if tt else -np.inf for tt in terms]
    return out


def brute_force_filtered(x, pi, A, mu_d, var_d, means, covs, d_max, beta=1.0):
    """(T, K) ``P(s_t = i | x_1..x_t)`` by enumerating right-censored segmentations of 1..t;
    ``beta``: every emission density raised to that power."""
    rows = _censored_log_joint(x, pi, A, mu_d, var_d, means, covs, d_max, beta)
    return np.exp(rows - logsumexp(rows, axis=1, keepdims=True))


def brute_force_censored_loglik(x, pi, A, mu_d, var_d, means, covs, d_max):
    """(T,) ``log p(x_1..x_t)``, t = 1..T: the log of the sum over every right-censored
    segmentation of 1..t (what an online filter has seen at t: the last segment may go on)."""
    rows = _censored_log_joint(x, pi, A, mu_d, var_d, means, covs, d_max)
    return logsumexp(rows, axis=1)


def brute_force_predicted(
    x, n, pi, A, mu_d, var_d, means, covs, d_max, final_state=None, beta=1.0
):
    """(n, K) ``P(s_{t+tau} = i | x_1..x_t)``, tau = 1..n, t = len(x) (0 rows: from the start),
    by enumerating every segmentation of 1..t+tau whose last segment is still running at t+tau
    (weight S(d)); samples after t carry no observation (log-emission 0). ``final_state``: a
    segment of that state ending after t has no successor (such segmentations weigh 0);
    ``beta``: the observed emission densities raised to that power."""
    x = np.atleast_2d(x)
    T = x.shape[0]
    K = len(pi)
    lb = np.zeros((T + n, K))
    if T:
        lb[:T] = beta * log_emissions(x, means, covs)
    lp = duration_log_pmf(mu_d, var_d, d_max)
    ls = log_survival(lp)
    with np.errstate(divide="ignore"):
        lpi, lA = np.log(pi), np.log(A)
    out = np.zeros((n, K))
    for tau in range(1, n + 1):
        terms = [[] for _ in range(K)]
        for st, du in _segmentations(T + tau, K, d_max):
            if final_state is not None:
                ends = np.cumsum(du)[:-1]  # the end of every segment but the last
                if any(s_ == final_state and e > T for s_, e in zip(st[:-1], ends, strict=True)):
                    continue
            terms[st[-1]].append(_segmentation_logp(st, du, lpi, lA, lb, lp, ls))
        row = np.array([logsumexp(tt) if tt else -np.inf for tt in terms])
        out[tau - 1] = np.exp(row - logsumexp(row))
    return out


def random_params(rng, K, D, d_max):
    pi = rng.dirichlet(np.ones(K))
    A = rng.random((K, K)) + 0.05
    np.fill_diagonal(A, 0.0)
    A /= A.sum(1, keepdims=True)
    mu_d = rng.uniform(0.5, d_max + 0.5, K)
    var_d = rng.uniform(0.5, 6.0, K)
    means = rng.normal(0, 1, (K, D))
    covs = []
    for _ in range(K):
        B = rng.normal(0, 0.5, (D, D))
        covs.append(B @ B.T + 0.3 * np.eye(D))
    return pi, A, mu_d, var_d, means, np.array(covs)


def random_sampling_model(rng, K, D, d_max, dur_mean_range, dur_var_range):
    """A fitted-like HSMM of :func:`random_params` with durations drawn from the given (lo, hi)
    ranges and the means spread twice as far (sequences sampled from it visit every state)."""
    from hsmmgmr.models import HSMM, HSMMParams

    pi, A, _, _, means, covs = random_params(rng, K, D, d_max)
    mu_d, var_d = rng.uniform(*dur_mean_range, K), rng.uniform(*dur_var_range, K)
    return HSMM.from_params(HSMMParams(pi, A, mu_d, var_d, 2 * means, covs), d_max)


def naive_posteriors(x, pi, A, mu_d, var_d, means, covs, d_max):
    """Log-space explicit-duration forward-backward written from the definitions (slow).

    Returns logL, gamma (T, K), init (K,), xi (K, K), dur (d_max, K) where
    ``dur[d-1, i]`` is the expected number of segments of state i with duration d.
    """
    x = np.atleast_2d(x)
    T = x.shape[0]
    K = len(pi)
    lb = log_emissions(x, means, covs)
    lp = duration_log_pmf(mu_d, var_d, d_max)
    with np.errstate(divide="ignore"):
        lpi, lA = np.log(pi), np.log(A)
    C = np.vstack([np.zeros((1, K)), np.cumsum(lb, axis=0)])  # C[t] = sum_{s<=t} log b_s
    la = np.full((T + 1, K), -np.inf)  # alpha_t, t = 1..T
    ls = np.full((T + 1, K), -np.inf)  # start_t, t = 0..T-1
    ls[0] = lpi
    for t in range(1, T + 1):
        for i in range(K):
            d = np.arange(1, min(d_max, t) + 1)
            la[t, i] = logsumexp(ls[t - d, i] + lp[i, d - 1] + C[t, i] - C[t - d, i])
        ls[t] = logsumexp(la[t][:, None] + lA, axis=0)
    logL = logsumexp(la[T])
    lbeta = np.full((T + 1, K), -np.inf)
    lbs = np.full((T + 1, K), -np.inf)
    lbeta[T] = 0.0
    for t in range(T - 1, -1, -1):
        for i in range(K):
            d = np.arange(1, min(d_max, T - t) + 1)
            lbs[t, i] = logsumexp(lp[i, d - 1] + C[t + d, i] - C[t, i] + lbeta[t + d, i])
        lbeta[t] = logsumexp(lA + lbs[t][None, :], axis=1)
    gamma = np.zeros((T, K))
    dur = np.zeros((d_max, K))
    for t in range(T):
        for i in range(K):
            for d in range(1, min(d_max, T - t) + 1):
                lw = ls[t, i] + lp[i, d - 1] + C[t + d, i] - C[t, i] + lbeta[t + d, i] - logL
                w = np.exp(lw)
                dur[d - 1, i] += w
                gamma[t : t + d, i] += w
    init = np.exp(lpi + lbs[0] - logL)
    xi = np.zeros((K, K))
    for t in range(1, T):
        xi += np.exp(la[t][:, None] + lA + lbs[t][None, :] - logL)
    return logL, gamma, init, xi, dur


_CLIP = 700.0  # as in _hsmm_ops: exp(700) stays finite


def forward_scan(tab, logb):
    """Per-step scaled forward pass over one sequence (run under ``x64()``).

    Parameters
    ----------
    tab : ``HSMMTables`` (``_hsmm_ops.make_tables``); logb : (T, K) log-emissions.

    Returns
    -------
    alpha : (T, K) ``alpha_t / p(z_{1:t})`` (row t-1 is time t).
    ell : (T,) ``log p(z_t | z_{1:t-1})``.
    occ : (T, K) filtered occupancy ``P(state i at t | z_{1:t})``.
    """

    def step(carry, lb):
        F, s_prev = carry
        shifted = jnp.concatenate([s_prev[None, :], F[:-1] * tab.cont], axis=0)
        pred = jnp.sum(shifted, axis=0)
        m = jnp.max(lb + jnp.log(pred))
        m = jnp.where(jnp.isfinite(m), m, jnp.max(lb))
        bt = jnp.exp(jnp.minimum(lb - m, _CLIP))
        c = jnp.dot(pred, bt)  # >= 1 unless no mass is left (K = 1 with T > d_max)
        w = jnp.where(c > 0, bt / jnp.where(c > 0, c, 1.0), 0.0)
        Fn = shifted * w
        alpha = jnp.sum(tab.hazard * Fn, axis=0)
        return (Fn, alpha @ tab.trans), (alpha, jnp.log(c) + m, pred * w)

    Dm, K = tab.pmf.shape
    F0 = jnp.zeros((Dm, K), dtype=logb.dtype)
    _, (alpha, ell, occ) = lax.scan(step, (F0, tab.init), logb)
    return alpha, ell, occ


def brute_force_viterbi(x, pi, A, mu_d, var_d, means, covs, d_max):
    """(log prob, states, durations) of the most likely segmentation of 1..T (last segment
    ending exactly at T), by enumerating every segmentation (:func:`_segmentations`)."""
    x = np.atleast_2d(x)
    T = x.shape[0]
    K = len(pi)
    lb = log_emissions(x, means, covs)
    lp = duration_log_pmf(mu_d, var_d, d_max)
    with np.errstate(divide="ignore"):
        lpi, lA = np.log(pi), np.log(A)
    return max(
        (
            (_segmentation_logp(st, du, lpi, lA, lb, lp, lp), st, du)
            for st, du in _segmentations(T, K, d_max)
        ),
        key=lambda r: r[0],
    )
