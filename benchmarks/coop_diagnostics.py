"""Why the cooperative-holding learner (condition 4) learns so little: numbers, not tests.

    python -m benchmarks.coop_diagnostics [--task 1d|3d] [--seed 1] [--trials 6]
        [--segments N] [--alpha-p A] [--sigma0 S] [--baseline B] [--beta B]
    python -m benchmarks.coop_diagnostics --bias-trial 4 [--seed 1]
    python -m benchmarks.coop_diagnostics --sweep-seeds 0 2 --alphas 1e-3 3e-3
        [--baselines phase move] [--betas 0.818 0.99]

Per trial of the study (same person, calibration, drift and noise as the study's trial):

1. **Ceiling of the policy class.** The best fixed linear correction ``a = W m`` in hindsight:
   least squares of ``f_true - f_est`` on the envelopes ``m`` over the condition-3 (drift)
   session (the true force is the validation log: used here for a diagnostic only, never by
   the controller or the learner), then condition 4 with that ``W`` frozen (``learn=False``,
   ``sigma0`` small), and once more with ``W`` refitted on the frozen session's own log (the
   person reacts to the correction). Reported: the share of the drift's loss (height/reach RMS
   over the last third, fixed -> drift) that the frozen ``W`` recovers.
2. **The gradient estimate** of a learning session (the study's settings): per weight the
   signal-to-noise ratio of the GPOMDP direction ``(r - b) D`` summed per segment (mean/std
   over segments), the cosine of the accumulated update and of the mean direction with
   ``W_ceiling - W_0``, the reward's scale (std per decision of ``r`` and of ``r - b``, and of
   its three terms), the spread ``sigma``'s path, and the distance travelled ``|dW| / |W_c|``.

3. ``--bias-trial``: :func:`bias_check` (finite-difference gradient against GPOMDP's).
4. ``--sweep-seeds``: :func:`sweep` (condition 4 over alpha_p x baseline x beta).

Prints numbers only; nothing here is asserted. docs/cooperative_holding.md quotes the output.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

import numpy as np

import experiments.coop.learners as learners
import experiments.coop.sim as sim
from experiments.coop.sim import SessionConfig, run_session, target_points
from hsmmgmr.models.gpomdp import GPOMDP

_HIST: list[tuple] = []


class _Recorder(GPOMDP):
    """GPOMDP that keeps (r, b, D, W) of every update (diagnostics only)."""

    def update(self, r: float, phase: int = 0) -> None:
        super().update(r, phase)
        _HIST.append((float(r), float(self.baselines[phase]), self.D.copy(), self.W.copy()))


def _cols(res: dict) -> dict:
    return {k: np.asarray(v) for k, v in res["log"].items()}


def _ev(log: dict, cfg: SessionConfig) -> np.ndarray:
    return log["t"] >= cfg.segment_s


def fit_ceiling(res: dict, cfg: SessionConfig, minus: str = "f_est") -> tuple[np.ndarray, float]:
    """W (n_axes, n_channels) of the least-squares fit of ``f_true - f_est`` (or of
    ``f_true - f_inp``, the error left by a correction) on ``m`` (no intercept, as the
    policy) and the share of the squared error it explains."""
    log = _cols(res)
    ev = _ev(log, cfg)
    ax = sim.axis_names(cfg)
    m = np.column_stack([log[f"m{j}"] for j in range(cfg.n_channels)])[ev]
    y = np.column_stack([log[f"f_true_{a}"] - log[f"{minus}_{a}"] for a in ax])[ev]
    W, *_ = np.linalg.lstsq(m, y, rcond=None)
    explained = 1.0 - np.sum((y - m @ W) ** 2) / np.sum(y**2)
    return W.T, float(explained)


def common_mode(res: dict, cfg: SessionConfig, W_c: np.ndarray):
    """Eigenvalues (ascending) and vectors of E[m m^T] over a session, and ``W_c``
    projected on the top eigenvector."""
    log = _cols(res)
    m = np.column_stack([log[f"m{j}"] for j in range(cfg.n_channels)])[_ev(log, cfg)]
    lam, V = np.linalg.eigh(m.T @ m / len(m))
    top = V[:, -1:]
    return lam, V, W_c @ top @ top.T


def reward_terms(res: dict, cfg: SessionConfig) -> dict:
    """Std per decision of the reward and of its three terms (the log's per-tick reward,
    averaged over each decision as the learner sees it)."""
    log = _cols(res)
    ax = sim.axis_names(cfg)
    t = log["t"]
    tg = target_points(cfg)
    seg = np.minimum((t // cfg.segment_s).astype(int), cfg.n_segments - 1)
    t_tar = seg * cfg.segment_s + cfg.move_s
    p = np.column_stack([log[f"{a}_load"] for a in ax])
    d = p - tg[seg + 1]
    st, sz = cfg.reward_sigma
    n = len(ax)
    q = (t - t_tar) ** 2 / st + np.sum(d**2, axis=1) / sz
    gauss = np.exp(-0.5 * q) / ((2 * np.pi) ** (0.5 * (1 + n)) * np.sqrt(st * sz**n))
    emg = -cfg.gamma_emg * sum(log[f"m{j}"] for j in range(cfg.n_channels))
    acc = log["reward"] - gauss - emg
    k = cfg.policy_ticks
    nd = len(t) // k

    def per_dec(x):
        return x[: nd * k].reshape(nd, k).mean(axis=1)

    out = {
        name: float(np.std(per_dec(x)))
        for name, x in (("r", log["reward"]), ("gauss", gauss), ("acc", acc), ("emg", emg))
    }
    # what an action-independent baseline can remove (in hindsight, this session's means):
    # per decision phase of the segment (the study's) and per phase and move of the 4-cycle
    r = per_dec(log["reward"])
    n_ph = int(round(cfg.segment_s * sim.FS)) // k
    dec = np.arange(nd)
    ph, cyc = dec % n_ph, (dec // n_ph) % 4
    for name, key in (("res_phase", ph), ("res_phase_move", ph + n_ph * cyc)):
        means = {v: r[key == v].mean() for v in np.unique(key)}
        out[name] = float(np.std(r - np.array([means[v] for v in key])))
    return out


def gradient_stats(hist: list, cfg: SessionConfig, alpha: float, W_c: np.ndarray) -> dict:
    """SNR per weight of the per-segment GPOMDP direction, cosines with W_c - W_0, sigma."""
    r = np.array([h[0] for h in hist])
    b = np.array([h[1] for h in hist])
    D = np.array([h[2] for h in hist])
    W = np.array([h[3] for h in hist])
    g = (r - b)[:, None, None] * D  # (n_updates, n_actions, n_state + 1)
    per_seg = int(round(cfg.segment_s * sim.FS)) // cfg.policy_ticks
    ns = len(g) // per_seg
    G = g[: ns * per_seg].reshape(ns, per_seg, *g.shape[1:]).sum(axis=1)[1:]  # drop seg 0
    snr = G.mean(axis=0) / G.std(axis=0, ddof=1)
    W0 = W[0] - alpha * g[0]
    dW = (W[-1] - W0)[:, :-1].ravel()
    target = (W_c - W0[:, :-1]).ravel()
    gm = G.mean(axis=0)[:, :-1].ravel()

    def cos(u, v):
        return float(u @ v / (np.linalg.norm(u) * np.linalg.norm(v) + 1e-300))

    sig = cfg.sigma_scale * 0.5 * (1 + np.tanh(0.5 * W[:, :, -1]))
    return {
        "snr_mean_weights": snr[:, :-1],
        "snr_spread": snr[:, -1],
        "snr_abs_median": float(np.median(np.abs(snr[:, :-1]))),
        "cos_dW_ceiling": cos(dW, target),
        "cos_meandir_ceiling": cos(gm, target),
        "travel": float(np.linalg.norm(dW) / np.linalg.norm(target)),
        "sigma_start_min_max_end": (
            float(sig[0].mean()),
            float(sig.min()),
            float(sig.max()),
            float(sig[-1].mean()),
        ),
        "r_minus_b_std": float(np.std(r - b)),
        "W_end": W[-1][:, :-1],
    }


def _sweep_job(args: tuple) -> tuple:
    cond, trial, seed, cfg, key = args
    r = run_session(cond, trial, seed, cfg)
    return key, trial, r["rms_error_last_m"], r["diverged"]


def sweep(task: str, seeds: list[int], trials: int, nseg: int, alphas, baselines, jobs: int, betas):
    """Condition 4 over a grid of (alpha_p, baseline) on the given seeds, beside conditions
    2 and 3 of the same trials; prints per setting the recovered share of the drift's loss
    (ratio of the mean paired differences over the last third, the study's definition), the
    paired log ratio drift/learner with its 95 % interval, and the diverged learners."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from experiments.common import mean_interval

    base = SessionConfig.for_task(task, n_segments=nseg)
    jobs_l = []
    for seed in seeds:
        for i in range(trials):
            jobs_l += [(c, i, seed, base, (seed, c)) for c in ("fixed", "drift")]
            for a in alphas:
                for b in baselines:
                    for bt in betas:
                        cfg = replace(base, alpha_p=a, baseline=b, beta=bt, beta_per="decision")
                        jobs_l.append(("drift+gpomdp", i, seed, cfg, (seed, a, b, bt)))
    res: dict = {}
    with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as ex:
        for key, i, e, div in ex.map(_sweep_job, jobs_l):
            res.setdefault(key, {})[i] = (e, div)
    print(f"sweep: task {task}, seeds {seeds}, {trials} trials x {nseg} segments")
    print(
        "| seed | alpha_p | baseline | beta per decision | recovered share | "
        "log ratio drift/learner [95 %] | diverged |"
    )
    print("|---|---|---|---|---|---|---|")
    for seed in seeds:
        fx, dr = res[(seed, "fixed")], res[(seed, "drift")]
        for a in alphas:
            for b in baselines:
                for bt in betas:
                    lr = res[(seed, a, b, bt)]
                    ok = [i for i in range(trials) if not (lr[i][1] or dr[i][1] or fx[i][1])]
                    loss = np.array([dr[i][0] - fx[i][0] for i in ok])
                    gain = np.array([dr[i][0] - lr[i][0] for i in ok])
                    logr = np.log([dr[i][0] / lr[i][0] for i in ok])
                    m, lo, hi = mean_interval(logr) if len(ok) else (np.nan,) * 3
                    share = gain.mean() / loss.mean() if len(ok) else np.nan
                    ndiv = sum(lr[i][1] for i in range(trials))
                    print(
                        f"| {seed} | {a:g} | {b} | {bt:.4g} | {100 * share:.0f} % | {m:.3f} "
                        f"[{lo:.3f}, {hi:.3f}] | {ndiv}/{trials} |"
                    )


def bias_check(task: str, seed: int, trial: int, nseg: int, h: float = 0.3) -> None:
    """At W = 0: the finite-difference gradient of the mean reward per tick (frozen policies
    W = +-h e_j, sigma0 1e-3, common random numbers) beside the GPOMDP direction (r - b) D
    of a session whose learner does not move (alpha_p 1e-12, sigma 0.5), per segment, for
    the two trace discounts and the two baselines; the cosine between them."""
    cfg = SessionConfig.for_task(task, n_segments=nseg)
    na, nc = len(cfg.axes), cfg.n_channels
    n_ev = (nseg - 1) * cfg.segment_s * sim.FS
    fd = np.zeros((na, nc))
    for idx in np.ndindex(na, nc):
        J = []
        for sgn in (1.0, -1.0):
            W = np.zeros((na, nc))
            W[idx] = sgn * h
            c = replace(cfg, policy_w0=tuple(map(tuple, W)), learn=False, sigma0=1e-3)
            J.append(run_session("drift+gpomdp", trial, seed, c)["reward_total"] / n_ev)
        fd[idx] = (J[0] - J[1]) / (2 * h)
    print(f"bias check: task {task}, seed {seed}, trial {trial}, {nseg} segments")
    print(f"  finite-difference dJ/dw (reward per tick per weight) {np.round(fd.ravel(), 3)}")
    per_seg = int(round(cfg.segment_s * sim.FS)) // cfg.policy_ticks
    for beta in (0.99**cfg.policy_ticks, 0.99):
        for base in ("phase", "move"):
            _HIST.clear()
            c = replace(cfg, alpha_p=1e-12, beta=beta, beta_per="decision", baseline=base)
            run_session("drift+gpomdp", trial, seed, c)
            g = np.array([(x[0] - x[1]) * x[2][:, :-1] for x in _HIST]).reshape(len(_HIST), -1)
            ns = len(g) // per_seg
            G = g[: ns * per_seg].reshape(ns, per_seg, -1).sum(axis=1)[1:]
            m, se = G.mean(axis=0), G.std(axis=0, ddof=1) / np.sqrt(len(G))
            cos = float(m @ fd.ravel() / (np.linalg.norm(m) * np.linalg.norm(fd) + 1e-300))
            print(
                f"  beta {beta:.3f}/decision, {base:>5} baseline: GPOMDP per segment "
                f"{np.round(m, 2)} (s.e. {np.round(se, 2)}); expected ~{per_seg} x FD "
                f"{np.round(per_seg * fd.ravel(), 2)}; cos with FD {cos:+.2f}"
            )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.coop_diagnostics")
    ap.add_argument("--task", choices=("1d", "3d"), default="1d")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--first-trial", type=int, default=0)
    ap.add_argument("--segments", type=int, default=None, help="default: the --quick size")
    ap.add_argument("--alpha-p", type=float, default=None, help="default: the study's")
    ap.add_argument("--sigma0", type=float, default=1e-3, help="spread of the frozen policy")
    ap.add_argument(
        "--sweep-seeds",
        type=int,
        nargs="*",
        default=None,
        help="run the (alpha_p x baseline) sweep on these seeds instead",
    )
    ap.add_argument("--alphas", type=float, nargs="*", default=None)
    ap.add_argument("--baselines", nargs="*", default=["phase", "move"])
    ap.add_argument(
        "--betas",
        type=float,
        nargs="*",
        default=[0.99**20, 0.99],
        help="trace discounts per decision (0.99**20: the study's 0.99 per tick)",
    )
    ap.add_argument("--baseline", default=None, help="single-run diagnostics: the baseline")
    ap.add_argument("--beta", type=float, default=None, help="single-run: beta per decision")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--bias-trial", type=int, default=None, help="run the bias check")
    args = ap.parse_args(argv)
    nseg = args.segments or (14 if args.task == "1d" else 12)
    if args.bias_trial is not None:
        learners.GPOMDP = _Recorder
        bias_check(args.task, args.seed, args.bias_trial, nseg)
        return 0
    if args.sweep_seeds:
        alphas = args.alphas or [SessionConfig.for_task(args.task).alpha_p]
        t0 = time.perf_counter()
        sweep(
            args.task,
            args.sweep_seeds,
            args.trials,
            nseg,
            alphas,
            args.baselines,
            args.jobs,
            args.betas,
        )
        print(f"load {os.getloadavg()[0]:.1f}, {time.perf_counter() - t0:.0f} s")
        return 0
    cfg = SessionConfig.for_task(args.task, n_segments=nseg)
    if args.alpha_p is not None:
        cfg = replace(cfg, alpha_p=args.alpha_p)
    if args.baseline is not None:
        cfg = replace(cfg, baseline=args.baseline)
    if args.beta is not None:
        cfg = replace(cfg, beta=args.beta, beta_per="decision")
    learners.GPOMDP = _Recorder  # record the learner's updates in this process
    print(
        f"task {args.task}, seed {args.seed}, {nseg} segments, alpha_p {cfg.alpha_p:g}; "
        f"load {os.getloadavg()[0]:.1f}"
    )
    rows = []
    t0 = time.perf_counter()
    for i in range(args.first_trial, args.first_trial + args.trials):
        fixed = run_session("fixed", i, args.seed, cfg)
        drift = run_session("drift", i, args.seed, cfg, keep_log=True)
        W_c, expl = fit_ceiling(drift, cfg)
        frozen = replace(cfg, policy_w0=tuple(map(tuple, W_c)), learn=False, sigma0=args.sigma0)
        # conditioning: E[m m^T] (the mean weights' Fisher matrix times sigma^2) and how much
        # of the ceiling lies along its top eigenvector (the common mode of the envelopes)
        lam, V, W_top = common_mode(drift, cfg, W_c)
        top = run_session(
            "drift+gpomdp", i, args.seed, replace(frozen, policy_w0=tuple(map(tuple, W_top)))
        )
        ceil = run_session("drift+gpomdp", i, args.seed, frozen, keep_log=True)
        if ceil["diverged"]:
            W_c2, ceil2 = W_c, ceil
        else:
            W_r, _ = fit_ceiling(ceil, cfg, minus="f_inp")
            W_c2 = W_c + W_r  # the frozen session's remaining error, fitted again
            ceil2 = run_session(
                "drift+gpomdp", i, args.seed, replace(frozen, policy_w0=tuple(map(tuple, W_c2)))
            )
        _HIST.clear()
        learn = run_session("drift+gpomdp", i, args.seed, cfg, keep_log=True)
        hist = list(_HIST)
        rt = reward_terms(drift, cfg)
        gs = gradient_stats(hist, cfg, cfg.alpha_p, W_c2) if hist else None
        e = {
            k: v["rms_error_last_m"]
            for k, v in (
                ("fixed", fixed),
                ("drift", drift),
                ("ceil", ceil),
                ("ceil2", ceil2),
                ("learn", learn),
            )
        }
        loss = e["drift"] - e["fixed"]
        rows.append((e, loss, expl, gs))
        n_ev = (cfg.n_segments - 1) * cfg.segment_s * sim.FS
        rew = {
            k: v["reward_total"] / n_ev
            for k, v in (
                ("fixed", fixed),
                ("drift", drift),
                ("ceil", ceil),
                ("ceil2", ceil2),
                ("learn", learn),
            )
        }
        print(f"\ntrial {i} ({time.perf_counter() - t0:.0f} s)")
        print(
            "  mean reward per tick (eq. 21): fixed {fixed:.3f}  drift {drift:.3f}  frozen W_c "
            "{ceil:.3f}  refit {ceil2:.3f}  learner {learn:.3f}".format(**rew)
        )
        print(
            "  last-third RMS (cm): fixed {fixed:.2f}  drift {drift:.2f}  frozen W_c {ceil:.2f}"
            "  frozen W_c refit {ceil2:.2f}  learner {learn:.2f}".format(
                **{k: 100 * v for k, v in e.items()}
            )
            + (
                f"  (learner diverged at {learn['diverged_at_s']:.1f} s)"
                if learn["diverged"]
                else ""
            )
        )
        print(
            f"  recovered share of the loss: W_c {(e['drift'] - e['ceil']) / loss:+.2f}, "
            f"refit {(e['drift'] - e['ceil2']) / loss:+.2f}, learner "
            f"{(e['drift'] - e['learn']) / loss:+.2f}; linear m explains {100 * expl:.0f} % "
            f"of the squared f_est error"
        )
        print(f"  W_c = {np.array2string(W_c2, precision=2)} N")
        print(
            f"  E[m m^T] eigenvalues {np.array2string(lam[::-1], precision=4)} (condition "
            f"{lam[-1] / lam[0]:.0f}); W_c along the top eigenvector alone recovers "
            f"{(e['drift'] - top['rms_error_last_m']) / loss:+.2f} of the loss"
        )
        print(
            "  reward std per decision: r {r:.3f}, Gaussian term {gauss:.3f}, acceleration "
            "term {acc:.3f}, EMG term {emg:.3f}; residual about phase means {res_phase:.3f}, about "
            "phase-and-move means {res_phase_move:.3f}".format(**rt)
        )
        if gs is not None:
            print(
                f"  GPOMDP: per-segment SNR of the mean weights "
                f"{np.array2string(gs['snr_mean_weights'], precision=2)} (median |SNR| "
                f"{gs['snr_abs_median']:.2f}), spread "
                f"{np.array2string(gs['snr_spread'], precision=2)}"
            )
            print(
                f"  cos(dW, W_c - W_0) {gs['cos_dW_ceiling']:+.2f}, cos(mean direction, "
                f"W_c - W_0) {gs['cos_meandir_ceiling']:+.2f}, |dW|/|W_c - W_0| "
                f"{gs['travel']:.3f}; sigma start/min/max/end "
                f"{np.array2string(np.array(gs['sigma_start_min_max_end']), precision=3)} N; "
                f"std(r - b) {gs['r_minus_b_std']:.3f}"
            )
            print(f"  W_end = {np.array2string(gs['W_end'], precision=2)}")
    ok = [r for r in rows if np.isfinite(r[0]["ceil2"]) and r[1] > 0]
    if ok:
        print("\nsummary over trials with a positive drift loss:")
        for key in ("ceil", "ceil2", "learn"):
            fr = [(r[0]["drift"] - r[0][key]) / r[1] for r in ok if np.isfinite(r[0][key])]
            if not fr:
                print(f"  recovered share {key:>5}: every session diverged")
                continue
            print(
                f"  recovered share {key:>5}: mean {np.mean(fr):+.2f}, per trial "
                f"{np.array2string(np.array(fr), precision=2)}"
            )
        cs = [r[3]["cos_dW_ceiling"] for r in ok if r[3] is not None]
        print(f"  cos(dW, W_c - W_0): {np.array2string(np.array(cs), precision=2)}")
    print(f"load {os.getloadavg()[0]:.1f}, {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
