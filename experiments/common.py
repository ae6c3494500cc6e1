"""Shared pieces of the study: success intervals, Spearman correlation, time-aligned RMSE.

Small pure functions on numpy arrays, so that each can be checked against an independent
reference in the tests. Definitions (also in docs/experiments.md):

- success rate with a 95 % **Wilson score** interval (exact Clopper-Pearson offered as well);
- SCC of one rollout: for each joint ``j`` whose angle and stiffness both vary, the Spearman
  rank correlation ``rho_j = spearman(q_j(t), k_j(t))`` over the rollout's ticks; the SCC is the
  mean of ``|rho_j|`` over those joints (signs depend on each joint's axis direction, so a
  signed mean would cancel; the signed per-joint values are reported beside it);
- RMSE against the demonstrations: **absolute-time alignment** - for each demonstration ``m``
  the reproduced signal is linearly interpolated at the demonstration's timestamps inside the
  common time span ``[0, min(T_rollout, T_m)]``; the squared errors of every sample of every
  demonstration (and every component) are pooled into one root-mean-square ("ensemble" RMSE,
  as in the paper's table II). Timing differences between demonstrations therefore count as
  error, as they would on the real robot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.stats

from hsmmgmr.metrics import dtw_path, dtw_paths

__all__ = [
    "wilson_interval",
    "clopper_pearson_interval",
    "spearman",
    "scc_joint_stiffness",
    "ensemble_rmse",
    "dtw_path",
    "dtw_paths",
    "dtw_rmse",
    "mcnemar_exact",
    "mean_interval",
]


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion.

    Parameters
    ----------
    successes : number of successful trials, ``0 <= successes <= trials``.
    trials : number of trials, ``>= 1``.
    confidence : two-sided confidence level in (0, 1).

    Returns
    -------
    (lo, hi) : bounds in [0, 1]; they always contain ``successes / trials``.
    """
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must be in [0, trials={trials}], got {successes}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    z = float(scipy.stats.norm.ppf(0.5 + confidence / 2.0))
    n = float(trials)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denom
    # Clip rounding at the ends (p = 0 or 1 gives exactly 0 / 1 in exact arithmetic).
    lo = max(0.0, centre - half) if successes > 0 else 0.0
    hi = min(1.0, centre + half) if successes < trials else 1.0
    return lo, hi


