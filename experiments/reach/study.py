"""The reach study: statistics, the run, outputs and the command line
(``python -m experiments.emg_reach``)."""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from experiments.common import mean_interval, wilson_interval
from experiments.paired import paired_difference, paired_proportions
from experiments.reach.assessment import _Robot, run_task, sample_targets
from experiments.reach.config import (
    CENTRE,
    CONTROL_DT,
    FS_EMG,
    PHYSICS_DT,
    THRESHOLD_RULES,
    TRAIN_CUES,
    ReachConfig,
    quick_config,
)
from experiments.reach.training import train
from hsmmgmr._atomic import atomic_write

FloatArray = NDArray[np.float64]

THRESHOLD_RULE_TEXT = {
    "train_f1": "per decoder, the threshold c maximising the F1 score of (grasp output > c) "
    "against the grasp label over its own training block (all 83 500 rows after the filter "
    "start-up; the permuted labels for a shuffled-label control)",
    "fixed": "the same fixed threshold (ReachConfig.fixed_threshold) for every decoder",
}


def success_curve(completion: list, t_grid: FloatArray) -> FloatArray:
    """Fraction of tasks completed within each time allowed (``None`` = not completed)."""
    done = np.array([np.inf if c is None else c for c in completion], dtype=np.float64)
    return (done[None, :] <= np.asarray(t_grid)[:, None]).mean(axis=1)


def direction_table(tasks: list) -> dict:
    """Completion time by the target's dominant signed axis and by X-Y azimuth octant
    (failed tasks count with their full duration, a lower bound)."""
    by_axis: dict[str, list] = {}
    by_oct: dict[str, list] = {}
    for t in tasks:
        d = np.asarray(t["direction"])
        j = int(np.argmax(np.abs(d)))
        key = ("+" if d[j] > 0 else "-") + "xyz"[j]
        time_s = t["completion_s"] if t["success"] else t["duration_s"]
        by_axis.setdefault(key, []).append(time_s)
        az = math.degrees(math.atan2(d[1], d[0])) % 360.0
        octant = f"{int(az // 45) * 45:03d}-{int(az // 45) * 45 + 45:03d}deg"
        by_oct.setdefault(octant, []).append(time_s)
    fmt = {k: {"n": len(v), "mean_s": float(np.mean(v))} for k, v in sorted(by_axis.items())}
    fo = {k: {"n": len(v), "mean_s": float(np.mean(v))} for k, v in sorted(by_oct.items())}
    return {"by_dominant_axis": fmt, "by_xy_octant": fo}


def summarise(tasks: list, cfg: ReachConfig) -> dict:
    """Per-condition statistics; every number finite (undefined ones are None)."""
    n = len(tasks)
    ok = [t for t in tasks if t["success"]]
    comp = [t["completion_s"] for t in ok]
    reach = [t["reach_s"] for t in tasks if t["reach_s"] is not None]
    lo, hi = wilson_interval(len(ok), n)
    under60 = [t for t in tasks if t["duration_s"] < 60.0]
    out = {
        "tasks": n,
        "successes": len(ok),
        "success_rate": len(ok) / n,
        "success_ci95": [lo, hi],
        "success_within_50s": float(success_curve([t["completion_s"] for t in tasks], [50.0])[0]),
        "completion_s_median": float(np.median(comp)) if comp else None,
        "completion_s_mean_ci95": list(mean_interval(comp)) if comp else None,
        "completion_s_max": float(np.max(comp)) if comp else None,
        "reach_s_mean": float(np.mean(reach)) if reach else None,
        "reached": len(reach),
        "false_grasps_per_task": float(np.mean([t["false_grasps"] for t in tasks])),
        "false_grasps_per_task_under_60s": (
            float(np.mean([t["false_grasps"] for t in under60])) if under60 else None
        ),
        "grasp_crossings_far_per_task": float(np.mean([t["grasp_crossings_far"] for t in tasks])),
        "direction": direction_table(tasks),
    }
    return out


