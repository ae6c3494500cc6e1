"""Tests of the simulated teacher (hsmmgmr/robots/teacher.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hsmmgmr.data import read_demo, read_demos, read_emg_recording
from hsmmgmr.robots.teacher import (
    REST_TONE,
    Teacher,
    build_calibration,
    cocontraction_profile,
    contact_distance,
    derive_mapping_constants,
    min_jerk_path,
    minimum_jerk,
    record_calibration,
    record_demonstrations,
    task_cocontraction,
)

N_DEMOS = 3  # per task: enough for variability, small enough for the time budget


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = {}
    for kind in ("button", "box"):
        d = tmp_path_factory.mktemp(kind)
        demos = record_demonstrations(kind, N_DEMOS, seed=7, out_dir=d, progress=False)
        out[kind] = (d, demos)
    return out


@pytest.fixture(scope="module")
def teachers():
    return {kind: Teacher(kind, seed=7) for kind in ("button", "box")}


# --------------------------------------------------------------------------- pure maths


def test_minimum_jerk_closed_form_properties():
    s = np.linspace(0.0, 1.0, 2001)
    y = minimum_jerk(s)
    assert y[0] == 0.0 and y[-1] == 1.0
    # symmetric about the midpoint: y(1 - s) = 1 - y(s)
    np.testing.assert_allclose(y[::-1], 1.0 - y, atol=1e-12)
    # numerical derivatives match v = 30 s^2 (1 - s)^2 and a = 60 s (1 - s) (1 - 2 s), which
    # vanish at both ends (rest to rest); peak velocity 15/8 at s = 1/2
    h = s[1] - s[0]
    v = np.gradient(y, h, edge_order=2)
    a = np.gradient(v, h, edge_order=2)
    np.testing.assert_allclose(v, 30 * s**2 * (1 - s) ** 2, atol=1e-5)
    np.testing.assert_allclose(a[2:-2], (60 * s * (1 - s) * (1 - 2 * s))[2:-2], atol=1e-3)
    assert v.max() == pytest.approx(15.0 / 8.0, rel=1e-5)
    assert np.all(np.diff(y) >= 0)
    np.testing.assert_array_equal(minimum_jerk(np.array([-1.0, 2.0])), [0.0, 1.0])


def test_min_jerk_path_hits_via_points_and_rests_there():
    knots = np.array([0.0, 1.0, 2.5, 3.0])
    pts = np.array([[0.0, 0.0], [1.0, -1.0], [1.0, 2.0], [0.5, 0.5]])
    t = np.linspace(-0.5, 3.5, 4001)
    x = min_jerk_path(t, knots, pts)
    for tk, pk in zip(knots, pts, strict=True):
        np.testing.assert_allclose(x[np.argmin(np.abs(t - tk))], pk, atol=1e-6)
    np.testing.assert_array_equal(x[t < 0], np.repeat(pts[:1], np.sum(t < 0), axis=0))
    np.testing.assert_array_equal(x[t > 3], np.repeat(pts[-1:], np.sum(t > 3), axis=0))
    # a sweep leaves the via-points in place but bends the segment in between
    sweeps = np.zeros((3, 2))
    sweeps[0] = [0.0, 0.3]
    xs = min_jerk_path(t, knots, pts, sweeps)
    mid = np.argmin(np.abs(t - 0.5))
    assert xs[mid, 1] - x[mid, 1] == pytest.approx(0.3, abs=1e-9)
    np.testing.assert_allclose(xs[np.argmin(np.abs(t - 1.0))], pts[1], atol=1e-6)


def test_cocontraction_profile_shape():
    t = np.linspace(0, 5, 501)
    b = cocontraction_profile(t, 1.0, 0.5, 3.0, 0.5)
    assert np.all((b >= 0) & (b <= 1))
    assert np.all(b[t <= 1.0] == 0) and np.all(b[(t >= 1.5) & (t <= 3.0)] == 1)
    assert np.all(b[t >= 3.5] == 0)


# --------------------------------------------------------------------------- recordings


@pytest.mark.parametrize("kind", ["button", "box"])
def test_every_demonstration_succeeds(recorded, kind):
    """Success is checked from the recorded object motion, not from the scene's event flag."""
    from hsmmgmr.robots.scenes import BoxTask, ButtonTask

    _, demos = recorded[kind]
    assert len(demos) == N_DEMOS
    for d in demos:
        assert d.metadata["success"] == "true"
        if kind == "button":
            task = ButtonTask()
            depth = task.button_pos[2] - d.extra["object_z"]
            assert depth.max() >= task.trigger_depth
            # the button is released at the end (the teacher retreats)
            assert depth[-1] < 0.5 * task.trigger_depth
        else:
            task = BoxTask()
            y_end = d.extra["object_y"][-1]
            assert task.target_y[0] <= y_end <= task.target_y[1]
            assert d.extra["object_y"][0] == pytest.approx(task.box_start[1], abs=1e-3)


