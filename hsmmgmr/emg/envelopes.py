"""sEMG amplitude envelopes: the causal streaming :class:`Envelope` and the whole-signal
:func:`envelope` (causal or zero-phase).

Four envelope kinds, each with its source (settings: :mod:`hsmmgmr.emg.envelope_options`):

``"paper"`` (main paper ``seeds/001``, section II-B; ``docs/method.md`` section 2)
    DC removal (2nd-order Butterworth high-pass, default 20 Hz), full-wave rectification,
    moving average (default 50 ms), 2nd-order Butterworth low-pass at 2.5 Hz.
``"rectify_lowpass"`` (``seeds/002``, sections 3.2 and 3.4)
    DC removal (same high-pass), full-wave rectification, 2nd-order Butterworth low-pass at
    3.6 Hz.
``"movmax_savgol"`` (``seeds/003``, section II-A, eq. 1)
    Subtract a fixed mean, divide by a fixed normalisation factor, full-wave rectify, moving
    maximum (50 samples at the seed's 1 kHz), Savitzky-Golay smoothing (500 samples, degree 5)
    evaluated at the newest sample of its window, which is a fixed FIR filter over past samples.
``"activation"`` (``seeds/002``, section 4.4, eqs. 23-28)
    The ``"rectify_lowpass"`` envelope, optionally normalised, fed through the 2nd-order
    recursive muscle-activation filter ``u(t) = alpha e(t-d) - beta1 u(t-1) - beta2 u(t-2)``
    with electromechanical delay ``d`` (:mod:`hsmmgmr.emg.activation`).

Streaming: :class:`Envelope` keeps all filter states (``scipy.signal`` ``zi`` vectors) and ring
buffers between calls, so processing a signal in chunks of any size gives the same output as
processing it at once (to rounding, ~1e-15). All states start from zero, i.e. the sensor is
assumed at rest before the first sample; expect a start-up transient of about one high-pass /
low-pass time constant.

The sampling rate ``fs`` (Hz) is always an explicit argument. A cut-off at or above the Nyquist
frequency ``fs / 2`` raises ``ValueError``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import check_fs, finite_2d, positive_int
from hsmmgmr.emg.design import (
    activation_filter_coeffs,
    butter_sos,
    savgol_causal_coeffs,
    savgol_taps,
)
from hsmmgmr.emg.envelope_options import (
    KINDS,
    ActivationOptions,
    EnvelopeOptions,
    MovmaxSavgolOptions,
    PaperOptions,
    make_options,
    options_dict,
)
from hsmmgmr.emg.streaming import CausalFIR, CausalLTI, MovingMax

__all__ = ["KINDS", "Envelope", "envelope", "fit_normalisation"]

FloatArray = NDArray[np.float64]

_SIGNAL_HINT = "remove or interpolate it first (hsmmgmr.emg.check_signal reports all of them)"


def fit_normalisation(x: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Mean and normalisation factor for ``"movmax_savgol"`` from a training recording.

    Seed 003 subtracts a per-channel mean and normalises to +-1 amplitude with constants
    "extracted from a training data set and kept constant within an experimental session".

    Parameters
    ----------
    x : array_like, shape (T, C) or (T,)
        Raw sEMG of the training recording.

    Returns
    -------
    mean : ndarray, shape (C,)
    scale : ndarray, shape (C,)
        ``max |x - mean|`` per channel (1 for a constant channel, to avoid dividing by 0).
    """
    arr, _ = finite_2d(x, "x", hint=_SIGNAL_HINT)
    mean = arr.mean(axis=0)
    scale = np.abs(arr - mean).max(axis=0)
    return mean, np.where(scale > 0, scale, 1.0)


def _per_channel(value: Any, n_channels: int, name: str, default: float) -> FloatArray:
    if value is None:
        return np.full(n_channels, default)
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (n_channels,)).copy()
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _channel_scale(value: Any, n_channels: int) -> FloatArray:
    """``scale`` per channel (default 1), finite and > 0."""
    scale = _per_channel(value, n_channels, "scale", 1.0)
    if np.any(scale <= 0):
        raise ValueError(f"scale must be > 0 per channel, got {scale}")
    return scale


