"""Impedance controller of eq. (22): critical damping w.r.t. M(q), stability, torque limits."""

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmarks.sim import PerTickDesign, contact_script
from hsmmgmr.robots.controller import (
    ImpedanceController,
    closed_loop_damping_ratios,
    damping_diagonal,
    damping_eigen,
    impedance_torque,
)
from hsmmgmr.robots.panda import Panda
from hsmmgmr.robots.rollout import constant_policy, rollout
from hsmmgmr.robots.scenes import BoxTask, ButtonTask, make_scene

# Paper presets (section III-B/C), N m/rad.
K_MAX_BUTTON = np.array([80, 80, 80, 60, 30, 20, 10.0])
K_MAX_BOX = np.array([100, 90, 80, 60, 30, 20, 10.0])
K_MIN = np.array([10, 10, 10, 10, 1, 1, 0.5])
SCALES = (0.05, 0.25, 1.0, 2.0)  # 0.05x to 2x nominal


@pytest.fixture(scope="module")
def panda():
    return Panda()


def _configs(panda, n, seed, q2=None):
    rng = np.random.default_rng(seed)
    Q = rng.uniform(panda.q_lower + 0.1, panda.q_upper - 0.1, size=(n, 7))
    if q2 is not None:
        Q[:, 1] = q2
    return Q


def test_eigen_damping_matches_an_independent_matrix_square_root(panda):
    for q in _configs(panda, 10, seed=0):
        M = panda.mass_matrix(q)
        k = K_MAX_BOX * np.random.default_rng(1).uniform(0.05, 2.0, 7)
        L = np.linalg.cholesky(M)
        Li = np.linalg.inv(L)
        S = scipy.linalg.sqrtm(Li @ np.diag(k) @ Li.T).real
        D_ref = 2.0 * L @ S @ L.T
        np.testing.assert_allclose(damping_eigen(k, M), D_ref, rtol=1e-9, atol=1e-10)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 9),
    log_cond=st.floats(0.0, 6.0),
    zero_k=st.booleans(),
)
def test_eigen_damping_is_critical_for_any_spd_inertia(seed, n, log_cond, zero_k):
    # Random SPD M with condition number up to 1e6 and stiffness spanning four decades (some
    # joints possibly at zero stiffness): every mode with k > 0 has damping ratio 1, D is
    # symmetric PSD, and zero-stiffness directions get no damping.
    rng = np.random.default_rng(seed)
    Qm, _ = np.linalg.qr(rng.normal(size=(n, n)))
    M = (Qm * np.logspace(0, log_cond, n)) @ Qm.T * rng.uniform(0.01, 5.0)
    k = 10 ** rng.uniform(-1, 3, n)
    if zero_k and n > 1:
        k[0] = 0.0
    D = damping_eigen(k, M)
    np.testing.assert_allclose(D, D.T, atol=1e-12 * np.abs(D).max())
    assert np.linalg.eigvalsh(D).min() > -1e-9 * np.abs(D).max()
    # In modal coordinates Phi^T D Phi = 2 sqrt(Lambda) exactly.
    lam, Phi = scipy.linalg.eigh(np.diag(k), M)
    np.testing.assert_allclose(
        Phi.T @ D @ Phi,
        np.diag(2 * np.sqrt(np.clip(lam, 0, None))),
        atol=1e-7 * (1 + np.abs(D).max()),
    )


@pytest.mark.parametrize("q2", [None, 0.0, 1e-3, 0.02])
@pytest.mark.parametrize("scale", SCALES)
def test_eigen_damping_gives_damping_ratio_one_in_every_mode(panda, q2, scale):
    for q in _configs(panda, 6, seed=2, q2=q2):
        M = panda.mass_matrix(q)
        k = scale * K_MAX_BUTTON
        zeta = closed_loop_damping_ratios(k, M, damping_eigen(k, M))
        # Critically damped modes are double real roots; eigvals splits them by ~sqrt(eps).
        np.testing.assert_allclose(zeta, 1.0, atol=1e-5)
        # And a different requested ratio is delivered too.
        zeta_07 = closed_loop_damping_ratios(k, M, damping_eigen(k, M, zeta=0.7))
        np.testing.assert_allclose(zeta_07, 0.7, atol=1e-6)