def paired_time_test(a: list, b: list, max_task_s: float) -> dict:
    """Paired comparison of two conditions on the same targets (same order).

    Task time = completion time, or ``max_task_s`` for a target not grasped in time (a lower
    bound of its real time, so the difference is conservative when ``b`` fails more). Reports
    the mean of ``b - a`` with its 95 % t interval and the two-sided Wilcoxon signed-rank p.
    """
    import scipy.stats

    if [t["index"] for t in a] != [t["index"] for t in b]:
        raise ValueError("paired conditions must hold the same targets in the same order")
    ta = np.array([t["completion_s"] if t["success"] else max_task_s for t in a])
    tb = np.array([t["completion_s"] if t["success"] else max_task_s for t in b])
    diff = tb - ta
    m, lo, hi = mean_interval(diff)
    p = float(scipy.stats.wilcoxon(ta, tb).pvalue) if np.any(diff != 0) and diff.size > 1 else 1.0
    return {
        "n": int(diff.size),
        "mean_a_s": float(ta.mean()),
        "mean_b_s": float(tb.mean()),
        "mean_diff_s": m,
        "diff_ci95": [lo, hi],
        "wilcoxon_p": p,
        "success": paired_proportions([t["success"] for t in a], [t["success"] for t in b]),
        "false_grasps": paired_difference(
            [t["false_grasps"] for t in a], [t["false_grasps"] for t in b]
        ),
    }


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _run_shared(job: dict, state: dict) -> dict:
    """:func:`run_task` on a worker of the executor, ``state`` the study's shared state
    (unpickled once per worker): installed as :func:`_init_worker` does, once per state."""
    from experiments.reach import assessment

    if assessment._WORKER.get("_state") is not state:
        assessment._WORKER.clear()
        assessment._WORKER.update(state)
        assessment._WORKER["robot"] = _Robot()
        assessment._WORKER["_state"] = state
    return run_task(job)


def _run_tasks(jobs: list, state: dict, ex, t0: float) -> list:
    """The assessment tasks on executor ``ex``, results in job order (as the process pool's
    map gave them: the tables do not depend on the executor or the worker count)."""
    out = []

    def report(r):
        _log(
            f"[emg_reach] {r['decoder']:>11}/{r['session']:<7} target {r['index'] + 1:>2}: "
            f"{'grasped' if r['success'] else 'timeout'} "
            f"{(r['completion_s'] or r['duration_s']):6.1f} s, false grasps {r['false_grasps']} "
            f"({len(out)}/{len(jobs)}, {time.perf_counter() - t0:5.1f} s)"
        )

    shared = ex.share(state)
    tasks = [ex.submit(_run_shared, j, shared=shared) for j in jobs]
    try:
        for t in tasks:
            out.append(t.result())
            report(out[-1])
    except BaseException:
        ex.stop(wait=False)
        raise
    return out


def run_study(cfg: ReachConfig, out_dir: str | Path, executor=None) -> dict:
    """Train, assess every decoder x session on the same targets, write the outputs.

    ``executor``: where the training and the assessment tasks run
    (:mod:`experiments.executor`; default: ``cfg``'s ``executor``/``jobs``/``address``, closed
    at the end); the same results on every one."""
    from experiments.executor import make_executor

    ex = executor if executor is not None else make_executor(cfg.executor, cfg.jobs, cfg.address)
    try:
        return _run_study(cfg, out_dir, ex)
    finally:
        if executor is None:
            ex.close()


