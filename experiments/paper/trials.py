"""The button and box study's rollouts: the workers' state, one rollout of one condition in
one trial (:func:`_run_job`), the policies and the rollout jobs of a seed, and running them on
an executor (:mod:`experiments.executor`) in job order.
"""

from __future__ import annotations

import math
import os
import pickle
import time

import numpy as np

from experiments.paper.config import (
    ARMATURE,
    GAIN_SWEEP,
    HOLD_DURATION_S,
    HOLD_START_S,
    HORIZON_FACTOR,
    LIBFRANKA_D,
    LIBFRANKA_K,
    SWEEP_TRIALS,
    StudyConfig,
    _log,
    perturbed,
)
from experiments.paper.metrics import motion_scc, phase_lag, trial_statistics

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
