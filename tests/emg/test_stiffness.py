"""Tests for hsmmgmr.emg.stiffness (eqs. 5, 7-10, 23 of the main paper)."""

from __future__ import annotations

import numpy as np
import pytest

from hsmmgmr.emg.stiffness import cocontraction_index, stiffness_factor


def _p_loop(eb, et, w):
    """Eq. (8) written as the explicit double loop, zero before the recording starts."""
    out = np.zeros(len(eb))
    for t in range(len(eb)):
        acc = 0.0
        for k in range(1, w):
            if t - k >= 0:
                acc += eb[t - k] + et[t - k]
        out[t] = acc / w
    return out


@pytest.mark.parametrize("w", [2, 5, 40])
def test_cocontraction_matches_explicit_loop(w):
    rng = np.random.default_rng(1)
    eb, et = rng.random(137), rng.random(137)
    np.testing.assert_allclose(
        cocontraction_index(eb, et, window=w), _p_loop(eb, et, w), rtol=0, atol=1e-12
    )


def test_cocontraction_is_causal_and_steady_state():
    eb = np.full(100, 0.3)
    et = np.full(100, 0.2)
    p = cocontraction_index(eb, et, window=40)
    assert p[0] == 0.0
    np.testing.assert_allclose(p[39:], 0.5 * 39 / 40, rtol=0, atol=1e-12)
    # a change at sample t only affects p from t+1 on
    eb2 = eb.copy()
    eb2[60] = 5.0
    p2 = cocontraction_index(eb2, et, window=40)
    np.testing.assert_array_equal(p2[:61], p[:61])
    assert p2[61] > p[61]


def test_cocontraction_rejects_bad_input():
    with pytest.raises(ValueError, match="e_antagonist"):
        cocontraction_index(np.ones(5), np.array([1.0, np.nan, 1, 1, 1]))
    with pytest.raises(ValueError, match="same length"):
        cocontraction_index(np.ones(5), np.ones(4))
    with pytest.raises(ValueError, match="window"):
        cocontraction_index(np.ones(5), np.ones(5), window=1)


def test_stiffness_factor_limits_and_form():
    g1, g2 = 3.0, 2.5
    assert stiffness_factor(0.0, g1, g2) == pytest.approx(1.0)
    assert stiffness_factor(1e6, g1, g2) == pytest.approx(1.0 + g1)
    p = np.linspace(0, 4, 50)
    ref = 1 + g1 * (1 - np.exp(-g2 * p)) / (1 + np.exp(-g2 * p))
    np.testing.assert_allclose(stiffness_factor(p, g1, g2), ref, rtol=1e-14)
    assert np.all(np.diff(stiffness_factor(p, g1, g2)) > 0)
    # slope at 0: g1 g2 / 2 (finite difference)
    h = 1e-6
    assert (stiffness_factor(h, g1, g2) - 1.0) / h == pytest.approx(g1 * g2 / 2, rel=1e-5)
    with pytest.raises(ValueError, match="gamma2"):
        stiffness_factor(p, g1, 0.0)
    with pytest.raises(ValueError, match="p has"):
        stiffness_factor([0.0, np.inf], g1, g2)


# ----------------------------------------------------------------------------------------------
# human arm model, eqs. (5), (7), (23), (10)
# ----------------------------------------------------------------------------------------------
from pathlib import Path  # noqa: E402

from hsmmgmr.emg.stiffness import (  # noqa: E402
    PRESETS,
    HumanArm,
    StiffnessLimits,
    StiffnessMapper,
    cartesian_stiffness,
    clamp_stiffness,
    human_arm_jacobian,
    human_joint_stiffness,
    robot_joint_stiffness,
)

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "emg"


