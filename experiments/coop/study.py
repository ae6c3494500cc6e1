"""The cooperative-holding study (issue 11): conditions x seeded trials, statistics, outputs.

``run_study(cfg, out_dir)`` runs every condition of :data:`experiments.coop.sim.CONDITIONS`
over ``cfg.trials`` seeded trials (trial ``i``: same person, calibration, drift and noise under
every condition), in spawned worker processes, and writes ``results.json``, CSV tables and
figures (docs/cooperative_holding.md describes them).
"""

from __future__ import annotations

import csv
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from experiments.common import mean_interval
from experiments.coop.sim import (
    CONDITION_LABELS,
    CONDITIONS,
    LEARNERS,
    TASKS,
    SessionConfig,
    run_session,
)
from hsmmgmr._atomic import atomic_write

#: 3-D session: the seed's episode, nine trials of 2.5 s (section 4.3.1)
N_SEGMENTS_3D = 9
#: Per-trial metrics summarised with a 95 % interval over trials.
METRICS = (
    "rms_error_m",
    "rms_error_last_m",
    "final_error_m",
    "person_mean_force_n",
    "person_effort",
    "force_rmse_n",
    "force_r2",
    "input_rmse_n",
    "input_rmse_last_n",
    "reward_total",
    "force_rmse_z_n",
)


@dataclass
class StudyConfig:
    """What to run. ``task``: "1d" (section 3.3, 20 segments of 2 s) or "3d" (section 4.3,
    9 segments of 2.5 s: the seed's episode of nine 2.5-s trials). ``quick``: 6 trials of 14
    (1-D) or 9 (3-D) segments (the test-suite size)."""

    seed: int = 1
    trials: int = 10
    n_segments: int | None = None
    task: str = "1d"
    jobs: int = 1  # worker processes; 0: one per CPU core
    variant: str = "delay"
    figures: bool = True
    conditions: tuple[str, ...] = CONDITIONS

    @classmethod
    def make(
        cls,
        *,
        quick: bool = False,
        trials: int | None = None,
        seed: int | None = None,
        segments: int | None = None,
        **kw,
    ) -> StudyConfig:
        cfg = cls(**kw)
        if cfg.task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got {cfg.task!r}")
        if cfg.n_segments is None:
            cfg.n_segments = 20 if cfg.task == "1d" else N_SEGMENTS_3D
        if quick:
            cfg.trials, cfg.n_segments = 6, (14 if cfg.task == "1d" else N_SEGMENTS_3D)
        if trials is not None:
            cfg.trials = int(trials)
        if segments is not None:
            cfg.n_segments = int(segments)
        if seed is not None:
            cfg.seed = int(seed)
        if cfg.trials < 2:
            raise ValueError(f"trials must be >= 2 (an interval needs two), got {cfg.trials}")
        bad = [c for c in cfg.conditions if c not in CONDITIONS]
        if bad:
            raise ValueError(f"unknown condition(s) {bad}; valid: {CONDITIONS}")
        # the session's own checks (n_segments >= 3, the variant) before any work: the CLI
        # turns them into a usage error instead of a traceback from a worker
        cfg.session()
        return cfg

    def session(self) -> SessionConfig:
        return SessionConfig.for_task(self.task, n_segments=self.n_segments, variant=self.variant)


def _job(args: tuple) -> dict:
    condition, trial, seed, scfg, keep = args
    return run_session(condition, trial, seed, scfg, keep_log=keep)


def _n_jobs(cfg: StudyConfig) -> int:
    if cfg.jobs and cfg.jobs > 0:
        return int(cfg.jobs)
    return max(1, os.cpu_count() or 1)


