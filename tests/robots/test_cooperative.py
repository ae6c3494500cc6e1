"""Cooperative-holding scene and person model (seed 002, section 3.3)."""

import math

import numpy as np
import pytest

from hsmmgmr.robots.admittance import step_response_1d
from hsmmgmr.robots.controller import LIBFRANKA_K_GAINS, ImpedanceController
from hsmmgmr.robots.cooperative import (
    GRAVITY,
    MUSCLES_3D,
    CooperativeScene,
    CooperativeTask,
    Drift,
    EMGModel,
    MuscleSet,
    PlanarArm,
    SpatialArm,
    muscle_excitation,
    muscle_set_3d,
    solve_transpose_2x2,
)


@pytest.fixture(scope="module")
def scene():
    return CooperativeScene()


def test_logged_hand_force_is_the_force_the_hand_applies(scene):
    """The validation 'sensor' (constraint force) equals the muscle force once settled."""
    sc = scene
    sc.reset()
    ctrl = ImpedanceController(sc.panda)
    k = np.asarray(LIBFRANKA_K_GAINS, dtype=np.float64)
    push = np.array([1.5, 0.0, 12.0])
    for _ in range(1500):
        q, dq = sc.q, sc.dq
        J = sc.panda.jacobian(q)
        ff = J[:3].T @ np.array([0.0, 0.0, sc.task.load_mass * GRAVITY - push[2]])
        tau = ctrl.tick(q, dq, sc.q_start, np.zeros(7), k, sc.mass_matrix(), sc.bias()) + ff
        sc.step(tau, push)
    np.testing.assert_allclose(sc.hand_force(), push, atol=0.02)
    # the bar stays rigidly in the gripper: its centre is half a bar from the end-effector
    ee = sc.panda.fk(sc.q)[0]
    np.testing.assert_allclose(sc.load_pos() - ee, [0.5 * sc.task.load_length, 0, 0], atol=2e-3)


def test_negative_load_mass_raises_naming_it():
    with pytest.raises(ValueError, match="load_mass"):
        CooperativeTask(load_mass=-2.0)
    with pytest.raises(ValueError, match="load_mass"):
        CooperativeTask(load_mass=0.0)


def test_targets_are_the_seed_fractions_of_the_span():
    t = CooperativeTask(z_span=(0.1, 0.9))
    np.testing.assert_allclose(t.targets, [0.34, 0.50, 0.66])


def test_planar_arm_ik_jacobian_and_force_map():
    arm = PlanarArm()
    hand = np.array([0.75, 0.45])
    th = arm.ik(hand)
    u = arm.shoulder[0] - hand[0]
    fk = np.array(
        [
            arm.shoulder[0] - (arm.l1 * np.cos(th[0]) + arm.l2 * np.cos(th[0] + th[1])),
            arm.shoulder[1] + arm.l1 * np.sin(th[0]) + arm.l2 * np.sin(th[0] + th[1]),
        ]
    )
    np.testing.assert_allclose(fk, hand, atol=1e-12)
    assert u > 0 and th[1] > 0  # in front of the person, elbow flexed
    h = 1e-6
    num = np.zeros((2, 2))

    def fwd(t):
        return np.array(
            [
                arm.shoulder[0] - (arm.l1 * np.cos(t[0]) + arm.l2 * np.cos(t[0] + t[1])),
                arm.shoulder[1] + arm.l1 * np.sin(t[0]) + arm.l2 * np.sin(t[0] + t[1]),
            ]
        )

    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        num[:, j] = (fwd(th + e) - fwd(th - e)) / (2 * h)
    np.testing.assert_allclose(arm.jacobian(th), num, atol=1e-8)
    F = np.array([1.0, 10.0])
    tau = arm.force_to_torque(th, F)
    np.testing.assert_allclose(arm.torque_to_force(th, tau), F, atol=1e-10)
    np.testing.assert_allclose(solve_transpose_2x2(arm.jacobian(th), tau), F, atol=1e-10)
    with pytest.raises(ValueError, match="reach"):
        arm.ik((0.1, 0.45))


