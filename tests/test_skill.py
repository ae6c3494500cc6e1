"""hsmmgmr.skill: resampling, the command reference, training, persistence, sEMG stiffness."""

import numpy as np
import pytest

from hsmmgmr.skill import Skill, equilibrium_reference, resample_uniform


def test_resample_uniform_is_exact_for_linear_signals():
    t = np.array([0.0, 0.013, 0.02, 0.041, 0.05, 0.07])
    y = np.column_stack([2.0 * t + 1.0, -t])
    t_u, y_u = resample_uniform(t, y, 0.01)
    np.testing.assert_allclose(t_u, np.arange(8) * 0.01, atol=1e-15)
    np.testing.assert_allclose(y_u, np.column_stack([2.0 * t_u + 1.0, -t_u]), atol=1e-14)
    with pytest.raises(ValueError, match="increasing"):
        resample_uniform(t[::-1], y, 0.01)


def test_static_equilibrium_closed_form():
    rng = np.random.default_rng(0)
    T, J = 5, 4
    q = rng.normal(size=(T, J))
    k = rng.uniform(5, 50, size=(T, J))
    f = rng.normal(size=(T, 3))
    f[0] = 0.0
    Jac = rng.normal(size=(6, J))
    ref = equilibrium_reference(np.arange(T) * 0.01, q, np.zeros_like(q), k, f, lambda _: Jac)
    np.testing.assert_allclose(ref, q + (f @ Jac[:3]) / k, rtol=1e-12)
    assert np.array_equal(ref[0], q[0])
    with pytest.raises(ValueError, match="stiffness"):
        equilibrium_reference(np.arange(T) * 0.01, q, q, -k, f, lambda _: Jac)


def test_dynamic_equilibrium_recovers_the_command_of_a_simulated_press():
    """Simulate the Panda pressing the button under a known, moving command; reconstruct the
    command from the logged q, dq, k and contact force alone (independent of the controller
    code: only M(q), J(q) and the damping design enter)."""
    from hsmmgmr.robots.panda import Panda
    from hsmmgmr.robots.rollout import rollout
    from hsmmgmr.robots.scenes import ButtonTask

    panda = Panda()
    task = ButtonTask()
    q0 = np.asarray(task.q_start)
    x0, R0 = panda.fk(q0)
    below = np.array([task.button_pos[0], task.button_pos[1], task.button_pos[2] - 0.01])
    res = panda.ik(below, q0, R0)
    q_goal = np.asarray(getattr(res, "q", res))
    k = np.array([40.0, 40.0, 40.0, 30.0, 10.0, 8.0, 4.0])

    def policy(q, dq, t):
        s = min(t / 2.0, 1.0)
        w = 10 * s**3 - 15 * s**4 + 6 * s**5
        dw = (30 * s**2 - 60 * s**3 + 30 * s**4) / 2.0 if t < 2.0 else 0.0
        return q0 + w * (q_goal - q0), dw * (q_goal - q0), k

    log = rollout(task, policy, duration=3.0, q0=q0)
    assert np.max(log.force_norm) > 2.0  # it is in contact: the force term matters
    ref = equilibrium_reference(
        log.time, log.q, log.dq, log.k, log.contact_force, panda.jacobian, panda.mass_matrix
    )
    static = equilibrium_reference(
        log.time, log.q, log.dq, log.k, log.contact_force, panda.jacobian
    )
    contact = log.force_norm > 0.5
    assert contact.any() and (~contact).any()
    for phase in (contact, ~contact):
        err = np.abs(ref - log.q_cmd)[phase].max()
        lag = np.abs(log.q - log.q_cmd)[phase].max()
        err_static = np.abs(static - log.q_cmd)[phase].max()
        # The measured angles are off the command by the lag and the press; the reconstruction
        # is off by what it cannot see (100 Hz finite differences of dq, contact moments):
        # measured here 3 % of the lag in free motion, 7 % in contact; asserted: 5x better
        # than the measured angles and better than the static equilibrium.
        assert lag > 0.005
        assert err < 0.2 * lag
        assert err < err_static


def _toy_demos(n=3, T=120, J=2, seed=0):
    rng = np.random.default_rng(seed)
    times, qs, ks = [], [], []
    for m in range(n):
        Tm = T + 7 * m
        t = np.arange(Tm) * 0.01
        s = t / t[-1]
        q = np.column_stack([np.sin(np.pi * s) + 0.01 * m, s**2])[:, :J]
        q = q + 0.002 * rng.normal(size=q.shape)
        k = 10 + 20 * np.column_stack([s, 1 - s])[:, :J]
        times.append(t)
        qs.append(q)
        ks.append(k)
    return times, qs, ks


def test_fit_save_load_roundtrip(tmp_path):
    times, qs, ks = _toy_demos()
    sk = Skill(n_states_motion=3, n_states_stiffness=4, n_iter=5).fit_arrays(times, qs, ks)
    assert sk.dt_ == pytest.approx(0.01)
    assert sk.reference_ == "measured"
    np.testing.assert_allclose(sk.k_min_, np.min(np.vstack(ks), axis=0))
    p = sk.save(tmp_path / "m.npz")
    back = Skill.load(p)
    for a, b in (
        (sk.motion_model_, back.motion_model_),
        (sk.stiffness_model_, back.stiffness_model_),
    ):
        for f in ("init", "trans", "dur_mean", "dur_var", "means", "covs"):
            np.testing.assert_array_equal(getattr(a.params_, f), getattr(b.params_, f))
        assert a.max_duration_ == b.max_duration_
    np.testing.assert_allclose(back.regress_stiffness(qs[0]), sk.regress_stiffness(qs[0]))
    assert back.n_states_stiffness == 4 and back.reg_covar == sk.reg_covar