def clopper_pearson_interval(
    successes: int, trials: int, confidence: float = 0.95
) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval for a binomial proportion, from beta quantiles.

    Parameters and returns as :func:`wilson_interval`.
    """
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must be in [0, trials={trials}], got {successes}")
    a = 1.0 - confidence
    lo = (
        0.0
        if successes == 0
        else float(scipy.stats.beta.ppf(a / 2, successes, trials - successes + 1))
    )
    hi = (
        1.0
        if successes == trials
        else float(scipy.stats.beta.ppf(1 - a / 2, successes + 1, trials - successes))
    )
    return lo, hi


def mcnemar_exact(a: Sequence[bool], b: Sequence[bool]) -> tuple[int, int, float]:
    """Exact (binomial) McNemar test of paired binary outcomes.

    Parameters
    ----------
    a, b : equal-length sequences of bools, outcome of the same trial under two conditions.

    Returns
    -------
    (n_a_only, n_b_only, p) : trials where only ``a`` / only ``b`` succeeded, and the
    two-sided exact p-value ``P(X <= min | X ~ Bin(n_a_only + n_b_only, 1/2)) * 2`` (1 without
    discordant pairs).
    """
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"a and b must be 1-D of equal length, got {a.shape}, {b.shape}")
    n01 = int(np.sum(a & ~b))
    n10 = int(np.sum(~a & b))
    n = n01 + n10
    if n == 0:
        return n01, n10, 1.0
    p = min(1.0, 2.0 * float(scipy.stats.binom.cdf(min(n01, n10), n, 0.5)))
    return n01, n10, p


def mean_interval(x: Sequence[float], confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and two-sided Student-t confidence interval of the mean of ``x`` (n >= 1).

    With one value the interval is that value (no spread to estimate).
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError("x must be a non-empty sequence of finite numbers")
    m = float(x.mean())
    if x.size == 1:
        return m, m, m
    half = float(scipy.stats.t.ppf(0.5 + confidence / 2.0, x.size - 1)) * float(
        x.std(ddof=1) / math.sqrt(x.size)
    )
    return m, m - half, m + half


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation of two 1-D samples (average ranks for ties).

    Returns NaN when either sample is constant (the correlation is undefined then).
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if x.shape != y.shape or x.size < 3:
        raise ValueError(f"x and y must have the same length >= 3, got {x.size} and {y.size}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("x and y must be finite")
    if np.ptp(x) == 0.0 or np.ptp(y) == 0.0:
        return float("nan")
    rx = scipy.stats.rankdata(x)
    ry = scipy.stats.rankdata(y)
    return float(np.corrcoef(rx, ry)[0, 1])


def scc_joint_stiffness(
    q: np.ndarray,
    k: np.ndarray,
    min_q_range: float = 1e-3,
    min_k_range: float = 1e-6,
) -> tuple[float, np.ndarray]:
    """SCC between joint angles and joint stiffness of one trajectory.

    Parameters
    ----------
    q : (T, J) joint angles [rad].
    k : (T, J) joint stiffness [Nm/rad].
    min_q_range : joints whose angle range (max - min) is below this [rad] are left out: a
        joint that does not move has no rank order.
    min_k_range : joints whose stiffness range is below this [Nm/rad] are left out.

    Returns
    -------
    scc : mean of ``|rho_j|`` over the joints kept; NaN when none is kept (e.g. constant
        stiffness: the correlation is undefined).
    rho : (J,) signed per-joint Spearman correlations, NaN for joints left out.
    """
    q = np.asarray(q, dtype=np.float64)
    k = np.asarray(k, dtype=np.float64)
    if q.ndim != 2 or q.shape != k.shape:
        raise ValueError(
            f"q and k must both be (T, J) with the same shape, got {q.shape}, {k.shape}"
        )
    rho = np.full(q.shape[1], np.nan)
    for j in range(q.shape[1]):
        if np.ptp(q[:, j]) >= min_q_range and np.ptp(k[:, j]) >= min_k_range:
            rho[j] = spearman(q[:, j], k[:, j])
    kept = np.isfinite(rho)
    scc = float(np.mean(np.abs(rho[kept]))) if np.any(kept) else float("nan")
    return scc, rho


def ensemble_rmse(
    t_rep: np.ndarray,
    y_rep: np.ndarray,
    demos: Sequence[tuple[np.ndarray, np.ndarray]],
) -> float:
    """Root-mean-square error of a reproduction against an ensemble of demonstrations.

    Absolute-time alignment (module docstring): for each demonstration ``(t_m, y_m)`` the
    reproduction is interpolated linearly at the samples of ``t_m`` that lie in
    ``[max(t_rep[0], t_m[0]), min(t_rep[-1], t_m[-1])]``; all squared errors are pooled.

    Parameters
    ----------
    t_rep : (N,) increasing reproduction times [s].
    y_rep : (N,) or (N, C) reproduced signal.
    demos : sequence of ``(t_m (T_m,), y_m (T_m,) or (T_m, C))`` with the same C.

    Returns
    -------
    rmse : float, in the unit of ``y``.
    """
    t_rep = np.asarray(t_rep, dtype=np.float64)
    y_rep = np.asarray(y_rep, dtype=np.float64)
    if y_rep.ndim == 1:
        y_rep = y_rep[:, None]
    if t_rep.ndim != 1 or y_rep.shape[0] != t_rep.size or t_rep.size < 2:
        raise ValueError(f"t_rep (N,) and y_rep (N, C) mismatch: {t_rep.shape}, {y_rep.shape}")
    if np.any(np.diff(t_rep) <= 0):
        raise ValueError("t_rep must be strictly increasing")
    if len(demos) == 0:
        raise ValueError("demos is empty")
    sq_sum = 0.0
    count = 0
    for i, (t_m, y_m) in enumerate(demos):
        t_m = np.asarray(t_m, dtype=np.float64)
        y_m = np.asarray(y_m, dtype=np.float64)
        if y_m.ndim == 1:
            y_m = y_m[:, None]
        if y_m.shape != (t_m.size, y_rep.shape[1]):
            raise ValueError(f"demo {i}: y must be ({t_m.size}, {y_rep.shape[1]}), got {y_m.shape}")
        lo = max(t_rep[0], t_m[0])
        hi = min(t_rep[-1], t_m[-1])
        sel = (t_m >= lo) & (t_m <= hi)
        if not np.any(sel):
            continue
        y_i = np.column_stack(
            [np.interp(t_m[sel], t_rep, y_rep[:, c]) for c in range(y_rep.shape[1])]
        )
        d = y_i - y_m[sel]
        sq_sum += float(np.sum(d * d))
        count += d.size
    if count == 0:
        raise ValueError("no demonstration overlaps the reproduction in time")
    return math.sqrt(sq_sum / count)


def dtw_rmse(
    align_rep: np.ndarray,
    signals_rep: Sequence[np.ndarray],
    demos: Sequence[tuple[np.ndarray, Sequence[np.ndarray]]],
) -> list[float]:
    """RMSE against an ensemble of demonstrations after DTW alignment.

    Each demonstration ``(align_m, signals_m)`` is aligned to the reproduction by
    :func:`dtw_path` on the ``align`` sequences (e.g. joint angles); every signal is then
    compared along the warping path, and the squared errors of all demonstrations are pooled.

    Parameters
    ----------
    align_rep : (N, C) reproduction sequence used for the alignment.
    signals_rep : S arrays (N,) or (N, Cs) compared after alignment.
    demos : sequence of ``(align_m (T_m, C), [S arrays (T_m,) or (T_m, Cs)])``.

    Returns
    -------
    S floats, one RMSE per signal.
    """
    sums = np.zeros(len(signals_rep))
    counts = np.zeros(len(signals_rep))
    demos = list(demos)
    paths = dtw_paths(align_rep, [align_m for align_m, _ in demos])
    for (_, sig_m), (ia, ib) in zip(demos, paths, strict=True):
        for s, (yr, ym) in enumerate(zip(signals_rep, sig_m, strict=True)):
            d = np.asarray(yr, dtype=np.float64)[ia] - np.asarray(ym, dtype=np.float64)[ib]
            sums[s] += float(np.sum(d * d))
            counts[s] += d.size
    return [math.sqrt(sums[s] / counts[s]) for s in range(len(signals_rep))]