def _run_study(cfg: ReachConfig, out_dir: str | Path, ex) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    timings = {}
    # the training is a task of the same engine as the assessment (a worker of the pool or
    # the cluster; in this process for --jobs 1)
    tr = ex.submit(train, cfg).result()
    timings["training_s"] = time.perf_counter() - t0
    _log(f"[emg_reach] trained in {timings['training_s']:.1f} s; grasp thresholds "
         f"({cfg.threshold_rule}): {tr['thresholds']}")  # fmt: skip
    robot = _Robot()
    targets, rejected = sample_targets(
        cfg.targets,
        cfg.target_distance_m,
        CENTRE,
        np.random.default_rng([cfg.seed, 4]),
        robot.reachable,
    )
    def job(d: str, s: str, i: int) -> dict:
        # Same user noise for a target in every condition (paired comparison).
        return {"decoder": d, "session": s, "index": i, "target": targets[i],
                "seed": [cfg.seed, 5, i], "keep_traj": True}  # fmt: skip

    jobs = [job(d, s, i) for d in cfg.decoders for s in cfg.sessions for i in range(cfg.targets)]
    # the shuffled-label controls: nominal electrodes, the first control_targets targets
    n_ctrl = min(cfg.control_targets, cfg.targets)
    jobs += [job(d, "nominal", i) for d in cfg.controls for i in range(n_ctrl)]
    state = {
        "cfg": cfg,
        "decoders": tr["decoders"],
        "thresholds": tr["thresholds"],
        "patterns": tr["patterns"],
        "units_seed": tr["units_seed"],
        "norm_mean": tr["norm_mean"],
        "norm_scale": tr["norm_scale"],
        "gains": tr["gains"],
    }
    tic = time.perf_counter()
    tasks = _run_tasks(jobs, state, ex, t0)
    timings["assessment_s"] = time.perf_counter() - tic
    t_grid = np.arange(0.0, cfg.max_task_s + 1e-9, 1.0)
    conditions, curves = {}, {}
    names = [(d, s) for d in cfg.decoders for s in cfg.sessions]
    names += [(d, "nominal") for d in cfg.controls]
    for d, s in names:
        name = f"{d}/{s}"
        ts = sorted(
            (t for t in tasks if t["decoder"] == d and t["session"] == s),
            key=lambda t: t["index"],
        )
        if not ts:
            continue
        conditions[name] = summarise(ts, cfg)
        conditions[name]["threshold"] = tr["thresholds"][d]
        conditions[name]["offline"] = tr["offline"].get(name)
        curves[name] = success_curve([t["completion_s"] for t in ts], t_grid)
    by_cond = {
        n: sorted(
            (t for t in tasks if f"{t['decoder']}/{t['session']}" == n), key=lambda t: t["index"]
        )
        for n in conditions
    }
    pairs = [(f"{d}/nominal", f"{d}/drift") for d in cfg.decoders]
    pairs += [(f"nn/{s}", f"linear/{s}") for s in cfg.sessions]
    paired = {
        f"{b} - {a}": paired_time_test(by_cond[a], by_cond[b], cfg.max_task_s)
        for a, b in pairs
        if a in by_cond and b in by_cond
    }
    for c in cfg.controls:  # each decoder against the control on the control's targets
        for d in cfg.decoders:
            a, b = f"{d}/nominal", f"{c}/nominal"
            if a in by_cond and b in by_cond:
                m = len(by_cond[b])
                paired[f"{b} - {a}"] = paired_time_test(by_cond[a][:m], by_cond[b], cfg.max_task_s)
    results = {
        "study": "emg_reach (seed 003)",
        "settings": {
            **{k: v for k, v in asdict(cfg).items() if k not in ("user", "address")},
            "user": asdict(cfg.user),
            "fs_emg_hz": FS_EMG,
            "control_dt_s": CONTROL_DT,
            "physics_dt_s": PHYSICS_DT,
            "centre_m": list(CENTRE),
            "train_cues": list(TRAIN_CUES),
            "training_duration_s": len(tr["plan"]["velocity"]) * CONTROL_DT,
            "rejected_target_draws": rejected,
            "jobs": ex.n_workers,
            "executor": ex.name,
            "controller": "eq. 22, eigen damping, libfranka joint stiffness, FR3 armature",
        },
        "training": {
            "snr_db_per_channel": tr["snr_db"].tolist(),
            "snr_db_mean": float(np.mean(tr["snr_db"])),
            "spikes_per_s": tr["rec"]["spikes"] / (len(tr["rec"]["raw"]) / FS_EMG),
            "normalisation_mean": tr["norm_mean"].tolist(),
            "normalisation_scale": tr["norm_scale"].tolist(),
            "drift_gains": tr["gains"]["drift"].tolist() if "drift" in tr["gains"] else None,
            "fit": tr["fit_info"],
            "patterns": tr["patterns"].tolist(),
            "grasp_prevalence": tr["train_grasp_prevalence"],
        },
        "grasp_thresholds": {
            "rule": cfg.threshold_rule,
            "rule_text": THRESHOLD_RULE_TEXT[cfg.threshold_rule],
            **tr["thresholds"],
        },
        "offline": {
            "block": "a second, independent training block (same user, new noise)",
            "decoders": tr["offline"],
            "baselines": tr["offline_baselines"],
        },
        "seed_paper": {
            "success_near_100pct_after_s": 50,
            "half_of_targets_under_s": 30,
            "longest_task_s": {"SH": 363, "SV": 261},
            "targets_per_trial": 30,
            "trials_per_subject": 2,
            "false_grasps": "occur in many tasks; more in the second trial (Fig. 12)",
            "direction": "SH trial 2: +Y slower; SV: +X/-Y slower (Fig. 10)",
        },
        "conditions": conditions,
        "paired_time_tests": paired,
        "success_vs_time": {"t_s": t_grid.tolist(), **{k: v.tolist() for k, v in curves.items()}},
        "tasks": tasks,
    }
    if cfg.figures:
        tic = time.perf_counter()
        try:
            from experiments.reach.figures import make_figures

            results["figures"] = make_figures(out, results, tr)
        except Exception as exc:  # noqa: BLE001 - a figure must not lose the numbers
            _log(f"[emg_reach] figures failed: {exc!r}")
            results["figures_error"] = repr(exc)
        timings["figures_s"] = time.perf_counter() - tic
    timings["total_s"] = time.perf_counter() - t0
    results["timings"] = timings
    write_results(out, results)
    return results


