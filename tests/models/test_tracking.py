"""The tracking reproduction's tick (hsmmgmr.models.tracking.OnlineTracker, docs/method.md §4)
against its definition composed from the tested parts (the filter, its prediction, the mixture
reference, the dense least-squares LQT), its rules for H and R, and its errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hsmmgmr.models import HSMM, FilterLostError, HSMMParams, OnlineTracker
from hsmmgmr.models.lqt import double_integrator, lqt_lstsq, mixture_reference
from hsmmgmr.models.tracking import (
    default_control_cost,
    default_evidence_weight,
    default_horizon,
    integrated_autocorrelation_time,
)
from tests.models._ref_hsmm import (
    BACKENDS,
    brute_force_filtered,
    brute_force_predicted,
    random_params,
    random_sampling_model,
)

LETTERS = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "2Dletters"


def _model(seed=4, K=5, d=2, d_max=30):
    # columns [x (d), v (d)]
    return random_sampling_model(np.random.default_rng(seed), K, 2 * d, d_max, (6, 20), (2, 30))


@pytest.mark.parametrize("backend", BACKENDS)
def test_step_is_filter_predict_reference_and_lqt(backend):
    """Each tick: h_t from the measured x, the predicted occupancy of the next H samples, the
    moment-matched reference over [x, v] (with the position offsets), the LQT's first control
    (here from the SVD least squares of the stacked problem, 1e-9) and one step of the double
    integrator; the tracker's own velocity is carried to the next tick."""
    m = _model()
    m.backend = backend
    K, d, dt, H = 5, 2, 0.05, 7
    off = np.random.default_rng(1).normal(0, 0.1, (K, d))
    tr = m.online_tracker([0, 1], [2, 3], dt, horizon=H, control_cost=0.3, position_offsets=off)
    f = m.filter([0, 1])
    A, B = double_integrator(d, dt)
    means, covs = m.params_.means, m.params_.covs
    offs = np.hstack([off, np.zeros((K, d))])
    data, _ = m.sample(1, rng=3, length=25)
    v = np.zeros(d)
    for t, row in enumerate(data[0]):
        x = row[:2] + 0.05 * t  # off the sampled path: the plan has something to correct
        xn, vn = tr.step(x)
        f.step(x)
        occ = f.predict(H)
        np.testing.assert_allclose(tr.occupancy_, occ, atol=0)
        mu, cov = mixture_reference(occ, means, covs, offs)
        Q = np.linalg.inv(cov)
        xi0 = np.concatenate([x, v])
        u = lqt_lstsq(A, B, mu, 0.5 * (Q + np.swapaxes(Q, 1, 2)), 0.3 * np.eye(d), xi0)[0]
        xi1 = A @ xi0 + B @ u
        scale = max(1.0, np.abs(xi1).max())
        np.testing.assert_allclose(np.concatenate([xn, vn]), xi1, rtol=0, atol=1e-9 * scale)
        v = vn


def test_measured_velocity_and_start():
    """``v`` replaces the tracker's own velocity as the plan's start; ``start`` replaces both
    (the filter still reads ``x``)."""
    m = _model()
    a = m.online_tracker([0, 1], [2, 3], 0.05)
    b = m.online_tracker([0, 1], [2, 3], 0.05)
    c = m.online_tracker([0, 1], [2, 3], 0.05)
    x, v = np.array([0.1, -0.2]), np.array([0.5, 0.3])
    ra = a.step(x, v)
    rb = b.step(x, start=np.concatenate([x, v]))
    rc = c.step(x)
    np.testing.assert_array_equal(ra[0], rb[0])
    np.testing.assert_array_equal(ra[1], rb[1])
    assert not np.allclose(ra[0], rc[0])
    np.testing.assert_array_equal(a.h_, c.h_)  # the same filter input


