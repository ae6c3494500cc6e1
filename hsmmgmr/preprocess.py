"""Resampling and windowing of demonstrations before training (durations count samples).

:func:`resample_uniform` puts a demonstration on the uniform grid the HSMMs count durations on;
:func:`phase_variance` measures how far demonstrations differ at the same normalised time (the
skill's covariance floor); :func:`motion_window` finds where a demonstration moves (the skill
cuts the rest at its ends).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["resample_uniform", "phase_variance", "motion_window", "training_data"]


def resample_uniform(time: np.ndarray, y: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear resampling of a signal onto ``t = t0, t0 + dt, ...`` inside its time span.

    Parameters
    ----------
    time : (T,) strictly increasing sample times [s].
    y : (T,) or (T, C) samples.
    dt : grid step [s], > 0.

    Returns
    -------
    t_u : (N,) uniform times; y_u : (N, C) (or (N,)) interpolated samples.
    """
    time = np.asarray(time, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    if time.ndim != 1 or time.size < 2 or y.shape[0] != time.size:
        raise ValueError(f"time (T,) and y (T, ...) mismatch: {time.shape} vs {y.shape}")
    if np.any(np.diff(time) <= 0):
        raise ValueError("time must be strictly increasing")
    n = int(np.floor((time[-1] - time[0]) / dt + 1e-9)) + 1
    t_u = time[0] + dt * np.arange(n)
    if y.ndim == 1:
        return t_u, np.interp(t_u, time, y)
    return t_u, np.column_stack([np.interp(t_u, time, y[:, c]) for c in range(y.shape[1])])


def phase_variance(demos: Sequence[np.ndarray], n_samples: int | None = None) -> np.ndarray:
    """Across-demonstration variance of every column at the same normalised time, (D,).

    Each demonstration (T_m, D) is resampled linearly onto ``n_samples`` points of its own
    normalised time ``s = t / T_m`` in [0, 1] (default: the median length); at every ``s`` the
    unbiased variance across demonstrations is taken, and the result is its mean over ``s``.
    It measures how far a new execution of the skill lies from the others *at the same phase*:
    the spread that a state's covariance must admit along every direction for a held-out
    demonstration to be explained, even where each demonstration alone is almost static (a
    pressed posture), so that within-state covariances are nearly singular. Used as the
    HSMMs' ``var_floor`` by :class:`Skill` (``var_floor="auto"``).

    Parameters
    ----------
    demos : M >= 2 arrays (T_m, D), T_m >= 2.
    n_samples : grid size; None -> median T_m.

    Returns
    -------
    (D,) variance per column (units of the column squared).
    """
    demos = [np.asarray(z, dtype=np.float64) for z in demos]
    if len(demos) < 2:
        raise ValueError("phase_variance needs at least 2 demonstrations")
    D = demos[0].shape[1]
    for m, z in enumerate(demos):
        if z.ndim != 2 or z.shape[1] != D or z.shape[0] < 2:
            raise ValueError(f"demo {m}: expected a (T >= 2, {D}) array, got {z.shape}")
        if not np.all(np.isfinite(z)):
            raise ValueError(f"demo {m}: contains NaN/inf")
    n = int(np.median([z.shape[0] for z in demos])) if n_samples is None else int(n_samples)
    if n < 2:
        raise ValueError(f"n_samples must be >= 2, got {n}")
    s = np.linspace(0.0, 1.0, n)
    stack = np.stack(
        [
            np.column_stack(
                [np.interp(s, np.linspace(0.0, 1.0, z.shape[0]), z[:, c]) for c in range(D)]
            )
            for z in demos
        ]
    )  # (M, n, D)
    return np.var(stack, axis=0, ddof=1).mean(axis=0)


def motion_window(speed: np.ndarray, threshold: float) -> tuple[int, int]:
    """First and one-past-last sample at which ``speed >= threshold * max(speed)``.

    The rest before the motion starts and after it ends (speed below the threshold) lies
    outside; pauses inside the motion (a held press) are kept.

    Parameters
    ----------
    speed : (T,) non-negative speeds of one demonstration.
    threshold : fraction of the peak speed, in [0, 1).

    Returns
    -------
    (start, stop) indices with ``speed[start:stop]`` the motion.
    """
    speed = np.asarray(speed, dtype=np.float64)
    if speed.ndim != 1 or speed.size == 0 or not np.all(np.isfinite(speed)):
        raise ValueError("speed must be a finite, non-empty 1-D array")
    if not 0.0 <= threshold < 1.0:
        raise ValueError(f"threshold must be in [0, 1), got {threshold!r}")
    peak = float(speed.max())
    if peak <= 0.0:
        return 0, speed.size
    idx = np.flatnonzero(speed >= threshold * peak)
    return int(idx[0]), int(idx[-1]) + 1


def training_data(
    times: Sequence[np.ndarray],
    qs: Sequence[np.ndarray],
    ks: Sequence[np.ndarray],
    q_refs: Sequence[np.ndarray] | None = None,
    dt: float | None = None,
) -> tuple[float, list[np.ndarray], list[np.ndarray]]:
    """Resample demonstrations onto one uniform grid and build the two models' data.

    Parameters
    ----------
    times : M arrays (T_m,) [s]; qs : M arrays (T_m, J) [rad]; ks : M arrays (T_m, J)
        [Nm/rad], on the same timestamps as ``qs``.
    q_refs : optional M arrays (T_m, J): the reference the velocity is taken from (e.g.
        :func:`hsmmgmr.robots.equilibrium.equilibrium_reference`); None -> ``qs``.
    dt : grid step [s]; None -> the median sampling step of the demonstrations.

    Returns
    -------
    dt : grid step [s]; z1 : M arrays (N_m, 2J) ``[q, dq]``; z2 : M arrays (N_m, 2J)
    ``[q, k]``. ``dq`` is the central-difference derivative (``np.gradient``) of the
    resampled reference (``q_refs`` or ``qs``); the inputs ``q`` are always ``qs``.
    """
    if not (len(times) == len(qs) == len(ks)) or len(qs) == 0:
        raise ValueError(
            f"need the same non-zero number of times, qs and ks; got "
            f"{len(times)}, {len(qs)}, {len(ks)}"
        )
    J = np.asarray(qs[0]).shape[1] if np.ndim(qs[0]) == 2 else None
    if J is None:
        raise ValueError("qs[0] must be (T, J)")
    for m, (t, q, k) in enumerate(zip(times, qs, ks, strict=True)):
        t, q, k = np.asarray(t, float), np.asarray(q, float), np.asarray(k, float)
        if q.ndim != 2 or q.shape[1] != J or q.shape[0] != t.size:
            raise ValueError(f"demo {m}: q must be ({t.size}, {J}), got {q.shape}")
        if k.shape != q.shape:
            raise ValueError(f"demo {m}: stiffness must be {q.shape}, got {k.shape}")
        for name, a in (("time", t), ("q", q), ("stiffness", k)):
            if not np.all(np.isfinite(a)):
                row = int(np.flatnonzero(~np.all(np.isfinite(a.reshape(a.shape[0], -1)), 1))[0])
                raise ValueError(f"demo {m}: {name} has a non-finite value at row {row}")
        if np.any(np.diff(t) <= 0):
            raise ValueError(f"demo {m}: time must be strictly increasing")
    if q_refs is not None:
        if len(q_refs) != len(qs):
            raise ValueError(f"got {len(q_refs)} q_refs for {len(qs)} demos")
        for m, (q, r) in enumerate(zip(qs, q_refs, strict=True)):
            if np.shape(r) != np.shape(q) or not np.all(np.isfinite(r)):
                raise ValueError(f"demo {m}: q_ref must be finite with the shape of q")
    if dt is None:
        dt = float(np.median(np.concatenate([np.diff(np.asarray(t, float)) for t in times])))
    z1, z2 = [], []
    refs = qs if q_refs is None else q_refs
    for t, q, k, r in zip(times, qs, ks, refs, strict=True):
        _, q_u = resample_uniform(t, q, dt)
        _, k_u = resample_uniform(t, k, dt)
        _, r_u = resample_uniform(t, r, dt)
        dq_u = np.gradient(r_u, dt, axis=0)
        z1.append(np.hstack([q_u, dq_u]))
        z2.append(np.hstack([q_u, k_u]))
    return dt, z1, z2
