"""Gaussian mixture model trained by EM, and standard (time-driven) GMR on top of it.

This is the baseline of condition 2b of the paper (HSMM motion + *time-driven* GMM/GMR
stiffness): a GMM is fitted on ``[t, y]`` and ``y`` is predicted from ``t`` by Gaussian
mixture regression, with the component weights given by the responsibilities of the input
marginal,

    h_i(x) = pi_i N(x; mu_i^x, Sigma_i^xx) / sum_k pi_k N(x; mu_k^x, Sigma_k^xx),

and the regression itself done by :func:`hsmmgmr.models.gmr.mixture_regression` (paper
eqs. 20-21), the same code the HSMM uses.

The maths lives in small pure functions (:func:`e_step`, :func:`m_step`,
:func:`time_bins_init`, :func:`fit_em`; the log-Gaussian, the covariance ridge and k-means++ are
shared with the HSMM in :mod:`hsmmgmr.models._gaussian` and re-exported here as
:func:`log_gaussian`, :func:`regularisation`, :func:`kmeans_pp_init`); :class:`GMM` is a thin
scikit-learn style wrapper (settings in ``__init__``, learned values with a trailing
underscore, :class:`hsmmgmr.exceptions.NotFittedError` before ``fit``).

Conventions
-----------
* Covariance regularisation is *relative to the data variance*: every M-step adds
  ``reg_covar * diag(var(X, axis=0))`` to each covariance (a column with zero variance gets
  ``reg_covar * max(1, mean variance)`` instead, so a constant column still has an invertible
  covariance). Relative regularisation makes the result independent of the units of each
  column (seconds versus Nm/rad). With ``reg_covar=0`` a floor of ``1e3 * eps`` (relative)
  is still applied so that a degenerate covariance never makes the Cholesky factorisation fail.
* A component that receives (numerically) no responsibility is re-seeded on the data point
  with the lowest likelihood under the current mixture, with the global data covariance, so
  ``K`` components always stay in use and no parameter becomes NaN.
* EM runs in log-space (``scipy.special.logsumexp``); the log-likelihood recorded in
  ``log_likelihood_history_`` is the *mean* per-sample log-likelihood of the parameters
  *before* each M-step, so by the EM property it never decreases (up to the effect of the
  regularisation term, which is a tiny MAP-like prior).
* Convergence: the relative change of the log-likelihood between two iterations is at most
  ``tol`` (the HSMM's rule, :mod:`hsmmgmr.models._em`); otherwise EM stops at ``n_iter`` and
  warns :class:`hsmmgmr.exceptions.ConvergenceWarning`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import logsumexp

from hsmmgmr.exceptions import NotFittedError
from hsmmgmr.models._em import (
    EMMonitor,
    Progress,
    check_n_iter_tol,
    check_progress,
    converged,
)
from hsmmgmr.models._gaussian import kmeans_pp_labels, log_gaussian, ridge, training_ridge
from hsmmgmr.models.gmr import _as_dims, conditional_factors, mixture_regression

__all__ = [
    "GMM",
    "GMMParams",
    "e_step",
    "fit_em",
    "kmeans_pp_init",
    "log_gaussian",
    "m_step",
    "regularisation",
    "time_bins_init",
]


class GMMParams(NamedTuple):
    """Parameters of a Gaussian mixture.

    Attributes
    ----------
    weights : (K,) mixing proportions, non-negative, summing to one.
    means : (K, D) component means.
    covs : (K, D, D) component covariances (symmetric positive definite).
    """

    weights: np.ndarray
    means: np.ndarray
    covs: np.ndarray


# --------------------------------------------------------------------------------------------
# Pure functions
# --------------------------------------------------------------------------------------------


def regularisation(X: np.ndarray, reg_covar: float) -> np.ndarray:
    """Diagonal ridge added to every covariance, relative to the per-column data variance.

    Parameters
    ----------
    X : (N, D) data.
    reg_covar : relative regularisation (dimensionless).

    Returns
    -------
    (D, D) diagonal matrix ``reg_covar * diag(v)`` with ``v_d = var(X[:, d])``; a column of
    zero variance uses ``max(1, mean(v))`` instead so that the result is always SPD
    (:func:`hsmmgmr.models._gaussian.ridge`, shared with the HSMM).
    """
    return np.diag(ridge(X, reg_covar))


def _log_joint(X: np.ndarray, params: GMMParams) -> np.ndarray:
    # A zero weight (never produced by m_step) would give -inf, which logsumexp handles.
    with np.errstate(divide="ignore"):
        log_w = np.log(params.weights)
    return log_gaussian(X, params.means, params.covs) + log_w[None]


def e_step(X: np.ndarray, params: GMMParams) -> tuple[np.ndarray, np.ndarray]:
    """E-step: responsibilities and per-sample log-likelihood.

    Parameters
    ----------
    X : (N, D) data.
    params : current mixture.

    Returns
    -------
    log_resp : (N, K) log-responsibilities (each row log-sums to zero).
    log_lik : (N,) ``log p(x_n)`` under the mixture (nats).
    """
    log_joint = _log_joint(X, params)
    log_norm = logsumexp(log_joint, axis=1)
    return log_joint - log_norm[:, None], log_norm


def m_step(
    X: np.ndarray,
    log_resp: np.ndarray,
    reg: np.ndarray,
    log_lik_samples: np.ndarray | None = None,
) -> GMMParams:
    """M-step: maximum-likelihood mixture given responsibilities, with covariance ridge.

    Parameters
    ----------
    X : (N, D) data.
    log_resp : (N, K) log-responsibilities.
    reg : (D, D) ridge added to every covariance (see :func:`regularisation`).
    log_lik_samples : (N,) optional per-sample log-likelihood under the current mixture; used
        to re-seed an empty component on the worst-explained sample. If None, an empty
        component is re-seeded on the sample farthest from the data mean.

    Returns
    -------
    GMMParams
    """
    N, D = X.shape
    resp = np.exp(log_resp)
    nk = resp.sum(axis=0)
    K = nk.size
    # A component is "empty" if it explains less than ~10 machine epsilons of one sample.
    tiny = 10.0 * np.finfo(np.float64).eps * max(N, 1)
    data_cov = np.cov(X, rowvar=False, bias=True).reshape(D, D) + reg
    means = np.empty((K, D))
    covs = np.empty((K, D, D))
    weights = nk / N
    for k in range(K):
        if nk[k] < tiny:
            if log_lik_samples is not None:
                idx = int(np.argmin(log_lik_samples))
            else:
                idx = int(np.argmax(np.sum((X - X.mean(axis=0)) ** 2, axis=1)))
            means[k] = X[idx]
            covs[k] = data_cov
            weights[k] = 1.0 / N
            continue
        means[k] = resp[:, k] @ X / nk[k]
        diff = X - means[k]
        c = (resp[:, k, None] * diff).T @ diff / nk[k] + reg
        covs[k] = 0.5 * (c + c.T)
    weights = weights / weights.sum()
    return GMMParams(weights, means, covs)


def kmeans_pp_init(X: np.ndarray, n_components: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding followed by up to 20 Lloyd iterations; returns hard labels.

    Parameters
    ----------
    X : (N, D) data (standardised per column inside).
    n_components : K.
    rng : random generator (the only source of randomness; same seed -> same labels).

    Returns
    -------
    (N,) integer labels in ``0..K-1`` (:func:`hsmmgmr.models._gaussian.kmeans_pp_labels`).
    """
    return kmeans_pp_labels(X, n_components, rng, max_iter=20)


