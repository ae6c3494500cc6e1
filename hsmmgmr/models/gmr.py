"""Gaussian conditioning and Gaussian mixture regression (paper eqs. 20-21).

Small pure numpy functions; the HSMM and the GMM both call them. For a mixture with
component weights ``h_t(i)`` (from an HSMM forward pass or from GMM responsibilities) the
prediction at input ``x_t`` is

    y*_t = sum_i h_t(i) [mu_i^y + Sigma_i^{yx} (Sigma_i^{xx})^{-1} (x_t - mu_i^x)]          (20)

and its covariance, by the law of total covariance (centred),

    Sigma*_t = sum_i h_t(i) [Sigma_i^{y|x} + (m_i - y*_t)(m_i - y*_t)^T],                   (21)

with ``Sigma_i^{y|x} = Sigma_i^{yy} - Sigma_i^{yx} (Sigma_i^{xx})^{-1} Sigma_i^{xy}`` and
``m_i`` the conditional mean of component ``i``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike


class ConditionalFactors(NamedTuple):
    """Per-component regression factors, precomputed once for fixed ``in_dims``/``out_dims``.

    Attributes
    ----------
    mu_x : (K, Din) input means.
    mu_y : (K, Dout) output means.
    gain : (K, Dout, Din) ``Sigma^{yx} (Sigma^{xx})^{-1}``.
    cond_cov : (K, Dout, Dout) ``Sigma^{y|x}`` (symmetrised).
    """

    mu_x: np.ndarray
    mu_y: np.ndarray
    gain: np.ndarray
    cond_cov: np.ndarray


def _as_dims(dims: ArrayLike, n_dims: int, name: str) -> np.ndarray:
    idx = np.atleast_1d(np.asarray(dims))
    if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(
            f"{name} must be a non-empty sequence of integer column indices, got {dims!r}"
        )
    if np.any(idx < 0) or np.any(idx >= n_dims):
        raise ValueError(
            f"{name}={idx.tolist()} out of range for data with {n_dims} columns "
            f"(valid indices are 0..{n_dims - 1})"
        )
    if np.unique(idx).size != idx.size:
        raise ValueError(f"{name}={idx.tolist()} contains repeated indices")
    return idx


def conditional_factors(
    means: ArrayLike, covs: ArrayLike, in_dims: ArrayLike, out_dims: ArrayLike
) -> ConditionalFactors:
    """Precompute the Gaussian conditioning of every component.

    Parameters
    ----------
    means : (K, D) component means.
    covs : (K, D, D) component covariances (symmetric positive definite).
    in_dims, out_dims : sequences of column indices (disjoint).

    Returns
    -------
    ConditionalFactors
    """
    means = np.asarray(means, dtype=np.float64)
    covs = np.asarray(covs, dtype=np.float64)
    if means.ndim != 2 or covs.shape != means.shape + (means.shape[1],):
        raise ValueError(
            f"means must be (K, D) and covs (K, D, D); got {means.shape} and {covs.shape}"
        )
    D = means.shape[1]
    i_in = _as_dims(in_dims, D, "in_dims")
    i_out = _as_dims(out_dims, D, "out_dims")
    if np.intersect1d(i_in, i_out).size:
        raise ValueError(f"in_dims {i_in.tolist()} and out_dims {i_out.tolist()} must not overlap")
    s_xx = covs[:, i_in][:, :, i_in]
    s_yx = covs[:, i_out][:, :, i_in]
    s_yy = covs[:, i_out][:, :, i_out]
    K = means.shape[0]
    gain = np.empty((K, i_out.size, i_in.size))
    for k in range(K):
        # Cholesky solve: Sigma_xx is SPD by construction (regularised in training).
        try:
            c = scipy.linalg.cho_factor(s_xx[k], lower=True)
        except np.linalg.LinAlgError:
            raise ValueError(
                f"covs[{k}] restricted to in_dims {i_in.tolist()} is not positive definite; "
                "regularise the covariances (add a small multiple of the identity)"
            ) from None
        gain[k] = scipy.linalg.cho_solve(c, s_yx[k].T).T
    cond = s_yy - np.einsum("koi,kpi->kop", gain, s_yx)
    cond = 0.5 * (cond + np.swapaxes(cond, 1, 2))
    return ConditionalFactors(means[:, i_in], means[:, i_out], gain, cond)


def contracting_factors(factors: ConditionalFactors) -> ConditionalFactors:
    """The nearest factors whose every linear field ``dx/dt = m_i(x)`` is contracting.

    For a regression whose output is the time derivative of its input (``dq* = GMR(q)``, so
    Din = Dout), each component's conditional mean ``m_i(x) = mu_i^y + G_i (x - mu_i^x)`` is a
    linear vector field; integrated, it converges when the symmetric part of ``G_i`` is
    negative semi-definite and diverges along any direction where it is positive (contraction
    analysis, Lohmiller & Slotine 1998, Automatica 34(6)). Gains fitted from a few
    demonstrations often have such directions (measured on the box task: |dq*| 0.8 -> 2.0
    rad/s within 1.3 s once the arm had been pushed off the demonstrated path). Each gain is
    replaced by the nearest (Frobenius) matrix with a negative semi-definite symmetric part:
    the skew part is kept and the positive eigenvalues of the symmetric part are set to 0.
    Gains that are already contracting are unchanged; means and conditional covariances are
    kept, so along the demonstrations (``x`` near ``mu_i^x``) the prediction changes little.

    Parameters
    ----------
    factors : from :func:`conditional_factors`, with square gains (K, D, D).

    Returns
    -------
    ConditionalFactors with the projected ``gain``.
    """
    G = np.asarray(factors.gain, dtype=np.float64)
    if G.ndim != 3 or G.shape[1] != G.shape[2]:
        raise ValueError(
            f"contracting gains need a regression of a velocity on its own position (square "
            f"gains), got gains of shape {G.shape}"
        )
    sym = 0.5 * (G + np.swapaxes(G, 1, 2))
    lam, V = np.linalg.eigh(sym)
    sym_neg = np.einsum("kij,kj,klj->kil", V, np.minimum(lam, 0.0), V)
    return factors._replace(gain=(G - sym) + sym_neg)


def gaussian_conditional(
    mean: ArrayLike, cov: ArrayLike, in_dims: ArrayLike, out_dims: ArrayLike, x: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form conditional ``p(y | x)`` of one Gaussian.

    Parameters
    ----------
    mean : (D,), cov : (D, D), x : (Din,) or (T, Din).

    Returns
    -------
    mu : (Dout,) or (T, Dout); cov : (Dout, Dout).
    """
    f = conditional_factors(np.asarray(mean)[None], np.asarray(cov)[None], in_dims, out_dims)
    x = np.asarray(x, dtype=np.float64)
    mu = f.mu_y[0] + (x - f.mu_x[0]) @ f.gain[0].T
    return mu, f.cond_cov[0]