def test_default_rules():
    """H = the mean expected state duration (under the duration pmf); R = dt^2 (sum_i w_i
    Sigma_vv,i)^-1 with the expected durations as weights."""
    m = _model()
    p = m.params_
    pmf = m.duration_pmf()
    ed = np.array([sum((d + 1) * pmf[d, i] for d in range(pmf.shape[0])) for i in range(5)])
    assert default_horizon(m) == max(2, int(round(np.mean(ed))))
    w = ed / ed.sum()
    S = sum(w[i] * p.covs[i][2:, 2:] for i in range(len(w)))
    np.testing.assert_allclose(
        default_control_cost(m, np.array([2, 3]), 0.05), 0.05**2 * np.linalg.inv(S), rtol=1e-12
    )
    tr = m.online_tracker([0, 1], [2, 3], 0.05)
    assert tr.horizon == default_horizon(m)


def test_the_reference_attracts():
    """A plan started 0.7 off the path of an unperturbed one comes back to it: after 2 s the
    two planned paths are less than half as far apart (GMR's field has no such pull)."""
    m = _model()
    mu = m.params_.means[:, :2]
    a = m.online_tracker([0, 1], [2, 3], 0.05)
    b = m.online_tracker([0, 1], [2, 3], 0.05)
    xa, xb = mu[0] + np.array([0.5, -0.5]), mu[0].copy()
    d0 = np.linalg.norm(xa - xb)
    for _ in range(40):
        xa, _ = a.step(xa)
        xb, _ = b.step(xb)
    assert np.linalg.norm(xa - xb) < 0.5 * d0