@pytest.mark.parametrize("kind", ["button", "box"])
def test_files_round_trip(recorded, kind):
    d, demos = recorded[kind]
    files = sorted(d.glob("demo_*.csv"))
    assert [f.name for f in files] == [f"demo_{i:02d}.csv" for i in range(N_DEMOS)]
    back = read_demos(files)
    for a, b in zip(demos, back, strict=True):
        for name in ("time", "q", "dq", "k", "force", "emg", "emg_time"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert b.emg_columns == ("biceps", "triceps") and b.emg_kind == "raw"
        assert b.n_joints == 7
        assert a.metadata == b.metadata
    # recording rates
    for b in back:
        np.testing.assert_allclose(np.diff(b.time), 0.01, atol=1e-12)
        np.testing.assert_allclose(np.diff(b.emg_time), 0.005, atol=1e-12)
        assert abs(b.emg_time[-1] - b.time[-1]) <= 0.005
    rest = read_emg_recording(d / "calibration_rest.csv")
    mvc = read_emg_recording(d / "calibration_mvc.csv")
    assert rest.metadata["kind"] == "rest" and mvc.metadata["kind"] == "mvc"
    r2, m2 = record_calibration(kind, seed=7)
    assert np.array_equal(rest.emg, r2.emg) and np.array_equal(mvc.emg, m2.emg)


@pytest.mark.parametrize("kind", ["button", "box"])
def test_recorded_stiffness_is_what_the_learner_recomputes(recorded, teachers, kind):
    """Self-consistency: k in the file = StiffnessMapper.from_emg(file's EMG, file's q, calibration
    from the file's calibration recordings), the pipeline a learner runs."""
    from hsmmgmr.emg.stiffness import StiffnessMapper

    d, _ = recorded[kind]
    cal = build_calibration(
        read_emg_recording(d / "calibration_rest.csv"),
        read_emg_recording(d / "calibration_mvc.csv"),
    )
    mapper = StiffnessMapper(preset=kind)
    panda = teachers[kind].panda
    for f in sorted(d.glob("demo_*.csv")):
        demo = read_demo(f)
        k = mapper.from_emg(demo.emg, demo.emg_time, demo.q, demo.time, panda.jacobian, cal)
        np.testing.assert_allclose(k, demo.k, rtol=1e-9, atol=1e-9)
        # and it varies: stiffer around contact than at the start
        assert demo.k[:, :4].max() > 1.5 * demo.k[0, :4].max()


@pytest.mark.parametrize("kind", ["button", "box"])
def test_cocontraction_higher_in_contact_than_in_free_motion(recorded, kind):
    """Co-contraction index from the raw EMG (B1's envelope + B2's eq. 8), in contact vs before."""
    from hsmmgmr.emg.filters import envelope
    from hsmmgmr.emg.stiffness import cocontraction_index

    d, demos = recorded[kind]
    cal = build_calibration(
        read_emg_recording(d / "calibration_rest.csv"),
        read_emg_recording(d / "calibration_mvc.csv"),
    )
    for demo in demos:
        env = cal.apply(envelope(demo.emg, 200.0, kind="paper", causal=True))
        p = cocontraction_index(env[:, 0], env[:, 1], window=40)
        fnorm = np.linalg.norm(demo.force, axis=1)
        in_contact = fnorm > 1.0
        assert in_contact.sum() > 50  # at least 0.5 s of contact
        t_first = demo.time[np.argmax(in_contact)]
        t_last = demo.time[len(in_contact) - 1 - np.argmax(in_contact[::-1])]
        p_contact = np.interp(demo.time[in_contact], demo.emg_time, p)
        free = (demo.emg_time > 0.5) & (demo.emg_time < t_first - 0.8)
        after = demo.emg_time > t_last + 1.0
        assert free.sum() > 40
        assert np.median(p_contact) > 3.0 * np.median(p[free])
        # anticipation: already raised in the 0.1 s before the first contact
        before = (demo.emg_time > t_first - 0.1) & (demo.emg_time <= t_first)
        assert np.median(p[before]) > 3.0 * np.median(p[free])
        if after.sum() > 20:  # relaxed again after the retreat
            assert np.median(p[after]) < 0.5 * np.median(p_contact)


@pytest.mark.parametrize("kind", ["button", "box"])
def test_variability_between_demos_is_nonzero_but_bounded(recorded, kind):
    _, demos = recorded[kind]
    durations = np.array([d.duration for d in demos])
    # timing: differs, within the +-12 % (+-5 % per phase) the teacher draws
    assert np.ptp(durations) > 0.02 * durations.mean()
    assert durations.max() / durations.min() < (1.12 * 1.05) / (0.88 * 0.95) + 1e-9
    q0 = np.array([d.q[0] for d in demos])
    spread = np.ptp(q0, axis=0)
    assert spread.max() > 1e-3 and spread.max() <= 0.06 + 1e-12  # +-0.03 rad per joint
    # the joint trajectories differ beyond the start offset, but stay within a few cm at the tip
    T = min(d.n_samples for d in demos)
    diff = np.abs(demos[0].q[:T] - demos[1].q[:T]).max()
    assert 1e-3 < diff < 0.5
    # peak stiffness and contact force differ from demo to demo
    kpeak = np.array([d.k[:, 1].max() for d in demos])
    fpeak = np.array([np.linalg.norm(d.force, axis=1).max() for d in demos])
    assert np.ptp(kpeak) > 0 and np.ptp(fpeak) > 0
    # the EMG differs (different carrier seeds and activations)
    n = min(d.emg.shape[0] for d in demos)
    assert not np.allclose(demos[0].emg[:n], demos[1].emg[:n])


def test_reproducible_with_the_same_seed(recorded, teachers):
    for kind, teacher in teachers.items():
        again = teacher.record(1)
        ref = recorded[kind][1][1]
        for name in ("time", "q", "dq", "k", "force", "emg", "emg_time"):
            assert np.array_equal(getattr(again, name), getattr(ref, name)), (kind, name)
    other = Teacher("button", seed=8).plan(1)
    same = teachers["button"].plan(1)
    assert not np.array_equal(other.q, same.q)
    assert not np.array_equal(other.emg, same.emg)


def test_input_validation():
    with pytest.raises(ValueError, match="button"):
        Teacher("kettle")
    with pytest.raises(ValueError, match="n_demos"):
        record_demonstrations("button", 0, progress=False)
    with pytest.raises(ValueError, match="multiple"):
        Teacher("button", fs_joint=100.0, fs_emg=250.0)
    with pytest.raises(ValueError, match="time_variation"):
        Teacher("box", time_variation=0.7)


# --------------------------------------------------------------------------- the person's model


def test_task_cocontraction_is_graded_with_distance_only():
    d = np.linspace(0.0, 0.08, 801)
    g = task_cocontraction(d, 0.04)
    assert g[0] == 1.0 and np.all(g[d >= 0.04] == 0.0)
    assert np.all(np.diff(g) <= 0)  # monotone: stiffer the closer the hand
    assert task_cocontraction(np.array([0.02]), 0.04)[0] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="onset_distance"):
        task_cocontraction(d, 0.0)
    # box: the face moves with the pushing tip and stays where it was pushed
    x = np.zeros((5, 3))
    x[:, 1] = [-0.05, 0.0, 0.03, 0.01, -0.02]
    touch = np.array([0.0, -0.003, 0.0])
    np.testing.assert_allclose(contact_distance(x, touch, "box"), [0.05, 0.0, 0.0, 0.02, 0.05])
    xb = np.array([[0.0, 0.0, 0.05], [0.0, 0.0, -0.01], [0.03, 0.04, 0.0]])
    np.testing.assert_allclose(
        contact_distance(xb, np.array([0.0, 0.0, 0.003]), "button"), [0.05, 0.0, 0.05]
    )


