"""Stiffness sources of the study's conditions that do not read the motion model: constant
(conditions 1 and ``high``) and time-driven profiles fitted to the demonstrations (2a: a DMP,
2b: a GMM/GMR on ``[t, k]``), each with ``reset()`` and ``step(q, t) -> k (J,)`` [Nm/rad] as
:class:`hsmmgmr.policies.ImpedancePolicy` calls them. (The method's own source, model 2 driven
by the measured angles, is :class:`hsmmgmr.policies.HSMMStiffness`.)"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hsmmgmr.models import GMM
from hsmmgmr.models.dmp import DMP

__all__ = [
    "ConstantStiffness",
    "TimeProfileStiffness",
    "fit_dmp_stiffness",
    "fit_gmm_stiffness",
    "time_normalised_stiffness",
]


class ConstantStiffness:
    """Constant joint stiffness ``k`` (J,) [Nm/rad] (conditions 1 and ``high``)."""

    def __init__(self, k: np.ndarray) -> None:
        k = np.asarray(k, dtype=np.float64)
        if k.ndim != 1 or not np.all(np.isfinite(k)) or np.any(k < 0):
            raise ValueError(f"k must be a finite non-negative (J,) vector, got {k!r}")
        self.k = k

    def reset(self) -> None:  # stateless
        return None

    def step(self, q: np.ndarray, t: float) -> np.ndarray:
        return self.k.copy()


class TimeProfileStiffness:
    """Time-driven stiffness: linear interpolation of a profile ``k(t)`` (conditions 2a, 2b).

    Parameters
    ----------
    t : (N,) increasing times [s]; k : (N, J) stiffness [Nm/rad]. Held constant outside.
    """

    def __init__(self, t: np.ndarray, k: np.ndarray) -> None:
        t = np.asarray(t, dtype=np.float64)
        k = np.asarray(k, dtype=np.float64)
        if t.ndim != 1 or k.ndim != 2 or k.shape[0] != t.size or t.size < 2:
            raise ValueError(f"t (N,) and k (N, J) mismatch: {t.shape}, {k.shape}")
        if np.any(np.diff(t) <= 0) or not np.all(np.isfinite(k)):
            raise ValueError("t must be strictly increasing and k finite")
        self.t = t
        self.k = k

    def reset(self) -> None:
        return None

    def step(self, q: np.ndarray, t: float) -> np.ndarray:
        return np.array([np.interp(t, self.t, self.k[:, j]) for j in range(self.k.shape[1])])


# ---------------------------------------------------------------------- baselines' fitting
def time_normalised_stiffness(
    times: Sequence[np.ndarray], ks: Sequence[np.ndarray], n_samples: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Put demonstrated stiffness profiles on a common time axis of the mean duration.

    Each demonstration's time is scaled linearly onto ``[0, T_mean]`` (T_mean the mean
    duration), then resampled at ``n_samples`` points (default: the mean number of samples).

    Returns
    -------
    t : (N,) common time [s]; k_each : (M, N, J) resampled profiles; k_mean : (N, J).
    """
    if len(times) == 0 or len(times) != len(ks):
        raise ValueError("times and ks must be non-empty and of equal length")
    durs = np.array([np.asarray(t, float)[-1] - np.asarray(t, float)[0] for t in times])
    if np.any(durs <= 0):
        raise ValueError("every demonstration must have a positive duration")
    T_mean = float(durs.mean())
    if n_samples is None:
        n_samples = int(round(np.mean([len(t) for t in times])))
    t = np.linspace(0.0, T_mean, n_samples)
    each = []
    for tm, km in zip(times, ks, strict=True):
        tm = np.asarray(tm, float)
        km = np.asarray(km, float)
        s = (tm - tm[0]) / (tm[-1] - tm[0]) * T_mean
        each.append(np.column_stack([np.interp(t, s, km[:, j]) for j in range(km.shape[1])]))
    each = np.stack(each)
    return t, each, each.mean(axis=0)


def fit_dmp_stiffness(
    times: Sequence[np.ndarray], ks: Sequence[np.ndarray], n_basis: int = 30
) -> TimeProfileStiffness:
    """Condition 2a: one DMP per joint fitted to the mean time-normalised stiffness profile.

    A DMP learns a single trajectory, so the demonstrations are put on a common time axis
    (:func:`time_normalised_stiffness`) and averaged; the DMP's rollout over that axis is the
    time-driven stiffness command. Like every DMP it starts at rest at the first value.
    """
    t, _, k_mean = time_normalised_stiffness(times, ks)
    dmp = DMP(n_basis=n_basis).fit(t, k_mean)
    k_roll = np.asarray(dmp.rollout(t=t), dtype=np.float64)
    if isinstance(k_roll, tuple):  # tolerate (y, dy, ddy) style returns
        k_roll = k_roll[0]
    if k_roll.ndim == 1:
        k_roll = k_roll[:, None]
    return TimeProfileStiffness(t, k_roll)


def fit_gmm_stiffness(
    times: Sequence[np.ndarray],
    ks: Sequence[np.ndarray],
    n_components: int = 20,
    seed: int = 0,
) -> TimeProfileStiffness:
    """Condition 2b: GMM on ``[t, k]`` of all demonstrations, GMR ``k(t)`` (time-driven).

    The demonstrations' times are scaled onto the mean duration first (as for the DMP), so the
    mixture models the same phase at the same time.
    """
    t, each, _ = time_normalised_stiffness(times, ks)
    X = np.vstack([np.column_stack([t, e]) for e in each])
    J = each.shape[2]
    g = GMM(n_components, seed=seed).fit(X)
    k_t = np.asarray(g.predict(t[:, None], [0], list(range(1, J + 1))), dtype=np.float64)
    return TimeProfileStiffness(t, k_t)
