"""Discrete dynamical movement primitive (DMP): the stiffness baseline of condition 2a.

Formulation (Ijspeert et al. 2013, Neural Computation 25(2), eq. 2.1, in the variant of the
dfki-ric ``movement_primitives`` package, whose conventions are reproduced exactly so that
the two implementations can be compared number for number):

* transformation system, with ``t`` in seconds measured from the start of the movement and
  ``tau`` the execution time (duration of the demonstration),

      tau^2 ddy = alpha (beta (g - y) - tau dy) + f(z),      beta = alpha / 4 by default
                                                              (critically damped);

* canonical system in closed form, ``z(t) = exp(-alpha_z t / tau)``, with
  ``alpha_z = -ln 0.01`` by default so that ``z(tau) = 0.01``;

* forcing term ``f(z) = z sum_i psi_i(z) w_i / sum_i psi_i(z)`` with Gaussian basis functions
  ``psi_i(z) = exp(-h_i (z - c_i)^2)``. The centres are equally spaced *in time*,
  ``c_i = z(i tau / (n_basis - 1))``, and the widths ``h_i = -ln(0.8) / (c_{i+1} - c_i)^2``
  make neighbouring basis functions overlap at 0.8; the last width copies the one before.
  The forcing term is *not* scaled by ``(g - y0)`` (as in ``movement_primitives``; the
  classical formulation multiplies by it), so a changed goal shifts the attractor without
  rescaling the learned shape;

* fit: target forces ``f_target = tau^2 ddy - alpha (beta (g - y) - tau dy)`` from the
  demonstration, with ``dy = np.gradient(y) / np.gradient(t)`` (final velocity then set to 0)
  and ``ddy = np.gradient(dy) / np.gradient(t)`` (final acceleration set to 0), ``y0 = y[0]``,
  ``g = y[-1]``; weights by ridge regression ``W = ((X X^T + ridge I)^{-1} X F)^T`` with ``X``
  the (n_basis, T) design matrix ``z psi_i / sum psi``.

* rollout: **a DMP starts at rest** (``dy(0) = 0``) at ``y0``, whatever the velocity of the
  demonstration at its first sample; the output at the first time is ``y0`` exactly.
  Integration (``integrator="euler"``, default) is the semi-implicit Euler scheme of
  ``movement_primitives`` (its ``dmp_step_euler``): every output interval is cut into
  sub-steps of at most ``int_dt`` seconds; each sub-step first advances the time, evaluates
  the phase and forcing term at the *new* time, then updates ``dy += dt ddy`` and
  ``y += dt dy`` with the new velocity. Its error is first order in ``int_dt``:
  about ``0.3 (alpha / (2 tau)) int_dt`` of the step height on the unforced system (0.4 % for
  alpha = 25, tau = 1 s, int_dt = 1 ms; measured in the tests). ``integrator="rk4"`` uses the
  classical 4th-order Runge-Kutta scheme on the same sub-steps, with the forcing term at the
  correct stage times (``movement_primitives``' own RK4 evaluates the phase one output step
  ahead, so it is not reproduced here).

Pure functions (:func:`phase`, :func:`basis_centres_widths`, :func:`forcing_design`,
:func:`target_forces`, :func:`ridge_weights`, :func:`integrate`) carry the maths; :class:`DMP`
is a thin wrapper.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from hsmmgmr._validate import positive, vector
from hsmmgmr.exceptions import NotFittedError

__all__ = [
    "DMP",
    "basis_centres_widths",
    "forcing_design",
    "integrate",
    "phase",
    "ridge_weights",
    "target_forces",
]

#: Value of the canonical variable at the end of the movement (movement_primitives default).
GOAL_PHASE = 0.01
#: Value of a basis function at the neighbouring centre (movement_primitives default).
OVERLAP = 0.8


def phase(t: np.ndarray, alpha_z: float, tau: float) -> np.ndarray:
    """Canonical variable ``z = exp(-alpha_z t / tau)``.

    Parameters
    ----------
    t : (T,) times in seconds from the start of the movement.
    alpha_z : decay constant (dimensionless).
    tau : execution time in seconds (> 0).

    Returns
    -------
    (T,) phase values in (0, 1].
    """
    return np.exp(-alpha_z * np.asarray(t, dtype=np.float64) / tau)


def basis_centres_widths(
    n_basis: int, alpha_z: float, overlap: float = OVERLAP
) -> tuple[np.ndarray, np.ndarray]:
    """Centres (in phase) and widths of the basis, equally spaced in time.

    The centres do not depend on ``tau``: ``c_i = exp(-alpha_z i / (n_basis - 1))``.

    Parameters
    ----------
    n_basis : number of basis functions (>= 2).
    alpha_z : canonical decay constant.
    overlap : value of ``psi_i`` at the neighbouring centre ``c_{i+1}``.

    Returns
    -------
    centres : (n_basis,) decreasing from 1 to ``exp(-alpha_z)``.
    widths : (n_basis,) ``-ln(overlap) / (c_{i+1} - c_i)^2``, last copied from the previous.
    """
    centres = np.exp(-alpha_z * np.arange(n_basis) / (n_basis - 1))
    widths = np.empty(n_basis)
    widths[:-1] = -math.log(overlap) / np.diff(centres) ** 2
    widths[-1] = widths[-2]
    return centres, widths


def forcing_design(z: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Design matrix of the forcing term: ``X[i, n] = z_n psi_i(z_n) / sum_j psi_j(z_n)``.

    Parameters
    ----------
    z : (T,) phase values.
    centres, widths : (B,) from :func:`basis_centres_widths`.

    Returns
    -------
    (B, T) array; the forcing term is ``weights @ X`` (D, T).
    """
    z = np.asarray(z, dtype=np.float64)
    act = np.exp(-widths[:, None] * (z[None, :] - centres[:, None]) ** 2)
    act /= act.sum(axis=0)
    return z[None, :] * act


