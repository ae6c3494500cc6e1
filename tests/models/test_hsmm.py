"""HSMM kernels against independent references (tests/models/_ref_hsmm.py).

Shapes are grouped so that each (K, D, d_max, padded T) compiles once: every configuration runs
several random parameter draws and several sequence lengths through the same jitted kernel.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from hsmmgmr.models import HSMM, HSMMParams
from hsmmgmr.models import _hsmm_ops as ops
from hsmmgmr.models._jax import x64
from hsmmgmr.models.hsmm import _pad
from tests.models._ref_hsmm import (
    BACKENDS,
    brute_force_censored_loglik,
    brute_force_filtered,
    brute_force_loglik,
    forward_scan,
    naive_forward,
    naive_log_norm,
    naive_posteriors,
    random_params,
    random_sampling_model,
)

#: log_norm_ against its references: |got - ref| <= LOG_NORM_RTOL * max(1, |ref|). Measured
#: on both backends: at most 3.2 eps = 7e-16 of max(1, |log p|) over the 20 draws of the
#: brute-force test, 4.4 eps = 1e-15 at T = 400 (|log p| = 1182). Each step adds one rounded
#: log-normaliser, so the error grows like eps * sum_t |ell_t| (= eps * |log p| when the ell_t
#: share a sign): 1e-14 leaves a factor 10 for longer sequences and other BLAS. Below
#: |log p| = 1 the bound is absolute: 1e-14 in log p is a relative error of 1e-14 in p itself.
LOG_NORM_RTOL = 1e-14

CONFIGS = [  # (K, D, d_max)
    (1, 1, 3),
    (2, 1, 2),
    (2, 2, 4),
    (3, 2, 3),
    (3, 1, 5),
]


def _params(rng, K, D, d_max):
    if K == 1:
        _, _, mu, var, me, co = random_params(rng, 2, D, d_max)
        return np.ones(1), np.zeros((1, 1)), mu[:1], var[:1], me[:1], co[:1]
    return random_params(rng, K, D, d_max)


@pytest.mark.parametrize("K,D,d_max", CONFIGS)
def test_loglik_equals_brute_force(K, D, d_max):
    """log_likelihood = log of the sum over every segmentation (method.md §3), 1e-9 relative."""
    rng = np.random.default_rng(100 * K + 10 * D + d_max)
    lengths = [1, 2, 3, 5, 6, 8]
    worst = 0.0
    n_finite = 0
    for _ in range(3):
        par = _params(rng, K, D, d_max)
        m = HSMM.from_params(HSMMParams(*par), d_max)
        xs = [rng.normal(0, 1.2, (T, D)) for T in lengths]
        got = m.log_likelihood(xs, per_demo=True)
        for x, g in zip(xs, got, strict=True):
            ref = brute_force_loglik(x, *par, d_max)
            if np.isfinite(ref):
                n_finite += 1
                worst = max(worst, abs(g - ref) / abs(ref))
            else:  # K = 1 and T > d_max: no segmentation exists
                assert g == -np.inf
        assert m.log_likelihood(xs) == pytest.approx(np.sum(got), rel=1e-12)
    assert n_finite >= 6
    assert worst < 1e-9


@pytest.mark.parametrize("K,D,d_max", [(2, 2, 4), (3, 1, 3)])
def test_posteriors_equal_naive_forward_backward(K, D, d_max):
    """E-step statistics (gamma, pi, A counts, duration moments) = naive log-space oracle.

    Sequences of different lengths share one padded batch (the last segment ends at each
    sequence's own length); d_max = block size here, so several blocks are crossed.
    """
    rng = np.random.default_rng(7 + K)
    par = _params(rng, K, D, d_max)
    # the brute-force oracle validates the naive one on one tiny case
    x0 = rng.normal(0, 1, (6, D))
    assert naive_posteriors(x0, *par, d_max)[0] == pytest.approx(
        brute_force_loglik(x0, *par, d_max), rel=1e-12
    )
    xs = [rng.normal(0, 1.2, (T, D)) for T in (5, 9, 12)]
    Z, L = _pad(xs, d_max)
    with x64():
        import jax.numpy as jnp

        p = HSMMParams(*(jnp.asarray(a) for a in par))
        logL, gamma, init, xi, dur = (
            np.asarray(a) for a in ops.estep(p, jnp.asarray(Z), jnp.asarray(L), d_max=d_max)
        )
    tot_init = np.zeros(K)
    tot_xi = np.zeros((K, K))
    tot_dur = np.zeros((d_max, K))
    for m, x in enumerate(xs):
        rl, rg, ri, rx, rd = naive_posteriors(x, *par, d_max)
        assert logL[m] == pytest.approx(rl, rel=1e-10)
        np.testing.assert_allclose(gamma[m, : len(x)], rg, atol=1e-10)
        assert np.all(gamma[m, len(x) :] == 0)
        np.testing.assert_allclose(gamma[m, : len(x)].sum(1), 1.0, atol=1e-10)
        tot_init += ri
        tot_xi += rx
        tot_dur += rd
    np.testing.assert_allclose(init, tot_init, atol=1e-10)
    np.testing.assert_allclose(xi, tot_xi, atol=1e-10)
    d = np.arange(1, d_max + 1)[:, None]
    ref_mom = np.stack([tot_dur.sum(0), (d * tot_dur).sum(0), (d * d * tot_dur).sum(0)])
    np.testing.assert_allclose(dur, ref_mom, rtol=1e-9, atol=1e-9)


def test_posteriors_long_durations_many_blocks():
    """d_max > block size (old-segment block contractions), uneven lengths, padding, and
    lengths that end exactly at a block edge."""
    rng = np.random.default_rng(3)
    K, D, d_max = 3, 2, 40
    pi, A, _, _, means, covs = random_params(rng, K, D, d_max)
    mu_d = np.array([12.0, 25.0, 33.0])
    var_d = np.array([9.0, 30.0, 60.0])
    par = (pi, A, mu_d, var_d, 0.8 * means, covs)
    xs = [rng.normal(0, 1.0, (T, D)) for T in (64, 70, 96, 101)]  # 64, 96: multiples of B
    Z, L = _pad(xs, d_max)
    with x64():
        import jax.numpy as jnp

        p = HSMMParams(*(jnp.asarray(a) for a in par))
        logL, gamma, init, xi, dur = (
            np.asarray(a) for a in ops.estep(p, jnp.asarray(Z), jnp.asarray(L), d_max=d_max)
        )
    tot = [np.zeros(K), np.zeros((K, K)), np.zeros((d_max, K))]
    for m, x in enumerate(xs):
        rl, rg, ri, rx, rd = naive_posteriors(x, *par, d_max)
        assert logL[m] == pytest.approx(rl, rel=1e-11)
        np.testing.assert_allclose(gamma[m, : len(x)], rg, atol=1e-9)
        tot[0] += ri
        tot[1] += rx
        tot[2] += rd
    np.testing.assert_allclose(init, tot[0], atol=1e-9)
    np.testing.assert_allclose(xi, tot[1], atol=1e-9)
    d = np.arange(1, d_max + 1)[:, None]
    ref_mom = np.stack([tot[2].sum(0), (d * tot[2]).sum(0), (d * d * tot[2]).sum(0)])
    np.testing.assert_allclose(dur, ref_mom, rtol=1e-9)


def test_blocked_forward_equals_per_step_reference():
    """The blocked forward kernel reproduces the plain per-step recursion (long T, d_max > B)."""
    rng = np.random.default_rng(11)
    K, D, d_max = 4, 3, 50
    pi, A, _, _, means, covs = random_params(rng, K, D, d_max)
    par = HSMMParams(pi, A, rng.uniform(5, 45, K), rng.uniform(2, 80, K), means, covs)
    x = rng.normal(0, 1, (200, D))
    with x64():
        import jax.numpy as jnp

        pj = HSMMParams(*(jnp.asarray(a) for a in par))
        tab = ops.make_tables(pj, d_max)
        lb = ops.gaussian_logpdf(jnp.asarray(x), pj.means, pj.covs)
        a1, e1, o1 = (np.asarray(v) for v in forward_scan(tab, lb))
        a2, e2, o2 = (np.asarray(v)[0] for v in ops.forward_blocked(tab, lb[None], 25))
    np.testing.assert_allclose(a2, a1, rtol=1e-11, atol=1e-300)
    np.testing.assert_allclose(e2, e1, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(o2, o1, rtol=1e-11, atol=1e-300)


def test_forward_equals_naive_method_section4():
    """forward(x, dims) = naive method.md §4 h_t (survival-weighted) on the marginal dims."""
    rng = np.random.default_rng(5)
    K, D, d_max = 3, 3, 6
    par = random_params(rng, K, D, d_max)
    m = HSMM.from_params(HSMMParams(*par), d_max)
    dims = [0, 2]
    x = rng.normal(0, 1, (14, D))
    h = m.forward(x, dims)
    pi, A, mu_d, var_d, means, covs = par
    marg = (means[:, dims], covs[:, dims][:, :, dims])
    ref = naive_forward(x[:, dims], pi, A, mu_d, var_d, *marg, d_max, survival=True)
    np.testing.assert_allclose(h, ref, atol=1e-12)
    # and it is NOT the segment-end alpha of eq. (18) (the old, wrong convention)
    alpha = naive_forward(x[:, dims], pi, A, mu_d, var_d, *marg, d_max)
    assert np.max(np.abs(h - alpha)) > 1e-3
    np.testing.assert_allclose(h.sum(1), 1.0, atol=1e-12)
    # restricted input (T, len(dims)) gives the same numbers
    np.testing.assert_allclose(m.forward(x[:, dims], dims), h, atol=0)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("K,D,d_max,T", [(2, 1, 3, 7), (3, 2, 4, 6), (2, 2, 6, 8)])
def test_forward_equals_brute_force_right_censored(K, D, d_max, T, backend):
    """h_t = P(s_t | x_1..x_t) from enumerating every right-censored segmentation of 1..t,
    for batch forward and the online filter, on both backends (1e-9)."""
    rng = np.random.default_rng(100 + K * 10 + d_max)
    par = random_params(rng, K, D, d_max)
    m = HSMM.from_params(HSMMParams(*par), d_max)
    m.backend = backend
    x = rng.normal(0, 1, (T, D))
    dims = list(range(D))
    ref = brute_force_filtered(x, *par, d_max)
    h = m.forward(x, dims)
    np.testing.assert_allclose(h, ref, rtol=1e-9, atol=1e-12)
    f = m.filter(dims)
    np.testing.assert_allclose(np.array([f.step(xt) for xt in x]), ref, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_filter_step_equals_forward_whole_trajectory(backend):
    """Online filter (one tick at a time) = batch forward to 1e-12 over T = 400, on each
    backend, and the online ticks of the two backends agree."""
    m = random_sampling_model(np.random.default_rng(8), 5, 4, 60, (10, 50), (4, 60))
    data, _ = m.sample(1, rng=0, length=400)
    x = data[0]
    dims = [1, 3]
    m.backend = "jax"
    h = m.forward(x, dims)  # the reference: the batch JAX pass
    m.backend = backend
    f = m.filter(dims)
    assert f.recursion.backend == backend
    hs = np.array([f.step(xt) for xt in x])  # full rows
    assert np.max(np.abs(hs - h)) < 1e-12
    f.reset()
    hs2 = np.array([f.step(xt[dims]) for xt in x])  # restricted rows
    assert np.max(np.abs(hs2 - h)) < 1e-12
    # log_norm_ accumulates log p(x_{1:t}): the survival-weighted log-space recursion of
    # method.md §4 on the marginals of dims (no enumeration at T = 400), to LOG_NORM_RTOL
    ref = _long_log_norm()
    assert abs(f.log_norm_ - ref[-1]) <= LOG_NORM_RTOL * max(1.0, abs(ref[-1]))
    f.reset()
    got = np.array([(f.step(xt), f.log_norm_)[1] for xt in x])
    assert np.all(np.abs(got - ref) <= LOG_NORM_RTOL * np.maximum(1.0, np.abs(ref)))


@functools.cache
def _long_log_norm() -> np.ndarray:
    """(400,) log p(x_1..x_t) of the long test's model and sequence on dims [1, 3], from
    naive_log_norm (computed once for both backends: ~1 s)."""
    m = random_sampling_model(np.random.default_rng(8), 5, 4, 60, (10, 50), (4, 60))
    x = m.sample(1, rng=0, length=400)[0][0]
    dims = [1, 3]
    p = m.params_
    marg = (np.asarray(p.means)[:, dims], np.asarray(p.covs)[:, dims][:, :, dims])
    pi, A, mu_d, var_d = (np.asarray(a) for a in (p.init, p.trans, p.dur_mean, p.dur_var))
    return naive_log_norm(x[:, dims], pi, A, mu_d, var_d, *marg, m.max_duration_)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("K,D,d_max,T", [(2, 1, 3, 7), (3, 2, 4, 6), (2, 2, 6, 8), (3, 1, 5, 8)])
def test_filter_log_norm_equals_the_brute_force_right_censored_sum(K, D, d_max, T, backend):
    """After t steps the online filter's log_norm_ is log p(x_1..x_t): the log of the sum, over
    every right-censored segmentation of 1..t (the last segment still running, weighed by the
    survival S(d)), of its probability. Every t, 5 parameter draws per shape, on each backend,
    to LOG_NORM_RTOL = 1e-14 (measured <= 7e-16, see LOG_NORM_RTOL); the enumeration is also
    the naive §4 recursion's log-normaliser (a check of the two references)."""
    rng = np.random.default_rng(1000 + 100 * K + 10 * D + d_max)
    for _ in range(5):
        par = random_params(rng, K, D, d_max)
        m = HSMM.from_params(HSMMParams(*par), d_max)
        m.backend = backend
        x = rng.normal(0, 1, (T, D))
        ref = brute_force_censored_loglik(x, *par, d_max)
        np.testing.assert_allclose(naive_log_norm(x, *par, d_max), ref, rtol=1e-14)
        f = m.filter(list(range(D)))
        assert f.recursion.backend == backend
        got = np.array([(f.step(xt), f.log_norm_)[1] for xt in x])
        err = np.abs(got - ref) / np.maximum(1.0, np.abs(ref))
        assert err.max() <= LOG_NORM_RTOL, (err.max(), got, ref)
        # it is NOT the log-likelihood of sequences that end at t (method.md §3)
        assert abs(got[-1] - brute_force_loglik(x, *par, d_max)) > 1e-6


@pytest.mark.parametrize("backend", BACKENDS)
def test_filter_pickled_mid_sequence_continues_exactly(backend):
    """A filter pickled after 150 ticks (a policy sent to a worker process) continues the
    sequence bit for bit; unpickled twice, the copies are independent."""
    import pickle

    rng = np.random.default_rng(9)
    K, D, d_max = 4, 3, 40
    pi, A, _, _, means, covs = random_params(rng, K, D, d_max)
    par = HSMMParams(pi, A, rng.uniform(10, 30, K), rng.uniform(4, 30, K), 2 * means, covs)
    m = HSMM.from_params(par, d_max)
    m.backend = backend
    x = m.sample(1, rng=1, length=300)[0][0]
    f = m.filter([0, 2])
    for xt in x[:150]:
        f.step(xt)
    blob = pickle.dumps(f)
    g, g2 = pickle.loads(blob), pickle.loads(blob)
    assert g.t == 150 and g.log_norm_ == f.log_norm_
    rest_f = np.array([f.step(xt) for xt in x[150:]])
    rest_g = np.array([g.step(xt) for xt in x[150:]])
    np.testing.assert_array_equal(rest_g, rest_f)
    assert g.log_norm_ == f.log_norm_
    np.testing.assert_array_equal(g2.step(x[150]), rest_f[0])  # untouched by g's steps


@pytest.mark.usefixtures("hsmm_kernel")
@pytest.mark.parametrize("K,dims,outs", [(5, [0, 2], [1, 3]), (8, [1, 2, 3], [0])])
def test_compiled_regressor_tick_equals_the_numpy_tick(K, dims, outs):
    """OnlineRegressor.step on the compiled backend (densities, ForwardStep and eq. 20 in one
    kernel call) equals numpy's densities, the same step and numpy's eq. 20 (the
    ``return_cov`` path) to 1e-12, on full and restricted rows, and the JAX backend's tick;
    bad inputs are named as before and leave the filter where it was; pickled mid-sequence it
    continues bit for bit."""
    import pickle

    rng = np.random.default_rng(40 + K)
    m = random_sampling_model(rng, K, 4, 60, (10, 40), (4, 60))
    x = m.sample(1, rng=2, length=300)[0][0]
    a, b = m.online_regressor(dims, outs), m.online_regressor(dims, outs)
    assert a.compiled
    for t, xt in enumerate(x):
        row = xt if t % 2 else xt[dims]
        ya = a.step(row)
        yb, _ = b.step(row, return_cov=True)
        assert ya.shape == (len(outs),)
        assert np.max(np.abs(ya - yb)) <= 1e-12 * max(1.0, np.max(np.abs(yb)))
        assert np.max(np.abs(a.h_ - b.h_)) <= 1e-12
        if t == 150:
            c = pickle.loads(pickle.dumps(a))
            assert c.compiled and c.filter.t == 151
    assert a.filter.t == b.filter.t == len(x)
    assert abs(a.filter.log_norm_ - b.filter.log_norm_) <= 1e-10 * abs(b.filter.log_norm_)
    rest = np.array([c.step(xt) for xt in x[151:]])
    a.reset()
    for xt in x[:151]:
        a.step(xt)
    np.testing.assert_array_equal(np.array([a.step(xt) for xt in x[151:]]), rest)
    # the JAX backend's tick (numpy densities and regression, the JAX step)
    j = HSMM.from_params(m.params_, m.max_duration_, backend="jax").online_regressor(dims, outs)
    a.reset()
    assert not j.compiled
    for xt in x[:40]:
        np.testing.assert_allclose(a.step(xt), j.step(xt), rtol=1e-11, atol=1e-12)
    # bad inputs: named, nothing advanced
    t0 = a.filter.t
    bad = x[0][dims].copy()
    bad[-1] = np.nan
    with pytest.raises(ValueError, match=f"column {len(dims) - 1} is nan"):
        a.step(bad)
    with pytest.raises(ValueError, match="x_t: has 7 values"):
        a.step(np.zeros(7))
    assert a.filter.t == t0
    np.testing.assert_allclose(a.step(x[40].astype(np.float32)), j.step(x[40]), atol=1e-5)


@pytest.mark.usefixtures("hsmm_kernel")
def test_compiled_forward_is_the_online_path_and_follows_parameter_changes():
    """backend "ffi": forward(x) runs the online filter's densities and ForwardStep over the
    sequence in one call; it equals the batch JAX pass (1e-12, T = 400, d_max > block) and its
    cached tables follow the parameters, replaced or changed in place."""
    m = random_sampling_model(np.random.default_rng(21), 5, 4, 60, (10, 50), (4, 60))
    x = m.sample(1, rng=1, length=400)[0][0]
    dims = [0, 2, 3]
    m.backend = "jax"
    ref = m.forward(x, dims)
    m.backend = "ffi"
    h = m.forward(x, dims)
    assert np.max(np.abs(h - ref)) < 1e-12
    np.testing.assert_array_equal(m.forward(x, dims), h)  # the cached tables: same bits
    # parameters changed in place: the next forward uses them
    m.params_.dur_mean[:] = m.params_.dur_mean * 0.7
    m.params_.means[:, 0] += 0.3
    m.backend = "jax"
    ref2 = m.forward(x, dims)
    m.backend = "ffi"
    h2 = m.forward(x, dims)
    assert np.max(np.abs(h2 - ref)) > 1e-3
    assert np.max(np.abs(h2 - ref2)) < 1e-12
