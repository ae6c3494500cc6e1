"""hsmmgmr.policies: the condition policies against batch HSMM-GMR and closed forms."""

import contextlib
import signal

import numpy as np
import pytest

from hsmmgmr.policies import (
    ConstantStiffness,
    HSMMStiffness,
    ImpedancePolicy,
    TimeProfileStiffness,
    fit_dmp_stiffness,
    fit_gmm_stiffness,
    make_policy,
    reproduce_kinematic,
    time_normalised_stiffness,
)
from hsmmgmr.skill import Skill


def _demos(n=3, J=3, seed=1):
    rng = np.random.default_rng(seed)
    times, qs, ks = [], [], []
    for m in range(n):
        T = 150 + 10 * m
        t = np.arange(T) * 0.01
        u = t / t[-1]
        s = 10 * u**3 - 15 * u**4 + 6 * u**5  # starts and ends at rest
        q = np.column_stack([np.sin(np.pi * s), s**2, 0.3 * np.cos(2 * s)]) + 0.01 * m
        q = q[:, :J] + 0.003 * rng.normal(size=(T, J))
        k = 10.0 + 30.0 * np.exp(-(((s - 0.5) / 0.12) ** 2))[:, None] * np.ones(J)
        times.append(t)
        qs.append(q)
        ks.append(k)
    return times, qs, ks


@pytest.fixture(scope="module")
def skill_and_demos():
    times, qs, ks = _demos()
    sk = Skill(n_states_motion=4, n_states_stiffness=5, n_iter=10).fit_arrays(times, qs, ks)
    return sk, times, qs, ks