def _wrist(q, l1, l2):
    """Forward kinematics of the 3-DoF arm, written independently of the Jacobian."""
    t1, t2, t3 = q
    u1 = np.array([np.sin(t1) * np.cos(t2), np.sin(t1) * np.sin(t2), -np.cos(t1)])
    u2 = np.array([np.sin(t1 + t3) * np.cos(t2), np.sin(t1 + t3) * np.sin(t2), -np.cos(t1 + t3)])
    return l1 * u1 + l2 * u2


def test_human_arm_jacobian_matches_finite_differences():
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform([0.2, -0.8, 0.3], [1.5, 0.8, 2.0])
        jac = human_arm_jacobian(q, 0.33, 0.26)
        h = 1e-6
        fd = np.stack(
            [
                (_wrist(q + h * e, 0.33, 0.26) - _wrist(q - h * e, 0.33, 0.26)) / (2 * h)
                for e in np.eye(3)
            ],
            axis=1,
        )
        np.testing.assert_allclose(jac, fd, atol=1e-8)


def test_two_link_cartesian_stiffness_by_hand():
    # Posture theta1 = 90 deg (upper arm forward), theta3 = 90 deg (forearm up), theta2 = 0:
    # in the x-z plane J = [[-L2, -L2], [L1, 0]], J^-1 rows [0, 1/L1] and [-1/L2, -1/L1], so
    # K_c = k1 [[0, 0], [0, 1/L1^2]] + k3 [[1/L2^2, 1/(L1 L2)], [1/(L1 L2), 1/L1^2]],
    # and the lateral (y) stiffness is k2 / r^2 with r = L1.
    l1, l2, k1, k2, k3 = 0.3, 0.25, 12.0, 7.0, 4.0
    jac = human_arm_jacobian([np.pi / 2, 0.0, np.pi / 2], l1, l2)
    kc = cartesian_stiffness(np.diag([k1, k2, k3]), jac)
    xx = k3 / l2**2
    xz = k3 / (l1 * l2)
    zz = k1 / l1**2 + k3 / l1**2
    expected = np.array([[xx, 0, xz], [0, k2 / l1**2, 0], [xz, 0, zz]])
    np.testing.assert_allclose(kc, expected, rtol=1e-12, atol=1e-9)


def test_cartesian_stiffness_round_trip_and_batch():
    arm = HumanArm()
    kj = human_joint_stiffness(np.array([1.0, 2.5]), arm.k_joint_min)
    assert kj.shape == (2, 3, 3)
    np.testing.assert_allclose(kj[1], 2.5 * np.diag(arm.k_joint_min))
    kc = cartesian_stiffness(kj, arm.jacobian())
    jac = arm.jacobian()
    # J^T K_c J = K_J for a square non-singular Jacobian (force/torque duality)
    np.testing.assert_allclose(jac.T @ kc[1] @ jac, kj[1], atol=1e-9)
    assert np.all(np.linalg.eigvalsh(kc[0]) > 0)
    # Winter's segment lengths
    assert arm.upper_arm_length == pytest.approx(0.186 * 1.75)
    assert arm.forearm_length == pytest.approx(0.146 * 1.75)


def test_human_arm_rejects_singular_posture():
    with pytest.raises(ValueError, match="singular"):
        HumanArm(posture=(0.5, 0.0, 0.0))


def test_robot_joint_stiffness_matches_loop():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(4, 3, 3))
    kr = a @ np.swapaxes(a, 1, 2)
    jac = rng.normal(size=(4, 6, 7))
    k = robot_joint_stiffness(kr, jac)
    for t in range(4):
        full = jac[t, :3].T @ kr[t] @ jac[t, :3]
        np.testing.assert_allclose(k[t], np.diag(full), rtol=1e-12)
    assert np.all(k >= 0)


def test_presets_are_the_papers_values():
    np.testing.assert_array_equal(PRESETS["button"].k_max, [80, 80, 80, 60, 30, 20, 10])
    np.testing.assert_array_equal(PRESETS["box"].k_max, [100, 90, 80, 60, 30, 20, 10])
    for name in ("button", "box"):
        np.testing.assert_array_equal(PRESETS[name].k_min, [10, 10, 10, 10, 1, 1, 0.5])
    with pytest.raises(ValueError):
        PRESETS["button"].k_max[0] = 1.0  # read-only


