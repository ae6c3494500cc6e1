"""OnlineRegressorGroup against the brute-force filter, and the variance floor ``var_floor``."""

from __future__ import annotations

import numpy as np
import pytest

from hsmmgmr.models import HSMM, HSMMParams, OnlineRegressorGroup
from hsmmgmr.models import _hsmm_ops as ops
from hsmmgmr.models._jax import x64
from hsmmgmr.models.gmr import conditional_factors, mixture_regression
from tests.models._ref_hsmm import BACKENDS, brute_force_filtered, random_params

# ------------------------------------------------------------------------------------------
# OnlineRegressorGroup: stacked filters = P(s_t | x_1..x_t) by enumeration
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    "K,D,d_max,T,in_dims,out_dims",
    [(2, 2, 3, 7, [0], [1]), (3, 3, 4, 6, [0, 2], [1]), (2, 3, 5, 8, [1], [0, 2])],
)
def test_group_h_equals_brute_force(K, D, d_max, T, in_dims, out_dims, backend):
    """Two models with equal K, d_max: each row of ``h_`` is the right-censored brute-force
    filter of its model on the input dims (1e-9), and each output is GMR (eq. 20) weighed by
    that h; on the JAX backend through the stacked densities, on the compiled one through each
    member's compiled tick."""
    rng = np.random.default_rng(1000 + 100 * K + 10 * D + d_max)
    pars = [random_params(rng, K, D, d_max) for _ in range(2)]
    models = [HSMM.from_params(HSMMParams(*p), d_max, backend=backend) for p in pars]
    grp = OnlineRegressorGroup([m.online_regressor(in_dims, out_dims) for m in models])
    assert grp.compiled if backend == "ffi" else grp.stacked
    x = rng.normal(0, 1, (T, D))
    xin = x[:, in_dims]
    refs, ys = [], []
    for p in pars:
        pi, A, mu_d, var_d, means, covs = p
        marg = (means[:, in_dims], covs[:, in_dims][:, :, in_dims])
        refs.append(brute_force_filtered(xin, pi, A, mu_d, var_d, *marg, d_max))
        f = conditional_factors(means, covs, np.array(in_dims), np.array(out_dims))
        ys.append(mixture_regression(refs[-1], xin, f))
    for t in range(T):
        out = grp.step(x[t])  # full rows
        for k in range(2):
            np.testing.assert_allclose(grp.h_[k], refs[k][t], rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(out[k], ys[k][t], rtol=1e-9, atol=1e-12)
    # restricted rows after a reset give the same numbers
    grp.reset()
    for t in range(T):
        grp.step(xin[t])
        np.testing.assert_allclose(grp.h_, np.stack([r[t] for r in refs]), rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------------------------------------
# var_floor
# ------------------------------------------------------------------------------------------
def _posture_demos(seed=0):
    """3-D demos: a reach, a posture held still (tiny noise, so the state's covariance is far
    below the floor), a return; different lengths."""
    rng = np.random.default_rng(seed)
    demos = []
    for T in (60, 66, 72):
        n = T // 3
        s = np.linspace(0.0, 1.0, n)
        reach = np.c_[s, s**2, np.sin(2 * s)]
        hold = np.repeat(reach[-1:], n, axis=0)
        back = reach[::-1]
        z = np.vstack([reach, hold, back])[:T]
        z = np.vstack([z, np.repeat(z[-1:], T - len(z), axis=0)])
        demos.append(z + 1e-4 * rng.normal(size=z.shape))
    return demos


@pytest.mark.parametrize("floor", [2e-3, np.array([1e-3, 4e-3, 0.0])])
def test_var_floor_loewner_bound_and_monotone_em(floor):
    """After fit every covariance satisfies Sigma - diag(floor) >= 0 (eigenvalues >= -1e-10);
    the floor is active (some state sits on it); EM is monotone. A zero entry means "no floor"
    for that column (only the relative regularisation applies there)."""
    demos = _posture_demos()
    m = HSMM(n_states=4, max_duration=40, var_floor=floor).fit(demos, n_iter=30, tol=0.0)
    h = np.array(m.log_likelihood_history_)
    assert len(h) == 30
    assert np.all(np.diff(h) >= -1e-8 * np.abs(h[1:]))
    f = np.broadcast_to(np.asarray(floor, dtype=float), (3,))
    ev = np.linalg.eigvalsh(m.params_.covs - np.diag(f)[None])
    assert ev.min() >= -1e-10
    assert np.min(ev[:, 0]) < 1e-9  # binding for at least one state (the held posture)
    # without the floor that state's covariance is far below it (the test is not vacuous)
    free = HSMM(n_states=4, max_duration=40).fit(demos, n_iter=30, tol=0.0)
    assert np.linalg.eigvalsh(free.params_.covs - np.diag(f)[None]).min() < -0.5 * f.max()


def test_floor_covariances_is_the_constrained_maximiser():
    """The floored covariance maximises the Gaussian M-step objective
    ``-(log det C + tr(C^-1 S))`` over ``C >= diag(f)`` (what keeps EM monotone): random
    feasible competitors never score higher."""
    rng = np.random.default_rng(3)
    D = 3
    f = np.array([0.5, 0.1, 2.0])
    B = rng.normal(size=(D, D)) * np.array([0.2, 1.0, 0.3])
    S = B @ B.T + 1e-3 * np.eye(D)
    with x64():
        C = np.asarray(ops.floor_covariances(S[None], f))[0]

    def obj(C):
        return -(np.linalg.slogdet(C)[1] + np.trace(np.linalg.solve(C, S)))

    assert np.linalg.eigvalsh(C - np.diag(f)).min() >= -1e-12
    best = obj(C)
    for _ in range(300):
        E = rng.normal(size=(D, D)) * rng.uniform(0.001, 1.0)
        cand = C + E @ E.T  # feasible: >= C >= diag(f)
        assert obj(cand) <= best + 1e-12
        # and a competitor built from the floor up
        cand2 = np.diag(f) + E @ E.T + S * rng.uniform(0, 1)
        assert obj(cand2) <= best + 1e-12
    # a scatter already above the floor is returned unchanged
    with x64():
        big = np.asarray(ops.floor_covariances((S + np.diag(3 * f))[None], f))[0]
    np.testing.assert_allclose(big, S + np.diag(3 * f), rtol=1e-12, atol=1e-14)


# fitted by the code BEFORE var_floor existed (commit c4f4acd^) on _reference_demos(), same
# settings: the log-likelihood history (bitwise identical to the current code when measured)
_OLD_HISTORY = [
    448.513111779763,
    458.93845293549185,
    459.30204744712375,
    459.4811463541516,
    459.7226763990929,
    460.038346965912,
    460.3283811150692,
    460.49108932926447,
    460.5583362181768,
    460.5901678406945,
    460.6075344057465,
    460.6179583476493,
]


def _reference_demos():
    rng = np.random.default_rng(0)
    demos = []
    for T in (40, 47, 52):
        s = np.linspace(0, 1, T)
        demos.append(np.c_[np.sin(3 * s), np.cos(2 * s), s**2] + 0.05 * rng.normal(size=(T, 3)))
    return demos


def test_var_floor_none_is_unchanged():
    """``var_floor=None`` (and all-zero floors, which mean "no floor") fit exactly what the code
    without the option fitted: identical arrays between the variants, and the pre-var_floor
    log-likelihood history to 1e-10 relative (bitwise equal on the machine that pinned it)."""
    demos = _reference_demos()
    fits = [
        HSMM(n_states=4, max_duration=20, **kw).fit(demos, n_iter=12, tol=0.0)
        for kw in ({}, {"var_floor": None}, {"var_floor": 0.0}, {"var_floor": np.zeros(3)})
    ]
    for m in fits[1:]:
        for a, b in zip(fits[0].params_, m.params_, strict=True):
            np.testing.assert_array_equal(a, b)
        assert m.log_likelihood_history_ == fits[0].log_likelihood_history_
    np.testing.assert_allclose(fits[0].log_likelihood_history_, _OLD_HISTORY, rtol=1e-10)