def mixture_regression(
    weights: ArrayLike,
    x: ArrayLike,
    factors: ConditionalFactors,
    return_cov: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """GMR prediction (eqs. 20-21) for given component weights.

    Parameters
    ----------
    weights : (T, K) non-negative, rows summing to one (e.g. HSMM ``h_t``).
    x : (T, Din) inputs.
    factors : from :func:`conditional_factors`.
    return_cov : also return the (T, Dout, Dout) conditional covariance.

    Returns
    -------
    y : (T, Dout), and cov : (T, Dout, Dout) if ``return_cov``.
    """
    weights = np.asarray(weights, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[None]
    if weights.ndim == 1:
        weights = weights[None]
    K = factors.mu_x.shape[0]
    if weights.shape != (x.shape[0], K) or x.shape[1] != factors.mu_x.shape[1]:
        raise ValueError(
            f"weights must be (T, {K}) and x (T, {factors.mu_x.shape[1]}); "
            f"got weights {weights.shape} and x {x.shape}"
        )
    if not (np.all(np.isfinite(weights)) and np.all(np.isfinite(x))):
        bad = "weights" if not np.all(np.isfinite(weights)) else "x"
        row = int(np.argwhere(~np.isfinite(weights if bad == "weights" else x))[0, 0])
        raise ValueError(f"{bad} has a non-finite value at row {row}")
    if np.any(weights < 0) or np.any(np.abs(weights.sum(axis=1) - 1.0) > 1e-6):
        raise ValueError("weights must be non-negative with rows summing to one")
    # (T, K, Dout) per-component conditional means.
    m = factors.mu_y[None] + np.einsum(
        "koi,tki->tko", factors.gain, x[:, None, :] - factors.mu_x[None]
    )
    y = np.einsum("tk,tko->to", weights, m)
    if not return_cov:
        return y
    # Centred form of eq. (21): no cancellation, PSD by construction.
    dm = m - y[:, None, :]
    cov = np.einsum("tk,kop->top", weights, factors.cond_cov) + np.einsum(
        "tk,tko,tkp->top", weights, dm, dm
    )
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    return y, cov