def test_clamp():
    lim = StiffnessLimits(k_min=np.array([1.0, 2.0]), k_max=np.array([5.0, 4.0]))
    k = clamp_stiffness(np.array([[0.0, 3.0], [9.0, -1.0], [2.0, 4.5]]), lim)
    np.testing.assert_array_equal(k, [[1.0, 3.0], [5.0, 2.0], [2.0, 4.0]])
    with pytest.raises(ValueError):
        StiffnessLimits(k_min=np.array([3.0]), k_max=np.array([2.0]))


# ----------------------------------------------------------------------------------------------
# real Panda Jacobian (Pinocchio)
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def panda():
    pin = pytest.importorskip("pinocchio")
    erd = pytest.importorskip("example_robot_data")
    robot = erd.load("panda")
    model = robot.model
    data = model.createData()
    fid = model.getFrameId("panda_hand_tcp")

    def jacobian(q7):
        q = np.concatenate([q7, np.zeros(model.nq - 7)])
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        return pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:, :7].copy()

    return jacobian


Q_TASK = np.array([0.3, 0.5, 0.0, -1.5, 0.0, 2.0, 0.785])


def test_panda_stiffness_monotone_in_p_and_within_limits(panda):
    mapper = StiffnessMapper(preset="button")
    p = np.linspace(0.0, 2.0, 41)
    jac = np.repeat(panda(Q_TASK)[None], p.size, axis=0)  # (T, 6, 7)
    k = mapper.from_cocontraction(p, jac)
    assert k.shape == (41, 7)
    assert np.all(np.diff(k, axis=0) >= -1e-12)
    lim = PRESETS["button"]
    assert np.all(k >= lim.k_min) and np.all(k <= lim.k_max)
    # the task preset: at rest the shoulder and elbow joints sit above k_min (the rule puts
    # them >= 1.25 k_min on the task's free-motion postures), and strong co-contraction
    # stiffens them (c(2) = 1 + gamma1 tanh(3) = 3.3)
    assert np.all(k[0, :4] > 1.2 * lim.k_min[:4])
    assert np.all(k[-1, :3] > 2.5 * k[0, :3])
    # unclamped value equals the chain written out, isotropic normalisation:
    # gamma hand_scale c(p) |J_i|^2
    jr = panda(Q_TASK)[:3]
    c = 1 + mapper.gamma1 * (1 - np.exp(-mapper.gamma2 * 0.1)) / (1 + np.exp(-mapper.gamma2 * 0.1))
    raw = 15.0 * lim.hand_scale * c * np.sum(jr**2, axis=0)
    ref = np.clip(raw, lim.k_min, lim.k_max)
    np.testing.assert_allclose(mapper.from_cocontraction([0.1], jr[None]), ref[None], rtol=1e-12)


