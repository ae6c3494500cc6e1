"""Filter design for the sEMG envelopes: pure functions from settings to coefficients.

Butterworth sections, Savitzky-Golay taps (seed 003, eq. 1), the transfer function of the
seed-002 activation filter (eqs. 23-28) and the scaling of seed 003's sample-count windows to
another rate. Nothing here keeps state; the streaming filters that run these coefficients are
in :mod:`hsmmgmr.emg.streaming`.
"""

from __future__ import annotations

import numpy as np
import scipy.signal
from numpy.typing import NDArray

from hsmmgmr._validate import check_fs, int_at_least, positive_int

__all__ = [
    "SEED003_FS",
    "SEED003_MOVMAX",
    "SEED003_SAVGOL",
    "activation_filter_coeffs",
    "butter_sos",
    "check_cutoff",
    "savgol_causal_coeffs",
    "savgol_taps",
    "seed003_window",
]

FloatArray = NDArray[np.float64]

# Seed 003 states its windows in samples at a 1 kHz acquisition rate (section II-A).
SEED003_FS = 1000.0
SEED003_MOVMAX = 50
SEED003_SAVGOL = 500

_SAMPLES = "number of samples"


def check_cutoff(cutoff: float, fs: float, name: str) -> float:
    """A cut-off frequency in Hz, finite, > 0 and below the Nyquist frequency ``fs / 2``."""
    c = float(cutoff)
    if not np.isfinite(c) or c <= 0:
        raise ValueError(f"{name} must be finite and > 0 Hz, got {cutoff!r}")
    if c >= 0.5 * fs:
        raise ValueError(
            f"{name} = {c} Hz is at or above the Nyquist frequency {0.5 * fs} Hz (fs = {fs} Hz); "
            "lower the cut-off or use a higher sampling rate"
        )
    return c


def seed003_window(samples_at_1khz: int, fs: float) -> int:
    """Scale a seed-003 window length (given in samples at 1 kHz) to the rate ``fs``.

    The seed's windows (moving max 50, Savitzky-Golay 500) are in samples at a 1 kHz
    acquisition rate, i.e. 50 ms and 500 ms. Keeping the duration fixed gives
    ``round(samples * fs / 1000)`` samples (at least 1): 10 and 100 at the Myo's 200 Hz,
    100 and 1000 at 2 kHz.

    Parameters
    ----------
    samples_at_1khz : int
        Window length in samples at 1 kHz.
    fs : float
        Target sampling rate, Hz.

    Returns
    -------
    int
        Window length in samples at ``fs``.
    """
    fs = check_fs(fs)
    return max(1, int(round(samples_at_1khz * fs / SEED003_FS)))


def butter_sos(cutoff_hz: float, fs: float, order: int = 2, btype: str = "lowpass") -> FloatArray:
    """Butterworth filter in second-order sections.

    Parameters
    ----------
    cutoff_hz : float
        -3 dB cut-off (Hz), ``0 < cutoff_hz < fs / 2``.
    fs : float
        Sampling rate (Hz).
    order : int, default 2
        Filter order.
    btype : {"lowpass", "highpass"}

    Returns
    -------
    sos : ndarray, shape (ceil(order / 2), 6)
    """
    fs = check_fs(fs)
    c = check_cutoff(cutoff_hz, fs, f"{btype} cut-off")
    order = positive_int(order, "order")
    return scipy.signal.butter(order, c, btype=btype, fs=fs, output="sos")


