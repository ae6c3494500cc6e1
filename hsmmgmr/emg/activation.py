"""The recursive muscle-activation filter of seed 002 (section 4.4, eqs. 23-29).

``u(t) = alpha e(t - d) - beta1 u(t-1) - beta2 u(t-2)`` turns a rectified, low-pass filtered
(and normalised) EMG envelope ``e`` into a muscle activation ``u`` with an electromechanical
delay ``d``; :func:`fit_activation_filter` fits ``(gamma1, gamma2, d)`` to a measured force
(eq. 29). The transfer function itself is designed by
:func:`hsmmgmr.emg.design.activation_filter_coeffs`; the streaming form is the ``"activation"``
kind of :class:`hsmmgmr.emg.envelopes.Envelope`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import scipy.optimize
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import check_fs, finite_1d, finite_2d, positive_int
from hsmmgmr.emg.design import activation_filter_coeffs

__all__ = [
    "ActivationFilterParams",
    "activation_filter",
    "default_activation_params",
    "fit_activation_filter",
]

FloatArray = NDArray[np.float64]

_SIGNAL_HINT = "remove or interpolate it first (hsmmgmr.emg.check_signal reports all of them)"


@dataclass(frozen=True)
class ActivationFilterParams:
    """Parameters of the recursive activation filter (seed 002, eqs. 23-28).

    Attributes
    ----------
    gamma1, gamma2 : float
        Pole parameters, ``|gamma| < 1`` (eqs. 26-27). The poles are at ``z = -gamma1`` and
        ``z = -gamma2``; negative gammas give a smooth, non-negative impulse response.
    delay : int
        Electromechanical delay ``d`` in samples (``>= 0``).
    fs : float
        Sampling rate (Hz) the parameters refer to (they are per-sample quantities).
    gain, offset : float
        Linear map from activation to the fitted force, ``f ~ gain * u + offset`` (set by
        :func:`fit_activation_filter`; 1 and 0 otherwise).
    sse : float
        Sum of squared force residuals of the fit (eq. 29); NaN if not fitted.
    """

    gamma1: float
    gamma2: float
    delay: int
    fs: float
    gain: float = 1.0
    offset: float = 0.0
    sse: float = float("nan")

    @property
    def beta1(self) -> float:
        """Eq. (24): ``beta1 = gamma1 + gamma2``."""
        return self.gamma1 + self.gamma2

    @property
    def beta2(self) -> float:
        """Eq. (25): ``beta2 = gamma1 * gamma2``."""
        return self.gamma1 * self.gamma2

    @property
    def alpha(self) -> float:
        """Eq. (28): ``alpha = 1 + beta1 + beta2`` (unit DC gain)."""
        return 1.0 + self.beta1 + self.beta2

    @property
    def delay_s(self) -> float:
        """Electromechanical delay in seconds."""
        return self.delay / self.fs

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON dictionary (NaN sse stored as None)."""
        d = asdict(self)
        if not np.isfinite(d["sse"]):
            d["sse"] = None
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ActivationFilterParams:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        if d.get("sse") is None:
            d["sse"] = float("nan")
        return cls(**d)


def activation_filter(e: ArrayLike, gamma1: float, gamma2: float, delay: int) -> FloatArray:
    """Apply the activation filter of eq. (23) along axis 0 (zero initial state).

    Parameters
    ----------
    e : array_like, shape (T,) or (T, C)
        Rectified, low-pass filtered (and normalised) EMG.
    gamma1, gamma2, delay : see :func:`hsmmgmr.emg.design.activation_filter_coeffs`.

    Returns
    -------
    u : ndarray, same shape as ``e``
    """
    arr, was_1d = finite_2d(e, "e", hint=_SIGNAL_HINT)
    b, a = activation_filter_coeffs(gamma1, gamma2, delay)
    u = scipy.signal.lfilter(b, a, arr, axis=0)
    return u[:, 0] if was_1d else u


def default_activation_params(fs: float) -> ActivationFilterParams:
    """Illustrative activation-filter defaults for the rate ``fs`` (Hz).

    Two real poles with 40 ms time constants and a 40 ms electromechanical delay (order of
    magnitude of published values). Fit them to a force with :func:`fit_activation_filter` for
    real use.

    Parameters
    ----------
    fs : float
        Sampling rate, Hz (the gammas and the delay are per-sample quantities).

    Returns
    -------
    ActivationFilterParams
    """
    fs = check_fs(fs)
    g = -float(np.exp(-1.0 / (0.04 * fs)))
    return ActivationFilterParams(gamma1=g, gamma2=g, delay=int(round(0.04 * fs)), fs=fs)


