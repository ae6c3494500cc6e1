"""On-line correction of a biased force estimate from the shared task error (no force sensor).

A robot moves under an admittance law driven by a force estimate (seed 002: ``f_est`` from
sEMG) plus a learned correction ``a``. Over episodes ``j = 1, 2, ...`` (the seed's trials) the
task has a known goal (the target ``p*`` of reward eq. 21) and, after the goal time, a *hold*
in which the load should rest at ``p*``. The learner uses only what the robot has: the policy
state ``s`` (the current sEMG envelopes), its own load position ``p`` (encoders and the rigid
grip) and the target.

Policy: the mean of eq. 20 without exploration, ``a = W s``, ``W`` of shape
``(n_actions, n_state)``.

Model (the robot's own admittance and load model). In a hold the admittance
``M z'' + C z' + K z = A (f_est + a - f_u)`` is at rest, so its input is zero:
``f_est + a = f_u`` (``f_u``: the robot's model of the partner's share). A partner who holds
the load off target by ``e = p - p*`` pushes ``f_h = f_u - kappa e`` with an unknown positive
stiffness ``kappa`` per axis, so the controller's input error is ``f_est + a - f_h = kappa e``:
the hold error reads out the estimator's bias plus the correction, with a known sign and an
unknown scale, and ``d e / d a = I / kappa``. The gradient of the episode's loss
``L_j = 1/2 |e_bar_j|^2`` (``e_bar_j``, ``s_bar_j``: means over the episode's hold window) is

``dL_j / dW = e_bar_j s_bar_j^T / kappa``

(first order: the state's own response to ``W`` is neglected). The normalised-LMS step on it,
once per episode,

``W <- W - mu e_bar_j s_bar_j^T / (s_bar_j^T s_bar_j + eps)``

changes the correction at the mean hold state by ``-mu e_bar_j`` newtons (``mu``, N/m, is the
step: the robot's assumed partner stiffness times a relaxation factor), the smallest change of
``W`` that does so (Kaczmarz's projection). On the quasi-static model the hold error then
shrinks by the factor ``1 - mu / kappa`` per episode along ``s_bar``: it converges for
``0 < mu < 2 kappa``, in one episode at ``mu = kappa``. Everything but ``mu`` is measured; no
exploration noise is needed (the gradient comes from the model, not from the reward's
correlation with random actions), so each episode gives a full, low-variance step.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import positive

__all__ = [
    "TaskErrorNLMS",
    "linear_action",
    "nlms_step",
    "task_error_gradient",
]

FloatArray = NDArray[np.float64]


def linear_action(W: FloatArray, s: FloatArray) -> FloatArray:
    """The correction ``a = W s``.

    Parameters
    ----------
    W : ndarray, shape (n_actions, n_state)
    s : ndarray, shape (n_state,)

    Returns
    -------
    ndarray, shape (n_actions,)
    """
    return W @ s


def task_error_gradient(e_bar: FloatArray, s_bar: FloatArray, kappa: float = 1.0) -> FloatArray:
    """Gradient of ``1/2 |e_bar|^2`` with respect to ``W`` on the hold model (module docstring).

    Parameters
    ----------
    e_bar : ndarray, shape (n_actions,)
        Mean task error ``p - p*`` over the hold window, m.
    s_bar : ndarray, shape (n_state,)
        Mean state over the same window.
    kappa : float
        The partner's hold stiffness, N/m (unknown to the robot: only the direction is used).

    Returns
    -------
    ndarray, shape (n_actions, n_state)
        ``e_bar s_bar^T / kappa``.
    """
    return np.outer(e_bar, s_bar) / kappa


def nlms_step(
    W: FloatArray, e_bar: FloatArray, s_bar: FloatArray, mu: float, eps: float = 1e-6
) -> FloatArray:
    """Normalised-LMS step ``W - mu e_bar s_bar^T / (s_bar^T s_bar + eps)`` (a new array).

    Parameters
    ----------
    W : ndarray, shape (n_actions, n_state)
    e_bar : ndarray, shape (n_actions,)
        Mean hold error, m.
    s_bar : ndarray, shape (n_state,)
        Mean hold state.
    mu : float
        Step, N/m: the correction at ``s_bar`` moves by ``-mu e_bar`` (up to ``eps``).
    eps : float
        Regulariser of the normalisation (a state near zero gives a bounded step).

    Returns
    -------
    ndarray, shape (n_actions, n_state)
    """
    return W - mu * np.outer(e_bar, s_bar) / (float(s_bar @ s_bar) + eps)


class TaskErrorNLMS:
    """Episode-wise normalised LMS on the hold error (thin class on the functions above).

    Call :meth:`act` every control tick, :meth:`observe` on every tick of the episode's hold
    window and :meth:`end_episode` once at the episode's end (it applies :func:`nlms_step` to
    the window's means).

    Parameters
    ----------
    n_state, n_actions : int
        Dimensions of ``s`` and ``a``.
    mu : float
        Step, N/m, > 0 (module docstring: converges for ``mu < 2 kappa``).
    eps : float, default 1e-6
        Regulariser of the normalisation, >= 0.
    W0 : array_like, shape (n_actions, n_state), optional
        Initial weights (default zero: no correction).
    """

    def __init__(
        self,
        n_state: int,
        n_actions: int,
        *,
        mu: float,
        eps: float = 1e-6,
        W0: ArrayLike | None = None,
    ) -> None:
        for name, v in (("n_state", n_state), ("n_actions", n_actions)):
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        self.n_state, self.n_actions = int(n_state), int(n_actions)
        self.mu = positive(mu, "mu", "N/m", hint="the correction per metre of hold error")
        e = float(eps)
        if not np.isfinite(e) or e < 0.0:
            raise ValueError(f"eps must be a finite number >= 0, got {eps!r}")
        self.eps = e
        shape = (self.n_actions, self.n_state)
        W = np.zeros(shape) if W0 is None else np.array(W0, dtype=np.float64)
        if W.shape != shape or not np.all(np.isfinite(W)):
            raise ValueError(f"W0 must be finite with shape {shape}, got {W.shape}")
        self._W0 = W.copy()
        self.reset()

    def reset(self, weights: bool = True) -> None:
        """Clear the window's sums and the episode count (and the weights if asked)."""
        if weights:
            self.W = self._W0.copy()
        self._e_sum = np.zeros(self.n_actions)
        self._s_sum = np.zeros(self.n_state)
        self._n = 0
        self.n_updates = 0

    def _state(self, s: ArrayLike) -> FloatArray:
        ss = np.asarray(s, dtype=np.float64).reshape(-1)
        if ss.shape != (self.n_state,) or not np.all(np.isfinite(ss)):
            raise ValueError(f"s must be {self.n_state} finite values, got shape {ss.shape}")
        return ss

    def act(self, s: ArrayLike) -> FloatArray:
        """The correction ``W s`` (n_actions,) for the state ``s`` (n_state,)."""
        return linear_action(self.W, self._state(s))

    def observe(self, e: ArrayLike, s: ArrayLike) -> None:
        """Add one hold tick: task error ``e = p - p*`` (n_actions,) m and state ``s``."""
        ee = np.asarray(e, dtype=np.float64).reshape(-1)
        if ee.shape != (self.n_actions,) or not np.all(np.isfinite(ee)):
            raise ValueError(f"e must be {self.n_actions} finite values, got shape {ee.shape}")
        self._e_sum += ee
        self._s_sum += self._state(s)
        self._n += 1

    def end_episode(self) -> bool:
        """Apply the step to the window's means and clear them; False if nothing was observed."""
        if self._n == 0:
            return False
        n = self._n
        self.W = nlms_step(self.W, self._e_sum / n, self._s_sum / n, self.mu, self.eps)
        self._e_sum[:] = 0.0
        self._s_sum[:] = 0.0
        self._n = 0
        self.n_updates += 1
        return True
