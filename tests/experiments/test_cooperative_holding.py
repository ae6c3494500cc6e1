"""Cooperative-holding study (issue 11): estimator, configuration checks, --quick run."""

import json

import numpy as np
import pytest

from experiments.coop.sim import SessionConfig, StreamingEstimator
from hsmmgmr.emg import TappedDelayEstimator, adjusted_r2


def _synthetic(rng, n=4000, taps=((0.8, -0.3), (0.5, 0.2), (-0.2, 0.6)), c0=1.5):
    x = np.convolve(rng.standard_normal(n + 50), np.ones(10) / 10, mode="same")[:n]
    x2 = np.convolve(rng.standard_normal(n + 50), np.ones(7) / 7, mode="same")[:n]
    X = np.column_stack([x, x2])
    C = np.array(taps)  # (lags, channels)
    y = np.full(n, c0)
    for k in range(C.shape[0]):
        y[k:] += X[: n - k] @ C[k]
    return X, y + 0.01 * rng.standard_normal(n), C, c0


def test_estimator_recovers_known_taps_and_adjusted_r2():
    X, y, C, c0 = _synthetic(np.random.default_rng(0))
    est = TappedDelayEstimator(n_lags=3).fit(X, y)
    np.testing.assert_allclose(est.coef_[:, 0], C.reshape(-1), atol=0.01)
    assert est.intercept_[0] == pytest.approx(c0, abs=0.01)
    w = est.warmup
    y_hat = est.predict(X)[w:]
    np.testing.assert_allclose(est.adjusted_r2_, adjusted_r2(y[w:], y_hat, est.n_features_))
    assert est.n_features_ == 6


def test_streaming_estimator_equals_batch_prediction_and_checks_channels():
    X, y, _, _ = _synthetic(np.random.default_rng(1), n=300)
    est = TappedDelayEstimator(n_lags=3).fit(X, np.column_stack([y, -y]))
    st = StreamingEstimator(est, n_channels=2)
    online = np.array([st.update(row) for row in X])
    np.testing.assert_allclose(online, est.predict(X), atol=1e-10)
    with pytest.raises(ValueError, match="sEMG"):
        st.update(np.ones(3))
    with pytest.raises(ValueError, match="sEMG channels"):
        StreamingEstimator(est, n_channels=4)


def test_bad_configuration_raises_naming_it():
    with pytest.raises(ValueError, match="alpha_p"):
        SessionConfig(alpha_p=0.0)
    with pytest.raises(ValueError, match="adm_mass"):
        SessionConfig(adm_mass=-0.2)
    with pytest.raises(ValueError, match="variant"):
        SessionConfig(variant="nn")
    with pytest.raises(ValueError, match="rls_kappa"):
        SessionConfig(rls_kappa=0.0)
    with pytest.raises(ValueError, match="rls_lambda"):
        SessionConfig(rls_lambda=-1.0)
    with pytest.raises(ValueError, match="rls_settle_s"):
        SessionConfig(rls_settle_s=1.0)  # the 1-D hold is 1 s: the window would be empty


