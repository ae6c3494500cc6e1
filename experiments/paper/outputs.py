"""The button and box study's outputs: the statistics, paired tests, ``results.json``, CSV
tables and figures of one study from its seeds' summaries (:func:`write_study`).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from experiments.paper.config import (
    ARMATURE,
    FREE_MOTION_FORCE_N,
    GAIN_SWEEP,
    HOLD_DURATION_S,
    HOLD_START_S,
    HORIZON_FACTOR,
    LIBFRANKA_D,
    LIBFRANKA_K,
    StudyConfig,
    _log,
    describe,
    study_preset,
)
from experiments.paper.metrics import PLACEMENT_KEYS, _share_summary, paired_tests
from experiments.tasks import paper_joint, task_axis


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