def _clean(x):
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        if not math.isfinite(v):
            raise ValueError(f"non-finite number {v} in the results")
        return v
    return x


def write_results(out_dir: Path, results: dict) -> None:
    """``results.json`` and the CSV tables."""
    clean = _clean(results)
    with atomic_write(out_dir / "results.json", "w") as fh:
        json.dump(clean, fh, indent=1, allow_nan=False)
    with atomic_write(out_dir / "table_conditions.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "condition", "tasks", "successes", "success_rate", "ci_lo", "ci_hi",
                "success_within_50s", "completion_median_s", "completion_max_s", "reach_mean_s",
                "false_grasps_per_task", "grasp_crossings_far_per_task", "grasp_threshold",
                "offline_r2_velocity", "offline_grasp_accuracy", "offline_grasp_f1",
                "offline_grasp_auc",
            ]
        )  # fmt: skip
        for name, c in clean["conditions"].items():
            off = c.get("offline") or {}
            w.writerow(
                [
                    name, c["tasks"], c["successes"], c["success_rate"], *c["success_ci95"],
                    c["success_within_50s"], c["completion_s_median"], c["completion_s_max"],
                    c["reach_s_mean"], c["false_grasps_per_task"],
                    c["grasp_crossings_far_per_task"], c.get("threshold"),
                    off.get("r2_velocity_mean"), off.get("grasp_accuracy"), off.get("grasp_f1"),
                    off.get("grasp_auc"),
                ]
            )  # fmt: skip
    keys = ["decoder", "session", "index", "threshold", "success", "completion_s", "reach_s",
            "false_grasps",
            "false_grasps_before_60s", "grasps", "grasp_crossings_far", "final_distance_m",
            "duration_s"]  # fmt: skip
    with atomic_write(out_dir / "table_tasks.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*keys, "target_x", "target_y", "target_z", "dir_x", "dir_y", "dir_z"])
        for t in clean["tasks"]:
            w.writerow([t[k] for k in keys] + t["target"] + t["direction"])
    svt = clean["success_vs_time"]
    names = [k for k in svt if k != "t_s"]
    with atomic_write(out_dir / "table_success_vs_time.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_allowed_s", *names])
        for i, t in enumerate(svt["t_s"]):
            w.writerow([t, *(svt[n][i] for n in names)])




