"""The predicted occupancy ``P(s_{t+tau} = i | x_1..x_t)`` of the online filter
(:meth:`hsmmgmr.models.HSMMFilter.predict`, docs/method.md §4) against brute-force enumeration of
segmentations (tests/models/_ref_hsmm.py), on both backends."""

from __future__ import annotations

import numpy as np
import pytest

from hsmmgmr.models import HSMM, HSMMParams
from tests.models._ref_hsmm import (
    BACKENDS,
    brute_force_predicted,
    random_params,
    random_sampling_model,
)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    "K,D,d_max,T,n", [(2, 1, 3, 4, 4), (3, 2, 4, 3, 4), (2, 2, 5, 5, 3), (3, 1, 3, 0, 5)]
)
def test_predict_equals_brute_force(K, D, d_max, T, n, backend):
    """After each of T filter steps (and before the first), predict(n) equals the enumeration of
    every segmentation of 1..t+tau with the last segment running at t+tau and no observation
    after t (1e-9); predicting does not advance the filter."""
    rng = np.random.default_rng(7 + 13 * K + d_max + T)
    par = random_params(rng, K, D, d_max)
    m = HSMM.from_params(HSMMParams(*par), d_max)
    m.backend = backend
    x = rng.normal(0, 1, (T, D))
    dims = list(range(D))
    f = m.filter(dims)
    assert f.recursion.backend == backend
    for t in range(T + 1):
        pred = f.predict(n)
        ref = brute_force_predicted(x[:t], n, *par, d_max)
        np.testing.assert_allclose(pred, ref, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(f.predict(n), pred, rtol=0, atol=0)  # state unchanged
        # the final state's segments ending after t have no successor
        fin = f.predict(n, final_state=K - 1)
        with np.errstate(invalid="ignore"):
            ref = brute_force_predicted(x[:t], n, *par, d_max, final_state=K - 1)
        np.testing.assert_allclose(fin, np.nan_to_num(ref), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(f.predict(n), pred, rtol=0, atol=0)
        if t < T:
            f.step(x[t])


@pytest.mark.parametrize("backend", BACKENDS)
def test_predict_is_the_filter_stepped_without_evidence(backend):
    """predict(n) is what n filter steps with flat emissions (every log b = 0) would give, and
    predicting leaves the filter's numbers those of a filter that never predicted."""
    m = random_sampling_model(np.random.default_rng(3), 5, 4, 40, (8, 30), (4, 40))
    m.backend = backend
    data, _ = m.sample(1, rng=1, length=120)
    x = data[0][:, [0, 2]]
    f, g = m.filter([0, 2]), m.filter([0, 2])
    for t in range(len(x)):
        p = f.predict(3)
        assert p.shape == (3, 5)
        np.testing.assert_allclose(p.sum(1), 1.0, atol=1e-12)
        np.testing.assert_array_equal(f.step(x[t]), g.step(x[t]))
    p = f.predict(4)
    flat = np.array([f.advance(np.zeros(5)) for _ in range(4)])
    np.testing.assert_allclose(p, flat, rtol=0, atol=1e-14)


@pytest.mark.parametrize("backend", BACKENDS)
def test_backends_agree_over_a_long_sequence(backend):
    """The compiled prediction equals the JAX one (1e-12) along a T = 300 sequence, 50 ahead."""
    m = random_sampling_model(np.random.default_rng(11), 4, 3, 50, (10, 40), (4, 60))
    data, _ = m.sample(1, rng=2, length=300)
    x = data[0][:, [1]]
    m.backend = "jax"
    fj = m.filter([1])
    m.backend = backend
    fb = m.filter([1])
    for t in range(0, 300):
        fj.step(x[t])
        fb.step(x[t])
        if t % 37 == 0:
            np.testing.assert_allclose(fb.predict(50), fj.predict(50), rtol=0, atol=1e-12)


def test_predict_rejects_bad_n_steps():
    m = random_sampling_model(np.random.default_rng(0), 3, 2, 10, (3, 8), (1, 5))
    f = m.filter([0])
    for bad in (-1, 2.5, True, "3"):
        with pytest.raises(ValueError, match="n_steps"):
            f.predict(bad)
    for bad in (-1, 3, 1.0, True):
        with pytest.raises(ValueError, match="final_state"):
            f.predict(2, final_state=bad)
    assert f.predict(0).shape == (0, 3)
