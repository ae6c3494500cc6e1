"""Synthetic surface EMG from muscle-activation profiles (for simulated demonstrations and tests).

Model (per channel, independent):

``raw(t) = amplitude_mv a(t) n_band(t) + noise_floor_mv w(t) + mains_mv sin(2 pi f t + phi)``

- ``a(t)`` in [0, 1] is the given activation, so the sEMG RMS amplitude is proportional to
  activation (the usual linear amplitude/activation approximation of isometric sEMG).
- ``n_band`` is a band-limited Gaussian carrier of unit RMS: white Gaussian noise through a
  4th-order Butterworth band-pass, zero-phase, ``band_hz`` = 20-150 Hz by default, where most
  sEMG power lies. The upper edge is limited to ``0.45 fs`` below Nyquist, so at the Myo's
  200 Hz it is 20-90 Hz (the real Myo is sampled the same way: its spectrum is folded/cut by the
  200 Hz rate too).
- ``w`` is white Gaussian sensor noise (full band), ``noise_floor_mv`` RMS; present at rest.
- optional mains hum at ``mains_hz`` (must be below Nyquist) with a random phase.
- then optional clipping at ``+-clip_mv`` (amplifier saturation) and quantisation:
  ``"myo_int8"`` gives signed int8 counts, round(raw / lsb_mv) clipped to [-128, 127]
  (``lsb_mv`` defaults to ``amplitude_mv / 40``, so full activation is about 40 counts RMS and
  the rare peaks above ~3.2 sigma saturate, as in real Myo recordings); a float is an LSB in mV
  and gives integer counts ``round(raw / lsb)``.

What it does NOT model: motor-unit action potential shapes and firing statistics (recruitment,
rate coding, synchronisation), the amplitude-dependent spectral shift and fatigue (median
frequency drift), crosstalk between channels, electrode movement artefacts and baseline
wander, skin/electrode impedance, a non-linear amplitude-force relation, the
electromechanical delay (apply it to the activation beforehand if wanted), and
anti-alias filtering of a real ADC. Channels are statistically independent given activation.

Seeded: the same ``seed`` gives bit-identical output (``numpy.random.default_rng``).
"""

from __future__ import annotations

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import check_fs

__all__ = ["MYO_INT8_RANGE", "effective_band", "synthesize_emg"]

FloatArray = NDArray[np.float64]

MYO_INT8_RANGE = (-128, 127)


def effective_band(fs: float, band_hz: tuple[float, float] = (20.0, 150.0)) -> tuple[float, float]:
    """Carrier pass band actually used at rate ``fs``: ``(lo, min(hi, 0.45 fs))`` in Hz.

    Raises
    ------
    ValueError
        If the band is empty at this rate (``lo >= 0.45 fs``) or malformed.
    """
    fs = check_fs(fs)
    lo, hi = (float(v) for v in band_hz)
    if not (0 < lo < hi):
        raise ValueError(f"band_hz must be (lo, hi) with 0 < lo < hi, got {band_hz!r}")
    hi_eff = min(hi, 0.45 * fs)
    if lo >= hi_eff:
        raise ValueError(
            f"band_hz lower edge {lo} Hz is not below 0.45 * fs = {0.45 * fs} Hz; "
            "use a higher sampling rate or a lower band"
        )
    return lo, hi_eff