def test_human_shape_mapping_kept_for_explicit_limits(panda):
    """Limits without mapping constants give the mapping before the task presets: the human
    ellipsoid normalised by tr(K_c(0)) / 3, gamma1 = 19, gamma2 = 3; explicit arguments win."""
    lim = StiffnessLimits(k_min=PRESETS["button"].k_min, k_max=PRESETS["button"].k_max)
    mapper = StiffnessMapper(preset=lim)
    assert (mapper.gamma1, mapper.gamma2, mapper.hand_shape, mapper.hand_scale) == (
        19.0,
        3.0,
        "human",
        1.0,
    )
    jr = panda(Q_TASK)[:3]
    kc0 = HumanArm().cartesian_stiffness(1.0)
    kbar = kc0 / (np.trace(kc0) / 3.0)
    c = 1 + 19.0 * np.tanh(0.5 * 3.0 * 0.1)
    ref = np.clip(15.0 * c * np.diag(jr.T @ kbar @ jr), lim.k_min, lim.k_max)
    np.testing.assert_allclose(mapper.from_cocontraction([0.1], jr[None])[0], ref, rtol=1e-12)
    # at rest the old mapping is below k_min on every joint at this posture (the problem the
    # task presets fix)
    np.testing.assert_allclose(mapper.from_cocontraction([0.0], jr[None])[0], lim.k_min)
    # explicit constants override the preset's; the same shape on a task preset
    m2 = StiffnessMapper(preset="button", gamma1=19.0, hand_shape="human", hand_scale=1.0)
    np.testing.assert_allclose(m2.from_cocontraction([0.1], jr[None])[0], ref, rtol=1e-12)
    m3 = StiffnessMapper(preset="box", gamma=30.0)
    m4 = StiffnessMapper(preset="box", hand_scale=2 * PRESETS["box"].hand_scale)
    np.testing.assert_allclose(m3.k_hand_unit_ * m3.gamma, m4.k_hand_unit_ * m4.gamma)
    with pytest.raises(ValueError, match="hand_shape"):
        StiffnessMapper(hand_shape="round")
    with pytest.raises(ValueError, match="hand_scale"):
        StiffnessLimits(k_min=lim.k_min, k_max=lim.k_max, hand_scale=0.0)


def test_task_presets_carry_the_rule_constants():
    for name in ("button", "box"):
        lim = PRESETS[name]
        assert lim.hand_shape == "isotropic" and lim.gamma2 == 3.0
        m = StiffnessMapper(preset=name)
        assert (m.gamma, m.gamma1, m.hand_scale) == (15.0, lim.gamma1, lim.hand_scale)
        np.testing.assert_allclose(m.k_hand_unit_, lim.hand_scale * np.eye(3))


def test_from_cocontraction_validates(panda):
    mapper = StiffnessMapper()
    jac = np.repeat(panda(Q_TASK)[None], 3, axis=0)
    with pytest.raises(ValueError, match="T = len"):
        mapper.from_cocontraction(np.zeros(4), jac)
    with pytest.raises(ValueError, match="p must be >= 0"):
        mapper.from_cocontraction(np.array([0.0, -0.1, 0.0]), jac)
    with pytest.raises(ValueError, match="preset"):
        StiffnessMapper(preset="door")


# ----------------------------------------------------------------------------------------------
# real UCI biceps/triceps recordings (1 kHz, columns 1-2 = right biceps, right triceps)
# ----------------------------------------------------------------------------------------------
FS_UCI = 1000.0


def _uci(name):
    path = next((DATA / "uci_emg_physical_action" / "sub01").glob(f"*/{name}.txt"))
    return np.loadtxt(path)[:, :2]