def test_load_rejects_foreign_files(tmp_path):
    bad = tmp_path / "x.npz"
    np.savez(bad, a=np.zeros(3))
    with pytest.raises(ValueError, match="not a saved hsmmgmr skill"):
        Skill.load(bad)
    (tmp_path / "t.npz").write_text("hello")
    with pytest.raises(ValueError, match="not a readable"):
        Skill.load(tmp_path / "t.npz")
    with pytest.raises(FileNotFoundError):
        Skill.load(tmp_path / "missing.npz")


def test_fit_input_errors():
    times, qs, ks = _toy_demos(T=40)
    with pytest.raises(ValueError, match="states"):
        Skill(n_states_motion=60, n_states_stiffness=3).fit_arrays(times, qs, ks)
    ks_bad = [k.copy() for k in ks]
    ks_bad[1][5, 0] = np.nan
    with pytest.raises(ValueError, match="demo 1: stiffness has a non-finite value at row 5"):
        Skill(3, 3).fit_arrays(times, qs, ks_bad)
    with pytest.raises(ValueError, match="shape|must be"):
        Skill(3, 3).fit_arrays(times, qs, [k[:, :1] for k in ks])


def test_a_stiffness_that_is_not_positive_is_refused():
    """Issue 25, case 3 through the Python API: all demos at k = -10 made the policy command
    k = -10, one demo at -5 among good ones dragged the learned stiffness down."""
    from hsmmgmr.data import CSVFormatError, Demonstration

    times, qs, ks = _toy_demos(T=40)
    ks_bad = [k.copy() for k in ks]
    ks_bad[1][:, 0] = -5.0
    with pytest.raises(CSVFormatError, match=r"demo 1, column 'k1': stiffness -5.0 Nm/rad at"):
        Skill(3, 3).fit_arrays(times, qs, ks_bad)
    demos = [
        Demonstration(time=t, q=q, k=np.full_like(q, -10.0), path=f"d{m}.csv")
        for m, (t, q) in enumerate(zip(times, qs, strict=True))
    ]
    with pytest.raises(CSVFormatError, match=r"d0\.csv, column 'k1': stiffness -10.0"):
        Skill(3, 3).fit(demos)
    # stiffness arrays given to fit (e.g. from the EMG) are checked alike
    zero = np.column_stack([ks[1][:, 0], 0.0 * ks[1][:, 1]])
    with pytest.raises(CSVFormatError, match=r"d1\.csv, column 'k2': stiffness 0.0"):
        Skill(3, 3).fit(demos[1:2], stiffness=[zero])


@pytest.fixture(scope="module")
def teacher_files(tmp_path_factory):
    from hsmmgmr.robots.scenes import ButtonTask
    from hsmmgmr.robots.teacher import record_demonstrations

    out = tmp_path_factory.mktemp("teacher")
    demos = record_demonstrations(ButtonTask(), 1, seed=3, out_dir=out, progress=False)
    return out, demos


def test_stiffness_from_emg_matches_the_teachers_robot_stiffness(teacher_files):
    """The teacher commands the robot with the stiffness its sEMG maps to (same calibration
    recordings); re-deriving it from the written CSV files must give the k columns back."""
    from hsmmgmr.data import read_demos
    from hsmmgmr.skill import stiffness_from_emg

    out, _ = teacher_files
    demos = read_demos([out / "demo_00.csv"])
    ks = stiffness_from_emg(
        demos, "button", out / "calibration_rest.csv", out / "calibration_mvc.csv"
    )
    k_range = np.ptp(demos[0].k, axis=0).max()
    assert k_range > 5.0  # the profile is not constant
    assert np.sqrt(np.mean((ks[0] - demos[0].k) ** 2)) < 0.02 * k_range
    with pytest.raises(ValueError, match="both"):
        stiffness_from_emg(demos, "button", out / "calibration_rest.csv", None)


def test_calibration_is_saved_and_reloaded_with_the_skill(teacher_files, tmp_path):
    """The rest/MVC calibration the stiffness was extracted with travels in skill.npz and,
    reloaded, normalises a new envelope exactly as the original does."""
    from hsmmgmr.data import read_demos
    from hsmmgmr.emg.filters import envelope
    from hsmmgmr.skill import stiffness_from_emg

    out, _ = teacher_files
    demos = read_demos([out / "demo_00.csv"])
    ks, cal = stiffness_from_emg(
        demos,
        "button",
        out / "calibration_rest.csv",
        out / "calibration_mvc.csv",
        return_calibration=True,
    )
    assert cal is not None
    sk = Skill(n_states_motion=3, n_states_stiffness=3, n_iter=3)
    sk.fit(demos, stiffness=ks, reference="measured", calibration=cal)
    back = Skill.load(sk.save(tmp_path / "skill.npz"))
    np.testing.assert_array_equal(back.calibration_.baseline, cal.baseline)
    np.testing.assert_array_equal(back.calibration_.mvc, cal.mvc)
    e = envelope(demos[0].emg, cal.fs, kind=cal.envelope_kind)
    np.testing.assert_allclose(back.calibration_.apply(e), cal.apply(e), rtol=0, atol=0)
    # without a calibration nothing is stored
    sk2 = Skill(n_states_motion=3, n_states_stiffness=3, n_iter=3)
    sk2.fit(demos, stiffness=ks, reference="measured")
    assert Skill.load(sk2.save(tmp_path / "skill2.npz")).calibration_ is None
    with pytest.raises(ValueError, match="calibration must be"):
        sk2.fit(demos, stiffness=ks, reference="measured", calibration={"baseline": [0, 0]})
