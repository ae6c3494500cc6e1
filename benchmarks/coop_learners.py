"""Which on-line learner can recover the cooperative-holding drift within a session: numbers.

    python -m benchmarks.coop_learners --snr [--task 1d|3d] [--seeds 0 2] [--trials 6]
    python -m benchmarks.coop_learners --sweep [--task 1d|3d] [--seeds 0 2] [--trials 6]

Both default to the settings seeds 0 and 2 and the study's session length (1-D: 20 segments
of 2 s; 3-D: 9 of 2.5 s, the seed's episode); the study reports other seeds.

``--snr``: per trial, the signal each candidate learner would get within one session, at
``W = 0`` under the drift (condition 3's person, drift and noise):

- **GPOMDP** (condition 4, the study's settings): the per-segment signal-to-noise ratio of its
  direction ``(r - b) D`` (median |SNR| over the weights) and the cosine of its mean with the
  hindsight correction ``W_c`` (:func:`benchmarks.coop_diagnostics.fit_ceiling`: least
  squares of ``f_true - f_est`` on the envelopes; the validation force is used by this
  diagnostic only);
- **PGPE with symmetric sampling**, best case: frozen policies ``W = +-0.5 W_c`` (the ideal
  direction, half the ideal size; a real PGPE would also have to find the direction among
  4 or 24), the segment reward of eq. 21 of ``+`` against that of ``-`` four segments later
  (the same move of the 4-move cycle, other noise: what two consecutive same-move episodes
  would give), mean / std of the difference over the pairs; and with common random numbers
  (the same segment of both sessions: an unattainable lower bound on the noise);
- **the task-error teacher** (condition 6): per segment the hold-window mean error ``e_bar``
  against the hold-window mean of the force error the correction should cancel,
  ``c = mean(f_true - f_est)``: the least-squares slope of ``c`` on ``-e_bar`` (the effective
  hold stiffness, N/m), the share of the variance of ``c`` it explains over the segments
  (R^2), and the per-segment SNR of ``-e_bar s_bar^T`` projected on ``W_c``.

``--sweep``: condition 6 over the grid ``rls_kappa x rls_lambda`` beside conditions 2 and 3
of the same trials, condition 3 once more with a constant input offset of -1, -0.5, +0.5 and
+1 N (``SessionConfig.action_offset``: a trial whose drift session runs away under so small
a change is *on the edge* of the drift's own runaway), and the written rule that picks the
study's setting (docs, "Rule"):

    eligible: no condition-6 session diverged on any settings seed, neither at
    (kappa, lambda) nor at (2 kappa, lambda) (a factor-2 margin on the step), other than
    in trials on the edge;
    choose the eligible setting with the largest smallest-over-seeds recovered share
    (ratio of the mean paired differences drift - learner and drift - fixed, last third);
    ties within 0.02: the smaller kappa, then the larger lambda.

(The first version of the rule had no "other than in trials on the edge" and chose nothing:
seed 2, trial 0 diverged at 13.4-13.6 s under every setting; its condition 3 diverges with a
-0.5 N offset: docs.)

Prints numbers only; nothing here is asserted. docs/cooperative_holding.md quotes the output.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

from experiments.coop.sim import FS, SessionConfig, run_session

KAPPAS = (50.0, 100.0, 200.0, 400.0)
LAMBDAS = (0.03, 0.1, 0.3, 1.0)
#: constant input offsets (N) of the edge check
OFFSETS = (-1.0, -0.5, 0.5, 1.0)


def session_length(task: str) -> int:
    from experiments.coop.study import StudyConfig

    return int(StudyConfig.make(task=task).n_segments)


def _hold_means(res: dict, cfg: SessionConfig) -> tuple[np.ndarray, ...]:
    """Per segment: hold-window means of the task error (n_seg, n_axes), the envelopes
    (n_seg, n_ch) and the force error f_true - f_est (n_seg, n_axes)."""
    from benchmarks.coop_diagnostics import _cols
    from experiments.coop.sim import axis_names, target_points

    log = _cols(res)
    ax = axis_names(cfg)
    tg = target_points(cfg)
    n_seg = int(round(cfg.segment_s * FS))
    k0 = int(round((cfg.move_s + cfg.rls_settle_s) * FS))
    p = np.column_stack([log[f"{a}_load"] for a in ax])
    m = np.column_stack([log[f"m{j}"] for j in range(cfg.n_channels)])
    c = np.column_stack([log[f"f_true_{a}"] - log[f"f_est_{a}"] for a in ax])
    E, S, C = [], [], []
    for s in range(cfg.n_segments):
        w = slice(s * n_seg + k0, (s + 1) * n_seg)
        E.append((p[w] - tg[s + 1]).mean(axis=0))
        S.append(m[w].mean(axis=0))
        C.append(c[w].mean(axis=0))
    return np.array(E), np.array(S), np.array(C)


def _snr_job(args: tuple) -> dict:
    """Everything ``--snr`` prints for one (seed, trial)."""
    import benchmarks.coop_diagnostics as dg
    import experiments.coop.learners as learners

    seed, trial, cfg = args
    out: dict = {"seed": seed, "trial": trial}
    drift = run_session("drift", trial, seed, cfg, keep_log=True)
    fixed = run_session("fixed", trial, seed, cfg)
    out["diverged"] = bool(drift["diverged"] or fixed["diverged"])
    if out["diverged"]:
        return out
    W_c, _ = dg.fit_ceiling(drift, cfg)
    out["loss_cm"] = 100 * (drift["rms_error_last_m"] - fixed["rms_error_last_m"])
    # GPOMDP, the study's settings, its updates recorded in this worker
    learners.GPOMDP = dg._Recorder
    dg._HIST.clear()
    g = run_session("drift+gpomdp", trial, seed, cfg)
    out["gpomdp_diverged"] = bool(g["diverged"])
    if dg._HIST and not g["diverged"]:
        gs = dg.gradient_stats(list(dg._HIST), cfg, cfg.alpha_p, W_c)
        out["gpomdp_snr"] = gs["snr_abs_median"]
        out["gpomdp_cos"] = gs["cos_meandir_ceiling"]
    # PGPE, best case: +-0.5 W_c frozen, same-move pairs four segments apart
    R = {}
    for sgn in (1.0, -1.0):
        c = replace(cfg, policy_w0=tuple(map(tuple, 0.5 * sgn * W_c)), learn=False, sigma0=1e-3)
        r = run_session("drift+gpomdp", trial, seed, c)
        R[sgn] = None if r["diverged"] else np.array([s["reward"] for s in r["segments"]])
    if R[1.0] is not None and R[-1.0] is not None:
        d4 = R[1.0][1:-4] - R[-1.0][5:]
        d0 = R[1.0][1:] - R[-1.0][1:]
        out["pgpe_snr"] = float(d4.mean() / d4.std(ddof=1))
        out["pgpe_snr_crn"] = float(d0.mean() / d0.std(ddof=1))
        out["pgpe_pairs"] = int(d4.size)
    # the task-error teacher on the same drift session
    E, S, C = _hold_means(drift, cfg)
    x, y = -E.ravel(), C.ravel()
    slope = float(x @ y / (x @ x))
    out["kappa_eff"] = slope
    out["teacher_r2"] = float(1.0 - np.sum((y - slope * x) ** 2) / np.sum((y - y.mean()) ** 2))
    u = W_c.ravel() / np.linalg.norm(W_c)
    G = np.array([-np.outer(e, s).ravel() @ u for e, s in zip(E, S, strict=True)])
    out["task_snr"] = float(G.mean() / G.std(ddof=1))
    return out


def snr(task: str, seeds: list[int], trials: int, nseg: int, jobs: int) -> None:
    cfg = SessionConfig.for_task(task, n_segments=nseg)
    todo = [(s, i, cfg) for s in seeds for i in range(trials)]
    with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as ex:
        rows = list(ex.map(_snr_job, todo))
    print(f"snr: task {task}, seeds {seeds}, {trials} trials x {nseg} segments")
    print(
        "| seed | trial | drift's loss (cm) | GPOMDP SNR / segment, cos | PGPE best-case SNR / "
        "pair (CRN) | hold teacher: kappa_eff (N/m), R^2, SNR / segment |"
    )
    print("|---|---|---|---|---|---|")

    def f(r, k, fmt=".2f"):
        return format(r[k], fmt) if k in r else "-"

    for r in rows:
        if r["diverged"]:
            print(f"| {r['seed']} | {r['trial']} | condition 2 or 3 diverged | | | |")
            continue
        print(
            f"| {r['seed']} | {r['trial']} | {r['loss_cm']:.2f} | {f(r, 'gpomdp_snr')}, "
            f"{f(r, 'gpomdp_cos', '+.2f')} | {f(r, 'pgpe_snr', '+.2f')} "
            f"({f(r, 'pgpe_snr_crn', '+.2f')}) | {r['kappa_eff']:.0f}, {r['teacher_r2']:.2f}, "
            f"{r['task_snr']:+.2f} |"
        )
    for k in ("gpomdp_snr", "pgpe_snr", "pgpe_snr_crn", "kappa_eff", "teacher_r2", "task_snr"):
        v = [r[k] for r in rows if k in r]
        if v:
            print(f"  {k}: median {np.median(v):+.2f}, range [{min(v):+.2f}, {max(v):+.2f}]")


def _sweep_job(args: tuple) -> tuple:
    cond, trial, seed, cfg, key = args
    r = run_session(cond, trial, seed, cfg)
    return key, trial, r["rms_error_last_m"], bool(r["diverged"]), r["diverged_at_s"]


def sweep_table(res: dict, seeds: list[int], trials: int, kappas, lambdas) -> dict:
    """Recovered share and divergences per (seed, kappa, lambda) from the sweep's sessions."""
    from experiments.common import mean_interval

    table = {}
    for seed in seeds:
        fx, dr = res[(seed, "fixed")], res[(seed, "drift")]
        for ka in kappas:
            for la in lambdas:
                lr = res[(seed, ka, la)]
                ok = [i for i in range(trials) if not (lr[i][1] or dr[i][1] or fx[i][1])]
                loss = np.array([dr[i][0] - fx[i][0] for i in ok])
                gain = np.array([dr[i][0] - lr[i][0] for i in ok])
                share = float(gain.mean() / loss.mean()) if len(ok) >= 2 else float("nan")
                logr = np.log([dr[i][0] / lr[i][0] for i in ok])
                iv = mean_interval(logr) if len(ok) >= 2 else (np.nan,) * 3
                edge = [
                    i for i in range(trials) if any(res[(seed, "edge", o)][i][1] for o in OFFSETS)
                ]
                table[(seed, ka, la)] = {
                    "share": share,
                    "log_ratio": iv,
                    "pairs": len(ok),
                    "diverged": [i for i in range(trials) if lr[i][1]],
                    "drift_diverged": [i for i in range(trials) if dr[i][1]],
                    "edge": edge,
                }
    return table


