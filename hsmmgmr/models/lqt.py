"""Finite-horizon linear quadratic tracking (LQT) for the tracking reproduction (docs/method.md §4).

The problem: from a known state ``xi_0`` of a linear system ``xi_{tau+1} = A xi_tau + B u_tau``,
choose ``u_0..u_{H-1}`` to minimise

    sum_{tau=1}^{H} (xi_tau - mu_tau)^T Q_tau (xi_tau - mu_tau) + sum_{tau=0}^{H-1} u_tau^T R u_tau

with a time-varying reference ``mu_tau`` and precision ``Q_tau`` (for the HSMM reproduction: the
moment-matched mixture of the states' Gaussians under the predicted occupancy,
:func:`mixture_reference`). Two solutions, equal to rounding and both tested against the dense
least-squares solution of the stacked problem:

* :func:`lqt_batch` -- the stacked form ``xi = Sx xi_0 + Su u`` (:func:`stacked_dynamics`),
  ``u = (Su^T Q Su + R)^-1 Su^T Q (mu - Sx xi_0)``, all H controls (O((H m)^3));
* :func:`lqt_riccati` -- the backward Riccati recursion of the same cost, O(H n^3): the first
  control ``u_0 = -K_0 xi_0 + k_0`` and the gains. This is what a receding-horizon controller
  needs each tick; the compiled tick of :class:`hsmmgmr.models.tracking.OnlineTracker` runs the
  same recursion (``csrc/hsmm_kernel.cc``), tested against this one.

Pure numpy functions, float64; shapes: n state dims, m control dims, H steps.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "double_integrator",
    "stacked_dynamics",
    "mixture_reference",
    "lqt_batch",
    "lqt_riccati",
    "lqt_lstsq",
]


def double_integrator(n_dof: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``d2x/dt2 = u`` for ``n_dof`` coordinates.

    Parameters
    ----------
    n_dof : number of position coordinates d.
    dt : step [s] (> 0).

    Returns
    -------
    A : (2d, 2d) ``[[I, dt I], [0, I]]``; B : (2d, d) ``[[dt^2/2 I], [dt I]]``, for the state
    ``xi = [x, dx/dt]`` and the control ``u = d2x/dt2`` held over the step.
    """
    if not (isinstance(n_dof, int | np.integer) and n_dof >= 1):
        raise ValueError(f"n_dof must be a positive integer, got {n_dof!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite step > 0 s, got {dt!r}")
    eye = np.eye(n_dof)
    z = np.zeros((n_dof, n_dof))
    A = np.block([[eye, dt * eye], [z, eye]])
    B = np.vstack([0.5 * dt * dt * eye, dt * eye])
    return A, B


def stacked_dynamics(A: ArrayLike, B: ArrayLike, H: int) -> tuple[np.ndarray, np.ndarray]:
    """``[xi_1; ..; xi_H] = Sx xi_0 + Su [u_0; ..; u_{H-1}]``.

    Returns
    -------
    Sx : (H n, n) with block tau ``A^tau``; Su : (H n, H m) with block (tau, s) ``A^(tau-1-s) B``
    for s < tau (block rows and columns numbered from 1 and 0).
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    n, m = B.shape
    Sx = np.zeros((H * n, n))
    Su = np.zeros((H * n, H * m))
    powers = [np.eye(n)]
    for _ in range(H):
        powers.append(A @ powers[-1])
    for tau in range(1, H + 1):
        Sx[(tau - 1) * n : tau * n] = powers[tau]
        for s in range(tau):
            Su[(tau - 1) * n : tau * n, s * m : (s + 1) * m] = powers[tau - 1 - s] @ B
    return Sx, Su


def mixture_reference(
    h: ArrayLike, means: ArrayLike, covs: ArrayLike, offsets: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Moment-matched reference of a Gaussian mixture under time-varying weights.

    ``mu_tau = sum_i h_tau(i) mu_i``, ``Sigma_tau = sum_i h_tau(i) (Sigma_i + mu_i mu_i^T) -
    mu_tau mu_tau^T`` (docs/method.md §4): wide, so of low precision, where the weights spread
    over states far apart (a transition), tight inside one state.

    Parameters
    ----------
    h : (H, K) weights, rows summing to one (the predicted occupancy).
    means : (K, n); covs : (K, n, n).
    offsets : optional (K, n) added to the means (the tracking skill's lead of the reference
        over the measured angles, per state).

    Returns
    -------
    mu : (H, n); cov : (H, n, n), symmetric.
    """
    h = np.asarray(h, dtype=np.float64)
    mu_k = np.asarray(means, dtype=np.float64)
    if offsets is not None:
        mu_k = mu_k + np.asarray(offsets, dtype=np.float64)
    S_k = np.asarray(covs, dtype=np.float64)
    K, n = mu_k.shape
    mu = h @ mu_k
    # centred form sum_i h_i (Sigma_i + (mu_i - mu)(mu_i - mu)^T): the raw second moment minus
    # mu mu^T cancels catastrophically where the means are large against the covariances
    # (joint angles of ~1 rad, velocity variances of 1e-6 rad^2/s^2)
    dm = mu_k[None, :, :] - mu[:, None, :]  # (H, K, n)
    # sum_k h_tk dm_tk dm_tk^T as one batched product (10x faster than the einsum)
    spread = np.matmul(np.swapaxes(dm * h[:, :, None], 1, 2), dm)
    cov = (h @ S_k.reshape(K, n * n)).reshape(-1, n, n) + spread
    return mu, 0.5 * (cov + np.swapaxes(cov, 1, 2))