def test_muscle_excitation_realises_the_torque_with_cocontraction():
    tau = np.array([[5.0, -3.0], [0.0, 0.0], [-20.0, 10.0]])
    tmax = np.array([45.0, 35.0])
    e = muscle_excitation(tau, tmax, 0.05)
    assert np.all(e >= 0) and np.all(e <= 1)
    np.testing.assert_allclose(tmax * (e[:, 0::2] - e[:, 1::2]), tau, atol=1e-12)
    np.testing.assert_allclose(e[1], 0.05)  # zero torque: both at the co-contraction level
    m = MuscleSet()
    np.testing.assert_allclose(m.torque(m.excitation(tau)), tau, atol=1e-12)
    b, a = m.filter_coeffs()
    assert np.sum(b) / np.sum(a) == pytest.approx(1.0)  # unit DC gain (seed eq. 28)


def test_drift_is_seeded_and_zero_without_drift():
    d1 = Drift.draw(np.random.default_rng(5))
    d2 = Drift.draw(np.random.default_rng(5))
    assert d1 == d2
    assert np.all(np.abs(d1.gain_delta) <= 0.3)
    # the drift clock s(t) = 1 - exp(-(t_gap + t) / tau), evaluated in closed form (no time
    # stepping, so no discretisation error: only the rounding of exp and of 1 - x, a few ulp
    # of s ~ 0.49, i.e. ~1e-16; 4 ulp allowed). The task starts t_gap = 120 s after the
    # calibration with tau = 180 s: s(0) = 1 - exp(-2/3) = 0.48658...
    assert (d1.t_gap, d1.tau) == (120.0, 180.0)
    s = float(d1.level(0.0))
    tol = 4 * np.spacing(0.5)
    assert abs(s - (1.0 - math.exp(-2.0 / 3.0))) <= tol
    t = np.array([0.0, 60.0, 240.0])
    np.testing.assert_allclose(d1.level(t), -np.expm1(-(120.0 + t) / 180.0), rtol=0, atol=tol)
    assert abs(float(d1.level(60.0)) - (1.0 - math.exp(-1.0))) <= tol  # one time constant
    none = Drift.none()
    np.testing.assert_allclose(none.gains(s), 1.0)
    X = none.mixing(s, 0.1)
    np.testing.assert_allclose(np.diag(X), 1.0)


def test_robot_loop_follows_the_admittance_closed_form():
    """Admittance -> DLS IK -> joint impedance, no load: the end-effector height follows the
    closed-form step response of M_eff z'' + D z' = A F.

    Tolerance: the joint impedance is a second-order tracking loop; a reference accelerating
    at a_max lags by a_max / omega^2 (the steady error of a second-order loop under a constant
    acceleration), omega the lowest closed-loop joint frequency sqrt(lambda_min(M^-1 K)) at
    the start pose (velocity is fed forward, so there is no velocity lag); plus 1 % of the
    travel for the admittance's own first-order discretisation."""
    from experiments.coop.sim import SessionConfig, robot_step_response

    cfg = SessionConfig()
    force = 3.0
    r = robot_step_response(force, 1.5, cfg)
    m_eff = cfg.adm_mass + cfg.adm_gain * 0.5 * cfg.task.load_mass
    ref = step_response_1d(r["t"], m_eff, cfg.adm_damping, cfg.adm_gain * force)
    sc = CooperativeScene(load=False)
    sc.reset()
    M = sc.mass_matrix()
    k = np.asarray(LIBFRANKA_K_GAINS, dtype=np.float64)
    lam = np.linalg.eigvals(np.linalg.solve(M, np.diag(k))).real.min()
    a_max = cfg.adm_gain * force / m_eff
    tol = a_max / lam + 0.01 * abs(ref[-1])
    assert tol < 0.1 * abs(ref[-1])  # the bound is meaningful against the 0.19 m travel
    assert np.max(np.abs(r["z"] - r["z0"] - ref)) < tol