def test_condition3_stiffness_equals_batch_hsmm_regress(skill_and_demos):
    """Driving the policy with a measured angle sequence gives, tick by tick, the batch GMR of
    model 2 on the same sequence (forward variable from the angles only), clipped to the
    demonstrated range; and dq_cmd the batch GMR of model 1; and q_cmd the Euler integral."""
    sk, times, qs, ks = skill_and_demos
    q_meas = qs[1] + 0.01  # a measured sequence slightly off the demonstration
    # the method itself, without the safety nets (tested separately)
    pol = ImpedancePolicy(sk, HSMMStiffness(sk), windup_margin=None)
    out = [pol(q, np.zeros(3), i * sk.dt_) for i, q in enumerate(q_meas)]
    q_cmd = np.array([o[0] for o in out])
    dq_cmd = np.array([o[1] for o in out])
    k = np.array([o[2] for o in out])
    k_batch = np.clip(sk.regress_stiffness(q_meas), sk.k_min_, sk.k_max_)
    np.testing.assert_allclose(k, k_batch, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(dq_cmd, sk.regress_velocity(q_meas), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(q_cmd[0], q_meas[0])
    np.testing.assert_allclose(q_cmd[1:], q_cmd[:-1] + dq_cmd[:-1] * sk.dt_, atol=1e-12)
    assert pol.n_invalid_ == 0


def test_filter_steps_once_per_dt_whatever_the_call_rate(skill_and_demos):
    sk, times, qs, _ = skill_and_demos
    q = qs[0][:40]
    slow = make_policy("3", sk)
    ref = [slow(q[i], np.zeros(3), i * sk.dt_)[2] for i in range(40)]
    fast = make_policy("3", sk)
    got = []
    for i in range(40):
        for j in range(10):  # called at 10x the model rate with the same measurement
            out = fast(q[i], np.zeros(3), i * sk.dt_ + j * sk.dt_ / 10)
            if j == 0:
                got.append(out[2])
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    assert len(fast.trace_["t"]) == 40


def test_constant_and_time_profiles_and_clip(skill_and_demos):
    sk, times, qs, ks = skill_and_demos
    c = ConstantStiffness(np.array([1.0, 2.0, 3.0]))
    assert np.array_equal(c.step(None, 0.3), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        ConstantStiffness(np.array([1.0, -2.0]))
    tp = TimeProfileStiffness(np.array([0.0, 1.0]), np.array([[0.0, 10.0], [2.0, 30.0]]))
    np.testing.assert_allclose(tp.step(None, 0.25), [0.5, 15.0])
    np.testing.assert_allclose(tp.step(None, 5.0), [2.0, 30.0])  # held after the end
    # Condition 1 default: the per-joint mean demonstrated stiffness; "high" keeps its value
    # even above the demonstrated range.
    p1 = make_policy("1", sk, ks=ks)
    _, _, k1 = p1(qs[0][0], np.zeros(3), 0.0)
    np.testing.assert_allclose(k1, np.vstack(ks).mean(axis=0))
    ph = make_policy("high", sk, k_high=np.full(3, 500.0))
    assert np.array_equal(ph(qs[0][0], np.zeros(3), 0.0)[2], np.full(3, 500.0))
    # The clip applies to every source alike.
    pc = ImpedancePolicy(sk, ConstantStiffness(np.full(3, 1e6)))
    assert np.array_equal(pc(qs[0][0], np.zeros(3), 0.0)[2], sk.k_max_)


def test_time_normalisation_closed_form():
    # k(t) = f(t / T_m): after scaling onto the mean duration every demo gives the same profile.
    t1 = np.linspace(0, 2.0, 201)
    t2 = np.linspace(0, 3.0, 301)
    f = lambda s: np.column_stack([np.sin(np.pi * s), s])
    t, each, mean = time_normalised_stiffness([t1, t2], [f(t1 / 2.0), f(t2 / 3.0)])
    assert t[-1] == pytest.approx(2.5) and t.size == 251
    np.testing.assert_allclose(each[0], f(t / 2.5), atol=1e-4)
    np.testing.assert_allclose(each[1], each[0], atol=1e-4)
    np.testing.assert_allclose(mean, f(t / 2.5), atol=1e-4)


def test_dmp_and_gmm_baselines_follow_the_mean_profile(skill_and_demos):
    _, times, _, ks = skill_and_demos
    t, _, k_mean = time_normalised_stiffness(times, ks)
    amp = np.ptp(k_mean)
    dmp = fit_dmp_stiffness(times, ks, n_basis=30)
    gmm = fit_gmm_stiffness(times, ks, n_components=6)
    k_dmp = np.array([dmp.step(None, ti) for ti in t])
    k_gmm = np.array([gmm.step(None, ti) for ti in t])
    # The DMP (30 basis functions) fits the smooth bump to a few per cent of its amplitude;
    # GMR with 6 components on [t, k] smooths a bump this narrow more (measured: 9 %), but
    # must put its peak at the right time and keep the level outside it.
    assert np.sqrt(np.mean((k_dmp - k_mean) ** 2)) < 0.05 * amp
    assert np.sqrt(np.mean((k_gmm - k_mean) ** 2)) < 0.15 * amp
    T = t[-1]
    for k_fit in (k_dmp, k_gmm):
        assert abs(t[np.argmax(k_fit[:, 0])] - t[np.argmax(k_mean[:, 0])]) < 0.05 * T
        assert abs(k_fit[0, 0] - k_mean[0, 0]) < 0.1 * amp
    assert k_dmp[0] == pytest.approx(k_mean[0])  # a DMP starts at rest at the first value


def test_horizon_holds_the_reference(skill_and_demos):
    sk, _, qs, _ = skill_and_demos
    pol = make_policy("3", sk, horizon=0.2, windup_margin=None)
    outs = [pol(qs[0][i], np.zeros(3), i * sk.dt_) for i in range(40)]
    assert np.all(np.array([o[1] for o in outs[21:]]) == 0.0)
    np.testing.assert_array_equal(outs[-1][0], outs[22][0])


def test_reproduce_kinematic_follows_the_demonstrations(skill_and_demos):
    """The open-loop reproduction ends where the demonstrations end (within their spread + a
    margin), with the plain gains on the module's coarse 4-state model and with contracting
    gains on a model with states fine enough for the motion (10). Measured: end errors
    0.04/0.01/0.01 rad (plain, K=4), 0.03/0.01/0.00 (contracting, K=10); contracting gains on
    the coarse model miss joint 3 by 0.17 rad, because a state that spans a whole acceleration
    phase needs a positive gain along the path (documented in Skill(contracting=...))."""
    sk, times, qs, ks = skill_and_demos
    ends = np.array([q[-1] for q in qs])
    plain = Skill(n_states_motion=4, n_states_stiffness=5, n_iter=10, contracting=False)
    fine = Skill(n_states_motion=10, n_states_stiffness=5, n_iter=10, contracting=True)
    for s in (plain.fit_arrays(times, qs, ks), fine.fit_arrays(times, qs, ks)):
        r = reproduce_kinematic(s, qs[0][0])
        assert r["q"].shape == (r["time"].size, 3)
        assert np.all(np.abs(r["q"][-1] - ends.mean(axis=0)) < np.ptp(ends, axis=0) + 0.1)
        assert np.all(r["k"] >= s.k_min_ - 1e-12) and np.all(r["k"] <= s.k_max_ + 1e-12)


def test_bad_input(skill_and_demos):
    sk, _, qs, ks = skill_and_demos
    with pytest.raises(ValueError, match="condition"):
        make_policy("5", sk)
    with pytest.raises(ValueError, match="k_high"):
        make_policy("high", sk)
    with pytest.raises(ValueError, match="times"):
        make_policy("2a", sk)
    pol = make_policy("3", sk)
    with pytest.raises(ValueError, match="finite"):
        pol(np.array([np.nan, 0.0, 0.0]), np.zeros(3), 0.0)
    pol(qs[0][0], np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="backwards"):
        pol(qs[0][0], np.zeros(3), 0.5)
    assert isinstance(HSMMStiffness(sk).step(qs[0][0], 0.0), np.ndarray)


def test_speed_limit_and_no_spurious_end(skill_and_demos):
    sk, _, qs, _ = skill_and_demos
    assert sk.dq_max_.shape == (3,) and np.all(sk.dq_max_ > 0)
    pol = make_policy("3", sk)  # no speed limit: the default
    slow = ImpedancePolicy(sk, HSMMStiffness(sk), speed_limit=0.01)
    fastest = np.zeros(3)
    for i, q in enumerate(qs[0]):
        _, dq_free, _ = pol(q, np.zeros(3), i * sk.dt_)
        fastest = np.maximum(fastest, np.abs(dq_free))
        _, dq_cmd, _ = slow(q, np.zeros(3), i * sk.dt_)
        assert np.all(np.abs(dq_cmd) <= 0.01 * sk.dq_max_ + 1e-15)
    assert slow.n_clipped_ > 0 and pol.n_clipped_ == 0
    assert np.all(fastest > 0.01 * sk.dq_max_)  # the limit cut real velocities
    # Driven along a whole demonstration, the skill does not end before the demo does.
    assert pol.ended_at_ is None
    assert 0 <= sk.final_state_ < sk.n_states_motion


def test_joint_bound_keeps_the_reference_in_the_demonstrated_range(skill_and_demos):
    sk, _, qs, _ = skill_and_demos
    pol = ImpedancePolicy(sk, HSMMStiffness(sk), joint_margin=0.0, speed_limit=None)
    # measured far off: the regression extrapolates. (At + 0.5 rad the filter's state there
    # rests on ring entries below 1e-308, and whether the free reference leaves the range
    # flips with the kernel's flush of subnormals: measured; + 0.3 does not depend on it.)
    far = qs[0][0] + 0.3
    lo = np.minimum(sk.q_lo_, far)  # the start pose is always allowed
    hi = np.maximum(sk.q_hi_, far)
    for i in range(200):
        q_cmd, dq_cmd, _ = pol(far, np.zeros(3), i * sk.dt_)
        assert np.all(q_cmd >= lo - 1e-12) and np.all(q_cmd <= hi + 1e-12)
    free = ImpedancePolicy(sk, HSMMStiffness(sk), joint_margin=None, speed_limit=None)
    for i in range(200):
        q_free, _, _ = free(far, np.zeros(3), i * sk.dt_)
    assert np.any(q_free < lo - 1e-3) or np.any(q_free > hi + 1e-3)  # the bound mattered
    np.testing.assert_allclose(sk.q_lo_, np.min(np.vstack(qs), axis=0))


def test_anti_windup_bounds_the_lead_of_the_reference(skill_and_demos):
    """A blocked arm (measured q frozen while the skill commands motion): the reference stays
    within offset_max_ + margin of the measured angles; without the bound it runs ahead."""
    sk, _, qs, _ = skill_and_demos
    q_block = qs[0][30]  # mid-motion, then held still
    e_max = np.max(np.abs(sk.lead_range_per_state_), axis=(0, 1)) + 0.05
    pol = make_policy("3", sk)
    free = make_policy("3", sk, windup_margin=None)
    lead, lead_free = [], []
    for i in range(120):
        lead.append(np.abs(pol(q_block, np.zeros(3), i * sk.dt_)[0] - q_block))
        lead_free.append(np.abs(free(q_block, np.zeros(3), i * sk.dt_)[0] - q_block))
    assert np.all(np.array(lead) <= e_max + 1e-12)
    assert pol.n_windup_ > 0 and pol.guards()["windup_calls"] == pol.n_windup_
    assert np.max(lead_free) > 2 * np.max(e_max)  # the bound mattered
    assert free.n_windup_ == 0


def test_policy_runs_one_group_tick_for_both_models(skill_and_demos):
    """Condition 3 steps motion and stiffness in one OnlineRegressorGroup tick; its outputs
    equal the two models' own online regressors stepped separately."""
    sk, _, qs, _ = skill_and_demos
    pol = make_policy("3", sk, windup_margin=None)
    assert len(pol._tick.regressors) == 2
    a = sk.motion_regressor()
    b = sk.stiffness_model_.online_regressor(sk.q_dims, sk.out_dims)
    for i, q in enumerate(qs[2][:60]):
        _, dq_cmd, k = pol(q, np.zeros(3), i * sk.dt_)
        np.testing.assert_allclose(dq_cmd, a.step(q), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(k, np.clip(b.step(q), sk.k_min_, sk.k_max_), rtol=1e-12)


def test_lead_range_is_signed_and_bounds_the_reference():
    """With a command that only ever leads the measured angles positively (a press), every
    state's lead range is [<=0 ... >=0] with a lower end at 0: the policy may not let the
    reference fall behind the arm by more than the margin (a push's release cannot overshoot)."""
    times, qs, ks = _demos()
    bump = [np.exp(-((((t / t[-1]) - 0.6) / 0.1) ** 2))[:, None] for t in times]
    q_refs = [q + 0.2 * b for q, b in zip(qs, bump, strict=True)]
    sk = Skill(n_states_motion=4, n_states_stiffness=5, n_iter=10).fit_arrays(
        times, qs, ks, q_refs=q_refs
    )
    lo, hi = sk.lead_range_per_state_
    assert np.all(lo <= 0.0) and np.all(hi >= 0.0)
    assert np.all(lo > -1e-9)  # never behind: the lower end is 0
    assert hi.max() == pytest.approx(0.2, rel=0.05)
    pol = make_policy("3", sk)
    for i in range(80):  # the arm pulled back hard: measured far ahead of the reference
        q_cmd, _, _ = pol(qs[0][i] + 0.5, np.zeros(3), i * sk.dt_)
        if i:
            assert np.all(q_cmd - (qs[0][i] + 0.5) >= -0.05 - 1e-12)


# ---------------------------------------------------------------- issue 25: t cannot freeze it
@contextlib.contextmanager
def _within(seconds: float):
    """Fail (TimeoutError) instead of hanging when the block runs longer than ``seconds``: a
    call that never returns (``t = inf`` used to) is interrupted by SIGALRM."""
    if not hasattr(signal, "setitimer"):
        yield
        return

    def expire(signum, frame):
        raise TimeoutError(f"did not return within {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def test_nan_or_inf_time_is_refused_and_does_not_poison_the_policy(skill_and_demos):
    """Issue 25, case 7 (NaN) and 8 (inf): a non-finite t is a named ValueError, and the
    policy keeps working afterwards (before, NaN returned NaN commands on every later tick and
    inf never returned)."""
    sk, _, qs, _ = skill_and_demos
    pol = make_policy("3", sk)
    pol(qs[0][0], np.zeros(3), 0.0)
    for bad in (np.nan, np.inf, -np.inf):
        with _within(5.0), pytest.raises(ValueError, match=r"t must be a finite time.*reset\(\)"):
            pol(qs[0][1], np.zeros(3), bad)
    out = pol(qs[0][1], np.zeros(3), sk.dt_)
    assert all(np.all(np.isfinite(o)) for o in out)
    fresh = make_policy("3", sk)
    with _within(5.0), pytest.raises(ValueError, match="t must be a finite time"):
        fresh(qs[0][0], np.zeros(3), np.inf)  # on the first call too


def test_time_going_backwards_names_t_and_the_fix(skill_and_demos):
    sk, _, qs, _ = skill_and_demos
    pol = make_policy("3", sk)
    pol(qs[0][0], np.zeros(3), 1.0)
    with pytest.raises(ValueError, match=r"t went backwards.*non-decreasing.*reset\(\)"):
        pol(qs[0][0], np.zeros(3), 0.5)


def test_a_huge_time_jump_is_refused_at_once(skill_and_demos):
    """Issue 25, case 8: a jump from 0 to 1e6 s ran the catch-up loop one dt at a time (more
    than 30 s); now it is refused in O(1) with the bound in the message, and a jump within the
    bound is still caught up step by step."""
    import time

    sk, _, qs, _ = skill_and_demos
    pol = make_policy("3", sk)
    pol(qs[0][0], np.zeros(3), 0.0)
    t0 = time.perf_counter()
    with _within(5.0), pytest.raises(ValueError, match=r"t jumped to 1000000\.0 s.*1000 steps"):
        pol(qs[0][1], np.zeros(3), 1e6)
    assert time.perf_counter() - t0 < 1.0
    n = len(pol.trace_["t"])
    pol(qs[0][1], np.zeros(3), 0.5)  # 50 steps late: caught up
    assert len(pol.trace_["t"]) == n + 50
    # after the motion has ended nothing is filtered: any jump is held at once
    held = make_policy("3", sk, horizon=0.1)
    held(qs[0][0], np.zeros(3), 0.0)
    held(qs[0][1], np.zeros(3), 0.2)
    t0 = time.perf_counter()
    with _within(5.0):
        q_cmd, dq_cmd, k = held(qs[0][1], np.zeros(3), 1e9)
    assert time.perf_counter() - t0 < 1.0
    assert np.all(dq_cmd == 0) and np.all(np.isfinite(q_cmd)) and np.all(np.isfinite(k))
