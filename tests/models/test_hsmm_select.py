"""HSMM model selection (BIC, held-out GMR error) and Viterbi segmentation (decode)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsmmgmr.models import HSMM, HSMMParams, Segmentation
from hsmmgmr.models._selection import n_parameters
from tests.models._ref_hsmm import brute_force_viterbi, random_params


# ------------------------------------------------------------------------------------------
# Viterbi against enumeration of every segmentation
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("seed", "K", "T", "d_max"), [(0, 2, 6, 3), (1, 3, 7, 4), (2, 3, 8, 3)])
def test_decode_equals_brute_force(seed, K, T, d_max):
    rng = np.random.default_rng(seed)
    pi, A, mu_d, var_d, means, covs = random_params(rng, K, 2, d_max)
    m = HSMM.from_params(HSMMParams(pi, A, mu_d, var_d, means, covs), d_max)
    x = rng.normal(0, 1.2, (T, 2))
    seg = m.decode(x)
    lp, states, durs = brute_force_viterbi(x, pi, A, mu_d, var_d, means, covs, d_max)
    assert isinstance(seg, Segmentation)
    assert seg.log_prob == pytest.approx(lp, rel=1e-12, abs=1e-12)
    assert tuple(seg.states) == states and tuple(seg.durations) == durs
    np.testing.assert_array_equal(seg.path, np.repeat(states, durs))
    np.testing.assert_array_equal(seg.starts, np.r_[0, np.cumsum(durs)[:-1]])


def test_decode_on_a_column_subset_equals_brute_force_on_the_marginal():
    rng = np.random.default_rng(7)
    pi, A, mu_d, var_d, means, covs = random_params(rng, 3, 3, 4)
    m = HSMM.from_params(HSMMParams(pi, A, mu_d, var_d, means, covs), 4)
    x = rng.normal(0, 1.0, (7, 3))
    dims = [2, 0]
    seg = m.decode(x, dims=dims)
    mc = covs[:, dims][:, :, dims]
    lp, states, durs = brute_force_viterbi(x[:, dims], pi, A, mu_d, var_d, means[:, dims], mc, 4)
    assert seg.log_prob == pytest.approx(lp, rel=1e-12)
    assert tuple(seg.states) == states and tuple(seg.durations) == durs
    # input already restricted to dims: the same segmentation
    np.testing.assert_array_equal(m.decode(x[:, dims], dims=dims).path, seg.path)


def test_decode_recovers_the_sampled_segments():
    """On well separated states the most likely segmentation is the generating one."""
    m = _true_model()
    data, paths = m.sample(3, rng=4)
    for x, path in zip(data, paths, strict=True):
        np.testing.assert_array_equal(m.decode(x).path, path)


def test_decode_refuses_an_impossible_sequence():
    p = HSMMParams(
        np.array([1.0]),
        np.zeros((1, 1)),
        np.array([2.0]),
        np.array([1.0]),
        np.zeros((1, 2)),
        np.eye(2)[None],
    )
    m = HSMM.from_params(p, max_duration=4)
    assert m.decode(np.zeros((4, 2))).durations.tolist() == [4]
    with pytest.raises(ValueError, match="no segmentation"):
        m.decode(np.zeros((6, 2)))


# ------------------------------------------------------------------------------------------
# model selection
# ------------------------------------------------------------------------------------------
def _true_model(K: int = 3) -> HSMM:
    """K left-to-right states far apart on 2-D data (the tent x1 = f(x0) needs all three)."""
    means = np.array([[0.0, 0.0], [3.0, 3.0], [6.0, 0.0], [9.0, 3.0]])[:K]
    trans = np.roll(np.eye(K), 1, axis=1)  # j -> j + 1, the last back to 0 (never used)
    p = HSMMParams(
        np.eye(K)[0],
        trans,
        np.array([15.0, 20.0, 12.0, 18.0])[:K],
        np.full(K, 4.0),
        means,
        np.broadcast_to(0.3 * np.eye(2), (K, 2, 2)).copy(),
    )
    return HSMM.from_params(p, 40)


def test_parameter_count_is_the_free_entries_of_the_parameters():
    for K, D in [(1, 1), (2, 3), (3, 2), (5, 4)]:
        free_init = K - 1
        free_trans = K * (K - 1) - K if K > 1 else 0  # off-diagonal entries, rows sum to 1
        free_cov = K * len(np.triu_indices(D)[0])
        assert n_parameters(K, D) == free_init + free_trans + 2 * K + K * D + free_cov


def test_bic_picks_the_generating_number_of_states():
    data, _ = _true_model(3).sample(6, rng=0)
    best, table = HSMM.select(data, n_states=range(2, 6), criterion="bic", tol=1e-8)
    assert best.n_states == 3
    assert table["n_states"].tolist() == [2, 3, 4, 5]
    assert int(np.argmin(table["score"])) == 1
    N = sum(len(z) for z in data)
    expect = -2 * table["log_likelihood"] + table["n_parameters"] * math.log(N)
    np.testing.assert_allclose(table["score"], expect, rtol=1e-12)
    assert best.log_likelihood(data) == pytest.approx(table["log_likelihood"][1], rel=1e-12)


def test_heldout_prefers_the_generating_number_of_states():
    data, _ = _true_model(3).sample(4, rng=2)
    best, table = HSMM.select(
        data, n_states=[2, 3], criterion="heldout", in_dims=[0], out_dims=[1], tol=1e-8
    )
    assert table["n_failed"].tolist() == [0, 0]
    assert table["score"][1] < table["score"][0]
    assert best.n_states == 3 and best.params_ is not None


def test_select_validates_its_arguments():
    data, _ = _true_model(3).sample(2, rng=0)
    with pytest.raises(ValueError, match="criterion"):
        HSMM.select(data, n_states=[2], criterion="aic")
    with pytest.raises(ValueError, match="needs in_dims and out_dims"):
        HSMM.select(data, n_states=[2], criterion="heldout")
    with pytest.raises(ValueError, match="must not overlap"):
        HSMM.select(data, n_states=[2], criterion="heldout", in_dims=[0], out_dims=[0])
    with pytest.raises(ValueError, match="positive integers"):
        HSMM.select(data, n_states=[0, 2])