def savgol_taps(window: int, degree: int, pos: int) -> FloatArray:
    """Savitzky-Golay taps in dot-product order (oldest sample first).

    ``taps @ x[j : j + window]`` is the value at sample ``j + pos`` of the degree-``degree``
    polynomial least-squares fitted to the window.

    Parameters
    ----------
    window : int
        Window length, samples (>= 1).
    degree : int
        Polynomial degree, ``0 <= degree < window``.
    pos : int
        Sample of the window the polynomial is evaluated at, ``0 <= pos < window``.

    Returns
    -------
    taps : ndarray, shape (window,)
        They sum to 1 and reproduce polynomials up to ``degree`` exactly (to rounding).

    Notes
    -----
    ``scipy.signal.savgol_coeffs`` is not used because it is inaccurate for long windows: it
    fits on the raw integer abscissa, whose Vandermonde matrix is ill conditioned, so its
    least-squares solver drops singular values (scipy 1.17.1: for ``(500, 5, pos=499)`` its
    taps sum to 0.0012 instead of 1, for ``(1000, 5)`` centred to 3e-10). Upstream report:
    scipy/scipy#20825 ("BUG: Numerically incorrect ``scipy.signal.savgol_coeffs``"), open;
    the proposed fix, scipy/scipy#25070, scales the abscissa as done here. A test
    (``tests/emg/test_filters.py``) fails once scipy's taps are right, so that this copy can
    then be dropped. Here the abscissa is scaled to ``[-1, 1]`` around ``pos`` and the fit is
    solved by QR, so the Vandermonde matrix stays well conditioned.
    """
    window = positive_int(window, "savgol window", _SAMPLES)
    degree = int_at_least(degree, "degree", 0)
    if degree >= window:
        raise ValueError(f"degree ({degree}) must be smaller than the window ({window} samples)")
    if not 0 <= pos < window:
        raise ValueError(f"pos must be in [0, {window - 1}], got {pos}")
    if window == 1:
        return np.ones(1)
    t = (np.arange(window, dtype=np.float64) - pos) / (window - 1)
    vander = np.vander(t, degree + 1, increasing=True)
    q, r = np.linalg.qr(vander)
    # The fitted polynomial's value at t = 0 is its constant coefficient, i.e. row 0 of the
    # pseudo-inverse R^{-1} Q^T; as a column: Q R^{-T} e0.
    e0 = np.zeros(r.shape[0])
    e0[0] = 1.0
    return np.ascontiguousarray(q @ np.linalg.solve(r.T, e0), dtype=np.float64)


def savgol_causal_coeffs(window: int, degree: int) -> FloatArray:
    """FIR taps of a Savitzky-Golay filter evaluated at the newest sample (seed 003, eq. 1).

    A degree-``degree`` polynomial is least-squares fitted to the last ``window`` samples and
    evaluated at the last one; the result is a fixed linear combination of past samples,
    ``y[n] = sum_k b[k] x[n - k]``, ``k = 0 .. window - 1`` (the seed's eq. 1 with the current
    sample included). See :func:`savgol_taps` for why scipy's ``savgol_coeffs`` is not used.

    Parameters
    ----------
    window : int
        Window length, samples.
    degree : int
        Polynomial degree, ``< window``.

    Returns
    -------
    b : ndarray, shape (window,)
        Taps in ``scipy.signal.lfilter`` order (``b[0]`` multiplies the current sample). They
        sum to 1 (a constant passes unchanged) and reproduce polynomials up to ``degree``.
    """
    window = positive_int(window, "savgol window", _SAMPLES)
    return np.ascontiguousarray(savgol_taps(window, degree, window - 1)[::-1])


def activation_filter_coeffs(
    gamma1: float, gamma2: float, delay: int
) -> tuple[FloatArray, FloatArray]:
    """Transfer function ``(b, a)`` of seed 002's eq. (23) with the constraints (24)-(28).

    ``u(t) = alpha e(t - d) - beta1 u(t-1) - beta2 u(t-2)`` (23), ``beta1 = gamma1 + gamma2``
    (24), ``beta2 = gamma1 gamma2`` (25), ``|gamma1|, |gamma2| < 1`` (26, 27) and
    ``alpha - beta1 - beta2 = 1`` (28). With the minus signs of eq. (23) a constant input ``e``
    settles at ``alpha e / (1 + beta1 + beta2)``; eq. (28) makes this ``e`` (unit DC gain), so
    ``alpha = 1 + beta1 + beta2 = (1 + gamma1)(1 + gamma2)``.

    Parameters
    ----------
    gamma1, gamma2 : float
        Pole parameters (poles at ``-gamma1``, ``-gamma2``), dimensionless.
    delay : int
        Electromechanical delay ``d``, samples (>= 0).

    Returns
    -------
    b : ndarray, shape (delay + 1,)
    a : ndarray, shape (3,)
        ``[1, beta1, beta2]``; poles ``-gamma1, -gamma2`` inside the unit circle.

    Raises
    ------
    ValueError
        If ``|gamma1| >= 1`` or ``|gamma2| >= 1`` (unstable, eqs. 26-27) or ``delay < 0``.
    """
    g1, g2 = float(gamma1), float(gamma2)
    for name, g in (("gamma1", g1), ("gamma2", g2)):
        if not np.isfinite(g) or abs(g) >= 1.0:
            raise ValueError(f"{name} must satisfy |{name}| < 1 (seed 002 eqs. 26-27), got {g}")
    d = int_at_least(delay, "delay", 0, "(samples)")
    beta1 = g1 + g2
    beta2 = g1 * g2
    alpha = 1.0 + beta1 + beta2
    b = np.zeros(d + 1)
    b[-1] = alpha
    return b, np.array([1.0, beta1, beta2])
