"""Parameter pytrees of the models (NamedTuples of arrays; numpy on the public side).

Conventions of the HSMM (docs/method.md section 3): ``trans[j, i] = P(next state i | state j)``
with a zero diagonal; durations are Gaussians ``(dur_mean[i], dur_var[i])`` evaluated at the
integers ``d = 1..d_max`` and normalised; emissions are full-covariance Gaussians.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class HSMMParams(NamedTuple):
    """Parameters of an explicit-duration HSMM with ``K`` states on ``D``-dimensional data.

    Attributes
    ----------
    init : (K,) initial state probabilities ``pi``.
    trans : (K, K) transition matrix, ``trans[j, i] = P(next i | j)``, zero diagonal, rows sum to 1.
    dur_mean : (K,) mean of the Gaussian duration of each state, in samples.
    dur_var : (K,) variance of the Gaussian duration of each state, in samples^2.
    means : (K, D) emission means.
    covs : (K, D, D) emission covariances (symmetric positive definite).
    """

    init: np.ndarray
    trans: np.ndarray
    dur_mean: np.ndarray
    dur_var: np.ndarray
    means: np.ndarray
    covs: np.ndarray


class DurationTables(NamedTuple):
    """Duration pmf and the quantities the scaled recursions need, laid out (d_max, K).

    Attributes
    ----------
    pmf : (d_max, K) ``p_i(d)``, row ``d - 1``.
    hazard : (d_max, K) ``p_i(d) / S_i(d)`` with the survival ``S_i(d) = sum_{d' >= d} p_i(d')``
        (0 where ``S_i(d) = 0``).
    cont : (d_max - 1, K) ``S_i(d + 1) / S_i(d)`` for ``d = 1..d_max-1`` (probability that a
        segment that has lasted ``d`` samples goes on).
    """

    pmf: np.ndarray
    hazard: np.ndarray
    cont: np.ndarray


class HSMMTables(NamedTuple):
    """Everything the forward/backward kernels read: chain + duration tables."""

    init: np.ndarray
    trans: np.ndarray
    pmf: np.ndarray
    hazard: np.ndarray
    cont: np.ndarray


class HSMMStats(NamedTuple):
    """Expected sufficient statistics of one E-step (summed over demonstrations).

    Attributes
    ----------
    init : (K,) expected number of sequences starting in each state.
    trans : (K, K) expected transition counts ``j -> i``.
    dur : (d_max, K) expected number of segments of state ``i`` with duration ``d``.
    w0 : (K,) ``sum_t gamma_t(i)``.
    w1 : (K, D) ``sum_t gamma_t(i) z_t``.
    w2 : (K, D, D) ``sum_t gamma_t(i) (z_t - mu_i)(z_t - mu_i)^T`` around the NEW means.
    """

    init: np.ndarray
    trans: np.ndarray
    dur: np.ndarray
    w0: np.ndarray
    w1: np.ndarray
    w2: np.ndarray


def check_params(params: HSMMParams) -> HSMMParams:
    """Validated float64 copy of HSMM parameters.

    Parameters
    ----------
    params : HSMMParams of array-likes.

    Returns
    -------
    HSMMParams of new float64 arrays.

    Raises
    ------
    ValueError
        Naming the field: wrong shape, NaN/inf, not a probability vector, a non-zero diagonal
        of ``trans``, ``dur_var <= 0`` or a covariance that is not positive definite.
    """
    try:
        p = HSMMParams(*(np.array(a, dtype=np.float64) for a in params))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"params: expected HSMMParams of float arrays ({exc})") from None
    K = p.init.shape[0] if p.init.ndim == 1 else -1
    if K < 1:
        raise ValueError(f"params.init must be (K,), got shape {p.init.shape}")
    if p.means.ndim != 2 or p.means.shape[0] != K:
        raise ValueError(f"params.means must be (K={K}, D), got {p.means.shape}")
    D = p.means.shape[1]
    shapes = {
        "trans": (p.trans, (K, K)),
        "dur_mean": (p.dur_mean, (K,)),
        "dur_var": (p.dur_var, (K,)),
        "covs": (p.covs, (K, D, D)),
    }
    for name, (a, shp) in shapes.items():
        if a.shape != shp:
            raise ValueError(f"params.{name} must have shape {shp}, got {a.shape}")
    for name, a in zip(HSMMParams._fields, p, strict=True):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"params.{name} contains NaN/inf")
    if np.any(p.init < 0) or abs(p.init.sum() - 1) > 1e-8:
        raise ValueError("params.init must be a probability vector")
    if K > 1:
        if np.any(p.trans < 0) or np.any(np.abs(p.trans.sum(1) - 1) > 1e-8):
            raise ValueError("params.trans rows must be probability vectors")
        if np.any(np.diag(p.trans) != 0):
            raise ValueError("params.trans must have a zero diagonal (explicit durations)")
    if np.any(p.dur_var <= 0):
        raise ValueError("params.dur_var must be > 0")
    for k in range(K):
        try:
            np.linalg.cholesky(p.covs[k])
        except np.linalg.LinAlgError:
            raise ValueError(f"params.covs[{k}] is not symmetric positive definite") from None
    return p