def time_bins_init(X: np.ndarray, n_components: int) -> np.ndarray:
    """Equal-width bins on column 0 (time); returns hard labels.

    This is how time-driven GMR is usually initialised (pbdlib ``init_gmm_timeBased``):
    component ``k`` starts from the samples with ``t`` in the ``k``-th of ``K`` equal bins
    of ``[min t, max t]``.

    Parameters
    ----------
    X : (N, D) data whose column 0 is the time (or phase) input.
    n_components : K.

    Returns
    -------
    (N,) integer labels in ``0..K-1``.
    """
    t = X[:, 0]
    lo, hi = float(t.min()), float(t.max())
    if hi <= lo:
        # Constant time column: fall back to splitting by sample order.
        return (np.arange(X.shape[0]) * n_components) // X.shape[0]
    edges = np.linspace(lo, hi, n_components + 1)
    return np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n_components - 1)


def _labels_to_log_resp(labels: np.ndarray, n_components: int) -> np.ndarray:
    resp = np.zeros((labels.size, n_components))
    resp[np.arange(labels.size), labels] = 1.0
    with np.errstate(divide="ignore"):
        return np.log(resp)


def fit_em(
    X: np.ndarray,
    init: GMMParams,
    reg: np.ndarray,
    n_iter: int,
    tol: float,
    monitor: EMMonitor | None = None,
) -> tuple[GMMParams, list[float], bool]:
    """Run EM from given parameters.

    Parameters
    ----------
    X : (N, D) data.
    init : starting mixture.
    reg : (D, D) covariance ridge.
    n_iter : maximum number of EM iterations (E-steps).
    tol : stop when the relative change of the log-likelihood between two iterations is at
        most ``tol`` (:func:`hsmmgmr.models._em.converged`, the HSMM's rule; the relative
        change of the mean per-sample log-likelihood is that of the total).
    monitor : optional :class:`hsmmgmr.models._em.EMMonitor` that records the iterations
        (progress display); it must have been made with the same ``tol``.

    Returns
    -------
    params : fitted mixture (after the last M-step; EM stops before the M-step of the
        iteration that converged).
    history : mean per-sample log-likelihood before each M-step (one per iteration) [nats].
    converged : whether the tolerance was reached within ``n_iter`` iterations.
    """
    params = init
    history: list[float] = [] if monitor is None else monitor.history
    is_converged = False
    for _ in range(n_iter):
        log_resp, log_lik = e_step(X, params)
        ll = float(np.mean(log_lik))
        if monitor is None:
            history.append(ll)
            done = converged(history, tol)
        else:
            done = monitor.record(ll)
        if done:
            is_converged = True
            break
        params = m_step(X, log_resp, reg, log_lik)
    return params, list(history), is_converged