class Envelope:
    """Causal streaming sEMG envelope; state is kept between :meth:`process` calls.

    Parameters
    ----------
    kind : {"paper", "rectify_lowpass", "movmax_savgol", "activation"} or EnvelopeOptions
        See the module docstring for the stages and sources of each kind. Instead of a name, a
        settings object (:class:`~hsmmgmr.emg.envelope_options.PaperOptions`,
        ``RectifyLowpassOptions``, ``MovmaxSavgolOptions``, ``ActivationOptions``) may be
        given; it carries its kind, and no keyword options are then accepted.
    fs : float
        Sampling rate of the input (Hz).
    n_channels : int, optional
        Number of channels; if omitted it is taken from the first chunk.
    **options
        Per-kind settings, the fields of the kind's dataclass (defaults in brackets):

        - paper: ``highpass_hz`` [20.0, None disables DC removal], ``highpass_order`` [2],
          ``ma_window_s`` [0.05 s], ``lowpass_hz`` [2.5], ``lowpass_order`` [2].
        - rectify_lowpass: ``highpass_hz`` [20.0], ``highpass_order`` [2],
          ``lowpass_hz`` [3.6], ``lowpass_order`` [2].
        - movmax_savgol: ``mean`` [0] and ``scale`` [1] (per channel, from
          :func:`fit_normalisation` on a training recording), ``movmax_window`` and
          ``savgol_window`` in samples [seed values 50 / 500 at 1 kHz scaled to ``fs``, see
          :func:`hsmmgmr.emg.design.seed003_window`], ``savgol_degree`` [5].
        - activation: the rectify_lowpass options, ``scale`` [1] (the envelope is divided by it
          before the activation filter, e.g. an MVC envelope level), and either ``params``
          (:class:`~hsmmgmr.emg.activation.ActivationFilterParams`) or ``gamma1``,
          ``gamma2``, ``delay`` (samples)
          [:func:`~hsmmgmr.emg.activation.default_activation_params`].

    Attributes
    ----------
    kind : str
        The kind's name.
    settings_ : EnvelopeOptions
        The resolved settings (rate-dependent defaults filled in).
    options_ : dict
        The same as a plain dict (field order; ``"paper"`` adds ``ma_window`` in samples).
    n_channels_ : int or None
        Channel count, fixed by the first chunk.
    """

    def __init__(
        self,
        kind: str | EnvelopeOptions = "paper",
        fs: float | None = None,
        n_channels: int | None = None,
        **options: Any,
    ) -> None:
        if fs is None:
            raise ValueError(
                "fs (sampling rate, Hz) is required, e.g. Envelope(kind='paper', fs=200.0): "
                "every cut-off and window depends on it"
            )
        self.fs = check_fs(fs)
        self.settings_: EnvelopeOptions = make_options(kind, **options).resolve(self.fs)
        self.kind: str = self.settings_.kind
        self.options_ = options_dict(self.settings_, self.fs)
        self.n_channels_: int | None = None
        self._stages: list[Callable[[FloatArray], FloatArray]] = []
        if n_channels is not None:
            self._build(positive_int(n_channels, "n_channels"))

    # -- construction ------------------------------------------------------------------------
    def _build(self, c: int) -> None:
        o, fs = self.settings_, self.fs
        stages: list[Callable[[FloatArray], FloatArray]] = []
        if isinstance(o, MovmaxSavgolOptions):
            mean = _per_channel(o.mean, c, "mean", 0.0)
            inv = 1.0 / _channel_scale(o.scale, c)
            stages.append(lambda x, m=mean, inv=inv: np.abs((x - m) * inv))
            stages.append(MovingMax(o.movmax_window, c))
            stages.append(CausalFIR(savgol_causal_coeffs(o.savgol_window, o.savgol_degree), c))
        else:  # paper, rectify_lowpass, activation
            if o.highpass_hz is not None:
                hp = butter_sos(o.highpass_hz, fs, o.highpass_order, "highpass")
                stages.append(CausalLTI.from_sos(hp, c))
            stages.append(np.abs)
            # Everything after the rectifier is linear and time-invariant: one fused stage.
            if isinstance(o, PaperOptions):
                n = o.ma_window(fs)
                taps = np.full(n, 1.0 / n)
            else:
                taps = [1.0]
            lp = butter_sos(o.lowpass_hz, fs, o.lowpass_order)
            sections = [(row[:3], row[3:]) for row in lp]
            if isinstance(o, ActivationOptions):
                sections.append(activation_filter_coeffs(o.gamma1, o.gamma2, o.delay))
            stages.append(CausalLTI(taps, sections, c))
            if isinstance(o, ActivationOptions):
                # per-channel scaling commutes with the (channel-wise identical) LTI chain
                inv = 1.0 / _channel_scale(o.scale, c)
                stages.append(lambda x, inv=inv: x * inv)
        self._stages = stages
        self.n_channels_ = c

    def reset(self) -> None:
        """Forget all filter states (as if no sample had been seen)."""
        c = self.n_channels_
        self._stages = []
        self.n_channels_ = None
        if c is not None:
            self._build(c)

    # -- processing --------------------------------------------------------------------------
    def process(self, chunk: ArrayLike) -> FloatArray:
        """Filter the next chunk of samples.

        Parameters
        ----------
        chunk : array_like, shape (n, C) or (n,)
            Raw sEMG (any unit; the envelope has the same unit). ``n`` may be 0.

        Returns
        -------
        y : ndarray, same shape as ``chunk``
            Envelope samples aligned with the input samples (causal: ``y[t]`` uses inputs up
            to ``t`` only).

        Raises
        ------
        ValueError
            On non-finite input (row and column named) or a channel count that differs from
            earlier chunks.
        """
        x, was_1d = finite_2d(chunk, "chunk", hint=_SIGNAL_HINT)
        if self.n_channels_ is None:
            self._build(x.shape[1])
        elif x.shape[1] != self.n_channels_:
            raise ValueError(
                f"chunk has {x.shape[1]} channels but this Envelope was started with "
                f"{self.n_channels_}; call reset() or make a new Envelope"
            )
        y = x
        if x.shape[0] > 0:
            for stage in self._stages:
                y = stage(y)
        else:
            y = np.zeros_like(x)
        return y[:, 0] if was_1d else y

    def __repr__(self) -> str:
        shown = {k: v for k, v in self.options_.items() if k != "params"}
        return f"Envelope(kind={self.kind!r}, fs={self.fs}, {shown})"


