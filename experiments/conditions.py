"""The study of the paper's section III, end to end, for one task.

``run_study(config, out_dir)``, for every seed of ``config.seeds``:

1. records demonstrations with the simulated teacher (:mod:`hsmmgmr.robots.teacher`; raw
   biceps/triceps sEMG at 200 Hz, joints at 100 Hz, rest/MVC calibration recordings);
2. extracts joint stiffness from their sEMG with the calibration recordings
   (:func:`hsmmgmr.skill.stiffness_from_emg`, paper section II-B);
3. trains the two HSMMs (:class:`hsmmgmr.skill.Skill`: data-derived variance floor, rest
   trimmed); the demonstrations are compared on the same trimmed windows everywhere;
4. runs every condition over the same seeded randomised trials (trial ``i`` of a seed uses the
   same perturbed scene, start pose and hold under every condition), as tasks of the chosen
   executor (:mod:`experiments.executor`: this machine's process pool or a Ray cluster; each
   seed's steps 1-3 are a task too, :mod:`experiments.cells`);
5. computes the statistics (:mod:`experiments.common`), pools the seeds, runs paired exact
   tests, writes ``results.json``, CSV tables and figures (:mod:`experiments.report`,
   :mod:`experiments.figures`).

Conditions (docs/experiments.md has the full protocol):

- ``1``: the paper's condition 1, kinesthetic teaching + position control without stiffness
  regulation: the MEASURED demonstrated joint path (demo ``i mod M``, which stops where the
  cap stopped it) replayed time-indexed under stiff joint position control with libfranka's
  example joint-impedance gains; no HSMM. ``1x3``/``1x10``: the same with 3x / 10x the
  stiffness (damping x sqrt of it, same damping ratio); ``-low`` suffix: button 5 mm lower.
- ``const``: HSMM motion + constant stiffness = the per-joint mean demonstrated stiffness (the
  previous version's condition 1, kept as an extra).
- ``2a``, ``2b``, ``3``: one motion pipeline (HSMM motion, anti-windup, no safety nets); the
  stiffness from a time-driven DMP, a time-driven GMM/GMR, or the stiffness HSMM driven by the
  measured angles. ``4``: ``3`` with the button 5 mm lower (box: 2 cm towards the robot).
- ``high``: HSMM motion + constant K_max.
- ``<c>-hold``: condition ``c`` while a person holds the end-effector for 0.5-1.5 s at a
  random phase of the approach (:class:`hsmmgmr.robots.perturbation.HoldPerturbation`), the
  same hold per trial for every condition: the reproduction's timing then departs from the
  demonstrations', which is where posture-indexed and time-indexed stiffness differ.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pickle
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.spatial

from experiments.common import (
    dtw_rmse,
    ensemble_rmse,
    mcnemar_exact,
    mean_interval,
    scc_joint_stiffness,
)
from experiments.tasks import make_task, paper_joint, task_axis  # noqa: F401 (old imports)
from hsmmgmr.robots.controller import LIBFRANKA_D_GAINS, LIBFRANKA_K_GAINS
from hsmmgmr.robots.scenes import FR3_ARMATURE
from hsmmgmr.skill import DEFAULT_N_ITER

#: Contact-force threshold separating free motion from contact [N].
FREE_MOTION_FORCE_N = 0.5
#: The policies hold their reference from this multiple of the longest demonstration on.
HORIZON_FACTOR = 1.25
#: Box perturbation of condition 4 [m] along y (towards the robot).
BOX_SHIFT_M = -0.02
#: libfranka's joint-impedance example gains (examples/joint_impedance_control.cpp, see
#: hsmmgmr.robots.controller): stiffness [Nm/rad] and damping [Nms/rad] of condition 1.
LIBFRANKA_K = tuple(float(v) for v in LIBFRANKA_K_GAINS)
LIBFRANKA_D = tuple(float(v) for v in LIBFRANKA_D_GAINS)
#: Every rollout of the study runs on the arm with its joints' rotor inertia (armature, the
#: FR3's identified values): libfranka's fixed damping cannot be integrated at 1 kHz on the
#: URDF's bare wrist inertias (docs/robots.md), and all conditions share one plant.
ARMATURE = FR3_ARMATURE
#: Gain factors of condition 1's sweep, run on the first SWEEP_TRIALS trials of each seed
#: (position control replays the same paths: its spread over trials is small).
GAIN_SWEEP = (1.0, 3.0, 10.0)
SWEEP_TRIALS = 10
#: Fragile button: the force cap is this multiple of the largest peak force of the demos.
FRAGILE_FACTOR = 1.2
#: Hold perturbation: start uniform in this range [s after the start], duration likewise.
HOLD_START_S = (0.3, 1.8)
HOLD_DURATION_S = (0.5, 1.5)

DESCRIPTIONS = {
    "1": "kinesthetic teaching + position control: the measured demonstrated path replayed "
    "time-indexed under libfranka's example joint gains (no HSMM, no stiffness regulation)",
    "const": "HSMM motion + constant stiffness = per-joint mean of the demonstrated stiffness",
    "2a": "HSMM motion + DMP stiffness (time-driven, fitted to the mean time-normalised profile)",
    "2b": "HSMM motion + GMM/GMR stiffness on [t, k] (time-driven)",
    "3": "proposed: HSMM motion + HSMM-GMR stiffness from the measured joint angles",
    "4": "proposed, perturbed scene (button 5 mm lower / box 2 cm towards the robot)",
    "3-lqt": "3 with the tracking reproduction: the motion HSMM's predicted state sequence "
    "followed by a receding-horizon LQT (not the paper's eq. 20), same HSMM stiffness",
    "4-lqt": "3-lqt on the perturbed scene (button 5 mm lower / box 2 cm towards the robot)",
    "high": "HSMM motion + constant high stiffness = the preset's K_max",
}


def describe(name: str) -> str:
    """Description of a condition name, including the sweep and hold variants."""
    if name in DESCRIPTIONS:
        return DESCRIPTIONS[name]
    if name.endswith("-hold") and name[: -len("-hold")] in DESCRIPTIONS:
        base, suffix = name[: -len("-hold")], "hold"
        return DESCRIPTIONS[base] + (
            "; the end-effector held by a person for 0.5-1.5 s during the approach"
        )
    base, _, suffix = name.partition("-")
    if base.startswith("1x"):
        text = f"condition 1 with {base[2:]}x libfranka's stiffness (damping x sqrt)"
    else:
        text = DESCRIPTIONS.get(base, base)
    if suffix == "low":
        text += "; button 5 mm lower"
    elif suffix == "hold":
        text += "; the end-effector held by a person for 0.5-1.5 s during the approach"
    return text


@dataclass
class StudyConfig:
    """Settings of one study (defaults: the paper's)."""

    task: str = "button"
    n_demos: int = 6
    states_motion: int = 15
    states_stiffness: int = 20
    trials: int = 20
    seeds: tuple[int, ...] = (0, 1)
    n_iter: int = DEFAULT_N_ITER  # the CLI's too (hsmmgmr.skill.DEFAULT_N_ITER)
    conditions: tuple[str, ...] = ("1", "const", "2a", "2b", "3", "4", "high", "3-lqt", "4-lqt")
    sweep: bool = True  # condition 1's gain sweep (x1, x3, x10; nominal and lowered button)
    # conditions also run under the hold
    hold: tuple[str, ...] = ("2a", "2b", "3", "3-lqt")
    duration: float | None = None  # rollout duration [s]; None: the task's default
    quick: bool = False
    figures: bool = True
    reference: str = "auto"  # what the velocity model learns (Skill.fit)
    jobs: int = 1  # workers for the rollouts and trainings; 0: one per CPU core
    executor: str = "process"  # experiments.executor.ENGINES
    address: str | None = None  # --executor ray: the running cluster to join
    # model settings a sweep varies (defaults: the paper's, as before these existed)
    var_floor: object = "auto"  # the HSMMs' variance floor (Skill's var_floor)
    reg_covar: float = 1e-2  # Skill's covariance regularisation
    reproduction: str = "gmr"  # eq. 20 for the HSMM conditions ("lqt": the tracker); -lqt stay
    k_max_scale: float = 1.0  # eq. 10's upper stiffness limits (and "high") times this
    extra: dict = field(default_factory=dict)

    @property
    def seed(self) -> int:
        return int(self.seeds[0])


def paper_config(
    task: str,
    quick: bool = False,
    trials: int | None = None,
    seed: int | None = None,
    seeds: tuple[int, ...] | None = None,
):
    """The paper's settings for ``task`` ("button": M=6, K=15/20; "box": M=5, K=12/15).

    ``quick``: smoke size for tests (2 demos, 2 trials, one seed, K=4/5, 8 EM iterations).
    ``seed``: one seed (kept for scripts); ``seeds``: several (default 0, 1).
    """
    if task not in ("button", "box"):
        raise ValueError(f"task must be 'button' or 'box', got {task!r}")
    if task == "button":
        cfg = StudyConfig(task="button", n_demos=6, states_motion=15, states_stiffness=20)
    else:
        cfg = StudyConfig(task="box", n_demos=5, states_motion=12, states_stiffness=15)
    if quick:
        cfg.quick = True
        cfg.n_demos = 2
        cfg.states_motion = 4
        cfg.states_stiffness = 5
        cfg.trials = 2
        cfg.n_iter = 8
        cfg.seeds = (0,)
        cfg.hold = ("3", "3-lqt")
    if task == "box":  # the box has no lowered-button variant of the tracker (issue 19)
        cfg.conditions = tuple(c for c in cfg.conditions if c != "4-lqt")
    if seeds is not None:
        cfg.seeds = tuple(int(s) for s in seeds)
    elif seed is not None:
        cfg.seeds = (int(seed),)
    if trials is not None:
        if trials < 1:
            raise ValueError(f"trials must be >= 1, got {trials}")
        cfg.trials = trials
    return cfg


def _log(msg: str) -> None:
    print(msg, flush=True)


def perturbed(task):
    """Condition 4's scene (module docstring)."""
    if task.kind == "button":
        return task.lowered(0.005)
    x, y, yaw = task.box_start
    return dataclasses.replace(task, box_start=(x, y + BOX_SHIFT_M, yaw))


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


# ----------------------------------------------------------------------- the trial workers
#: Per-process caches of the rollouts (the Panda model, one scene per task), and the seeds'
#: states of a run in this process (:func:`_init_worker`).
_WORKER: dict = {}


def _init_worker(blob: bytes) -> None:
    _WORKER.clear()
    _WORKER.update(pickle.loads(blob))


class StudyInterrupted(Exception):
    """Ctrl-C while the rollouts ran; ``done`` holds the finished rollouts, in job order."""

    def __init__(self, done: list):
        super().__init__(f"interrupted after {len(done)} rollouts")
        self.done = done


def _controller(gain: float | None):
    """None: the eq. 22 critically damped impedance controller; a factor: libfranka's joint
    gains times ``gain`` (damping times sqrt(gain): the same damping ratio)."""
    if gain is None:
        return "eigen"
    from hsmmgmr.robots.controller import ImpedanceController
    from hsmmgmr.robots.panda import Panda

    if "panda" not in _WORKER:
        _WORKER["panda"] = Panda()
    return ImpedanceController(
        _WORKER["panda"], damping="fixed", d_gains=np.asarray(LIBFRANKA_D) * math.sqrt(gain)
    )


def _scaled(policy, gain: float):
    """Condition 1's replay with its commanded stiffness scaled by the sweep's factor."""

    def pol(q, dq, t):
        qc, dqc, k = policy(q, dq, t)
        return qc, dqc, gain * np.asarray(k)

    return pol


def _run_job(job: dict, states: dict | None = None) -> dict:
    """One rollout of one condition in one trial (runs on a worker of the executor).

    ``states``: the seeds' worker states (policies, references, ...) by the job's ``"state"``
    key, shared once per worker (:meth:`experiments.executor.Executor.share`); None: the
    states :func:`_init_worker` installed in this process."""
    from hsmmgmr.robots.perturbation import HoldPerturbation
    from hsmmgmr.robots.rollout import rollout
    from hsmmgmr.robots.scenes import make_scene

    w = (_WORKER if states is None else states)[job["state"]]
    pol = w["policies"][job["policy"]]
    if hasattr(pol, "reset"):
        pol.reset()
    run = pol if job["gain"] is None else _scaled(pol, job["gain"])
    hold = None if job["hold"] is None else HoldPerturbation(*job["hold"])
    # one scene per task and worker, reset by every rollout: MuJoCo's model compile and data
    # allocation cost 5 ms a rollout, and a reset scene runs the same bits as a new one
    # (tests/experiments: the results do not depend on the job order or on --jobs)
    scenes = _WORKER.setdefault("scenes", {})
    scene = scenes.get(job["task"])
    if scene is None:
        scene = scenes[job["task"]] = make_scene(job["task"], armature=ARMATURE)
    log = rollout(
        job["task"],
        run,
        scene=scene,
        duration=w["duration"],
        q0=np.asarray(job["q0"]),
        controller=_controller(job["gain"]),
        perturbation=hold,
    )
    st = trial_statistics(log, w["refs"], w["axis"], w["joint"], w["k_stiff"], w["f_cap"])
    st.update(job["meta"])
    if hasattr(pol, "guards"):
        st.update(pol.guards())
    st["motion_ended_at_s"] = getattr(pol, "ended_at_", None)
    st["scc_paper_joint_motion"] = motion_scc(log, w["joint"], st["motion_ended_at_s"])
    st.update(phase_lag(pol))
    st["diverged"] = bool(log.events.get("diverged", False))
    return {
        "condition": job["condition"],
        "state": job["state"],
        "tag": job["tag"],
        "stats": st,
        "log": log if job["keep_log"] else None,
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


def _policies(cfg: StudyConfig, skill, demos, ks, preset):
    """Every policy of the study keyed by name (condition 1: one replay per demonstration,
    ``"1:<m>"``), the replays' start poses, and the windowed demo times and stiffness."""
    from hsmmgmr import policies
    from hsmmgmr.robots.rollout import trajectory_policy

    horizon = HORIZON_FACTOR * float(np.max(skill.durations_))
    times, kw, qw = [], [], []
    for m, (d, k) in enumerate(zip(demos, ks, strict=True)):
        t = d.time - d.time[0]
        t0, t1 = skill.windows_[m]
        sel = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
        times.append(t[sel] - t0)
        kw.append(np.asarray(k)[sel])
        qw.append(np.asarray(d.q)[sel])
    pols, q0s = {}, {}
    for c in cfg.conditions:
        if c == "1":
            continue
        base, _, variant = c.partition("-")
        pols[c] = policies.make_policy(
            "1" if c == "const" else base,
            skill,
            times=times,
            ks=kw,
            k_high=np.asarray(preset.k_max),
            seed=cfg.seed,
            horizon=horizon,
            # the paper's conditions keep eq. 20 whatever the skill's default is (a sweep's
            # `reproduction` setting changes it; the -lqt conditions always track)
            reproduction="lqt" if variant == "lqt" else cfg.reproduction,
        )
    for m in range(len(demos)):
        # the measured path of demo m, time-indexed, under libfranka's stiffness
        pols[f"1:{m}"] = trajectory_policy(times[m], qw[m], np.asarray(LIBFRANKA_K))
        q0s[f"1:{m}"] = qw[m][0]
    return pols, q0s, times, kw


def _jobs_for_seed(cfg: StudyConfig, seed: int, task0, n_demos: int, q0s: dict) -> list[dict]:
    """Every (trial, condition) rollout of one seed, with its scene, start pose and hold."""
    sweep = []
    if cfg.sweep and "1" in cfg.conditions and cfg.task == "button":
        for g in GAIN_SWEEP:
            tag = "1" if g == 1.0 else f"1x{g:g}"
            if g != 1.0:
                sweep.append((tag, g, False))
            sweep.append((f"{tag}-low", g, True))
    jobs = []
    for i in range(cfg.trials):
        task_i = task0.randomised(np.random.default_rng([seed, 7919, i]))
        hr = np.random.default_rng([seed, 4099, i])
        hold = (float(hr.uniform(*HOLD_START_S)), float(hr.uniform(*HOLD_DURATION_S)))
        replay = f"1:{i % n_demos}"
        runs = []
        for c in cfg.conditions:
            if c == "1":
                runs.append(("1", replay, 1.0, task_i, None))
            else:
                low = c in ("4", "4-lqt")
                runs.append((c, c, None, perturbed(task_i) if low else task_i, None))
        for tag, g, low in sweep if i < SWEEP_TRIALS else ():
            runs.append((tag, replay, g, perturbed(task_i) if low else task_i, None))
        for c in cfg.hold:
            if c in cfg.conditions:
                runs.append((f"{c}-hold", c, None, task_i, hold))
        for name, pkey, gain, task_c, h in runs:
            meta = {"trial": i, "seed": [seed, 7919, i]}
            if h is not None:
                meta["hold_s"] = list(h)
            if pkey.startswith("1:"):
                # kinesthetic replay: the robot starts where the replayed demonstration did
                meta["replayed_demo"] = int(pkey[2:])
            jobs.append(
                {
                    "condition": name,
                    "policy": pkey,
                    "gain": gain,
                    "task": task_c,
                    "q0": q0s[pkey] if pkey in q0s else np.asarray(task_c.q_start),
                    "hold": h,
                    "meta": meta,
                    "keep_log": i == 0,
                }
            )
    return jobs


def report_rollout(r: dict, done: int, total: int, t_start: float) -> None:
    """The progress line of a finished rollout."""
    st = r["stats"]
    # trial indices as in results.json, the CSV tables and the figures (0-based)
    _log(
        f"[{r['tag']}] trial {st['trial']:>2} {r['condition']:>8}: "
        f"{'success' if st['success'] else 'FAIL   '} peak F {st['peak_force_n']:6.2f} N "
        f"({done}/{total}, {time.perf_counter() - t_start:5.1f} s)"
    )


def _run_jobs(jobs: list[dict], states: dict, n_jobs, t_start: float) -> list:
    """Run the rollouts on an executor (``n_jobs``: one, or a worker count for the process
    pool; 1: in this process) and return their results in job order.

    ``states``: each seed's worker state (policies, references, ...) by the jobs' ``"state"``
    key. On Ctrl-C the pending rollouts are cancelled, the running ones finish (a second
    Ctrl-C stops waiting for them) and :class:`StudyInterrupted` carries the finished
    rollouts, in job order.
    """
    from experiments.executor import make_executor

    ex = make_executor("process", n_jobs) if isinstance(n_jobs, int) else n_jobs
    try:
        shared = ex.share(states)
        tasks = [ex.submit(_run_job, j, shared=shared) for j in jobs]
        out = []
        try:
            for t in tasks:
                while not t.done():
                    ex.wait([t])
                out.append(t.result())
                report_rollout(out[-1], len(out), len(jobs), t_start)
        except KeyboardInterrupt:
            _log(
                "interrupted: pending rollouts cancelled, waiting for the running ones "
                "(Ctrl-C again to stop waiting)"
            )
            try:
                ex.stop(wait=True)
            except KeyboardInterrupt:
                ex.stop(wait=False)
            finished = [
                t.result()
                for t in tasks[len(out) :]
                if t.done() and not t.cancelled() and t.exception() is None
            ]
            raise StudyInterrupted(out + finished) from None
        except BaseException:
            ex.stop(wait=False)  # a failed rollout: stop the others
            raise
    finally:
        if ex is not n_jobs:
            ex.close()
    return out


def _n_jobs(cfg: StudyConfig) -> int:
    if cfg.jobs and cfg.jobs > 0:
        return int(cfg.jobs)
    return max(1, os.cpu_count() or 1)


def study_preset(cfg: StudyConfig):
    """The task's stiffness limits of eq. 10 (:data:`hsmmgmr.emg.stiffness.PRESETS`), K_max
    times ``cfg.k_max_scale`` (1: the preset itself)."""
    from hsmmgmr.emg.stiffness import PRESETS

    preset = PRESETS[cfg.task]
    if cfg.k_max_scale == 1.0:
        return preset
    return dataclasses.replace(preset, k_max=cfg.k_max_scale * np.asarray(preset.k_max))


def prepare_seed(cfg: StudyConfig, seed: int, out: Path) -> dict:
    """Everything of one seed before its rollouts: demonstrations, stiffness, training, the
    policies and the rollout jobs (picklable: a worker process can run it)."""
    from hsmmgmr.robots.model import panda_model
    from hsmmgmr.robots.panda import Panda
    from hsmmgmr.robots.teacher import record_demonstrations
    from hsmmgmr.skill import Skill, stiffness_from_emg

    timings = {}
    tag = f"{cfg.task} seed {seed}"
    task0 = make_task(cfg.task)
    _log(f"[{tag}] recording {cfg.n_demos} demonstrations with the simulated teacher")
    tic = time.perf_counter()
    demo_dir = out / "demos" if len(cfg.seeds) == 1 else out / f"seed_{seed}" / "demos"
    demos = record_demonstrations(task0, cfg.n_demos, seed=seed, out_dir=demo_dir)
    timings["demonstrations_s"] = time.perf_counter() - tic

    _log(f"[{tag}] stiffness from sEMG (calibration: {demo_dir}/calibration_*.csv)")
    tic = time.perf_counter()
    panda = Panda()
    preset = study_preset(cfg)
    ks, calibration = stiffness_from_emg(
        demos,
        preset=preset,
        calibration_rest=demo_dir / "calibration_rest.csv",
        calibration_mvc=demo_dir / "calibration_mvc.csv",
        jacobian=panda.jacobian,
        return_calibration=True,
    )
    k_teacher_dev = [
        float(np.sqrt(np.mean((k - d.k) ** 2)))
        for k, d in zip(ks, demos, strict=True)
        if d.k is not None
    ]
    timings["stiffness_s"] = time.perf_counter() - tic
    _log(
        f"[{tag}] training the HSMMs: K={cfg.states_motion} on [q, dq], "
        f"K={cfg.states_stiffness} on [q, k], up to {cfg.n_iter} EM iterations"
    )
    tic = time.perf_counter()
    skill = Skill(
        n_states_motion=cfg.states_motion,
        n_states_stiffness=cfg.states_stiffness,
        n_iter=cfg.n_iter,
        seed=seed,
        var_floor=cfg.var_floor,
        reg_covar=cfg.reg_covar,
    ).fit(
        demos,
        stiffness=ks,
        progress=_log,
        reference=cfg.reference,
        calibration=calibration,
        robot=panda_model(),
    )
    skill.save(demo_dir.parent / "skill.npz")
    timings["training_s"] = time.perf_counter() - tic

    pols, q0s, _, _ = _policies(cfg, skill, demos, ks, preset)
    refs = demo_references(demos, ks, panda, skill.windows_)
    axis, joint = task_axis(cfg.task), paper_joint(cfg.task)
    duration = cfg.duration if cfg.duration is not None else float(task0.duration)
    if cfg.quick:
        duration = min(duration, max(2.5, 1.1 * float(np.max(skill.durations_))))
    demo_stats = demo_statistics(refs, joint)
    k_stiff = stiff_threshold(refs, joint)
    f_cap = FRAGILE_FACTOR * demo_stats["peak_force_max_n"] if cfg.task == "button" else None
    state = {
        "policies": pols,
        "refs": refs,
        "axis": axis,
        "joint": joint,
        "k_stiff": k_stiff,
        "f_cap": f_cap,
        "duration": duration,
    }
    jobs = _jobs_for_seed(cfg, seed, task0, len(demos), q0s)
    for j in jobs:
        j["state"], j["tag"] = seed, tag
    return {
        "seed": seed,
        "tag": tag,
        "skill": skill,
        "demos": demos,
        "ks": ks,
        "refs": refs,
        "pols": pols,
        "state": state,
        "jobs": jobs,
        "demo_stats": demo_stats,
        "k_stiff": k_stiff,
        "f_cap": f_cap,
        "duration": duration,
        "timings": timings,
        "k_teacher_dev": k_teacher_dev,
    }


def finish_seed(prep: dict, results: list, interrupted: bool, trials_s: float) -> dict:
    """One seed's summary from its :func:`prepare_seed` and its rollouts (in job order)."""
    per_cond: dict = {}
    examples = {}
    for r in results:
        per_cond.setdefault(r["condition"], []).append(r["stats"])
        if r["log"] is not None:
            examples[r["condition"]] = r["log"]
    return {
        "seed": prep["seed"],
        "skill": prep["skill"],
        "demos": prep["demos"],
        "ks": prep["ks"],
        "refs": prep["refs"],
        "pols": prep["pols"],
        "per_cond": per_cond,
        "examples": examples,
        "demo_stats": prep["demo_stats"],
        "k_stiff": prep["k_stiff"],
        "f_cap": prep["f_cap"],
        "duration": prep["duration"],
        "timings": {**prep["timings"], "trials_s": trials_s},
        "k_teacher_dev": prep["k_teacher_dev"],
        "condition_1_stiffness": np.vstack(prep["ks"]).mean(axis=0),
        "interrupted": interrupted,
    }


def run_seed(cfg: StudyConfig, seed: int, out: Path, t_start: float) -> dict:
    """Demonstrations, stiffness, training and every rollout of one seed."""
    prep = prepare_seed(cfg, seed, out)
    n_jobs = _n_jobs(cfg)
    _log(
        f"[{prep['tag']}] {len(prep['jobs'])} rollouts of {prep['duration']:g} s in "
        f"{n_jobs} process(es)"
    )
    tic = time.perf_counter()
    try:
        results = _run_jobs(prep["jobs"], {seed: prep["state"]}, n_jobs, t_start)
        interrupted = False
    except StudyInterrupted as exc:
        results, interrupted = exc.done, True
    return finish_seed(prep, results, interrupted, time.perf_counter() - tic)


def run_seeds_parallel(cfg: StudyConfig, out: Path, t_start: float, executor=None) -> list[dict]:
    """Every seed of ``cfg`` on an executor (default: the process pool of ``cfg.jobs``): the
    seeds' preparations (recording and training) are tasks side by side, then all their
    rollouts share the workers (:func:`experiments.cells.run_cells`). The numbers are those
    of :func:`run_seed` one seed after the other (tested)."""
    from experiments.cells import run_cells
    from experiments.executor import make_executor

    ex = executor if executor is not None else make_executor("process", _n_jobs(cfg))
    got: list = []
    try:
        run_cells([(cfg, out)], ex, lambda i, per_seed, intr, t0: got.extend(per_seed))
    finally:
        if executor is None:
            ex.close()
    return got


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


def make_study_executor(cfg: StudyConfig):
    """The executor of ``cfg`` (``executor``, ``jobs``, ``address``), without a warm start
    (the entry points add it: :func:`experiments.executor.from_args`)."""
    from experiments.executor import make_executor

    return make_executor(cfg.executor, cfg.jobs, cfg.address)


def run_study(cfg: StudyConfig, out_dir: str | Path, executor=None) -> dict:
    """Run the whole study of one task; write results into ``out_dir``; return the results.

    ``executor``: where the seeds' preparations and the rollouts run
    (:mod:`experiments.executor`; default: :func:`make_study_executor`, closed at the end).
    The results are the same for every executor and worker count."""
    from experiments.cells import run_cells

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ex = executor if executor is not None else make_study_executor(cfg)
    got: dict = {}

    def on_cell(i, per_seed, interrupted, t_start):
        got["results"] = write_study(cfg, out, per_seed, interrupted, t_start, ex)

    t_start = time.perf_counter()
    try:
        try:
            run_cells([(cfg, out)], ex, on_cell)
        except KeyboardInterrupt:  # before any task was submitted
            on_cell(0, [], True, t_start)
    finally:
        if executor is None:
            ex.close()
    return got["results"]


def write_study(
    cfg: StudyConfig, out: Path, per_seed: list, interrupted: bool, t_start: float, executor
) -> dict:
    """The statistics, paired tests, results.json, CSV tables and figures of one study from
    its seeds' :func:`finish_seed` summaries; returns the results."""
    from experiments import report

    interrupted = interrupted or any(s["interrupted"] for s in per_seed)
    per_seed = [s for s in per_seed if s["per_cond"]]
    if interrupted:
        _log(f"[{cfg.task}] interrupted: writing the finished trials, marked partial")
    if not per_seed:
        results = {
            "task": cfg.task,
            "partial": True,
            "settings": {"seeds": list(cfg.seeds), "trials": cfg.trials, "quick": cfg.quick},
            "conditions": {},
            "paired_tests": [],
            "timings": {"total_s": time.perf_counter() - t_start},
        }
        report.write_results(out, results)
        return results
    first = per_seed[0]
    names = []
    for s in per_seed:
        for c in s["per_cond"]:
            if c not in names:
                names.append(c)
    pooled = {c: [t for s in per_seed for t in s["per_cond"].get(c, [])] for c in names}
    conditions = {}
    for c in names:
        entry = report.aggregate_condition(pooled[c], describe(c))
        entry["placement"] = {k: _share_summary(pooled[c], k) for k in PLACEMENT_KEYS}
        if any("fragile_success" in t for t in pooled[c]):
            n_ok = sum(bool(t.get("fragile_success")) for t in pooled[c])
            entry["fragile_success_rate"] = n_ok / len(pooled[c])
        entry["per_seed"] = {
            str(s["seed"]): {
                "success_rate": float(np.mean([t["success"] for t in s["per_cond"][c]])),
                "scc_paper_joint": report._nanmean_or_none(
                    [t["scc_paper_joint"] for t in s["per_cond"][c]]
                ),
                "mean_contact_stiffness_paper_joint": report._nanmean_or_none(
                    [t["mean_contact_stiffness_paper_joint"] for t in s["per_cond"][c]]
                ),
            }
            for s in per_seed
            if c in s["per_cond"]
        }
        conditions[c] = entry
    pairs = [
        (a, b)
        for a, b in (
            ("3", "2a"),
            ("3", "2b"),
            ("3", "const"),
            ("3", "1"),
            ("3-hold", "2a-hold"),
            ("3-hold", "2b-hold"),
            ("3-lqt", "3"),
            ("3-lqt-hold", "3-hold"),
            ("4-lqt", "4"),
        )
        if a in conditions and b in conditions
    ]
    tests = paired_tests(per_seed, pairs, "success")
    if cfg.task == "button":
        tests += paired_tests(per_seed, pairs, "fragile_success")
    skill = first["skill"]
    preset = study_preset(cfg)
    axis, joint = task_axis(cfg.task), paper_joint(cfg.task)
    results = {
        "task": cfg.task,
        # True when Ctrl-C stopped the study: the conditions hold the trials finished
        "partial": interrupted,
        "settings": {
            "n_demos": cfg.n_demos,
            "states_motion": cfg.states_motion,
            "states_stiffness": cfg.states_stiffness,
            "trials": cfg.trials,
            "seed": cfg.seed,
            "seeds": list(cfg.seeds),
            "n_iter": cfg.n_iter,
            "quick": cfg.quick,
            "rollout_duration_s": first["duration"],
            "policy_horizon_s": HORIZON_FACTOR * float(np.max(skill.durations_)),
            "motion_reference": skill.reference_,
            "reg_covar": skill.reg_covar,
            "var_floor": "phase_variance (auto)"
            if isinstance(cfg.var_floor, str) and cfg.var_floor == "auto"
            else cfg.var_floor,
            "reproduction": cfg.reproduction,
            "k_max_scale": cfg.k_max_scale,
            "trim_rest": skill.trim_rest,
            "windup_margin_rad": 0.05,
            "safety_nets": "off (speed_limit=None, joint_margin=None)",
            "dt_s": skill.dt_,
            "task_axis": "xyz"[axis],
            "stiffness_joint": joint + 1,
            "free_motion_force_threshold_n": FREE_MOTION_FORCE_N,
            "stiff_threshold_nm_per_rad": {str(s["seed"]): s["k_stiff"] for s in per_seed},
            "fragile_force_cap_n": {str(s["seed"]): s["f_cap"] for s in per_seed},
            "libfranka_k": list(LIBFRANKA_K),
            "libfranka_d": list(LIBFRANKA_D),
            "armature_kg_m2": list(ARMATURE),
            "gain_sweep": list(GAIN_SWEEP),
            "hold_start_s": list(HOLD_START_S),
            "hold_duration_s": list(HOLD_DURATION_S),
            "condition_1_stiffness": first["condition_1_stiffness"],
            "high_stiffness": np.asarray(preset.k_max),
            "log_likelihood_motion": skill.log_likelihood_motion_,
            "log_likelihood_stiffness": skill.log_likelihood_stiffness_,
            "emg_stiffness_vs_teacher_rmse_nm_per_rad": first["k_teacher_dev"],
            # how it ran (the only settings that differ between executors and worker counts)
            "jobs": executor.n_workers,
            "executor": executor.name,
        },
        "paper": report.PAPER.get(cfg.task, {}),
        "demonstrations": first["demo_stats"],
        "demonstrations_per_seed": {str(s["seed"]): s["demo_stats"] for s in per_seed},
        "conditions": conditions,
        "paired_tests": tests,
    }
    timings = {f"seed_{s['seed']}": s["timings"] for s in per_seed}
    if cfg.figures and not interrupted:
        tic = time.perf_counter()
        try:
            from experiments import figures

            results["figures"] = [
                str(p.name)
                for p in figures.make_figures(
                    out,
                    cfg,
                    skill,
                    first["demos"],
                    first["ks"],
                    first["refs"],
                    first["examples"],
                    first["pols"],
                    results,
                )
            ]
        except Exception as exc:  # noqa: BLE001 - a figure must not lose the numbers
            print(f"[{cfg.task}] figures failed: {exc!r}", file=sys.stderr)
            results["figures_error"] = repr(exc)
        timings["figures_s"] = time.perf_counter() - tic
    timings["total_s"] = time.perf_counter() - t_start
    results["timings"] = timings
    report.write_results(out, results)
    return results


def _seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise ValueError(f"--seeds must be comma-separated integers, got {text!r}") from None
    if not seeds:
        raise ValueError("--seeds is empty")
    return seeds


def main_for(task: str, argv=None) -> int:
    """Command line of ``python -m experiments.button_press`` / ``experiments.box_push``."""
    import argparse

    from experiments import report

    ap = argparse.ArgumentParser(
        prog=f"python -m experiments.{'button_press' if task == 'button' else 'box_push'}",
        description=f"The paper's {task} study, simulated end to end: record demonstrations with "
        "sEMG, extract stiffness, train the two HSMMs, run conditions 1 (kinesthetic replay "
        "under stiff position control, with a gain sweep), const, 2a, 2b, 3, 4, high and the "
        "hold perturbation over seeded randomised trials and several seeds; write "
        "results.json, CSV tables and figures.",
    )
    ap.add_argument("--out", default=DEFAULT_OUT[task], help="output folder (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=None, help="run one seed only")
    ap.add_argument(
        "--seeds",
        default=None,
        help="comma-separated seeds, pooled with paired exact tests (default 0,1)",
    )
    ap.add_argument("--trials", type=int, default=None, help="trials per condition (default 20)")
    from experiments import executor as engines

    engines.add_jobs_argument(ap, "workers for the seeds' trainings and the rollouts")
    ap.add_argument("--quick", action="store_true", help="smoke-size run (2 demos, 2 trials)")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    ap.add_argument("--no-sweep", action="store_true", help="skip condition 1's gain sweep")
    ap.add_argument(
        "--reference",
        choices=("auto", "measured", "equilibrium"),
        default="auto",
        help="what the velocity model learns: the command reconstructed from the demos "
        "(auto/equilibrium, default) or the measured angles (ablation, docs/experiments.md)",
    )
    engines.add_arguments(ap)
    args = ap.parse_args(argv)
    if args.trials is not None and args.trials < 1:
        ap.error(f"--trials must be >= 1, got {args.trials}")
    try:
        seeds = _seeds(args.seeds) if args.seeds is not None else None
    except ValueError as exc:
        ap.error(str(exc))
    cfg = paper_config(task, quick=args.quick, trials=args.trials, seed=args.seed, seeds=seeds)
    cfg.figures = not args.no_figures
    cfg.reference = args.reference
    args.jobs = engines.default_jobs(args)
    cfg.jobs = args.jobs
    cfg.sweep = not args.no_sweep
    cfg.executor, cfg.address = args.executor, args.address
    ex = engines.from_args(args, ap)  # the warm start too (JAX's compilation cache)
    try:
        results = run_study(cfg, args.out, executor=ex)
    finally:
        ex.close()
    print()
    if results["conditions"]:
        print(report.format_tables(results))
        print()
    path = Path(args.out) / "results.json"
    if results.get("partial"):
        n = sum(c["trials"] for c in results["conditions"].values())
        print(f'interrupted: wrote {path} with the {n} finished rollouts ("partial": true)')
        return 130  # the shell's code for a process ended by SIGINT (128 + 2)
    print(f"wrote {path} ({results['timings']['total_s']:.0f} s)")
    return 0


#: Default output folders of the two studies (the README's commands).
DEFAULT_OUT = {"button": "results/button_press", "box": "results/box_push"}