def synthesize_emg(
    activation: ArrayLike,
    fs: float,
    *,
    seed: int | np.random.Generator | None = None,
    amplitude_mv: float = 1.0,
    noise_floor_mv: float = 0.01,
    band_hz: tuple[float, float] = (20.0, 150.0),
    mains_hz: float | None = None,
    mains_mv: float = 0.0,
    quantization: str | float | None = None,
    lsb_mv: float | None = None,
    clip_mv: float | None = None,
) -> FloatArray:
    """Synthesise raw sEMG whose amplitude follows the given activation.

    Parameters
    ----------
    activation : array_like, shape (T, C) or (T,)
        Muscle activation in [0, 1] per channel, sampled at ``fs``.
    fs : float
        Sampling rate (Hz), e.g. 200 (Myo) or 1000-2000 (lab amplifiers).
    seed : int, Generator or None
        Random seed; the same seed gives identical output.
    amplitude_mv : float, default 1.0
        RMS sEMG amplitude at activation 1 (mV).
    noise_floor_mv : float, default 0.01
        RMS of the white sensor noise (mV), present at rest.
    band_hz : (float, float), default (20, 150)
        Carrier pass band (Hz); the upper edge is capped at ``0.45 fs`` (see
        :func:`effective_band`).
    mains_hz : float or None
        Mains-hum frequency (50 or 60 Hz), must be below ``fs / 2``; None: no hum.
    mains_mv : float, default 0
        Mains-hum amplitude (mV, peak).
    quantization : {"myo_int8"}, float or None
        None: float output in mV. ``"myo_int8"``: int8 counts in [-128, 127]. A float: LSB in
        mV, output in integer counts (float dtype).
    lsb_mv : float, optional
        LSB for ``"myo_int8"`` (mV per count); default ``amplitude_mv / 40``.
    clip_mv : float, optional
        Clip the analogue signal at ``+-clip_mv`` before quantisation (amplifier saturation).

    Returns
    -------
    raw : ndarray, float64, same shape as ``activation``
        mV, or counts if quantised.

    Raises
    ------
    ValueError
        For activation outside [0, 1] or non-finite (row/column named), or invalid settings.
    """
    a = np.asarray(activation, dtype=np.float64)
    was_1d = a.ndim == 1
    if was_1d:
        a = a[:, None]
    if a.ndim != 2:
        raise ValueError(f"activation must have shape (T, C) or (T,), got {a.shape}")
    bad = ~np.isfinite(a) | (a < 0.0) | (a > 1.0)
    if bad.any():
        row, col = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"activation must be finite and in [0, 1]; row {row}, column {col} is {a[row, col]}"
        )
    fs = float(fs)
    lo, hi = effective_band(fs, band_hz)
    for name, v in (
        ("amplitude_mv", amplitude_mv),
        ("noise_floor_mv", noise_floor_mv),
        ("mains_mv", mains_mv),
    ):
        if not np.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
    if mains_hz is not None and not (0 < float(mains_hz) < 0.5 * fs):
        raise ValueError(f"mains_hz = {mains_hz} must be in (0, fs/2 = {0.5 * fs}) Hz")
    if clip_mv is not None and not (np.isfinite(clip_mv) and clip_mv > 0):
        raise ValueError(f"clip_mv must be finite and > 0, got {clip_mv!r}")

    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    t_len, n_ch = a.shape
    # Draw the carrier with a margin on both sides so that the zero-phase band-pass has no
    # edge transient inside the returned samples.
    sos = scipy.signal.butter(4, [lo, hi], btype="bandpass", fs=fs, output="sos")
    margin = int(np.ceil(2.0 * fs / lo)) + 16
    white = rng.standard_normal((t_len + 2 * margin, n_ch))
    carrier = scipy.signal.sosfiltfilt(sos, white, axis=0)[margin : margin + t_len]
    # Unit RMS by the filter's theoretical noise gain (not the sample RMS, which would make
    # the amplitude depend on the realisation and on T).
    carrier = carrier / _noise_gain(sos, fs)
    raw = amplitude_mv * a * carrier
    raw = raw + noise_floor_mv * rng.standard_normal((t_len, n_ch))
    if mains_hz is not None and mains_mv > 0:
        phase = rng.uniform(0.0, 2.0 * np.pi, size=n_ch)
        tt = np.arange(t_len)[:, None] / fs
        raw = raw + mains_mv * np.sin(2.0 * np.pi * float(mains_hz) * tt + phase)
    if clip_mv is not None:
        raw = np.clip(raw, -clip_mv, clip_mv)
    if quantization is not None:
        if isinstance(quantization, str):
            if quantization != "myo_int8":
                raise ValueError(
                    f"quantization must be 'myo_int8', a float LSB or None, got {quantization!r}"
                )
            lsb = amplitude_mv / 40.0 if lsb_mv is None else float(lsb_mv)
            if not (np.isfinite(lsb) and lsb > 0):
                raise ValueError(f"lsb_mv must be > 0 (amplitude_mv may be 0), got {lsb}")
            raw = np.clip(np.round(raw / lsb), *MYO_INT8_RANGE)
        else:
            lsb = float(quantization)
            if not (np.isfinite(lsb) and lsb > 0):
                raise ValueError(
                    f"quantization LSB must be finite and > 0 mV, got {quantization!r}"
                )
            raw = np.round(raw / lsb)
    raw = np.ascontiguousarray(raw, dtype=np.float64)
    return raw[:, 0] if was_1d else raw


def _noise_gain(sos: FloatArray, fs: float) -> float:
    """RMS gain of zero-phase ``sosfiltfilt(sos)`` for unit white noise: sqrt(mean |H|^4)."""
    w, h = scipy.signal.sosfreqz(sos, worN=8192, fs=fs)
    return float(np.sqrt(np.mean(np.abs(h) ** 4)))