def run_jobs(cfg: StudyConfig, log=print, executor=None) -> list[dict]:
    """Every (condition, trial) session, in job order whatever the executor
    (:mod:`experiments.executor`; default: an in-process run for ``jobs = 1``, else this
    machine's process pool of ``cfg.jobs`` workers); logs kept for trial 0."""
    from experiments.executor import make_executor

    scfg = cfg.session()
    jobs = [(c, i, cfg.seed, scfg, i == 0) for i in range(cfg.trials) for c in cfg.conditions]
    ex = executor if executor is not None else make_executor("process", _n_jobs(cfg))
    t0 = time.perf_counter()
    out = []
    try:
        tasks = [ex.submit(_job, j) for j in jobs]
        for t in tasks:
            out.append(t.result())
            _report(out[-1], len(out), len(jobs), t0, log)
    except BaseException:
        ex.stop(wait=False)
        raise
    finally:
        if executor is None:
            ex.close()
    return out


def _report(r: dict, done: int, total: int, t0: float, log) -> None:
    log(
        f"[coop] trial {r['trial']:>2} {r['condition']:>13}: load error RMS "
        f"{100 * r['rms_error_m']:5.2f} cm, force RMSE {r['force_rmse_n']:5.2f} N "
        f"({done}/{total}, {time.perf_counter() - t0:5.1f} s)"
    )


def _interval(x) -> dict:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"mean": None, "lo": None, "hi": None, "n": 0}
    m, lo, hi = mean_interval(x)
    return {"mean": m, "lo": lo, "hi": hi, "n": int(x.size)}


def _ok(*rows: dict) -> bool:
    return not any(r.get("diverged") for r in rows)


def _paired_vs_drift(by: dict, metric: str, learner: str | None) -> dict | None:
    """Paired drift-vs-fixed comparison over the trials where fixed, drift and ``learner``
    (if given) all completed, and the learner's recovery of the drift's loss on the same
    pairs. None with fewer than two pairs."""
    third = by[learner] if learner else by["drift"]
    rows = zip(by["fixed"], by["drift"], third, strict=True)
    p = np.array([(a[metric], b[metric], g[metric]) for a, b, g in rows if _ok(a, b, g)])
    if p.shape[0] < 2:
        return None
    loss = p[:, 1] - p[:, 0]
    d = {
        "drift_minus_fixed": _interval(loss),
        # scale-free paired effects: the drift's size differs a lot between trials
        "log_drift_over_fixed": _interval(np.log(p[:, 1] / p[:, 0])),
        "pairs": int(p.shape[0]),
        "learners": {},
    }
    if learner:
        gain = p[:, 1] - p[:, 2]
        d["learners"][learner] = {
            "pairs": int(p.shape[0]),
            "drift_minus_fixed": _interval(loss),  # the loss on this learner's own pairs
            "drift_minus_learner": _interval(gain),
            "log_drift_over_learner": _interval(np.log(p[:, 1] / p[:, 2])),
            "recovered_fraction": float(gain.mean() / loss.mean()) if loss.mean() else None,
            "recovered_fraction_per_trial": _interval(gain / loss),
        }
    return d


def _paired(by: dict, metric: str, base: str, other: str) -> dict:
    """``base`` minus ``other`` per trial (both completed): difference and log ratio."""
    rows = zip(by[base], by[other], strict=True)
    p = np.array([(a[metric], b[metric]) for a, b in rows if _ok(a, b)])
    if p.shape[0] < 2:
        return {"gpomdp_minus_learner": _interval([]), "log_gpomdp_over_learner": _interval([])}
    return {
        "pairs_vs_gpomdp": int(p.shape[0]),
        "gpomdp_minus_learner": _interval(p[:, 0] - p[:, 1]),
        "log_gpomdp_over_learner": _interval(np.log(p[:, 0] / p[:, 1])),
    }