def format_table(results: dict) -> str:
    """The per-condition numbers, the offline scores beside the baselines and the paired
    comparisons, as printed at the end of a run."""
    lines = [
        f"{'condition':<20} {'thr':>5} {'grasped':>9} {'<=50s':>6} {'median s':>9} "
        f"{'false/task':>10}"
    ]
    for n, c in results["conditions"].items():
        med = c["completion_s_median"]
        lines.append(
            f"{n:<20} {c['threshold']:>5.2f} {c['successes']:>4}/{c['tasks']:<4} "
            f"{c['success_within_50s']:>6.2f} {(med if med is not None else float('nan')):>9.1f} "
            f"{c['false_grasps_per_task']:>10.2f}"
        )
    off = results["offline"]
    lines.append(f"offline ({off['block']}): R2 velocity, grasp accuracy / F1 / AUC")
    rows = dict(off["decoders"])
    for sess, b in off["baselines"].items():
        rows[f"always_no_grasp/{sess}"] = b["always_no_grasp"]
        rows[f"chance/{sess}"] = b["chance"]
    for n, o in rows.items():
        lines.append(
            f"  {n:<24} {o['r2_velocity_mean']:>6.2f} {o['grasp_accuracy']:>6.3f} "
            f"{o['grasp_f1']:>6.3f} {o['grasp_auc']:>6.3f}"
        )
    for name, t in results.get("paired_time_tests", {}).items():
        lo, hi = t["diff_ci95"]
        s = t["success"]
        lines.append(
            f"time {name}: {t['mean_diff_s']:+.1f} s [{lo:+.1f}, {hi:+.1f}], "
            f"Wilcoxon p = {t['wilcoxon_p']:.3g}; success {s['diff']:+.2f} "
            f"[{s['diff_ci95'][0]:+.2f}, {s['diff_ci95'][1]:+.2f}] (n = {t['n']})"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    """Command line: ``python -m experiments.emg_reach [--quick] [--out DIR] ...``."""
    ap = argparse.ArgumentParser(
        prog="python -m experiments.emg_reach",
        description="Seed 003 simulated: train an sEMG velocity + grasp decoder (2x10 tanh "
        "network by Levenberg-Marquardt, ridge baseline, shuffled-label control) on a simulated "
        "impaired user's cued imitation, set each decoder's grasp threshold on its training "
        "block, then reach 0.30 m targets with the Panda in MuJoCo, with nominal and drifted "
        "electrodes; write results.json, CSV tables and figures.",
    )
    ap.add_argument("--out", default="results/emg_reach", help="output folder")
    ap.add_argument("--seed", type=int, default=3, help="random seed (default 3)")
    ap.add_argument("--trials", type=int, default=None, help="targets per condition (30)")
    from experiments import executor as engines

    engines.add_jobs_argument(ap)
    ap.add_argument("--quick", action="store_true", help="smoke-size run (2 targets, 30 s each)")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    ap.add_argument(
        "--threshold-rule",
        choices=THRESHOLD_RULES,
        default="train_f1",
        help="grasp threshold per decoder: train_f1 (maximise F1 on its training block, "
        "default) or fixed (--fixed-threshold for all)",
    )
    ap.add_argument("--fixed-threshold", type=float, default=0.5, help="for --threshold-rule fixed")
    engines.add_arguments(ap)
    args = ap.parse_args(argv)
    args.jobs = engines.default_jobs(args)
    if args.trials is not None and args.trials < 1:
        ap.error(f"--trials must be >= 1, got {args.trials}")
    kw = {
        "seed": args.seed,
        "jobs": args.jobs,
        "executor": args.executor,
        "address": args.address,
        "figures": not args.no_figures,
        "threshold_rule": args.threshold_rule,
        "fixed_threshold": args.fixed_threshold,
    }
    if args.trials is not None:
        kw["targets"] = args.trials
    cfg = quick_config(**kw) if args.quick else ReachConfig(**kw)
    ex = engines.from_args(args, ap)  # the warm start too (JAX's compilation cache)
    try:
        results = run_study(cfg, args.out, executor=ex)
    finally:
        ex.close()
    print(format_table(results))
    print(f"wrote {Path(args.out) / 'results.json'} ({results['timings']['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
