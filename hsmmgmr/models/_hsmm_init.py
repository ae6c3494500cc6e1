"""Initial HSMM parameters for EM from hard labels (docs of :class:`hsmmgmr.models.HSMM`).

* labels: ``"kbins"`` cuts every demonstration into K equal time bins (left-to-right, as
  pbdlib's ``init_hmm_kbins``); ``"kmeans"`` runs k-means++ on all samples
  (:func:`._gaussian.kmeans_pp_labels`) and numbers the clusters by the mean normalised time of
  their members, so that the left-to-right transition start below fits them too;
* emissions: mean and covariance (plus the ridge) of each state's samples (an empty state takes
  the global ones);
* durations: mean run length of the labels (at most d_max), variance ``(mean / 2)^2`` (at least
  ``min_dur_var``);
* chain: ``A`` at 0.99 to the next state (0.01 spread over the others; the last state returns
  uniformly), ``pi`` at 0.99 on state 0.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hsmmgmr.models._gaussian import kmeans_pp_labels
from hsmmgmr.models.params import HSMMParams

__all__ = ["check_var_floor", "effective_floor", "initial_labels", "initial_params"]


def initial_labels(demos: list[np.ndarray], K: int, init: str, seed: int) -> list[np.ndarray]:
    """(T_m,) state labels of every demonstration, ``init`` in ``{"kbins", "kmeans"}``."""
    if init == "kbins":
        return [np.minimum((np.arange(z.shape[0]) * K) // z.shape[0], K - 1) for z in demos]
    X = np.concatenate(demos)
    lab = kmeans_pp_labels(X, K, np.random.default_rng(seed), max_iter=50)
    tau = np.concatenate([np.linspace(0, 1, z.shape[0]) for z in demos])
    order = np.argsort([tau[lab == k].mean() if np.any(lab == k) else 2.0 for k in range(K)])
    rank = np.empty(K, dtype=int)
    rank[order] = np.arange(K)
    return np.split(rank[lab], np.cumsum([z.shape[0] for z in demos])[:-1])


def initial_params(
    demos: list[np.ndarray],
    labels: list[np.ndarray],
    K: int,
    reg: np.ndarray,
    d_max: int,
    min_dur_var: float,
) -> HSMMParams:
    """Starting parameters from the labels (module docstring); ``reg`` (D,) is the ridge."""
    D = demos[0].shape[1]
    X = np.concatenate(demos)
    L = np.concatenate(labels)
    means = np.empty((K, D))
    covs = np.empty((K, D, D))
    glob_mu = X.mean(0)
    glob_cov = np.atleast_2d(np.cov(X, rowvar=False, bias=True))
    for k in range(K):
        xk = X[L == k]
        if xk.shape[0] == 0:
            means[k], covs[k] = glob_mu, glob_cov + np.diag(reg)
            continue
        means[k] = xk.mean(0)
        dk = xk - means[k]
        covs[k] = dk.T @ dk / xk.shape[0] + np.diag(reg)
    runs: list[list[int]] = [[] for _ in range(K)]
    for lab in labels:
        cut = np.flatnonzero(np.diff(lab)) + 1
        for s, e in zip(np.r_[0, cut], np.r_[cut, lab.size], strict=True):
            runs[lab[s]].append(e - s)
    T_mean = float(np.mean([z.shape[0] for z in demos]))
    dur_mean = np.array([np.mean(r) if r else T_mean / K for r in runs], dtype=np.float64)
    dur_mean = np.minimum(dur_mean, d_max)
    dur_var = np.maximum((0.5 * dur_mean) ** 2, min_dur_var)
    eps = 0.01
    if K == 1:
        trans = np.zeros((1, 1))
        init = np.ones(1)
    else:
        trans = np.full((K, K), eps / max(K - 2, 1))
        for j in range(K - 1):
            trans[j, j + 1] = 1.0 - eps if K > 2 else 1.0
        trans[K - 1] = 1.0 / (K - 1)
        np.fill_diagonal(trans, 0.0)
        trans /= trans.sum(1, keepdims=True)
        init = np.full(K, eps / (K - 1))
        init[0] = 1.0 - eps
    return HSMMParams(init, trans, dur_mean, dur_var, means, covs)


def check_var_floor(var_floor: float | ArrayLike | None) -> np.ndarray | None:
    """The ``var_floor`` setting as None or a float64 scalar / (D,) array of finite values >= 0
    (zeros: no floor on that column); ValueError otherwise."""
    if var_floor is None:
        return None
    vf = np.asarray(var_floor, dtype=np.float64)
    if vf.ndim > 1 or not np.all(np.isfinite(vf)) or np.any(vf < 0):
        raise ValueError(
            "var_floor must be None, a scalar or a (D,) vector of finite values >= 0, "
            f"got {var_floor!r}"
        )
    return vf


def effective_floor(var_floor: np.ndarray | None, D: int, reg: np.ndarray) -> np.ndarray | None:
    """(D,) variance floor EM applies (> 0 everywhere: zero entries take the ridge ``reg``,
    which every covariance already exceeds), or None without a floor (None or all zeros)."""
    if var_floor is None:
        return None
    vf = np.broadcast_to(var_floor, (D,)) if var_floor.ndim == 0 else var_floor
    if vf.shape != (D,):
        raise ValueError(f"var_floor has {vf.shape[0]} entries but the data have {D} columns")
    if not np.any(vf > 0):
        return None
    return np.maximum(vf, reg).astype(np.float64)
