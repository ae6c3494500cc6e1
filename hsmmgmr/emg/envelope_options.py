"""Typed settings of the four envelope kinds, one frozen dataclass per kind.

``Envelope("paper", fs, lowpass_hz=3.0)`` and ``Envelope(PaperOptions(lowpass_hz=3.0), fs)``
build the same filter: the keyword form is turned into the dataclass by :func:`make_options`,
which names an unknown keyword and lists the valid ones. A dataclass holds what the caller gave;
:meth:`resolve` checks it against a sampling rate (cut-offs below Nyquist, positive windows,
stable activation filter) and fills the rate-dependent defaults (seed 003's windows, the
default activation filter).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from hsmmgmr._validate import positive_int
from hsmmgmr.emg.activation import ActivationFilterParams, default_activation_params
from hsmmgmr.emg.design import (
    SEED003_MOVMAX,
    SEED003_SAVGOL,
    activation_filter_coeffs,
    check_cutoff,
    seed003_window,
)

__all__ = [
    "KINDS",
    "ActivationOptions",
    "EnvelopeOptions",
    "MovmaxSavgolOptions",
    "PaperOptions",
    "RectifyLowpassOptions",
    "make_options",
    "options_dict",
]

KINDS = ("paper", "rectify_lowpass", "movmax_savgol", "activation")

_SAMPLES = "number of samples"


def _check_dc_removal_and_lowpass(o: Any, fs: float) -> None:
    if o.highpass_hz is not None:
        check_cutoff(o.highpass_hz, fs, "highpass_hz")
    check_cutoff(o.lowpass_hz, fs, "lowpass_hz")


@dataclass(frozen=True)
class PaperOptions:
    """Kind ``"paper"`` (main paper, section II-B; ``docs/method.md`` section 2).

    DC removal (Butterworth high-pass), full-wave rectification, moving average, Butterworth
    low-pass.

    Attributes
    ----------
    highpass_hz : float or None, default 20.0
        DC-removal cut-off, Hz; None disables the high-pass.
    highpass_order : int, default 2
    ma_window_s : float, default 0.05
        Moving-average window, s (rounded to whole samples, at least 1).
    lowpass_hz : float, default 2.5
        Low-pass cut-off, Hz.
    lowpass_order : int, default 2
    """

    kind: ClassVar[str] = "paper"
    highpass_hz: float | None = 20.0
    highpass_order: int = 2
    ma_window_s: float = 0.05
    lowpass_hz: float = 2.5
    lowpass_order: int = 2

    def ma_window(self, fs: float) -> int:
        """Moving-average window in samples at ``fs`` Hz (at least 1)."""
        return max(1, int(round(float(self.ma_window_s) * fs)))

    def resolve(self, fs: float) -> PaperOptions:
        """These settings checked at the rate ``fs`` (Hz); raises ``ValueError`` if invalid."""
        _check_dc_removal_and_lowpass(self, fs)
        w = float(self.ma_window_s)
        if not np.isfinite(w) or w <= 0:
            raise ValueError(f"ma_window_s must be > 0 seconds, got {self.ma_window_s!r}")
        return self


@dataclass(frozen=True)
class RectifyLowpassOptions:
    """Kind ``"rectify_lowpass"`` (seed 002, sections 3.2 and 3.4).

    DC removal, full-wave rectification, Butterworth low-pass.

    Attributes
    ----------
    highpass_hz : float or None, default 20.0
        DC-removal cut-off, Hz; None disables the high-pass.
    highpass_order : int, default 2
    lowpass_hz : float, default 3.6
        Low-pass cut-off, Hz.
    lowpass_order : int, default 2
    """

    kind: ClassVar[str] = "rectify_lowpass"
    highpass_hz: float | None = 20.0
    highpass_order: int = 2
    lowpass_hz: float = 3.6
    lowpass_order: int = 2

    def resolve(self, fs: float) -> RectifyLowpassOptions:
        """These settings checked at the rate ``fs`` (Hz); raises ``ValueError`` if invalid."""
        _check_dc_removal_and_lowpass(self, fs)
        return self


@dataclass(frozen=True)
class MovmaxSavgolOptions:
    """Kind ``"movmax_savgol"`` (seed 003, section II-A, eq. 1).

    Subtract a fixed mean, divide by a fixed normalisation factor, rectify, moving maximum,
    Savitzky-Golay smoothing evaluated at the newest sample.

    Attributes
    ----------
    mean, scale : float, array_like of shape (C,), or None
        Per-channel mean [0] and normalisation factor [1], e.g. from
        :func:`hsmmgmr.emg.envelopes.fit_normalisation` on a training recording.
    movmax_window, savgol_window : int or None
        Windows in samples; None -> the seed's 50 and 500 samples at 1 kHz scaled to ``fs``
        (:func:`hsmmgmr.emg.design.seed003_window`).
    savgol_degree : int, default 5
    """

    kind: ClassVar[str] = "movmax_savgol"
    mean: ArrayLike | None = None
    scale: ArrayLike | None = None
    movmax_window: int | None = None
    savgol_window: int | None = None
    savgol_degree: int = 5

    def resolve(self, fs: float) -> MovmaxSavgolOptions:
        """Windows filled in for ``fs`` (Hz) and checked; raises ``ValueError`` if invalid."""
        mm = (
            seed003_window(SEED003_MOVMAX, fs) if self.movmax_window is None else self.movmax_window
        )
        sg = (
            seed003_window(SEED003_SAVGOL, fs) if self.savgol_window is None else self.savgol_window
        )
        return replace(
            self,
            movmax_window=positive_int(mm, "movmax_window", _SAMPLES),
            savgol_window=positive_int(sg, "savgol_window", _SAMPLES),
        )


@dataclass(frozen=True)
class ActivationOptions:
    """Kind ``"activation"`` (seed 002, section 4.4, eqs. 23-28).

    The ``"rectify_lowpass"`` envelope divided by ``scale`` and fed through the recursive
    activation filter.

    Attributes
    ----------
    highpass_hz, highpass_order, lowpass_hz, lowpass_order
        As in :class:`RectifyLowpassOptions` (same defaults).
    scale : float, array_like of shape (C,), or None
        Per-channel divisor of the envelope before the activation filter [1], e.g. an MVC
        envelope level.
    gamma1, gamma2 : float or None
        Pole parameters of the filter; None -> :func:`default_activation_params`.
    delay : int or None
        Electromechanical delay, samples; None -> the default.
    params : ActivationFilterParams or None
        Fitted parameters (:func:`hsmmgmr.emg.activation.fit_activation_filter`) instead of
        ``gamma1``, ``gamma2``, ``delay``; their ``fs`` must be the envelope's.
    """

    kind: ClassVar[str] = "activation"
    highpass_hz: float | None = 20.0
    highpass_order: int = 2
    lowpass_hz: float = 3.6
    lowpass_order: int = 2
    scale: ArrayLike | None = None
    gamma1: float | None = None
    gamma2: float | None = None
    delay: int | None = None
    params: ActivationFilterParams | None = None

    def resolve(self, fs: float) -> ActivationOptions:
        """Filter parameters filled in for ``fs`` (Hz) and checked (stable, delay >= 0)."""
        _check_dc_removal_and_lowpass(self, fs)
        p = self.params
        if p is not None:
            if not isinstance(p, ActivationFilterParams):
                raise ValueError("params must be an ActivationFilterParams (fit_activation_filter)")
            if any(v is not None for v in (self.gamma1, self.gamma2, self.delay)):
                raise ValueError("give either params or gamma1/gamma2/delay, not both")
            if abs(p.fs - fs) > 1e-9 * fs:
                raise ValueError(
                    f"params were fitted at fs = {p.fs} Hz but the envelope runs at {fs} Hz; "
                    "the gammas and the delay are per-sample quantities, refit them"
                )
            out = replace(self, gamma1=p.gamma1, gamma2=p.gamma2, delay=p.delay)
        else:
            d = default_activation_params(fs)
            out = replace(
                self,
                gamma1=d.gamma1 if self.gamma1 is None else self.gamma1,
                gamma2=d.gamma2 if self.gamma2 is None else self.gamma2,
                delay=d.delay if self.delay is None else self.delay,
            )
        activation_filter_coeffs(out.gamma1, out.gamma2, out.delay)  # validates
        return out


EnvelopeOptions = PaperOptions | RectifyLowpassOptions | MovmaxSavgolOptions | ActivationOptions

_BY_KIND: dict[str, type] = {
    c.kind: c for c in (PaperOptions, RectifyLowpassOptions, MovmaxSavgolOptions, ActivationOptions)
}


def make_options(kind: str | EnvelopeOptions, **options: Any) -> EnvelopeOptions:
    """The typed settings of ``kind`` from keyword options (``Envelope``'s keyword form).

    Parameters
    ----------
    kind : str or EnvelopeOptions
        One of :data:`KINDS`, or an options instance (returned as is; then no keywords).
    **options
        Fields of the kind's dataclass.

    Returns
    -------
    PaperOptions, RectifyLowpassOptions, MovmaxSavgolOptions or ActivationOptions

    Raises
    ------
    ValueError
        For an unknown kind or option (the valid ones are listed).
    """
    if isinstance(kind, tuple(_BY_KIND.values())):
        if options:
            raise ValueError(
                f"options are given by the {type(kind).__name__} instance; "
                f"do not also pass {sorted(options)}"
            )
        return kind
    if kind not in _BY_KIND:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    cls = _BY_KIND[kind]
    valid = [f.name for f in fields(cls)]
    unknown = set(options) - set(valid)
    if unknown:
        raise ValueError(
            f"unknown option(s) {sorted(unknown)} for kind {kind!r}; valid: {sorted(valid)}"
        )
    return cls(**options)


def options_dict(o: EnvelopeOptions, fs: float) -> dict[str, Any]:
    """The settings as a plain dict (field order), with ``ma_window`` (samples) for "paper"."""
    d = {f.name: getattr(o, f.name) for f in fields(o)}
    if isinstance(o, PaperOptions):
        d["ma_window"] = o.ma_window(fs)
    return d
