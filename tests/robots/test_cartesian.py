import numpy as np
import pytest

from hsmmgmr.robots.cartesian import dls_joint_velocity


def test_dls_equals_pseudo_inverse_without_damping_and_shrinks_with_it():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 7))
    v = rng.normal(size=3)
    dq = dls_joint_velocity(J, v, damping=0.0)
    np.testing.assert_allclose(dq, np.linalg.pinv(J) @ v, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(J @ dq, v, atol=1e-10)
    # damped: the minimiser of |J dq - v|^2 + lam^2 |dq|^2 (normal equations)
    lam = 0.3
    dq_d = dls_joint_velocity(J, v, damping=lam)
    ref = np.linalg.solve(J.T @ J + lam**2 * np.eye(7), J.T @ v)
    np.testing.assert_allclose(dq_d, ref, rtol=1e-10)
    assert np.linalg.norm(dq_d) < np.linalg.norm(dq)


def test_dls_rejects_bad_input():
    with pytest.raises(ValueError, match="J must be"):
        dls_joint_velocity(np.zeros((3, 7)), np.zeros(2))
    with pytest.raises(ValueError, match="damping"):
        dls_joint_velocity(np.eye(3), np.zeros(3), damping=-1)
