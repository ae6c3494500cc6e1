"""Streaming (causal, stateful) filters: an FIR + rational-section cascade and a moving maximum.

They run coefficients designed in :mod:`hsmmgmr.emg.design` on chunks of a multi-channel signal
and keep their state between calls, so that filtering in chunks of any size gives the result of
filtering at once. All states start from zero (signal at rest before the first sample).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.ndimage
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import positive_int

try:  # private scipy module: optional, see _pick_linear_filter
    from scipy.signal import _sigtools
except ImportError:  # pragma: no cover - depends on the scipy build
    _sigtools = None

__all__ = ["CausalFIR", "CausalLTI", "MovingMax"]

FloatArray = NDArray[np.float64]


def _pick_linear_filter() -> Any:
    """``lfilter``'s C kernel without its Python argument handling, if it behaves identically.

    ``scipy.signal.lfilter`` spends ~2/3 of a 20-sample call in argument conversion and
    checks; the streaming stages call it with already-validated float64 arrays, so they call
    the kernel ``scipy.signal._sigtools._linear_filter(b, a, x, axis, zi)`` directly. It is a
    private function: it is used only if it exists and reproduces ``lfilter`` bit for bit on
    a probe, otherwise the public ``lfilter`` is used.
    """

    def public(b, a, x, axis, zi):
        return scipy.signal.lfilter(b, a, x, axis=axis, zi=zi)

    try:
        kernel = _sigtools._linear_filter
        probe = np.random.default_rng(0).normal(size=(7, 3))
        b = np.array([0.2, 0.3, 0.1])
        a = np.array([1.0, -0.5, 0.1])
        zi = np.full((2, 3), 0.25)
        y1, z1 = kernel(b, a, probe, 0, zi)
        y2, z2 = public(b, a, probe, 0, zi)
        if np.array_equal(y1, y2) and np.array_equal(z1, z2):
            return kernel
    except Exception:  # noqa: BLE001 - any failure of the private API (or its absence): public
        pass
    return public


_linear_filter = _pick_linear_filter()


class CausalLTI:
    """Streaming causal linear filter: an FIR followed by a cascade of rational sections.

    ``y = sections[-1](... sections[0](fir(x)))`` with ``fir(x)[t] = sum_k taps[k] x[t - k]``
    and each section ``(b, a)`` a ``scipy.signal.lfilter`` transfer function, the same filter
    on every channel. State: the last ``len(taps) - 1`` inputs and the ``lfilter`` (direct
    form II transposed) state of every section, zeros at start (signal at rest before the
    first sample).

    Implementation, chosen for 10-20 sample chunks in a control loop:

    - the FIR is one product with a banded Toeplitz matrix over ``[history; chunk]`` (cached
      for the last few chunk lengths; long inputs go in blocks of 256 samples), 5-15x faster
      than ``lfilter`` with a 100-1000 sample state; its outputs are dot products of the same
      numbers whatever the chunking, so chunked and whole-signal results agree to ~1e-16
      relative;
    - each rational section is one ``lfilter`` call with its state (the recursion ``sosfilt``
      uses per section, at a quarter of ``sosfilt``'s per-call overhead). Its output is
      bit-identical whatever the chunking. A block state-space form (one matrix product for
      the whole chain) was tried and rejected: with the poles near 1 of a 2.5 Hz low-pass at
      2 kHz it was 3-10x less accurate than ``sosfilt`` and chunked/whole results drifted
      apart by ~1e-12 relative over 10^5 samples.

    Parameters
    ----------
    taps : array_like, shape (L,)
        FIR taps, ``taps[0]`` multiplies the current sample; ``[1.0]`` for none.
    sections : sequence of (b, a)
        Rational sections applied after the FIR, e.g. the rows of a Butterworth ``sos``.
    n_channels : int
    """

    _BLOCK = 256
    _CACHE = 4

    def __init__(
        self,
        taps: ArrayLike,
        sections: list[tuple[ArrayLike, ArrayLike]] | tuple = (),
        n_channels: int = 1,
    ) -> None:
        self.taps = np.array(taps, dtype=np.float64).reshape(-1)
        if self.taps.size == 0 or not np.isfinite(self.taps).all():
            raise ValueError("taps must be a non-empty finite vector")
        self.sections = []
        for b, a in sections:
            b = np.atleast_1d(np.asarray(b, dtype=np.float64))
            a = np.atleast_1d(np.asarray(a, dtype=np.float64))
            if a[0] == 0 or not (np.isfinite(a).all() and np.isfinite(b).all()):
                raise ValueError("section denominators need a[0] != 0 and finite coefficients")
            # normalised so that a[0] == 1 (what lfilter does internally)
            self.sections.append((np.ascontiguousarray(b / a[0]), np.ascontiguousarray(a / a[0])))
        self.n_channels = positive_int(n_channels, "n_channels")
        self._rev = self.taps[::-1].copy()
        self._mats: dict[int, FloatArray] = {}
        self.reset()

    @classmethod
    def from_sos(cls, sos: ArrayLike, n_channels: int, taps: ArrayLike = (1.0,)) -> CausalLTI:
        """FIR ``taps`` followed by the second-order sections ``sos`` (shape (k, 6))."""
        sos = np.atleast_2d(np.asarray(sos, dtype=np.float64))
        return cls(taps, [(row[:3], row[3:]) for row in sos], n_channels)

    def reset(self) -> None:
        """Zero input history and section states."""
        self._hist = np.zeros((self.taps.size - 1, self.n_channels))
        self._zi = [np.zeros((max(b.size, a.size) - 1, self.n_channels)) for b, a in self.sections]

    def _matrix(self, n: int) -> FloatArray:
        m = self._mats.get(n)
        if m is None:
            L = self.taps.size
            m = np.zeros((n, n + L - 1))
            for i in range(n):
                m[i, i : i + L] = self._rev
            if len(self._mats) >= self._CACHE:
                self._mats.pop(next(iter(self._mats)))
            self._mats[n] = m
        return m

    def _fir(self, x: FloatArray) -> FloatArray:
        L = self.taps.size
        if L == 1:
            return x * self.taps[0] if self.taps[0] != 1.0 else x
        out = np.empty_like(x)
        for start in range(0, x.shape[0], self._BLOCK):
            blk = x[start : start + self._BLOCK]
            ext = np.concatenate((self._hist, blk), axis=0)
            out[start : start + blk.shape[0]] = self._matrix(blk.shape[0]) @ ext
            self._hist = ext[ext.shape[0] - (L - 1) :]
        return out

    def __call__(self, x: FloatArray) -> FloatArray:
        """Filter a chunk (n, C) -> (n, C).

        ``x`` must be a finite float64 array; it is not checked for NaN here (this is the inner
        loop of :class:`Envelope`, which validates its input once).
        """
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.n_channels:
            raise ValueError(f"chunk must have shape (n, {self.n_channels}), got {x.shape}")
        if x.shape[0] == 0:
            return np.zeros_like(x)
        y = np.ascontiguousarray(self._fir(x))
        for i, (b, a) in enumerate(self.sections):
            if self._zi[i].shape[0] == 0:
                y = y * b[0]
            else:
                y, self._zi[i] = _linear_filter(b, a, y, 0, self._zi[i])
        return y


class CausalFIR(CausalLTI):
    """Streaming causal FIR ``y[t] = sum_k taps[k] x[t - k]`` (see :class:`CausalLTI`)."""

    def __init__(self, taps: ArrayLike, n_channels: int) -> None:
        super().__init__(taps, (), n_channels)


class MovingMax:
    """Streaming causal moving maximum over the last ``n`` samples (seed 003: ``max |x_{t-k:t}|``).

    Parameters
    ----------
    n : int
        Window length, samples (>= 1).
    n_channels : int
        Number of channels of the chunks.

    Notes
    -----
    The history starts at zero, which is the rest value of the rectified signals this is used
    on; on signed input the first ``n - 1`` outputs would see those zeros.
    """

    def __init__(self, n: int, n_channels: int) -> None:
        self.n = positive_int(n, "n", "number of samples")
        # Inputs are rectified (>= 0); zeros = sensor at rest before the first sample.
        self.buf = np.zeros((n - 1, n_channels))

    def __call__(self, x: FloatArray) -> FloatArray:
        """Filter a chunk (n_samples, C) -> (n_samples, C) (finite float64, not re-checked)."""
        if self.n == 1:
            return x.copy()
        ext = np.concatenate((self.buf, x), axis=0)
        self.buf = ext[ext.shape[0] - (self.n - 1) :].copy()
        # origin (n - 1) // 2 puts the window at [j - n + 1, j]; the rows kept (j >= n - 1)
        # have their whole window inside ext, so the edge mode never matters. The cost per
        # sample does not grow with the window (van Herk/Gil-Werman in scipy.ndimage).
        y = scipy.ndimage.maximum_filter1d(ext, self.n, axis=0, origin=(self.n - 1) // 2)
        return y[self.n - 1 :]
