"""The seed-003 reach study: features, user model, input checks, the grasp-threshold rule and
the offline scores against brute force and closed forms, the decoders' offline claims beside
the trivial baselines, and a --quick run."""

import csv
import json
import math

import numpy as np
import pytest

from experiments import emg_reach as er
from hsmmgmr.emg import fit_normalisation


def _direct_features(raw, mean, scale, k=50, L=500, degree=5):
    """Seed 003 section II-A written out: mean removal, normalisation, rectification, causal
    moving max over the last k samples, degree-5 least-squares polynomial over the last L
    samples evaluated at the newest (the filters start from a zero history)."""
    y = np.abs((raw - mean) / scale)
    T, C = y.shape
    mm = np.array([y[max(0, t - k + 1) : t + 1].max(axis=0) for t in range(T)])
    padded = np.vstack([np.zeros((L - 1, C)), mm])
    s = np.arange(-(L - 1), 1) / (L - 1)  # abscissa scaled for conditioning
    V = np.vander(s, degree + 1, increasing=True)
    out = np.empty((T, C))
    for t in range(T):
        coef, *_ = np.linalg.lstsq(V, padded[t : t + L], rcond=None)
        out[t] = coef[0]  # the polynomial's value at s = 0, the newest sample
    return out


def test_features_equal_direct_numpy_computation():
    rng = np.random.default_rng(0)
    raw = rng.normal(size=(1400, 3)) * np.array([1.0, 0.2, 3.0]) + np.array([0.1, -0.05, 0.0])
    raw[600:700] *= 5.0  # a burst
    mean, scale = fit_normalisation(raw)
    got = er.emg_features(raw, 1000.0, mean, scale)
    np.testing.assert_allclose(got, _direct_features(raw, mean, scale), atol=1e-10)


def test_streaming_features_equal_whole_recording():
    rng = np.random.default_rng(1)
    raw = rng.normal(size=(1200, 2))
    mean, scale = fit_normalisation(raw)
    env = er.feature_envelope(1000.0, mean, scale)
    chunks = np.vstack([env.process(raw[i : i + 10]) for i in range(0, 1200, 10)])
    np.testing.assert_allclose(chunks, er.emg_features(raw, 1000.0, mean, scale), atol=1e-12)


def test_channel_count_mismatch_raises():
    mean, scale = np.zeros(7), np.ones(7)
    with pytest.raises(ValueError, match="raw has 6 channels.*fitted on 7"):
        er.emg_features(np.zeros((100, 6)), 1000.0, mean, scale)


@pytest.mark.parametrize("fs", [200.0, 899.0, float("nan")])
def test_sampling_rate_below_the_filters_needs_raises(fs):
    with pytest.raises(ValueError, match="fs = .* Hz is below the 900 Hz"):
        er.emg_features(np.zeros((100, 2)), fs, np.zeros(2), np.ones(2))
    with pytest.raises(ValueError, match="fs = "):
        er.MotorUnitEMG(er.UserParams(), fs, np.random.default_rng(0))


@pytest.mark.parametrize("d", [0.0, -0.3, float("inf")])
def test_non_positive_target_distance_raises(d):
    with pytest.raises(ValueError, match="target_distance_m"):
        er.ReachConfig(target_distance_m=d)
    with pytest.raises(ValueError, match="target_distance_m"):
        er.sample_targets(3, d, er.CENTRE, np.random.default_rng(0))


def test_targets_are_at_the_distance():
    t, rejected = er.sample_targets(50, 0.3, er.CENTRE, np.random.default_rng(0))
    np.testing.assert_allclose(np.linalg.norm(t - np.asarray(er.CENTRE), axis=1), 0.3)
    assert rejected == 0


