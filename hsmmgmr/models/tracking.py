"""The tracking reproduction: an HSMM's predicted state sequence followed by a receding-horizon
linear quadratic tracker (docs/method.md §4, "Tracking reproduction"), one control tick at a time.

Each tick, :class:`OnlineTracker` steps the model's filter on the measured position (the same
:class:`hsmmgmr.models.online.HSMMFilter` as the GMR reproduction), predicts the occupancy
``h_{t+tau|t}`` for tau = 1..H (:meth:`HSMMFilter.predict`), turns it into a reference
``mu_tau`` and precision ``Q_tau`` over ``[position, velocity]`` (moment matching,
:func:`hsmmgmr.models.lqt.mixture_reference`), plans the accelerations of a double integrator
from the current state over H steps (:func:`hsmmgmr.models.lqt.lqt_riccati`) and applies the
first one. The reference is an attractor: whatever pushed the position off, the plan leads back
to the states' means, at the precision the demonstrations had there.

The rule for the horizon and the control cost when they are not given (:func:`default_horizon`,
:func:`default_control_cost`) reads the model only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from hsmmgmr.models import _ffi
from hsmmgmr.models.lqt import double_integrator, lqt_riccati, mixture_reference
from hsmmgmr.models.online import HSMMFilter, _finite_input

if TYPE_CHECKING:
    from hsmmgmr.models.hsmm import HSMM

__all__ = [
    "OnlineTracker",
    "default_control_cost",
    "default_evidence_weight",
    "default_horizon",
    "expected_durations",
    "integrated_autocorrelation_time",
]


def expected_durations(model: HSMM) -> np.ndarray:
    """(K,) each state's expected duration [samples] under its duration pmf on 1..d_max (the
    Gaussian's mean parameter is not one: a state the demonstrations hardly use can have a
    negative mean, whose pmf puts its mass at d = 1)."""
    pmf = model.duration_pmf()  # (d_max, K)
    return np.arange(1, pmf.shape[0] + 1) @ pmf


def default_horizon(model: HSMM) -> int:
    """H [samples]: the mean of the states' expected durations (:func:`expected_durations`;
    rounded, at least 2), so the plan sees the end of the current state and the start of the
    next. On 2Dletters the closed loop hardly depends on it between 0.6x and 2.5x this
    (docs/models.md)."""
    return max(2, int(round(float(np.mean(expected_durations(model))))))


def default_control_cost(
    model: HSMM, vel_dims: np.ndarray, dt: float
) -> np.ndarray:
    """R (d, d) = ``dt^2 Sigma_v^-1``, ``Sigma_v`` the states' velocity covariances averaged
    with the states' expected durations as weights.

    The rule: an acceleration that changes the velocity within one step by the spread the
    demonstrations' velocities have inside a state costs as much as a tracking error of one
    standard deviation. Both terms are then squared Mahalanobis distances in the model's own
    units (no unit or task enters), and the tracker follows the reference as closely as the
    demonstrations agree with each other."""
    p = model.params_
    Svv = np.asarray(p.covs)[:, vel_dims][:, :, vel_dims]
    w = expected_durations(model)
    S = np.einsum("k,kij->ij", w / w.sum(), Svv)
    R = dt * dt * np.linalg.inv(S)
    return 0.5 * (R + R.T)


def integrated_autocorrelation_time(segments: Sequence[np.ndarray]) -> float:
    """tau_int [samples] of standardised residuals pooled over segments (Geyer 1992's initial
    positive sequence estimator).

    ``rho_k`` is the lag-k autocorrelation pooled over every within-segment pair (each
    segment's residuals are taken as they are, not re-centred: a demonstration's persistent
    offset from a state's mean is exactly the correlation being measured);
    ``tau_int = -1 + 2 sum_{m<=M} (rho_2m + rho_2m+1)`` up to the last ``M`` whose pair sum is
    positive. For an AR(1) sequence of coefficient phi it tends to ``(1 + phi) / (1 - phi)``.

    Parameters
    ----------
    segments : (n_s, d) arrays of residuals (at least one with two or more rows).

    Returns
    -------
    tau_int >= 1 when the residuals are positively correlated; 1 for independent ones.
    """
    segs = [np.asarray(r, dtype=np.float64) for r in segments]
    segs = [r.reshape(len(r), -1) for r in segs if len(r) > 0]
    if not segs or max(len(r) for r in segs) < 2:
        raise ValueError("segments: need at least one segment with two or more samples")
    n_max = max(len(r) for r in segs)
    num = np.zeros(n_max)
    cnt = np.zeros(n_max)
    for r in segs:
        n = len(r)
        # all lags of one segment at once: sum_t r_t . r_{t+k}, summed over the dims
        full = sum(np.correlate(r[:, j], r[:, j], mode="full")[n - 1 :] for j in range(r.shape[1]))
        num[:n] += full
        cnt[:n] += (n - np.arange(n)) * r.shape[1]
    if not num[0] > 0:
        raise ValueError("segments: the residuals are all zero (no variance to correlate)")
    rho = (num / np.maximum(cnt, 1.0)) / (num[0] / cnt[0])
    tau = -1.0
    for m in range((n_max + 1) // 2):
        k = 2 * m
        pair = rho[k] + (rho[k + 1] if k + 1 < n_max else 0.0)
        if pair <= 0.0:
            break
        tau += 2.0 * pair
    return float(tau)


def default_evidence_weight(
    model: HSMM, sequences: Sequence[np.ndarray], pos_dims: np.ndarray
) -> float:
    """beta in (0, 1]: the weight of the position evidence in the tracker's filter, ``1 /
    tau_int`` of the training sequences' whitened position residuals inside their decoded
    segments (:func:`integrated_autocorrelation_time`), capped at 1.

    Why: the HSMM's emission model takes the samples inside a segment as independent, so its
    filter counts the same information once per sample. A demonstration stays offset from a
    state's mean for the whole segment (on the studies' skills the residuals' lag-40
    correlation is about 0.5), and at 100 Hz the position evidence then outweighs the duration
    model by two orders of magnitude: in closed loop the plan follows the belief, the arm
    follows the plan, and the belief stays in a state until d_max (docs/models.md, "The
    evidence weight"). Raising each emission density to ``1 / tau_int`` is the composite
    likelihood's effective-sample-size correction: the evidence of ``tau_int`` correlated
    samples counts as much as one independent one.

    Parameters
    ----------
    model : the fitted HSMM. sequences : its training sequences, (T_m, D) arrays.
    pos_dims : the columns the filter reads.
    """
    p = model.params_
    dims = np.asarray(pos_dims)
    res = []
    for x in sequences:
        x = np.asarray(x, dtype=np.float64)
        seg = model.decode(x, dims)
        for s, a, n in zip(seg.states, seg.starts, seg.durations, strict=True):
            L = np.linalg.cholesky(p.covs[s][np.ix_(dims, dims)])
            res.append(np.linalg.solve(L, (x[a : a + n][:, dims] - p.means[s, dims]).T).T)
    try:
        tau = integrated_autocorrelation_time(res)
    except ValueError as exc:
        raise ValueError(
            f"sequences: cannot measure the evidence weight ({exc}); every decoded segment "
            "has fewer than 2 samples or no spread: train on longer demonstrations, or pass "
            "evidence_weight explicitly"
        ) from None
    return float(min(1.0, 1.0 / tau))


class OnlineTracker:
    """Receding-horizon LQT of an HSMM's predicted state sequence, one tick per sample.

    Built by :meth:`hsmmgmr.models.HSMM.online_tracker`, for a model trained on ``[position,
    velocity]`` columns.

    Parameters
    ----------
    model : fitted :class:`hsmmgmr.models.HSMM`.
    pos_dims, vel_dims : (d,) validated, disjoint column indices of the positions and their
        velocities (same order).
    dt : the model's sample step [s] (durations are counted in samples of ``dt``).
    horizon : H [samples]; None -> :func:`default_horizon`.
    control_cost : (d, d) R, or a scalar r (R = r I) [(unit / s^2)^-2]; None ->
        :func:`default_control_cost`.
    position_offsets : optional (K, d) added to the states' position means in the reference
        (the skill's lead of the commanded reference over the measured angles, per state).
    final_state : the state the demonstrations end in, or None: the prediction does not follow
        its transitions (learned from no data, :meth:`HSMMFilter.predict`), and once the
        filter's most likely state has become it (after another state was) the plan stays on
        its Gaussian (``reached_final_``), instead of wandering into the states its row points
        to.
    evidence_weight : beta in [0, 1], the power of the emission densities in the filter's step
        (1: the filter as it is; 0: the duration model alone; the skills use
        :func:`default_evidence_weight`).

    Attributes
    ----------
    filter : the :class:`HSMMFilter` on ``pos_dims`` (its ``recursion.backend`` says which
        kernel runs).
    horizon : H. control_cost : (d, d) R. evidence_weight : beta. A, B : the double
    integrator of step ``dt``.
    compiled : whether the Riccati recursion runs compiled (the model's backend is the
        compiled kernel) or as :func:`hsmmgmr.models.lqt.lqt_riccati`.
    h_ : (K,) filtered state of the last step; occupancy_ : (H, K) its prediction;
    reached_final_ : whether the filter's most likely state has been ``final_state``;
    reference_ : (H, 2d) the planned reference ``mu_tau`` (rows past the end of the last
    possible segment repeat the last one with mass); u_ : (d,) the applied acceleration.
    """

    def __init__(
        self,
        model: HSMM,
        pos_dims: np.ndarray,
        vel_dims: np.ndarray,
        dt: float,
        horizon: int | None = None,
        control_cost: ArrayLike | float | None = None,
        position_offsets: ArrayLike | None = None,
        final_state: int | None = None,
        evidence_weight: float = 1.0,
    ) -> None:
        pos_dims = np.asarray(pos_dims)
        vel_dims = np.asarray(vel_dims)
        d = pos_dims.size
        if vel_dims.size != d:
            raise ValueError(
                f"vel_dims: {vel_dims.size} columns for {d} position columns (pos_dims); give "
                "one velocity column per position, in the same order"
            )
        if np.intersect1d(pos_dims, vel_dims).size:
            raise ValueError("pos_dims and vel_dims must be disjoint")
        dt = float(dt) if isinstance(dt, int | float | np.floating | np.integer) else dt
        if not isinstance(dt, float) or not (np.isfinite(dt) and dt > 0):
            raise ValueError(
                f"dt must be the model's sample step, a finite number > 0 s; got {dt!r}"
            )
        if horizon is None:
            horizon = default_horizon(model)
        if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
            raise ValueError(f"horizon must be a positive number of samples, got {horizon!r}")
        if control_cost is None:
            R = default_control_cost(model, vel_dims, dt)
        else:
            R = np.asarray(control_cost, dtype=np.float64)
            if R.ndim == 0:
                R = float(R) * np.eye(d)
            if R.shape != (d, d) or not np.all(np.isfinite(R)):
                raise ValueError(
                    f"control_cost must be a finite scalar or ({d}, {d}) matrix, got shape "
                    f"{R.shape}"
                )
            R = 0.5 * (R + R.T)
            if np.linalg.eigvalsh(R).min() <= 0:
                raise ValueError("control_cost must be positive definite")
        self.filter = HSMMFilter(model, pos_dims)
        K = self.filter.n_states
        both = np.concatenate([pos_dims, vel_dims])
        p = model.params_
        self._means = np.ascontiguousarray(p.means[:, both])
        self._covs = np.ascontiguousarray(p.covs[:, both][:, :, both])
        self._offsets = np.zeros((K, 2 * d))
        if position_offsets is not None:
            off = np.asarray(position_offsets, dtype=np.float64)
            if off.shape != (K, d) or not np.all(np.isfinite(off)):
                raise ValueError(
                    f"position_offsets must be finite ({K}, {d}) values, got shape {off.shape}"
                )
            self._offsets[:, :d] = off
        if final_state is not None and not (
            isinstance(final_state, int | np.integer)
            and not isinstance(final_state, bool)
            and 0 <= final_state < K
        ):
            raise ValueError(
                f"final_state must be a state index in 0..{K - 1} or None, got {final_state!r}"
            )
        self.final_state = None if final_state is None else int(final_state)
        if isinstance(evidence_weight, bool) or not isinstance(
            evidence_weight, int | float | np.floating | np.integer
        ) or not 0.0 <= float(evidence_weight) <= 1.0:
            raise ValueError(
                f"evidence_weight must be a number in [0, 1] (1: the plain filter), got "
                f"{evidence_weight!r}"
            )
        self.evidence_weight = float(evidence_weight)
        self.n_pos = d
        self.dt = dt
        self.horizon = int(horizon)
        self.control_cost = R
        self.A, self.B = double_integrator(d, dt)
        # the Riccati recursion compiled (lqt_first of csrc/hsmm_kernel.cc) on the compiled
        # backend; numpy's lqt_riccati is the reference and the JAX backend's path
        self.compiled = self.filter.recursion.backend == "ffi"
        self.reset()

    def reset(self) -> None:
        """Start a new sequence (the filter, and the tracker's own velocity, which starts at 0)."""
        self.filter.reset()
        self._v = np.zeros(self.n_pos)
        self.h_ = None
        self.reached_final_ = False
        self._left_start = False
        self.occupancy_ = None
        self.reference_ = None
        self.u_ = None

    def _vector(self, v: ArrayLike, name: str) -> np.ndarray:
        v = np.asarray(v, dtype=np.float64).reshape(-1)
        if v.size != self.n_pos:
            raise ValueError(f"{name}: has {v.size} values; expected {self.n_pos}")
        try:
            return _finite_input(v)
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None

    def step(
        self, x: ArrayLike, v: ArrayLike | None = None, start: ArrayLike | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Filter the measured position, re-plan, and return the plan one ``dt`` ahead.

        Parameters
        ----------
        x : (d,) measured position (or a (D,) full row of the model's columns).
        v : (d,) measured velocity the plan starts from; None -> the tracker's own (the
            velocity it returned last, 0 after :meth:`reset`).
        start : optional (2d,) ``[position, velocity]`` to plan from instead of ``(x, v)``
            (the skill plans its commanded reference from the reference itself; the filter
            still reads the measured ``x``).

        Returns
        -------
        x_next, v_next : (d,) the planned position and velocity at the next sample.

        Raises
        ------
        ValueError
            For a wrong size or a non-finite value (named); :class:`FilterLostError` when no
            state can explain the measured sequence (call :meth:`reset`).
        """
        x = self.filter.inputs(x)
        if start is not None:
            s = np.asarray(start, dtype=np.float64).reshape(-1)
            if s.size != 2 * self.n_pos:
                raise ValueError(f"start: has {s.size} values; expected {2 * self.n_pos}")
            xi0 = _finite_named(s, "start")
        else:
            vv = self._v if v is None else self._vector(v, "v")
            xi0 = np.concatenate([x, vv])
        lb = self.filter.log_emissions(x)
        # beta = 1 multiplies by 1.0 exactly: the plain filter's step
        self.h_ = self.filter.advance(self.evidence_weight * lb)
        f = self.final_state
        if f is not None:
            # reached when f becomes the most likely state after another one was: a start in
            # f (start and end postures alike, letter O) is not the end
            top = int(np.argmax(self.h_))
            self.reached_final_ |= top == f and self._left_start
            self._left_start |= top != f
        if self.reached_final_:
            # the demonstrations end in f: after the belief has reached it the plan stays on
            # its Gaussian (whose x-v coupling brings the arm to rest where they did) however
            # the filter's belief decays once f's duration runs out
            occ = np.zeros((self.horizon, self.filter.n_states))
            occ[:, f] = 1.0
        else:
            occ = self.filter.predict(self.horizon, final_state=f)
        # The model describes nothing after the end of its last possible segment (rows
        # without mass): the plan holds the last reference it has there (the current belief
        # when not even the next sample has one), so the attractor stays.
        has = occ.sum(axis=1) > 0.0
        if not has.all():
            n_ok = int(np.argmin(has))
            occ[n_ok:] = occ[n_ok - 1] if n_ok > 0 else self.h_
        mu, cov = mixture_reference(occ, self._means, self._covs, self._offsets)
        if self.compiled:
            kern = _ffi.kernel()
            Q = np.empty_like(cov)
            kern.spd_inverse(cov, Q)
            u0 = np.empty(self.n_pos)
            kern.lqt_first(self.A, self.B, mu, Q, self.control_cost, xi0, u0)
        else:
            Q = np.linalg.inv(cov)
            Q = 0.5 * (Q + np.swapaxes(Q, 1, 2))
            u0, _, _ = lqt_riccati(self.A, self.B, mu, Q, self.control_cost, xi0)
        xi1 = self.A @ xi0 + self.B @ u0
        d = self.n_pos
        self.occupancy_, self.reference_, self.u_ = occ, mu, u0
        self._v = xi1[d:].copy()
        return xi1[:d].copy(), xi1[d:].copy()


def _finite_named(a: np.ndarray, name: str) -> np.ndarray:
    try:
        return _finite_input(a)
    except ValueError as exc:
        raise ValueError(f"{name}: {exc}") from None
