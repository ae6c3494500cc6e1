"""Task-space velocity to joint velocity: damped least squares (Nakamura & Hanafusa 1986).

Used where a task-space command (an admittance reference, a decoded sEMG velocity) drives the
joint impedance controller of eq. 22: ``dq = J^T (J J^T + lambda^2 I)^-1 v``. The damping keeps
``|dq|`` bounded near singular postures at the cost of a tracking error there.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["dls_joint_velocity"]


def dls_joint_velocity(J: ArrayLike, v: ArrayLike, damping: float = 0.05) -> NDArray[np.float64]:
    """Joint velocity that realises task velocity ``v`` through Jacobian ``J`` (DLS).

    Parameters
    ----------
    J : array_like, shape (m, n)
        Task Jacobian (e.g. rows 0-2 of :meth:`Panda.jacobian` for the linear velocity).
    v : array_like, shape (m,)
        Task-space velocity (m/s, or rad/s for angular rows).
    damping : float
        lambda >= 0 (same units as the rows of J). 0 gives the pseudo-inverse solution.

    Returns
    -------
    ndarray, shape (n,)
        Joint velocity, rad/s.
    """
    J = np.asarray(J, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if J.ndim != 2 or v.shape != (J.shape[0],):
        raise ValueError(f"J must be (m, n) and v (m,), got J {J.shape} and v {v.shape}")
    if not (np.all(np.isfinite(J)) and np.all(np.isfinite(v))):
        raise ValueError("J and v must be finite (NaN or inf found)")
    lam = float(damping)
    if not np.isfinite(lam) or lam < 0:
        raise ValueError(f"damping must be finite and >= 0, got {damping!r}")
    A = J @ J.T + (lam * lam) * np.eye(J.shape[0])
    return J.T @ np.linalg.solve(A, v)
