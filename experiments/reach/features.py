"""Features of seed 003 (section II-A): mean removal, normalisation, rectification, moving
max, Savitzky-Golay, causal."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from experiments.reach.config import check_emg_fs
from hsmmgmr.emg import Envelope

FloatArray = NDArray[np.float64]


def feature_envelope(fs: float, mean: ArrayLike, scale: ArrayLike) -> Envelope:
    """The streaming feature filter: ``Envelope("movmax_savgol")`` with the training constants."""
    fs = check_emg_fs(fs)
    mean = np.asarray(mean, dtype=np.float64)
    return Envelope("movmax_savgol", fs=fs, n_channels=mean.size, mean=mean, scale=scale)


def emg_features(raw: ArrayLike, fs: float, mean: ArrayLike, scale: ArrayLike) -> FloatArray:
    """Features of a whole recording (causal, as the control loop sees them).

    Parameters
    ----------
    raw : array_like, shape (T, C)
        Raw sEMG, any unit.
    fs : float
        Sampling rate, Hz (>= 900, see :func:`check_emg_fs`).
    mean, scale : array_like, shape (C,)
        Per-channel mean and normalisation factor from the training data
        (:func:`hsmmgmr.emg.fit_normalisation`).

    Returns
    -------
    ndarray, shape (T, C)

    Raises
    ------
    ValueError
        If ``raw`` has another channel count than ``mean``/``scale``, or ``fs`` is too low.
    """
    x = np.asarray(raw, dtype=np.float64)
    m = np.asarray(mean, dtype=np.float64).ravel()
    s = np.asarray(scale, dtype=np.float64).ravel()
    if x.ndim != 2:
        raise ValueError(f"raw must have shape (T, C), got {x.shape}")
    if m.shape != s.shape or x.shape[1] != m.size:
        raise ValueError(
            f"raw has {x.shape[1]} channels but the normalisation (mean {m.shape}, scale "
            f"{s.shape}) was fitted on {m.size}: use the electrodes of the training session"
        )
    return feature_envelope(fs, m, s).process(x)


