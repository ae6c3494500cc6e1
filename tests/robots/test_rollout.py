"""Rollout: timing of policy calls and the first-order hold, log contents, file round trips."""

import numpy as np
import pytest

from hsmmgmr.robots.panda import Panda
from hsmmgmr.robots.rollout import RolloutLog, constant_policy, rollout, trajectory_policy
from hsmmgmr.robots.scenes import BoxTask, ButtonTask, make_scene

K = np.array([80, 80, 80, 60, 30, 20, 10.0])


@pytest.fixture(scope="module")
def panda():
    return Panda()


def test_policy_called_at_policy_dt_with_measured_state_and_first_order_hold(panda):
    task = BoxTask()
    q0 = np.array(task.q_start)
    calls = []
    v = np.full(7, 0.02)

    def policy(q, dq, t):
        calls.append((t, q.copy()))
        return q0 + v * t, v, K

    log = rollout(task, policy, duration=0.5, policy_dt=0.05, log_dt=0.01)
    times = np.array([c[0] for c in calls])
    np.testing.assert_allclose(times, np.arange(10) * 0.05, atol=1e-12)
    # The policy saw the measured state: its q equals the logged q at the same time.
    for t, q in calls:
        j = int(round(t / 0.01))
        np.testing.assert_allclose(q, log.q[j], atol=0)
    # Between calls q_cmd advances by dq_cmd * dt, which reproduces q0 + v t exactly here.
    np.testing.assert_allclose(log.q_cmd, q0 + v * log.time[:, None], atol=1e-12)
    np.testing.assert_allclose(log.time, np.arange(50) * 0.01, atol=1e-12)
    assert log.q.shape == (50, 7) and log.ee_pos.shape == (50, 3) and log.ee_quat.shape == (50, 4)
    assert log.contact_force.shape == (50, 3) and log.force_norm.shape == (50,)
    np.testing.assert_allclose(np.linalg.norm(log.ee_quat, axis=1), 1.0, atol=1e-12)
    # The end-effector in the log is the Pinocchio FK of the logged q.
    for j in (0, 25, 49):
        np.testing.assert_allclose(log.ee_pos[j], panda.fk(log.q[j])[0], atol=1e-12)


def test_mujoco_and_pinocchio_dynamics_give_the_same_rollout():
    task = ButtonTask()
    pol = constant_policy(np.array(task.q_start) + 0.1, K)
    a = rollout(task, pol, duration=0.5, dynamics="mujoco")
    b = rollout(task, pol, duration=0.5, dynamics="pinocchio")
    np.testing.assert_allclose(a.q, b.q, atol=1e-9)
    np.testing.assert_allclose(a.tau, b.tau, atol=1e-7)


def test_defaults_come_from_the_task_and_scene_reuse_is_equivalent(panda):
    task = ButtonTask(duration=0.3)
    pol = constant_policy(task.q_start, K)
    a = rollout(task, pol)
    scene = make_scene(task, panda)
    b = rollout(task, pol, scene=scene)
    c = rollout(task, pol, scene=scene)  # reset between runs
    assert len(a) == 30 and a.time[-1] == pytest.approx(0.29)
    np.testing.assert_allclose(a.q[0], task.q_start)
    np.testing.assert_allclose(a.q, b.q, atol=1e-12)
    np.testing.assert_allclose(b.q, c.q, atol=1e-12)
    assert a.meta["controller"] == "eigen" and a.meta["task"] == "ButtonTask"
    assert a.events["triggered"] is False and a.success is False


def test_npz_and_csv_round_trip(tmp_path):
    task = BoxTask(duration=0.2)
    log = rollout(task, constant_policy(task.q_start, K))
    back = RolloutLog.from_npz(log.to_npz(tmp_path / "r.npz"))
    for name in ("time", "q", "tau", "contact_force", "object_pos"):
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
    assert back.success == log.success and back.meta == log.meta
    path = log.to_csv(tmp_path / "r.csv")
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# ")
    header = lines[1].split(",")
    assert header[:8] == ["time", "q1", "q2", "q3", "q4", "q5", "q6", "q7"]
    assert "k7" in header and "fz" in header and "force_norm" in header
    data = np.loadtxt(path, delimiter=",", skiprows=2)
    assert data.shape == (len(log), len(header))
    np.testing.assert_allclose(data[:, header.index("q4")], log.q[:, 3], rtol=1e-8)


