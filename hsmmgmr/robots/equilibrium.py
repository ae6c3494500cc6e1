"""The command behind a demonstration recorded under joint impedance control (inverse of eq. 22).

:func:`equilibrium_reference` solves the controller's closed-loop equation for the reference
``q_ref`` that produced the recorded ``q, dq, k, f`` (the teleoperation master's position). The
skill learns this command's velocity for contact tasks (docs/experiments.md, "Why the command
and not the measured angles").
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.signal import butter, filtfilt

from hsmmgmr.robots.controller import damping_eigen

__all__ = ["equilibrium_reference"]


def equilibrium_reference(
    time: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    k: np.ndarray,
    force: np.ndarray,
    jacobian: Callable[[np.ndarray], np.ndarray],
    mass_matrix: Callable[[np.ndarray], np.ndarray] | None = None,
    damping: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    smooth_hz: float | None = 5.0,
) -> np.ndarray:
    """The joint command that produced a demonstration under joint impedance control.

    A demonstration recorded on an impedance-controlled robot (teleoperation: the slave follows
    the master through a virtual spring, paper section III-A) logs the *measured* angles ``q``;
    the command (the master's position) differs from them by the compliance times the load.
    With the controller of eq. (22) (gravity and Coriolis compensated) the robot obeys
    ``M(q) ddq = K e + D(q, k) de/dt - J(q)^T f`` with ``e = q_ref - q``, ``K = diag(k)``, ``f``
    the force the end-effector exerts on the environment. Given the recorded ``q, dq, k, f``
    this is a linear ODE in ``e``; it is integrated with implicit Euler from ``e(0) = 0`` (a
    demonstration starts at rest):
    ``(D/dt + K) e_{n+1} = (D/dt) e_n + M ddq_{n+1} + J^T f_{n+1}``.
    Without ``mass_matrix`` the static equilibrium ``e = K^-1 J^T f`` is returned (exact only at
    rest). Learning ``q_ref`` instead of ``q`` is what lets a reproduction press as hard as the
    teacher did: replaying a demo's measured ``q`` as the command presses with the stiffness
    times the lag only (measured on the simulated button demos: 5-8 N, the button needs 8 N,
    no trigger), replaying ``q_ref`` reproduces the demo (angle error 3e-4 rad, same force).

    Parameters
    ----------
    time : (T,) s; q : (T, J) rad; dq : (T, J) rad/s (as recorded); k : (T, J) Nm/rad, > 0.
    force : (T, 3) force the end-effector exerted on the environment, world frame [N].
    jacobian : ``jacobian(q_t) -> (3|6, J)`` end-effector Jacobian, translational rows first.
    mass_matrix : ``mass_matrix(q_t) -> (J, J)`` joint-space inertia; None -> static version.
    damping : ``damping(k_t, M_t) -> (J, J)`` the controller's damping design; None ->
        critically damped by double diagonalisation (the simulated Panda's default,
        :func:`hsmmgmr.robots.controller.damping_eigen`).
    smooth_hz : cut-off of a zero-phase 2nd-order Butterworth low-pass applied to the offset
        ``e`` (dynamic version only); None: no smoothing. Contact forces sampled at 100 Hz
        chatter (stick-slip of a pushed box), and ``e`` inherits the spikes, which the
        velocity model would then have to learn; a person's command has no content above a
        few Hz. Measured on the simulated box demos: 5 Hz cuts the peak reference velocity
        from 2.7 to 0.8 rad/s and replaying the smoothed reference still pushes the box to
        the same place (within 2 mm).

    Returns
    -------
    q_ref : (T, J) [rad].
    """
    time = np.asarray(time, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    dq = np.asarray(dq, dtype=np.float64)
    k = np.asarray(k, dtype=np.float64)
    force = np.asarray(force, dtype=np.float64)
    T = q.shape[0] if q.ndim == 2 else -1
    if (
        q.ndim != 2
        or time.shape != (T,)
        or dq.shape != q.shape
        or k.shape != q.shape
        or force.shape != (T, 3)
    ):
        raise ValueError(
            f"time (T,), q/dq/k (T, J) and force (T, 3) mismatch: {time.shape}, {q.shape}, "
            f"{dq.shape}, {k.shape}, {force.shape}"
        )
    if T < 2 or np.any(np.diff(time) <= 0):
        raise ValueError("time must hold >= 2 strictly increasing samples")
    if np.any(k <= 0):
        raise ValueError("stiffness must be > 0 to compute the command reference")
    J_ = q.shape[1]
    if mass_matrix is None:
        out = q.copy()
        for t in np.flatnonzero(np.any(force != 0.0, axis=1)):
            Jt = np.asarray(jacobian(q[t]), dtype=np.float64)[:3]
            out[t] = q[t] + (Jt.T @ force[t]) / k[t]
        return out
    if damping is None:
        damping = damping_eigen
    ddq = np.gradient(dq, time, axis=0)
    e = np.zeros(J_)
    out = np.empty_like(q)
    out[0] = q[0]
    for n in range(1, T):
        h = time[n] - time[n - 1]
        M = np.asarray(mass_matrix(q[n]), dtype=np.float64)
        D = np.asarray(damping(k[n], M), dtype=np.float64)
        Jt = np.asarray(jacobian(q[n]), dtype=np.float64)[:3]
        rhs = (D / h) @ e + M @ ddq[n] + Jt.T @ force[n]
        e = np.linalg.solve(D / h + np.diag(k[n]), rhs)
        out[n] = q[n] + e
    if smooth_hz is not None:
        fs = (T - 1) / (time[-1] - time[0])
        if not 0 < smooth_hz < 0.5 * fs:
            raise ValueError(f"smooth_hz must be in (0, {0.5 * fs:g}) Hz, got {smooth_hz}")
        if T > 12:  # filtfilt's default padding needs > 3 * filter order samples
            b, a = butter(2, smooth_hz / (0.5 * fs))
            out = q + filtfilt(b, a, out - q, axis=0)
    return out
