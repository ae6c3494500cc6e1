"""Per-trial metrics of the tele-impedance study (definitions in docs/teleimpedance.md).

Times s, stiffness N/m, forces N, lengths mm where the key says so.
"""

from __future__ import annotations

import numpy as np

from experiments.teleimpedance.operator import EMG_FS, OperatorPlan
from experiments.teleimpedance.robot import K_HIGH, K_LOW, TaskParams

#: Schmitt thresholds on the normalised stiffness command for counting changes.
SCHMITT = (0.4, 0.6)
#: Contact: the probe's force above this, N.
FREE_FORCE_N = 0.5
#: The static force is the median force over this window before the operator's release, s.
STATIC_WINDOW_S = 0.3


def schmitt_rises(u: np.ndarray, lo: float = SCHMITT[0], hi: float = SCHMITT[1]) -> np.ndarray:
    """Indices where ``u`` rises above ``hi`` after having been below ``lo`` (starts low)."""
    u = np.asarray(u, dtype=np.float64)
    out, high = [], False
    for i, v in enumerate(u):
        if not high and v > hi:
            high = True
            out.append(i)
        elif high and v < lo:
            high = False
    return np.asarray(out, dtype=np.int64)


def spurious_changes(t: np.ndarray, k_z: np.ndarray, t_on: float, t_off: float) -> int:
    """Stiffness rises (Schmitt, normalised command) other than the one the operator meant:
    rises outside ``[t_on - 0.25, t_off + 1]`` s plus any beyond the first inside it."""
    u = (np.asarray(k_z) - K_LOW) / (K_HIGH - K_LOW)
    tr = np.asarray(t)[schmitt_rises(u)]
    inside = (tr >= t_on - 0.25) & (tr <= t_off + 1.0)
    return int(np.sum(~inside) + max(0, int(np.sum(inside)) - 1))


def reaction_delay(t: np.ndarray, k_z: np.ndarray, t_on: float) -> float | None:
    """Time from the operator's stiffening ``t_on`` to the command's first crossing of the
    middle of [K_LOW, K_HIGH] at or after it, s (0 if already above; None if never)."""
    t = np.asarray(t)
    mid = 0.5 * (K_LOW + K_HIGH)
    sel = t >= t_on
    if not sel.any():
        return None
    idx = np.flatnonzero(sel & (np.asarray(k_z) >= mid))
    return None if idx.size == 0 else float(max(0.0, t[idx[0]] - t_on))


def release_delay(t: np.ndarray, k_z: np.ndarray, t_off: float) -> float | None:
    """Time from the operator's release ``t_off`` to the command's first sample below the
    middle of [K_LOW, K_HIGH] at or after it, s (0 if already below; None if never)."""
    t = np.asarray(t)
    mid = 0.5 * (K_LOW + K_HIGH)
    idx = np.flatnonzero((t >= t_off) & (np.asarray(k_z) < mid))
    return None if idx.size == 0 else float(max(0.0, t[idx[0]] - t_off))


def static_force(time: np.ndarray, force: np.ndarray, t_off: float) -> float:
    """Median contact force over the :data:`STATIC_WINDOW_S` before ``t_off``, N: the force
    the robot holds once the press's transient has decayed (the reference reached its depth
    at least 1 s before ``t_off``)."""
    sel = (time >= t_off - STATIC_WINDOW_S) & (time < t_off)
    return float(np.median(force[sel])) if sel.any() else float("nan")


def probe_slide_mm(log, contact: np.ndarray) -> float:
    """Largest horizontal distance of the probe from where it first touched, during contact,
    mm (0 without contact): how far it slid over the cap."""
    if not contact.any():
        return 0.0
    xy = log.ee_pos[:, :2]
    i0 = int(np.flatnonzero(contact)[0])
    d = np.linalg.norm(xy[contact] - xy[i0], axis=1)
    return 1e3 * float(d.max())


def command_metrics(k_z: np.ndarray, plan: OperatorPlan, t_free_end: float) -> dict:
    """The metrics of a command alone (no rollout): free-motion ``k_z`` before
    ``t_free_end`` (s), reaction and release delay, spurious changes, burst followed."""
    t = np.arange(k_z.size) / EMG_FS
    out = {
        "free_motion_kz_n_per_m": float(np.mean(k_z[t < t_free_end])),
        "reaction_delay_s": reaction_delay(t, k_z, plan.t_on),
        "release_delay_s": release_delay(t, k_z, plan.t_off),
        "spurious_changes": spurious_changes(t, k_z, plan.t_on, plan.t_off),
    }
    if plan.burst is not None:
        b0, bd = plan.burst
        rises = t[schmitt_rises((k_z - K_LOW) / (K_HIGH - K_LOW))]
        out["burst_followed"] = bool(np.any((rises >= b0) & (rises <= b0 + bd + 0.5)))
    return out


def trial_metrics(
    log, k_z: np.ndarray, plan: OperatorPlan, params: TaskParams, uses_emg: bool
) -> dict:
    """Per-trial statistics of one rollout (see docs/teleimpedance.md)."""
    force = log.force_norm
    contact = force > FREE_FORCE_N
    t_contact = float(log.time[contact][0]) if contact.any() else None
    t_free = t_contact if t_contact is not None else plan.duration
    f_static = static_force(log.time, force, plan.t_off)
    need = float(params.trigger_force)
    st = {
        "success": bool(log.success),
        "trigger_time_s": log.events.get("trigger_time"),
        "peak_force_n": float(force.max()),
        "static_force_n": f_static,
        "needed_force_n": need,
        "commanded_force_n": float(np.max(k_z)) * params.press_depth,
        "static_margin_n": f_static - need,
        "peak_margin_n": float(force.max()) - need,
        "success_on_transient": bool(log.success and f_static < need),
        "max_depth_mm": 1e3 * float(log.events.get("max_depth", 0.0)),
        "contact_time_s": t_contact,
        "probe_slide_mm": probe_slide_mm(log, contact),
        "free_motion_joint_k_nm_per_rad": float(np.mean(log.k[log.time < t_free])),
        "diverged": bool(log.events.get("diverged", False)),
        "scenario": plan.scenario,
        "t_on_s": plan.t_on,
        "t_off_s": plan.t_off,
        "hold_s": plan.hold,
        "duration_s": plan.duration,
        "burst_s": None if plan.burst is None else list(plan.burst),
        **{f"task_{k}": v for k, v in params.asdict().items()},
    }
    cm = command_metrics(k_z, plan, t_free)
    if not uses_emg:
        cm = {**cm, "reaction_delay_s": None, "release_delay_s": None, "spurious_changes": 0}
        cm.pop("burst_followed", None)
    st.update(cm)
    return st