def test_diagonal_damping_is_not_critical_for_the_coupled_panda(panda):
    # The per-joint form ignores the off-diagonal inertia: some modes are under-damped and the
    # fastest pole is far faster than with the eigen form (close to the 2/dt limit at 1 kHz).
    q = np.array(ButtonTask().q_start)
    q[1] = 0.0
    M = panda.mass_matrix(q)
    k = 2.0 * K_MAX_BUTTON
    zeta = closed_loop_damping_ratios(k, M, damping_diagonal(k, M))
    assert zeta.min() < 0.8
    n = 7

    def fastest(D):
        A = np.block(
            [
                [np.zeros((n, n)), np.eye(n)],
                [-np.linalg.solve(M, np.diag(k)), -np.linalg.solve(M, D)],
            ]
        )
        return np.abs(np.linalg.eigvals(A)).max()

    assert fastest(damping_diagonal(k, M)) > 5 * fastest(damping_eigen(k, M))


def test_torque_is_eq22_from_pinocchio_and_matches_mujoco_terms(panda):
    scene = make_scene(ButtonTask(), panda)
    rng = np.random.default_rng(3)
    ctrl = ImpedanceController(panda, "eigen")
    for _ in range(5):
        q = rng.uniform(panda.q_lower + 0.2, panda.q_upper - 0.2)
        dq = rng.normal(0, 0.3, 7)
        q_cmd = q + rng.normal(0, 0.01, 7)
        dq_cmd = rng.normal(0, 0.1, 7)
        k = K_MAX_BUTTON
        scene.reset(q, dq)
        tau = ctrl.torque(q, dq, q_cmd, dq_cmd, k)
        M = panda.mass_matrix(q)
        ref = k * (q_cmd - q) + damping_eigen(k, M) @ (dq_cmd - dq) + panda.nonlinear_effects(q, dq)
        np.testing.assert_allclose(tau, np.clip(ref, -panda.tau_max, panda.tau_max), atol=1e-10)
        tau_mj = ctrl.torque_from_dynamics(
            q, dq, q_cmd, dq_cmd, k, scene.mass_matrix(), scene.bias()
        )
        np.testing.assert_allclose(tau_mj, tau, atol=1e-9)


def test_torque_limits_are_respected(panda):
    ctrl = ImpedanceController(panda)
    q = panda.q_ready
    tau = ctrl.torque(q, np.zeros(7), q + 3.0, np.full(7, 5.0), 2 * K_MAX_BOX)
    assert np.all(np.abs(tau) <= panda.tau_max)
    np.testing.assert_allclose(np.abs(tau), panda.tau_max)  # every joint saturates here
    np.testing.assert_allclose(impedance_torque(q, q, q, q, np.ones(7), np.eye(7), q), q)


def test_invalid_inputs_raise(panda):
    ctrl = ImpedanceController(panda)
    q = panda.q_ready
    with pytest.raises(ValueError, match="stiffness"):
        ctrl.torque(q, np.zeros(7), q, np.zeros(7), -K_MIN)
    with pytest.raises(ValueError, match="q_cmd"):
        ctrl.torque(q, np.zeros(7), np.full(7, np.nan), np.zeros(7), K_MIN)
    with pytest.raises(ValueError, match="damping"):
        ImpedanceController(panda, "critical")
    with pytest.raises(ValueError, match="positive definite"):
        damping_eigen(K_MIN, -np.eye(7))


def _settle(task, q_ref, k, controller, q0, duration=1.5):
    return rollout(task, constant_policy(q_ref, k), q0=q0, duration=duration, controller=controller)


@pytest.mark.parametrize("scale", SCALES)
def test_closed_loop_converges_over_the_stiffness_range(panda, scale):
    # Free space, start 0.05 rad off, at the button start pose (q2 = 0.15) and at a singular
    # pose (q2 = 0: axes 1 and 3 aligned). The run lasts 8 time constants of the slowest mode
    # (sqrt of the smallest generalised eigenvalue of (K, M)), so the error must have decayed.
    task = BoxTask()
    for q_ref in (np.array(ButtonTask().q_start), np.r_[0.0, 0.0, 0.0, -1.6, 0.0, 1.9, 0.8]):
        for k_nom in (K_MAX_BUTTON, K_MAX_BOX):
            k = scale * k_nom
            M = panda.mass_matrix(q_ref)
            w_min = np.sqrt(scipy.linalg.eigh(np.diag(k), M, eigvals_only=True).min())
            duration = min(max(1.0, 8.0 / w_min), 6.0)
            log = _settle(task, q_ref, k, "eigen", q_ref + 0.05, duration=duration)
            assert not log.events["diverged"]
            err0 = np.abs(log.q[0] - q_ref).max()
            err = np.abs(log.q[-1] - q_ref).max()
            assert err < 0.1 * err0, (scale, k_nom, err)
            assert np.all(np.abs(log.tau) <= panda.tau_max + 1e-12)


