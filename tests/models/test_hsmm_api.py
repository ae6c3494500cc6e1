"""HSMM public API: EM behaviour, recovery, GMR, real data, validation, persistence, float64."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.io import loadmat
from scipy.optimize import linear_sum_assignment

from hsmmgmr.models import HSMM, HSMMParams
from hsmmgmr.models.gmr import gaussian_conditional
from tests.models._ref_hsmm import random_params

LETTERS = __import__("pathlib").Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
LETTERS = (LETTERS / "2Dletters").resolve()


def _known_model():
    """Left-to-right 3-state HSMM on 2-D data with well separated means."""
    init = np.array([0.98, 0.01, 0.01])
    trans = np.array([[0.0, 0.9, 0.1], [0.05, 0.0, 0.95], [0.5, 0.5, 0.0]])
    p = HSMMParams(
        init,
        trans,
        np.array([20.0, 35.0, 25.0]),
        np.array([9.0, 16.0, 12.0]),
        np.array([[0.0, 0.0], [3.0, 0.5], [3.5, 3.0]]),
        np.array([[[0.3, 0.1], [0.1, 0.2]], [[0.2, 0.0], [0.0, 0.4]], [[0.3, -0.1], [-0.1, 0.3]]]),
    )
    return HSMM.from_params(p, 60)


@pytest.fixture(scope="module")
def recovered():
    true = _known_model()
    data, paths = true.sample(25, rng=1)
    m = HSMM(n_states=3, max_duration=60).fit(data, n_iter=60, tol=1e-9)
    return true, m, data, paths


def test_em_recovers_durations_and_means(recovered):
    true, m, data, _ = recovered
    cost = ((true.params_.means[:, None] - m.params_.means[None]) ** 2).sum(-1)
    r, c = linear_sum_assignment(cost)
    np.testing.assert_allclose(m.params_.means[c], true.params_.means[r], atol=0.1)
    rel = np.abs(m.params_.dur_mean[c] - true.params_.dur_mean[r]) / true.params_.dur_mean[r]
    assert np.all(rel < 0.10), rel
    # and the fitted model explains the data at least as well as the truth (it is the MLE)
    assert m.log_likelihood(data) >= true.log_likelihood(data) - 1e-6


def test_em_is_monotone(recovered):
    _, m, _, _ = recovered
    h = np.array(m.log_likelihood_history_)
    assert len(h) == m.n_iter_ >= 2
    assert np.all(np.diff(h) >= -1e-8 * np.abs(h[1:]))


def test_em_monotone_random_data_and_constant_column():
    """Random (model-free) data with a constant column and short demos of different lengths."""
    rng = np.random.default_rng(0)
    demos = []
    for T in (23, 31, 40):
        z = rng.normal(0, 1, (T, 3)).cumsum(0) * 0.3
        z[:, 2] = 1.5  # constant column: regularisation keeps covariances SPD
        demos.append(z)
    m = HSMM(n_states=4, seed=0).fit(demos, n_iter=25, tol=0.0)
    h = np.array(m.log_likelihood_history_)
    assert len(h) == 25
    assert np.all(np.diff(h) >= -1e-8 * np.abs(h[1:]))
    for a in m.params_:
        assert np.all(np.isfinite(a))
    assert np.all(np.linalg.eigvalsh(m.params_.covs) > 0)
    np.testing.assert_allclose(m.params_.trans.sum(1), 1.0)
    assert np.all(np.diag(m.params_.trans) == 0)


def test_degenerate_state_with_few_samples_is_finite():
    """More states than distinct regimes: some states get (almost) no samples."""
    rng = np.random.default_rng(2)
    demos = [np.repeat(rng.normal(0, 1, (2, 2)), [30, 2], axis=0) for _ in range(2)]
    m = HSMM(n_states=6, max_duration=20).fit(demos, n_iter=10)
    for a in m.params_:
        assert np.all(np.isfinite(a))
    assert np.all(np.linalg.eigvalsh(m.params_.covs) > 0)
    assert np.all(m.params_.dur_var >= m.min_dur_var)


def test_max_duration_default_eq13():
    rng = np.random.default_rng(3)
    demos = [rng.normal(size=(T, 2)) for T in (50, 61)]
    m = HSMM(n_states=4).fit(demos, n_iter=2)
    assert m.max_duration_ == int(np.ceil(2.5 * 61 / 4))


def test_regress_k1_is_gaussian_conditional_and_cov_spd():
    rng = np.random.default_rng(4)
    _, _, mu_d, var_d, means, covs = random_params(rng, 2, 4, 10)
    p = HSMMParams(np.ones(1), np.zeros((1, 1)), mu_d[:1], var_d[:1], means[:1], covs[:1])
    m = HSMM.from_params(p, 10)
    x = rng.normal(0, 1, (7, 4))
    y, cov = m.regress(x, [0, 2], [1, 3], return_cov=True)
    mu_ref, cov_ref = gaussian_conditional(means[0], covs[0], [0, 2], [1, 3], x[:, [0, 2]])
    np.testing.assert_allclose(y, mu_ref, atol=1e-12)
    np.testing.assert_allclose(cov, np.broadcast_to(cov_ref, cov.shape), atol=1e-12)


def test_online_regressor_matches_regress(recovered):
    _, m, data, _ = recovered
    x = data[0]
    y, cov = m.regress(x, [0], [1], return_cov=True)
    r = m.online_regressor([0], [1])
    ys, cs = zip(*(r.step(xt, return_cov=True) for xt in x), strict=True)
    np.testing.assert_allclose(np.array(ys), y, atol=1e-10)
    np.testing.assert_allclose(np.array(cs), cov, atol=1e-10)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    np.testing.assert_allclose(cov, np.swapaxes(cov, 1, 2), atol=0)
    r.reset()
    np.testing.assert_allclose(r.step(x[0]), y[0], atol=1e-10)


def _letter(name):
    d = loadmat(LETTERS / f"{name}.mat")["demos"][0]
    return [np.hstack([x["pos"][0][0].T, x["vel"][0][0].T]) for x in d]


@pytest.mark.skipif(not (LETTERS / "C.mat").exists(), reason="2Dletters data not available")
def test_handwriting_velocity_from_position():
    """Fit [pos, vel] of letter C (13 demos), reproduce the held-out 14th demo's velocity.

    Bound and justification (measured when the test was written, K = 8, kbins init):
    RMS velocity error 8.8 (data units/s; 8.45 since commit c4f4acd weighs GMR with the filtered
    state probability instead of the segment-end alpha) on the held-out demo, whose own RMS
    velocity is 22.9 (ratio 0.39) and for which the trivial time-indexed baseline -- the mean
    velocity profile of the training demos -- scores 10.7. We assert error < 0.5 x the velocity
    scale and below the baseline: position-driven regression must beat replaying the average,
    which is what an HSMM forward variable that tracks the progress of the movement buys. EM
    must also be monotone on these real data.
    """
    demos = _letter("C")
    train, test = demos[:-1], demos[-1]
    m = HSMM(n_states=8, seed=0).fit(train, n_iter=100, tol=1e-8)
    h = np.array(m.log_likelihood_history_)
    assert np.all(np.diff(h) >= -1e-8 * np.abs(h[1:]))
    y = m.regress(test[:, :2], [0, 1], [2, 3])
    err = np.sqrt(np.mean(np.sum((y - test[:, 2:]) ** 2, 1)))
    scale = np.sqrt(np.mean(np.sum(test[:, 2:] ** 2, 1)))
    base = np.mean([z[:, 2:] for z in train], 0)
    err_base = np.sqrt(np.mean(np.sum((base - test[:, 2:]) ** 2, 1)))
    assert err < 0.5 * scale
    assert err < err_base


# ------------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------------
def test_bad_inputs_name_the_demo():
    rng = np.random.default_rng(5)
    good = rng.normal(size=(30, 2))
    m = HSMM(n_states=3)
    bad = good.copy()
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"demo 1: contains 1 NaN/inf.*row 4, column 1"):
        m.fit([good, bad])
    inf = good.copy()
    inf[0, 0] = np.inf
    with pytest.raises(ValueError, match="demo 0: contains"):
        m.fit([inf])
    with pytest.raises(ValueError, match=r"demo 1: expected a 2-D array"):
        m.fit([good, good[:, 0]])
    with pytest.raises(ValueError, match=r"demo 2: has 3 columns, expected 2"):
        m.fit([good, good, rng.normal(size=(30, 3))])
    with pytest.raises(ValueError, match=r"demo 1: length 2 is shorter than 3"):
        m.fit([good, good[:2]])
    with pytest.raises(ValueError, match="non-empty list"):
        m.fit([])
    with pytest.raises(ValueError, match="not fitted"):
        HSMM(3).forward(good, [0])


def test_bad_dims_and_shapes(recovered):
    _, m, data, _ = recovered
    with pytest.raises(ValueError, match="out of range"):
        m.forward(data[0], [2])
    with pytest.raises(ValueError, match="out of range"):
        m.filter([-1])
    with pytest.raises(ValueError, match="must not overlap"):
        m.regress(data[0], [0], [0])
    with pytest.raises(ValueError, match="columns"):
        m.forward(np.zeros((5, 3)), [0])
    with pytest.raises(ValueError, match="NaN"):
        m.forward(np.full((5, 2), np.nan), [0])
    with pytest.raises(ValueError, match="demo 0: has 3 columns"):
        m.log_likelihood([np.zeros((5, 3))])
    with pytest.raises(ValueError, match="x_t"):
        m.filter([0]).step(np.zeros(3))


def test_online_non_finite_input_is_named_not_a_lost_filter(recovered):
    """A NaN or inf input raises a ValueError naming the column, before the recursion: not the
    FilterLostError that callers catch to reset and go on."""
    from hsmmgmr.models import FilterLostError, OnlineRegressorGroup

    _, m, _, _ = recovered
    f = m.filter([0, 1])
    for bad in (np.array([0.1, np.nan]), np.array([np.inf, 0.0])):
        with pytest.raises(ValueError, match="column [01] is") as info:
            f.step(bad)
        assert not isinstance(info.value, FilterLostError)
    assert f.t == 0  # nothing advanced
    with pytest.raises(ValueError, match="log_emissions"):
        f.advance(np.zeros(m.n_states + 1))
    grp = OnlineRegressorGroup([m.online_regressor([0], [1]), m.online_regressor([0], [1])])
    with pytest.raises(ValueError, match="column 0 is nan"):
        grp.step(np.array([np.nan]))


def test_from_params_validation():
    p = _known_model().params_
    with pytest.raises(ValueError, match="zero diagonal"):
        HSMM.from_params(p._replace(trans=np.full((3, 3), 1 / 3)), 60)
    with pytest.raises(ValueError, match="covs"):
        HSMM.from_params(p._replace(covs=-p.covs), 60)
    with pytest.raises(ValueError, match="dur_var"):
        HSMM.from_params(p._replace(dur_var=np.zeros(3)), 60)
    with pytest.raises(ValueError, match=r"params.means must be \(K=3, D\)"):
        HSMM.from_params(p._replace(means=p.means[:2]), 60)


# ------------------------------------------------------------------------------------------
# persistence, sampling, float64
# ------------------------------------------------------------------------------------------
def test_save_load_round_trip(tmp_path, recovered):
    _, m, data, _ = recovered
    f = tmp_path / "m.npz"
    m.save(f)
    m2 = HSMM.load(f)
    for a, b in zip(m.params_, m2.params_, strict=True):
        np.testing.assert_array_equal(a, b)
    assert m2.max_duration_ == m.max_duration_
    assert m2.log_likelihood(data) == m.log_likelihood(data)


def test_load_rejects_foreign_and_other_versions(tmp_path, recovered):
    _, m, _, _ = recovered
    f = tmp_path / "other.npz"
    np.savez(f, a=np.zeros(3))
    with pytest.raises(ValueError, match="not a saved hsmmgmr HSMM"):
        HSMM.load(f)
    g = tmp_path / "junk.npz"
    g.write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="not a readable"):
        HSMM.load(g)
    good = tmp_path / "good.npz"
    m.save(good)
    z = dict(np.load(good))
    z["format_version"] = np.array(99)
    v = tmp_path / "v99.npz"
    np.savez(v, **z)
    with pytest.raises(ValueError, match="version 99"):
        HSMM.load(v)
    z["format_version"] = np.array(1)
    z["trans"] = np.ones((3, 3)) / 3
    bad = tmp_path / "bad.npz"
    np.savez(bad, **z)
    with pytest.raises(ValueError, match="invalid saved HSMM"):
        HSMM.load(bad)


def test_sample_shapes_and_paths():
    m = _known_model()
    data, paths = m.sample(3, rng=0)
    assert len(data) == len(paths) == 3
    for z, s in zip(data, paths, strict=True):
        assert z.shape == (s.size, 2)
        # segment-end convention: exactly K = 3 segments, neighbours differ
        assert np.count_nonzero(np.diff(s)) + 1 == 3
    data, paths = m.sample(2, rng=0, length=77)
    assert all(z.shape == (77, 2) for z in data)


def test_float64_without_touching_global_x64_flag(recovered):
    import jax
    import jax.numpy as jnp

    before = jax.config.jax_enable_x64
    _, m, data, _ = recovered
    h = m.forward(data[0], [0])
    ll = m.log_likelihood(data[:2])
    assert h.dtype == np.float64 and isinstance(ll, float)
    assert all(a.dtype == np.float64 for a in m.params_)
    assert jax.config.jax_enable_x64 == before
    assert jnp.ones(2).dtype == (jnp.float64 if before else jnp.float32)


def test_online_regressor_group_equals_members(recovered):
    from hsmmgmr.models import OnlineRegressorGroup

    true, m, data, _ = recovered
    x = data[1]
    solo = [m.online_regressor([0], [1]), true.online_regressor([0], [1])]
    grp = OnlineRegressorGroup([m.online_regressor([0], [1]), true.online_regressor([0], [1])])
    assert grp.compiled or grp.stacked
    for xt in x:
        ys = grp.step(xt)
        for r, yg in zip(solo, ys, strict=True):
            np.testing.assert_allclose(yg, r.step(xt), atol=1e-12)
    grp.reset()
    np.testing.assert_allclose(grp.step(x[0])[0], m.regress(x[:1], [0], [1])[0], atol=1e-12)


def test_kmeans_init_is_seeded_and_recovers(recovered):
    true, _, data, _ = recovered
    a = HSMM(n_states=3, max_duration=60, init="kmeans", seed=1).fit(data, n_iter=30)
    b = HSMM(n_states=3, max_duration=60, init="kmeans", seed=1).fit(data, n_iter=30)
    np.testing.assert_array_equal(a.params_.means, b.params_.means)
    cost = ((true.params_.means[:, None] - a.params_.means[None]) ** 2).sum(-1)
    r, c = linear_sum_assignment(cost)
    np.testing.assert_allclose(a.params_.means[c], true.params_.means[r], atol=0.1)
    with pytest.raises(ValueError, match="init must be"):
        HSMM(3, init="random")


def test_no_mass_left_raises_instead_of_returning_nan():
    from hsmmgmr.models import FilterLostError

    # One state with zero self-transition and d_max = 4: a sequence of 6 samples cannot be
    # explained (every segmentation needs a 2nd segment), so the forward variable loses all mass.
    p = HSMMParams(
        init=np.array([1.0]),
        trans=np.zeros((1, 1)),
        dur_mean=np.array([2.0]),
        dur_var=np.array([1.0]),
        means=np.zeros((1, 2)),
        covs=np.eye(2)[None],
    )
    m = HSMM.from_params(p, max_duration=4)
    x = np.zeros((6, 2))
    h = m.forward(x[:4], dims=[0, 1])
    np.testing.assert_allclose(h, 1.0)
    with pytest.raises(ValueError, match="row 4"):
        m.forward(x, dims=[0, 1])
    f = m.filter([0, 1])
    for t in range(4):
        f.step(x[t])
    with pytest.raises(ValueError, match="reset"):
        f.step(x[4])
    f.reset()
    np.testing.assert_allclose(f.step(x[0]), 1.0)
    # the regressor's tick (one compiled call where the kernel is built) raises the same way
    r = m.online_regressor([0], [1])
    for t in range(4):
        np.testing.assert_allclose(r.step(x[t, :1]), [0.0], atol=1e-15)
    with pytest.raises(FilterLostError, match="tick 4"):
        r.step(x[4, :1])


def test_online_regressor_group_stacks_members_of_different_sizes(recovered):
    """As in the button study (K = 15 and 20): members with different K, stacked on the JAX
    backend, give each member's own outputs and weights (1e-12; here against the compiled
    members where the kernel is built); members reading other input dims are refused."""
    from hsmmgmr.models import OnlineRegressorGroup

    true, m, data, _ = recovered
    big = HSMM(n_states=5, max_duration=60, seed=3).fit(data, n_iter=5)
    x = data[1][:60]
    solo = [m.online_regressor([0], [1]), big.online_regressor([0], [1])]
    on_jax = [HSMM.from_params(a.params_, 60, backend="jax") for a in (m, big)]
    grp = OnlineRegressorGroup([a.online_regressor([0], [1]) for a in on_jax])
    assert grp.stacked and not grp.compiled
    for xt in x:
        ys = grp.step(xt)
        for k, (r, yg) in enumerate(zip(solo, ys, strict=True)):
            np.testing.assert_allclose(yg, r.step(xt), atol=1e-12)
            np.testing.assert_allclose(grp.h_[k], r.h_, atol=1e-12)
    assert [len(h) for h in grp.h_] == [3, 5]
    with pytest.raises(ValueError, match="share their input dims"):
        OnlineRegressorGroup([m.online_regressor([0], [1]), m.online_regressor([1], [0])])
