"""The tele-impedance study: jobs, summaries, paired comparisons, outputs and the command line
(``python -m experiments.teleimpedance_button``); the creep and estimator checks are in
:mod:`experiments.teleimpedance.checks`."""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from experiments.common import mean_interval, wilson_interval
from experiments.paired import paired_difference, paired_proportions
from experiments.teleimpedance import commands as C
from experiments.teleimpedance import metrics as M
from experiments.teleimpedance import operator as O
from experiments.teleimpedance import robot as R
from experiments.teleimpedance.checks import (  # noqa: F401  (re-exported: moved from here)
    CREEP_HOLD_S,
    CREEP_STIFFEN_AFTER_S,
    creep_check,
    estimator_check,
)
from hsmmgmr._atomic import atomic_write
from hsmmgmr.emg.state_observer import VisionStateModel

#: Conditions of the vision-state sensitivity (commands only, no rollout).
SENSITIVITY = {
    "latency_0.0_s": {"latency_s": 0.0},
    "latency_0.2_s": {"latency_s": 0.2},
    "latency_0.4_s": {"latency_s": 0.4},
    "latency_0.2_s_persistence_0.5": {"latency_s": 0.2, "persistence": 0.5},
}
#: Paired comparisons (a, b), reported as b - a on the same trials, per source.
PAIRS = (
    ("threshold", "fsm"),
    ("threshold_vision", "fsm_vision"),
    ("fsm_stable", "fsm"),
    ("fsm_vision_stable", "fsm_vision"),
    ("fsm", "fsm_vision"),
    ("raw", "fsm"),
    ("high", "fsm"),
    ("high", "fsm_vision"),
)
PAIRED_METRICS = (
    "reaction_delay_s",
    "release_delay_s",
    "spurious_changes",
    "free_motion_kz_n_per_m",
    "static_force_n",
    "trigger_time_s",
)
SUMMARY_METRICS = (
    "peak_force_n",
    "static_force_n",
    "static_margin_n",
    "free_motion_kz_n_per_m",
    "free_motion_joint_k_nm_per_rad",
    "reaction_delay_s",
    "release_delay_s",
    "spurious_changes",
    "probe_slide_mm",
)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


@dataclass
class Config:
    trials: int = 48
    seed: int = 0
    jobs: int = 1  # workers; 0: one per CPU core (or every CPU of the Ray cluster)
    executor: str = "process"  # experiments.executor.ENGINES
    address: str | None = None  # --executor ray: the running cluster to join
    quick: bool = False
    figures: bool = True
    out: Path = Path("results/teleimpedance")
    sources: tuple[str, ...] = O.SOURCES  # operator EMG sources to run

    def __post_init__(self) -> None:
        bad = [s for s in self.sources if s not in O.SOURCES]
        if bad or not self.sources:
            raise ValueError(
                f"sources must be a non-empty subset of {O.SOURCES}, got {self.sources}"
            )


def build_jobs(cfg: Config) -> list[dict]:
    """One job per trial and observation source (``None``: the constant conditions)."""
    jobs = []
    for i in range(cfg.trials):
        for s in (None, *cfg.sources):
            jobs.append({"source": s, "trial": i, "seed": cfg.seed, "keep": i == 3 % cfg.trials})
    return jobs


def _keep(log, k_z, task) -> dict:
    sel = slice(None, None, 2)  # 100 Hz is enough for the figures
    return {
        "time": log.time[sel],
        "force": log.force_norm[sel],
        "depth_mm": 1e3 * (task.button_pos[2] - log.object_pos[sel, 2]),
        "k_z": k_z,
    }


def run_job(job: dict) -> dict:
    """All conditions of one trial and source: rollouts, metrics, estimator scores and the
    command-level sensitivity of the vision conditions."""
    trial, seed, source = job["trial"], job["seed"], job["source"]
    params = R.task_params(trial, seed)
    plan = O.operator_plan(trial, seed, params)
    if source is None:
        cmds = {"low": np.full(plan.n_samples, R.K_LOW), "high": np.full(plan.n_samples, R.K_HIGH)}
        info: dict = {}
        conds = C.CONSTANT
    else:
        cmds = C.operator_commands(source, trial, seed)
        info = cmds["info"]
        conds = tuple(c for c in C.CONDITIONS if c not in C.CONSTANT)
    stats, keep, done = [], {}, {}
    for cond in conds:
        k_z = cmds[cond]
        key = k_z.tobytes()
        if key not in done:  # identical commands give identical rollouts
            done[key] = R.run_rollout(params, k_z, O.EMG_FS, plan.duration)
        log, task = done[key]
        st = M.trial_metrics(log, k_z, plan, params, uses_emg=source is not None)
        st.update(condition=cond, source=source or "none", trial=trial, **info)
        stats.append(st)
        if job.get("keep"):
            keep[cond] = _keep(log, k_z, task)
    out = {"stats": stats, "keep": keep, "source": source, "trial": trial}
    if source is not None:
        obs = cmds["vision_obs"]
        out["vision"] = {
            "true_activated": obs.true_activated,
            "activated": obs.activated,
            "true_temporal": obs.true_temporal,
            "temporal": obs.temporal,
        }
        out["sensitivity"] = sensitivity(cmds, plan, params, trial, seed, source)
    return out