def test_motor_unit_firing_rate_follows_rate_coding():
    # At a constant activation every recruited unit fires at the rate of its rate-coding line:
    # the spike count over 20 s matches the sum of those rates (renewal process, CV 0.2:
    # the count's relative SD is ~0.2 / sqrt(count), well below the 3 % tolerance).
    u = er.UserParams()
    emg = er.MotorUnitEMG(u, 1000.0, np.random.default_rng(0))
    a = 0.8
    thr = emg.thr
    rates = np.where(
        a > thr, u.rate_min_hz + (u.rate_max_hz - u.rate_min_hz) * (a - thr) / (1 - thr), 0.0
    )
    for _ in range(20):
        emg.emit(np.full((1000, u.n_channels), a))
    assert emg.spikes == pytest.approx(rates.sum() * 20.0, rel=0.03)
    # At rest (below every threshold) only the noise remains: its RMS is noise_uv.
    rest = er.MotorUnitEMG(u, 1000.0, np.random.default_rng(1)).emit(np.zeros((20000, 7)))
    assert np.sqrt(np.mean(rest**2)) == pytest.approx(u.noise_uv * 1e-3, rel=0.02)


def test_training_plan_cues_every_signed_axis_equally():
    cfg = er.ReachConfig()
    plan = er.training_plan(cfg, np.random.default_rng(0))
    v = plan["velocity"]
    # Distance travelled along each signed axis: +Z twice out and -Z twice back per repetition,
    # every other axis once each way; two repetitions per block.
    for j in range(3):
        for sign in (1.0, -1.0):
            dist = np.sum(np.clip(sign * v[:, j], 0, None)) * plan["dt"]
            assert dist == pytest.approx(4 * cfg.train_distance_m, rel=1e-3)
    assert np.sum(plan["grasp"]) * plan["dt"] == pytest.approx(12 * 1.0)


def _brute_f1(y, s, c):
    called = s > c
    tp = np.sum(y & called)
    return 2 * tp / (called.sum() + y.sum())


def test_f1_threshold_is_the_best_cut():
    rng = np.random.default_rng(0)
    y = rng.random(400) < 0.15
    s = np.round(0.3 * y + rng.normal(0, 0.2, 400), 2)  # rounded: ties between scores
    thr, f1 = er.f1_threshold(y, s)
    cands = np.r_[np.unique(s) - 1e-6, np.unique(s).max() + 1]
    best = max(_brute_f1(y, s, c) for c in cands)
    assert f1 == pytest.approx(best) and _brute_f1(y, s, thr) == pytest.approx(best)
    # the threshold lies strictly between the lowest score called and the next one below
    assert not np.any((s > thr - 1e-12) & (s < thr + 1e-12))
    with pytest.raises(ValueError, match="no positive"):
        er.f1_threshold(np.zeros(5, bool), np.arange(5.0))


def test_trivial_baselines_closed_forms():
    rng = np.random.default_rng(1)
    Y = np.column_stack([rng.normal(0, 0.1, (2000, 3)), rng.random(2000) < 0.2])
    Ytr = np.column_stack([rng.normal(0.01, 0.1, (3000, 3)), rng.random(3000) < 0.1])
    b = er.trivial_baselines(Y, Ytr)
    q, p = Y[:, 3].mean(), Ytr[:, 3].mean()
    assert b["grasp_prevalence"] == pytest.approx(q)
    assert b["always_no_grasp"]["grasp_accuracy"] == pytest.approx(1 - q)
    assert b["always_no_grasp"]["grasp_f1"] == 0.0
    # the chance grasp's closed forms against a Monte Carlo of random calls
    sims = [er.grasp_scores(Y[:, 3] > 0.5, rng.random(2000) < p) for _ in range(300)]
    for key in ("accuracy", "precision", "recall", "balanced_accuracy"):
        mc = np.mean([x[key] for x in sims])
        assert b["chance"][f"grasp_{key}"] == pytest.approx(mc, abs=0.01), key
    # predicting the training mean velocity explains nothing (R^2 <= 0 about its own mean)
    assert max(b["chance"]["r2_velocity"]) <= 0.0
    assert er.roc_auc([0, 0, 1, 1], [0.1, 0.4, 0.35, 0.8]) == pytest.approx(0.75)


@pytest.fixture(scope="module")
def trained():
    return er.train(er.ReachConfig())