@pytest.mark.parametrize("kind", ["button", "box"])
def test_no_cocontraction_change_with_speed(teachers, kind):
    """Free motion: rest tone whatever the speed (the old teacher added up to 6 % MVC with the
    hand's speed); the same path at half the speed gives the same activation per distance."""
    teacher = teachers[kind]
    plan = teacher.plan(0)
    v = teacher.variation(0)
    touch = plan.x_tip[np.argmin(np.abs(plan.time - plan.contact_time))]
    dist = contact_distance(plan.x_tip, touch, kind)
    act = teacher.activation(plan.emg_time, plan.time, dist, v, fluctuate=False)
    d_e = np.interp(plan.emg_time, plan.time, dist)
    far = np.interp(plan.emg_time + 0.5, plan.time, dist) > v.onset_distance
    far &= d_e > v.onset_distance
    assert far.sum() > 100
    np.testing.assert_array_equal(act[far], REST_TONE)
    # with the fluctuations, free-motion activation is uncorrelated with the speed
    speed = np.linalg.norm(np.gradient(plan.x_tip, plan.time, axis=0), axis=1)
    s_e = np.interp(plan.emg_time, plan.time, speed)
    for m in range(2):
        assert abs(np.corrcoef(s_e[far], plan.activation[far, m])[0, 1]) < 0.5
    # the same path at half the speed: the same rest and contact levels
    slow = teacher.activation(2 * plan.emg_time, 2 * plan.time, dist, v, fluctuate=False)
    np.testing.assert_allclose(slow.max(axis=0), act.max(axis=0), rtol=1e-12)
    np.testing.assert_allclose(slow.min(axis=0), act.min(axis=0), rtol=1e-12)