def _check(A, B, mu, Q, R, xi0):
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    mu = np.asarray(mu, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    xi0 = np.asarray(xi0, dtype=np.float64)
    n, m = B.shape
    H = mu.shape[0]
    if A.shape != (n, n) or mu.shape != (H, n) or Q.shape != (H, n, n) or xi0.shape != (n,):
        raise ValueError(
            f"shapes: A {A.shape}, B {B.shape}, mu {mu.shape}, Q {Q.shape}, xi0 {xi0.shape}; "
            f"expected A (n, n), B (n, m), mu (H, n), Q (H, n, n), xi0 (n,) with n = {n}"
        )
    if H < 1:
        raise ValueError("mu: the horizon H (its rows) must be >= 1")
    if R.shape != (m, m):
        raise ValueError(f"R: expected ({m}, {m}) (the control cost), got {R.shape}")
    return A, B, mu, Q, R, xi0


def lqt_batch(
    A: ArrayLike, B: ArrayLike, mu: ArrayLike, Q: ArrayLike, R: ArrayLike, xi0: ArrayLike
) -> np.ndarray:
    """All H controls of the tracking problem from the stacked normal equations.

    Parameters
    ----------
    A : (n, n); B : (n, m); mu : (H, n) reference of xi_1..xi_H; Q : (H, n, n) their
    precisions; R : (m, m) control cost (positive definite); xi0 : (n,) the start state.

    Returns
    -------
    u : (H, m) ``u_0..u_{H-1}``.
    """
    A, B, mu, Q, R, xi0 = _check(A, B, mu, Q, R, xi0)
    H, n = mu.shape
    m = B.shape[1]
    Sx, Su = stacked_dynamics(A, B, H)
    Qb = np.zeros((H * n, H * n))
    for tau in range(H):
        Qb[tau * n : (tau + 1) * n, tau * n : (tau + 1) * n] = Q[tau]
    Rb = np.kron(np.eye(H), R)
    lhs = Su.T @ Qb @ Su + Rb
    rhs = Su.T @ Qb @ (mu.reshape(-1) - Sx @ xi0)
    return np.linalg.solve(lhs, rhs).reshape(H, m)


def lqt_lstsq(
    A: ArrayLike, B: ArrayLike, mu: ArrayLike, Q: ArrayLike, R: ArrayLike, xi0: ArrayLike
) -> np.ndarray:
    """The oracle: the same H controls as a dense linear least-squares problem
    ``min || [Q^1/2 Su; R^1/2] u - [Q^1/2 (mu - Sx xi_0); 0] ||`` (``numpy.linalg.lstsq``, an
    SVD; no normal equations, no recursion). Shapes as :func:`lqt_batch`."""
    A, B, mu, Q, R, xi0 = _check(A, B, mu, Q, R, xi0)
    H, n = mu.shape
    m = B.shape[1]
    Sx, Su = stacked_dynamics(A, B, H)
    rows, rhs = [], []
    e = mu - (Sx @ xi0).reshape(H, n)
    for tau in range(H):
        L = np.linalg.cholesky(0.5 * (Q[tau] + Q[tau].T))  # Q = L L^T
        rows.append(L.T @ Su[tau * n : (tau + 1) * n])
        rhs.append(L.T @ e[tau])
    Lr = np.linalg.cholesky(0.5 * (R + R.T))
    rows.append(np.kron(np.eye(H), Lr.T))
    rhs.append(np.zeros(H * m))
    u, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    return u.reshape(H, m)


def lqt_riccati(
    A: ArrayLike, B: ArrayLike, mu: ArrayLike, Q: ArrayLike, R: ArrayLike, xi0: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The first control of the tracking problem from the backward Riccati recursion.

    The cost-to-go from step tau is ``xi^T P_tau xi - 2 p_tau^T xi + c``, with ``P_H = Q_H``,
    ``p_H = Q_H mu_H`` and, for tau = H-1..0 (no state cost at tau = 0: xi_0 is given),
    ``S = R + B^T P_{tau+1} B``, ``K_tau = S^-1 B^T P_{tau+1} A``, ``k_tau = S^-1 B^T p_{tau+1}``,
    ``P_tau = Q_tau + A^T P_{tau+1} (A - B K_tau)``, ``p_tau = Q_tau mu_tau + (A - B K_tau)^T
    p_{tau+1}``; the optimal control is ``u_tau = -K_tau xi_tau + k_tau``.

    Parameters
    ----------
    As :func:`lqt_batch`.

    Returns
    -------
    u0 : (m,) the first control; K0 : (m, n) and k0 : (m,) its feedback gain and feedforward.
    """
    A, B, mu, Q, R, xi0 = _check(A, B, mu, Q, R, xi0)
    H = mu.shape[0]
    P = Q[H - 1].copy()
    p = Q[H - 1] @ mu[H - 1]
    for tau in range(H - 1, -1, -1):
        PB = P @ B
        S = R + B.T @ PB
        Kt = np.linalg.solve(S, PB.T @ A)
        kt = np.linalg.solve(S, B.T @ p)
        if tau == 0:
            return -Kt @ xi0 + kt, Kt, kt
        Acl = A - B @ Kt
        P = Q[tau - 1] + A.T @ P @ Acl
        P = 0.5 * (P + P.T)
        p = Q[tau - 1] @ mu[tau - 1] + Acl.T @ p
    raise AssertionError("unreachable")  # H >= 1 returns in the loop