@pytest.mark.skipif(not DATA.exists(), reason="../shared/data not available")
def test_uci_stiffness_during_actions_above_standing(panda):
    from hsmmgmr.emg.calibration import Calibration

    actions = ["Pulling", "Pushing", "Elbowing"]
    raw = {n: _uci(n) for n in ["Standing", *actions]}
    skip = int(2 * FS_UCI)  # drop the filters' start-up transient (2 s)
    # rest = Standing; "MVC" = 99th percentile of the strongest actions (no MVC trial in UCI)
    cal = Calibration.from_recordings(
        raw["Standing"],
        [raw[n] for n in actions],
        FS_UCI,
        kind="paper",
        settle_s=2.0,
        percentile=99.0,
    )
    # W = 200 samples at 1 kHz is the paper's 0.2 s window (W = 40 at 200 Hz)
    mapper = StiffnessMapper(preset="button", window=200)
    out = {}
    for n, x in raw.items():
        t = np.arange(x.shape[0]) / FS_UCI
        tq = np.arange(skip / FS_UCI, t[-1], 0.01)  # robot joint stream at 100 Hz
        q = np.repeat(Q_TASK[None], tq.size, axis=0)
        p = mapper.cocontraction_from_emg(x, t, calibration=cal)[skip:]
        k = mapper.from_emg(x, t, q, tq, panda, calibration=cal)
        out[n] = (p, k)
    # a (rest, mvc) tuple gives the same index as the Calibration object
    t = np.arange(raw["Pulling"].shape[0]) / FS_UCI
    np.testing.assert_allclose(
        mapper.cocontraction_from_emg(raw["Pulling"], t, calibration=(cal.baseline, cal.mvc)),
        mapper.cocontraction_from_emg(raw["Pulling"], t, calibration=cal),
        atol=1e-12,
    )
    with pytest.raises(ValueError, match="envelope kind"):
        StiffnessMapper(envelope_kind="rectify_lowpass", window=200).cocontraction_from_emg(
            raw["Pulling"], t, calibration=cal
        )
    p_rest_95 = np.percentile(out["Standing"][0], 95)
    k_rest = out["Standing"][1][:, 0].mean()
    for n in actions:
        p, k = out[n]
        assert np.median(p) > 20 * max(p_rest_95, 1e-3), n
        assert k[:, 0].mean() > 2 * k_rest, n  # c(p) of the task preset tops out at 3.4
    # standing: the index stays near the rest level, so joint 1 stays near its rest stiffness
    k_relaxed = mapper.from_cocontraction([0.0], panda(Q_TASK)[None])[0, 0]
    assert k_rest < 1.5 * k_relaxed


def test_from_emg_validates_inputs(panda):
    mapper = StiffnessMapper()
    t = np.arange(400) / 200.0
    emg = np.random.default_rng(0).normal(size=(400, 2))
    q = np.zeros((10, 7))
    tq = np.linspace(0, 1.9, 10)
    with pytest.raises(ValueError, match="emg must be"):
        mapper.from_emg(emg[:, :1], t, q, tq, panda)
    bad_t = t.copy()
    bad_t[50] = bad_t[49]
    with pytest.raises(ValueError, match="emg_time must be strictly increasing; row 50"):
        mapper.from_emg(emg, bad_t, q, tq, panda)
    bad = emg.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="row 7, column 1"):
        mapper.from_emg(bad, t, q, tq, panda)
    with pytest.raises(ValueError, match="outside the EMG span"):
        mapper.from_emg(emg, t, q, tq + 5.0, panda)
    with pytest.raises(ValueError, match="q must be"):
        mapper.from_emg(emg, t, q[:, :, None], tq, panda)
    k = mapper.from_emg(emg, t, q, tq, panda)
    assert k.shape == (10, 7) and np.all(np.isfinite(k))


# ----------------------------------------------------------------------------------------------
# streaming
# ----------------------------------------------------------------------------------------------
def test_cocontraction_stream_equals_batch_for_any_chunking():
    from hsmmgmr.emg.stiffness import CocontractionStream

    rng = np.random.default_rng(7)
    eb, et = rng.random(1000), rng.random(1000)
    ref = cocontraction_index(eb, et, window=40)
    stream = CocontractionStream(40)
    cuts = np.sort(rng.choice(np.arange(1, 1000), size=30, replace=False))
    parts = [
        stream.process(a, b) for a, b in zip(np.split(eb, cuts), np.split(et, cuts), strict=True)
    ]
    np.testing.assert_allclose(np.concatenate(parts), ref, rtol=0, atol=1e-12)
    # chunks shorter than the window and of length 0 work too
    stream.reset()
    out = [stream.process(eb[i : i + 3], et[i : i + 3]) for i in range(0, 1000, 3)]
    np.testing.assert_allclose(np.concatenate(out), ref, rtol=0, atol=1e-12)
    assert stream.process(np.empty(0), np.empty(0)).shape == (0,)


