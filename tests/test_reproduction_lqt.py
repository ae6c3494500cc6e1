"""The tracking reproduction on the skill's runtime path: Skill(reproduction="lqt"), the
ImpedancePolicy's lqt ticks (against the tracker they run), saving, and the CLI's flag."""

import numpy as np
import pytest

from hsmmgmr.policies import HSMMStiffness, ImpedancePolicy, make_policy, reproduce_kinematic
from hsmmgmr.skill import REPRODUCTIONS, Skill
from tests.test_policies import _demos


@pytest.fixture(scope="module")
def skill():
    times, qs, ks = _demos()
    return Skill(
        n_states_motion=4, n_states_stiffness=5, n_iter=10, reproduction="lqt"
    ).fit_arrays(times, qs, ks)


def test_cli_lists_the_skill_reproductions():
    from hsmmgmr import cli

    assert cli.REPRODUCTIONS == REPRODUCTIONS == ("gmr", "lqt")
    with pytest.raises(ValueError, match="reproduction"):
        Skill(reproduction="mpc")


def test_policy_ticks_are_the_trackers_plan(skill):
    """At every dt_ the policy re-plans with the skill's tracker from the reference's own state
    [q_cmd, dq_cmd] (the filter reads the measured q); between ticks the reference follows that
    plan's first step exactly (q_k + v_k s + u s^2 / 2, v_k + u s): called at 4x the rate, the
    policy's output at each tick equals the tracker's plan of the previous one."""
    pol = ImpedancePolicy(skill, HSMMStiffness(skill))
    assert pol.reproduction == "lqt"
    tr = skill.motion_tracker()
    rng = np.random.default_rng(0)
    dt = skill.dt_
    q = skill.q_start_.copy()
    x, v = q.copy(), np.zeros(3)
    for k in range(60):
        meas = q + 0.002 * rng.normal(size=3)  # the measured angles off the reference
        if k == 0:
            x = meas.copy()  # the reference starts where the arm is
        for j in range(4):
            t = k * dt + j * dt / 4
            q_cmd, dq_cmd, kk = pol(meas, np.zeros(3), t)
            if j == 0:
                np.testing.assert_allclose(q_cmd, x, rtol=0, atol=1e-12)
                np.testing.assert_allclose(dq_cmd, v, rtol=0, atol=1e-12)
                xn, vn = tr.step(meas, start=np.concatenate([x, v]))
                u = tr.u_
            else:
                s = j * dt / 4
                np.testing.assert_allclose(q_cmd, x + v * s + 0.5 * u * s * s, atol=1e-12)
                np.testing.assert_allclose(dq_cmd, v + u * s, atol=1e-12)
            assert np.all(kk >= skill.k_min_ - 1e-12) and np.all(kk <= skill.k_max_ + 1e-12)
        x, v = xn, vn
        q = q_cmd
    assert all(n == 0 for n in pol.guards().values())


def test_lqt_refuses_the_gmr_bounds(skill):
    for kw in ({"windup_margin": 0.05}, {"speed_limit": 2.0}, {"joint_margin": 0.1}):
        with pytest.raises(ValueError, match="'lqt' tracker runs without"):
            ImpedancePolicy(skill, HSMMStiffness(skill), **kw)
    # the paper's eq. 20 is still there, with its anti-windup by default
    pol = make_policy("3", skill, reproduction="gmr")
    assert pol.reproduction == "gmr" and pol._e_max is not None


def test_kinematic_reproduction_reaches_the_demonstrated_end(skill):
    """Perfect tracking of the plan from the demonstrations' start: the reproduction ends near
    their mean end pose (the tracker's attractor), with no bound acting."""
    times, qs, _ = _demos()
    out = reproduce_kinematic(skill, skill.q_start_, duration=2.5)
    end = np.mean([q[-1] for q in qs], axis=0)
    assert np.linalg.norm(out["q"][-1] - end) < 0.05
    assert all(v == 0 for v in out["guards"].values())


