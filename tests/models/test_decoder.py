"""Decoders of seed 003: the tanh network's pure functions, Levenberg-Marquardt, ridge."""

import numpy as np
import pytest

from hsmmgmr.exceptions import NotFittedError
from hsmmgmr.models.decoder import (
    LinearDecoder,
    MLPDecoder,
    mlp_forward,
    mlp_init,
    mlp_jacobian,
    mlp_loss,
    mlp_n_params,
    mlp_unpack,
    trainlm,
)


def test_forward_matches_explicit_layers():
    sizes = (3, 10, 10, 4)
    th = mlp_init(sizes, 1)
    assert th.size == mlp_n_params(sizes) == 4 * 10 + 11 * 10 + 11 * 4
    X = np.random.default_rng(0).normal(size=(7, 3))
    (W0, b0), (W1, b1), (W2, b2) = mlp_unpack(th, sizes)
    ref = np.tanh(np.tanh(X @ W0 + b0) @ W1 + b1) @ W2 + b2
    np.testing.assert_allclose(mlp_forward(th, X, sizes), ref, rtol=0, atol=1e-14)


def test_jacobian_matches_central_differences():
    sizes = (3, 5, 4, 2)
    rng = np.random.default_rng(2)
    th = rng.normal(size=mlp_n_params(sizes))
    X = rng.uniform(-1, 1, size=(20, 3))
    J = mlp_jacobian(th, X, sizes)
    eps = 1e-6
    Jn = np.column_stack(
        [
            (mlp_forward(th + eps * e, X, sizes) - mlp_forward(th - eps * e, X, sizes)).ravel()
            / (2 * eps)
            for e in np.eye(th.size)
        ]
    )
    np.testing.assert_allclose(J, Jn, atol=1e-8)


def _teacher(noise: float, n: int = 300):
    sizes = (3, 4, 4, 2)
    rng = np.random.default_rng(3)
    th_true = mlp_init(sizes, rng)
    X = rng.uniform(-1, 1, size=(n, 3))
    Y = mlp_forward(th_true, X, sizes)
    return sizes, th_true, X, Y + noise * rng.standard_normal(Y.shape)


@pytest.mark.parametrize("solver", ["trainlm", "minpack"])
def test_lm_reaches_zero_loss_of_a_known_generating_network(solver):
    # Targets produced by a network of the same architecture: the minimum of the loss is 0.
    sizes, _, X, Y = _teacher(0.0)
    dec = MLPDecoder(sizes[1:-1], n_points=None, epochs=200, solver=solver, seed=0).fit(X, Y)
    assert dec.loss_init_ > 0.1
    assert dec.loss_ < 1e-20
    np.testing.assert_allclose(dec.predict(X), Y, atol=1e-9)


def test_lm_reaches_the_noise_floor_with_noisy_targets():
    # With noise of SD s the known minimum is the residual variance of the true network,
    # s^2 (1 - P / m) in expectation for m residuals and P parameters; a fit cannot be worse
    # than the generating parameters nor much better than that bound.
    sizes, th_true, X, Y = _teacher(0.05)
    dec = MLPDecoder(sizes[1:-1], n_points=None, epochs=200, seed=0).fit(X, Y)
    mse_fit = float(np.mean((dec.predict(X) - Y) ** 2))
    mse_true = float(np.mean((mlp_forward(th_true, X, sizes) - Y) ** 2))
    m, p = Y.size, mlp_n_params(sizes)
    assert mse_fit <= mse_true * (1 + 1e-6)
    assert mse_fit >= mse_true * (1 - 2 * p / m)


def test_trainlm_loss_history_decreases_and_solves_linear_least_squares():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(50, 4))
    b = rng.normal(size=50)
    th, info = trainlm(lambda x: A @ x - b, lambda x: A, np.zeros(4), max_epochs=50)
    np.testing.assert_allclose(th, np.linalg.lstsq(A, b, rcond=None)[0], atol=1e-8)
    h = info["loss_history"]
    assert all(b2 <= b1 for b1, b2 in zip(h, h[1:], strict=False))