def choose(table: dict, seeds: list[int], kappas, lambdas) -> tuple[float, float] | None:
    """The rule of the module docstring."""

    def stable(ka, la):
        return all(
            set(table[(s, ka, la)]["diverged"]) <= set(table[(s, ka, la)]["edge"]) for s in seeds
        )

    cands = []
    for i, ka in enumerate(kappas[:-1]):
        for la in lambdas:
            if stable(ka, la) and stable(kappas[i + 1], la) and kappas[i + 1] == 2 * ka:
                worst = min(table[(s, ka, la)]["share"] for s in seeds)
                if np.isfinite(worst):
                    cands.append((worst, ka, la))
    if not cands:
        return None
    print(
        "  eligible (worst-seed share, kappa_hat, lambda): "
        + ", ".join(f"({c[0]:.3f}, {c[1]:g}, {c[2]:g})" for c in sorted(cands, reverse=True))
    )
    best = max(c[0] for c in cands)
    near = [c for c in cands if c[0] >= best - 0.02]
    near.sort(key=lambda c: (c[1], -c[2]))
    return near[0][1], near[0][2]


def sweep(task: str, seeds: list[int], trials: int, nseg: int, jobs: int, kappas, lambdas):
    base = SessionConfig.for_task(task, n_segments=nseg)
    todo = []
    for seed in seeds:
        for i in range(trials):
            todo += [(c, i, seed, base, (seed, c)) for c in ("fixed", "drift")]
            for o in OFFSETS:
                todo.append(("drift", i, seed, replace(base, action_offset=o), (seed, "edge", o)))
            for ka in kappas:
                for la in lambdas:
                    cfg = replace(base, rls_kappa=ka, rls_lambda=la)
                    todo.append(("drift+rls", i, seed, cfg, (seed, ka, la)))
    res: dict = {}
    with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as ex:
        for key, i, e, div, at in ex.map(_sweep_job, todo):
            res.setdefault(key, {})[i] = (e, div, at)
    table = sweep_table(res, seeds, trials, kappas, lambdas)
    print(f"sweep: task {task}, seeds {seeds}, {trials} trials x {nseg} segments")
    print(
        "| seed | kappa_hat (N/m) | lambda | recovered share | log ratio drift/learner "
        "[95 %] | pairs | learner diverged (trial: s) |"
    )
    print("|---|---|---|---|---|---|---|")
    for (seed, ka, la), d in table.items():
        m, lo, hi = d["log_ratio"]
        divs = ", ".join(f"{i}: {res[(seed, ka, la)][i][2]:.1f}" for i in d["diverged"]) or "none"
        print(
            f"| {seed} | {ka:g} | {la:g} | {100 * d['share']:.0f} % | {m:.3f} [{lo:.3f}, "
            f"{hi:.3f}] | {d['pairs']} | {divs} |"
        )
    for seed in seeds:
        d0 = table[(seed, kappas[0], lambdas[0])]
        edges = ", ".join(
            f"{i} ({', '.join(f'{o:+g} N' for o in OFFSETS if res[(seed, 'edge', o)][i][1])})"
            for i in d0["edge"]
        )
        print(
            f"  seed {seed}: condition 3 diverged in trials {d0['drift_diverged'] or 'none'}; "
            f"on the edge (condition 3 diverges with the offset): {edges or 'none'}"
        )
    pick = choose(table, seeds, kappas, lambdas)
    print(f"rule's choice: {'none eligible' if pick is None else pick}")
    return table, pick


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.coop_learners")
    ap.add_argument("--task", choices=("1d", "3d"), default="1d")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 2])
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--segments", type=int, default=None, help="default: the study's")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--snr", action="store_true")
    ap.add_argument("--sweep", action="store_true")
    ap.add_argument("--kappas", type=float, nargs="+", default=list(KAPPAS))
    ap.add_argument("--lambdas", type=float, nargs="+", default=list(LAMBDAS))
    args = ap.parse_args(argv)
    nseg = args.segments or session_length(args.task)
    t0 = time.perf_counter()
    print(f"load {os.getloadavg()[0]:.1f}")
    if args.snr:
        snr(args.task, args.seeds, args.trials, nseg, args.jobs)
    if args.sweep:
        sweep(args.task, args.seeds, args.trials, nseg, args.jobs, args.kappas, args.lambdas)
    print(f"load {os.getloadavg()[0]:.1f}, {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
