"""Gaussian building blocks shared by the GMM and the HSMM (numpy, float64).

One function per piece of maths, used by both models:

* :func:`log_gaussian` -- ``log N(x_n; mu_k, Sigma_k)`` of a batch of samples (GMM E-step,
  GMM-GMR weights);
* :func:`whiten` and :func:`whitened_log_density` -- the same density for ONE vector at a time,
  with the inverse Cholesky factors of all components precomputed and stacked so that one
  matrix-vector product gives every Mahalanobis vector (the HSMM's online filter, one control
  tick; :func:`stack_whitened` puts several models' factors into one product);
* :func:`ridge` -- the covariance regularisation relative to the per-column data variance;
* :func:`kmeans_pp_labels` -- k-means++ seeding and Lloyd iterations on standardised data.

The JAX log-density of the batch HSMM kernels is :func:`hsmmgmr.models._hsmm_ops.gaussian_logpdf`
(it runs inside jit and cannot share numpy code).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import scipy.linalg

__all__ = [
    "LOG2PI",
    "WhitenedGaussians",
    "kmeans_pp_labels",
    "log_gaussian",
    "ridge",
    "stack_whitened",
    "training_ridge",
    "whiten",
    "whitened_log_density",
]

LOG2PI = math.log(2.0 * math.pi)


def log_gaussian(X: np.ndarray, means: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """Log-density of every sample under every Gaussian component.

    Parameters
    ----------
    X : (N, D) samples.
    means : (K, D) component means.
    covs : (K, D, D) SPD covariances.

    Returns
    -------
    (N, K) array of ``log N(x_n; mu_k, Sigma_k)`` [nats].

    Raises
    ------
    ValueError
        If a covariance is not positive definite (Cholesky fails).
    """
    X = np.asarray(X, dtype=np.float64)
    K, D = means.shape
    out = np.empty((X.shape[0], K))
    for k in range(K):
        try:
            L = np.linalg.cholesky(covs[k])
        except np.linalg.LinAlgError as exc:
            raise ValueError(f"covs[{k}] is not positive definite; increase reg_covar") from exc
        # Mahalanobis distance through a triangular solve: stable, no explicit inverse.
        z = scipy.linalg.solve_triangular(L, (X - means[k]).T, lower=True)
        log_det = 2.0 * np.sum(np.log(np.diag(L)))
        out[:, k] = -0.5 * (D * LOG2PI + log_det + np.sum(z * z, axis=0))
    return out


class WhitenedGaussians(NamedTuple):
    """K Gaussians prepared for one-vector-at-a-time evaluation.

    With ``W_k = L_k^{-1}`` (``Sigma_k = L_k L_k^T``) and a centre ``c`` (the mean of the
    means), ``y_k = W_k (x - mu_k) = W_k (x - c) - W_k (mu_k - c)``: one (K D, D) product for
    all components, and centring keeps ``W_k x`` and ``W_k mu_k`` of the size of ``y_k``.

    Attributes
    ----------
    centre : (D,) ``c``.
    W : (K D, D) the stacked ``W_k``.
    W_mu : (K D,) the stacked ``W_k (mu_k - c)``.
    const : (K,) ``-0.5 (D log 2 pi + log det Sigma_k)``; (sum K_i,) once stacked.
    """

    centre: np.ndarray
    W: np.ndarray
    W_mu: np.ndarray
    const: np.ndarray


def whiten(means: np.ndarray, covs: np.ndarray) -> WhitenedGaussians:
    """Precompute :class:`WhitenedGaussians` for means (K, D) and SPD covariances (K, D, D).

    Raises
    ------
    numpy.linalg.LinAlgError
        If a covariance is not positive definite.
    """
    K, D = means.shape
    W = np.empty((K, D, D))
    logdet = np.empty(K)
    for k in range(K):
        L = np.linalg.cholesky(covs[k])
        W[k] = scipy.linalg.solve_triangular(L, np.eye(D), lower=True)
        logdet[k] = 2.0 * np.sum(np.log(np.diag(L)))
    c = means.mean(0)
    return WhitenedGaussians(
        centre=c,
        W=np.ascontiguousarray(W.reshape(K * D, D)),
        W_mu=np.einsum("kde,ke->kd", W, means - c).reshape(K * D),
        const=-0.5 * (D * LOG2PI + logdet),
    )


def stack_whitened(members: Sequence[WhitenedGaussians]) -> WhitenedGaussians:
    """Several models' factors (same D, any K_i) as one: ``const`` becomes (sum K_i,), in
    member order, one shared centre.

    ``W (mu - c') = W (mu - c) + W (c - c')`` re-centres each member on the common ``c'``.
    """
    c = np.mean([g.centre for g in members], axis=0)
    return WhitenedGaussians(
        centre=c,
        W=np.concatenate([g.W for g in members]),
        W_mu=np.concatenate([g.W_mu + g.W @ (g.centre - c) for g in members]),
        const=np.concatenate([g.const for g in members]),
    )


def whitened_log_density(x: np.ndarray, g: WhitenedGaussians) -> np.ndarray:
    """``log N(x; mu_k, Sigma_k)`` of one vector x (D,) under every component: the shape of
    ``g.const`` ((K,); (sum K_i,) for stacked factors)."""
    y = g.W @ (x - g.centre)
    y -= g.W_mu
    y *= y
    return g.const - 0.5 * y.reshape(g.const.shape + (x.shape[0],)).sum(-1)


def whitened_log_densities(X: np.ndarray, g: WhitenedGaussians) -> np.ndarray:
    """:func:`whitened_log_density` of every row of X (T, D): (T, K), one GEMM."""
    T, D = X.shape
    y = (X - g.centre) @ g.W.T
    y -= g.W_mu
    y = y.reshape(T, -1, D)
    # einsum's sum of squares: half the time of squaring and reducing the short last axis
    return g.const - 0.5 * np.einsum("tkd,tkd->tk", y, y)


def ridge(X: np.ndarray, reg_covar: float) -> np.ndarray:
    """Covariance ridge relative to the per-column data variance.

    Parameters
    ----------
    X : (N, D) data.
    reg_covar : relative regularisation (dimensionless, >= 0).

    Returns
    -------
    (D,) ``reg_covar * v`` with ``v_d = var(X[:, d])``; a column of zero variance uses
    ``max(1, mean(v))`` instead so that the ridge is > 0 wherever ``reg_covar`` is. Relative
    regularisation makes the result independent of each column's units.
    """
    var = np.var(X, axis=0)
    fallback = max(1.0, float(np.mean(var)))
    var = np.where(var > 0.0, var, fallback)
    return reg_covar * var


def training_ridge(X: np.ndarray, reg_covar: float) -> np.ndarray:
    """The (D,) ridge EM adds at every M-step: :func:`ridge`, with ``reg_covar = 0`` replaced by
    ``1e3 * eps`` (a floor at float64 resolution, so that a degenerate covariance never makes the
    Cholesky factorisation fail)."""
    return ridge(X, reg_covar if reg_covar > 0.0 else 1e3 * np.finfo(np.float64).eps)


def kmeans_pp_labels(
    X: np.ndarray, n_clusters: int, rng: np.random.Generator, max_iter: int = 20
) -> np.ndarray:
    """k-means++ seeding followed by Lloyd iterations on standardised data; hard labels.

    Parameters
    ----------
    X : (N, D) data (each column is standardised first, so no column dominates the distances
        by its units; constant columns are only centred).
    n_clusters : K (<= N).
    rng : random generator (the only source of randomness; same seed -> same labels).
    max_iter : maximum number of Lloyd iterations (they stop earlier when no label changes).

    Returns
    -------
    (N,) integer labels in ``0..K-1``.
    """
    N = X.shape[0]
    scale = np.std(X, axis=0)
    Z = (X - X.mean(axis=0)) / np.where(scale > 0, scale, 1.0)
    centres = np.empty((n_clusters, Z.shape[1]))
    centres[0] = Z[rng.integers(N)]
    d2 = np.sum((Z - centres[0]) ** 2, axis=1)
    for k in range(1, n_clusters):
        total = d2.sum()
        # Duplicate points: all distances zero -> pick uniformly.
        p = d2 / total if total > 0 else np.full(N, 1.0 / N)
        centres[k] = Z[rng.choice(N, p=p)]
        d2 = np.minimum(d2, np.sum((Z - centres[k]) ** 2, axis=1))
    labels = np.zeros(N, dtype=np.int64)
    for it in range(max_iter):
        dist = np.sum((Z[:, None, :] - centres[None]) ** 2, axis=2)
        new = np.argmin(dist, axis=1)
        if it > 0 and np.array_equal(new, labels):
            break
        labels = new
        for k in range(n_clusters):
            members = Z[labels == k]
            if members.shape[0]:
                centres[k] = members.mean(axis=0)
    return labels
