"""Admittance law of seed 002 (eqs. 10 and 15): a virtual mass-damper-spring driven by a force.

``M_a x'' + D_a x' + K_a (x - x_rest) = A u``

with ``u`` the force error (seed: ``f_inp - f_u``), ``M_a`` the virtual mass (kg), ``D_a`` the
virtual damping (N s/m), ``K_a`` the virtual spring (N/m, may be 0) and ``A`` the seed's
dimensionless amplification constant. Each Cartesian axis is independent (diagonal
parameters). The result is a Cartesian *reference* (position, velocity, acceleration) that a
position/impedance controller tracks; the law itself never sees the robot.

Discretisation: semi-implicit Euler with the damping and spring taken implicitly,

``v_{k+1} = (v_k + dt (A u_k - K_a (x_k - x_rest)) / M_a) / (1 + dt D_a / M_a + dt^2 K_a / M_a)``
``x_{k+1} = x_k + dt v_{k+1}``

which is unconditionally stable for any ``dt > 0`` (the implicit damping never overshoots)
and first-order accurate; at the 5 ms step of the cooperative study its error against the
closed-form step response is below 1 % of the travel (tests/robots/test_admittance.py).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Admittance", "admittance_step", "step_response_1d"]

FloatArray = NDArray[np.float64]


def admittance_step(
    x: FloatArray,
    v: FloatArray,
    u: FloatArray,
    dt: float,
    mass: FloatArray,
    damping: FloatArray,
    stiffness: FloatArray,
    gain: FloatArray,
    x_rest: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One step of the admittance law (no input checks; the control loop's path).

    Parameters
    ----------
    x, v : ndarray, shape (n,)
        Reference position (m) and velocity (m/s) now.
    u : ndarray, shape (n,)
        Force input (N), held over the step.
    dt : float
        Step, s.
    mass, damping, stiffness, gain, x_rest : ndarray, shape (n,)
        ``M_a`` (kg, > 0), ``D_a`` (N s/m, >= 0), ``K_a`` (N/m, >= 0), ``A`` (-), rest
        position of the spring (m).

    Returns
    -------
    x_new, v_new, a : ndarray, shape (n,)
        Position and velocity after the step and the acceleration used over it (m/s^2).
    """
    num = v + dt * (gain * u - stiffness * (x - x_rest)) / mass
    v_new = num / (1.0 + dt * damping / mass + dt * dt * stiffness / mass)
    a = (v_new - v) / dt
    return x + dt * v_new, v_new, a


def step_response_1d(t: ArrayLike, mass: float, damping: float, force: float) -> FloatArray:
    """Closed-form response of ``M x'' + D x' = F`` from rest at ``x = 0`` to a step ``F``.

    ``x(t) = (F / D) (t - tau (1 - exp(-t / tau)))`` with ``tau = M / D`` (``D > 0``).

    Parameters
    ----------
    t : array_like, shape (T,)
        Times since the step, s (>= 0).
    mass, damping : float
        kg (> 0) and N s/m (> 0).
    force : float
        Step amplitude ``A u``, N.

    Returns
    -------
    x : ndarray, shape (T,), m
    """
    m = _pos(mass, "mass", "kg")
    d = _pos(damping, "damping", "N s/m")
    tt = np.asarray(t, dtype=np.float64)
    if not np.all(np.isfinite(tt)) or np.any(tt < 0):
        raise ValueError("t must be finite times >= 0 s")
    tau = m / d
    return (float(force) / d) * (tt - tau * (1.0 - np.exp(-tt / tau)))


def _pos(v: float, name: str, unit: str) -> float:
    f = float(v)
    if not np.isfinite(f) or f <= 0:
        raise ValueError(f"{name} must be a finite number > 0 {unit}, got {v!r}")
    return f


def _axis_param(value: ArrayLike, n: int, name: str, *, strict: bool, unit: str) -> FloatArray:
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite ({unit}), got {value!r}")
    if strict and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0 {unit} on every axis, got {value!r}")
    if not strict and np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0 {unit} on every axis, got {value!r}")
    return arr


class Admittance:
    """Stateful admittance reference generator (thin wrapper of :func:`admittance_step`).

    Parameters
    ----------
    n : int
        Number of Cartesian axes (1 for the seed's 1-D task, 3 for the 3-D task).
    mass : float or array_like (n,)
        ``M_a``, kg, > 0 (a negative or zero mass raises ``ValueError`` naming ``mass``).
    damping : float or array_like (n,)
        ``D_a``, N s/m, >= 0.
    stiffness : float or array_like (n,), default 0
        ``K_a``, N/m, >= 0, around ``x_rest`` (the start position unless given).
    gain : float or array_like (n,), default 1
        The seed's amplification constant ``A`` (dimensionless, finite).
    dt : float
        Step, s, > 0.
    x0 : array_like (n,), default zeros
        Start position, m (the reference starts at rest).
    x_rest : array_like (n,), optional
        Spring rest position, m; default ``x0``.
    """

    def __init__(
        self,
        n: int,
        mass: ArrayLike,
        damping: ArrayLike,
        *,
        stiffness: ArrayLike = 0.0,
        gain: ArrayLike = 1.0,
        dt: float,
        x0: ArrayLike | None = None,
        x_rest: ArrayLike | None = None,
    ) -> None:
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise ValueError(f"n (number of axes) must be an integer >= 1, got {n!r}")
        self.n = int(n)
        self.mass = _axis_param(mass, self.n, "mass", strict=True, unit="kg")
        self.damping = _axis_param(damping, self.n, "damping", strict=False, unit="N s/m")
        self.stiffness = _axis_param(stiffness, self.n, "stiffness", strict=False, unit="N/m")
        self.gain = _axis_param(gain, self.n, "gain", strict=False, unit="(dimensionless)")
        self.dt = _pos(dt, "dt", "s")
        x = np.zeros(self.n) if x0 is None else np.asarray(x0, dtype=np.float64).reshape(-1)
        if x.shape != (self.n,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x0 must be {self.n} finite positions (m), got {x0!r}")
        self._x0 = x.copy()
        rest = x.copy() if x_rest is None else np.asarray(x_rest, dtype=np.float64).reshape(-1)
        if rest.shape != (self.n,) or not np.all(np.isfinite(rest)):
            raise ValueError(f"x_rest must be {self.n} finite positions (m), got {x_rest!r}")
        self.x_rest = rest
        self.reset()

    def reset(self) -> None:
        """Back to rest at the start position."""
        self.x = self._x0.copy()
        self.v = np.zeros(self.n)
        self.a = np.zeros(self.n)

    def step(self, u: ArrayLike) -> FloatArray:
        """Advance one step with force input ``u`` (n,) N; returns the new position (n,) m."""
        uu = np.asarray(u, dtype=np.float64).reshape(-1)
        if uu.shape != (self.n,) or not np.all(np.isfinite(uu)):
            raise ValueError(f"u must be {self.n} finite forces (N), got {u!r}")
        self.x, self.v, self.a = admittance_step(
            self.x,
            self.v,
            uu,
            self.dt,
            self.mass,
            self.damping,
            self.stiffness,
            self.gain,
            self.x_rest,
        )
        return self.x.copy()
