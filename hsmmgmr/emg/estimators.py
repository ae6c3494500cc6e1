"""Linear tapped-delay estimators of force or torque from sEMG (seed 002).

Seed ``../shared/seeds/002_*`` (Tamei's dissertation) estimates hand force or joint torque as a
linear function of the current and past EMG envelope samples, optionally with the joint
angles, velocities and accelerations, fitted by least squares:

- eq. (1): ``F(t) = C_1 EMG(t) + C_2 EMG(t-1) + ... + C_30 EMG(t-29) + C_31``;
- eq. (6): wrist torque from three joint angles, velocities, accelerations and two EMG
  channels with 21 taps each, plus a constant;
- eqs. (13), (14): ``y(t) = W^T [theta(t), dtheta(t), ddtheta(t), m(t), m(t-1), ...,
  m(t-29), 1]`` with 8 EMG channels and 30 taps (150 ms).

The quality of fit is the adjusted coefficient of determination of appendix C, eqs. (37)-(38):
``R^2 = 1 - sum e^2 / sum (y - mean y)^2`` and
``adjusted R^2 = 1 - (n - 1) / (n - p - 1) (1 - R^2)`` with n samples and p explanatory
variables (the constant not counted).

The seed's EMG preprocessing is full-wave rectification + 3.6 Hz low-pass
(``hsmmgmr.emg.filters.envelope(x, fs, kind="rectify_lowpass")``); the estimator takes the
envelope, not raw EMG.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import finite_2d, int_at_least

__all__ = [
    "TappedDelayEstimator",
    "adjusted_r2",
    "lagged_matrix",
    "r2_score",
]

FloatArray = NDArray[np.float64]


def lagged_matrix(x: ArrayLike, n_lags: int, lag_step: int = 1) -> FloatArray:
    """Tapped-delay line: ``[x(t), x(t - s), ..., x(t - (n_lags - 1) s)]`` for every t.

    Parameters
    ----------
    x : array_like, shape (T,) or (T, C)
        Signal (e.g. EMG envelopes).
    n_lags : int
        Number of taps (seed 002: 30), ``>= 1``.
    lag_step : int, default 1
        Samples between taps ``s`` (use it to span the seed's 150 ms at a high sampling rate).

    Returns
    -------
    X : ndarray, shape (T, n_lags * C)
        Columns ordered as in eq. (13): all channels at lag 0, then all channels at lag s, ...
        Samples before the start of the signal are taken as 0 (rest), so the first
        ``(n_lags - 1) * lag_step`` rows have an incomplete history.
    """
    arr = finite_2d(x, "x")[0]
    for name, v in (("n_lags", n_lags), ("lag_step", lag_step)):
        int_at_least(v, name, 1)
    t_len, n_ch = arr.shape
    out = np.zeros((t_len, int(n_lags) * n_ch))
    for k in range(int(n_lags)):
        shift = k * int(lag_step)
        if shift < t_len:
            out[shift:, k * n_ch : (k + 1) * n_ch] = arr[: t_len - shift]
    return out


def r2_score(y: ArrayLike, y_hat: ArrayLike) -> FloatArray:
    """Coefficient of determination ``1 - sum e^2 / sum (y - mean y)^2`` per output (eq. 37).

    Parameters
    ----------
    y, y_hat : array_like, shape (n,) or (n, k)

    Returns
    -------
    r2 : ndarray, shape () or (k,)
    """
    ya = np.asarray(y, dtype=np.float64)
    yh = np.asarray(y_hat, dtype=np.float64)
    if ya.shape != yh.shape or ya.shape[0] < 2:
        raise ValueError(f"y and y_hat must have the same shape, n >= 2: {ya.shape}, {yh.shape}")
    if not (np.all(np.isfinite(ya)) and np.all(np.isfinite(yh))):
        raise ValueError("y and y_hat must be finite")
    sst = np.sum((ya - ya.mean(axis=0)) ** 2, axis=0)
    if np.any(sst <= 0):
        raise ValueError("y is constant: R^2 is undefined")
    return 1.0 - np.sum((ya - yh) ** 2, axis=0) / sst


def adjusted_r2(y: ArrayLike, y_hat: ArrayLike, p: int) -> FloatArray:
    """Adjusted coefficient of determination, eq. (38) of seed 002 (appendix C).

    ``adjusted R^2 = 1 - (n - 1) / (n - p - 1) * (1 - R^2)``

    Parameters
    ----------
    y, y_hat : array_like, shape (n,) or (n, k)
        Target and prediction.
    p : int
        Number of explanatory variables (not counting the constant), ``p < n - 1``.

    Returns
    -------
    adj_r2 : ndarray, shape () or (k,)
    """
    n = np.asarray(y).shape[0]
    if isinstance(p, bool) or int(p) != p or p < 0 or p >= n - 1:
        raise ValueError(f"p must be an integer with 0 <= p < n - 1 = {n - 1}, got {p!r}")
    return 1.0 - (n - 1) / (n - int(p) - 1) * (1.0 - r2_score(y, y_hat))


@dataclass
class TappedDelayEstimator:
    """Least-squares tapped-delay estimator of force/torque from EMG (seed 002, eqs. 1, 6, 14).

    ``y(t) = W^T [q(t), dq(t), ddq(t), m(t), m(t - s), ..., m(t - (n_lags - 1) s), 1]``

    Parameters
    ----------
    n_lags : int, default 30
        Taps per EMG channel (seed: 30 taps, eq. 1 and eq. 14; 21 in eq. 6).
    lag_step : int, default 1
        Samples between taps.
    include_kinematics : bool, default False
        Add joint angles, velocities and accelerations (eqs. 6, 13, 14). When True,
        ``q`` must be given to :meth:`fit` / :meth:`predict`; ``dq`` and ``ddq`` are used when
        given, otherwise computed from ``q`` with ``np.gradient`` at the rate ``fs``.
    fs : float or None
        Sampling rate, Hz; needed only to differentiate ``q``.
    alpha : float, default 0
        Optional ridge (Tikhonov) weight on the non-constant coefficients, for lagged
        envelopes that are almost collinear; 0 is the seed's plain least squares.

    Attributes
    ----------
    coef_ : ndarray, shape (n_features, n_outputs)
        ``W`` without the constant row.
    intercept_ : ndarray, shape (n_outputs,)
        The constant.
    n_features_ : int
        Number of explanatory variables ``p`` (the constant not counted).
    r2_, adjusted_r2_ : ndarray, shape (n_outputs,)
        On the fitted samples (rows with a complete tap history).
    n_samples_ : int
        Number of rows used in the fit.
    """

    n_lags: int = 30
    lag_step: int = 1
    include_kinematics: bool = False
    fs: float | None = None
    alpha: float = 0.0
    coef_: FloatArray = field(init=False, repr=False)
    intercept_: FloatArray = field(init=False, repr=False)
    n_features_: int = field(init=False, repr=False)
    r2_: FloatArray = field(init=False, repr=False)
    adjusted_r2_: FloatArray = field(init=False, repr=False)
    n_samples_: int = field(init=False, repr=False)
    _n_emg: int = field(init=False, repr=False, default=-1)
    _n_q: int = field(init=False, repr=False, default=0)
    _y_1d: bool = field(init=False, repr=False, default=False)

    def __post_init__(self) -> None:
        for name in ("n_lags", "lag_step"):
            int_at_least(getattr(self, name), name, 1)
        if not np.isfinite(self.alpha) or self.alpha < 0:
            raise ValueError(f"alpha must be >= 0, got {self.alpha!r}")
        if self.fs is not None and (not np.isfinite(self.fs) or self.fs <= 0):
            raise ValueError(f"fs must be a positive rate in Hz, got {self.fs!r}")

    @property
    def warmup(self) -> int:
        """Rows at the start without a complete tap history: ``(n_lags - 1) * lag_step``."""
        return (int(self.n_lags) - 1) * int(self.lag_step)

    def _design(
        self,
        emg: ArrayLike,
        q: ArrayLike | None,
        dq: ArrayLike | None,
        ddq: ArrayLike | None,
    ) -> FloatArray:
        m = finite_2d(emg, "emg")[0]
        t_len = m.shape[0]
        blocks = []
        if self.include_kinematics:
            if q is None:
                raise ValueError("include_kinematics=True needs joint angles q (T, n_joints)")
            qa = finite_2d(q, "q")[0]
            if qa.shape[0] != t_len:
                raise ValueError(f"q has {qa.shape[0]} rows, emg has {t_len}")
            if (dq is None or ddq is None) and self.fs is None:
                raise ValueError("pass dq and ddq, or set fs so they can be computed from q")
            dt = 1.0 / self.fs if self.fs is not None else 1.0
            dqa = np.gradient(qa, dt, axis=0) if dq is None else finite_2d(dq, "dq")[0]
            ddqa = np.gradient(dqa, dt, axis=0) if ddq is None else finite_2d(ddq, "ddq")[0]
            for name, b in (("dq", dqa), ("ddq", ddqa)):
                if b.shape != qa.shape:
                    raise ValueError(f"{name} must have the shape of q {qa.shape}, got {b.shape}")
            blocks += [qa, dqa, ddqa]
        elif q is not None or dq is not None or ddq is not None:
            raise ValueError("q/dq/ddq given but include_kinematics=False")
        blocks.append(lagged_matrix(m, self.n_lags, self.lag_step))
        return np.concatenate(blocks, axis=1)

    def fit(
        self,
        emg: ArrayLike,
        target: ArrayLike,
        q: ArrayLike | None = None,
        dq: ArrayLike | None = None,
        ddq: ArrayLike | None = None,
    ) -> TappedDelayEstimator:
        """Least-squares fit of ``W`` on the rows with a complete tap history.

        Parameters
        ----------
        emg : array_like, shape (T,) or (T, C)
            EMG envelopes (seed: rectified, 3.6 Hz low-passed; normalised to MVC in eq. 6).
        target : array_like, shape (T,) or (T, n_outputs)
            Force (N) or torque (Nm), or any unit.
        q, dq, ddq : array_like, shape (T, n_joints), optional
            Joint angles (rad), velocities (rad/s), accelerations (rad/s^2).

        Returns
        -------
        self
        """
        x = self._design(emg, q, dq, ddq)
        ya = np.asarray(target, dtype=np.float64)
        self._y_1d = ya.ndim == 1
        y = finite_2d(ya, "target")[0]
        if y.shape[0] != x.shape[0]:
            raise ValueError(f"target has {y.shape[0]} rows, emg has {x.shape[0]}")
        x, y = x[self.warmup :], y[self.warmup :]
        n, p = x.shape
        if n <= p + 1:
            raise ValueError(
                f"{n} usable samples for {p} explanatory variables + constant: need more data "
                "or fewer taps"
            )
        # centre so that the constant is fitted exactly and is not penalised by the ridge
        xm, ym = x.mean(axis=0), y.mean(axis=0)
        xc, yc = x - xm, y - ym
        if self.alpha > 0:
            a = xc.T @ xc + self.alpha * n * np.eye(p)
            coef = np.linalg.solve(a, xc.T @ yc)
        else:
            coef = np.linalg.lstsq(xc, yc, rcond=None)[0]
        self.coef_ = coef
        self.intercept_ = ym - xm @ coef
        self.n_features_ = p
        self.n_samples_ = n
        self._n_emg = finite_2d(emg, "emg")[0].shape[1]
        self._n_q = 0 if q is None else finite_2d(q, "q")[0].shape[1]
        y_hat = x @ coef + self.intercept_
        self.r2_ = np.atleast_1d(r2_score(y, y_hat))
        self.adjusted_r2_ = np.atleast_1d(adjusted_r2(y, y_hat, p))
        return self

    def predict(
        self,
        emg: ArrayLike,
        q: ArrayLike | None = None,
        dq: ArrayLike | None = None,
        ddq: ArrayLike | None = None,
    ) -> FloatArray:
        """Estimated force/torque, shape (T,) or (T, n_outputs) like the fitted target.

        The first :attr:`warmup` rows see EMG before the start as 0 (rest), as a streaming
        estimator starting from rest would; drop them when scoring.
        """
        if not hasattr(self, "coef_"):
            raise ValueError("the estimator is not fitted: call fit() first")
        m = finite_2d(emg, "emg")[0]
        if m.shape[1] != self._n_emg:
            raise ValueError(f"emg has {m.shape[1]} channels, the fit used {self._n_emg}")
        if self.include_kinematics:
            if q is None:
                raise ValueError("include_kinematics=True needs joint angles q (T, n_joints)")
            if finite_2d(q, "q")[0].shape[1] != self._n_q:
                raise ValueError(f"q must have {self._n_q} joints as in the fit")
        y = self._design(m, q, dq, ddq) @ self.coef_ + self.intercept_
        return y[:, 0] if self._y_1d else y

    def score(
        self,
        emg: ArrayLike,
        target: ArrayLike,
        q: ArrayLike | None = None,
        dq: ArrayLike | None = None,
        ddq: ArrayLike | None = None,
        adjusted: bool = False,
    ) -> FloatArray:
        """R^2 (or adjusted R^2) of the prediction on new data, warm-up rows excluded."""
        y_hat = self.predict(emg, q, dq, ddq)[self.warmup :]
        y = np.asarray(target, dtype=np.float64)[self.warmup :]
        if adjusted:
            return adjusted_r2(y, y_hat, self.n_features_)
        return r2_score(y, y_hat)
