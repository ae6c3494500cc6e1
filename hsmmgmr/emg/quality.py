"""sEMG signal quality: clipped/saturated samples, flat (dead) channels, non-finite values.

Clipping is detected in one of two ways:

- with a known full scale (``full_scale``): every sample at or beyond the rail is clipped.
  Presets: ``"myo_int8"`` = (-128, 127) counts (Thalmic Myo), ``"uci"`` = (-4000, 4000)
  counts (UCI EMG Physical Action set, Delsys); a number ``s`` means (-s, s); a pair
  ``(lo, hi)`` is used as given.
- without it: per channel, the maximum (and separately the minimum) value is taken as a rail if
  it is reached by a run of at least ``min_run`` (default 2) consecutive samples, or if it is a
  spike of the value histogram (at least ``min_count`` = 5 samples and more than twice as many
  as the next value inside the range). Real sEMG is broadband with thinning amplitude tails,
  so neither happens at an unclipped extreme except by rare chance; then every sample at that
  value is flagged. With ``min_count`` = 5 no rail was inferred on 960 unclipped synthetic int8
  channels (12 000 samples each), while 3 gave false rails on 17 of them; on the real Myo files
  the rule finds 99.5 % of the samples at +127/-128. A rail touched only a few times,
  non-consecutively, is missed (it is found with ``full_scale``), so pass the ADC range
  whenever it is known.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import check_fs, finite_2d, positive_int

__all__ = ["FULL_SCALES", "SignalReport", "check_signal", "detect_saturation"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

FULL_SCALES: dict[str, tuple[float, float]] = {
    "myo_int8": (-128.0, 127.0),
    "uci": (-4000.0, 4000.0),
}


def _resolve_full_scale(
    full_scale: str | float | tuple[float, float] | None,
) -> tuple[float, float] | None:
    if full_scale is None:
        return None
    if isinstance(full_scale, str):
        if full_scale not in FULL_SCALES:
            raise ValueError(
                f"full_scale preset must be one of {sorted(FULL_SCALES)}, got {full_scale!r}"
            )
        return FULL_SCALES[full_scale]
    if np.ndim(full_scale) == 0:
        s = float(full_scale)
        if not (np.isfinite(s) and s > 0):
            raise ValueError(f"full_scale must be > 0, got {full_scale!r}")
        return (-s, s)
    lo, hi = (float(v) for v in full_scale)
    if not lo < hi:
        raise ValueError(f"full_scale (lo, hi) needs lo < hi, got {full_scale!r}")
    return (lo, hi)


def _has_run(hit: BoolArray, min_run: int) -> bool:
    """Whether the 1-D boolean array has ``min_run`` consecutive True values."""
    if min_run <= 1:
        return bool(hit.any())
    if hit.sum() < min_run:
        return False
    # Run lengths from the edges of the True segments.
    d = np.diff(np.concatenate(([0], hit.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return bool(((ends - starts) >= min_run).any())


def detect_saturation(
    x: ArrayLike,
    full_scale: str | float | tuple[float, float] | None = None,
    *,
    min_run: int = 2,
    min_count: int = 5,
) -> BoolArray:
    """Boolean mask of clipped (saturated) samples.

    Parameters
    ----------
    x : array_like, shape (T, C) or (T,)
        Raw sEMG (counts or mV). Non-finite samples are never flagged as clipped (they are
        reported separately by :func:`check_signal`).
    full_scale : {"myo_int8", "uci"}, float, (lo, hi) or None
        Known rails; None: infer them from runs at the per-channel extremes (module docstring).
    min_run : int, default 2
        Minimal run of consecutive samples at a channel extreme for it to count as a rail (only
        without ``full_scale``).
    min_count : int, default 5
        An extreme reached by at least ``min_count`` samples, more than twice as many as the
        next value inside the range (a histogram spike), also counts as a rail (only without
        ``full_scale``).

    Returns
    -------
    mask : ndarray of bool, same shape as ``x``
    """
    arr, was_1d = finite_2d(x, "x", check_finite=False)
    positive_int(min_run, "min_run")
    positive_int(min_count, "min_count")
    finite = np.isfinite(arr)
    rails = _resolve_full_scale(full_scale)
    if rails is not None:
        lo, hi = rails
        with np.errstate(invalid="ignore"):
            mask = finite & ((arr <= lo) | (arr >= hi))
    else:
        mask = np.zeros(arr.shape, dtype=bool)
        for c in range(arr.shape[1]):
            col = arr[:, c]
            ok = finite[:, c]
            if not ok.any():
                continue
            vals = col[ok]
            vmax, vmin = vals.max(), vals.min()
            if vmax == vmin:  # constant channel: flat, not clipped
                continue
            for v, inner in ((vmax, vals[vals < vmax]), (vmin, vals[vals > vmin])):
                hit = ok & (col == v)
                n_hit = int(hit.sum())
                # Count of the next value inside the range: a rail piles samples up at the
                # extreme, an unclipped tail thins out towards it.
                nxt = inner.max() if v == vmax else inner.min()
                n_next = int((vals == nxt).sum())
                spike = n_hit >= min_count and n_hit > 2 * n_next
                if spike or _has_run(hit, int(min_run)):
                    mask[:, c] |= hit
    return mask[:, 0] if was_1d else mask


@dataclass
class SignalReport:
    """Per-channel quality of a recording (see :func:`check_signal`).

    Attributes
    ----------
    n_samples, n_channels : int
    fs : float
    channel_names : list of str
    clipped_fraction : ndarray (C,)
        Fraction of samples flagged by :func:`detect_saturation`.
    nonfinite_count : ndarray (C,) of int
        NaN/inf samples per channel.
    flat_fraction : ndarray (C,)
        Fraction of samples inside windows (``flat_window_s``) with peak-to-peak <= ``flat_tol``.
    flat : ndarray (C,) of bool
        Dead/flat channel: ``flat_fraction > 0.5`` or no finite sample at all.
    std : ndarray (C,)
        Standard deviation of the finite samples.
    """

    n_samples: int
    n_channels: int
    fs: float
    channel_names: list[str]
    clipped_fraction: FloatArray
    nonfinite_count: NDArray[np.int64]
    flat_fraction: FloatArray
    flat: BoolArray
    std: FloatArray
    max_clipped_fraction: float = 0.01
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No non-finite values, no flat channel, clipping below ``max_clipped_fraction``."""
        return bool(
            (self.nonfinite_count == 0).all()
            and not self.flat.any()
            and (self.clipped_fraction <= self.max_clipped_fraction).all()
        )

    def bad_channels(self) -> list[str]:
        """Names of channels failing any check."""
        bad = (
            (self.nonfinite_count > 0)
            | self.flat
            | (self.clipped_fraction > self.max_clipped_fraction)
        )
        return [n for n, b in zip(self.channel_names, bad, strict=True) if b]

    def summary(self) -> str:
        """Readable multi-line summary."""
        dur = self.n_samples / self.fs
        lines = [
            f"{self.n_samples} samples x {self.n_channels} channels at {self.fs:g} Hz "
            f"({dur:.2f} s): {'OK' if self.ok else 'PROBLEMS'}",
            f"{'channel':>10} {'clipped %':>10} {'non-finite':>10} {'flat %':>8} "
            f"{'std':>12}  status",
        ]
        for i, name in enumerate(self.channel_names):
            status = []
            if self.nonfinite_count[i]:
                status.append("NON-FINITE")
            if self.flat[i]:
                status.append("FLAT/DEAD")
            if self.clipped_fraction[i] > self.max_clipped_fraction:
                status.append("CLIPPED")
            lines.append(
                f"{name:>10} {100 * self.clipped_fraction[i]:10.3f} {self.nonfinite_count[i]:10d} "
                f"{100 * self.flat_fraction[i]:8.1f} {self.std[i]:12.4g}  "
                f"{', '.join(status) or 'ok'}"
            )
        lines.extend(self.notes)
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def check_signal(
    x: ArrayLike,
    fs: float,
    *,
    full_scale: str | float | tuple[float, float] | None = None,
    channel_names: list[str] | None = None,
    flat_window_s: float = 0.1,
    flat_tol: float = 0.0,
    max_clipped_fraction: float = 0.01,
) -> SignalReport:
    """Quality report of a raw recording; never raises on bad samples, it reports them.

    Parameters
    ----------
    x : array_like, shape (T, C) or (T,)
        Raw sEMG.
    fs : float
        Sampling rate (Hz).
    full_scale : see :func:`detect_saturation`.
    channel_names : list of str, optional
    flat_window_s : float, default 0.1
        Window (s) in which a peak-to-peak <= ``flat_tol`` counts as flat (a disconnected or
        dead electrode gives a constant or nearly constant output).
    flat_tol : float, default 0
        Peak-to-peak tolerance for "flat" (signal units). Use ~1 LSB for quantised data.
    max_clipped_fraction : float, default 0.01
        Clipping fraction above which a channel is reported as CLIPPED.
    """
    arr, _ = finite_2d(x, "x", check_finite=False)
    fs = check_fs(fs)
    t_len, n_ch = arr.shape
    names = list(channel_names) if channel_names else [f"ch{i}" for i in range(n_ch)]
    if len(names) != n_ch:
        raise ValueError(f"{len(names)} channel names for {n_ch} channels")
    finite = np.isfinite(arr)
    clipped = detect_saturation(arr, full_scale)
    denom = max(t_len, 1)
    n_win = max(1, int(round(flat_window_s * fs)))
    flat_frac = np.zeros(n_ch)
    std = np.full(n_ch, np.nan)
    flat = np.zeros(n_ch, dtype=bool)
    for c in range(n_ch):
        col = arr[finite[:, c], c]
        if col.size == 0:
            flat[c] = True
            flat_frac[c] = 1.0
            continue
        std[c] = float(col.std())
        m = col.size // n_win
        if m == 0:
            flat_frac[c] = float(np.ptp(col) <= flat_tol)
        else:
            blocks = col[: m * n_win].reshape(m, n_win)
            flat_frac[c] = float((np.ptp(blocks, axis=1) <= flat_tol).mean())
        flat[c] = flat_frac[c] > 0.5
    notes = []
    if full_scale is None:
        notes.append(
            "clipping inferred from runs at each channel's extreme values; pass full_scale for "
            "a known ADC range"
        )
    return SignalReport(
        n_samples=t_len,
        n_channels=n_ch,
        fs=fs,
        channel_names=names,
        clipped_fraction=clipped.sum(axis=0) / denom,
        nonfinite_count=(~finite).sum(axis=0).astype(np.int64),
        flat_fraction=flat_frac,
        flat=flat,
        std=std,
        max_clipped_fraction=float(max_clipped_fraction),
        notes=notes,
    )
