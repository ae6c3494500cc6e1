"""The button and box study's statistics: the demonstrations' reference signals, one
rollout's statistics against them (docs/experiments.md), the SCC of the motion, the phase
lag, and the paired exact tests between conditions across seeds.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.spatial

from experiments.common import (
    dtw_rmse,
    ensemble_rmse,
    mcnemar_exact,
    mean_interval,
    scc_joint_stiffness,
)
from experiments.paper.config import FREE_MOTION_FORCE_N


@dataclass
class DemoRefs:
    """Reference signals of the demonstrations (for the RMSE), on each demo's own clock from
    the start of its kept window (the skill's ``windows_``: rest trimmed)."""

    time: list  # M arrays (T_m,) starting at 0
    ee_pos: list  # (T_m, 3) m
    force: list  # (T_m, 3) N
    k: list  # (T_m, 7) Nm/rad (from sEMG)
    q: list  # (T_m, 7)


def demo_references(demos, ks, panda, windows=None) -> DemoRefs:
    """The demonstrations' signals inside ``windows`` ((M, 2) s from each demo's start)."""
    t, pos, force, kk, qq = [], [], [], [], []
    for m, (d, k) in enumerate(zip(demos, ks, strict=True)):
        tm = d.time - d.time[0]
        sel = np.ones(tm.size, dtype=bool)
        t0 = 0.0
        if windows is not None:
            t0, t1 = windows[m]
            sel = (tm >= t0 - 1e-9) & (tm <= t1 + 1e-9)
        t.append(tm[sel] - t0)
        pos.append(np.array([panda.fk(q)[0] for q in d.q[sel]]))
        f = np.zeros((d.n_samples, 3)) if d.force is None else np.asarray(d.force)
        force.append(f[sel])
        kk.append(np.asarray(k)[sel])
        qq.append(np.asarray(d.q)[sel])
    return DemoRefs(t, pos, force, kk, qq)


def _max_excursion(pos: np.ndarray, demo_pos: list) -> float:
    """max_t min_{m, s} |pos_t - demo_pos_m,s| [m]."""
    ref = np.vstack(demo_pos)
    # nearest demonstrated point by a k-d tree, its distance recomputed as np.linalg.norm does
    _, idx = scipy.spatial.cKDTree(ref).query(pos)
    d = pos - ref[idx]
    return float(np.sqrt(np.add.reduce(d * d, axis=1)).max())


def stiff_threshold(refs: DemoRefs, joint: int) -> float:
    """Stiffness [Nm/rad] above which the paper's joint counts as "stiff": the midpoint of the
    demonstrations' mean free-motion and mean contact stiffness of that joint."""
    free, contact = [], []
    for k, f in zip(refs.k, refs.force, strict=True):
        c = np.linalg.norm(f, axis=1) >= FREE_MOTION_FORCE_N
        free.append(k[~c, joint])
        contact.append(k[c, joint])
    free, contact = np.concatenate(free), np.concatenate(contact)
    if free.size == 0 or contact.size == 0:
        return float(np.median(np.concatenate([free, contact])))
    return 0.5 * (float(free.mean()) + float(contact.mean()))


def trial_statistics(
    log, refs: DemoRefs, axis: int, joint: int, k_stiff: float | None = None, f_cap=None
) -> dict:
    """Statistics of one rollout against the demonstrations (docs/experiments.md).

    ``k_stiff``: the "stiff" threshold of the paper's joint (:func:`stiff_threshold`);
    ``f_cap``: the fragile button's force cap [N] (None: not evaluated).
    """
    t = np.asarray(log.time, dtype=np.float64)
    t = t - t[0]
    q = np.asarray(log.q)
    k = np.asarray(log.k)
    pos = np.asarray(log.ee_pos)
    f = np.asarray(log.contact_force)
    fn = np.asarray(log.force_norm) if getattr(log, "force_norm", None) is not None else None
    if fn is None:
        fn = np.linalg.norm(f, axis=1)
    scc, rho = scc_joint_stiffness(q, k)
    free = fn < FREE_MOTION_FORCE_N
    kj = k[:, joint]
    out = {
        "success": bool(log.success),
        "scc": scc,
        "scc_paper_joint": float(abs(rho[joint])),
        "scc_per_joint": rho,
        "rmse_position_m": ensemble_rmse(
            t,
            pos[:, axis],
            [(tm, p[:, axis]) for tm, p in zip(refs.time, refs.ee_pos, strict=True)],
        ),
        "rmse_position_3d_m": ensemble_rmse(t, pos, list(zip(refs.time, refs.ee_pos, strict=True)))
        * np.sqrt(3.0),  # pooled per-component RMSE * sqrt(3) = RMS Euclidean distance
        "rmse_stiffness_nm_per_rad": ensemble_rmse(
            t, k[:, joint], [(tm, kk[:, joint]) for tm, kk in zip(refs.time, refs.k, strict=True)]
        ),
        "rmse_stiffness_all_joints_nm_per_rad": ensemble_rmse(
            t, k, list(zip(refs.time, refs.k, strict=True))
        ),
        "rmse_force_n": ensemble_rmse(
            t, f[:, axis], [(tm, ff[:, axis]) for tm, ff in zip(refs.time, refs.force, strict=True)]
        ),
        **dict(
            zip(
                ("rmse_position_dtw_m", "rmse_stiffness_dtw_nm_per_rad", "rmse_force_dtw_n"),
                dtw_rmse(
                    q,
                    [pos[:, axis], k[:, joint], f[:, axis]],
                    [
                        (qm, [pm[:, axis], km[:, joint], fm[:, axis]])
                        for qm, pm, km, fm in zip(
                            refs.q, refs.ee_pos, refs.k, refs.force, strict=True
                        )
                    ],
                ),
                strict=True,
            )
        ),
        "peak_force_n": float(np.max(fn)),
        # largest distance of the end-effector from every demonstrated end-effector position:
        # how far the reproduction left the demonstrated workspace
        "max_excursion_m": _max_excursion(pos, refs.ee_pos),
        "mean_free_motion_stiffness": float(np.mean(k[free])) if np.any(free) else float("nan"),
        "mean_contact_stiffness": float(np.mean(k[~free])) if np.any(~free) else float("nan"),
        "mean_contact_stiffness_paper_joint": float(np.mean(kj[~free]))
        if np.any(~free)
        else float("nan"),
        "mean_free_stiffness_paper_joint": float(np.mean(kj[free]))
        if np.any(free)
        else float("nan"),
    }
    if k_stiff is not None:
        out["contact_stiff_share"] = float(np.mean(kj[~free] > k_stiff)) if np.any(~free) else None
        out["free_stiff_share"] = float(np.mean(kj[free] > k_stiff)) if np.any(free) else None
    if f_cap is not None:
        out["fragile_success"] = bool(log.success) and float(np.max(fn)) <= f_cap
    return out


def demo_statistics(refs: DemoRefs, joint: int) -> dict:
    """The same SCC on the demonstrations themselves (what the model is asked to encode)."""
    sccs, rhos = zip(
        *(scc_joint_stiffness(q, k) for q, k in zip(refs.q, refs.k, strict=True)), strict=True
    )
    peaks = [float(np.max(np.linalg.norm(f, axis=1))) for f in refs.force]
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # joints that never move: NaN
        per_joint = np.nanmean(np.abs(np.array(rhos)), axis=0)
        paper_joint_scc = float(np.nanmean([abs(r[joint]) for r in rhos]))
    contact = [np.linalg.norm(f, axis=1) >= FREE_MOTION_FORCE_N for f in refs.force]
    k_free = np.vstack([k[~c] for k, c in zip(refs.k, contact, strict=True)])
    k_cont = np.vstack([k[c] for k, c in zip(refs.k, contact, strict=True)])
    return {
        "n": len(refs.q),
        "scc": float(np.nanmean(sccs)),
        "scc_each": list(sccs),
        "scc_per_joint": per_joint,
        "scc_paper_joint": paper_joint_scc,
        "mean_free_motion_stiffness": float(np.mean(k_free)),
        "mean_contact_stiffness": float(np.mean(k_cont)),
        "mean_free_stiffness_paper_joint": float(np.mean(k_free[:, joint])),
        "mean_contact_stiffness_paper_joint": float(np.mean(k_cont[:, joint])),
        "peak_force_n": float(np.mean(peaks)),
        "peak_force_max_n": float(np.max(peaks)),
        "duration_s": [float(t[-1]) for t in refs.time],
    }


def motion_scc(log, joint: int, ended_at: float | None) -> float | None:
    """|SCC| of the paper's joint over the motion only: the samples up to the policy's end of
    the motion (``ended_at``; the whole rollout when it never ended). The whole-rollout SCC
    also counts the rest after the end, whose length differs between reproductions (the arm
    settling onto a held reference under a held stiffness adds ties in k). None where the
    angle or the stiffness does not vary (no rank order)."""
    t = np.asarray(log.time, dtype=np.float64)
    sel = t - t[0] <= (np.inf if ended_at is None else ended_at) + 1e-9
    _, rho = scc_joint_stiffness(np.asarray(log.q)[sel], np.asarray(log.k)[sel])
    r = rho[joint]
    return None if not np.isfinite(r) else float(abs(r))


def phase_lag(pol) -> dict:
    """How late an HSMM condition's motion ends against the demonstrations.

    The reproduction's motion window is cut by the rule that cut the demonstrations
    (:func:`hsmmgmr.preprocess.motion_window` of the commanded reference's speed at the skill's
    ``trim_rest`` fraction of its peak, from the policy's trace); ``motion_window_s`` is its
    length and ``phase_lag_s`` that minus the demonstrations' mean window (``skill.duration_``).
    The policy's own end (``motion_ended_at_s``, when the filter leaves the final state) comes
    later by construction: the filter leaves the final state only when its duration runs out.
    None for policies without an HSMM trace (condition 1's replays)."""
    from hsmmgmr.preprocess import motion_window

    skill = getattr(pol, "skill", None)
    tr = getattr(pol, "trace_", None)
    if skill is None or not tr or len(tr.get("t", ())) < 2:
        return {"motion_window_s": None, "phase_lag_s": None}
    t = np.asarray(tr["t"], dtype=np.float64)
    speed = np.linalg.norm(np.asarray(tr["dq_cmd"], dtype=np.float64), axis=1)
    a, b = motion_window(speed, skill.trim_rest if skill.trim_rest is not None else 0.05)
    dur = float(t[b - 1] - t[a])
    return {"motion_window_s": dur, "phase_lag_s": dur - float(skill.duration_)}


def _share_summary(trials: list, key: str) -> dict:
    vals = [t[key] for t in trials if t.get(key) is not None and math.isfinite(t[key])]
    if not vals:
        return {"mean": None, "ci95": [None, None], "n": 0}
    m, lo, hi = mean_interval(vals)
    return {"mean": m, "ci95": [lo, hi], "n": len(vals)}


def paired_tests(per_seed: list[dict], pairs, key: str = "success") -> list[dict]:
    """Exact McNemar tests of ``key`` between paired conditions, per seed and pooled.

    Trials are paired by (seed, trial index): the same scene, start and hold. A difference
    "replicates" when it has the same sign on every seed and the pooled test has p < 0.05.
    """
    out = []
    for a, b in pairs:
        rows = {"a": a, "b": b, "key": key, "per_seed": []}
        xa_all, xb_all = [], []
        signs = []
        for s in per_seed:
            ta, tb = s["per_cond"].get(a), s["per_cond"].get(b)
            if not ta or not tb:
                continue
            # paired by trial index: an interrupted study may lack some trials of a condition
            ka = {t.get("trial", i): bool(t.get(key)) for i, t in enumerate(ta)}
            kb = {t.get("trial", i): bool(t.get(key)) for i, t in enumerate(tb)}
            both = [i for i in ka if i in kb]
            if not both:
                continue
            xa = [ka[i] for i in both]
            xb = [kb[i] for i in both]
            n01, n10, p = mcnemar_exact(xa, xb)
            rows["per_seed"].append(
                {
                    "seed": s["seed"],
                    "rate_a": float(np.mean(xa)),
                    "rate_b": float(np.mean(xb)),
                    "a_only": n01,
                    "b_only": n10,
                    "p": p,
                }
            )
            signs.append(np.sign(np.mean(xa) - np.mean(xb)))
            xa_all += xa
            xb_all += xb
        if not xa_all:
            continue
        n01, n10, p = mcnemar_exact(xa_all, xb_all)
        rows.update(
            rate_a=float(np.mean(xa_all)),
            rate_b=float(np.mean(xb_all)),
            a_only=n01,
            b_only=n10,
            p=p,
            replicates=bool(p < 0.05 and len(set(signs)) == 1 and signs[0] != 0),
        )
        out.append(rows)
    return out


PLACEMENT_KEYS = (
    "contact_stiff_share",
    "free_stiff_share",
    "mean_contact_stiffness_paper_joint",
    "mean_free_stiffness_paper_joint",
)
