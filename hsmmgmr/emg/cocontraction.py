"""Co-contraction index p (eq. 8) and the stiffness coefficient c(p) (eq. 9) of the main paper.

Section II-B of ``../shared/seeds/001_*``, with the conventions of ``docs/method.md``
section 2. The batch function and the stream compute eq. (8) with the same kernel, so they
agree bit for bit on a signal given at once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import finite_1d, int_at_least

__all__ = [
    "CocontractionStream",
    "c_of_p",
    "check_gammas",
    "cocontraction_index",
    "stiffness_factor",
]

FloatArray = NDArray[np.float64]

_ENVELOPE_HINT = "clean or interpolate the envelope before computing the co-contraction index"


def _past_window_mean(s: FloatArray, window: int) -> FloatArray:
    """Eq. (8) on ``s = [W rows of history, the first of them 0; n new rows]`` -> p, (n, ...).

    Row ``i`` of the result is the sum of the ``W - 1`` rows before new row ``i``, divided by
    ``W``. The zero first row lets one cumulative sum give every window sum as a difference.
    """
    csum = np.cumsum(s, axis=0)
    n = s.shape[0] - window
    return (csum[window - 1 : window - 1 + n] - csum[:n]) / window


def cocontraction_index(
    e_agonist: ArrayLike,
    e_antagonist: ArrayLike,
    window: int = 40,
) -> FloatArray:
    """Co-contraction (muscle stiffness) indicator p_t, eq. (8) of the paper.

    ``p_t = (1/W) * (sum_{k=1}^{W-1} E_B(t-k) + sum_{k=1}^{W-1} E_T(t-k))``

    exactly as written in the paper and ``docs/method.md`` section 2: the sum runs over the
    ``W - 1`` strictly past samples (the current sample ``t`` is not included) and is divided by
    ``W`` (not ``W - 1``). The index is therefore causal: ``p_t`` depends only on samples
    ``< t``. For a constant envelope ``E_B = E_T = e`` the steady-state value is
    ``2 e (W - 1) / W``.

    Start-up (the first ``W`` samples): samples before the start of the recording are taken as
    zero, i.e. the muscles are assumed at rest (a calibrated, baseline-subtracted envelope is 0
    at rest). Hence ``p_0 = 0`` and, for ``1 <= t < W``, only the ``t`` available past samples
    enter the sum (still divided by ``W``). This is the same value a streaming implementation
    whose delay line is initialised with zeros produces (:class:`CocontractionStream`).

    Parameters
    ----------
    e_agonist, e_antagonist : array_like, shape (T,)
        Envelopes of the agonist (biceps, ``E_B``) and antagonist (triceps, ``E_T``), normally
        baseline-subtracted and MVC-normalised (dimensionless, rest near 0, MVC near 1).
    window : int, default 40
        Window size ``W`` (samples, paper: 40), ``W >= 2``.

    Returns
    -------
    p : ndarray, shape (T,)
        Co-contraction index (same unit as the envelopes).

    Raises
    ------
    ValueError
        If the inputs are not 1-D of equal length, contain non-finite values, or ``window < 2``.
    """
    eb = finite_1d(e_agonist, "e_agonist", hint=_ENVELOPE_HINT)
    et = finite_1d(e_antagonist, "e_antagonist", hint=_ENVELOPE_HINT)
    if eb.shape != et.shape:
        raise ValueError(
            f"e_agonist and e_antagonist must have the same length, got {eb.shape[0]} "
            f"and {et.shape[0]}"
        )
    w = int_at_least(window, "window", 2)
    return _past_window_mean(np.concatenate((np.zeros(w), eb + et)), w)


def check_gammas(gamma1: float, gamma2: float) -> tuple[float, float]:
    """The coefficients of eq. (9) as floats: ``gamma1 >= 0`` and ``gamma2 > 0``, finite."""
    g1 = float(gamma1)
    g2 = float(gamma2)
    if not np.isfinite(g1) or g1 < 0:
        raise ValueError(f"gamma1 must be finite and >= 0, got {gamma1!r}")
    if not np.isfinite(g2) or g2 <= 0:
        raise ValueError(f"gamma2 must be finite and > 0, got {gamma2!r}")
    return g1, g2


def c_of_p(p: ArrayLike, gamma1: float, gamma2: float) -> FloatArray:
    """Eq. (9) without argument checks, for callers that validated once (a control loop).

    ``1 + gamma1 tanh(gamma2 p / 2)``; see :func:`stiffness_factor` for the derivation. A
    Python float ``p`` gives a numpy scalar equal to the element of the array result.
    """
    return 1.0 + gamma1 * np.tanh(0.5 * gamma2 * p)


def stiffness_factor(p: ArrayLike, gamma1: float, gamma2: float) -> FloatArray:
    """Stiffness coefficient c(p), eq. (9) of the paper.

    ``c(p) = 1 + gamma1 (1 - exp(-gamma2 p)) / (1 + exp(-gamma2 p))``
    ``     = 1 + gamma1 tanh(gamma2 p / 2)``

    so ``c(0) = 1`` (minimal stiffness at rest), ``c -> 1 + gamma1`` as ``p -> inf`` and
    ``c'(0) = gamma1 gamma2 / 2``. The tanh form is used because it is exact and does not
    overflow for large ``|gamma2 p|``.

    Parameters
    ----------
    p : array_like, any shape
        Co-contraction index (dimensionless when the envelopes are MVC-normalised).
    gamma1 : float
        Amplitude: the maximal relative stiffness increase, ``gamma1 >= 0``.
    gamma2 : float
        Shape (slope) coefficient, ``gamma2 > 0``, in units of 1/p.

    Returns
    -------
    c : ndarray, same shape as ``p``
        Dimensionless factor multiplying the minimal joint stiffness (eq. 7).

    Raises
    ------
    ValueError
        For non-finite ``p`` or invalid ``gamma1`` / ``gamma2``.
    """
    arr = np.asarray(p, dtype=np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"p has a non-finite value at index {idx}")
    g1, g2 = check_gammas(gamma1, gamma2)
    return c_of_p(arr, g1, g2)


class CocontractionStream:
    """Streaming eq. (8): chunks in, the same p as :func:`cocontraction_index` out.

    Keeps the last ``W - 1`` samples of ``E_B + E_T`` in a ring buffer (initialised with zeros,
    the same start-up convention as the batch function). Processing a signal in chunks of any
    size gives the batch result to rounding (the running sum is recomputed from the buffer,
    so no drift accumulates); in one chunk it is the batch result bit for bit. Several
    antagonistic pairs can be streamed at once by passing (n, P) chunks: one call instead of P
    keeps a many-channel loop cheap.

    Parameters
    ----------
    window : int, default 40
        W, samples.
    """

    def __init__(self, window: int = 40) -> None:
        self.window = int_at_least(window, "window", 2)
        self.reset()

    def reset(self) -> None:
        """Back to the start-up state (zero history; the number of pairs is free again)."""
        self._hist: FloatArray | None = None

    def process(self, e_agonist: ArrayLike, e_antagonist: ArrayLike) -> FloatArray:
        """Feed a chunk of both envelopes, shape (n,) or (n, P) each; return p, same shape."""
        eb = np.asarray(e_agonist, dtype=np.float64)
        et = np.asarray(e_antagonist, dtype=np.float64)
        if eb.ndim not in (1, 2) or eb.shape != et.shape:
            raise ValueError(
                "e_agonist and e_antagonist must have the same shape (n,) or (n, P), got "
                f"{eb.shape} and {et.shape}"
            )
        s_new = eb + et
        bad = ~np.isfinite(s_new)
        if bad.any():
            row = int(np.argwhere(bad)[0][0])
            raise ValueError(
                f"envelope chunk has a non-finite value at row {row}; {_ENVELOPE_HINT}"
            )
        if self._hist is None:
            # row 0 stays 0: the cumulative sum then starts at 0 without another concatenate
            self._hist = np.zeros((self.window,) + s_new.shape[1:])
        elif self._hist.shape[1:] != s_new.shape[1:]:
            raise ValueError(
                f"chunk has shape {s_new.shape} but the stream was started with "
                f"{self._hist.shape[1:] or 'one pair (1-D chunks)'}; call reset() first"
            )
        s = np.concatenate([self._hist, s_new])  # [0, last W-1 samples, chunk]
        p = _past_window_mean(s, self.window)
        self._hist = s[-self.window :].copy()
        self._hist[0] = 0.0
        return p
