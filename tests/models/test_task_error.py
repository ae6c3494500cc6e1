"""Task-error RLS (hsmmgmr.models.task_error) against closed forms and its hold model."""

import numpy as np
import pytest

from hsmmgmr.models.task_error import (
    TaskErrorRLS,
    hold_teacher,
    rls_step,
    task_error_gradient,
)


def test_gradient_matches_central_differences_of_the_hold_model():
    # e(W) = (b + W s) / kappa; L = |e|^2 / 2
    rng = np.random.default_rng(0)
    W, b, s, kappa = rng.normal(size=(3, 8)), rng.normal(size=3), rng.uniform(0, 1, 8), 150.0

    def loss(W_):
        e = (b + W_ @ s) / kappa
        return 0.5 * float(e @ e)

    e = (b + W @ s) / kappa
    num = np.zeros_like(W)
    h = 1e-5
    for idx in np.ndindex(W.shape):
        Wp, Wm = W.copy(), W.copy()
        Wp[idx] += h
        Wm[idx] -= h
        num[idx] = (loss(Wp) - loss(Wm)) / (2 * h)
    np.testing.assert_allclose(task_error_gradient(e, s, kappa), num, rtol=1e-6, atol=1e-12)


def test_recursive_steps_equal_the_batch_ridge_solution():
    rng = np.random.default_rng(1)
    n_a, n_s, lam = 2, 4, 0.3
    W0 = rng.normal(size=(n_a, n_s))
    S, Y = rng.uniform(0, 1, (7, n_s)), rng.normal(size=(7, n_a))
    W, P = W0.copy(), np.eye(n_s) / lam
    for s, y in zip(S, Y, strict=True):
        W, P = rls_step(W, P, s, y)
    # argmin sum |y - W s|^2 + lam |W - W0|^2  =>  W (S^T S + lam I) = Y^T S + lam W0
    A = S.T @ S + lam * np.eye(n_s)
    W_batch = np.linalg.solve(A, (Y.T @ S + lam * W0).T).T
    np.testing.assert_allclose(W, W_batch, atol=1e-10)
    np.testing.assert_allclose(P, np.linalg.inv(A), atol=1e-10)


def test_episode_uses_the_window_means_and_the_teacher():
    lr = TaskErrorRLS(3, 2, kappa_hat=100.0, prior_precision=0.5)
    assert not lr.end_episode()  # nothing observed: no step
    rng = np.random.default_rng(2)
    E, S = rng.normal(0, 0.01, (5, 2)), rng.uniform(0, 1, (5, 3))
    for e, s in zip(E, S, strict=True):
        lr.observe(e, s)
    W_want, _ = rls_step(
        np.zeros((2, 3)),
        np.eye(3) / 0.5,
        S.mean(0),
        hold_teacher(np.zeros((2, 3)), E.mean(0), S.mean(0), 100.0),
    )
    assert lr.end_episode() and lr.n_updates == 1
    np.testing.assert_allclose(lr.W, W_want)
    np.testing.assert_allclose(lr.act(S[0]), W_want @ S[0])
    assert not lr.end_episode()  # the window was cleared


def test_first_step_at_small_prior_precision_is_the_normalised_lms_step():
    # the correction at s_bar moves by -kappa_hat e_bar (up to lambda / |s_bar|^2)
    lr = TaskErrorRLS(4, 1, kappa_hat=150.0, prior_precision=1e-9)
    s, e = np.array([0.2, 0.5, 0.1, 0.4]), np.array([0.02])
    lr.observe(e, s)
    lr.end_episode()
    np.testing.assert_allclose(lr.act(s), -150.0 * e, rtol=1e-6)


def _hold_toy(ratio: float, n: int = 40) -> np.ndarray:
    """Quasi-static hold: e = (b(s) + W s) / kappa + noise with b(s) = -W* s; three postures
    with different biases in the study's 4-move cycle; kappa_hat = ratio * kappa. Returns the
    largest remaining bias over the postures after each episode, relative to the initial."""
    rng = np.random.default_rng(3)
    kappa, n_s = 150.0, 4
    W_star = np.array([[6.0, -4.0, 3.0, 5.0]])
    postures = np.array([[0.5, 0.3, 0.2, 0.4], [0.3, 0.5, 0.4, 0.2], [0.4, 0.4, 0.3, 0.3]])
    lr = TaskErrorRLS(n_s, 1, kappa_hat=ratio * kappa, prior_precision=0.01)
    err0 = np.abs(postures @ W_star.T).max()
    out = []
    for j in range(n):
        s = postures[(0, 2, 1, 2)[j % 4]] + rng.normal(0, 0.01, n_s)
        e = (lr.act(s) - W_star @ s) / kappa + rng.normal(0, 1e-3, 1)
        lr.observe(e, s)
        lr.end_episode()
        out.append(np.abs(postures @ (lr.W - W_star).T).max() / err0)
    return np.array(out)


def test_hold_model_bias_is_learnt_from_the_task_error_alone():
    # the right stiffness: within 5 % after one 4-move cycle (noise-limited after)
    assert _hold_toy(1.0)[3] < 0.05
    # twice too stiff: overshoots at first (129 % measured), within 20 % after 10 episodes
    r2 = _hold_toy(2.0)
    assert r2[0] > 1.0 and r2[9] < 0.2 and r2[-1] < 0.05
    # half as stiff: every teacher is half the way; the averaging makes it slow (about
    # J^-1/2): still above 10 % after 40 episodes, but decreasing
    rh = _hold_toy(0.5)
    assert rh[-1] > 0.1 and rh[-1] < rh[9] < rh[0]


def test_bad_arguments_raise_naming_them():
    with pytest.raises(ValueError, match="kappa_hat"):
        TaskErrorRLS(4, 1, kappa_hat=0.0, prior_precision=0.1)
    with pytest.raises(ValueError, match="prior_precision"):
        TaskErrorRLS(4, 1, kappa_hat=100.0, prior_precision=-1.0)
    with pytest.raises(ValueError, match="W0"):
        TaskErrorRLS(4, 1, kappa_hat=100.0, prior_precision=0.1, W0=np.zeros((2, 4)))
    with pytest.raises(ValueError, match="n_state"):
        TaskErrorRLS(0, 1, kappa_hat=100.0, prior_precision=0.1)
    lr = TaskErrorRLS(4, 1, kappa_hat=100.0, prior_precision=0.1)
    with pytest.raises(ValueError, match="s must be 4"):
        lr.act(np.ones(3))
    with pytest.raises(ValueError, match="e must be 1"):
        lr.observe(np.ones(2), np.ones(4))