@pytest.mark.parametrize("controller", ["eigen", "diagonal"])
def test_stable_in_contact_with_the_table(panda, controller):
    # Approach the table smoothly and press with the stiffest preset (2x K_max): the arm must
    # come to rest, and at rest the spring torques K (q_cmd - q) must equal J^T f with f the
    # measured contact force (static equilibrium; gravity is compensated exactly).
    from hsmmgmr.robots.panda import TIP_RADIUS
    from hsmmgmr.robots.rollout import trajectory_policy

    task = ButtonTask(button_pos=(0.65, 0.3, 0.05))  # button out of the way
    R = np.diag([1.0, -1.0, -1.0])
    q_above = panda.ik([0.45, -0.1, 0.06], task.q_start, R=R)
    q_touch = panda.ik([0.45, -0.1, task.table_height + TIP_RADIUS], q_above, R=R)
    k = 2.0 * K_MAX_BUTTON
    q_cmd = q_touch + panda.static_deflection(q_touch, k, [0.0, 0.0, -20.0])
    pol = trajectory_policy([0.0, 1.0, 1.5], [q_above, q_touch, q_cmd], k)
    log = rollout(task, pol, q0=q_above, duration=3.0, controller=controller)
    assert not log.events["diverged"]
    tail = slice(-30, None)
    assert np.abs(log.dq[tail]).max() < 1e-2
    assert np.ptp(log.force_norm[tail]) < 0.05 * log.force_norm[-1]
    q, f = log.q[-1], log.contact_force[-1]
    spring = k * (q_cmd - q)
    np.testing.assert_allclose(
        spring, panda.jacobian(q)[:3].T @ f, atol=0.03 * np.abs(spring).max()
    )
    assert 15.0 < -f[2] < 25.0


@pytest.mark.parametrize("q2", [0.15, 0.0])
def test_simulated_mode_follows_the_critically_damped_closed_form(panda, q2):
    # Start displaced by 0.01 rad along one generalised eigenvector phi of (K, M) with zero
    # velocity and a fixed command: the linearised closed loop then keeps the motion in that
    # mode with amplitude (1 + w t) exp(-w t), w = sqrt(lambda). The full 1 kHz simulation
    # (MuJoCo dynamics, eq. 22 with eigen damping) must reproduce that curve.
    q_ref = np.array(ButtonTask().q_start)
    q_ref[1] = q2
    k = K_MAX_BUTTON
    M = panda.mass_matrix(q_ref)
    lam, Phi = scipy.linalg.eigh(np.diag(k), M)
    for i in (0, 3, 6):
        phi = Phi[:, i] / np.abs(Phi[:, i]).max()
        w = np.sqrt(lam[i])
        duration = min(6.0 / w, 2.0)
        log = rollout(
            BoxTask(),
            constant_policy(q_ref, k),
            q0=q_ref + 0.01 * phi,
            duration=duration,
            log_dt=0.001,
        )
        # Modal amplitude by projection with the M-inner product.
        a = (log.q - q_ref) @ M @ phi / (phi @ M @ phi)
        want = 0.01 * (1 + w * log.time) * np.exp(-w * log.time)
        assert np.abs(a - want).max() < 0.03 * 0.01, (i, w, np.abs(a - want).max())
        assert a.min() > -0.002 * 0.01  # no overshoot


# ---------------------------------------------------------------- fixed gains (libfranka)
def test_libfranka_gains_are_those_of_the_joint_impedance_example():
    # examples/joint_impedance_control.cpp in frankaemika/libfranka.
    from hsmmgmr.robots.controller import LIBFRANKA_D_GAINS, LIBFRANKA_K_GAINS

    np.testing.assert_array_equal(LIBFRANKA_K_GAINS, [600, 600, 600, 600, 250, 150, 50])
    np.testing.assert_array_equal(LIBFRANKA_D_GAINS, [50, 50, 50, 50, 30, 25, 15])
    with pytest.raises(ValueError):
        LIBFRANKA_K_GAINS[0] = 1.0  # read-only