def target_forces(
    t: np.ndarray, y: np.ndarray, alpha: float, beta: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forces the forcing term must produce to reproduce the demonstration.

    Parameters
    ----------
    t : (T,) strictly increasing times in seconds.
    y : (T, D) positions.
    alpha, beta : transformation-system gains.

    Returns
    -------
    F : (T, D) target forces ``tau^2 ddy - alpha (beta (g - y) - tau dy)``.
    dy : (T, D) velocities used (last row 0).
    ddy : (T, D) accelerations used (last row 0).
    """
    dt = np.gradient(t)
    # np.gradient(y) / np.gradient(t), not np.gradient(y, t): the movement_primitives
    # convention, identical on a uniform grid.
    dy = np.gradient(y, axis=0) / dt[:, None]
    dy[-1] = 0.0
    ddy = np.gradient(dy, axis=0) / dt[:, None]
    ddy[-1] = 0.0
    tau = t[-1] - t[0]
    F = tau**2 * ddy - alpha * (beta * (y[-1] - y) - tau * dy)
    return F, dy, ddy


def ridge_weights(X: np.ndarray, F: np.ndarray, ridge: float) -> np.ndarray:
    """Ridge regression ``W = ((X X^T + ridge I)^{-1} X F)^T``.

    Parameters
    ----------
    X : (B, T) design matrix.
    F : (T, D) targets.
    ridge : Tikhonov coefficient (>= 0), absolute (force units squared).

    Returns
    -------
    (D, B) weights.
    """
    G = X @ X.T + ridge * np.eye(X.shape[0])
    # pinv as in movement_primitives: tolerates a (near-)singular Gram matrix when ridge = 0.
    return (np.linalg.pinv(G, hermitian=True) @ (X @ F)).T


def _substep_times(t: np.ndarray, int_dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-step start times, lengths and the output index each sub-step belongs to.

    Reproduces the accumulation ``current_t += dt`` of movement_primitives' Euler loop so that
    the floating-point sub-step boundaries and lengths are identical.
    """
    starts: list[float] = []
    steps: list[float] = []
    owner: list[int] = []
    for i in range(1, t.size):
        current = float(t[i - 1])
        end = float(t[i])
        while current < end:
            dt = int_dt if end - current >= int_dt else end - current
            starts.append(current)
            steps.append(dt)
            owner.append(i)
            current += dt
    return np.asarray(starts), np.asarray(steps), np.asarray(owner, dtype=np.int64)


def integrate(
    t: np.ndarray,
    y0: np.ndarray,
    goal: np.ndarray,
    weights: np.ndarray,
    alpha: float,
    beta: float,
    alpha_z: float,
    tau: float,
    int_dt: float = 1e-3,
    integrator: str = "euler",
) -> np.ndarray:
    """Integrate the DMP from rest at ``y0`` over the output times ``t``.

    Parameters
    ----------
    t : (T,) non-decreasing output times in seconds; ``t[0]`` is the start of the movement.
    y0, goal : (D,) start and goal positions.
    weights : (D, B) forcing weights.
    alpha, beta, alpha_z : gains.
    tau : execution time in seconds (sets the speed of the phase and the dynamics).
    int_dt : maximal sub-step in seconds.
    integrator : ``"euler"`` (semi-implicit, movement_primitives) or ``"rk4"``.

    Returns
    -------
    (T, D) positions, first row ``y0``.
    """
    centres, widths = basis_centres_widths(weights.shape[1], alpha_z)
    D = y0.size
    out = np.empty((t.size, D))
    out[0] = y0
    y = y0.astype(np.float64).copy()
    dy = np.zeros(D)
    starts, steps, owner = _substep_times(t, int_dt)
    if steps.size == 0:
        out[1:] = y0
        return out
    ends = starts + steps
    rel = lambda s: s - t[0]  # noqa: E731 - time from the start of the movement

    def force(times: np.ndarray) -> np.ndarray:
        z = phase(rel(times), alpha_z, tau)
        return (weights @ forcing_design(z, centres, widths)).T  # (n, D)

    tau2 = tau * tau
    if integrator == "euler":
        f_end = force(ends)
        for n in range(steps.size):
            ddy = (alpha * (beta * (goal - y) - tau * dy) + f_end[n]) / tau2
            dy = dy + steps[n] * ddy
            y = y + steps[n] * dy
            if n + 1 == steps.size or owner[n + 1] != owner[n]:
                out[owner[n]] = y
    elif integrator == "rk4":
        f_start = force(starts)
        f_mid = force(starts + 0.5 * steps)
        f_end = force(ends)

        def acc(p, v, f):
            return (alpha * (beta * (goal - p) - tau * v) + f) / tau2

        for n in range(steps.size):
            h = steps[n]
            k1y, k1v = dy, acc(y, dy, f_start[n])
            k2y, k2v = dy + 0.5 * h * k1v, acc(y + 0.5 * h * k1y, dy + 0.5 * h * k1v, f_mid[n])
            k3y, k3v = dy + 0.5 * h * k2v, acc(y + 0.5 * h * k2y, dy + 0.5 * h * k2v, f_mid[n])
            k4y, k4v = dy + h * k3v, acc(y + h * k3y, dy + h * k3v, f_end[n])
            y = y + h / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
            dy = dy + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            if n + 1 == steps.size or owner[n + 1] != owner[n]:
                out[owner[n]] = y
    else:
        raise ValueError(f"integrator must be 'euler' or 'rk4', got {integrator!r}")
    # Output intervals of zero length (repeated times) keep the previous state.
    filled = np.zeros(t.size, dtype=bool)
    filled[0] = True
    filled[np.unique(owner)] = True
    for i in np.flatnonzero(~filled):
        out[i] = out[i - 1]
    return out


def _check_times(t: ArrayLike, name: str) -> np.ndarray:
    # Not _validate.finite_1d: these messages ("a 1-D array of times in seconds", "at least 2
    # times", "contains NaN or inf at index i") are the DMP's documented wording.
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array of times in seconds; got shape {t.shape}")
    if t.size < 2:
        raise ValueError(f"{name} must hold at least 2 times; got {t.size}")
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ValueError(f"{name} contains NaN or inf at index {i}")
    return t


class DMP:
    """Discrete DMP for one demonstration of a D-dimensional profile (positions, stiffness).

    See the module docstring for the exact formulation; it matches dfki-ric
    ``movement_primitives.dmp.DMP`` (``imitate`` + ``open_loop(step_function="euler")``) with
    ``n_weights_per_dim = n_basis``, ``alpha_y = alpha``, ``beta_y = beta``,
    ``regularization_coefficient = ridge`` and ``int_dt = int_dt``.

    Parameters
    ----------
    n_basis : int
        Number of basis functions per dimension (>= 2).
    alpha : float
        Gain of the transformation system (> 0).
    beta : float or None
        Second gain; None gives ``alpha / 4`` (critical damping).
    alpha_z : float or None
        Canonical decay constant; None gives ``-ln 0.01`` so that ``z(tau) = 0.01``.
    ridge : float
        Tikhonov coefficient of the weight regression (>= 0, absolute).
    int_dt : float
        Maximal integration sub-step in seconds (> 0).
    integrator : {"euler", "rk4"}
        Integration scheme of :meth:`rollout` (see module docstring).

    Attributes
    ----------
    weights_ : (D, n_basis) forcing weights.
    y0_ : (D,) first demonstrated position (default start).
    goal_ : (D,) last demonstrated position (default goal).
    tau_ : float, demonstrated execution time ``t[-1] - t[0]`` in seconds.
    t_ : (T,) demonstration times shifted to start at 0.
    alpha_z_, beta_ : resolved constants.
    n_iter_ : int, 1 after fit: the weights are one closed-form ridge solve (no iterations).
    converged_ : bool, True after fit (the solve is exact), for the estimator contract shared
        with :class:`hsmmgmr.models.HSMM` and :class:`hsmmgmr.models.GMM`.

    Raises
    ------
    hsmmgmr.exceptions.NotFittedError
        From :meth:`rollout` before :meth:`fit`.
    """

    def __init__(
        self,
        n_basis: int = 30,
        alpha: float = 25.0,
        beta: float | None = None,
        alpha_z: float | None = None,
        ridge: float = 1e-10,
        *,
        int_dt: float = 1e-3,
        integrator: str = "euler",
    ) -> None:
        if not isinstance(n_basis, (int, np.integer)) or n_basis < 2:
            raise ValueError(f"n_basis must be an integer >= 2, got {n_basis!r}")
        self.n_basis = int(n_basis)
        self.alpha = positive(alpha, "alpha")
        self.beta = None if beta is None else positive(beta, "beta")
        self.alpha_z = None if alpha_z is None else positive(alpha_z, "alpha_z")
        r = float(ridge)
        if not np.isfinite(r) or r < 0.0:
            raise ValueError(f"ridge must be finite and >= 0, got {ridge!r}")
        self.ridge = r
        self.int_dt = positive(int_dt, "int_dt")
        if integrator not in ("euler", "rk4"):
            raise ValueError(f"integrator must be 'euler' or 'rk4', got {integrator!r}")
        self.integrator = integrator
        self.beta_ = self.alpha / 4.0 if beta is None else self.beta
        self.alpha_z_ = -math.log(GOAL_PHASE) if alpha_z is None else self.alpha_z

    def fit(self, t: ArrayLike, y: ArrayLike) -> DMP:
        """Learn the forcing weights from one demonstration.

        Parameters
        ----------
        t : (T,) strictly increasing times in seconds, T >= 3.
        y : (T, D) or (T,) demonstrated profile (any units).

        Returns
        -------
        self
        """
        t = _check_times(t, "t")
        if t.size < 3:
            raise ValueError(f"t must hold at least 3 samples to differentiate; got {t.size}")
        if np.any(np.diff(t) <= 0.0):
            i = int(np.flatnonzero(np.diff(t) <= 0.0)[0])
            raise ValueError(f"t must be strictly increasing; t[{i + 1}] <= t[{i}]")
        y = np.asarray(y, dtype=np.float64)
        if y.ndim == 1:
            y = y[:, None]
        if y.ndim != 2 or y.shape[0] != t.size:
            raise ValueError(f"y must be (T, D) with T = len(t) = {t.size}; got shape {y.shape}")
        bad = ~np.isfinite(y)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise ValueError(f"y contains NaN or inf at row {r}, column {c}")
        t0 = t - t[0]
        tau = float(t0[-1])
        F, _, _ = target_forces(t0, y, self.alpha, self.beta_)
        centres, widths = basis_centres_widths(self.n_basis, self.alpha_z_)
        X = forcing_design(phase(t0, self.alpha_z_, tau), centres, widths)
        self.weights_ = ridge_weights(X, F, self.ridge)
        self.y0_ = y[0].copy()
        self.goal_ = y[-1].copy()
        self.tau_ = tau
        self.t_ = t0
        self.n_dims_ = y.shape[1]
        self.n_iter_ = 1
        self.converged_ = True
        return self

    def _vec(self, v: ArrayLike, name: str) -> np.ndarray:
        # a scalar is a 1-D profile's position
        return vector(name, np.atleast_1d(np.asarray(v, dtype=np.float64)), self.n_dims_)

    def rollout(
        self,
        t: ArrayLike | None = None,
        y0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
    ) -> np.ndarray:
        """Integrate the learned DMP open loop, **starting at rest** at ``y0``.

        Parameters
        ----------
        t : (T,) non-decreasing output times in seconds; ``t[0]`` is the start of the
            movement (the phase is ``exp(-alpha_z (t - t[0]) / tau)``). None: the
            demonstration's times, stretched by ``tau / tau_``.
        y0 : (D,) start position; None: the demonstration's first sample.
        goal : (D,) goal; None: the demonstration's last sample.
        tau : execution time in seconds; None: the demonstration's duration ``tau_``.

        Returns
        -------
        (T, D) positions; row 0 equals ``y0``.
        """
        if not hasattr(self, "weights_"):
            raise NotFittedError("this DMP is not fitted yet; call fit(t, y) first")
        tau_v = self.tau_ if tau is None else positive(tau, "tau")
        if t is None:
            t = self.t_ * (tau_v / self.tau_)
        else:
            t = _check_times(t, "t")
            if np.any(np.diff(t) < 0.0):
                i = int(np.flatnonzero(np.diff(t) < 0.0)[0])
                raise ValueError(f"t must be non-decreasing; t[{i + 1}] < t[{i}]")
        y0_v = self.y0_ if y0 is None else self._vec(y0, "y0")
        goal_v = self.goal_ if goal is None else self._vec(goal, "goal")
        return integrate(
            t,
            y0_v,
            goal_v,
            self.weights_,
            self.alpha,
            self.beta_,
            self.alpha_z_,
            tau_v,
            int_dt=self.int_dt,
            integrator=self.integrator,
        )