def test_trajectory_policy_interpolates_and_holds():
    Q = np.array([np.zeros(7), np.ones(7), np.ones(7) * 3])
    pol = trajectory_policy([0.0, 1.0, 2.0], Q, np.ones(7))
    q, dq, k = pol(None, None, 0.5)
    np.testing.assert_allclose(q, 0.5)
    np.testing.assert_allclose(dq, 1.0)
    q, dq, _ = pol(None, None, 1.5)
    np.testing.assert_allclose(q, 2.0)
    np.testing.assert_allclose(dq, 2.0)
    q, dq, _ = pol(None, None, 5.0)
    np.testing.assert_allclose(q, 3.0)
    np.testing.assert_allclose(dq, 0.0)
    with pytest.raises(ValueError, match="increasing"):
        trajectory_policy([0.0, 0.0], Q[:2], np.ones(7))


@pytest.mark.parametrize(
    "out, match",
    [
        ((np.zeros(6), np.zeros(7), K), "shape"),
        ((np.zeros(7), np.full(7, np.nan), K), "non-finite dq_cmd"),
        ((np.zeros(7), np.zeros(7), -K), "negative stiffness"),
        (None, "must return"),
    ],
)
def test_bad_policy_output_raises(out, match):
    with pytest.raises(ValueError, match=match):
        rollout(BoxTask(), lambda q, dq, t: out, duration=0.05)


def test_bad_timing_arguments_raise():
    pol = constant_policy(BoxTask().q_start, K)
    with pytest.raises(ValueError, match="integer multiples"):
        rollout(BoxTask(), pol, duration=0.1, policy_dt=0.0015)
    with pytest.raises(ValueError, match="duration"):
        rollout(BoxTask(), pol, duration=-1.0)
    with pytest.raises(ValueError, match="different task"):
        rollout(BoxTask(), pol, duration=0.1, scene=make_scene(ButtonTask()))


def test_divergence_is_reported_not_hidden():
    # A controller with an absurd stiffness and ten times less damping than critical is
    # unstable at 1 kHz: the rollout must stop, flag it and keep only finite samples.
    from hsmmgmr.robots.controller import ImpedanceController

    task = BoxTask()
    panda = Panda()
    ctrl = ImpedanceController(panda, "eigen", zeta=0.01, tau_max=np.full(7, 1e6))
    pol = constant_policy(np.array(task.q_start) + 0.2, np.full(7, 1e6))
    with pytest.warns(RuntimeWarning, match="diverged"):
        log = rollout(task, pol, duration=1.0, controller=ctrl)
    assert log.events["diverged"] and not log.success
    assert len(log) < 100
    assert np.all(np.isfinite(log.q))


def _replay_tau(scene, ctrl, log, n_pol):
    # Re-create each logged state (the state at the start of the step: q, dq are logged before
    # mj_step2) with mj_forward and replay the controller on it: its damping design is updated
    # at the policy ticks (every n_pol rows) and eq. (22) applied at every row.
    out = np.empty_like(log.tau)
    ctrl.reset()
    for j in range(len(log)):
        scene.reset(log.q[j], log.dq[j])
        if j % n_pol == 0:
            ctrl.update(log.q[j], log.k[j], scene.mass_matrix())
        out[j] = ctrl.apply(log.q[j], log.dq[j], log.q_cmd[j], log.dq_cmd[j], scene.bias())
    return out


