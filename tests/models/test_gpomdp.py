"""GPOMDP / on-line GARB (seed 002, appendix B) against closed-form references."""

import numpy as np
import pytest

from hsmmgmr.models.gpomdp import (
    GPOMDP,
    log_likelihood_grad,
    policy_mean_std,
    trace_update,
)


def _log_pi(W, s, a, c=1.0):
    mu, sigma = policy_mean_std(W, s, c)
    return float(np.sum(-0.5 * ((a - mu) / sigma) ** 2 - np.log(sigma) - 0.5 * np.log(2 * np.pi)))


def test_log_likelihood_grad_matches_central_differences():
    rng = np.random.default_rng(0)
    W = rng.normal(size=(3, 9))
    s = rng.uniform(0, 1, 8)
    a = rng.normal(size=3)
    g = log_likelihood_grad(W, s, a, sigma_scale=2.0)
    num = np.zeros_like(W)
    h = 1e-6
    for idx in np.ndindex(W.shape):
        Wp, Wm = W.copy(), W.copy()
        Wp[idx] += h
        Wm[idx] -= h
        num[idx] = (_log_pi(Wp, s, a, 2.0) - _log_pi(Wm, s, a, 2.0)) / (2 * h)
    np.testing.assert_allclose(g, num, rtol=1e-6, atol=1e-7)


def _toy(w, ws, c, n, rng, beta):
    """Linear-Gaussian bandit: s ~ U(0.5, 1.5)^2, a ~ N(w.s, sigma), r = -(a - c.s)^2.

    Returns the GPOMDP estimates (r - b) D per step at fixed parameters (no update)."""
    W = np.array([[w[0], w[1], ws]])
    D = np.zeros_like(W)
    b = 0.0
    est = np.zeros((n, 3))
    for t in range(1, n + 1):
        s = rng.uniform(0.5, 1.5, 2)
        mu, sigma = policy_mean_std(W, s)
        a = mu + sigma * rng.standard_normal(1)
        r = float(-((a[0] - c @ s) ** 2))
        D = trace_update(D, log_likelihood_grad(W, s, a), beta)
        b = b + (r - b) / t
        est[t - 1] = ((r - b) * D).ravel()
    return est


