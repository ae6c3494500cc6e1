"""sEMG feature -> end-effector velocity (+ grasp trigger) decoders of seed 003, section II-D.

The seed's decoder is "a deep neural network consisting of two nonlinear hidden layers [...]
10 units each, and *tansig* [tanh] was used as the transfer function", trained "with randomly
resampled data points and ~10 training epochs using Levenberg-Marquardt optimization" (MATLAB's
``trainlm``). Here:

- pure functions on a flat parameter vector ``theta`` for the network of layer sizes
  ``sizes = (n_in, h1, ..., n_out)``: :func:`mlp_init`, :func:`mlp_forward`,
  :func:`mlp_residuals`, :func:`mlp_jacobian` (analytic, by back-propagation) and
  :func:`mlp_loss` (mean squared error, MATLAB's ``mse`` performance function); hidden layers
  tanh, output layer linear (MATLAB's ``purelin`` default for fitting networks);
- :func:`trainlm`: Levenberg-Marquardt as MATLAB's ``trainlm`` (the seed's optimiser) on
  the normal equations;
- :class:`MLPDecoder`: a thin seeded class that draws ``n_points`` rows at random from the
  training set, scales inputs and targets to ``[-1, 1]`` per column with the training range
  (MATLAB's default ``mapminmax`` processing) and minimises the residuals with the analytic
  Jacobian by :func:`trainlm` (``solver="trainlm"``, the default) or by MINPACK's
  Levenberg-Marquardt (``solver="minpack"``, ``scipy.optimize.least_squares(method="lm")``);
- :class:`LinearDecoder`: ridge regression ``Y ~ X W + b`` (the baseline), same ``fit`` /
  ``predict`` interface.

Parameter layout of ``theta``: for each layer ``l`` in order, the weight matrix ``W_l`` of shape
``(sizes[l], sizes[l + 1])`` in row-major order, then its bias ``b_l`` of shape
``(sizes[l + 1],)``; the layer computes ``h_{l+1} = tanh(h_l W_l + b_l)`` (no tanh on the last).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from hsmmgmr.exceptions import NotFittedError

__all__ = [
    "LinearDecoder",
    "MLPDecoder",
    "mlp_forward",
    "mlp_init",
    "mlp_jacobian",
    "mlp_loss",
    "mlp_n_params",
    "mlp_residuals",
    "mlp_unpack",
    "trainlm",
]

FloatArray = NDArray[np.float64]


# ----------------------------------------------------------------------------------------------
# Pure functions of the network
# ----------------------------------------------------------------------------------------------
def _check_sizes(sizes: Sequence[int]) -> tuple[int, ...]:
    s = tuple(sizes)
    if len(s) < 2 or any(isinstance(v, bool) or int(v) != v or int(v) < 1 for v in s):
        raise ValueError(f"sizes must be >= 2 positive integers (n_in, ..., n_out), got {sizes!r}")
    return tuple(int(v) for v in s)


def mlp_n_params(sizes: Sequence[int]) -> int:
    """Number of weights and biases of the network with layer sizes ``sizes``."""
    s = _check_sizes(sizes)
    return sum((a + 1) * b for a, b in zip(s[:-1], s[1:], strict=True))


def mlp_unpack(theta: ArrayLike, sizes: Sequence[int]) -> list[tuple[FloatArray, FloatArray]]:
    """Split ``theta`` (P,) into ``[(W_0, b_0), ...]`` views (layout in the module docstring)."""
    s = _check_sizes(sizes)
    th = np.asarray(theta, dtype=np.float64)
    if th.shape != (mlp_n_params(s),):
        raise ValueError(
            f"theta must have shape ({mlp_n_params(s)},) for sizes {s}, got {th.shape}"
        )
    out = []
    i = 0
    for a, b in zip(s[:-1], s[1:], strict=True):
        W = th[i : i + a * b].reshape(a, b)
        i += a * b
        out.append((W, th[i : i + b]))
        i += b
    return out


def mlp_init(sizes: Sequence[int], seed: int | np.random.Generator | None = 0) -> FloatArray:
    """Random initial parameters: uniform Glorot weights, zero biases.

    ``W_l ~ U(-a, a)``, ``a = sqrt(6 / (fan_in + fan_out))``, keeps the tanh units out of
    saturation for inputs scaled to ``[-1, 1]`` (the role of MATLAB's Nguyen-Widrow
    initialisation).

    Returns
    -------
    theta : ndarray, shape (P,)
    """
    s = _check_sizes(sizes)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    parts = []
    for a, b in zip(s[:-1], s[1:], strict=True):
        lim = np.sqrt(6.0 / (a + b))
        parts.append(rng.uniform(-lim, lim, size=a * b))
        parts.append(np.zeros(b))
    return np.concatenate(parts)


def _forward_all(theta: ArrayLike, X: FloatArray, sizes: tuple[int, ...]) -> list[FloatArray]:
    """Activations of every layer, input first, output last."""
    layers = mlp_unpack(theta, sizes)
    hs = [X]
    for i, (W, b) in enumerate(layers):
        z = hs[-1] @ W + b
        hs.append(z if i == len(layers) - 1 else np.tanh(z))
    return hs


def _check_X(X: ArrayLike, n_in: int, name: str = "X") -> FloatArray:
    arr = np.asarray(X, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != n_in:
        raise ValueError(f"{name} must have shape (N, {n_in}), got {arr.shape}")
    if not np.isfinite(arr).all():
        row, col = (int(v) for v in np.argwhere(~np.isfinite(arr))[0])
        raise ValueError(f"{name} has a non-finite value at row {row}, column {col}")
    return arr


def mlp_forward(theta: ArrayLike, X: ArrayLike, sizes: Sequence[int]) -> FloatArray:
    """Network output.

    Parameters
    ----------
    theta : array_like, shape (P,)
    X : array_like, shape (N, sizes[0])
    sizes : sequence of int

    Returns
    -------
    Y : ndarray, shape (N, sizes[-1])
    """
    s = _check_sizes(sizes)
    return _forward_all(theta, _check_X(X, s[0]), s)[-1]


def mlp_residuals(theta: ArrayLike, X: ArrayLike, Y: ArrayLike, sizes: Sequence[int]) -> FloatArray:
    """Residuals ``(forward(theta, X) - Y).ravel()``, shape (N * n_out,), row-major."""
    s = _check_sizes(sizes)
    Yarr = _check_X(Y, s[-1], "Y")
    out = mlp_forward(theta, X, s)
    if out.shape[0] != Yarr.shape[0]:
        raise ValueError(f"X and Y differ in rows: {out.shape[0]} vs {Yarr.shape[0]}")
    return (out - Yarr).ravel()


def mlp_loss(theta: ArrayLike, X: ArrayLike, Y: ArrayLike, sizes: Sequence[int]) -> float:
    """Mean squared error over all rows and outputs (MATLAB's ``mse``)."""
    r = mlp_residuals(theta, X, Y, sizes)
    return float(r @ r) / r.size


def mlp_jacobian(theta: ArrayLike, X: ArrayLike, sizes: Sequence[int]) -> FloatArray:
    """Jacobian of :func:`mlp_residuals` with respect to ``theta`` (back-propagation).

    Returns
    -------
    J : ndarray, shape (N * n_out, P)
        Row ``n * n_out + o`` is ``d y[n, o] / d theta`` (the residuals' row-major order).
    """
    s = _check_sizes(sizes)
    X = _check_X(X, s[0])
    hs = _forward_all(theta, X, s)
    layers = mlp_unpack(theta, s)
    n, n_out = X.shape[0], s[-1]
    J = np.empty((n, n_out, mlp_n_params(s)))
    # Column offsets of every layer's W and b inside theta.
    offsets = []
    i = 0
    for a, b in zip(s[:-1], s[1:], strict=True):
        offsets.append((i, i + a * b, i + a * b + b))
        i += a * b + b
    for o in range(n_out):
        # delta = d y_o / d z_l for the pre-activation z_l of layer l, from the top down.
        delta = np.zeros((n, n_out))
        delta[:, o] = 1.0
        for li in range(len(layers) - 1, -1, -1):
            W, _ = layers[li]
            h_in = hs[li]
            w0, w1, b1 = offsets[li]
            J[:, o, w0:w1] = (h_in[:, :, None] * delta[:, None, :]).reshape(n, -1)
            J[:, o, w1:b1] = delta
            if li > 0:
                delta = (delta @ W.T) * (1.0 - h_in * h_in)
    return J.reshape(n * n_out, -1)


# ----------------------------------------------------------------------------------------------
# Column scaling (MATLAB's mapminmax to [-1, 1])
# ----------------------------------------------------------------------------------------------
def _minmax(A: FloatArray) -> tuple[FloatArray, FloatArray]:
    lo, hi = A.min(axis=0), A.max(axis=0)
    half = 0.5 * (hi - lo)
    # A constant column carries no information: map it to 0 (MATLAB's mapminmax does the same).
    return 0.5 * (hi + lo), np.where(half > 0, half, 1.0)


def _check_xy(X: ArrayLike, Y: ArrayLike) -> tuple[FloatArray, FloatArray]:
    Xa = np.asarray(X, dtype=np.float64)
    Ya = np.asarray(Y, dtype=np.float64)
    if Ya.ndim == 1:
        Ya = Ya[:, None]
    if Xa.ndim != 2 or Ya.ndim != 2:
        raise ValueError(f"X must be (N, n_in) and Y (N, n_out), got {Xa.shape} and {Ya.shape}")
    if Xa.shape[0] != Ya.shape[0]:
        raise ValueError(f"X and Y differ in rows: {Xa.shape[0]} vs {Ya.shape[0]}")
    for name, A in (("X", Xa), ("Y", Ya)):
        bad = ~np.isfinite(A)
        if bad.any():
            row, col = (int(v) for v in np.argwhere(bad)[0])
            raise ValueError(f"{name} has a non-finite value at row {row}, column {col}")
    return Xa, Ya


def trainlm(
    residuals,
    jacobian,
    theta0: ArrayLike,
    *,
    max_epochs: int = 100,
    mu: float = 1e-3,
    mu_dec: float = 0.1,
    mu_inc: float = 10.0,
    mu_max: float = 1e10,
    min_grad: float = 1e-10,
) -> tuple[FloatArray, dict]:
    """Levenberg-Marquardt as MATLAB's ``trainlm`` (the seed's optimiser), on normal equations.

    Every epoch solves ``(J^T J + mu I) d = -J^T r``; a step that lowers ``||r||^2`` is taken
    and ``mu`` is multiplied by ``mu_dec``; otherwise ``mu`` is multiplied by ``mu_inc`` and
    the step retried (within the same epoch) until one succeeds or ``mu > mu_max``. The
    normal equations cost one BLAS product ``J^T J`` per epoch, ~20x less than MINPACK's
    column-pivoted QR of the tall Jacobian that ``scipy.optimize.least_squares(method="lm")``
    uses (also offered, :class:`MLPDecoder` ``solver="minpack"``).

    Parameters
    ----------
    residuals, jacobian : callable
        ``residuals(theta) -> (m,)``, ``jacobian(theta) -> (m, P)``.
    theta0 : array_like, shape (P,)
    max_epochs : int
        Accepted-step limit (MATLAB's ``epochs``).
    mu, mu_dec, mu_inc, mu_max : float
        MATLAB's defaults.
    min_grad : float
        Stop when ``||J^T r||`` falls below it.

    Returns
    -------
    theta : ndarray, shape (P,)
    info : dict
        ``epochs``, ``nfev``, ``loss_history`` (MSE after each epoch, first entry the start),
        ``stop`` (reason).
    """
    th = np.array(theta0, dtype=np.float64)
    r = residuals(th)
    sse = float(r @ r)
    hist = [sse / r.size]
    nfev, stop, epoch = 1, "max_epochs", 0
    for epoch in range(1, int(max_epochs) + 1):  # noqa: B007 - reported
        J = jacobian(th)
        g = J.T @ r
        if float(np.linalg.norm(g)) < min_grad:
            stop, epoch = "min_grad", epoch - 1
            break
        A = J.T @ J
        diag = np.arange(A.shape[0])
        while True:
            A_mu = A.copy()
            A_mu[diag, diag] += mu
            step = -scipy.linalg.solve(A_mu, g, assume_a="pos")
            r_new = residuals(th + step)
            nfev += 1
            sse_new = float(r_new @ r_new)
            if sse_new < sse:
                th, r, sse = th + step, r_new, sse_new
                mu *= mu_dec
                break
            mu *= mu_inc
            if mu > mu_max:
                break
        if mu > mu_max:
            stop, epoch = "mu_max", epoch - 1
            break
        hist.append(sse / r.size)
    return th, {"epochs": epoch, "nfev": nfev, "loss_history": hist, "stop": stop}


def _lm_jacobian(theta: FloatArray, X: FloatArray, Y: FloatArray, sizes: tuple) -> FloatArray:
    """:func:`mlp_jacobian` with the residuals' signature (``least_squares`` passes ``args``)."""
    return mlp_jacobian(theta, X, sizes)


class MLPDecoder:
    """Two-hidden-layer tanh network trained by Levenberg-Marquardt (seed 003, section II-D).

    Parameters
    ----------
    hidden : sequence of int, default (10, 10)
        Hidden layer widths (the seed's two layers of 10 units).
    n_points : int or None, default 2000
        Rows drawn at random without replacement from the training set for each fit (the
        seed's "randomly resampled data points"; sEMG features at 1 kHz are strongly
        correlated from sample to sample, so a subsample carries almost all the information
        at a fraction of the Jacobian's cost). None: use every row.
    epochs : int, default 30
        ``solver="trainlm"``: accepted LM steps (MATLAB's epochs; the seed used "~10", which
        here leaves the training loss still falling, docs/emg_reach.md).
        ``solver="minpack"``: the limit ``max_nfev`` on MINPACK's residual evaluations.
    solver : {"trainlm", "minpack"}, default "trainlm"
        :func:`trainlm` (MATLAB's algorithm, normal equations) or
        ``scipy.optimize.least_squares(method="lm")`` (MINPACK ``lmder``, QR); both with the
        analytic Jacobian.
    n_restarts : int, default 1
        Independent initialisations; the one with the lowest training loss is kept.
    seed : int, default 0

    Attributes
    ----------
    sizes_ : tuple of int
        ``(n_in, *hidden, n_out)``.
    theta_ : ndarray, shape (P,)
        Fitted parameters (for the scaled inputs and targets).
    loss_init_, loss_ : float
        Training MSE (scaled units) at the initial and the fitted parameters.
    nfev_ : int
        Residual evaluations used by the kept restart.
    loss_history_ : list of float or None
        MSE after every epoch (``"trainlm"`` only).
    x_centre_, x_half_, y_centre_, y_half_ : ndarray
        Column scaling: ``(X - x_centre_) / x_half_`` lies in ``[-1, 1]`` on the training set.
    """

    def __init__(
        self,
        hidden: Sequence[int] = (10, 10),
        *,
        n_points: int | None = 2000,
        epochs: int = 30,
        solver: str = "trainlm",
        n_restarts: int = 1,
        seed: int = 0,
    ) -> None:
        self.hidden = tuple(int(h) for h in hidden)
        _check_sizes((1, *self.hidden, 1))
        if n_points is not None and (isinstance(n_points, bool) or int(n_points) < 1):
            raise ValueError(f"n_points must be a positive integer or None, got {n_points!r}")
        self.n_points = None if n_points is None else int(n_points)
        if int(epochs) < 1:
            raise ValueError(f"epochs must be >= 1, got {epochs!r}")
        self.epochs = int(epochs)
        if solver not in ("trainlm", "minpack"):
            raise ValueError(f"solver must be 'trainlm' or 'minpack', got {solver!r}")
        self.solver = solver
        if int(n_restarts) < 1:
            raise ValueError(f"n_restarts must be >= 1, got {n_restarts!r}")
        self.n_restarts = int(n_restarts)
        self.seed = int(seed)
        self.theta_: FloatArray | None = None

    def fit(self, X: ArrayLike, Y: ArrayLike) -> MLPDecoder:
        """Fit on features ``X`` (N, n_in) and targets ``Y`` (N, n_out) or (N,).

        Returns
        -------
        self
        """
        Xa, Ya = _check_xy(X, Y)
        rng = np.random.default_rng(self.seed)
        if self.n_points is not None and self.n_points < Xa.shape[0]:
            rows = np.sort(rng.choice(Xa.shape[0], size=self.n_points, replace=False))
            Xa, Ya = Xa[rows], Ya[rows]
        self.sizes_ = (Xa.shape[1], *self.hidden, Ya.shape[1])
        n_par = mlp_n_params(self.sizes_)
        if Xa.shape[0] * Ya.shape[1] < n_par:
            raise ValueError(
                f"Levenberg-Marquardt needs at least as many residuals as parameters: "
                f"{Xa.shape[0]} rows x {Ya.shape[1]} outputs < {n_par} parameters; "
                "give more rows (or a larger n_points)"
            )
        self.x_centre_, self.x_half_ = _minmax(Xa)
        self.y_centre_, self.y_half_ = _minmax(Ya)
        Xs = (Xa - self.x_centre_) / self.x_half_
        Ys = (Ya - self.y_centre_) / self.y_half_
        sizes = self.sizes_
        best = None
        for _ in range(self.n_restarts):
            th0 = mlp_init(sizes, rng)
            if self.solver == "trainlm":
                th, info = trainlm(
                    lambda th: mlp_residuals(th, Xs, Ys, sizes),
                    lambda th: mlp_jacobian(th, Xs, sizes),
                    th0,
                    max_epochs=self.epochs,
                )
                nfev, hist = info["nfev"], info["loss_history"]
            else:
                res = scipy.optimize.least_squares(
                    mlp_residuals,
                    th0,
                    jac=_lm_jacobian,
                    method="lm",
                    max_nfev=self.epochs,
                    args=(Xs, Ys, sizes),
                )
                th, nfev, hist = np.asarray(res.x, dtype=np.float64), int(res.nfev), None
            loss = mlp_loss(th, Xs, Ys, sizes)
            if best is None or loss < best[0]:
                best = (loss, th, nfev, hist, mlp_loss(th0, Xs, Ys, sizes))
        assert best is not None
        self.loss_, self.theta_, self.nfev_, self.loss_history_, self.loss_init_ = best
        return self

    def _check_fitted(self) -> None:
        if self.theta_ is None:
            raise NotFittedError("MLPDecoder is not fitted: call fit(X, Y) first")

    def predict(self, X: ArrayLike) -> FloatArray:
        """Decoded outputs, shape (N, n_out), in the units of the training targets.

        Raises
        ------
        ValueError
            If ``X`` does not have the ``n_in`` columns the decoder was trained on.
        """
        self._check_fitted()
        Xa = _check_X(X, self.sizes_[0])
        Xs = (Xa - self.x_centre_) / self.x_half_
        return _forward_all(self.theta_, Xs, self.sizes_)[-1] * self.y_half_ + self.y_centre_


class LinearDecoder:
    """Ridge regression ``Y ~ X W + b`` (the linear baseline).

    Minimises ``||X W + 1 b^T - Y||^2 + alpha ||W||_F^2`` (the intercept is not penalised):
    ``W = (Xc^T Xc + alpha I)^-1 Xc^T Yc`` with centred ``Xc``, ``Yc``; ``b = mean(Y) -
    mean(X) W``.

    Parameters
    ----------
    alpha : float, default 1e-3
        Ridge penalty, >= 0 (in the squared units of the features times the number of rows).

    Attributes
    ----------
    coef_ : ndarray, shape (n_in, n_out)
    intercept_ : ndarray, shape (n_out,)
    """

    def __init__(self, alpha: float = 1e-3) -> None:
        a = float(alpha)
        if not np.isfinite(a) or a < 0:
            raise ValueError(f"alpha must be finite and >= 0, got {alpha!r}")
        self.alpha = a
        self.coef_: FloatArray | None = None

    def fit(self, X: ArrayLike, Y: ArrayLike) -> LinearDecoder:
        """Fit on features ``X`` (N, n_in) and targets ``Y`` (N, n_out) or (N,); returns self."""
        Xa, Ya = _check_xy(X, Y)
        xm, ym = Xa.mean(axis=0), Ya.mean(axis=0)
        Xc, Yc = Xa - xm, Ya - ym
        A = Xc.T @ Xc + self.alpha * np.eye(Xa.shape[1])
        try:
            W = np.linalg.solve(A, Xc.T @ Yc)
        except np.linalg.LinAlgError:
            raise ValueError(
                "X^T X is singular (a constant or duplicated feature column) and alpha = 0; "
                "use alpha > 0"
            ) from None
        self.coef_ = W
        self.intercept_ = ym - xm @ W
        return self

    def predict(self, X: ArrayLike) -> FloatArray:
        """Decoded outputs, shape (N, n_out).

        Raises
        ------
        ValueError
            If ``X`` does not have the ``n_in`` columns the decoder was trained on.
        """
        if self.coef_ is None:
            raise NotFittedError("LinearDecoder is not fitted: call fit(X, Y) first")
        Xa = _check_X(X, self.coef_.shape[0])
        return Xa @ self.coef_ + self.intercept_