def test_cocontraction_stream_of_several_pairs_equals_batch_per_pair():
    from hsmmgmr.emg.stiffness import CocontractionStream

    rng = np.random.default_rng(8)
    eb, et = rng.random((800, 4)), rng.random((800, 4))
    ref = np.column_stack([cocontraction_index(eb[:, j], et[:, j], window=40) for j in range(4)])
    stream = CocontractionStream(40)
    cuts = np.sort(rng.choice(np.arange(1, 800), size=25, replace=False))
    parts = [
        stream.process(a, b) for a, b in zip(np.split(eb, cuts), np.split(et, cuts), strict=True)
    ]
    np.testing.assert_allclose(np.vstack(parts), ref, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="reset"):
        stream.process(eb[:5, :2], et[:5, :2])
    with pytest.raises(ValueError, match="row 2"):
        bad = eb[:5].copy()
        bad[2, 1] = np.nan
        CocontractionStream(40).process(bad, et[:5])


@pytest.mark.skipif(not DATA.exists(), reason="../shared/data not available")
def test_stiffness_stream_equals_batch_on_uci(panda):
    from hsmmgmr.emg.calibration import Calibration

    rest, act = _uci("Standing"), _uci("Pushing")
    cal = Calibration.from_recordings(rest, [act], FS_UCI, kind="paper", settle_s=2.0)
    mapper = StiffnessMapper(window=200)
    t = np.arange(act.shape[0]) / FS_UCI
    ref = mapper.cocontraction_from_emg(act, t, calibration=cal)
    stream = mapper.stream(FS_UCI, cal)
    p = np.concatenate([stream.process(act[i : i + 10]) for i in range(0, act.shape[0], 10)])
    np.testing.assert_allclose(p, ref, rtol=0, atol=1e-9)
    jac = panda(Q_TASK)
    np.testing.assert_allclose(
        stream.stiffness(jac), mapper.from_cocontraction(ref[-1:], jac[None])[0], atol=1e-9
    )
    with pytest.raises(ValueError, match="needs a calibration"):
        mapper.stream(FS_UCI, None)


def test_mapper_fast_path_equals_the_composition_of_eqs_9_5_23_10():
    from hsmmgmr.emg.stiffness import (
        StiffnessMapper,
        clamp_stiffness,
        robot_joint_stiffness,
    )

    rng = np.random.default_rng(11)
    for preset in ("button", "box"):
        m = StiffnessMapper(preset=preset)
        jac = rng.normal(size=(40, 6, 7)) * 0.4
        p = rng.random(40) * 2.0
        ref = clamp_stiffness(robot_joint_stiffness(m.robot_endpoint_stiffness(p), jac), m.limits_)
        np.testing.assert_allclose(m.from_cocontraction(p, jac), ref, rtol=1e-13, atol=1e-12)


def test_joint_stiffness_at_one_tick_equals_the_batch_mapping():
    from hsmmgmr.emg.stiffness import StiffnessMapper

    rng = np.random.default_rng(12)
    m = StiffnessMapper(preset="box")
    for _ in range(20):
        jac = rng.normal(size=(6, 7)) * 0.4
        p = float(rng.random() * 2.0)
        np.testing.assert_allclose(
            m.joint_stiffness_at(p, jac), m.from_cocontraction([p], jac[None])[0], rtol=1e-14
        )
        np.testing.assert_allclose(
            m.joint_stiffness_at(p, jac[:3]), m.joint_stiffness_at(p, jac), rtol=0, atol=0
        )
    with pytest.raises(ValueError, match="p must be"):
        m.joint_stiffness_at(-0.1, jac)
    with pytest.raises(ValueError, match="p must be"):
        m.joint_stiffness_at(float("nan"), jac)
    bad = jac.copy()
    bad[1, 3] = np.inf
    with pytest.raises(ValueError, match="finite"):
        m.joint_stiffness_at(0.2, bad)
    with pytest.raises(ValueError, match="jacobian must be"):
        m.joint_stiffness_at(0.2, jac[:, :5])


