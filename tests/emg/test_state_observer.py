"""The observation model of seed 000's vision state estimator (hsmmgmr.emg.state_observer) and
the FSM's 'activated + increasing' rule: scores against the seed's tables, sampling against the
confusion rows and closed-form run lengths, latency and hold on step inputs."""

from __future__ import annotations

import numpy as np
import pytest

from hsmmgmr.emg.state_observer import (
    SEED000_STATIC_SCORES,
    SEED000_TEMPORAL_SCORES,
    VisionStateModel,
    confusion_from_scores,
    empirical_scores,
    scores_from_confusion,
)
from hsmmgmr.emg.states import (
    DECREASING,
    FSM_INCREASING,
    FSM_LOW,
    INCREASING,
    STABLE,
    TeleImpedanceFSM,
)


@pytest.mark.parametrize(
    ("scores", "zeros"),
    [(SEED000_STATIC_SCORES, ()), (SEED000_TEMPORAL_SCORES, ((0, 2), (2, 0)))],
)
def test_confusion_reproduces_the_seeds_tables(scores, zeros):
    C, pri = confusion_from_scores(scores["precision"], scores["recall"], zeros)
    np.testing.assert_allclose(C.sum(axis=1), 1.0)
    assert np.all(C >= 0) and pri.sum() == pytest.approx(1.0) and np.all(pri > 0)
    for i, j in zeros:
        assert C[i, j] == 0.0
    got = scores_from_confusion(C, pri)
    np.testing.assert_allclose(got["precision"], scores["precision"], atol=5e-4)
    np.testing.assert_allclose(got["recall"], scores["recall"], atol=1e-12)
    # the printed F1 values were not used in the fit: they follow (to the table's rounding)
    np.testing.assert_allclose(got["f1"], scores["f1"], atol=1.5e-3)


def test_inconsistent_scores_raise():
    # two classes: each precision implies a prior; 0.99 and 0.99 with recalls 0.6 / 0.6 cannot
    # both hold (they would need more than all the data in each class)
    with pytest.raises(ValueError, match="reproduces"):
        confusion_from_scores((0.99, 0.99), (0.6, 0.6))
    with pytest.raises(ValueError, match="in \\(0, 1\\]"):
        confusion_from_scores((0.5, 1.2), (0.5, 0.5))


def test_predictions_sample_the_confusion_rows():
    m = VisionStateModel()
    fs, n = 200.0, 200 * 2000  # 2000 s of one true state: 19 997 predictions
    rng = np.random.default_rng(0)
    obs = m.observe(np.zeros(n, bool), np.zeros(n, np.int8), fs, rng)
    k = obs.t.size
    p_act = m.static_confusion[0, 1]
    assert abs(obs.activated.mean() - p_act) < 4 * np.sqrt(p_act * (1 - p_act) / k)
    for code, col in ((DECREASING, 0), (STABLE, 1), (INCREASING, 2)):
        q = m.temporal_confusion[1, col]
        assert abs(np.mean(obs.temporal == code) - q) < 4 * np.sqrt(q * (1 - q) / k) + 1e-12


@pytest.mark.parametrize("rho", [0.0, 0.5])
def test_error_runs_have_the_closed_form_length(rho):
    m = VisionStateModel(persistence=rho)
    fs, n = 200.0, 200 * 4000
    obs = m.observe(np.zeros(n, bool), np.zeros(n, np.int8), fs, np.random.default_rng(1))
    x = obs.activated.astype(int)
    starts = np.flatnonzero(np.diff(np.r_[0, x]) == 1)
    ends = np.flatnonzero(np.diff(np.r_[x, 0]) == -1)
    q = m.static_confusion[0, 1]
    expected = 1.0 / ((1.0 - rho) * (1.0 - q))
    assert np.mean(ends - starts + 1) == pytest.approx(expected, rel=0.05)
    # the marginal does not change with persistence
    assert x.mean() == pytest.approx(q, rel=0.08)


def test_latency_rate_and_hold_on_a_step():
    perfect = VisionStateModel(static_confusion=np.eye(2), temporal_confusion=np.eye(3))
    assert perfect.latency_s == pytest.approx(0.2) and perfect.clip_s == pytest.approx(0.4)
    fs, n = 200.0, 600
    act = np.zeros(n, bool)
    act[300:] = True  # true step at 1.5 s
    obs = perfect.observe(act, np.zeros(n, np.int8), fs, np.random.default_rng(0))
    np.testing.assert_allclose(obs.t[:3], [0.3, 0.4, 0.5])  # first full clip of 4 frames
    np.testing.assert_allclose(np.diff(obs.t), 0.1)
    # the first 'activated' prediction is the first issued at or after 1.5 s + 0.2 s latency
    assert obs.t[np.argmax(obs.activated)] == pytest.approx(1.7)
    held, tmp = VisionStateModel.hold(obs, fs, n)
    assert held.shape == (n,) and not held[:340].any() and held[340:].all()
    assert tmp.dtype == np.int8 and not tmp.any()
    zero_lat = VisionStateModel(latency_s=0.0, static_confusion=np.eye(2))
    obs0 = zero_lat.observe(act, np.zeros(n, np.int8), fs, np.random.default_rng(0))
    assert obs0.t[np.argmax(obs0.activated)] == pytest.approx(1.5)


def test_empirical_scores_by_hand():
    t = np.array([0, 0, 1, 1, 1])
    p = np.array([0, 1, 1, 1, 0])
    s = empirical_scores(t, p, (0, 1))
    assert s["precision"] == pytest.approx([0.5, 2 / 3])
    assert s["recall"] == pytest.approx([0.5, 2 / 3])
    assert s["support"] == [2, 3]


def test_fsm_confirms_two_held_predictions_not_one():
    m = VisionStateModel()
    fs = 200.0
    n_confirm = m.confirm_samples(2, fs)
    assert n_confirm == 21
    per = 20  # samples per prediction
    for n_pred, acts in ((1, False), (2, True)):
        act = np.zeros(400, bool)
        act[100 : 100 + n_pred * per] = True  # predictions 'activated', temporal stable
        _, st = TeleImpedanceFSM(fs=fs, ramp_time=0.3, n_confirm=n_confirm).run(
            act, np.zeros(400, np.int8)
        )
        assert (st == FSM_INCREASING).any() == acts


def test_activated_and_increasing_confirms_sooner_and_stable_waits():
    fs = 200.0
    act = np.zeros(200, bool)
    act[50:] = True
    inc = np.zeros(200, np.int8)
    inc[50:] = INCREASING
    stable = np.zeros(200, np.int8)
    fsm = TeleImpedanceFSM(fs=fs, ramp_time=0.3, n_confirm=20, n_confirm_increasing=10)
    _, st_inc = fsm.run(act, inc)
    _, st_sta = fsm.run(act, stable)
    # 'activated + increasing' from sample 50: confirmed on its 10th sample (59)
    assert st_inc[58] == FSM_LOW and st_inc[59] == FSM_INCREASING
    # the same stream with the temporal state forced to stable waits for n_confirm (69)
    assert st_sta[68] == FSM_LOW and st_sta[69] == FSM_INCREASING
    # without the rule the temporal state does not change the onset
    plain = TeleImpedanceFSM(fs=fs, ramp_time=0.3, n_confirm=20)
    np.testing.assert_array_equal(plain.run(act, inc)[1], plain.run(act, stable)[1])
    with pytest.raises(ValueError, match="n_confirm_increasing"):
        TeleImpedanceFSM(fs=fs, n_confirm_increasing=0)
