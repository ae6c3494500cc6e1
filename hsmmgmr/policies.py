"""Reproduction policies for the conditions of the paper's study (section III).

A policy is a callable ``policy(q, dq, t) -> (q_cmd, dq_cmd, k)`` taking the *measured* joint
angles ``q`` (J,) [rad], velocities ``dq`` (J,) [rad/s] and the time ``t`` [s] since the start
of the reproduction, and returning the impedance controller's reference angles, reference
velocities and diagonal joint stiffness (J,) [Nm/rad] (docs/method.md section 5). It is what
:func:`hsmmgmr.robots.rollout.rollout` calls every control tick.

Every policy here shares the motion part of the method: model 1 (HSMM on ``[q, dq]``) is
filtered online on the measured ``q`` and GMR gives ``dq*``; the reference ``q_cmd`` is the
integral of ``dq*`` from the measured start pose (explicit Euler over the actual elapsed time).
The conditions differ only in where the stiffness comes from:

=========  ===========================================================================
condition  stiffness
=========  ===========================================================================
1          constant (no regulation): :class:`ConstantStiffness` (the study calls this
           ``const``; its condition 1 replays the measured demonstrated path under stiff
           position control without an HSMM, ``experiments/conditions.py``)
2a         time-driven DMP fitted to the demonstrated stiffness: :func:`fit_dmp_stiffness`
2b         time-driven GMM/GMR on ``[t, k]``: :func:`fit_gmm_stiffness`
3, 4       model 2 (HSMM on ``[q, k]``) filtered on the measured ``q``: :class:`HSMMStiffness`
high       constant, high (the preset's maximum): :class:`ConstantStiffness`
=========  ===========================================================================

Durations of the HSMMs are in samples of ``skill.dt_``; the filters therefore step once per
``dt_`` of elapsed time (if the policy is called more often, the last output is held; if less
often, the filter is stepped several times with the latest measurement).

The reference's lead over the measured angles is bounded (anti-windup, on by default); the
speed limit and the joint-range bound are opt-in safety nets, off by default and counted when
they act (:meth:`ImpedancePolicy.guards`).

All stiffness outputs are clipped per joint to ``[k_lo, k_hi]`` (by default the demonstrated
range ``skill.k_min_ .. skill.k_max_``): regression can extrapolate outside it, and a negative
stiffness would make the controller unstable. The clip is applied to every condition alike.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hsmmgmr.models import FilterLostError, OnlineRegressorGroup
from hsmmgmr.reproduction import make_policy, reproduce_kinematic  # re-exported
from hsmmgmr.stiffness_sources import (  # re-exported: the conditions' sources live there
    ConstantStiffness,
    TimeProfileStiffness,
    fit_dmp_stiffness,
    fit_gmm_stiffness,
    time_normalised_stiffness,
)

__all__ = [
    "OnlineGMR",
    "OnlineGMRGroup",
    "ConstantStiffness",
    "TimeProfileStiffness",
    "HSMMStiffness",
    "ImpedancePolicy",
    "fit_dmp_stiffness",
    "fit_gmm_stiffness",
    "time_normalised_stiffness",
    "make_policy",
    "reproduce_kinematic",
    "CONDITIONS",
]

CONDITIONS = ("1", "2a", "2b", "3", "4", "high")


def _all_finite(a: np.ndarray) -> bool:
    """``np.all(np.isfinite(a))`` at a third of its cost per control tick: a sum is finite only
    if every term is (NaN and inf propagate); a sum of finite values that overflows falls
    through to the exact test."""
    return math.isfinite(np.add.reduce(a, axis=None)) or bool(np.all(np.isfinite(a)))


class OnlineGMRGroup:
    """Several HSMM-GMR regressors on the same measured input, one
    :class:`hsmmgmr.models.OnlineRegressorGroup` tick per control tick.

    This is the runtime path of the method: the motion model (``dq*``) and the stiffness model
    (``k*``) are filtered on the same measured ``q`` in one stacked step (what
    ``benchmarks/hsmm.py`` times as the control tick).

    Parameters
    ----------
    regressors : :class:`hsmmgmr.models.OnlineRegressor` s (``model.online_regressor(...)``)
        sharing the input dims.

    ``step(x)`` returns a list of outputs, one (Dout,) array per regressor. When the measured
    sequence cannot be explained by a model any more (the group raises: the pose is far from
    every demonstration), the group is reset so that the next tick starts a fresh belief from
    the current pose, ``n_lost_`` is incremented and this tick returns NaN outputs; the caller
    (:class:`ImpedancePolicy`) then holds the reference and the last stiffness.
    """

    def __init__(self, regressors) -> None:
        self.regressors = list(regressors)
        self.group = OnlineRegressorGroup(self.regressors)
        self._n_out = [r.factors.mu_y.shape[1] for r in self.regressors]
        self.n_lost_ = 0
        self.reset()

    def reset(self) -> None:
        self.group.reset()
        self.h_ = None

    def step(self, x: np.ndarray) -> list:
        x = np.asarray(x, dtype=np.float64)
        try:
            out = self.group.step(x)
        except FilterLostError:
            self.reset()
            self.n_lost_ += 1
            return [np.full(n, np.nan) for n in self._n_out]
        self.h_ = self.group.h_
        return [np.asarray(y, dtype=np.float64) for y in out]


class OnlineGMR(OnlineGMRGroup):
    """Online HSMM forward variable on input dims + GMR to output dims, one step per tick:
    :class:`OnlineGMRGroup` of the one regressor ``model.online_regressor(in_dims, out_dims)``.

    Parameters
    ----------
    model : fitted :class:`hsmmgmr.models.HSMM`.
    in_dims, out_dims : column indices of the model's data.

    ``step(x)`` returns ``y*`` (Dout,) (NaN when the filter lost the sequence, see
    :class:`OnlineGMRGroup`).
    """

    def __init__(self, model, in_dims: Sequence[int], out_dims: Sequence[int]) -> None:
        self.model = model
        self.in_dims = list(in_dims)
        self.out_dims = list(out_dims)
        super().__init__([model.online_regressor(self.in_dims, self.out_dims)])

    def step(self, x: np.ndarray) -> np.ndarray:  # type: ignore[override]
        return super().step(x)[0]


class HSMMStiffness:
    """Stiffness from model 2 (HSMM on ``[q, k]``) driven by the measured ``q`` (the method).

    ``regressor`` is the model's online regressor; :class:`ImpedancePolicy` steps it together
    with the motion model in one :class:`OnlineGMRGroup` tick (``step`` is then not called).
    """

    def __init__(self, skill) -> None:
        self.skill = skill
        self.regressor = skill.stiffness_model_.online_regressor(skill.q_dims, skill.out_dims)
        self._tick = OnlineGMRGroup([self.regressor])

    def reset(self) -> None:
        self._tick.reset()

    def step(self, q: np.ndarray, t: float) -> np.ndarray:
        return self._tick.step(np.asarray(q, dtype=np.float64))[0]


class ImpedancePolicy:
    """``policy(q, dq, t) -> (q_cmd, dq_cmd, k)``: HSMM motion + a stiffness source.

    Parameters
    ----------
    skill : fitted :class:`hsmmgmr.skill.Skill` (its motion model gives ``dq*``).
    stiffness : a source with ``reset()`` and ``step(q, t) -> k (J,)``.
    k_lo, k_hi : (J,) clip range of the stiffness [Nm/rad]; None -> the skill's demonstrated
        range.
    horizon : optional time [s] after which the motion is over: the reference stops
        (``dq_cmd = 0``, ``q_cmd`` held) and the last stiffness is kept. None: never.
    stop_at_end : also end the motion (as for ``horizon``) when the motion model's forward
        variable, having reached the state the demonstrations end in (``skill.final_state_``),
        leaves it again: the models describe nothing after the end of the demonstrations, and
        the forward variable would otherwise wander into earlier states and replay pieces of
        the motion.
    windup_margin : anti-windup of the reference [rad]: the lead ``q_cmd - q`` is kept per
        joint inside ``h_t @ skill.lead_range_per_state_`` widened by this margin: the signed
        range of the demonstrated command's lead over the measured angles in the states the
        motion model believes it is in (pressing states lead by ``K^-1 J^T f`` towards the
        object, free-motion states hardly at all, a state that releases a push brings the lead
        back to 0 but not past it). While the arm is
        blocked (pressing on a stop, held by a person) the integral of ``dq*`` would otherwise
        keep running ahead of the arm and the release becomes an impact. None: no bound.
        Calls in which the bound acted are counted in ``n_windup_``. This is part of the
        paper's method (``"auto"``: 0.05 rad for ``"gmr"``, None for ``"lqt"``), not a safety
        net.
    reproduction : ``"gmr"`` (the paper's eq. 20: the GMR velocity integrated) or ``"lqt"``
        (the motion model's predicted state sequence tracked by a receding-horizon LQT,
        :meth:`hsmmgmr.skill.Skill.motion_tracker`, re-planned every ``dt_`` from the
        reference's own state, the filter on the measured ``q``; it needs no bound, so
        ``windup_margin``, ``speed_limit`` and ``joint_margin`` must be None). None: the
        skill's ``reproduction``.
    speed_limit : OPT-IN SAFETY NET, off by default: clip ``dq_cmd`` per joint to
        ``speed_limit`` times the largest demonstrated speed (``skill.dq_max_``). GMR is linear
        in ``q`` inside each state, and a state whose gain ``Sigma_dq,q Sigma_qq^-1`` has an
        unstable direction makes the reference run away while the state lasts; with the
        skill's data-derived variance floor (``Skill(var_floor="auto")``) this no longer
        happens on the study's tasks (docs/experiments.md). Clipped ticks are counted in
        ``n_clipped_`` and reported by the study and the CLI.
    joint_margin : OPT-IN SAFETY NET, off by default: keep ``q_cmd`` inside the demonstrated
        joint range (``skill.q_lo_`` .. ``skill.q_hi_``) widened by this margin [rad] (a joint at
        the bound gets ``dq_cmd = 0``). Calls with a bounded joint are counted in
        ``n_bounded_``.

    Attributes
    ----------
    trace_ : dict of lists ``t``, ``q``, ``q_cmd``, ``dq_cmd``, ``k``, one entry per filter
        step (for plots and tests).
    n_invalid_ : int, filter steps whose output was not finite (the reference was stopped).
    ended_at_ : time [s] at which the motion ended by ``stop_at_end``, or None.
    n_clipped_ : int, filter steps whose velocity was clipped by ``speed_limit``.
    n_bounded_ : int, calls in which ``q_cmd`` was held at the ``joint_margin`` bound.
    n_windup_ : int, calls in which the anti-windup bound moved ``q_cmd``.
    n_lost_ : int, ticks at which the models could not explain the measured angles (the
        filters were reset; see :class:`OnlineGMRGroup`).
    """

    def __init__(
        self,
        skill,
        stiffness,
        k_lo: np.ndarray | None = None,
        k_hi: np.ndarray | None = None,
        horizon: float | None = None,
        stop_at_end: bool = True,
        speed_limit: float | None = None,
        joint_margin: float | None = None,
        windup_margin: float | None | str = "auto",
        reproduction: str | None = None,
    ) -> None:
        skill.check_fitted()
        self.skill = skill
        self.reproduction = (
            getattr(skill, "reproduction", "gmr") if reproduction is None else reproduction
        )
        if self.reproduction not in ("gmr", "lqt"):
            raise ValueError(
                f"reproduction must be 'gmr' or 'lqt' (or None: the skill's), got "
                f"{self.reproduction!r}"
            )
        if windup_margin == "auto":
            windup_margin = 0.05 if self.reproduction == "gmr" else None
        if self.reproduction == "lqt":
            given = {
                "windup_margin": windup_margin,
                "speed_limit": speed_limit,
                "joint_margin": joint_margin,
            }
            bad = [k for k, v in given.items() if v is not None]
            if bad:
                raise ValueError(
                    f"{', '.join(bad)}: bounds of the 'gmr' reproduction; the 'lqt' tracker "
                    "runs without any (leave them None, or use reproduction='gmr')"
                )
        self.stiffness = stiffness
        self.k_lo = np.asarray(skill.k_min_ if k_lo is None else k_lo, dtype=np.float64)
        self.k_hi = np.asarray(skill.k_max_ if k_hi is None else k_hi, dtype=np.float64)
        if np.any(self.k_hi < self.k_lo):
            raise ValueError("k_hi must be >= k_lo for every joint")
        self.horizon = horizon
        self.stop_at_end = stop_at_end
        dq_max = getattr(skill, "dq_max_", None)
        self._dq_lim = None if speed_limit is None or dq_max is None else speed_limit * dq_max
        lo, hi = getattr(skill, "q_lo_", None), getattr(skill, "q_hi_", None)
        self._q_box = (
            None if joint_margin is None or lo is None else (lo - joint_margin, hi + joint_margin)
        )
        if windup_margin is None:
            self._e_max = None
        else:
            if not (np.isfinite(windup_margin) and windup_margin >= 0):
                raise ValueError(f"windup_margin must be None or >= 0 rad, got {windup_margin!r}")
            J = skill.n_joints_
            self._lead_lo, self._lead_hi = (
                np.asarray(r, dtype=float) for r in skill.lead_range_per_state_
            )
            self._margin = float(windup_margin)
            self._e_max = (np.full(J, -self._margin), np.full(J, self._margin))
        self._final = getattr(skill, "final_state_", None) if stop_at_end else None
        stiff = getattr(stiffness, "regressor", None)
        if self.reproduction == "lqt":
            # the tracker is the motion's tick object; the stiffness source steps on its own
            self._tracker = skill.motion_tracker()
            self._grouped = False
            self._tick = None
        else:
            motion = skill.motion_regressor()
            # One tick object for the runtime path: the motion model and (for the method) the
            # stiffness model are filtered in the same stacked OnlineRegressorGroup step.
            self._tracker = None
            self._grouped = stiff is not None
            self._tick = OnlineGMRGroup([motion, stiff] if self._grouped else [motion])
        self.reset()

    def reset(self) -> None:
        """Forget all state: the next call starts a new reproduction."""
        if self._tick is not None:
            self._tick.reset()
        self.stiffness.reset()
        if self._e_max is not None:
            J = self.skill.n_joints_
            self._e_max = (np.full(J, -self._margin), np.full(J, self._margin))
        self._t_last = None
        self._next_step = None
        self._q_cmd = None
        self._dq_cmd = None
        self._k = None
        self.n_invalid_ = 0
        self.n_clipped_ = 0
        self.n_bounded_ = 0
        self.n_windup_ = 0
        self._reached_end = False
        self.ended_at_ = None
        self.trace_ = {"t": [], "q": [], "q_cmd": [], "dq_cmd": [], "k": []}
        if self._tracker is not None:
            self._tracker.reset()
            self._n_lost_lqt = 0
            self._u = None

    #: Most filter steps one call may catch up (:meth:`__call__`): 1000 steps are 10 s at the
    #: 100 Hz of the demonstrations, far more than a control loop lags, and take tens of ms.
    MAX_CATCH_UP_STEPS = 1000

    def __call__(self, q, dq, t: float):
        """One control tick: ``(q_cmd, dq_cmd, k)`` for the measured ``q``, ``dq`` at ``t``.

        The filters step once per ``skill.dt_`` of elapsed time. A call that comes late steps
        them for every ``dt_`` it missed, with the latest measurement, but at most
        :attr:`MAX_CATCH_UP_STEPS` times: a larger jump of ``t`` is refused with a ValueError
        (checked in O(1), before any step) rather than caught up, because the cost of catching
        up grows with the jump (``t = 1e6`` s, 1e8 steps, would run for half an hour) and a belief
        advanced over seconds of a pose that was not measured is no estimate of the phase
        anyway. After the motion has ended (``horizon``, ``stop_at_end``) nothing is filtered
        any more and any jump is accepted at once. Why not step the filter by the elapsed time
        in one go: the HSMM's duration model counts steps, and no closed form of many steps
        with one repeated measurement exists.

        Raises
        ------
        ValueError
            ``q`` is not a finite (J,) vector; ``t`` is not finite (NaN would freeze the filter
            and poison the reference, inf never returns); ``t`` is earlier than the previous
            call's; ``t`` jumped by more than :attr:`MAX_CATCH_UP_STEPS` steps. Call
            :meth:`reset` to start a new reproduction.
        """
        q = np.asarray(q, dtype=np.float64)
        t = float(t)
        J = self.skill.n_joints_
        if q.shape != (J,) or not _all_finite(q):
            raise ValueError(f"q must be a finite ({J},) vector, got {q!r}")
        if not math.isfinite(t):
            raise ValueError(
                f"t must be a finite time in s since the start of the reproduction, got {t!r}; "
                "pass the controller's clock (call reset() to start again)"
            )
        if self._tracker is not None:
            return self._call_lqt(q, t)
        dt = self.skill.dt_
        tol = 1e-9 * max(1.0, dt)  # of the step loop below, for float tick times
        if self._t_last is None:
            due = 1
            self._q_cmd = q.copy()
            if self._q_box is not None:
                # The start pose is where the robot is: widen the bounds to include it.
                self._box = (np.minimum(self._q_box[0], q), np.maximum(self._q_box[1], q))
            self._dq_cmd = np.zeros(J)
            self._next_step = t
        else:
            # Filter steps due at this call, in O(1): as many as the loop below would run.
            # Checked before any state changes, so that a refused call changes nothing.
            due = self._check_jump(t, dt)
            # Integrate the reference with the command that was active since the last call.
            self._q_cmd = self._q_cmd + self._dq_cmd * (t - self._t_last)
            if self._e_max is not None:
                lo, hi = q + self._e_max[0], q + self._e_max[1]
                if np.any(self._q_cmd < lo) or np.any(self._q_cmd > hi):
                    self._q_cmd = np.clip(self._q_cmd, lo, hi)
                    self.n_windup_ += 1
            if self._q_box is not None:
                lo, hi = self._box
                out = (self._q_cmd < lo) | (self._q_cmd > hi)
                if np.any(out):
                    self._q_cmd = np.clip(self._q_cmd, lo, hi)
                    self._dq_cmd = np.where(out, 0.0, self._dq_cmd)
                    self.n_bounded_ += 1
        self._t_last = t
        done = (self.horizon is not None and t > self.horizon) or self.ended_at_ is not None
        if due > self.MAX_CATCH_UP_STEPS:
            # Only after the motion has ended (checked above): nothing is filtered any more, so
            # hold and move the step grid past t at once instead of one dt at a time.
            self._next_step += due * dt
            self._dq_cmd = np.zeros(J)
        # Step the filters once per dt of elapsed time (tolerance for float tick times).
        while t >= self._next_step - tol:
            self._next_step += dt
            if done and self._k is not None:
                self._dq_cmd = np.zeros(J)
                continue
            outs = self._tick.step(q)
            dq_star = outs[0]
            h = self._tick.h_
            if self._e_max is not None and h is not None:
                hm = np.asarray(h[0])
                self._e_max = (hm @ self._lead_lo - self._margin, hm @ self._lead_hi + self._margin)
            if self._final is not None and h is not None:
                state = int(np.argmax(h[0]))
                if state == self._final:
                    self._reached_end = True
                elif self._reached_end:
                    # Left the final state: the skill is over; hold from now on.
                    self.ended_at_ = t
                    done = True
            k = outs[1] if self._grouped else self.stiffness.step(q, t)
            # A measured pose far from every demonstration can underflow the forward variable
            # (the filter then has no valid state); stop the reference and keep the last
            # stiffness instead of commanding NaN. Counted in n_invalid_.
            if not _all_finite(dq_star):
                dq_star = np.zeros(J)
                self.n_invalid_ += 1
            if self._dq_lim is not None and np.any(np.abs(dq_star) > self._dq_lim):
                dq_star = np.clip(dq_star, -self._dq_lim, self._dq_lim)
                self.n_clipped_ += 1
            if not _all_finite(k):
                k = self._k if self._k is not None else 0.5 * (self.k_lo + self.k_hi)
                self.n_invalid_ += 1
            k = np.clip(k, self.k_lo, self.k_hi)
            self._dq_cmd = np.zeros(J) if done else dq_star
            self._k = k
            tr = self.trace_
            tr["t"].append(t)
            tr["q"].append(q.copy())
            tr["q_cmd"].append(self._q_cmd.copy())
            tr["dq_cmd"].append(self._dq_cmd.copy())
            tr["k"].append(k.copy())
        if self._q_box is not None:
            lo, hi = self._box
            # A joint at a bound may only move back inside.
            at_lo = (self._q_cmd <= lo) & (self._dq_cmd < 0)
            at_hi = (self._q_cmd >= hi) & (self._dq_cmd > 0)
            if np.any(at_lo | at_hi):
                self._dq_cmd = np.where(at_lo | at_hi, 0.0, self._dq_cmd)
        return self._q_cmd.copy(), self._dq_cmd.copy(), self._k.copy()

    def _check_jump(self, t: float, dt: float) -> int:
        """The filter steps due at a call at ``t`` (O(1)); refused (ValueError) when ``t`` is
        earlier than the previous call's, or more than :attr:`MAX_CATCH_UP_STEPS` steps after
        it while the motion has not ended. Both reproductions' checks."""
        if t < self._t_last:
            raise ValueError(
                f"t went backwards ({t!r} s < {self._t_last!r} s of the previous call): t must "
                "be non-decreasing; call reset() to start a new reproduction"
            )
        due = math.floor((t + 1e-9 * max(1.0, dt) - self._next_step) / dt) + 1
        ended = (self.horizon is not None and t > self.horizon) or self.ended_at_ is not None
        if due > self.MAX_CATCH_UP_STEPS and not (ended and self._k is not None):
            raise ValueError(
                f"t jumped to {t!r} s, {due} filter steps of dt={dt:g} s after the last one; "
                f"the policy catches up at most {self.MAX_CATCH_UP_STEPS} steps "
                f"({self.MAX_CATCH_UP_STEPS * dt:g} s) per call: call it at least that "
                "often, or reset() to start a new reproduction"
            )
        return due

    def _call_lqt(self, q: np.ndarray, t: float):
        """The ``"lqt"`` reproduction: every ``dt_`` the tracker filters the measured ``q``
        and re-plans the reference from the reference's own state ``(q_k, v_k)``; between
        ticks the reference follows the plan's first step exactly (``q_k + v_k s + u s^2 / 2``,
        the double integrator under the held acceleration ``u``)."""
        J = self.skill.n_joints_
        dt = self.skill.dt_
        if self._t_last is None:
            self._q_cmd = q.copy()  # the reference state at the last tick (q_k, v_k)
            self._dq_cmd = np.zeros(J)
            self._u = np.zeros(J)
            self._t_tick = t
            self._next_step = t
        else:
            self._check_jump(t, dt)
        self._t_last = t
        done = (self.horizon is not None and t > self.horizon) or self.ended_at_ is not None
        due = math.floor((t + 1e-9 * max(1.0, dt) - self._next_step) / dt) + 1
        if due > self.MAX_CATCH_UP_STEPS:  # only after the motion has ended (_check_jump)
            self._t_tick = self._next_step = self._next_step + due * dt
            self._dq_cmd = np.zeros(J)
            self._u = np.zeros(J)
        while t >= self._next_step - 1e-9 * max(1.0, dt):
            s = self._next_step - self._t_tick  # the plan's state at this tick
            if s > 0:
                self._q_cmd = self._q_cmd + self._dq_cmd * s + 0.5 * self._u * s * s
                self._dq_cmd = self._dq_cmd + self._u * s
            self._t_tick = self._next_step
            self._next_step += dt
            if done and self._k is not None:
                self._dq_cmd = np.zeros(J)
                self._u = np.zeros(J)
                continue
            try:
                self._tracker.step(q, start=np.concatenate([self._q_cmd, self._dq_cmd]))
                self._u = self._tracker.u_
                h = self._tracker.h_
            except FilterLostError:
                # far from every demonstration: a fresh belief next tick, the reference held
                self._tracker.reset()
                self._n_lost_lqt += 1
                self._u = np.zeros(J)
                self._dq_cmd = np.zeros(J)
                h = None
            if self._final is not None and h is not None:
                state = int(np.argmax(h))
                if state == self._final:
                    self._reached_end = True
                elif self._reached_end:
                    self.ended_at_ = t
                    done = True
            k = self.stiffness.step(q, t)
            if not _all_finite(k):
                k = self._k if self._k is not None else 0.5 * (self.k_lo + self.k_hi)
                self.n_invalid_ += 1
            k = np.clip(k, self.k_lo, self.k_hi)
            if done:
                self._u = np.zeros(J)
                self._dq_cmd = np.zeros(J)
            self._k = k
            tr = self.trace_
            tr["t"].append(t)
            tr["q"].append(q.copy())
            tr["q_cmd"].append(self._q_cmd.copy())
            tr["dq_cmd"].append(self._dq_cmd.copy())
            tr["k"].append(k.copy())
        s = t - self._t_tick
        q_cmd = self._q_cmd + self._dq_cmd * s + 0.5 * self._u * s * s
        dq_cmd = self._dq_cmd + self._u * s
        return q_cmd, dq_cmd, self._k.copy()

    @property
    def n_lost_(self) -> int:
        if self._tracker is not None:
            return self._n_lost_lqt
        return self._tick.n_lost_

    def guards(self) -> dict:
        """How often each bound / net acted since :meth:`reset` (for reports)."""
        return {
            "windup_calls": int(self.n_windup_),
            "speed_clipped_steps": int(self.n_clipped_),
            "joint_bounded_calls": int(self.n_bounded_),
            "invalid_filter_steps": int(self.n_invalid_),
            "lost_filter_ticks": int(self.n_lost_),
        }