def sensitivity(cmds: dict, plan, params, trial: int, seed: int, source: str) -> dict:
    """Command metrics of the vision conditions for the variants of :data:`SENSITIVITY`
    (the same true states and error draws' seed; free motion up to the nominal contact)."""
    out = {}
    cal = cmds["calibration"]
    for name, kw in SENSITIVITY.items():
        rng = np.random.default_rng([seed, 4242, trial, O.SOURCES.index(source)])
        c = C.stiffness_commands(
            cmds["a"], cmds["a_offline"], O.EMG_FS, cal, rng, VisionStateModel(**kw)
        )
        out[name] = {
            cond: M.command_metrics(c[cond], plan, params.contact_time)
            for cond in ("threshold_vision", "fsm_vision", "fsm_vision_stable")
        }
    return out


def _stat(values: list) -> dict | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    if not v:
        return None
    m, lo, hi = mean_interval(v)
    return {"mean": m, "ci95": [lo, hi], "n": len(v)}


def _summary(trials: list[dict]) -> dict:
    n = len(trials)
    s = sum(t["success"] for t in trials)
    out = {
        "trials": n,
        "successes": int(s),
        "success_rate": s / n,
        "success_ci95": list(wilson_interval(int(s), n)),
        "successes_on_transient": int(sum(t["success_on_transient"] for t in trials)),
        "static_force_reaches_needed": int(sum(t["static_margin_n"] >= 0 for t in trials)),
    }
    for key in SUMMARY_METRICS:
        out[key] = _stat([t.get(key) for t in trials])
    out["never_stiffened"] = int(
        sum(1 for t in trials if t["source"] != "none" and t["reaction_delay_s"] is None)
    )
    bursts = [t["burst_followed"] for t in trials if "burst_followed" in t]
    out["bursts_followed"] = f"{sum(bursts)}/{len(bursts)}" if bursts else None
    return out


def _by_key(trials: list[dict]) -> dict[str, list[dict]]:
    groups: dict[str, list] = {}
    for t in sorted(trials, key=lambda t: t["trial"]):
        key = t["condition"] if t["source"] == "none" else f"{t['condition']}/{t['source']}"
        groups.setdefault(key, []).append(t)
    return groups


def paired_comparisons(groups: dict[str, list[dict]]) -> dict:
    """Every pair of :data:`PAIRS` per source: success (Newcombe interval, McNemar) and the
    continuous metrics (t interval of the mean difference, Wilcoxon), b - a."""
    out = {}
    for src in O.SOURCES:
        for a, b in PAIRS:
            ka = a if a in C.CONSTANT else f"{a}/{src}"
            kb = b if b in C.CONSTANT else f"{b}/{src}"
            if ka not in groups or kb not in groups:
                continue
            ta, tb = groups[ka], groups[kb]
            if [t["trial"] for t in ta] != [t["trial"] for t in tb]:
                raise RuntimeError(f"{ka} and {kb} are not on the same trials")
            entry = {"a": ka, "b": kb, "success": paired_proportions(
                [t["success"] for t in ta], [t["success"] for t in tb])}  # fmt: skip
            for m in PAIRED_METRICS:
                entry[m] = paired_difference([t.get(m) for t in ta], [t.get(m) for t in tb])
            out[f"{kb} - {ka}"] = entry
    return out


