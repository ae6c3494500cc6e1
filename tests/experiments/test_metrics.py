"""Statistics of the study against closed forms and independent implementations."""

import json
import math

import numpy as np
import pytest
import scipy.stats

from experiments.common import (
    clopper_pearson_interval,
    ensemble_rmse,
    scc_joint_stiffness,
    spearman,
    wilson_interval,
)
from experiments.report import aggregate_condition, format_tables, write_results

Z95 = 1.959963984540054


def test_wilson_closed_form_values():
    # x = 0: upper bound z^2 / (n + z^2) (closed form of the Wilson interval at p = 0).
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0
    assert hi == pytest.approx(Z95**2 / (20 + Z95**2), rel=1e-12)
    # x = n/2: symmetric about 0.5 with half-width z sqrt(1/(4n) + z^2/(4n^2)) / (1 + z^2/n).
    lo, hi = wilson_interval(10, 20)
    half = Z95 * math.sqrt(0.25 / 20 + Z95**2 / (4 * 400)) / (1 + Z95**2 / 20)
    assert lo == pytest.approx(0.5 - half, rel=1e-12)
    assert hi == pytest.approx(0.5 + half, rel=1e-12)
    assert wilson_interval(20, 20)[1] == 1.0


@pytest.mark.parametrize("n", [1, 5, 20, 37])
def test_intervals_contain_rate_and_are_ordered(n):
    for s in range(n + 1):
        for f in (wilson_interval, clopper_pearson_interval):
            lo, hi = f(s, n)
            assert 0.0 <= lo <= s / n <= hi <= 1.0


def test_clopper_pearson_closed_form_at_zero():
    # For x = 0 the exact upper bound solves (1 - p)^n = alpha/2.
    assert clopper_pearson_interval(0, 20)[1] == pytest.approx(1 - 0.025 ** (1 / 20), rel=1e-10)


def test_interval_bad_input():
    with pytest.raises(ValueError, match="trials"):
        wilson_interval(0, 0)
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(5, 4)


def test_spearman_matches_scipy_with_ties():
    rng = np.random.default_rng(3)
    x = rng.integers(0, 6, 50).astype(float)  # many ties
    y = x + rng.normal(0, 2, 50)
    assert spearman(x, y) == pytest.approx(scipy.stats.spearmanr(x, y).statistic, abs=1e-12)
    assert math.isnan(spearman(np.ones(5), np.arange(5.0)))


def test_scc_mean_abs_over_moving_joints():
    t = np.linspace(0, 1, 200)
    q = np.column_stack([t, -t, np.zeros_like(t), t])
    k = np.column_stack([t**3, t**2, t, np.full_like(t, 4.0)])  # joint 2 fixed, joint 3 const k
    scc, rho = scc_joint_stiffness(q, k)
    assert rho[0] == pytest.approx(1.0)
    assert rho[1] == pytest.approx(-1.0)
    assert np.isnan(rho[2]) and np.isnan(rho[3])
    assert scc == pytest.approx(1.0)
    scc_c, _ = scc_joint_stiffness(q, np.full_like(q, 3.0))
    assert math.isnan(scc_c)


def test_ensemble_rmse_closed_form():
    t = np.linspace(0, 2, 201)
    y = np.sin(t)
    # Demos sampled on other clocks, offset by +c and -c: the pooled RMSE is c (up to the
    # linear-interpolation error of sin on a 10 ms grid, < 1.3e-5).
    c = 0.3
    t1 = np.linspace(0, 1.5, 77)
    t2 = np.linspace(0.1, 3.0, 301)  # longer than the reproduction: only the overlap counts
    demos = [(t1, np.sin(t1) + c), (t2, np.sin(t2) - c)]
    assert ensemble_rmse(t, y, demos) == pytest.approx(c, abs=2e-5)
    # Multi-column: RMSE pools components.
    Y = np.column_stack([y, y])
    d = [(t1, np.column_stack([np.sin(t1) + 0.1, np.sin(t1) - 0.2]))]
    assert ensemble_rmse(t, Y, d) == pytest.approx(math.sqrt((0.01 + 0.04) / 2), abs=2e-5)
    with pytest.raises(ValueError, match="overlap"):
        ensemble_rmse(t, y, [(t + 10, y)])