# --------------------------------------------------------------------------------------------
# Estimator
# --------------------------------------------------------------------------------------------


def _check_X(X: ArrayLike, name: str = "X", n_features: int | None = None) -> np.ndarray:
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array (N, D); got shape {X.shape}")
    if n_features is not None and X.shape[1] != n_features:
        raise ValueError(
            f"{name} has {X.shape[1]} columns but the model was fitted on {n_features}"
        )
    bad = ~np.isfinite(X)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ValueError(
            f"{name} contains NaN or inf (first at row {r}, column {c}); clean or drop it"
        )
    return X


class GMM:
    """Gaussian mixture model with full covariances, trained by EM; standard GMR prediction.

    Parameters
    ----------
    n_components : int
        Number of Gaussian components K (>= 1).
    reg_covar : float
        Relative covariance regularisation: ``reg_covar * var(X[:, d])`` is added to the
        diagonal of every covariance at every M-step (see module docstring). >= 0.
    n_iter : int
        Maximum number of EM iterations (>= 1).
    tol : float
        Convergence threshold on the relative change of the log-likelihood between two
        iterations (>= 0; the rule of :class:`hsmmgmr.models.HSMM`).
    init : {"kmeans", "time"}
        ``"kmeans"``: k-means++ seeding + Lloyd iterations on standardised data.
        ``"time"``: equal-width bins of column 0 (time-driven GMR).
    seed : int
        Seed of the random generator used by ``"kmeans"`` (deterministic).
    verbose : bool
        Show EM progress (iteration, log-likelihood, relative change): a tqdm bar when stderr
        is a terminal, one summary line otherwise. Silent by default.
    progress : {"auto", "bar", "line"} or callable
        How ``verbose`` shows it; a callable receives the summary line.

    Attributes
    ----------
    weights_ : (K,) mixing proportions.
    means_ : (K, D) means.
    covs_ : (K, D, D) covariances.
    params_ : GMMParams of the three above.
    log_likelihood_history_ : list of float, mean per-sample log-likelihood per iteration.
    converged_ : bool, whether ``tol`` was reached (else a
        :class:`hsmmgmr.exceptions.ConvergenceWarning` was issued).
    n_iter_ : int, EM iterations run.
    n_features_ : int, D.

    Raises
    ------
    hsmmgmr.exceptions.NotFittedError
        From every prediction method before :meth:`fit`.
    """

    def __init__(
        self,
        n_components: int,
        *,
        reg_covar: float = 1e-6,
        n_iter: int = 100,
        tol: float = 1e-6,
        init: str = "kmeans",
        seed: int = 0,
        verbose: bool = False,
        progress: Progress = "auto",
    ) -> None:
        if not isinstance(n_components, (int, np.integer)) or n_components < 1:
            raise ValueError(f"n_components must be a positive integer, got {n_components!r}")
        if not np.isfinite(reg_covar) or reg_covar < 0:
            raise ValueError(f"reg_covar must be finite and >= 0, got {reg_covar!r}")
        n_iter, tol = check_n_iter_tol(n_iter, tol)
        if init not in ("kmeans", "time"):
            raise ValueError(f"init must be 'kmeans' or 'time', got {init!r}")
        self.n_components = int(n_components)
        self.reg_covar = float(reg_covar)
        self.n_iter = n_iter
        self.tol = tol
        self.init = init
        self.seed = seed
        self.verbose = bool(verbose)
        self.progress = check_progress(progress)

    # ---------------------------------------------------------------------------------------
    def fit(
        self,
        X: ArrayLike,
        n_iter: int | None = None,
        tol: float | None = None,
        verbose: bool | None = None,
    ) -> GMM:
        """Fit the mixture by EM.

        Parameters
        ----------
        X : (N, D) array-like of float, N >= n_components.
        n_iter, tol, verbose : override the settings of ``__init__`` for this call (None:
            use them).

        Returns
        -------
        self

        Warns
        -----
        hsmmgmr.exceptions.ConvergenceWarning
            When EM stops at ``n_iter`` iterations before reaching ``tol``.
        """
        X = _check_X(X)
        n_iter, tol = check_n_iter_tol(
            self.n_iter if n_iter is None else n_iter, self.tol if tol is None else tol
        )
        N, D = X.shape
        if N < self.n_components:
            raise ValueError(f"X has {N} samples, fewer than n_components={self.n_components}")
        # Without a ridge, degenerate data would give singular covariances; training_ridge
        # keeps a floor at float64 resolution so that Cholesky never fails.
        reg = np.diag(training_ridge(X, self.reg_covar))
        if self.init == "time":
            labels = time_bins_init(X, self.n_components)
        else:
            labels = kmeans_pp_init(X, self.n_components, np.random.default_rng(self.seed))
        params0 = m_step(X, _labels_to_log_resp(labels, self.n_components), reg)
        verbose = self.verbose if verbose is None else bool(verbose)
        monitor = EMMonitor(f"GMM K={self.n_components}", n_iter, tol, verbose, self.progress)
        params, history, is_converged = fit_em(X, params0, reg, n_iter, tol, monitor)
        monitor.finish(is_converged)
        self.params_ = params
        self.weights_, self.means_, self.covs_ = params
        self.log_likelihood_history_ = history
        self.converged_ = is_converged
        self.n_iter_ = len(history)
        self.n_features_ = D
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "params_"):
            raise NotFittedError("this GMM is not fitted yet; call fit(X) first")

    # ---------------------------------------------------------------------------------------
    def predict_proba(self, X: ArrayLike) -> np.ndarray:
        """Responsibilities on all D columns.

        Parameters
        ----------
        X : (N, D).

        Returns
        -------
        (N, K) rows summing to one.
        """
        self._check_fitted()
        X = _check_X(X, n_features=self.n_features_)
        log_resp, _ = e_step(X, self.params_)
        return np.exp(log_resp)

    def score(self, X: ArrayLike) -> float:
        """Mean per-sample log-likelihood of ``X``.

        Parameters
        ----------
        X : (N, D).

        Returns
        -------
        float [nats per sample].
        """
        self._check_fitted()
        X = _check_X(X, n_features=self.n_features_)
        return float(np.mean(e_step(X, self.params_)[1]))

    def predict(
        self,
        x: ArrayLike,
        in_dims: ArrayLike,
        out_dims: ArrayLike,
        return_cov: bool = False,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Standard GMR: E[y | x] with the weights from the input marginal.

        Parameters
        ----------
        x : (T, Din) or (Din,) inputs (for time-driven GMR, a column of times, e.g. (T, 1));
            a 1-D ``x`` with ``len(in_dims) == 1`` is read as T scalar inputs.
        in_dims, out_dims : disjoint column indices into the fitted data.
        return_cov : also return the (T, Dout, Dout) conditional covariance (eq. 21).

        Returns
        -------
        y : (T, Dout), and cov : (T, Dout, Dout) if ``return_cov``.
        """
        self._check_fitted()
        i_in = _as_dims(in_dims, self.n_features_, "in_dims")
        _as_dims(out_dims, self.n_features_, "out_dims")
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 1:
            x = x[:, None] if i_in.size == 1 else x[None]
        if x.ndim != 2 or x.shape[1] != i_in.size:
            raise ValueError(
                f"x must be (T, {i_in.size}) for in_dims={i_in.tolist()}; got shape {x.shape}"
            )
        if not np.all(np.isfinite(x)):
            raise ValueError("x contains NaN or inf; clean it before calling predict")
        factors = conditional_factors(self.means_, self.covs_, in_dims, out_dims)
        cov_xx = self.covs_[:, i_in][:, :, i_in]
        marg = GMMParams(self.weights_, factors.mu_x, cov_xx)
        log_h, _ = e_step(x, marg)
        return mixture_regression(np.exp(log_h), x, factors, return_cov=return_cov)