def sensitivity_summary(results: list[dict]) -> dict:
    """Mean command metrics of the vision conditions per variant and source."""
    out: dict = {}
    for src in O.SOURCES:
        rs = [r for r in results if r["source"] == src]
        for name in SENSITIVITY:
            for cond in ("threshold_vision", "fsm_vision", "fsm_vision_stable"):
                rows = [r["sensitivity"][name][cond] for r in rs]
                entry = {
                    k: _stat([row.get(k) for row in rows])
                    for k in ("reaction_delay_s", "release_delay_s", "spurious_changes",
                              "free_motion_kz_n_per_m")
                }  # fmt: skip
                b = [row["burst_followed"] for row in rows if "burst_followed" in row]
                entry["bursts_followed"] = f"{sum(b)}/{len(b)}" if b else None
                out.setdefault(src, {}).setdefault(name, {})[cond] = entry
    return out


def _static_ratio(groups: dict) -> dict | None:
    """Static force over the commanded K_HIGH x depth in the ``high`` condition."""
    hs = groups.get("high")
    return _stat([t["static_force_n"] / t["commanded_force_n"] for t in hs]) if hs else None


def run_study(cfg: Config, executor=None) -> dict:
    """Run every condition and source; write results.json, CSV tables and figures.

    ``executor``: where the trials run (:mod:`experiments.executor`; default: ``cfg``'s
    ``executor``/``jobs``/``address``, closed at the end); the same results on every one."""
    from experiments.executor import make_executor

    ex = executor if executor is not None else make_executor(cfg.executor, cfg.jobs, cfg.address)
    try:
        return _run_study(cfg, ex)
    finally:
        if executor is None:
            ex.close()


def _run_study(cfg: Config, ex) -> dict:
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs = build_jobs(cfg)
    n_jobs = ex.n_workers
    _log(f"[teleimpedance] {cfg.trials} trials x (2 constant + {len(cfg.sources)} source(s) x 7 "
         f"EMG conditions) on {n_jobs} {ex.name} worker(s)")  # fmt: skip
    res = []

    def report(r):
        ok = sum(s["success"] for s in r["stats"])
        _log(f"[teleimpedance] trial {r['trial']:>3} {r['source'] or 'constant':>8}: "
             f"{ok}/{len(r['stats'])} pressed ({len(res)}/{len(jobs)}, "
             f"{time.perf_counter() - t0:5.1f} s)")  # fmt: skip

    # in job order, as the process pool's map gave them: the tables do not depend on the
    # executor or the worker count
    tasks = [ex.submit(run_job, j) for j in jobs]
    try:
        for t in tasks:
            res.append(t.result())
            report(res[-1])
    except BaseException:
        ex.stop(wait=False)
        raise
    t_roll = time.perf_counter() - t0
    trials = [s for r in res for s in r["stats"]]
    groups = _by_key(trials)
    conditions = {}
    for key, ts in groups.items():
        c = ts[0]["condition"]
        entry = {"condition": c, "source": ts[0]["source"], "description": C.DESCRIPTIONS[c]}
        entry.update(_summary(ts))
        entry["per_scenario"] = {
            sc: _summary([t for t in ts if t["scenario"] == sc])
            for sc in O.SCENARIOS
            if any(t["scenario"] == sc for t in ts)
        }
        conditions[key] = entry
    tic = time.perf_counter()
    creep = creep_check()
    t_creep = time.perf_counter() - tic
    ops = C.operators(cfg.seed)
    v = C.VISION
    results = {
        "study": "teleimpedance_button (seed 000, section IV-C, Fig. 10)",
        "settings": {
            "trials": cfg.trials,
            "seed": cfg.seed,
            "quick": cfg.quick,
            "jobs": n_jobs,
            "executor": ex.name,
            "sources": cfg.sources,
            "task_ranges": R.TASK_RANGES,
            "nominal_task": R.nominal_task_params().asdict(),
            "start_height_m": R.HEIGHT,
            "hold_after_press_s": R.HOLD_AFTER_PRESS_S,
            "after_release_s": R.AFTER_RELEASE_S,
            "noslip_iterations": R.NOSLIP_ITERATIONS,
            "k_low_n_per_m": R.K_LOW,
            "k_high_n_per_m": R.K_HIGH,
            "k_rot_nm_per_rad": R.K_ROT,
            "joint_k_min": R.LIMITS.k_min,
            "joint_k_max": R.LIMITS.k_max,
            "button_geometry": {k: x for k, x in R.ESTOP.items()
                                if k not in ("spring_preload", "trigger_force")},  # fmt: skip
            "emg_fs_hz": O.EMG_FS,
            "envelope": O.ENVELOPE_KIND,
            "delta_act": O.DELTA_ACT,
            "slope_half_window": O.SLOPE_HALF_WINDOW,
            "fsm_ramp_s": C.FSM_RAMP_S,
            "fsm_confirm_samples": C.FSM_CONFIRM,
            "fsm_confirm_increasing_samples": C.FSM_CONFIRM_INCREASING,
            "vision_model": {
                "rate_hz": v.rate_hz,
                "clip_frames": v.clip_frames,
                "clip_s": v.clip_s,
                "latency_s": v.latency_s,
                "persistence": v.persistence,
                "static_confusion": v.static_confusion,
                "temporal_confusion": v.temporal_confusion,
                "confirm_predictions": C.VISION_CONFIRM_PREDICTIONS,
                "confirm_increasing_predictions": C.VISION_CONFIRM_INCREASING_PREDICTIONS,
                "confirm_samples": v.confirm_samples(C.VISION_CONFIRM_PREDICTIONS, O.EMG_FS),
                "confirm_increasing_samples": v.confirm_samples(
                    C.VISION_CONFIRM_INCREASING_PREDICTIONS, O.EMG_FS
                ),
            },
            "scenarios": O.SCENARIO_SHIFT,
            "onset_jitter_s": O.ONSET_JITTER_S,
            "burst_start_fraction_of_contact_time": O.BURST_START_FRAC,
            "burst_s": O.BURST_S,
            "synth_level": O.LEVEL,
            "synth_calibration_level": O.CAL_LEVEL,
            "schmitt": M.SCHMITT,
            "static_window_s": M.STATIC_WINDOW_S,
            "calibration": {
                "synth": dataclasses.asdict(ops["synth"].calibration),
                **{f"myo/{s.name}": dataclasses.asdict(s.calibration)
                   for s in ops["myo"].sessions},
            },  # fmt: skip
        },
        "seed_paper": {
            "fig10": "FSM low -> increasing -> high while the subject grips at contact; the "
            "button is pushed (qualitative, one demonstration, no numbers)",
            "estimator": "MAPE: 10 fps, 4-frame (0.4 s) clips; Tables 1-2 (proposed)",
        },
        "conditions": conditions,
        "paired": paired_comparisons(groups),
        "static_over_commanded_high": _static_ratio(groups),
        "estimator_check": estimator_check(res),
        "vision_sensitivity": sensitivity_summary(res),
        "creep_check": creep,
        "per_trial": trials,
        "timings": {"rollouts_s": t_roll, "creep_check_s": t_creep},
    }
    if cfg.figures:
        tic = time.perf_counter()
        try:
            from experiments.teleimpedance.figures import make_figures

            results["figures"] = make_figures(out, res, results, cfg)
        except Exception as exc:  # noqa: BLE001 - a figure must not lose the numbers
            _log(f"[teleimpedance] figures failed: {exc!r}")
            results["figures_error"] = repr(exc)
        results["timings"]["figures_s"] = time.perf_counter() - tic
    results["timings"]["total_s"] = time.perf_counter() - t0
    write_results(out, results)
    return results


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


