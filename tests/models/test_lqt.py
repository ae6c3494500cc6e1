"""Linear quadratic tracking (hsmmgmr.models.lqt) against the dense least-squares solution of the
stacked problem, and the reference of the tracking reproduction against its definition."""

from __future__ import annotations

import numpy as np
import pytest

from hsmmgmr.models.lqt import (
    double_integrator,
    lqt_batch,
    lqt_lstsq,
    lqt_riccati,
    mixture_reference,
    stacked_dynamics,
)


def _spd(rng, n, scale=1.0):
    B = rng.normal(0, 1, (n, n))
    return scale * (B @ B.T + 0.1 * np.eye(n))


def _problem(rng, n, m, H, generic=True, dt=0.05):
    if generic:
        # a random rotation, slightly contracting: A^H stays of order 1, so the stacked
        # problem is as well conditioned as the tracker's
        A = 0.98 * np.linalg.qr(rng.normal(0, 1, (n, n)))[0]
        B = rng.normal(0, 1, (n, m))
    else:
        A, B = double_integrator(m, dt)
    mu = rng.normal(0, 1, (H, n))
    Q = np.stack([_spd(rng, n) for _ in range(H)])
    R = _spd(rng, m, 0.1)
    xi0 = rng.normal(0, 1, n)
    return A, B, mu, Q, R, xi0


