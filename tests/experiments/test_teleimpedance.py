"""experiments.teleimpedance_button: metrics against hand-computed references, bad input, the
randomised task, the friction creep, the temporal state's effect and a ``--quick`` run whose
comparative claims (the FSM's filtering and its delay against the plain threshold, constant
low never pressing) are asserted with paired intervals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from experiments import teleimpedance_button as tb
from experiments.paired import paired_difference, paired_proportions

MYO = tb.MYO_DIR
needs_myo = pytest.mark.skipif(not MYO.is_dir(), reason="real Myo data not found")


def test_schmitt_and_spurious_changes_count_by_hand() -> None:
    t = np.arange(0, 10, 0.01)
    u = np.zeros_like(t)
    u[(t > 1.0) & (t < 1.2)] = 1.0  # a burst: spurious
    u[(t > 4.0) & (t < 6.0)] = 1.0  # the intended stiffening
    u[(t > 5.0) & (t < 5.05)] = 0.45  # dip inside the hysteresis band: not a new change
    u[(t > 5.5) & (t < 5.6)] = 0.1  # full drop and rise inside the hold: spurious
    k = tb.K_LOW + (tb.K_HIGH - tb.K_LOW) * u
    rises = tb.schmitt_rises(u)
    np.testing.assert_allclose(t[rises], [1.01, 4.01, 5.6], atol=1e-9)
    assert tb.spurious_changes(t, k, t_on=4.0, t_off=6.0) == 2
    assert tb.reaction_delay(t, k, 3.9) == pytest.approx(0.11)
    assert tb.reaction_delay(t, np.full_like(t, tb.K_LOW), 3.9) is None
    # the command falls below the middle at 6.0 s: 0.2 s after a release at 5.8 s
    assert tb.release_delay(t, k, 5.8) == pytest.approx(0.2)
    assert tb.release_delay(t, np.full_like(t, tb.K_HIGH), 5.8) is None
    f = np.where(t < 5.0, 10.0, 30.0)
    f[(t > 5.5) & (t < 5.55)] = 90.0  # a spike inside the window does not move the median
    assert tb.static_force(t, f, 5.8) == 30.0


def test_joint_stiffness_is_eq23_with_rotation_and_clamp() -> None:
    J = np.random.default_rng(0).normal(size=(6, 7)) * 0.3
    k = tb.joint_stiffness(J, 1000.0)
    K = np.diag([tb.K_LOW, tb.K_LOW, 1000.0])
    brute = np.array([J[:3, i] @ K @ J[:3, i] + tb.K_ROT * J[3:, i] @ J[3:, i] for i in range(7)])
    np.testing.assert_allclose(k, np.clip(brute, tb.LIMITS.k_min, tb.LIMITS.k_max))


def test_bad_input_names_it(tmp_path: Path) -> None:
    x = np.zeros((400, 8))
    with pytest.raises(ValueError, match="sampling rate fs = 30.0 Hz is below"):
        tb.amplitude(x, 30.0)
    with pytest.raises(ValueError, match=r"shape \(T, 8\)"):
        tb.amplitude(np.zeros((400, 7)), 200.0)
    (tmp_path / "s").mkdir()
    for name in ("0.txt", "7.txt"):
        (tmp_path / "s" / name).write_text("1,2,3,4,5,6,7,0\n" * 5)
    with pytest.raises(ValueError, match="7.txt: row 1 has 8 columns, expected 9"):
        tb.MyoOperator(tmp_path, ("s",))


def test_tasks_are_drawn_from_the_stated_ranges() -> None:
    nominal = tb.nominal_task_params()
    # the first version's single task: low stiffness cannot pass the preload, high commands
    # 1.5x the trigger force
    assert tb.K_LOW * nominal.press_depth < nominal.spring_preload
    assert nominal.commanded_force_high == pytest.approx(1.5 * nominal.trigger_force)
    ps = [tb.task_params(i, 0) for i in range(200)]
    assert tb.task_params(5, 0) == ps[5] and tb.task_params(5, 1) != ps[5]
    r = tb.TASK_RANGES
    for name, key in (("trigger_force", "trigger_force_n"), ("spring_preload", "spring_preload_n"),
                      ("press_depth", "press_depth_m"), ("speed", "speed_m_per_s")):  # fmt: skip
        v = np.array([getattr(p, name) for p in ps])
        lo, hi = r[key]
        assert v.min() >= lo and v.max() <= hi
        # uniform: the sample covers the range (200 draws leave < 3 % at either end unused)
        assert v.min() < lo + 0.03 * (hi - lo) and v.max() > hi - 0.03 * (hi - lo)
    # commanded force at the high stiffness straddles the needed force across trials
    ratio = np.array([p.commanded_force_high / p.trigger_force for p in ps])
    assert ratio.min() < 1.0 < ratio.max()
    task = tb.estop_task(ps[3], 6.0)
    assert task.trigger_force == ps[3].trigger_force and task.spring_preload == ps[3].spring_preload
    plan = tb.operator_plan(3, 0, ps[3])
    assert plan.t_off >= max(plan.t_on, ps[3].press_end_time) + 1.0
    assert plan.duration == pytest.approx(plan.t_off + 1.5, abs=1 / tb.EMG_FS)


def test_friction_creep_is_soft_friction_under_the_joint_press_lateral_force() -> None:
    # a late grip on the first version's task. First version's press: the diagonal joint
    # stiffness pulls the stuck probe sideways (lateral force below mu x normal); with MuJoCo's
    # soft friction it creeps along the cap and the normal force rises until the switch
    # closes, with noslip it stays put and so does the force. The study's Cartesian press has
    # no lateral force, so neither creeps
    c = tb.creep_check()
    mu = c["friction_coefficient"]
    soft, hard = c["joint_press/soft_friction"], c["joint_press/noslip"]
    assert 0.3 < soft["lateral_over_normal_at_high"] < mu
    assert soft["probe_slide_mm"] > 3.0 and soft["normal_rise_n"] > 5.0 and soft["success"]
    assert hard["probe_slide_mm"] < 0.05 and not hard["success"]
    assert np.ptp(np.asarray(hard["normal_n"])[2:]) < 0.2
    for fr in ("soft_friction", "noslip"):
        cart = c[f"cartesian_press/{fr}"]
        lateral, normal = np.asarray(cart["lateral_n"]), np.asarray(cart["normal_n"])
        assert np.all(lateral[1:] < 0.01 * normal[1:]), fr  # after the ramp's own transient
        assert cart["probe_slide_mm"] < 0.1 and np.ptp(normal[2:]) < 0.2
    # the Cartesian spring's static push: 3000 N/m over the reference's 2 cm less the probe's
    # own travel (cap and contact) is more than the joint press's stuck 33 N
    assert max(c["cartesian_press/noslip"]["normal_n"]) > max(hard["normal_n"]) + 2.0


@needs_myo
def test_forcing_the_temporal_state_to_stable_delays_the_fsm() -> None:
    # commands only (no rollout): the seed's 'activated + increasing' rule starts the ramp
    # sooner, 'decreasing' ends it sooner; forced to 'stable' both wait for the level
    delays = {c: [] for c in ("fsm", "fsm_stable", "fsm_vision", "fsm_vision_stable")}
    releases = {c: [] for c in delays}
    for src in tb.SOURCES:
        for trial in range(8):
            cmds = tb.operator_commands(src, trial, 0)
            plan = cmds["plan"]
            for c in delays:
                m = tb.command_metrics(cmds[c], plan, cmds["params"].contact_time)
                delays[c].append(m["reaction_delay_s"])
                releases[c].append(m["release_delay_s"])
    for a, b in (("fsm", "fsm_stable"), ("fsm_vision", "fsm_vision_stable")):
        d = paired_difference(delays[a], delays[b])
        assert d["n"] >= 14 and d["diff_ci95"][0] > 0.0, d  # stable is later
        r = paired_difference(releases[a], releases[b])
        assert r["diff_ci95"][0] > 0.0, r


def _command_metrics(trials: int) -> dict:
    """Command metrics (no rollout) of every EMG condition, per source, on ``trials`` trials."""
    out: dict = {}
    for src in tb.SOURCES:
        for trial in range(trials):
            cmds = tb.operator_commands(src, trial, 0)
            for c in tb.CONDITIONS:
                if c in tb.CONSTANT:
                    continue
                m = tb.command_metrics(cmds[c], cmds["plan"], cmds["params"].contact_time)
                out.setdefault((c, src), []).append(m)
    return out


@needs_myo
def test_fsm_filters_the_estimators_noise_and_pays_with_delay() -> None:
    # under the seed's estimator noise the FSM removes most stiffness changes the plain
    # threshold makes, and pays for it with delay (paired over the same 16 trials)
    m = _command_metrics(16)

    def pair(a, b, key, src):
        return paired_difference([x[key] for x in m[(a, src)]], [x[key] for x in m[(b, src)]])

    for src in tb.SOURCES:
        e = pair("threshold_vision", "fsm_vision", "spurious_changes", src)
        assert e["diff_ci95"][1] < -2.0, e
        e = pair("threshold_vision", "fsm_vision", "reaction_delay_s", src)
        assert e["diff_ci95"][0] > 0.1, e
        e = pair("threshold_vision", "fsm_vision", "free_motion_kz_n_per_m", src)
        assert e["mean_diff"] < 0, e
        # on the EMG's own states the FSM's delay over the threshold is its confirmation and
        # about half its ramp (0.1 + 0.15 s less the threshold's own crossing)
        d = pair("threshold", "fsm", "reaction_delay_s", src)
        assert 0.15 < d["mean_diff"] < 0.3, d


@needs_myo
def test_randomised_tasks_leave_no_outcome_fixed() -> None:
    # constant high stiffness on the first 8 trials' buttons: some pressed, some not, and the
    # static push alone decides only part of them (the rest by the press's force peak)
    rows = []
    for trial in range(8):
        params = tb.task_params(trial, 0)
        plan = tb.operator_plan(trial, 0, params)
        k = np.full(plan.n_samples, tb.K_HIGH)
        log, _ = tb.run_rollout(params, k, tb.EMG_FS, plan.duration)
        rows.append(tb.trial_metrics(log, k, plan, params, uses_emg=False))
    ok = [r["success"] for r in rows]
    assert 0 < sum(ok) < len(ok)
    for r in rows:
        # a static push above the needed force presses; one well below it does not unless
        # the press's peak reaches the force
        if r["static_margin_n"] > 1.0:
            assert r["success"]
        if r["success"] and r["static_margin_n"] < 0:
            assert r["success_on_transient"] and r["peak_force_n"] >= r["needed_force_n"] - 1.0
        if r["peak_margin_n"] < -1.0:
            assert not r["success"]


@needs_myo
def test_quick_run_writes_the_study(tmp_path: Path) -> None:
    cfg = tb.Config(trials=4, jobs=1, quick=True, out=tmp_path, sources=("myo",))
    res = tb.run_study(cfg)
    c, p = res["conditions"], res["paired"]
    assert c["low"]["successes"] == 0 and c["low"]["trials"] == 4
    assert "fsm_vision/myo - threshold_vision/myo" in p and "fsm/synth" not in c
    assert p["fsm/myo - fsm_stable/myo"]["reaction_delay_s"]["mean_diff"] < 0
    assert {t["scenario"] for t in res["per_trial"]} == set(tb.SCENARIOS)
    names = ("results.json", "table_conditions.csv", "table_trials.csv", "table_paired.csv",
             "fig10_timeline_myo.png", "force_margin.png", "metrics.png")  # fmt: skip
    for name in names:
        assert (tmp_path / name).is_file(), name
    assert "figures_error" not in res
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["settings"]["vision_model"]["rate_hz"] == 10.0
    assert data["settings"]["task_ranges"]["press_depth_m"] == [0.01, 0.04]
    assert set(data["estimator_check"]) == {"myo", "seed"}
    rows = (tmp_path / "table_trials.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 * (2 + 7)


def test_paired_proportions_interval() -> None:
    # Newcombe (1998, paired), example (a): 36 both, 12 only a, 2 only b, 0 neither; method 10
    # gives 0.0569 to 0.3404 for a - b
    a = [True] * 48 + [False] * 2
    b = [True] * 36 + [False] * 12 + [True] * 2
    r = paired_proportions(b, a)  # b - a of the function = rate(a) - rate(b) here
    assert r["diff"] == pytest.approx(0.2)
    np.testing.assert_allclose(r["diff_ci95"], [0.0569, 0.3404], atol=5e-5)
    # coverage near 95 % on correlated pairs (n = 24, rates 0.7 / 0.5)
    rng = np.random.default_rng(0)
    cover = 0
    for _ in range(1000):
        z = rng.random(24)
        xa, xb = z < 0.7, (z + 0.3 * rng.random(24)) % 1.0 < 0.5
        lo, hi = paired_proportions(xa, xb)["diff_ci95"]
        cover += lo <= -0.2 <= hi
    assert 0.92 < cover / 1000 < 0.99


def check_full_study_claims(res: dict) -> None:
    """The claims docs/teleimpedance.md makes from the full study (48 trials per source)."""
    c, p = res["conditions"], res["paired"]
    assert c["low"]["successes"] == 0
    assert 0.6 < c["high"]["success_rate"] < 0.95 and c["high"]["successes_on_transient"] > 0
    assert 0.6 < res["static_over_commanded_high"]["mean"] < 0.75
    for src in tb.SOURCES:
        for a, b in (("threshold_vision", "fsm_vision"), ("threshold", "fsm")):
            e = p[f"{b}/{src} - {a}/{src}"]
            lo, hi = e["success"]["diff_ci95"]
            assert lo < 0 < hi, (a, b, src)  # pressing: no difference either way
            assert 0.15 < e["reaction_delay_s"]["mean_diff"] < 0.3
            assert e["free_motion_kz_n_per_m"]["diff_ci95"][1] < 0
        e = p[f"fsm_vision/{src} - threshold_vision/{src}"]
        assert e["spurious_changes"]["diff_ci95"][1] < -4.0
        assert e["free_motion_kz_n_per_m"]["diff_ci95"][1] < -150.0
        peak = {k: c[f"{k}/{src}"]["peak_force_n"]["mean"] for k in ("threshold", "fsm")}
        peak_v = {k: c[f"{k}_vision/{src}"]["peak_force_n"]["mean"] for k in ("threshold", "fsm")}
        assert peak_v["threshold"] > 1.5 * peak_v["fsm"] and peak["threshold"] < 1.2 * peak["fsm"]
        # the temporal state: earlier onset and release through the estimator, pressing alike
        t = p[f"fsm_vision/{src} - fsm_vision_stable/{src}"]
        assert t["reaction_delay_s"]["diff_ci95"][1] < -0.03
        assert t["release_delay_s"]["diff_ci95"][1] < -0.03
        assert t["spurious_changes"]["mean_diff"] > 0
        assert t["success"]["a_only"] == t["success"]["b_only"] == 0


@pytest.mark.slow
@needs_myo
def test_full_study_claims(tmp_path: Path) -> None:
    check_full_study_claims(tb.run_study(tb.Config(jobs=2, out=tmp_path, figures=False)))