def test_save_load_keeps_the_reproduction_and_lead(skill, tmp_path):
    p = skill.save(tmp_path / "s.npz")
    sk2 = Skill.load(p)
    assert sk2.reproduction == "lqt"
    np.testing.assert_array_equal(sk2.lead_mean_per_state_, skill.lead_mean_per_state_)
    assert sk2.evidence_weight_ == skill.evidence_weight_
    assert sk2.motion_tracker().evidence_weight == skill.evidence_weight_
    a = reproduce_kinematic(skill, skill.q_start_, duration=1.0)
    b = reproduce_kinematic(sk2, skill.q_start_, duration=1.0)
    np.testing.assert_array_equal(a["q"], b["q"])


def test_the_skill_weighs_the_evidence_by_its_rule(skill, tmp_path):
    """evidence_weight_ is the effective-sample-size rule on the motion model's training
    positions (smooth demonstrations: well below 1); a skill file written before it existed
    reads as the plain filter (1.0), as its "lqt" ran then."""
    from hsmmgmr.models.tracking import default_evidence_weight

    times, qs, ks = _demos()
    dt, z1, _ = skill.prepare(times, qs, ks)
    # windows_ in s: samples a..b-1 (Skill.fit_arrays)
    cut = [(round(a / dt), round(b / dt) + 1) for a, b in skill.windows_]
    z1 = [z[a:b] for z, (a, b) in zip(z1, cut, strict=True)]
    beta = default_evidence_weight(skill.motion_model_, z1, np.asarray(skill.q_dims))
    assert skill.evidence_weight_ == pytest.approx(beta, rel=1e-12)
    assert 0.0 < skill.evidence_weight_ < 0.5
    p = skill.save(tmp_path / "s.npz")
    with np.load(p) as z:
        old = {k: z[k] for k in z.files if k != "evidence_weight"}
    np.savez(tmp_path / "old.npz", **old)
    assert Skill.load(tmp_path / "old.npz").evidence_weight_ == 1.0


def test_cli_reproduce_with_lqt(skill, tmp_path, capsys):
    from hsmmgmr.cli import main
    from hsmmgmr.data import read_demo

    model = skill.save(tmp_path / "m.npz")
    for repro in ("lqt", "gmr"):
        out = tmp_path / f"{repro}.csv"
        q0 = ",".join(f"{v:.6f}" for v in skill.q_start_)
        rc = main(
            ["reproduce", str(model), "--start", q0, "--out", str(out), "--duration", "1.0"]
            + ["--reproduction", repro]
        )
        assert rc == 0
        assert read_demo(out).n_joints == 3
    a, b = read_demo(tmp_path / "lqt.csv"), read_demo(tmp_path / "gmr.csv")
    assert not np.allclose(a.q, b.q)


def test_lqt_path_refuses_bad_times_at_once(skill):
    """The lqt ticks refuse a NaN / inf / backwards time and a jump of more than
    MAX_CATCH_UP_STEPS filter steps, in O(1) and with nothing changed, as the gmr path does."""
    import time

    pol = ImpedancePolicy(skill, HSMMStiffness(skill))
    q = skill.q_start_.copy()
    pol(q, np.zeros(3), 0.0)
    out = pol(q, np.zeros(3), 0.01)
    for bad, match in ((np.nan, "finite"), (np.inf, "finite"), (0.005, "backwards")):
        with pytest.raises(ValueError, match=match):
            pol(q, np.zeros(3), bad)
    tic = time.perf_counter()
    with pytest.raises(ValueError, match="jumped"):
        pol(q, np.zeros(3), 1e6)
    assert time.perf_counter() - tic < 1.0
    again = pol(q, np.zeros(3), 0.01)  # nothing advanced by the refused calls
    for a, b in zip(out, again, strict=True):
        np.testing.assert_array_equal(a, b)