def _centered_window_op(x: FloatArray, n: int, op: str) -> FloatArray:
    """Centred moving mean/max with edge padding (offline variants)."""
    if n == 1:
        return x.copy()
    left = (n - 1) // 2
    right = n - 1 - left
    ext = np.pad(x, ((left, right), (0, 0)), mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(ext, n, axis=0)
    return win.mean(axis=-1) if op == "mean" else win.max(axis=-1)


def _filtfilt(sos: FloatArray, x: FloatArray) -> FloatArray:
    # Short signals: sosfiltfilt's default padding needs > 3 * (2 * n_sections + 1) samples.
    padlen = min(3 * (2 * sos.shape[0] + 1), x.shape[0] - 1)
    return scipy.signal.sosfiltfilt(sos, x, axis=0, padlen=max(padlen, 0))


def envelope(
    x: ArrayLike,
    fs: float,
    kind: str | EnvelopeOptions = "paper",
    causal: bool = True,
    **options: Any,
) -> FloatArray:
    """Envelope of a whole recording.

    Parameters
    ----------
    x : array_like, shape (T, C) or (T,)
        Raw sEMG.
    fs : float
        Sampling rate (Hz).
    kind : str or EnvelopeOptions, default "paper"
        One of :data:`KINDS` or a settings object; options as in :class:`Envelope`.
    causal : bool, default True
        True: identical to ``Envelope(kind, fs, **options).process(x)`` (what a control loop
        sees, with its lag). False: offline zero-phase variant, no lag: the Butterworth stages
        run forwards and backwards (``sosfiltfilt``; the magnitude response is squared, so the
        -3 dB point of the 2.5 Hz low-pass moves to about 2.0 Hz), and the moving average /
        moving max / Savitzky-Golay windows are centred. Not available for ``"activation"``,
        whose delay is part of the physiological model.

    Returns
    -------
    y : ndarray, same shape as ``x``
    """
    fs = check_fs(fs)
    if causal:
        return Envelope(kind, fs, **options).process(x)
    if kind == "activation" or isinstance(kind, ActivationOptions):
        raise ValueError(
            "kind='activation' has no zero-phase variant: its electromechanical delay is part of "
            "the model; use causal=True"
        )
    o = make_options(kind, **options).resolve(fs)
    arr, was_1d = finite_2d(x, "x", hint=_SIGNAL_HINT)
    if arr.shape[0] == 0:
        return np.zeros_like(arr[:, 0] if was_1d else arr)
    if isinstance(o, MovmaxSavgolOptions):
        c = arr.shape[1]
        mean = _per_channel(o.mean, c, "mean", 0.0)
        scale = _channel_scale(o.scale, c)
        y = np.abs((arr - mean) / scale)
        y = _centered_window_op(y, o.movmax_window, "max")
        n = o.savgol_window
        taps = savgol_taps(n, o.savgol_degree, (n - 1) // 2)
        left = (n - 1) // 2
        ext = np.pad(y, ((left, n - 1 - left), (0, 0)), mode="edge")
        y = np.lib.stride_tricks.sliding_window_view(ext, n, axis=0) @ taps
    else:  # paper, rectify_lowpass
        y = arr
        if o.highpass_hz is not None:
            sos = butter_sos(o.highpass_hz, fs, o.highpass_order, "highpass")
            y = _filtfilt(sos, y)
        y = np.abs(y)
        if isinstance(o, PaperOptions):
            y = _centered_window_op(y, o.ma_window(fs), "mean")
        y = _filtfilt(butter_sos(o.lowpass_hz, fs, o.lowpass_order), y)
    return y[:, 0] if was_1d else y