def summarise_study(cfg: StudyConfig, runs: list[dict]) -> dict:
    """Per-condition intervals, learning curves and the paired drift/recovery comparison."""
    by = {
        c: sorted((r for r in runs if r["condition"] == c), key=lambda r: r["trial"])
        for c in cfg.conditions
    }
    conds = {}
    for c, rs in by.items():
        ok = [r for r in rs if not r.get("diverged")]
        conds[c] = {
            "label": CONDITION_LABELS[c],
            "trials": len(rs),
            "diverged": len(rs) - len(ok),
            "metrics": {m: _interval([r[m] for r in ok]) for m in METRICS},
            "rows": [{k: v for k, v in r.items() if k not in ("segments", "log")} for r in rs],
            "learning_curve": [
                {
                    "segment": s,
                    "reward": _interval([r["segments"][s]["reward"] for r in ok]),
                    "final_error_m": _interval([r["segments"][s]["final_error_m"] for r in ok]),
                    "axis": ok[0]["segments"][s]["axis"] if ok else None,
                    "rms_error_m": _interval([r["segments"][s]["rms_error_m"] for r in ok]),
                    "force_rmse_n": _interval([r["segments"][s]["force_rmse_n"] for r in ok]),
                }
                for s in range(cfg.n_segments)
            ],
        }
    comp = {}
    if all(c in by for c in ("fixed", "drift")):
        for metric in ("rms_error_last_m", "input_rmse_last_n", "rms_error_m"):
            d = _paired_vs_drift(by, metric, "drift+gpomdp" if "drift+gpomdp" in by else None)
            if d is None:
                continue
            if "drift+gpomdp" in by:  # condition 4 under its historical keys
                g = d["learners"]["drift+gpomdp"]
                d.update(
                    drift_minus_gpomdp=g["drift_minus_learner"],
                    log_drift_over_gpomdp=g["log_drift_over_learner"],
                    recovered_fraction=g["recovered_fraction"],
                    recovered_fraction_per_trial=g["recovered_fraction_per_trial"],
                )
            for c in LEARNERS:
                if c == "drift+gpomdp" or c not in by:
                    continue
                e = _paired_vs_drift(by, metric, c)
                if e is not None:
                    d["learners"][c] = e["learners"][c]
                    if "drift+gpomdp" in by:
                        d["learners"][c].update(_paired(by, metric, "drift+gpomdp", c))
            comp[metric] = d
    return {"conditions": conds, "comparison": comp}


def write_csv(results: dict, out: Path) -> list[Path]:
    """conditions.csv (metric intervals), trials.csv (per trial), learning_curve.csv."""
    paths = []
    p = out / "conditions.csv"
    with atomic_write(p, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["condition", "metric", "mean", "ci95_lo", "ci95_hi", "n"])
        for c, d in results["conditions"].items():
            for m, iv in d["metrics"].items():
                w.writerow([c, m, iv["mean"], iv["lo"], iv["hi"], iv["n"]])
    paths.append(p)
    p = out / "trials.csv"
    with atomic_write(p, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["condition", "trial", "diverged", *METRICS, "calib_r2_force_z", "wall_s"])
        for c, d in results["conditions"].items():
            for r in d["rows"]:
                w.writerow(
                    [c, r["trial"], bool(r.get("diverged"))]
                    + [r[m] for m in METRICS]
                    + [r["calib_r2_force_z"], r["wall_s"]]
                )
    paths.append(p)
    p = out / "learning_curve.csv"
    with atomic_write(p, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["condition", "segment", "axis", "quantity", "mean", "ci95_lo", "ci95_hi"])
        for c, d in results["conditions"].items():
            for row in d["learning_curve"]:
                for q in ("reward", "final_error_m", "rms_error_m", "force_rmse_n"):
                    iv = row[q]
                    w.writerow([c, row["segment"], row["axis"], q, iv["mean"], iv["lo"], iv["hi"]])
    paths.append(p)
    return paths