def _sse_linear(u: FloatArray, f: FloatArray) -> tuple[float, float, float]:
    """Least-squares ``f ~ g u + o``; returns (sse, g, o)."""
    um, fm = u.mean(), f.mean()
    du, df = u - um, f - fm
    suu = float(du @ du)
    g = float(du @ df) / suu if suu > 0 else 0.0
    o = fm - g * um
    r = df - g * du
    return float(r @ r), g, float(o)


def fit_activation_filter(
    emg_envelope: ArrayLike,
    force: ArrayLike,
    fs: float,
    *,
    max_delay_s: float = 0.15,
    delay_step: int = 1,
    skip_s: float = 0.0,
    allow_oscillation: bool = False,
) -> ActivationFilterParams:
    """Fit ``(gamma1, gamma2, d)`` of the activation filter to a measured force (eq. 29).

    The force estimate is ``f_est = gain * u + offset`` with ``u`` the activation-filter
    output of ``emg_envelope``; the cost is ``sum_t (f_est - f_sens)^2`` (eq. 29). For every
    integer delay ``d`` in ``0 .. max_delay_s * fs`` (step ``delay_step``) the gammas are fitted
    by ``scipy.optimize.minimize`` (Nelder-Mead) with ``gain`` and ``offset`` solved in closed
    form (linear least squares); the best ``d`` wins. The gammas are parameterised so that the
    constraints always hold: ``gamma = -sigmoid(theta)`` in ``(-1, 0)`` (real poles in
    ``(0, 1)``: stable, eqs. 26-27, and a non-negative impulse response, so that with the unit
    DC gain of eq. 28 the activation never exceeds the input's maximum), or
    ``gamma = tanh(theta)`` in ``(-1, 1)`` if ``allow_oscillation``.

    Parameters
    ----------
    emg_envelope : array_like, shape (T,)
        Rectified, low-pass filtered (normalised) EMG, ``e`` in eq. 23.
    force : array_like, shape (T,)
        Measured force on the same time base.
    fs : float
        Sampling rate (Hz) of both signals.
    max_delay_s : float, default 0.15
        Largest electromechanical delay searched (s).
    delay_step : int, default 1
        Step of the delay grid (samples); use > 1 at high rates for speed.
    skip_s : float, default 0
        Seconds excluded from the cost at the start (filter start-up transient).
    allow_oscillation : bool, default False
        Allow positive gammas (complex/negative real poles).

    Returns
    -------
    ActivationFilterParams
        With ``gain``, ``offset`` and the minimal ``sse``.
    """
    fs = check_fs(fs)
    e = finite_1d(emg_envelope, "emg_envelope")
    f = finite_1d(force, "force")
    if e.shape != f.shape:
        raise ValueError(f"emg_envelope and force differ in length: {e.size} vs {f.size}")
    skip = int(round(skip_s * fs))
    max_d = int(round(max_delay_s * fs))
    if skip + max_d + 10 >= e.size:
        raise ValueError(
            f"recording too short ({e.size} samples) for skip_s={skip_s}, max_delay_s={max_delay_s}"
        )
    step = positive_int(delay_step, "delay_step", "(samples)")

    if allow_oscillation:
        to_gamma = np.tanh
        theta0s = [np.array([0.0, 0.0]), np.array([-1.5, -0.5]), np.array([-2.5, -2.5])]
    else:

        def to_gamma(t: FloatArray) -> FloatArray:
            return -0.5 * (1.0 + np.tanh(0.5 * np.asarray(t)))  # -sigmoid, overflow-free

        theta0s = [np.array([0.0, 0.0]), np.array([2.0, 4.0]), np.array([5.0, 5.0])]

    fs_tail = f[skip:]

    def cost(theta: FloatArray, d: int) -> float:
        g1, g2 = to_gamma(theta)
        if abs(g1) >= 1.0 or abs(g2) >= 1.0:  # sigmoid/tanh saturating in float
            return float("inf")
        b, a = activation_filter_coeffs(g1, g2, d)
        u = scipy.signal.lfilter(b, a, e)
        return _sse_linear(u[skip:], fs_tail)[0]

    best: tuple[float, FloatArray, int] | None = None
    for d in range(0, max_d + 1, step):
        for th0 in theta0s:
            res = scipy.optimize.minimize(
                cost,
                th0,
                args=(d,),
                method="Nelder-Mead",
                options={"xatol": 1e-6, "fatol": 1e-12, "maxiter": 2000},
            )
            if best is None or res.fun < best[0]:
                best = (float(res.fun), np.asarray(res.x), d)
    assert best is not None
    _, theta, d = best
    g1, g2 = (float(v) for v in to_gamma(theta))
    b, a = activation_filter_coeffs(g1, g2, d)
    u = scipy.signal.lfilter(b, a, e)
    sse, gain, offset = _sse_linear(u[skip:], fs_tail)
    return ActivationFilterParams(
        gamma1=g1, gamma2=g2, delay=d, fs=fs, gain=gain, offset=offset, sse=sse
    )