def test_button_stiffness_same_at_the_same_height_on_approach_and_retreat(recorded, teachers):
    """Joint 2 (the pressing joint) at matched tip heights 5-35 mm above the cap on the way
    down and up. Measured (seeds 0, 1, 6 demos each): median |relative difference| 0.08, largest
    0.33 (the slow fluctuations). The old teacher kept joint 2 at K_min there (no grading)."""
    from hsmmgmr.robots.panda import TIP_RADIUS
    from hsmmgmr.robots.scenes import ButtonTask

    top = np.asarray(ButtonTask().button_pos)
    panda = teachers["button"].panda
    diffs, grades = [], []
    for demo in recorded["button"][1]:
        x = np.stack([panda.fk(q)[0] for q in demo.q])
        h = x[:, 2] - (top[2] + TIP_RADIUS)
        above = np.linalg.norm(x[:, :2] - top[:2], axis=1) < 0.01
        touching = np.flatnonzero(np.linalg.norm(demo.force, axis=1) > 1.0)
        idx = np.arange(h.size)
        down = np.flatnonzero(above & (idx < touching[0]))
        up = np.flatnonzero(above & (idx > touching[-1]))
        # graded: stiffer near the cap than 3 cm above it, on the way down and on the way up
        for side in (down, up):
            near, far = (side[np.argmin(np.abs(h[side] - hh))] for hh in (0.005, 0.035))
            grades.append(demo.k[near, 1] / demo.k[far, 1])
        for hh in np.linspace(0.005, 0.035, 7):
            ia, ir = down[np.argmin(np.abs(h[down] - hh))], up[np.argmin(np.abs(h[up] - hh))]
            if abs(h[ia] - hh) < 2e-3 and abs(h[ir] - hh) < 2e-3:  # both pass above the cap
                diffs.append(demo.k[ir, 1] / demo.k[ia, 1] - 1.0)
    assert len(diffs) >= 2 * len(recorded["button"][1])
    diffs = np.abs(diffs)
    print(f"approach/retreat |k2 diff|: median {np.median(diffs):.3f}, max {diffs.max():.3f}")
    print(f"k2(5 mm) / k2(35 mm): {np.round(grades, 2)}")
    assert min(grades) > 1.3
    assert np.median(diffs) < 0.15 and diffs.max() < 0.45


@pytest.mark.parametrize("kind", ["button", "box"])
def test_stiffness_off_the_clamps_and_higher_in_contact(recorded, kind):
    """Joints 1-4: share of samples at K_min or K_max (measured 0.000 for seeds 0, 1);
    contact vs free-motion mean of joint 2 (button, measured 38 vs 18 Nm/rad) / joint 4
    (box, 45-47 vs 28-29 Nm/rad)."""
    from hsmmgmr.emg.stiffness import PRESETS

    lim = PRESETS[kind]
    k = np.concatenate([d.k for d in recorded[kind][1]])
    f = np.concatenate([np.linalg.norm(d.force, axis=1) for d in recorded[kind][1]])
    at_min = np.mean(k[:, :4] <= lim.k_min[:4] + 1e-9, axis=0)
    at_max = np.mean(k[:, :4] >= lim.k_max[:4] - 1e-9, axis=0)
    assert np.all(at_min < 0.05) and np.all(at_max < 0.05), (at_min, at_max)
    j, ratio = (1, 1.8) if kind == "button" else (3, 1.4)
    assert k[f > 1.0, j].mean() > ratio * k[f <= 1.0, j].mean()


@pytest.mark.parametrize("kind", ["button", "box"])
def test_preset_constants_follow_the_rule(kind):
    from hsmmgmr.emg.stiffness import PRESETS

    rule = derive_mapping_constants(kind)
    lim = PRESETS[kind]
    assert lim.hand_scale == pytest.approx(rule["hand_scale"], rel=0.01)
    assert lim.gamma1 == pytest.approx(rule["gamma1"], rel=0.01)
    assert lim.gamma2 == rule["gamma2"] == 3.0
    assert rule["c_task"] > 2.0  # room for the co-contraction between the limits