def _trial(success, scc, x):
    return {
        "success": success,
        "seed": 1,
        "scc": scc,
        "scc_per_joint": [scc, None, -0.5],
        "rmse_position_m": x,
        "rmse_position_3d_m": x,
        "rmse_stiffness_nm_per_rad": x,
        "rmse_stiffness_all_joints_nm_per_rad": x,
        "rmse_force_n": x,
        "peak_force_n": 10 * x,
        "mean_free_motion_stiffness": 5.0,
        "mean_contact_stiffness": 20.0,
        "max_excursion_m": 0.01,
        "rmse_position_dtw_m": x,
        "rmse_stiffness_dtw_nm_per_rad": x,
        "rmse_force_dtw_n": x,
    }


def test_aggregate_and_write(tmp_path):
    trials = [_trial(True, 0.8, 1.0), _trial(False, float("nan"), 3.0), _trial(True, 0.6, 2.0)]
    c = aggregate_condition(trials, "test")
    assert c["trials"] == 3 and c["successes"] == 2
    assert c["success_rate"] == pytest.approx(2 / 3)
    assert c["success_ci95"] == list(wilson_interval(2, 3))
    assert c["scc"] == pytest.approx(0.7)  # NaN trial left out
    assert c["rmse_force_n"] == pytest.approx(2.0)
    assert c["peak_force_max_n"] == pytest.approx(30.0)
    assert c["scc_per_joint"][1] is None
    res = {"task": "button", "conditions": {"3": c, "1": aggregate_condition(trials[:1])}}
    paths = write_results(tmp_path, res)
    back = json.loads(paths["json"].read_text())
    assert back["conditions"]["3"]["per_trial"][1]["scc"] is None
    text = format_tables(back)
    assert "0.9609" in text  # the paper's table I value printed beside ours
    assert paths["summary_csv"].read_text().count("\n") == 3


def _naive_dtw_cost(a, b):
    N, M = len(a), len(b)
    D = [[math.inf] * (M + 1) for _ in range(N + 1)]
    D[0][0] = 0.0
    for i in range(1, N + 1):
        for j in range(1, M + 1):
            c = float(np.linalg.norm(a[i - 1] - b[j - 1]))
            D[i][j] = c + min(D[i - 1][j], D[i][j - 1], D[i - 1][j - 1])
    return D[N][M]


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_dtw_path_is_optimal_against_naive_dp(seed):
    from experiments.common import dtw_path

    rng = np.random.default_rng(seed)
    a = rng.normal(size=(rng.integers(2, 12), 2))
    b = rng.normal(size=(rng.integers(2, 12), 2))
    ia, ib = dtw_path(a, b)
    assert (ia[0], ib[0]) == (0, 0) and (ia[-1], ib[-1]) == (len(a) - 1, len(b) - 1)
    steps = np.column_stack([np.diff(ia), np.diff(ib)])
    assert set(map(tuple, steps)) <= {(1, 0), (0, 1), (1, 1)}
    cost = float(np.sum(np.linalg.norm(a[ia] - b[ib], axis=1)))
    assert cost == pytest.approx(_naive_dtw_cost(a, b), rel=1e-12)