def format_tables(results: dict) -> str:
    """Plain-text table of the per-condition intervals and the paired comparison."""
    cols = [
        ("rms_error_m", "load err RMS cm", 100.0),
        ("rms_error_last_m", "last-third cm", 100.0),
        ("final_error_m", "final err cm", 100.0),
        ("person_mean_force_n", "person F N", 1.0),
        ("person_effort", "effort sum a^2", 1.0),
        ("force_rmse_n", "f_est RMSE N", 1.0),
        ("force_r2", "f_est R2", 1.0),
    ]
    lines = ["condition" + " " * 28 + " | ".join(f"{h:>22}" for _, h, _ in cols)]
    for _c, d in results["conditions"].items():
        cells = []
        for m, _, s in cols:
            iv = d["metrics"][m]
            if iv["mean"] is None:
                cells.append(f"{'-':>22}")
            else:
                cells.append(f"{s * iv['mean']:7.3f} [{s * iv['lo']:6.3f},{s * iv['hi']:6.3f}]")
        lines.append(f"{d['label']:<36} " + " | ".join(cells))

    def iv(x: dict, f: str = ".4f") -> str:
        if x["mean"] is None:
            return "-"
        return f"{x['mean']:{f}} [{x['lo']:{f}}, {x['hi']:{f}}]"

    for metric, d in results["comparison"].items():
        lines.append(
            f"{metric}: drift - fixed {iv(d['drift_minus_fixed'])} "
            f"(log ratio {iv(d['log_drift_over_fixed'], '.3f')}; {d['pairs']} pairs)"
        )
        for c, g in d.get("learners", {}).items():
            frac = g["recovered_fraction"]
            line = (
                f"  {c}: drift - learner {iv(g['drift_minus_learner'])} (log ratio "
                f"{iv(g['log_drift_over_learner'], '.3f')}); recovered "
                f"{'-' if frac is None else f'{100 * frac:.0f} %'} (per trial "
                f"{iv(g['recovered_fraction_per_trial'], '.2f')}; {g['pairs']} pairs)"
            )
            if "gpomdp_minus_learner" in g:
                line += (
                    f"; gpomdp - learner {iv(g['gpomdp_minus_learner'])} (log ratio "
                    f"{iv(g['log_gpomdp_over_learner'], '.3f')})"
                )
            lines.append(line)
    return "\n".join(lines)


def _jsonable(x):
    """NaN/inf become null (strict JSON); numpy scalars become Python numbers."""
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def run_study(cfg: StudyConfig, out_dir, log=print, executor=None) -> dict:
    """Run, summarise and write everything; returns the results dictionary. ``executor``:
    where the sessions run (:mod:`experiments.executor`; default: :func:`run_jobs`'s); the
    same results on every one."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    runs = run_jobs(cfg, log, executor)
    t_run = time.perf_counter() - t0
    results = summarise_study(cfg, runs)
    results["config"] = {
        "seed": cfg.seed,
        "trials": cfg.trials,
        "n_segments": cfg.n_segments,
        "task": cfg.task,
        "variant": cfg.variant,
        "conditions": list(cfg.conditions),
        "session": cfg.session().to_dict(),
        "jobs": _n_jobs(cfg) if executor is None else executor.n_workers,
        "executor": "process" if executor is None else executor.name,
    }
    sim_s = sum(r["sim_s"] for r in runs)
    results["timings"] = {
        "runs_s": t_run,
        "simulated_s": sim_s,
        "session_wall_s": sum(r["wall_s"] for r in runs),
        "realtime_factor_per_process": sim_s / max(1e-9, sum(r["wall_s"] for r in runs)),
    }
    logs = {r["condition"]: r["log"] for r in runs if "log" in r}
    figs = []
    if cfg.figures:
        from experiments.coop import figures

        figs = figures.make_all(results, logs, cfg.session(), out, log)
    results["figures"] = [str(p) for p in figs]
    results["timings"]["total_s"] = time.perf_counter() - t0
    write_csv(results, out)
    with atomic_write(out / "results.json", "w") as f:
        json.dump(_jsonable(results), f, indent=1)
    return results
