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
``f_est + a = f_u`` (``f_u``: the robot's model of the partner's share of the load). A partner
who holds the load off target by ``e = p - p*`` pushes ``f_h = f_u - kappa e`` with a positive
stiffness ``kappa`` per axis, so the controller's input error is ``f_est + a - f_h =
kappa e``: the hold error reads out the estimator's bias plus the correction, with a known
sign, and ``d e / d a = I / kappa``. The gradient of an episode's loss
``L_j = 1/2 |e_bar_j|^2`` (``e_bar_j``, ``s_bar_j``: means over the episode's hold window,
during which ``W = W_j`` is constant) is

``dL_j / dW = e_bar_j s_bar_j^T / kappa``

(first order: the state's own response to ``W`` is neglected). With the robot's assumed
stiffness ``kappa_hat`` the episode gives a *teacher*, the correction that would have zeroed
its hold error,

``y_j = W_j s_bar_j - kappa_hat e_bar_j``   (n_actions,), newtons,

and the learner is the ridge least-squares fit of ``y_j = W s_bar_j`` over the episodes so far
(a Gauss-Newton step on the summed ``L_j``: the gradient preconditioned by the episodes'
information), computed recursively (RLS, no forgetting):

``P_0 = I / lambda``,
``k_j = P_{j-1} s_bar_j / (1 + s_bar_j^T P_{j-1} s_bar_j)``,
``W_{j+1} = W_j + (y_j - W_j s_bar_j) k_j^T = W_j - kappa_hat e_bar_j k_j^T``,
``P_j = P_{j-1} - k_j s_bar_j^T P_{j-1}``,

i.e. ``W_{J+1} = argmin_W sum_{j<=J} |y_j - W s_bar_j|^2 + lambda |W - W_0|_F^2``.
``lambda`` is the prior precision of ``W`` relative to a per-episode teacher noise of 1 N^2:
it bounds ``W`` along envelope directions the holds have not excited (a large weight there
would act on the moves, where the envelopes do vary). The first step at ``lambda -> 0`` is
the normalised-LMS step ``-kappa_hat e_bar s_bar^T / |s_bar|^2`` (the correction at
``s_bar`` moves by ``-kappa_hat e_bar``); later steps average the episodes' teachers, so
holds at different postures with different biases are fitted jointly instead of chased one
after the other. No exploration noise: the gradient comes from the model, not from the
reward's correlation with random actions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import positive

__all__ = [
    "TaskErrorRLS",
    "hold_teacher",
    "linear_action",
    "rls_step",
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
        The partner's hold stiffness, N/m.

    Returns
    -------
    ndarray, shape (n_actions, n_state)
        ``e_bar s_bar^T / kappa``.
    """
    return np.outer(e_bar, s_bar) / kappa


def hold_teacher(
    W: FloatArray, e_bar: FloatArray, s_bar: FloatArray, kappa_hat: float
) -> FloatArray:
    """The correction that would have zeroed the hold error, ``W s_bar - kappa_hat e_bar``.

    Parameters
    ----------
    W : ndarray, shape (n_actions, n_state)
        Weights applied during the episode.
    e_bar : ndarray, shape (n_actions,)
        Mean hold error, m.
    s_bar : ndarray, shape (n_state,)
        Mean hold state.
    kappa_hat : float
        Assumed hold stiffness of the partner, N/m.

    Returns
    -------
    ndarray, shape (n_actions,)
        N.
    """
    return W @ s_bar - kappa_hat * e_bar


def rls_step(
    W: FloatArray, P: FloatArray, s_bar: FloatArray, y: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """One recursive-least-squares step of ``y = W s`` on the pair ``(s_bar, y)``.

    Parameters
    ----------
    W : ndarray, shape (n_actions, n_state)
    P : ndarray, shape (n_state, n_state)
        Inverse of the accumulated information ``lambda I + sum_j s_bar_j s_bar_j^T``.
    s_bar : ndarray, shape (n_state,)
    y : ndarray, shape (n_actions,)
        Teacher (:func:`hold_teacher`).

    Returns
    -------
    W, P : new arrays of the input shapes.
    """
    Ps = P @ s_bar
    k = Ps / (1.0 + float(s_bar @ Ps))
    W_new = W + np.outer(y - W @ s_bar, k)
    P_new = P - np.outer(k, Ps)
    return W_new, 0.5 * (P_new + P_new.T)  # symmetric against round-off


class TaskErrorRLS:
    """Episode-wise least-squares correction from the hold error (thin class on the functions).

    Call :meth:`act` every control tick, :meth:`observe` on every tick of the episode's hold
    window and :meth:`end_episode` once at the episode's end: it forms the episode's teacher
    from the window's means (:func:`hold_teacher`) and takes one :func:`rls_step`.

    Parameters
    ----------
    n_state, n_actions : int
        Dimensions of ``s`` and ``a``.
    kappa_hat : float
        The robot's assumed hold stiffness of its partner, N/m, > 0 (module docstring).
    prior_precision : float
        ``lambda`` > 0: ridge weight of ``|W - W0|^2`` against a 1 N^2 per-episode noise.
    W0 : array_like, shape (n_actions, n_state), optional
        Initial weights and prior mean (default zero: no correction).
    """

    def __init__(
        self,
        n_state: int,
        n_actions: int,
        *,
        kappa_hat: float,
        prior_precision: float,
        W0: ArrayLike | None = None,
    ) -> None:
        for name, v in (("n_state", n_state), ("n_actions", n_actions)):
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        self.n_state, self.n_actions = int(n_state), int(n_actions)
        self.kappa_hat = positive(
            kappa_hat, "kappa_hat", "N/m", hint="the partner's assumed hold stiffness"
        )
        self.prior_precision = positive(
            prior_precision, "prior_precision", hint="it bounds W along unexcited directions"
        )
        shape = (self.n_actions, self.n_state)
        W = np.zeros(shape) if W0 is None else np.array(W0, dtype=np.float64)
        if W.shape != shape or not np.all(np.isfinite(W)):
            raise ValueError(f"W0 must be finite with shape {shape}, got {W.shape}")
        self._W0 = W.copy()
        self.reset()

    def reset(self, weights: bool = True) -> None:
        """Clear the window's sums (and, if asked, the weights, the information and the count)."""
        if weights:
            self.W = self._W0.copy()
            self.P = np.eye(self.n_state) / self.prior_precision
            self.n_updates = 0
        self._e_sum = np.zeros(self.n_actions)
        self._s_sum = np.zeros(self.n_state)
        self._n = 0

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
        """Step on the window's means and clear them; False (no step) if nothing was observed."""
        if self._n == 0:
            return False
        e_bar, s_bar = self._e_sum / self._n, self._s_sum / self._n
        y = hold_teacher(self.W, e_bar, s_bar, self.kappa_hat)
        self.W, self.P = rls_step(self.W, self.P, s_bar, y)
        self.reset(weights=False)
        self.n_updates += 1
        return True