@pytest.mark.parametrize("beta", [0.0, 0.5])
def test_gradient_estimate_matches_analytic_within_monte_carlo_error(beta):
    # J(w, ws) = -E[((w - c).s)^2] - sigma^2, E[s s^T] = diag(1 + 1/12) + offdiag 1.
    w, ws, c = np.array([0.3, -0.2]), 0.4, np.array([1.0, 0.5])
    Ess = np.full((2, 2), 1.0) + np.eye(2) / 12.0
    sig = 1.0 / (1.0 + np.exp(-ws))
    grad = np.concatenate([-2.0 * Ess @ (w - c), [-2.0 * sig * sig * (1.0 - sig)]])
    est = _toy(w, ws, c, 60_000, np.random.default_rng(1), beta)[1000:]
    mean = est.mean(axis=0)
    # the trace makes successive terms correlated: standard error from batch means
    batches = est[: (len(est) // 100) * 100].reshape(100, -1, 3).mean(axis=1)
    se = batches.std(axis=0, ddof=1) / np.sqrt(100)
    assert np.all(np.abs(mean - grad) < 4.0 * se + 1e-3), (mean, grad, se)
    # and the estimate is informative (not a zero-mean noise that trivially passes)
    assert np.all(np.abs(grad[:2]) > 4.0 * se[:2])


def test_a_few_hundred_updates_improve_the_return():
    c = np.array([1.0, 0.5])
    learner = GPOMDP(2, 1, alpha_p=0.02, beta=0.0, seed=3)
    rng = np.random.default_rng(4)

    def expected_return(W):
        Ess = np.full((2, 2), 1.0) + np.eye(2) / 12.0
        d = W[0, :2] - c
        sig = 1.0 / (1.0 + np.exp(-W[0, 2]))
        return -(d @ Ess @ d) - sig**2

    j0 = expected_return(learner.W)
    for _ in range(400):
        s = rng.uniform(0.5, 1.5, 2)
        a = learner.act(s)
        learner.update(-((a[0] - c @ s) ** 2))
    assert expected_return(learner.W) > j0 + 0.5 * (0.0 - j0)


def test_phase_baselines_are_separate_running_means():
    learner = GPOMDP(1, 1, alpha_p=1e-9, n_baselines=2, seed=0)
    for k, r in enumerate([1.0, 10.0, 3.0, 20.0]):
        learner.act([1.0])
        learner.update(r, phase=k % 2)
    np.testing.assert_allclose(learner.baselines, [2.0, 15.0])


@pytest.mark.parametrize("alpha", [0.0, -1e-3, float("nan")])
def test_non_positive_step_raises_naming_alpha_p(alpha):
    with pytest.raises(ValueError, match="alpha_p"):
        GPOMDP(8, 3, alpha_p=alpha)


def test_bad_beta_and_state_raise():
    with pytest.raises(ValueError, match="beta"):
        GPOMDP(8, 3, alpha_p=1e-6, beta=1.0)
    g = GPOMDP(8, 3, alpha_p=1e-6)
    with pytest.raises(ValueError, match="8 finite"):
        g.act(np.ones(4))
    with pytest.raises(ValueError, match="act"):
        GPOMDP(2, 1, alpha_p=1e-3).update(1.0)


def _delayed_toy(beta, n, rng, lag=10, g_now=1.0, g_late=-2.0, sigma=0.5):
    """Constant state s = 1, a_t ~ N(w, sigma) with w = 0, reward r_t = g_now a_t +
    g_late a_{t-lag} + noise: an action that pays now and costs more ``lag`` steps later (the
    robot hurrying towards the target, then the person's correction). Returns the GPOMDP
    estimates (r - b) D of the mean weight, per step."""
    W = np.array([[0.0, np.log(sigma / (1.0 - sigma))]])
    s = np.ones(1)
    a_hist = np.zeros(lag + 1)
    D = np.zeros_like(W)
    b = 0.0
    est = np.zeros(n)
    for t in range(1, n + 1):
        mu, sig = policy_mean_std(W, s)
        a = mu + sig * rng.standard_normal(1)
        a_hist = np.roll(a_hist, 1)
        a_hist[0] = a[0]
        r = g_now * a_hist[0] + g_late * a_hist[lag] + 0.1 * rng.standard_normal()
        D = trace_update(D, log_likelihood_grad(W, s, a), beta)
        b = b + (r - b) / t
        est[t - 1] = (r - b) * D[0, 0]
    return est


@pytest.mark.parametrize("beta", [0.99**20, 0.99])
def test_trace_credits_delayed_reward_by_beta_to_the_lag(beta):
    # The average reward's gradient in w is g_now + g_late = -1; GPOMDP's expectation is
    # sum_k beta^k g_k = g_now + beta^lag g_late (closed form: E[r_t e_{t-k}] = g_k).
    # A trace of 0.99 per 5-ms tick (0.82 per 0.1-s decision, the study's default)
    # gives +0.73: the wrong sign; 0.99 per decision (appendix B's step) gives -0.81.
    est = _delayed_toy(beta, 30_000, np.random.default_rng(0))[500:]
    expect = 1.0 + beta**10 * -2.0
    # batch means longer than the trace's memory (100 steps at 0.99) for the standard error
    batches = est[: (len(est) // 20) * 20].reshape(20, -1).mean(axis=1)
    se = batches.std(ddof=1) / np.sqrt(20)
    assert abs(est.mean() - expect) < 4.0 * se, (est.mean(), expect, se)
    assert abs(expect) > 6.0 * se  # informative: the sign is resolved
    assert np.sign(est.mean()) == (1.0 if beta < 0.9 else -1.0)
