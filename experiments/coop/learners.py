"""The on-line learners of the cooperative-holding study, wired into the session loop.

Condition 4 (``drift+gpomdp``): the seed's GPOMDP (:mod:`hsmmgmr.models.gpomdp`), moved here
unchanged from :mod:`experiments.coop.sim` (which re-exports the names). Condition 6
(``drift+rls``): the task-error RLS (:mod:`hsmmgmr.models.task_error`), a gradient of the
hold error through the robot's own admittance and load model. Both get the same per-tick
signals from :func:`experiments.coop.sim.run_session` through :meth:`step`; each uses only
what a robot without a force sensor has (docs/cooperative_holding.md).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from experiments.coop.calibration import FS
from hsmmgmr.models.gpomdp import GPOMDP
from hsmmgmr.models.task_error import TaskErrorRLS

if TYPE_CHECKING:
    from experiments.coop.sim import SessionConfig

#: moves in the task's target cycle (1-D mid-high-mid-low, 3-D A-x-A-z: target_points)
N_MOVES = 4


def n_baselines(cfg: SessionConfig) -> int:
    """Number of the learner's baselines (:attr:`SessionConfig.baseline`)."""
    n_phases = max(1, int(round(cfg.segment_s * FS)) // cfg.policy_ticks)
    return {"phase": n_phases, "move": N_MOVES * n_phases, "running": 1}[cfg.baseline]


def baseline_index(cfg: SessionConfig, k: int) -> int:
    """The baseline of the reward whose last tick is ``k`` (200 Hz): its decision index within
    the segment ("phase"), and the segment's move in the 4-move cycle ("move"), or 0.

    Any action-independent baseline keeps GPOMDP unbiased; the reward of eq. 21 repeats with
    the decision phase and, since up/down or out/back moves differ, with the move
    (benchmarks/coop_diagnostics.py measures how much of its spread each removes)."""
    if cfg.baseline == "running":
        return 0
    seg_ticks = int(round(cfg.segment_s * FS))
    n_phases = max(1, seg_ticks // cfg.policy_ticks)
    phase = min((k % seg_ticks) // cfg.policy_ticks, n_phases - 1)
    if cfg.baseline == "phase":
        return phase
    seg = min(k // seg_ticks, cfg.n_segments - 1)
    return (seg % N_MOVES) * n_phases + phase


def make_learner(cfg: SessionConfig, rng: np.random.Generator) -> GPOMDP:
    """The GPOMDP learner of condition 4: one Gaussian per task axis on the envelopes.

    The trace discount is ``cfg.beta`` per 200 Hz tick (``beta_per="tick"``, the study's
    default: 0.82 per 0.1-s decision, a 0.5-s memory) or per decision (``"decision"``:
    appendix B's step, 0.99 = a 10-s memory). The per-tick trace credits an action only with
    the next half second of reward, shorter than the person-robot loop's response: its
    estimate is biased (measured once with the wrong sign); the per-decision trace is
    unbiased there but several times noisier, and neither learns measurably within a
    session (docs/cooperative_holding.md, "Why the learner learns little";
    tests/models/test_gpomdp.py shows the mechanism on a toy problem).
    """
    nc, na = cfg.n_channels, len(cfg.axes)
    W0 = None
    if cfg.policy_w0 is not None:
        s0 = cfg.sigma0 if cfg.sigma0 is not None else 0.5 * cfg.sigma_scale
        p_s = s0 / cfg.sigma_scale
        W0 = np.zeros((na, nc + 1))
        W0[:, :-1] = np.asarray(cfg.policy_w0, dtype=np.float64)
        W0[:, -1] = np.log(p_s / (1.0 - p_s))
    return GPOMDP(
        nc,
        na,
        alpha_p=cfg.alpha_p,
        beta=cfg.beta if cfg.beta_per == "decision" else cfg.beta**cfg.policy_ticks,
        sigma_scale=cfg.sigma_scale,
        sigma0=cfg.sigma0,
        W0=W0,
        n_baselines=n_baselines(cfg),
        seed=rng,
    )


class GPOMDPAgent:
    """Condition 4: a GPOMDP decision every ``policy_ticks`` ticks, the action held in between
    and the reward of eq. 21 averaged over the decision (the loop of the study before the
    learners moved here, unchanged: the same numbers)."""

    def __init__(self, cfg: SessionConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.learner = make_learner(cfg, rng)
        self.r_acc = 0.0
        self.a = np.full(len(cfg.axes), cfg.action_offset)

    def step(self, k: int, m: np.ndarray, r: float, p_load: np.ndarray) -> np.ndarray:
        """Tick ``k``: state ``m`` (n_channels,), reward ``r`` of tick k, load position (unused);
        returns the action (n_axes,) N."""
        cfg = self.cfg
        self.r_acc += r
        if k % cfg.policy_ticks == 0:
            if k > 0 and cfg.learn:
                self.learner.update(self.r_acc / cfg.policy_ticks, phase=baseline_index(cfg, k - 1))
            self.a = self.learner.act(m)
            self.r_acc = 0.0
        return self.a

    @property
    def W(self) -> np.ndarray:
        return self.learner.W


class TaskErrorAgent:
    """Condition 6: the correction ``a = W m`` on every tick; the hold window of each segment
    (from ``t_target + rls_settle_s`` to the segment's end) feeds the task error
    ``p_load - p*`` (the bar's position from the robot's kinematics, the segment's target of
    eq. 21) and ``m`` to :class:`hsmmgmr.models.task_error.TaskErrorRLS`, which steps once
    at the segment's end. The reward is not used (the task error is its argument)."""

    def __init__(self, cfg: SessionConfig, targets: np.ndarray) -> None:
        self.cfg = cfg
        self.targets = np.asarray(targets, dtype=np.float64)
        na = len(cfg.axes)
        self.learner = TaskErrorRLS(
            cfg.n_channels,
            na,
            kappa_hat=cfg.rls_kappa,
            prior_precision=cfg.rls_lambda,
            W0=cfg.policy_w0,
        )
        self.seg_ticks = int(round(cfg.segment_s * FS))
        self.k_hold = int(round((cfg.move_s + cfg.rls_settle_s) * FS))

    def step(self, k: int, m: np.ndarray, r: float, p_load: np.ndarray) -> np.ndarray:
        """Tick ``k``: state ``m`` (n_channels,), reward (unused), load position (n_axes,) m;
        returns the correction (n_axes,) N."""
        j = k % self.seg_ticks
        seg = min(k // self.seg_ticks, self.cfg.n_segments - 1)
        a = self.learner.act(m)
        if j >= self.k_hold:
            self.learner.observe(p_load - self.targets[seg + 1], m)
        if j == self.seg_ticks - 1 and self.cfg.learn:
            self.learner.end_episode()
        return a

    @property
    def W(self) -> np.ndarray:
        return self.learner.W


def make_agent(
    condition: str, cfg: SessionConfig, rng: np.random.Generator, targets: np.ndarray
) -> GPOMDPAgent | TaskErrorAgent | None:
    """The learner of a condition (None for conditions without one)."""
    if condition == "drift+gpomdp":
        return GPOMDPAgent(cfg, rng)
    if condition == "drift+rls":
        return TaskErrorAgent(cfg, targets)
    return None