def test_one_tick_and_batch_give_the_same_stiffness_bit_for_bit():
    """Eqs. (9), (23), (10) have one implementation each: the per-tick path is the batch one."""
    from hsmmgmr.emg.stiffness import StiffnessMapper

    rng = np.random.default_rng(13)
    hit_min = hit_max = False
    for kw in (
        {"preset": "button"},
        {"preset": "box", "hand_shape": "human"},
        {"normalize": False},
    ):
        m = StiffnessMapper(**kw)
        jac = rng.normal(size=(60, 6, 7)) * 0.4
        p = np.concatenate([rng.random(50) * 2.0, [0.0, 1e-9, 5.0, 40.0], rng.random(6) * 0.1])
        batch = m.from_cocontraction(p, jac)
        ticks = [m.joint_stiffness_at(float(pi), ji) for pi, ji in zip(p, jac, strict=True)]
        np.testing.assert_array_equal(np.stack(ticks), batch)
        hit_min |= bool(np.any(batch == m.limits_.k_min))
        hit_max |= bool(np.any(batch == m.limits_.k_max))
    assert hit_min and hit_max  # both sides of the clamp of eq. (10) were exercised


def test_cocontraction_batch_equals_one_chunk_stream_bit_for_bit():
    from hsmmgmr.emg.stiffness import CocontractionStream

    rng = np.random.default_rng(14)
    eb, et = rng.random(777) * 3.0, rng.random(777)
    for w in (2, 3, 40, 800):
        np.testing.assert_array_equal(
            CocontractionStream(w).process(eb, et), cocontraction_index(eb, et, window=w)
        )


class _Levels:
    """A calibration that is not a ``Calibration``: fixed rest and MVC levels."""

    def __init__(self, rest, mvc, envelope_kind="paper", fs=None):
        self.rest, self.mvc = np.asarray(rest, float), np.asarray(mvc, float)
        self.envelope_kind, self.fs = envelope_kind, fs

    def apply(self, envelope):
        return (np.asarray(envelope) - self.rest) / (self.mvc - self.rest)


def test_calibration_argument_is_typed_by_the_protocol():
    from hsmmgmr.emg.calibration import Calibration, EnvelopeCalibration

    rng = np.random.default_rng(15)
    emg = rng.normal(size=(2000, 2)) * np.linspace(0.2, 2.0, 2000)[:, None]
    t = np.arange(2000) / 200.0
    rest, mvc = np.array([0.05, 0.04]), np.array([1.5, 1.2])
    cal = Calibration(baseline=rest, mvc=mvc, envelope_kind="paper", fs=200.0)
    assert isinstance(cal, EnvelopeCalibration) and isinstance(
        _Levels(rest, mvc), EnvelopeCalibration
    )
    m = StiffnessMapper()
    # Calibration clips below rest at 0 and so does the mapper after any calibration: the same p
    ref = m.cocontraction_from_emg(emg, t, cal)
    np.testing.assert_allclose(
        m.cocontraction_from_emg(emg, t, _Levels(rest, mvc, fs=200.0)), ref, rtol=1e-15
    )
    np.testing.assert_allclose(m.cocontraction_from_emg(emg, t, (rest, mvc)), ref, rtol=1e-15)
    with pytest.raises(ValueError, match="envelope kind"):
        m.cocontraction_from_emg(emg, t, _Levels(rest, mvc, envelope_kind="rectify_lowpass"))
    with pytest.raises(ValueError, match="recorded at 100"):
        m.cocontraction_from_emg(emg, t, _Levels(rest, mvc, fs=100.0))

    class OnlyApply:
        def apply(self, envelope):
            return envelope

    with pytest.raises(ValueError, match="calibration must be None, a Calibration"):
        m.cocontraction_from_emg(emg, t, OnlyApply())