def test_thresholds_follow_the_rule_on_the_training_block(trained):
    tr = trained
    skip = int(0.5 * er.FS_EMG)
    X, Y = tr["X"][skip:], tr["Y"][skip:]
    for name in ("nn", "linear"):
        thr, _ = er.f1_threshold(Y[:, 3] > 0.5, tr["decoders"][name].predict(X)[:, 3])
        assert tr["thresholds"][name] == pytest.approx(thr)
        # the grasp label is 14 % positive: the best cut is well below the labels' 0.5
        assert 0.15 < thr < 0.45, (name, thr)
    assert tr["train_grasp_prevalence"] == pytest.approx(0.144, abs=0.005)


def test_decoders_beat_the_trivial_and_shuffled_baselines_offline(trained):
    off, base = trained["offline"], trained["offline_baselines"]
    for sess in ("nominal", "drift"):
        shuf, b = off[f"nn_shuffled/{sess}"], base[sess]
        # the control learned nothing: R^2 <= 0, AUC at chance
        assert shuf["r2_velocity_mean"] < 0.01 and abs(shuf["grasp_auc"] - 0.5) < 0.05
        for name in ("nn", "linear"):
            o = off[f"{name}/{sess}"]
            assert o["r2_velocity_mean"] > 0.1
            assert o["grasp_auc"] > 0.75
            assert o["grasp_f1"] > max(shuf["grasp_f1"], b["chance"]["grasp_f1"]) + 0.2
            # accuracy is a poor measure here: within 0.05 of never grasping
            assert 0 < o["grasp_accuracy"] - b["always_no_grasp"]["grasp_accuracy"] < 0.05


def test_quick_run_reaches_a_target_with_finite_statistics(tmp_path):
    res = er.run_study(er.quick_config(jobs=1), tmp_path)
    with open(tmp_path / "results.json") as fh:
        saved = json.load(fh)  # allow_nan=False when written: no NaN or inf inside
    assert saved["conditions"].keys() == res["conditions"].keys()
    assert "nn_shuffled/nominal" in saved["conditions"]
    assert any(t["success"] for t in saved["tasks"])
    th = saved["grasp_thresholds"]
    assert th["rule"] == "train_f1"
    for t in saved["tasks"]:
        assert t["threshold"] == th[t["decoder"]]
        if t["decoder"] == "nn_shuffled":
            assert not t["success"]
    assert set(saved["offline"]["baselines"]["nominal"]) >= {"always_no_grasp", "chance"}
    for c in saved["conditions"].values():
        assert 0.0 <= c["success_rate"] <= 1.0
        assert c["success_ci95"][0] <= c["success_rate"] <= c["success_ci95"][1]
        assert math.isfinite(c["false_grasps_per_task"])
        if c["successes"]:
            assert 0.0 < c["completion_s_median"] <= saved["settings"]["max_task_s"]
    for t in saved["tasks"]:
        if t["success"]:
            assert t["reach_s"] is not None and t["reach_s"] <= t["completion_s"]
    with open(tmp_path / "table_tasks.csv") as fh:
        assert len(list(csv.DictReader(fh))) == len(saved["tasks"])
    for name in saved.get("figures", []):
        assert (tmp_path / name).stat().st_size > 0
    assert "figures_error" not in saved
    with pytest.raises(ValueError, match="threshold_rule"):
        er.ReachConfig(threshold_rule="median")


def check_full_study_claims(res):
    """The claims docs/emg_reach.md makes from the full study (30 targets per condition)."""
    p, c = res["paired_time_tests"], res["conditions"]
    for s in ("nominal", "drift"):
        lo, hi = p[f"linear/{s} - nn/{s}"]["diff_ci95"]
        assert lo < 0 < hi, s  # under the F1 rule neither decoder is faster
        assert c[f"nn/{s}"]["success_rate"] >= 0.9 and c[f"linear/{s}"]["success_rate"] >= 0.9
    assert p["nn/drift - nn/nominal"]["diff_ci95"][0] > 0
    assert p["linear/drift - linear/nominal"]["wilcoxon_p"] < 0.01
    ctrl = c["nn_shuffled/nominal"]
    assert ctrl["successes"] == 0 and ctrl["reached"] == 0
    assert p["nn_shuffled/nominal - nn/nominal"]["success"]["diff_ci95"][1] < -0.5


@pytest.mark.slow
def test_full_study_claims(tmp_path):
    check_full_study_claims(er.run_study(er.ReachConfig(jobs=2, figures=False), tmp_path))