@pytest.mark.parametrize("impl", ["installed", "numpy"])
def test_dtw_paths_batch_equals_one_pair_at_a_time(impl, monkeypatch):
    """The batched pass pads the shorter sequences; every path is that of its own pair, also
    with ties (values on a coarse grid) and with a one-sample sequence; on the numpy fallback
    as on whatever is installed."""
    from experiments.common import dtw_path, dtw_paths

    if impl == "numpy":
        monkeypatch.setattr("hsmmgmr.metrics._dtw", None)

    rng = np.random.default_rng(7)
    a = np.round(rng.normal(size=(40, 3)).cumsum(0), 0)
    bs = [np.round(rng.normal(size=(m, 3)).cumsum(0), 0) for m in (1, 17, 40, 55)]
    for b, (ia, ib) in zip(bs, dtw_paths(a, bs), strict=True):
        ja, jb = dtw_path(a, b)
        assert np.array_equal(ia, ja) and np.array_equal(ib, jb)
        cost = float(np.sum(np.linalg.norm(a[ia] - b[ib], axis=1)))
        assert cost == pytest.approx(_naive_dtw_cost(a, b), rel=1e-12)
    with pytest.raises(ValueError, match=r"b\[1\]"):
        dtw_paths(a, [bs[0], bs[1][:, :2]])


@pytest.mark.usefixtures("dtw_kernel")
@pytest.mark.parametrize("seed", range(6))
def test_compiled_dtw_equals_the_numpy_one(seed):
    """Same paths, ties included (coarse grid values), 1 to 7 channels, lengths 1 to 90."""
    from hsmmgmr import metrics

    rng = np.random.default_rng(seed)
    C = int(rng.integers(1, 8))
    digits = 0 if seed % 2 else 12
    a = np.round(rng.normal(size=(int(rng.integers(1, 90)), C)).cumsum(0), digits)
    bs = [
        np.round(rng.normal(size=(int(rng.integers(1, 90)), C)).cumsum(0), digits) for _ in range(3)
    ]
    got = metrics.dtw_paths(a, bs)
    ref = metrics._dtw_paths_numpy(a, bs)
    for (ia, ib), (ja, jb) in zip(got, ref, strict=True):
        assert ia.dtype == np.int64
        np.testing.assert_array_equal(ia, ja)
        np.testing.assert_array_equal(ib, jb)


def test_dtw_rmse_removes_pure_timing_differences():
    from experiments.common import dtw_rmse

    t = np.linspace(0, 1, 101)
    rep = np.sin(np.pi * t)[:, None]
    slow = np.sin(np.pi * t**1.5)[:, None]  # same values, different timing
    # Time-warped copy: DTW error is only the sampling mismatch, far below the raw error.
    (e_dtw,) = dtw_rmse(rep, [rep[:, 0]], [(slow, [slow[:, 0]])])
    raw = ensemble_rmse(t, rep[:, 0], [(t, slow[:, 0])])
    assert e_dtw < 0.1 * raw
    # A constant offset is not removed by warping.
    (e_off,) = dtw_rmse(rep, [rep[:, 0]], [(rep, [rep[:, 0] + 0.2])])
    assert e_off == pytest.approx(0.2, rel=1e-12)


def test_mcnemar_exact_against_binomtest():
    import scipy.stats

    from experiments.common import mcnemar_exact

    a = [True] * 9 + [False] * 3 + [True] * 5 + [False] * 3
    b = [False] * 9 + [True] * 3 + [True] * 5 + [False] * 3
    n01, n10, p = mcnemar_exact(a, b)
    assert (n01, n10) == (9, 3)
    assert p == pytest.approx(scipy.stats.binomtest(9, 12, 0.5).pvalue, rel=1e-12)
    assert mcnemar_exact([True, False], [True, False]) == (0, 0, 1.0)


def test_mean_interval_closed_form():
    from experiments.common import mean_interval

    m, lo, hi = mean_interval([1.0, 2.0, 3.0])
    half = 4.302652729911275 * 1.0 / np.sqrt(3.0)  # t_{0.975, 2} * s / sqrt(n)
    assert m == 2.0 and lo == pytest.approx(2.0 - half) and hi == pytest.approx(2.0 + half)
