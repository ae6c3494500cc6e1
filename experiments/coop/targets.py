"""Targets, the person's minimum-jerk reference, the reward of eq. (21) and the robot's
orientation error of the cooperative-holding study's sessions (seed 002). Moved out of
:mod:`experiments.coop.sim` unchanged (that module re-exports the names).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hsmmgmr.robots.cooperative import CooperativeTask

if TYPE_CHECKING:
    from experiments.coop.sim import SessionConfig


def target_sequence(task: CooperativeTask, n_segments: int) -> np.ndarray:
    """Target heights (n_segments + 1,) m: start at the middle, then mid-high-mid-low cycle."""
    lo, mid, hi = task.targets
    cyc = (hi, mid, lo, mid)
    return np.array([mid] + [cyc[k % 4] for k in range(n_segments)])


def target_points(cfg: SessionConfig) -> np.ndarray:
    """Load-centre targets (n_segments + 1, n_axes) m along :attr:`SessionConfig.axes`.

    1-D: :func:`target_sequence`. 3-D: from the start point A the cycle A + reach x, A,
    A + reach z, A (every move is ``reach_m`` along x or z, as the seed's Tasks 1 and 2)."""
    if cfg.task_kind == "1d":
        return target_sequence(cfg.task, cfg.n_segments)[:, None]
    a = load_start(cfg.task)
    cyc = (a + [cfg.reach_m, 0, 0], a, a + [0, 0, cfg.reach_m], a)
    return np.array([a] + [cyc[k % 4] for k in range(cfg.n_segments)])


def load_start(task: CooperativeTask) -> np.ndarray:
    """Centre of the bar at the start pose, m (3,)."""
    return np.asarray(task.ee_start, dtype=np.float64) + [0.5 * task.load_length, 0, 0]


def min_jerk(t: float, t0: float, dur: float, z0: float, z1: float) -> tuple[float, float, float]:
    """Minimum-jerk position, velocity, acceleration from z0 to z1 over [t0, t0 + dur]."""
    s = min(max((t - t0) / dur, 0.0), 1.0)
    dz = z1 - z0
    p = z0 + dz * (10 * s**3 - 15 * s**4 + 6 * s**5)
    if s <= 0.0 or s >= 1.0:
        return p, 0.0, 0.0
    v = dz * (30 * s**2 - 60 * s**3 + 30 * s**4) / dur
    a = dz * (60 * s - 180 * s**2 + 120 * s**3) / dur**2
    return p, v, a


def reward(
    t: float,
    z,
    t_target: float,
    z_target,
    ddq: np.ndarray,
    m: np.ndarray,
    sigma: tuple[float, float],
    gamma_a: float,
    gamma_emg: float,
) -> float:
    """Eq. (21): load state x = (t, z), target d = (t_target, z_target), ``z`` a height (1-D)
    or a position (n,) m with ``Sigma = diag(sigma_t, sigma_p, ..., sigma_p)``.

    ``N(x; d, Sigma) - gamma_A sum_k exp(-ddq_k^2) - gamma_EMG sum_j m_j`` with the
    (1 + n)-D normal density (n = 3: the seed's ``(2 pi)^2 |Sigma|^(1/2)``).
    The second term is implemented as printed (a penalty that is largest for a still robot);
    docs/cooperative_holding.md discusses it.
    """
    st, sz = sigma
    if np.ndim(z) == 0:
        q = (t - t_target) ** 2 / st + (z - z_target) ** 2 / sz
        dens = np.exp(-0.5 * q) / (2.0 * np.pi * np.sqrt(st * sz))
    else:
        d = np.asarray(z) - np.asarray(z_target)
        n = d.size
        q = (t - t_target) ** 2 / st + float(d @ d) / sz
        dens = np.exp(-0.5 * q) / ((2.0 * np.pi) ** (0.5 * (1 + n)) * np.sqrt(st * sz**n))
    return float(dens - gamma_a * np.sum(np.exp(-(ddq**2))) - gamma_emg * np.sum(m))


def rotation_error(R: np.ndarray, R_des: np.ndarray) -> np.ndarray:
    """Small-angle orientation error ``0.5 sum_i R[:, i] x R_des[:, i]`` (rad, world axes)."""
    a, b = R, R_des
    return 0.5 * np.array(
        [
            np.dot(a[1], b[2]) - np.dot(a[2], b[1]),
            np.dot(a[2], b[0]) - np.dot(a[0], b[2]),
            np.dot(a[0], b[1]) - np.dot(a[1], b[0]),
        ]
    )
