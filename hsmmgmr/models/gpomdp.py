"""On-line GARB / GPOMDP policy gradient with a linear-Gaussian policy (seed 002, sec. 4, app. B).

Policy (eq. 20): one independent Gaussian per action dimension ``i``,

``a_i ~ N(mu_i, sigma_i^2)``, ``mu_i = sum_j w_ij s_j``, ``sigma_i = c / (1 + exp(-w_i,n))``

with the state ``s`` (seed: the current EMG ``m(t)``, 8 channels, so ``w_i9`` is the spread
parameter) and a scale ``c`` (seed: 1, i.e. the spread is at most 1 N). The parameters are one
array ``W`` of shape ``(n_actions, n_state + 1)``: column ``n_state`` holds the spread
parameters.

Learning rule (appendix B, Baxter & Bartlett's GPOMDP with a running-average baseline), at
every step ``t = 1, 2, ...`` after the action ``a_t`` was taken in ``s_t`` and the reward
``r_t`` observed:

``e(t) = d/dW ln pi(a_t | s_t, W)``
``D(t) = e(t) + beta D(t-1)``
``b(t) = b(t-1) + (r_t - b(t-1)) / t``
``W <- W + alpha_p (r_t - b(t)) D(t)``

The dissertation prints ``Delta w_i(t) = (r(t) - b(t))`` without the trace ``D_i(t)``; that
cannot be meant (it would move every parameter by the same amount, independent of the
policy), so the standard GPOMDP form ``(r - b) D`` is used; docs/cooperative_holding.md says so.

Optional variance reduction (not in the seed): ``n_baselines > 1`` keeps one running-mean
baseline per *phase* of a periodic task (``update(r, phase=j)``), e.g. the decision index
within a 2-s segment whose reward is a Gaussian in time. Any baseline that does not depend on
the current action leaves the gradient estimate unbiased (Williams 1992; Greensmith, Bartlett
and Baxter 2004); a phase baseline removes the reward's deterministic time structure, which
otherwise dominates ``r - b``. ``n_baselines = 1`` is appendix B exactly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import positive

__all__ = [
    "GPOMDP",
    "baseline_update",
    "log_likelihood_grad",
    "parameter_step",
    "policy_mean_std",
    "trace_update",
]

FloatArray = NDArray[np.float64]


def _sigmoid(x: FloatArray) -> FloatArray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # overflow-free logistic


def policy_mean_std(
    W: FloatArray, s: FloatArray, sigma_scale: float = 1.0
) -> tuple[FloatArray, FloatArray]:
    """Mean and standard deviation of the policy of eq. (20).

    Parameters
    ----------
    W : ndarray, shape (n_actions, n_state + 1)
        Weights; the last column is the spread parameter.
    s : ndarray, shape (n_state,)
        State.
    sigma_scale : float
        ``c``: sigma = c * sigmoid(w_spread) (the seed's c = 1, in the action's unit).

    Returns
    -------
    mu, sigma : ndarray, shape (n_actions,)
    """
    return W[:, :-1] @ s, sigma_scale * _sigmoid(W[:, -1])


def log_likelihood_grad(
    W: FloatArray, s: FloatArray, a: FloatArray, sigma_scale: float = 1.0
) -> FloatArray:
    """Eligibility ``e = d ln pi(a | s, W) / dW`` of the Gaussian policy, shape of ``W``.

    ``d/dw_ij = (a_i - mu_i) s_j / sigma_i^2`` and, for the spread column,
    ``d/dw_i,n = ((a_i - mu_i)^2 / sigma_i^2 - 1) (1 - sigmoid(w_i,n))``
    (``d sigma / d w = sigma (1 - sigmoid(w))``).
    """
    mu, sigma = policy_mean_std(W, s, sigma_scale)
    z = (a - mu) / sigma
    e = np.empty_like(W)
    e[:, :-1] = np.outer(z / sigma, s)
    e[:, -1] = (z * z - 1.0) * (1.0 - _sigmoid(W[:, -1]))
    return e


def trace_update(D: FloatArray, e: FloatArray, beta: float) -> FloatArray:
    """Eligibility trace ``D <- e + beta D`` (a new array)."""
    return e + beta * D


def baseline_update(b: float, r: float, t: int) -> float:
    """Running mean of the rewards: ``b(t) = b(t-1) + (r_t - b(t-1)) / t`` (``t >= 1``)."""
    return b + (r - b) / t


def parameter_step(W: FloatArray, D: FloatArray, r: float, b: float, alpha: float) -> FloatArray:
    """GPOMDP ascent step ``W + alpha (r - b) D`` (a new array)."""
    return W + alpha * (r - b) * D


class GPOMDP:
    """On-line GARB / GPOMDP learner of a linear-Gaussian policy (thin class on the functions).

    Parameters
    ----------
    n_state, n_actions : int
        Dimensions of ``s`` and ``a`` (seed section 4.3: 8 EMG channels, 3 force axes).
    alpha_p : float
        Step size, > 0 (seed: 1e-6 on the real robot; the study sets its own, documented).
    beta : float
        Trace discount, ``0 <= beta < 1`` (seed: 0.99).
    sigma_scale : float, default 1
        ``c`` in ``sigma = c sigmoid(w_spread)`` (seed: 1 N).
    sigma0 : float, optional
        Initial spread, ``0 < sigma0 < sigma_scale``; default ``sigma_scale / 2`` (w = 0).
    W0 : array_like, shape (n_actions, n_state + 1), optional
        Initial weights (overrides the spread of ``sigma0``); default zero mean.
    n_baselines : int, default 1
        Number of phase baselines (module docstring); 1 = appendix B's single running mean.
    seed : int or Generator, optional
        Exploration noise.
    """

    def __init__(
        self,
        n_state: int,
        n_actions: int,
        *,
        alpha_p: float,
        beta: float = 0.99,
        sigma_scale: float = 1.0,
        sigma0: float | None = None,
        W0: ArrayLike | None = None,
        n_baselines: int = 1,
        seed: int | np.random.Generator | None = None,
    ) -> None:
        if isinstance(n_baselines, bool) or int(n_baselines) != n_baselines or n_baselines < 1:
            raise ValueError(f"n_baselines must be an integer >= 1, got {n_baselines!r}")
        self.n_baselines = int(n_baselines)
        for name, v in (("n_state", n_state), ("n_actions", n_actions)):
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        self.n_state, self.n_actions = int(n_state), int(n_actions)
        self.alpha_p = positive(
            alpha_p, "alpha_p", hint="the policy-gradient step must be positive (seed: 1e-6)"
        )
        b = float(beta)
        if not np.isfinite(b) or not 0.0 <= b < 1.0:
            raise ValueError(f"beta must be in [0, 1) (seed: 0.99), got {beta!r}")
        self.beta = b
        self.sigma_scale = positive(sigma_scale, "sigma_scale", hint="it is sigma's maximum")
        shape = (self.n_actions, self.n_state + 1)
        if W0 is not None:
            W = np.array(W0, dtype=np.float64)
            if W.shape != shape or not np.all(np.isfinite(W)):
                raise ValueError(f"W0 must be finite with shape {shape}, got {W.shape}")
        else:
            W = np.zeros(shape)
            if sigma0 is not None:
                s0 = positive(sigma0, "sigma0", hint="it is the initial exploration spread")
                if s0 >= self.sigma_scale:
                    raise ValueError(f"sigma0 must be < sigma_scale = {self.sigma_scale}")
                p = s0 / self.sigma_scale
                W[:, -1] = np.log(p / (1.0 - p))
        self.W = W
        self._W0 = W.copy()
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.reset()

    def reset(self, weights: bool = True) -> None:
        """Clear the trace, the baseline and the step counter (and the weights if asked)."""
        if weights:
            self.W = self._W0.copy()
        self.D = np.zeros_like(self.W)
        self.baselines = np.zeros(self.n_baselines)
        self.counts = np.zeros(self.n_baselines, dtype=np.int64)
        self.t = 0
        self._s: FloatArray | None = None
        self._a: FloatArray | None = None

    def act(self, s: ArrayLike) -> FloatArray:
        """Sample ``a ~ pi(. | s)`` (n_actions,) and remember ``(s, a)`` for :meth:`update`."""
        ss = np.asarray(s, dtype=np.float64).reshape(-1)
        if ss.shape != (self.n_state,) or not np.all(np.isfinite(ss)):
            raise ValueError(f"s must be {self.n_state} finite values, got shape {ss.shape}")
        mu, sigma = policy_mean_std(self.W, ss, self.sigma_scale)
        a = mu + sigma * self.rng.standard_normal(self.n_actions)
        self._s, self._a = ss, a
        return a

    def update(self, r: float, phase: int = 0) -> None:
        """Apply appendix B's step (3) with the reward ``r`` of the last action.

        ``phase`` selects the baseline (``0 <= phase < n_baselines``; always 0 for one).
        """
        if self._s is None or self._a is None:
            raise ValueError("call act() before update()")
        rr = float(r)
        if not np.isfinite(rr):
            raise ValueError(f"reward must be finite, got {r!r}")
        if not 0 <= int(phase) < self.n_baselines:
            raise ValueError(f"phase must be in [0, {self.n_baselines}), got {phase!r}")
        j = int(phase)
        e = log_likelihood_grad(self.W, self._s, self._a, self.sigma_scale)
        self.D = trace_update(self.D, e, self.beta)
        self.t += 1
        self.counts[j] += 1
        self.baselines[j] = baseline_update(self.baselines[j], rr, int(self.counts[j]))
        self.W = parameter_step(self.W, self.D, rr, float(self.baselines[j]), self.alpha_p)

    @property
    def b(self) -> float:
        """The baseline of phase 0 (appendix B's ``b(t)`` when ``n_baselines = 1``)."""
        return float(self.baselines[0])

    @property
    def mean_weights(self) -> FloatArray:
        """``w_ij`` (n_actions, n_state), copy."""
        return self.W[:, :-1].copy()

    @property
    def sigma(self) -> FloatArray:
        """Current spreads (n_actions,)."""
        return self.sigma_scale * _sigmoid(self.W[:, -1])