def test_fixed_damping_is_k_e_plus_diag_d_edot_plus_h_exactly(panda):
    from hsmmgmr.robots.controller import LIBFRANKA_D_GAINS, LIBFRANKA_K_GAINS

    ctrl = ImpedanceController(panda, "fixed", d_gains=LIBFRANKA_D_GAINS)
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = rng.uniform(panda.q_lower + 0.2, panda.q_upper - 0.2)
        dq = rng.normal(0, 0.1, 7)
        q_cmd = q + rng.normal(0, 1e-3, 7)
        dq_cmd = rng.normal(0, 0.05, 7)
        k = LIBFRANKA_K_GAINS
        h = panda.nonlinear_effects(q, dq)
        want = k * (q_cmd - q) + LIBFRANKA_D_GAINS * (dq_cmd - dq) + h
        assert np.all(np.abs(want) < panda.tau_max)  # no clipping in this check
        np.testing.assert_allclose(ctrl.torque(q, dq, q_cmd, dq_cmd, k), want, rtol=1e-14, atol=0)
        # M is irrelevant to the fixed design.
        tau = ctrl.torque_from_dynamics(q, dq, q_cmd, dq_cmd, k, 7.0 * np.eye(7), h)
        np.testing.assert_allclose(tau, want, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(ctrl.damping_matrix(q, k), np.diag(LIBFRANKA_D_GAINS))


def test_fixed_mode_arguments_are_checked(panda):
    with pytest.raises(ValueError, match="d_gains"):
        ImpedanceController(panda, "fixed")
    with pytest.raises(ValueError, match="d_gains"):
        ImpedanceController(panda, "fixed", d_gains=-np.ones(7))
    with pytest.raises(ValueError, match="d_gains"):
        ImpedanceController(panda, "fixed", d_gains=np.ones(6))
    with pytest.raises(ValueError, match="d_gains"):
        ImpedanceController(panda, "eigen", d_gains=np.ones(7))
    ctrl = ImpedanceController(panda, "fixed", d_gains=np.ones(7))
    q = panda.q_ready
    with pytest.raises(ValueError, match="M must have shape"):
        ctrl.torque_from_dynamics(q, q * 0, q, q * 0, K_MIN, np.eye(6), q)
    with pytest.raises(ValueError, match="h contains"):
        ctrl.torque_from_dynamics(q, q * 0, q, q * 0, K_MIN, np.eye(7), q + np.nan)
    with pytest.raises(ValueError, match="d_gains"):
        rollout(BoxTask(), constant_policy(q, K_MIN), duration=0.01, controller="fixed")


def _slow_path(panda, task, dy=0.1, T=2.0):
    # Minimum-jerk 10 cm sideways at the button start pose in 2 s (peak 0.094 m/s), then hold.
    R = np.diag([1.0, -1.0, -1.0])
    q0 = np.array(task.q_start)
    p0, _ = panda.fk(q0)
    s = np.linspace(0.0, 1.0, 21)
    sm = 10 * s**3 - 15 * s**4 + 6 * s**5
    return T * s, panda.ik_path(p0 + np.array([0.0, dy, 0.0]) * sm[:, None], q0, R=R)


def test_libfranka_gains_are_unstable_without_rotor_inertia(panda):
    # Joint 7's bare link inertia at the button start pose is 0.0067 kg m^2: d/m = 15 / 0.0067
    # = 2240 1/s > 2/dt. The largest generalised eigenvalue of (diag(d), M) is 3.27/dt; the
    # rollout warns, and a 0.01 rad offset grows into a torque-saturated limit cycle (measured:
    # 0.20 rad off after 2 s, joint 7 saturated 92 % of the ticks) instead of decaying.
    from hsmmgmr.robots.controller import LIBFRANKA_D_GAINS, LIBFRANKA_K_GAINS

    task = ButtonTask(duration=1.0)
    q0 = np.array(task.q_start)
    M = panda.mass_matrix(q0)
    lam = scipy.linalg.eigh(np.diag(LIBFRANKA_D_GAINS), M, eigvals_only=True)
    assert lam.max() * 1e-3 > 3.0
    ctrl = ImpedanceController(panda, "fixed", d_gains=LIBFRANKA_D_GAINS)
    with pytest.warns(RuntimeWarning, match="unstable in the explicit"):
        log = rollout(task, constant_policy(q0, LIBFRANKA_K_GAINS), q0=q0 + 0.01, controller=ctrl)
    assert np.abs(log.q[-1] - q0).max() > 0.05


@pytest.mark.parametrize("factor", [1.0, 3.0, 10.0])
def test_libfranka_gains_with_rotor_inertia_are_stable_and_track(panda, factor):
    # With FR3_ARMATURE the largest damping rate is 0.31/dt (x1), 0.54/dt (x3), 0.99/dt (x10;
    # d scaled by sqrt(factor) keeps the damping ratio), below 2/dt. Measured on this scene:
    # from a 0.01 rad offset the error after 2 s is 1.2e-5 / 8e-8 / 5e-12 rad; tracking the slow
    # 10 cm path, max |q - q_cmd| = 7.5e-4 / 4.2e-4 / 3.0e-4 rad and the end-effector stays
    # within 0.73 / 0.33 / 0.21 mm of FK(q_cmd). Bounds: 2x those numbers.
    import warnings

    from hsmmgmr.robots.controller import LIBFRANKA_D_GAINS, LIBFRANKA_K_GAINS
    from hsmmgmr.robots.rollout import trajectory_policy
    from hsmmgmr.robots.scenes import FR3_ARMATURE

    task = ButtonTask(duration=2.0)
    q0 = np.array(task.q_start)
    scene = make_scene(task, panda, armature=FR3_ARMATURE)
    k = factor * LIBFRANKA_K_GAINS
    ctrl = ImpedanceController(panda, "fixed", d_gains=np.sqrt(factor) * LIBFRANKA_D_GAINS)
    M = scene.mass_matrix()
    lam = scipy.linalg.eigh(np.diag(ctrl.d_gains), M, eigvals_only=True)
    assert lam.max() * 1e-3 < 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no instability warning
        settle = rollout(task, constant_policy(q0, k), q0=q0 + 0.01, controller=ctrl, scene=scene)
        times, path = _slow_path(panda, task)
        log = rollout(
            task, trajectory_policy(times, path, k), controller=ctrl, scene=scene, duration=3.0
        )
    assert not settle.events["diverged"] and not log.events["diverged"]
    assert np.abs(settle.q[-1] - q0).max() < 2.5e-5
    bound_q = {1.0: 1.5e-3, 3.0: 8.5e-4, 10.0: 6e-4}[factor]
    bound_x = {1.0: 1.5e-3, 3.0: 7e-4, 10.0: 4.5e-4}[factor]
    assert np.abs(log.q - log.q_cmd).max() < bound_q
    ee_err = max(np.linalg.norm(log.ee_pos[j] - panda.fk(log.q_cmd[j])[0]) for j in range(len(log)))
    assert ee_err < bound_x
    assert np.ptp(log.ee_pos[:, 1]) > 0.099  # it did move the 10 cm


# ---------------------------------------------------------------- held damping design
def test_update_recomputes_the_design_only_when_k_changes_or_q_drifts(panda):
    from hsmmgmr.robots.controller import REDESIGN_DQ

    ctrl = ImpedanceController(panda)
    q = np.array(ButtonTask().q_start)
    k = K_MAX_BUTTON.copy()
    assert ctrl.update(q, k, panda.mass_matrix(q)) and ctrl.n_designs == 1
    step = np.full(7, 0.9 * REDESIGN_DQ / np.sqrt(7))
    assert not ctrl.update(q + step, k.copy(), panda.mass_matrix(q + step))
    np.testing.assert_array_equal(ctrl.design_q, q)
    k[3] += 1e-9  # any change of the stiffness is a new design
    assert ctrl.update(q + step, k, panda.mass_matrix(q + step)) and ctrl.n_designs == 2
    far = q + step * 1.2 / 0.9 * 2
    assert ctrl.update(far, k, panda.mass_matrix(far))
    np.testing.assert_array_equal(ctrl.design_q, far)
    # The held design is exactly damping_eigen at the design state.
    dq = np.random.default_rng(5).normal(0, 0.2, 7)
    tau = ctrl.apply(far, dq, far, np.zeros(7), np.zeros(7))
    np.testing.assert_allclose(tau, damping_eigen(k, panda.mass_matrix(far)) @ -dq, rtol=1e-12)
    fresh = ImpedanceController(panda)
    with pytest.raises(ValueError, match="no damping design"):
        fresh.apply(q, dq, q, dq, q)


def test_held_design_stays_critically_damped_within_the_redesign_threshold(panda):
    # The rollout holds D(q_design) while ||q - q_design|| <= REDESIGN_DQ. Over random
    # configurations (every fourth one near the q2 = 0 singularity), random directions of norm
    # REDESIGN_DQ and stiffness 0.05-2x the button preset, the linearised closed loop with the
    # held D must keep every damping ratio within 3 % of critical (measured worst: 0.98).
    from hsmmgmr.robots.controller import REDESIGN_DQ

    rng = np.random.default_rng(6)
    worst = 1.0
    for i in range(120):
        q = rng.uniform(panda.q_lower + 0.2, panda.q_upper - 0.2)
        if i % 4 == 0:
            q[1] = rng.uniform(-0.02, 0.02)
        step = rng.normal(size=7)
        step *= REDESIGN_DQ / np.linalg.norm(step)
        k = K_MAX_BUTTON * rng.uniform(0.05, 2.0)
        D = damping_eigen(k, panda.mass_matrix(q))
        zeta = closed_loop_damping_ratios(k, panda.mass_matrix(q + step), D)
        worst = min(worst, zeta.min())
    assert worst >= 0.97, worst


def test_held_design_keeps_the_contact_results_of_the_per_tick_design(panda):
    # The benchmark's scripted contacts (press the button with 12 N, push the box with 20 N),
    # logged every 1 ms. Tolerances: four times the spread of the per-tick design itself under
    # 1e-5 rad perturbations of the start configuration (measured: box displacement 0.25 mm,
    # contact impulse 0.25 %; the box's impact peak is bimodal there, 42 or 56 N, so it is not
    # compared). Measured held vs per-tick: trigger time equal, cap depth 4e-8 m, button peak
    # force 0.08 %, box displacement 0.14 mm, impulse 0.2 %.
    button, box = ButtonTask(), BoxTask()
    for task, k in ((button, K_MAX_BUTTON), (box, K_MAX_BOX)):
        pol = contact_script(panda, task, k, 3.0)
        held_ctrl = ImpedanceController(panda)
        held = rollout(task, pol, duration=3.0, controller=held_ctrl, log_dt=0.001)
        ref = rollout(task, pol, duration=3.0, controller=PerTickDesign(panda), log_dt=0.001)
        assert held_ctrl.n_designs < 0.1 * len(held)  # it is held: at most once per policy tick
        impulse = held.force_norm.sum(), ref.force_norm.sum()
        assert abs(impulse[0] - impulse[1]) < 0.01 * impulse[1]
        if task is button:
            assert held.success and ref.success
            assert abs(held.events["trigger_time"] - ref.events["trigger_time"]) <= 0.002
            assert abs(held.events["max_depth"] - ref.events["max_depth"]) < 1e-5
            assert abs(held.force_norm.max() - ref.force_norm.max()) < 0.02 * ref.force_norm.max()
        else:
            dy = held.events["box_displacement"][1], ref.events["box_displacement"][1]
            assert abs(dy[0] - dy[1]) < 1e-3 and dy[1] > 0.05


def test_apply_is_impedance_torque_with_the_held_design():
    """The 1 kHz path and the stand-alone eq. 22 are one kernel (gain_torque): same torque."""
    from hsmmgmr.robots.panda import Panda

    rng = np.random.default_rng(3)
    panda = Panda()
    ctrl = ImpedanceController(panda)
    q = panda.q_neutral if hasattr(panda, "q_neutral") else np.zeros(7)
    k = rng.uniform(5, 80, 7)
    M = panda.mass_matrix(q)
    ctrl.design(q, k, M)
    D = ctrl.damping_matrix(q, k)
    for _ in range(5):
        dq, qc, dqc, h = (rng.normal(size=7) for _ in range(4))
        qm = q + 0.05 * rng.normal(size=7)
        tau = ctrl.apply(qm, dq, qc, dqc, h)
        ref = impedance_torque(qm, dq, qc, dqc, k, D, h, ctrl.tau_max)
        np.testing.assert_allclose(tau, ref, rtol=1e-13, atol=1e-12)