def test_bad_inputs_are_named():
    m = _model()
    with pytest.raises(ValueError, match="vel_dims"):
        m.online_tracker([0, 1], [2], 0.05)
    with pytest.raises(ValueError, match="dt"):
        m.online_tracker([0, 1], [2, 3], -1.0)
    with pytest.raises(ValueError, match="dt"):
        m.online_tracker([0, 1], [2, 3], "0.1")
    with pytest.raises(ValueError, match="horizon"):
        m.online_tracker([0, 1], [2, 3], 0.05, horizon=0)
    with pytest.raises(ValueError, match="control_cost"):
        m.online_tracker([0, 1], [2, 3], 0.05, control_cost=-1.0)
    with pytest.raises(ValueError, match="control_cost"):
        m.online_tracker([0, 1], [2, 3], 0.05, control_cost=np.eye(3))
    with pytest.raises(ValueError, match="position_offsets"):
        m.online_tracker([0, 1], [2, 3], 0.05, position_offsets=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="disjoint"):
        m.online_tracker([0, 1], [1, 2], 0.05)
    tr = m.online_tracker([0, 1], [2, 3], 0.05)
    with pytest.raises(ValueError, match="x_t"):
        tr.step([0.0, np.nan])
    with pytest.raises(ValueError, match="x_t"):
        tr.step([0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="v"):
        tr.step([0.0, 0.0], v=[np.inf, 0.0])
    with pytest.raises(ValueError, match="start"):
        tr.step([0.0, 0.0], start=[0.0, 0.0, 0.0])
    assert tr.filter.t == 0  # nothing advanced by a refused call
    assert isinstance(tr, OnlineTracker)


def test_lost_filter_raises_and_reset_recovers():
    """One state with d_max = 4 cannot explain 6 samples: FilterLostError (a ValueError) at the
    5th tick, then reset() starts again."""
    from hsmmgmr.models import HSMM, HSMMParams

    p = HSMMParams(
        init=np.array([1.0]),
        trans=np.zeros((1, 1)),
        dur_mean=np.array([2.0]),
        dur_var=np.array([1.0]),
        means=np.zeros((1, 2)),
        covs=np.eye(2)[None],
    )
    m = HSMM.from_params(p, 4)
    tr = m.online_tracker([0], [1], 0.05)
    for _ in range(4):
        tr.step([0.0])
    with pytest.raises(FilterLostError):
        tr.step([0.0])
    tr.reset()
    xn, vn = tr.step([0.0])
    assert np.all(np.isfinite(xn)) and np.all(np.isfinite(vn))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("beta", [0.0, 0.3, 1.0])
def test_evidence_weight_is_the_tempered_filter(beta, backend):
    """With evidence weight beta the tracker's belief and prediction are those of the HSMM
    whose emission densities are raised to beta: equal to the enumeration of segmentations with
    ``beta log N`` (1e-9); beta = 0 is the duration model alone, beta = 1 the plain filter."""
    K, D, d_max, T, n = 3, 2, 4, 5, 3
    rng = np.random.default_rng(11)
    par = random_params(rng, K, 2 * D, d_max)
    m = HSMM.from_params(HSMMParams(*par), d_max)
    m.backend = backend
    tr = m.online_tracker([0, 1], [2, 3], 0.1, horizon=n, evidence_weight=beta)
    assert tr.evidence_weight == beta
    x = rng.normal(0, 1, (T, D))
    pos = [par[0], par[1], par[2], par[3], par[4][:, :D], par[5][:, :D, :D]]
    ref_h = brute_force_filtered(x, *pos, d_max, beta=beta)
    for t in range(T):
        tr.step(x[t])
        np.testing.assert_allclose(tr.h_, ref_h[t], rtol=1e-9, atol=1e-12)
        ref_p = brute_force_predicted(x[: t + 1], n, *pos, d_max, beta=beta)
        np.testing.assert_allclose(tr.occupancy_, ref_p, rtol=1e-9, atol=1e-12)
    if beta == 1.0:  # bit for bit the plain filter
        f = m.filter([0, 1])
        for t in range(T):
            h = f.step(x[t])
        np.testing.assert_array_equal(tr.h_, h)


def test_integrated_autocorrelation_time_of_ar1():
    """tau_int of AR(1) residuals tends to (1 + phi) / (1 - phi): 19 for phi = 0.9 and 1 for
    independent samples (40 segments of 2000 samples in 2 dims: a few % statistical error),
    whatever the segments' lengths; a 0.9 sequence cut into 50-sample segments counts only
    within-segment pairs, so its estimate drops (the pairs across a cut are not counted)."""
    rng = np.random.default_rng(0)

    def ar1(phi, n, d=2):
        e = rng.normal(0, 1, (n, d))
        x = np.empty_like(e)
        x[0] = e[0] / np.sqrt(1 - phi**2)
        for t in range(1, n):
            x[t] = phi * x[t - 1] + e[t]
        return x

    long = [ar1(0.9, 2000) for _ in range(40)]
    assert integrated_autocorrelation_time(long) == pytest.approx(19.0, rel=0.08)
    white = [rng.normal(0, 1, (2000, 2)) for _ in range(40)]
    assert integrated_autocorrelation_time(white) == pytest.approx(1.0, abs=0.05)
    mixed = [ar1(0.9, n) for n in (3000, 500, 1500) * 10]
    assert integrated_autocorrelation_time(mixed) == pytest.approx(19.0, rel=0.1)
    with pytest.raises(ValueError, match="two or more"):
        integrated_autocorrelation_time([np.zeros((1, 2))])
    with pytest.raises(ValueError, match="all zero"):
        integrated_autocorrelation_time([np.zeros((5, 2))])


def test_default_evidence_weight_sampled_and_real():
    """The rule gives about 1 on sequences sampled from the model itself (independent emissions
    inside segments) and far less on the real 2Dletters demonstrations, whose positions stay
    offset from a state's mean for the whole segment."""
    m = _model(K=5, d=2, d_max=30)
    data, _ = m.sample(30, rng=5, length=200)
    beta = default_evidence_weight(m, data, np.array([0, 1]))
    assert 0.85 <= beta <= 1.0
    with pytest.raises(ValueError, match="cannot measure the evidence weight"):
        default_evidence_weight(m, [data[0][:1]], np.array([0, 1]))
    if not LETTERS.is_dir():
        pytest.fail(f"{LETTERS}: the 2Dletters data (../shared/data) is missing")
    from benchmarks.letters import fit_hsmm, load_letter

    train = load_letter("C", LETTERS)[:-1]
    mc = fit_hsmm(train, 30, 1e-6)
    beta_c = default_evidence_weight(mc, train, np.array([0, 1]))
    assert 0.0 < beta_c < 0.1