TRIAL_COLUMNS = (
    "condition", "source", "trial", "scenario", "success", "trigger_time_s", "peak_force_n",
    "static_force_n", "needed_force_n", "commanded_force_n", "static_margin_n", "peak_margin_n",
    "success_on_transient", "max_depth_mm", "contact_time_s", "probe_slide_mm",
    "free_motion_kz_n_per_m", "free_motion_joint_k_nm_per_rad", "reaction_delay_s",
    "release_delay_s", "spurious_changes", "burst_followed", "t_on_s", "t_off_s", "hold_s",
    "task_trigger_force", "task_spring_preload", "task_press_depth", "task_speed", "session",
)  # fmt: skip


def write_results(out: Path, results: dict) -> None:
    """``results.json``, ``table_conditions.csv`` (one row per condition/source),
    ``table_trials.csv`` (one row per rollout) and ``table_paired.csv``."""
    clean = _clean(results)
    with atomic_write(out / "results.json", "w") as fh:
        json.dump(clean, fh, indent=1, allow_nan=False)
    keys = ("peak_force_n", "static_margin_n", "free_motion_kz_n_per_m", "reaction_delay_s",
            "release_delay_s", "spurious_changes")  # fmt: skip
    with atomic_write(out / "table_conditions.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["condition", "trials", "success_rate", "success_lo", "success_hi",
                    "successes_on_transient",
                    *[f"{k}_{s}" for k in keys for s in ("mean", "lo", "hi")],
                    "never_stiffened", "bursts_followed"])  # fmt: skip
        for name, c in clean["conditions"].items():
            row = [name, c["trials"], c["success_rate"], *c["success_ci95"],
                   c["successes_on_transient"]]  # fmt: skip
            for k in keys:
                v = c[k]
                row += ["", "", ""] if v is None else [v["mean"], *v["ci95"]]
            w.writerow([*row, c["never_stiffened"], c["bursts_followed"] or ""])
    with atomic_write(out / "table_trials.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(TRIAL_COLUMNS), extrasaction="ignore")
        w.writeheader()
        for t in clean["per_trial"]:
            w.writerow(t)
    with atomic_write(out / "table_paired.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["comparison", "metric", "n", "mean_diff", "lo", "hi", "p"])
        for name, e in clean["paired"].items():
            s = e["success"]
            w.writerow([name, "success", s["n"], s["diff"], *s["diff_ci95"], s["mcnemar_p"]])
            for m in PAIRED_METRICS:
                d = e[m]
                if d is not None:
                    w.writerow([name, m, d["n"], d["mean_diff"], *d["diff_ci95"],
                                d["wilcoxon_p"]])  # fmt: skip


def format_table(results: dict) -> str:
    """The conditions and the main paired comparisons as printed text."""
    lines = [
        f"{'condition':<24} {'success':>17} {'transient':>9} {'static margin N':>20} "
        f"{'free k_z N/m':>18} {'delay s':>18} {'spurious':>17}"
    ]

    def f(v, fmt=".2f"):
        if v is None:
            return "-"
        return f"{v['mean']:{fmt}} [{v['ci95'][0]:{fmt}}, {v['ci95'][1]:{fmt}}]"

    for name, c in results["conditions"].items():
        lo, hi = c["success_ci95"]
        lines.append(
            f"{name:<24} {c['success_rate']:.2f} [{lo:.2f}, {hi:.2f}] "
            f"{c['successes_on_transient']:>9} {f(c['static_margin_n'], '.1f'):>20} "
            f"{f(c['free_motion_kz_n_per_m'], '.0f'):>18} {f(c['reaction_delay_s']):>18} "
            f"{f(c['spurious_changes']):>17}"
        )
    lines.append("paired (b - a, same trials): success [Newcombe 95 %], delay, spurious")
    for name, e in results["paired"].items():
        s = e["success"]
        parts = [f"success {s['diff']:+.2f} [{s['diff_ci95'][0]:+.2f}, {s['diff_ci95'][1]:+.2f}]"]
        for m in ("reaction_delay_s", "spurious_changes"):
            d = e[m]
            if d is not None:
                lo, hi = d["diff_ci95"]
                parts.append(f"{m} {d['mean_diff']:+.2f} [{lo:+.2f}, {hi:+.2f}]")
        lines.append(f"  {name:<38} " + "; ".join(parts))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m experiments.teleimpedance_button",
        description="Tele-impedance button press from sEMG activation states (seed 000, "
        "section IV-C): constant low / high stiffness, the raw envelope, a plain threshold and "
        "the FSM on EMG states and on the seed's vision-estimator model, with real Myo and "
        "synthetic operator EMG, on randomised e-stops; writes results.json, CSV tables and "
        "figures.",
    )
    ap.add_argument("--out", default="results/teleimpedance", help="output folder")
    ap.add_argument("--seed", type=int, default=0, help="study seed (default 0)")
    ap.add_argument("--trials", type=int, default=None, help="trials per condition (default 48)")
    from experiments import executor as engines

    engines.add_jobs_argument(ap)
    ap.add_argument("--quick", action="store_true", help="8 trials (two per scenario)")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    engines.add_arguments(ap)
    args = ap.parse_args(argv)
    args.jobs = engines.default_jobs(args)
    trials = args.trials if args.trials is not None else (8 if args.quick else 48)
    if trials < 1:
        ap.error(f"--trials must be >= 1, got {trials}")
    cfg = Config(
        trials=trials,
        seed=args.seed,
        jobs=args.jobs,
        quick=args.quick,
        figures=not args.no_figures,
        out=Path(args.out),
        executor=args.executor,
        address=args.address,
    )
    ex = engines.from_args(args, ap)  # the warm start too (JAX's compilation cache)
    try:
        results = run_study(cfg, executor=ex)
    finally:
        ex.close()
    print(format_table(results))
    print(f"wrote {cfg.out / 'results.json'} ({results['timings']['total_s']:.0f} s)")
    return 0