def _numeric_jacobian(f, th, h=1e-6):
    return np.column_stack([(f(th + h * e) - f(th - h * e)) / (2 * h) for e in np.eye(len(th))])


def test_spatial_arm_ik_forward_and_jacobian():
    arm = SpatialArm((1.05, 0.15, 0.70))
    for hand in ([0.75, 0.0, 0.45], [0.95, 0.0, 0.45], [0.75, 0.0, 0.65], [0.8, 0.3, 0.6]):
        th = arm.ik(hand)
        np.testing.assert_allclose(arm.forward(th), hand, atol=1e-12)
        assert th[2] > 0  # elbow flexed
        np.testing.assert_allclose(arm.jacobian(th), _numeric_jacobian(arm.forward, th), atol=1e-8)
    # in the vertical plane through the shoulder (y = y_s) the arm is the planar one
    planar = PlanarArm((1.05, 0.70))
    th3 = arm.ik([0.80, 0.15, 0.5])
    np.testing.assert_allclose(th3[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(th3[1:], planar.ik((0.80, 0.5)), atol=1e-12)
    with pytest.raises(ValueError, match="reach"):
        arm.ik((0.2, 0.0, 0.45))


def test_3d_muscles_produce_the_intended_hand_force():
    """Static check: eight muscles in four pairs on three joints; the excitations chosen for
    a hand force F produce exactly F through the arm's own Jacobian (J^-T R T (e_f - e_e)),
    and the pair drives are the minimum-norm least-squares solution (numpy lstsq)."""
    arm = SpatialArm((1.05, 0.15, 0.70))
    mus = muscle_set_3d()
    assert mus.n_muscles == len(MUSCLES_3D) == 8
    rng = np.random.default_rng(3)
    for hand in ([0.75, 0.0, 0.45], [0.95, 0.0, 0.45], [0.75, 0.0, 0.65]):
        th = arm.ik(hand)
        for _ in range(5):
            F = rng.uniform([-5, -5, 0], [5, 5, 25])
            tau = arm.force_to_torque(th, F)
            e = mus.excitation(tau)
            assert np.all((e > 0) & (e < 1))
            # co-contraction: each pair's product is c^2, c = c0 + gain |drive| / T
            p = mus.pair_drive(tau) / np.array(mus.tau_max)
            c = mus.cocontraction0 + mus.cocontraction_gain * np.abs(p)
            np.testing.assert_allclose(e[0::2] * e[1::2], c**2, rtol=1e-12)
            np.testing.assert_allclose(arm.torque_to_force(th, mus.torque(e)), F, atol=1e-9)
            # against the least-squares solution of R diag(T) n = tau
            A = mus.moments()
            n_ls = np.linalg.lstsq(A, tau, rcond=None)[0]
            np.testing.assert_allclose(mus.pair_drive(tau), n_ls * np.array(mus.tau_max), atol=1e-9)
            # the abductor pair really shares the load (redundancy used, not ignored)
            assert abs(e[6] - e[7]) > 1e-6


def test_3d_drift_and_emg_have_eight_channels_and_1d_draws_are_unchanged():
    d8 = Drift.draw(np.random.default_rng(5), n_channels=8)
    assert len(d8.gain_delta) == 8 and len(d8.mix_angle) == 4
    X = d8.mixing(0.5, 0.1)
    assert X.shape == (8, 8)
    assert np.count_nonzero(X) == 16  # pairs only
    assert Drift.draw(np.random.default_rng(5)) == Drift.draw(
        np.random.default_rng(5), n_channels=4
    )
    emg = EMGModel(100, seed=1, n_channels=8)
    raw = emg.batch(np.full((100, 8), 0.2), d8.gains(0.5), X)
    assert raw.shape == (100, 8) and np.all(np.isfinite(raw))
    with pytest.raises(ValueError, match="n_channels"):
        Drift.draw(np.random.default_rng(0), n_channels=7)