def test_mlp_loss_is_mean_squared_error():
    sizes = (2, 3, 1)
    th = mlp_init(sizes, 0)
    X = np.ones((4, 2))
    Y = np.zeros((4, 1))
    assert mlp_loss(th, X, Y, sizes) == pytest.approx(
        float(np.mean(mlp_forward(th, X, sizes) ** 2))
    )


def test_mlp_is_seeded():
    rng = np.random.default_rng(5)
    X = rng.normal(size=(400, 3))
    Y = np.column_stack([np.sin(X[:, 0]), X[:, 1] * X[:, 2]])
    a = MLPDecoder(n_points=200, epochs=5, seed=4).fit(X, Y).predict(X)
    b = MLPDecoder(n_points=200, epochs=5, seed=4).fit(X, Y).predict(X)
    np.testing.assert_array_equal(a, b)


def test_linear_decoder_recovers_known_weights():
    rng = np.random.default_rng(1)
    W = rng.normal(size=(7, 4))
    b = rng.normal(size=4)
    X = rng.normal(size=(500, 7))
    dec = LinearDecoder(alpha=0.0).fit(X, X @ W + b)
    np.testing.assert_allclose(dec.coef_, W, atol=1e-12)
    np.testing.assert_allclose(dec.intercept_, b, atol=1e-12)
    # Ridge: the closed form with an unpenalised intercept (augmented normal equations).
    Yn = X @ W + b + 0.1 * rng.standard_normal((500, 4))
    alpha = 5.0
    ridge = LinearDecoder(alpha=alpha).fit(X, Yn)
    Xa = np.column_stack([X, np.ones(500)])
    P = alpha * np.eye(8)
    P[7, 7] = 0.0
    ref = np.linalg.solve(Xa.T @ Xa + P, Xa.T @ Yn)
    np.testing.assert_allclose(ridge.coef_, ref[:7], atol=1e-10)
    np.testing.assert_allclose(ridge.intercept_, ref[7], atol=1e-10)


@pytest.mark.parametrize("cls", [LinearDecoder, MLPDecoder])
def test_feature_count_mismatch_and_not_fitted(cls):
    dec = cls()
    with pytest.raises(NotFittedError):
        dec.predict(np.zeros((1, 3)))
    rng = np.random.default_rng(0)
    dec = cls(**({"epochs": 2, "n_points": 100} if cls is MLPDecoder else {}))
    dec.fit(rng.normal(size=(200, 3)), rng.normal(size=(200, 4)))
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        dec.predict(np.zeros((1, 5)))
    with pytest.raises(ValueError, match="non-finite"):
        dec.predict(np.array([[0.0, np.nan, 0.0]]))


def test_bad_training_input():
    with pytest.raises(ValueError, match="differ in rows"):
        LinearDecoder().fit(np.zeros((5, 2)), np.zeros((4, 1)))
    with pytest.raises(ValueError, match="non-finite"):
        MLPDecoder().fit(np.array([[np.inf, 0.0]] * 300), np.zeros((300, 1)))
    with pytest.raises(ValueError, match="as many residuals"):
        MLPDecoder(n_points=None).fit(np.zeros((10, 2)), np.zeros((10, 1)))
    with pytest.raises(ValueError, match="solver"):
        MLPDecoder(solver="adam")


def test_default_solver_is_trainlm():
    # the module docstring's claim: MLPDecoder trains with trainlm unless told otherwise
    sizes, _, X, Y = _teacher(0.05, n=120)
    kw = {"n_points": None, "epochs": 5, "seed": 0}
    default = MLPDecoder(sizes[1:-1], **kw).fit(X, Y)
    assert default.solver == "trainlm" and default.loss_history_ is not None
    lm = MLPDecoder(sizes[1:-1], solver="trainlm", **kw).fit(X, Y)
    np.testing.assert_array_equal(default.theta_, lm.theta_)
    mp = MLPDecoder(sizes[1:-1], solver="minpack", **kw).fit(X, Y)
    assert mp.loss_history_ is None and not np.array_equal(default.theta_, mp.theta_)