@pytest.mark.parametrize("mode", ["eigen", "diagonal", "fixed"])
def test_logged_torque_is_the_controllers_torque_at_the_logged_state(panda, mode):
    # The rollout calls ImpedanceController.update (policy rate) and apply (every step); the
    # logged torque (every step here) must equal the controller replayed on the logged states,
    # with contact (button press) and a hand hold acting (the controller only sees q, dq).
    # Measured difference: 0 (bitwise). At the first row the design is fresh, so the checked
    # one-shot torque_from_dynamics (designs at the given state) must agree there too.
    from hsmmgmr.robots.controller import LIBFRANKA_D_GAINS, ImpedanceController
    from hsmmgmr.robots.perturbation import HoldPerturbation
    from hsmmgmr.robots.scenes import FR3_ARMATURE

    task = ButtonTask(duration=1.5)
    if mode == "fixed":
        ctrl = ImpedanceController(panda, "fixed", d_gains=LIBFRANKA_D_GAINS)
        scene = make_scene(task, panda, armature=FR3_ARMATURE)
    else:
        ctrl = ImpedanceController(panda, mode)
        scene = make_scene(task, panda)
    q0 = np.array(task.q_start)
    # Press 12 cm down from 10 cm above the cap: contact from ~0.8 s on.
    R = np.diag([1.0, -1.0, -1.0])
    p0, _ = panda.fk(q0)
    q_low = panda.ik(p0 - [0.0, 0.0, 0.12], q0, R=R)
    pol = trajectory_policy([0.0, 1.2], [q0, q_low], K)
    log = rollout(
        task, pol, controller=ctrl, scene=scene, perturbation=HoldPerturbation(0.2, 0.3),
        log_dt=0.001,
    )  # fmt: skip
    assert log.force_norm.max() > 1.0 and np.abs(log.perturbation_force).max() > 1.0
    replay = make_scene(task, panda, armature=scene.armature)
    tau = _replay_tau(replay, ctrl, log, n_pol=10)
    np.testing.assert_allclose(log.tau, tau, rtol=1e-12, atol=1e-12)
    replay.reset(log.q[0], log.dq[0])
    tau0 = ctrl.torque_from_dynamics(
        log.q[0], log.dq[0], log.q_cmd[0], log.dq_cmd[0], log.k[0], replay.mass_matrix(),
        replay.bias(),
    )  # fmt: skip
    np.testing.assert_allclose(log.tau[0], tau0, rtol=1e-12, atol=1e-12)


def test_no_perturbation_logs_zeros_and_changes_nothing(panda):
    from hsmmgmr.robots.perturbation import HoldPerturbation

    task = ButtonTask(duration=0.5)
    pol = constant_policy(np.array(task.q_start) + 0.05, K)
    a = rollout(task, pol)
    b = rollout(task, pol, perturbation=[])
    c = rollout(task, pol, perturbation=HoldPerturbation(t_start=10.0, duration=1.0))
    assert a.perturbation_force.shape == (50, 3)
    np.testing.assert_array_equal(a.perturbation_force, 0.0)
    np.testing.assert_array_equal(c.perturbation_force, 0.0)
    for name in ("q", "dq", "tau", "ee_pos", "contact_force"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        np.testing.assert_array_equal(getattr(a, name), getattr(c, name))
    with pytest.raises(ValueError, match="perturbation"):
        rollout(task, pol, perturbation=object())


def test_old_npz_without_perturbation_force_still_loads(tmp_path):
    task = BoxTask(duration=0.1)
    log = rollout(task, constant_policy(task.q_start, K))
    path = log.to_npz(tmp_path / "new.npz")
    with np.load(path) as z:
        old = {name: z[name] for name in z.files if name != "perturbation_force"}
    np.savez(tmp_path / "old.npz", **old)
    back = RolloutLog.from_npz(tmp_path / "old.npz")
    np.testing.assert_array_equal(back.perturbation_force, np.zeros((len(log), 3)))
    np.testing.assert_array_equal(back.q, log.q)
    full = RolloutLog.from_npz(path)
    np.testing.assert_array_equal(full.perturbation_force, log.perturbation_force)
    header = log.to_csv(tmp_path / "r.csv").read_text().splitlines()[1].split(",")
    assert header[-3:] == ["pert_fx", "pert_fy", "pert_fz"]