@pytest.mark.parametrize("task", ["1d", "3d"])
def test_cli_refuses_too_few_segments_with_a_usage_error(task, tmp_path, capsys):
    """``--segments 2`` is a usage error (exit 2, the option named) before any session runs,
    not a traceback from a worker."""
    from experiments.cooperative_holding import main

    with pytest.raises(SystemExit) as exc:
        main(["--task", task, "--segments", "2", "--quick", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    assert "n_segments must be >= 3, got 2" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_task_error_agent_uses_the_hold_window_and_steps_once_per_segment():
    """Condition 6's wiring: ticks from t_target + rls_settle_s to the segment's end feed the
    learner the error to the segment's target; one step at each segment's end."""
    from experiments.coop.learners import TaskErrorAgent
    from experiments.coop.sim import FS, target_points

    cfg = SessionConfig(n_segments=3)
    tg = target_points(cfg)
    ag = TaskErrorAgent(cfg, tg)
    seg = int(round(cfg.segment_s * FS))
    seen = []
    observe = ag.learner.observe
    ag.learner.observe = lambda e, s: (seen.append(np.asarray(e).copy()), observe(e, s))
    m = np.array([0.4, 0.6, 0.5, 0.3])
    for k in range(seg):
        a = ag.step(k, m, 0.0, tg[1] + 0.01)  # 1 cm above the first target all along
        np.testing.assert_allclose(a, 0.0)  # no correction before the first step
    assert ag.learner.n_updates == 1
    assert len(seen) == seg - int(round((cfg.move_s + cfg.rls_settle_s) * FS))
    np.testing.assert_allclose(seen, 0.01)
    # too high: the correction at m pushes down, by kappa_hat x 1 cm shrunk by the prior
    shrink = (m @ m) / (m @ m + cfg.rls_lambda)
    np.testing.assert_allclose(ag.step(seg, m, 0.0, tg[2]), -cfg.rls_kappa * 0.01 * shrink)


def test_3d_configuration_checks_name_the_bad_setting():
    from experiments.coop.study import StudyConfig
    from hsmmgmr.robots.cooperative import MuscleSet

    with pytest.raises(ValueError, match="muscles"):
        SessionConfig.for_task("3d", muscles=MuscleSet())  # 4 muscles for the 8-channel task
    with pytest.raises(ValueError, match="task_kind"):
        SessionConfig(task_kind="2d")
    with pytest.raises(ValueError, match="task"):
        StudyConfig.make(task="2d")
    cfg = SessionConfig.for_task("3d")
    assert (cfg.segment_s, cfg.move_s, cfg.n_channels, cfg.axes) == (2.5, 2.0, 8, (0, 1, 2))


def test_3d_targets_are_moves_of_0_2_m_along_x_or_z():
    from experiments.coop.sim import load_start, target_points

    cfg = SessionConfig.for_task("3d", n_segments=8)
    pts = target_points(cfg)
    assert pts.shape == (9, 3)
    np.testing.assert_allclose(pts[0], load_start(cfg.task))
    steps = np.diff(pts, axis=0)
    np.testing.assert_allclose(np.linalg.norm(steps, axis=1), 0.2)
    assert np.all(steps[:, 1] == 0) and np.all(np.count_nonzero(steps, axis=1) == 1)
    assert set(np.flatnonzero(steps[0])) == {0} and set(np.flatnonzero(steps[2])) == {2}


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    from experiments.coop.study import StudyConfig, run_study

    out = tmp_path_factory.mktemp("coop")
    # --quick without the oracle (the test's time budget; every session is seeded per trial,
    # so the other conditions' numbers are those of the CLI's --quick)
    conds = ("fixed", "drift", "drift+gpomdp", "no-estimator", "drift+rls")
    cfg = StudyConfig.make(quick=True, jobs=2, conditions=conds)
    return run_study(cfg, out, log=lambda *_: None), out


def test_quick_run_writes_results_csv_and_figures(quick):
    res, out = quick
    data = json.loads((out / "results.json").read_text())
    assert set(data["conditions"]) == {
        "fixed",
        "drift",
        "drift+gpomdp",
        "no-estimator",
        "drift+rls",
    }
    for d in data["conditions"].values():
        assert d["trials"] == 6 and len(d["rows"]) == 6
        iv = d["metrics"]["rms_error_m"]
        assert iv["lo"] <= iv["mean"] <= iv["hi"]
    for name in ("conditions.csv", "trials.csv", "learning_curve.csv"):
        assert (out / name).stat().st_size > 0
    from experiments.coop.study import format_tables

    text = format_tables(res)
    assert "drift+rls: drift - learner" in text and "gpomdp - learner" in text
    for name in (
        "height_vs_target.png",
        "force_estimate.png",
        "drift_effect.png",
        "learning_curve.png",
    ):
        assert (out / name).stat().st_size > 0


def test_quick_run_drift_hurts_and_the_robot_without_estimator_is_worst(quick):
    res, _ = quick
    comp = res["comparison"]["rms_error_last_m"]
    # condition 3 worse than 2: paired log ratio of the height error, 95 % interval above 0
    assert comp["log_drift_over_fixed"]["lo"] > 0.0, comp["log_drift_over_fixed"]
    c = res["conditions"]
    assert (
        c["no-estimator"]["metrics"]["rms_error_m"]["lo"]
        > c["fixed"]["metrics"]["rms_error_m"]["hi"]
    )
    # the estimator's error under drift: larger than without drift
    f = res["comparison"]["input_rmse_last_n"]["log_drift_over_fixed"]
    assert f["lo"] > 0.0, f


def test_quick_run_gpomdp_is_the_measured_negative_replication(quick):
    """Condition 4, the seed's GPOMDP as section 4.3 and appendix B state it: a documented
    negative result (docs/cooperative_holding.md, top and "Why the learner learns little").
    Measured (seed 1, 6 quick trials): 25 % of the drift's loss over the last third, log ratio
    0.084 [-0.012, 0.18], one learner of six diverged. The seed's "quickly accomplished" would
    make this fail: the interval would leave 0 or the share pass one half."""
    res, _ = quick
    comp = res["comparison"]["rms_error_last_m"]
    gain = comp["log_drift_over_gpomdp"]
    assert gain["lo"] < 0.0 < gain["hi"], gain
    assert 0.0 < comp["recovered_fraction"] < 0.5, comp["recovered_fraction"]
    assert res["conditions"]["drift+gpomdp"]["diverged"] == 1


def test_quick_run_task_error_rls_recovers_the_drift(quick):
    """Condition 6 on seed 1 (its settings were chosen on seeds 0 and 2): measured 90 % of the
    drift's loss over the last third, drift - learner 1.23 cm [0.16, 2.30], log ratio 0.37
    [0.064, 0.68], no session diverged."""
    res, _ = quick
    g = res["comparison"]["rms_error_last_m"]["learners"]["drift+rls"]
    assert g["recovered_fraction"] >= 0.5, g
    assert g["drift_minus_learner"]["lo"] > 0.0, g
    assert g["log_drift_over_learner"]["lo"] > 0.0, g
    assert res["conditions"]["drift+rls"]["diverged"] == 0
    assert g["pairs"] == 6


def test_activation_variant_runs_a_session():
    """Section 4.4: activation-filtered sEMG (eq. 23) as estimator input and learner state."""
    from experiments.coop.sim import run_session

    r = run_session("drift+gpomdp", 0, 0, SessionConfig(n_segments=3, variant="activation"))
    assert not r["diverged"]
    assert np.isfinite(r["rms_error_m"]) and np.isfinite(r["force_rmse_n"])
    assert len(r["learner_w"][0]) == 5  # 4 activation weights + the spread parameter


@pytest.fixture(scope="module")
def quick3d(tmp_path_factory):
    """The 3-D task, --quick size, conditions 2, 3 and 6 only (the test's time budget)."""
    from experiments.coop.study import StudyConfig, run_study

    out = tmp_path_factory.mktemp("coop3d")
    conds = ("fixed", "drift", "drift+rls")
    cfg = StudyConfig.make(quick=True, task="3d", jobs=2, conditions=conds)
    return run_study(cfg, out, log=lambda *_: None), out


def test_quick_3d_run_has_finite_statistics_and_outputs(quick3d):
    res, out = quick3d
    data = json.loads((out / "results.json").read_text())
    assert data["config"]["task"] == "3d"
    fixed = data["conditions"]["fixed"]
    assert fixed["diverged"] == 0
    for m in ("rms_error_m", "final_error_m", "person_mean_force_n", "force_rmse_n", "force_r2"):
        iv = fixed["metrics"][m]
        assert iv["n"] == 6 and np.isfinite([iv["lo"], iv["mean"], iv["hi"]]).all(), m
    lc = fixed["learning_curve"]
    assert {r["axis"] for r in lc} == {"x", "z"}
    for name in ("height_vs_target.png", "force_estimate.png", "learning_curve.png"):
        assert (out / name).stat().st_size > 0


def test_quick_3d_drift_is_worse_than_the_fixed_estimator(quick3d):
    res, _ = quick3d
    comp = res["comparison"]["rms_error_m"]
    # condition 3 worse than 2: paired log ratio of the reaching error, 95 % interval above 0
    assert comp["log_drift_over_fixed"]["lo"] > 0.0, comp


def test_quick_3d_task_error_rls_recovers_the_drift(quick3d):
    """3-D, the seed's session length (9 segments of 2.5 s), seed 1 (settings from seeds 0
    and 2): measured 70 % of the drift's loss over the last third, drift - learner 2.4 cm
    [0.8, 4.1], no session diverged."""
    res, _ = quick3d
    g = res["comparison"]["rms_error_last_m"]["learners"]["drift+rls"]
    assert res["config"]["n_segments"] == 9
    assert g["recovered_fraction"] >= 0.5, g
    assert g["drift_minus_learner"]["lo"] > 0.0, g
    assert res["conditions"]["drift+rls"]["diverged"] == 0


def test_session_learner_trace_discount_per_tick_or_per_decision():
    """The study's default takes beta = 0.99 per 5-ms tick (0.82 per 0.1-s decision);
    ``beta_per="decision"`` is appendix B's step (docs: both measured)."""
    from experiments.coop.sim import make_learner

    rng = np.random.default_rng(0)
    cfg = SessionConfig()
    assert make_learner(cfg, rng).beta == pytest.approx(0.99**cfg.policy_ticks)
    assert make_learner(SessionConfig(beta_per="decision"), rng).beta == pytest.approx(0.99)
    w0 = ((0.5, -1.0, 2.0, 0.0),)
    g = make_learner(SessionConfig(policy_w0=w0, sigma0=0.01), rng)
    np.testing.assert_allclose(g.mean_weights, w0)
    np.testing.assert_allclose(g.sigma, [0.01])
    with pytest.raises(ValueError, match="policy_w0"):
        SessionConfig(policy_w0=((1.0, 2.0),))
    with pytest.raises(ValueError, match="beta_per"):
        SessionConfig(beta_per="second")
    with pytest.raises(ValueError, match="sigma0"):
        SessionConfig(sigma0=1.0)  # the spread's maximum is sigma_scale = 1 N


def test_move_baselines_cover_every_phase_of_every_move_once_per_cycle():
    from experiments.coop.sim import FS, baseline_index, n_baselines

    cfg = SessionConfig(baseline="move", n_segments=8)
    seg = int(round(cfg.segment_s * FS))
    ticks = np.arange(0, 4 * seg, cfg.policy_ticks)
    idx = [baseline_index(cfg, int(k)) for k in ticks]
    assert sorted(idx) == list(range(n_baselines(cfg)))  # 4 moves x 20 phases, each once
    # the next cycle repeats them; "phase" ignores the move
    assert [baseline_index(cfg, int(k) + 4 * seg) for k in ticks] == idx
    ph = SessionConfig(baseline="phase")
    assert [baseline_index(ph, int(k)) for k in ticks] == [i % 20 for i in range(80)]