def test_double_integrator_is_exact():
    """A constant acceleration held over dt moves the state exactly as x + v dt + a dt^2/2."""
    A, B = double_integrator(3, 0.02)
    x, v, a = np.array([1.0, -2, 0.5]), np.array([0.3, 0.1, -1]), np.array([2.0, -4, 1])
    nxt = A @ np.concatenate([x, v]) + B @ a
    np.testing.assert_allclose(nxt[:3], x + v * 0.02 + 0.5 * a * 0.02**2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(nxt[3:], v + a * 0.02, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="dt"):
        double_integrator(2, 0.0)
    with pytest.raises(ValueError, match="n_dof"):
        double_integrator(0, 0.1)


def test_stacked_dynamics_equals_rollout():
    rng = np.random.default_rng(0)
    A, B, *_ = _problem(rng, 4, 2, 5)
    Sx, Su = stacked_dynamics(A, B, 5)
    xi0, u = rng.normal(0, 1, 4), rng.normal(0, 1, (5, 2))
    xi, out = xi0, []
    for t in range(5):
        xi = A @ xi + B @ u[t]
        out.append(xi)
    np.testing.assert_allclose(Sx @ xi0 + Su @ u.reshape(-1), np.concatenate(out), atol=1e-12)


@pytest.mark.parametrize("generic", [True, False])
@pytest.mark.parametrize("n_m_H", [(2, 1, 1), (4, 2, 6), (6, 3, 15), (14, 7, 40)])
def test_batch_and_riccati_equal_dense_least_squares(n_m_H, generic):
    """The stacked normal equations, the Riccati recursion's first control and the SVD least
    squares of the stacked problem agree (1e-9), for random systems and the double integrator
    (the tracker's, up to the 7-joint skill's size)."""
    n, m, H = n_m_H
    if not generic and n != 2 * m:
        pytest.skip("the double integrator has n = 2 m")
    rng = np.random.default_rng(n * 100 + H)
    prob = _problem(rng, n, m, H, generic)
    ref = lqt_lstsq(*prob)
    u = lqt_batch(*prob)
    u0, K0, k0 = lqt_riccati(*prob)
    scale = max(1.0, np.abs(ref).max())
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(u0, ref[0], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(-K0 @ prob[-1] + k0, u0, atol=1e-12 * scale)


def test_riccati_is_the_minimum():
    """The least-squares oracle is a minimum of the cost: perturbing any control raises it."""
    rng = np.random.default_rng(5)
    A, B, mu, Q, R, xi0 = _problem(rng, 4, 2, 8, generic=False)
    Sx, Su = stacked_dynamics(A, B, 8)

    def cost(u):
        xi = (Sx @ xi0 + Su @ u.reshape(-1)).reshape(8, 4)
        e = xi - mu
        return float(np.einsum("ti,tij,tj->", e, Q, e) + np.einsum("ti,ij,tj->", u, R, u))

    u = lqt_lstsq(A, B, mu, Q, R, xi0)
    c0 = cost(u)
    for _ in range(20):
        du = 1e-3 * rng.normal(0, 1, u.shape)
        assert cost(u + du) > c0


def test_lqt_rejects_bad_shapes():
    rng = np.random.default_rng(1)
    A, B, mu, Q, R, xi0 = _problem(rng, 4, 2, 3)
    with pytest.raises(ValueError, match="R"):
        lqt_riccati(A, B, mu, Q, np.eye(3), xi0)
    with pytest.raises(ValueError, match="shapes"):
        lqt_batch(A, B, mu, Q[:2], R, xi0)
    with pytest.raises(ValueError, match="horizon"):
        lqt_riccati(A, B, mu[:0], Q[:0], R, xi0)


def test_mixture_reference_is_moment_matching():
    """mu and Sigma of the mixture sum_i h(i) N(mu_i + o_i, Sigma_i), checked by sampling-free
    definitions: the mean and covariance of the mixture computed state by state."""
    rng = np.random.default_rng(2)
    K, n, H = 4, 3, 5
    means = rng.normal(0, 1, (K, n))
    covs = np.stack([_spd(rng, n) for _ in range(K)])
    off = rng.normal(0, 0.1, (K, n))
    h = rng.dirichlet(np.ones(K), size=H)
    mu, cov = mixture_reference(h, means, covs, off)
    for t in range(H):
        m = sum(h[t, i] * (means[i] + off[i]) for i in range(K))
        S = sum(
            h[t, i] * (covs[i] + np.outer(means[i] + off[i] - m, means[i] + off[i] - m))
            for i in range(K)
        )
        np.testing.assert_allclose(mu[t], m, atol=1e-12)
        np.testing.assert_allclose(cov[t], S, atol=1e-12)
    # a one-hot row is the state itself
    mu1, cov1 = mixture_reference(np.eye(K)[[2]], means, covs)
    np.testing.assert_allclose(mu1[0], means[2], atol=0)
    np.testing.assert_allclose(cov1[0], covs[2], atol=1e-14)


@pytest.mark.usefixtures("hsmm_kernel")
@pytest.mark.parametrize("n_m_H", [(2, 1, 1), (4, 2, 6), (6, 3, 15), (14, 7, 40)])
def test_compiled_riccati_equals_numpy(n_m_H):
    """The kernel's lqt_first (the tracker's compiled tick) = lqt_riccati's first control
    (1e-12 relative), on random systems and the double integrator; a non-positive-definite R
    is a ValueError."""
    from hsmmgmr.models import _ffi

    n, m, H = n_m_H
    for generic in (True, False):
        if not generic and n != 2 * m:
            continue
        rng = np.random.default_rng(3 * n + H)
        prob = _problem(rng, n, m, H, generic)
        u = np.empty(m)
        _ffi.kernel().lqt_first(*(np.ascontiguousarray(a) for a in prob), u)
        ref = lqt_riccati(*prob)[0]
        np.testing.assert_allclose(u, ref, rtol=0, atol=1e-12 * max(1.0, np.abs(ref).max()))
    A, B, mu, Q, R, xi0 = _problem(np.random.default_rng(0), 4, 2, 3)
    with pytest.raises(ValueError, match="positive definite"):
        _ffi.kernel().lqt_first(A, B, mu, Q, -np.eye(2), xi0, np.empty(2))


@pytest.mark.usefixtures("hsmm_kernel")
def test_compiled_spd_inverse_equals_numpy():
    """The kernel's Cholesky inverses (the tracker's precisions) = numpy.linalg.inv (1e-12
    relative to the inverse's size), symmetric; a matrix that is not PD is named."""
    from hsmmgmr.models import _ffi

    rng = np.random.default_rng(4)
    S = np.stack([_spd(rng, 14) for _ in range(30)])
    out = np.empty_like(S)
    _ffi.kernel().spd_inverse(S, out)
    ref = np.linalg.inv(S)
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_array_equal(out, np.swapaxes(out, 1, 2))
    S[7] = -np.eye(14)
    with pytest.raises(ValueError, match="matrix 7 is not positive definite"):
        _ffi.kernel().spd_inverse(S, out)
