"""Building and running a condition's policy: :func:`make_policy` (the study's conditions 1-4,
``high``, with either reproduction) and :func:`reproduce_kinematic` (a reproduction without a
robot, the measured angles following the reference exactly; ``hsmmgmr reproduce`` without
``--simulate``). Both are re-exported by :mod:`hsmmgmr.policies`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from hsmmgmr.stiffness_sources import (
    ConstantStiffness,
    fit_dmp_stiffness,
    fit_gmm_stiffness,
)

# hsmmgmr.policies (ImpedancePolicy, HSMMStiffness) re-exports this module: imported inside
# the functions, so either module may be imported first
if TYPE_CHECKING:
    from hsmmgmr.policies import ImpedancePolicy

__all__ = ["make_policy", "reproduce_kinematic"]


def make_policy(
    condition: str,
    skill,
    times: Sequence[np.ndarray] | None = None,
    ks: Sequence[np.ndarray] | None = None,
    k_constant: np.ndarray | None = None,
    k_high: np.ndarray | None = None,
    n_basis: int = 30,
    n_components: int | None = None,
    horizon: float | None = None,
    seed: int = 0,
    **policy_options,
) -> ImpedancePolicy:
    """Build the policy of one condition of the study.

    Parameters
    ----------
    condition : one of :data:`CONDITIONS`.
    skill : fitted :class:`hsmmgmr.skill.Skill`.
    times, ks : the demonstrations' timestamps and stiffness (needed for 2a, 2b and the
        default constant of condition 1).
    k_constant : (J,) stiffness of condition 1; None -> the per-joint mean demonstrated
        stiffness (same average compliance as the demonstrations, no regulation).
    k_high : (J,) stiffness of ``high``; required for it (e.g. the preset's K_max).
    n_basis : DMP basis functions (2a). n_components : GMM components (2b); None -> the
        stiffness model's K.
    horizon : see :class:`ImpedancePolicy`.
    **policy_options : passed to :class:`ImpedancePolicy` (``windup_margin``, ``speed_limit``,
        ``joint_margin``, ``stop_at_end``).

    Returns
    -------
    ImpedancePolicy
    """
    from hsmmgmr.policies import CONDITIONS, HSMMStiffness, ImpedancePolicy
    condition = str(condition)
    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {CONDITIONS}, got {condition!r}")
    if condition in ("3", "4"):
        return ImpedancePolicy(skill, HSMMStiffness(skill), horizon=horizon, **policy_options)
    if condition == "high":
        if k_high is None:
            raise ValueError("condition 'high' needs k_high")
        k_high = np.asarray(k_high, dtype=np.float64)
        return ImpedancePolicy(
            skill,
            ConstantStiffness(k_high),
            k_hi=np.maximum(k_high, skill.k_max_),
            horizon=horizon,
            **policy_options,
        )
    if condition == "1":
        if k_constant is None:
            if ks is None:
                raise ValueError("condition 1 needs k_constant or the demonstrated ks")
            k_constant = np.vstack([np.asarray(k, float) for k in ks]).mean(axis=0)
        return ImpedancePolicy(
            skill, ConstantStiffness(k_constant), horizon=horizon, **policy_options
        )
    if times is None or ks is None:
        raise ValueError(f"condition {condition} needs the demonstrations' times and ks")
    if condition == "2a":
        src = fit_dmp_stiffness(times, ks, n_basis=n_basis)
    else:
        K = skill.stiffness_model_.n_states if n_components is None else n_components
        src = fit_gmm_stiffness(times, ks, n_components=K, seed=seed)
    return ImpedancePolicy(skill, src, horizon=horizon, **policy_options)


def reproduce_kinematic(
    skill,
    q0: np.ndarray,
    duration: float | None = None,
    policy: ImpedancePolicy | None = None,
) -> dict[str, np.ndarray]:
    """Reproduce a skill without a robot: the "measured" angles follow the reference exactly.

    Each tick of ``skill.dt_``, ``q`` is set to the policy's ``q_cmd`` (perfect tracking) and
    the policy is called with it; this is the open-loop HSMM-GMR reproduction used for plots
    and for ``hsmmgmr reproduce`` without ``--simulate``.

    Parameters
    ----------
    skill : fitted :class:`hsmmgmr.skill.Skill`.
    q0 : (J,) start angles [rad].
    duration : seconds to reproduce; None -> the longest demonstration.
    policy : the policy to drive; None -> the proposed method (condition 3).

    Returns
    -------
    dict with ``time`` (N,), ``q`` (N, J), ``dq`` (N, J) reference velocity, ``k`` (N, J),
    and ``guards``: how often each bound of the policy acted (:meth:`ImpedancePolicy.guards`).
    """
    from hsmmgmr.policies import HSMMStiffness, ImpedancePolicy, _all_finite
    skill.check_fitted()
    q = np.asarray(q0, dtype=np.float64).copy()
    J = skill.n_joints_
    if q.shape != (J,) or not _all_finite(q):
        raise ValueError(f"q0 must be {J} finite joint angles, got {q0!r}")
    if duration is None:
        duration = float(np.max(skill.durations_))
    if not duration > 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    pol = policy if policy is not None else ImpedancePolicy(skill, HSMMStiffness(skill))
    pol.reset()
    n = int(np.floor(duration / skill.dt_ + 1e-9)) + 1
    t = skill.dt_ * np.arange(n)
    Q = np.empty((n, J))
    DQ = np.empty((n, J))
    Kk = np.empty((n, J))
    for i in range(n):
        q_cmd, dq_cmd, k = pol(q, np.zeros(J), t[i])
        Q[i], DQ[i], Kk[i] = q_cmd, dq_cmd, k
        # Perfect tracking: next measurement is the next reference.
        q = q_cmd + dq_cmd * skill.dt_
    guards = pol.guards() if hasattr(pol, "guards") else {}
    return {"time": t, "q": Q, "dq": DQ, "k": Kk, "guards": guards}
