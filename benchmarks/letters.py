"""2Dletters protocol: HSMM + GMR on all 26 handwritten letters (docs/models.md).

``OPENBLAS_NUM_THREADS=1 python -m benchmarks.letters`` prints one row per letter and the means.
Data: pbdlib's 2Dletters (``../shared/data/2Dletters/*.mat``, 26 letters A..Z, 10-16 demos of
200 samples each, columns [pos, vel]).

Per letter, the last demonstration is held out and the others train

* ``HSMM(n_states=8, max_duration=63)`` on [pos, vel] (kbins init, ``n_iter``/``tol`` below);
* a time-free ``GMM(8)`` on the stacked [pos, vel] samples (what the ``gmr`` package does);
* a DMP (``hsmmgmr.models.dmp.DMP``, movement_primitives' formulation, defaults) on the
  time-normalised mean training demo (all demos have 200 samples already: the sample-wise mean).

Open-loop velocity regression (``m.regress(test[:, :2], [0, 1], [2, 3])``): RMSE =
sqrt(mean over samples of the squared Euclidean velocity error), against the time-indexed
baseline (the sample-wise mean training velocity) and the same model weighed by the old
segment-end alpha. The issue's reference numbers (8.65 / 10.51 / 10.01, pbdlib-python 8.70) are
per-component RMSEs, sqrt(mean over samples AND the two components) = Euclidean / sqrt(2): the
baseline, which involves no model, gives 14.149 Euclidean = 10.005 per component. Both are
printed.

Closed loop: from the held-out start ``x_0`` integrate ``x <- x + DT v*`` for the demo's length
(200 points, 199 steps), ``v*`` from the ONLINE regressor stepped with the current ``x`` every
tick (HSMM), or ``GMR(x)`` (time-free GMM); the DMP is rolled out over the same 200 times from
the held-out start towards the MEAN TRAINING GOAL (the held-out demo's own end is not known to
the other two methods, so giving it to the DMP would be unfair). Metrics: the mean point
distance along the DTW alignment of the reproduced and the held-out path, and the end-point
distance.

Tracking (``lqt``): the HSMM's online tracker (``m.online_tracker([0, 1], [2, 3], DT)``, H and R
by its rule, docs/models.md): ``x_{t+1}`` is the planned position one step ahead, re-planned
from ``x_{t+1}`` (perfect tracking of the plan; the tracker's own velocity). ``lqt_ess``: the
same with the filter's evidence weighted as the skills weigh it
(:func:`hsmmgmr.models.tracking.default_evidence_weight` of the training letters).

Pushed (``*_push`` rows): the same closed loops with ``PUSH_STEP`` added to ``x`` after each of
``PUSH_STEPS`` steps from 30 % of the motion on (a hand pushing the pen sideways); the DMP is
not pushed (its rollout is open loop).

``DT = 0.01`` s: the data's ``vel`` is exactly ``np.gradient(pos, 0.01)`` (central differences,
one-sided at the ends; relative residual 1e-16 on every letter, checked by :func:`sample_step`),
so ``x <- x + 0.01 v`` is the integration the velocities are consistent with.
"""

from __future__ import annotations

import argparse
import functools
import pathlib
import string
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = (ROOT / ".." / "shared" / "data" / "2Dletters").resolve()
LETTERS = tuple(string.ascii_uppercase)
DT = 0.01
K = 8
D_MAX = 63
N_ITER = 100
TOL = 1e-8
#: the push of the ``*_push`` rows: added to x after each of PUSH_STEPS steps from PUSH_AT
PUSH_AT = 0.3
PUSH_STEPS = 10
PUSH_STEP = (0.5, -0.5)


def load_letter(name: str, data=DATA):
    """List of (200, 4) arrays [pos, vel] of one letter."""
    from scipy.io import loadmat

    d = loadmat(pathlib.Path(data) / f"{name}.mat")["demos"][0]
    return [np.hstack([x["pos"][0][0].T, x["vel"][0][0].T]) for x in d]


def sample_step(demos) -> tuple[float, float]:
    """(dt, relative residual) of the least-squares fit ``vel = np.gradient(pos) / dt``."""
    g = np.concatenate([np.gradient(z[:, :2], axis=0) for z in demos])
    v = np.concatenate([z[:, 2:] for z in demos])
    k = float(np.sum(v * g) / np.sum(g * g))
    return 1.0 / k, float(np.linalg.norm(v - k * g) / np.linalg.norm(v))


def rmse(a, b) -> float:
    return float(np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=1))))


def dtw_mean_distance(a, b) -> float:
    """Mean Euclidean point distance along the optimal DTW alignment of paths a (N, C), b (M, C)
    (:func:`experiments.common.dtw_path`: steps (1, 0), (0, 1), (1, 1), both ends anchored)."""
    from experiments.common import dtw_path

    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ia, ib = dtw_path(a, b)
    return float(np.mean(np.linalg.norm(a[ia] - b[ib], axis=1)))


def _push(t: int, n: int, push: bool) -> np.ndarray | float:
    start = int(PUSH_AT * n)
    return np.asarray(PUSH_STEP) if push and start <= t < start + PUSH_STEPS else 0.0


def integrate(velocity, x0, n: int, dt: float = DT, push: bool = False) -> np.ndarray:
    """(n, 2) path: ``x_0`` then ``x_{t+1} = x_t + dt velocity(x_t)`` (one call per tick);
    ``push``: plus the push of the ``*_push`` rows."""
    path = np.empty((n, len(x0)))
    x = np.array(x0, dtype=np.float64)
    for t in range(n):
        path[t] = x
        if t < n - 1:
            x = x + dt * np.asarray(velocity(x)) + _push(t, n, push)
    return path


def final_state(m, train) -> int:
    """The state the training demonstrations end in (the skill's rule,
    ``Skill.final_state_``): the most frequent argmax of ``end_state_probabilities``."""
    ends = [int(np.argmax(m.end_state_probabilities(z, [0, 1]))) for z in train]
    return int(np.bincount(ends).argmax())


def track(
    m, x0, n: int, push: bool = False, final: int | None = None, evidence_weight: float = 1.0
) -> np.ndarray:
    """(n, 2) path of the HSMM's online tracker (H and R by its rule, the prediction stopped at
    ``final``, :func:`final_state`): ``x_{t+1}`` is the plan's next position from ``x_t``;
    ``push`` as :func:`integrate`."""
    tr = m.online_tracker(
        [0, 1], [2, 3], DT, final_state=final, evidence_weight=evidence_weight
    )
    path = np.empty((n, len(x0)))
    x = np.array(x0, dtype=np.float64)
    for t in range(n):
        path[t] = x
        if t < n - 1:
            x = tr.step(x)[0] + _push(t, n, push)
    return path


def skill_floor(train, inputs_only: bool = False) -> np.ndarray:
    """(4,) the skill's variance floor rule (``Skill(var_floor="auto")``): the across-demo
    variance of each column at the same normalised time; ``inputs_only``: positions only (the
    ablation of docs/models.md)."""
    from hsmmgmr.skill import phase_variance

    floor = phase_variance(train)
    if inputs_only:
        floor[2:] = 0.0
    return floor


def fit_hsmm(train, n_iter: int = N_ITER, tol: float = TOL, floor: str | None = None):
    """HSMM(8, d_max=63); ``floor``: None, ``"all"`` or ``"inputs"`` (:func:`skill_floor`)."""
    from hsmmgmr.models import HSMM

    vf = None if floor is None else skill_floor(train, inputs_only=floor == "inputs")
    return HSMM(n_states=K, max_duration=D_MAX, var_floor=vf).fit(train, n_iter=n_iter, tol=tol)


def fit_gmm(train):
    from hsmmgmr.models import GMM

    return GMM(K, seed=0).fit(np.concatenate(train))


def fit_dmp(train):
    from hsmmgmr.models.dmp import DMP

    mean = np.mean([z[:, :2] for z in train], axis=0)
    t = DT * np.arange(mean.shape[0])
    return DMP().fit(t, mean), t


@functools.cache
def _forward_jit(B: int):
    import jax

    from hsmmgmr.models import _hsmm_ops as ops

    return jax.jit(functools.partial(ops.forward_blocked, B=B, with_occ=False))


def segment_end_h(m, x, dims) -> np.ndarray:
    """(T, K) the OLD weights (before commit c4f4acd): the segment-end forward variable of
    eq. 18 normalised, ``alpha_t / sum alpha_t`` (method.md §4 explains why it is wrong)."""
    import jax.numpy as jnp

    from hsmmgmr.models import _hsmm_ops as ops
    from hsmmgmr.models._jax import x64
    from hsmmgmr.models.params import HSMMParams

    p = m.params_
    dims = list(dims)
    marg = (p.means[:, dims], p.covs[:, dims][:, :, dims])
    with x64():
        pj = HSMMParams(*(jnp.asarray(a) for a in (*p[:4], *marg)))
        tab = ops.make_tables(pj, m.max_duration_)
        lb = ops.gaussian_logpdf(jnp.asarray(x[:, dims]), pj.means, pj.covs)
        B = ops.forward_block_size(m.max_duration_)
        T = lb.shape[0]
        lb = jnp.pad(lb, ((0, -T % B), (0, 0)))  # padded rows never feed back into rows < T
        alpha = np.asarray(_forward_jit(B)(tab, lb[None])[0][0, :T], dtype=np.float64)
    return alpha / alpha.sum(1, keepdims=True)


def open_loop(m, train, test) -> dict:
    """Velocity RMSE of the HSMM regression (filtered h), of the same model weighed by the old
    segment-end alpha, and of the time-indexed mean-velocity baseline."""
    from hsmmgmr.models.gmr import conditional_factors, mixture_regression

    y = m.regress(test[:, :2], [0, 1], [2, 3])
    f = conditional_factors(m.params_.means, m.params_.covs, [0, 1], [2, 3])
    y_alpha = mixture_regression(segment_end_h(m, test, [0, 1]), test[:, :2], f)
    base = np.mean([z[:, 2:] for z in train], axis=0)
    return {
        "rmse": rmse(y, test[:, 2:]),
        "rmse_alpha": rmse(y_alpha, test[:, 2:]),
        "rmse_base": rmse(base, test[:, 2:]),
    }


def closed_loop(
    m,
    gmm,
    dmp,
    test,
    contracting: bool = False,
    push: bool = False,
    final: int | None = None,
    evidence_weight: float = 1.0,
) -> dict:
    """Reproduced paths (HSMM online regressor, HSMM tracker, time-free GMR, DMP) and their
    metrics; ``contracting``: the HSMM's gains projected
    (``hsmmgmr.models.gmr.contracting_factors``); ``push``: the pushed closed loops."""
    T = test.shape[0]
    x0, ref = test[0, :2], test[:, :2]
    r = m.online_regressor([0, 1], [2, 3], contracting=contracting)
    paths = {
        "hsmm": integrate(r.step, x0, T, push=push),
        "lqt": track(m, x0, T, push=push, final=final),
        "lqt_ess": track(m, x0, T, push=push, final=final, evidence_weight=evidence_weight),
        "gmr": integrate(lambda x: gmm.predict(x[None], [0, 1], [2, 3])[0], x0, T, push=push),
        "dmp": dmp[0].rollout(dmp[1], y0=x0),  # goal: the mean training goal (dmp.goal_)
    }
    out = {"paths": paths}
    for k, p in paths.items():
        out[f"dtw_{k}"] = dtw_mean_distance(p, ref)
        out[f"end_{k}"] = float(np.linalg.norm(p[-1] - ref[-1]))
    return out


def evaluate_letter(name: str, data=DATA, n_iter: int = N_ITER, tol: float = TOL) -> dict:
    demos = load_letter(name, data)
    train, test = demos[:-1], demos[-1]
    t0 = time.perf_counter()
    m = fit_hsmm(train, n_iter, tol)
    row = {"letter": name, "n_demos": len(demos), "n_iter": m.n_iter_}
    row["fit_s"] = time.perf_counter() - t0
    row.update(open_loop(m, train, test))
    gmm, dmp = fit_gmm(train), fit_dmp(train)
    from hsmmgmr.models.tracking import default_evidence_weight

    fin = final_state(m, train)
    beta = default_evidence_weight(m, train, np.array([0, 1]))
    row["evidence_weight"] = beta
    row.update(closed_loop(m, gmm, dmp, test, final=fin, evidence_weight=beta))
    # contracting gains (the robot skill's default) on the same model
    cl = closed_loop(m, gmm, dmp, test, contracting=True)
    row["rmse_c"] = rmse(m.regress(test[:, :2], [0, 1], [2, 3], contracting=True), test[:, 2:])
    row["dtw_hsmm_c"], row["end_hsmm_c"] = cl["dtw_hsmm"], cl["end_hsmm"]
    # pushed sideways: the plain and contracting fields, the tracker, time-free GMR
    for c, tag in ((False, ""), (True, "_c")):
        cl = closed_loop(
            m, gmm, dmp, test, contracting=c, push=True, final=fin, evidence_weight=beta
        )
        row[f"dtw_hsmm{tag}_push"], row[f"end_hsmm{tag}_push"] = cl["dtw_hsmm"], cl["end_hsmm"]
    row["dtw_lqt_push"], row["end_lqt_push"] = cl["dtw_lqt"], cl["end_lqt"]
    row["dtw_lqt_ess_push"], row["end_lqt_ess_push"] = cl["dtw_lqt_ess"], cl["end_lqt_ess"]
    row["dtw_gmr_push"], row["end_gmr_push"] = cl["dtw_gmr"], cl["end_gmr"]
    # the same with the skill's variance floor (every column), and on the positions only
    for floor, tag in (("all", "floor"), ("inputs", "floorx")):
        mf = fit_hsmm(train, n_iter, tol, floor=floor)
        ol = open_loop(mf, train, test)
        cl = closed_loop(mf, gmm, dmp, test)
        row[f"rmse_{tag}"] = ol["rmse"]
        row[f"dtw_hsmm_{tag}"] = cl["dtw_hsmm"]
        row[f"end_hsmm_{tag}"] = cl["end_hsmm"]
    return row


COLS = [
    "rmse",
    "rmse_floor",
    "rmse_floorx",
    "rmse_c",
    "rmse_alpha",
    "rmse_base",
    "dtw_hsmm",
    "dtw_hsmm_floor",
    "dtw_hsmm_floorx",
    "dtw_hsmm_c",
    "dtw_lqt",
    "dtw_lqt_ess",
    "dtw_gmr",
    "dtw_dmp",
    "end_hsmm",
    "end_hsmm_floor",
    "end_hsmm_floorx",
    "end_hsmm_c",
    "end_lqt",
    "end_lqt_ess",
    "end_gmr",
    "end_dmp",
    "dtw_hsmm_push",
    "dtw_hsmm_c_push",
    "dtw_lqt_push",
    "dtw_lqt_ess_push",
    "dtw_gmr_push",
    "end_hsmm_push",
    "end_hsmm_c_push",
    "end_lqt_push",
    "end_lqt_ess_push",
    "end_gmr_push",
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--letters", default="".join(LETTERS), help="subset, e.g. ACS")
    ap.add_argument("--n-iter", type=int, default=N_ITER)
    ap.add_argument("--tol", type=float, default=TOL)
    args = ap.parse_args(argv)
    if not (DATA / "A.mat").exists():
        print(f"2Dletters data not found at {DATA}", file=sys.stderr)
        return 1
    dt, res = sample_step([z for L in args.letters for z in load_letter(L)])
    print(f"sample step: vel = gradient(pos) / {dt:.6f} (relative residual {res:.1e})")
    print(f"HSMM K={K}, d_max={D_MAX}, n_iter={args.n_iter}, tol={args.tol:g}")
    hdr = f"{'':2} {'demos':>5} {'iters':>5} {'fit_s':>6} " + " ".join(f"{c:>9}" for c in COLS)
    print(hdr)
    rows = []
    t0 = time.perf_counter()
    for L in args.letters:
        r = evaluate_letter(L, n_iter=args.n_iter, tol=args.tol)
        rows.append(r)
        vals = " ".join(f"{r[c]:9.3f}" for c in COLS)
        print(f"{L:2} {r['n_demos']:5d} {r['n_iter']:5d} {r['fit_s']:6.2f} {vals}", flush=True)
    means = {c: float(np.mean([r[c] for r in rows])) for c in COLS}
    med = {c: float(np.median([r[c] for r in rows])) for c in COLS}
    print(f"{'mean':>22} " + " ".join(f"{means[c]:9.3f}" for c in COLS))
    print(f"{'median':>22} " + " ".join(f"{med[c]:9.3f}" for c in COLS))
    ew = [r["evidence_weight"] for r in rows]
    print(f"evidence weight of lqt_ess (the skills' rule): {min(ew):.4f}-{max(ew):.4f}")
    s2 = np.sqrt(2.0)
    print(
        "mean velocity RMSE per component (Euclidean / sqrt 2, the unit of the issue's "
        f"reference numbers): HSMM {means['rmse'] / s2:.3f}, with the skill's floor "
        f"{means['rmse_floor'] / s2:.3f} (positions only {means['rmse_floorx'] / s2:.3f}), "
        "old alpha "
        f"{means['rmse_alpha'] / s2:.3f}, baseline {means['rmse_base'] / s2:.3f}"
    )
    wins = {
        "dtw HSMM < GMR": sum(r["dtw_hsmm"] < r["dtw_gmr"] for r in rows),
        "end HSMM < GMR": sum(r["end_hsmm"] < r["end_gmr"] for r in rows),
        "dtw HSMM+floor < GMR": sum(r["dtw_hsmm_floor"] < r["dtw_gmr"] for r in rows),
        "end HSMM+floor < GMR": sum(r["end_hsmm_floor"] < r["end_gmr"] for r in rows),
        "dtw HSMM < DMP": sum(r["dtw_hsmm"] < r["dtw_dmp"] for r in rows),
        "dtw LQT < DMP": sum(r["dtw_lqt"] < r["dtw_dmp"] for r in rows),
        "end LQT < DMP": sum(r["end_lqt"] < r["end_dmp"] for r in rows),
        "dtw LQT-ess < DMP": sum(r["dtw_lqt_ess"] < r["dtw_dmp"] for r in rows),
        "end HSMM < DMP": sum(r["end_hsmm"] < r["end_dmp"] for r in rows),
        "rmse < base": sum(r["rmse"] < r["rmse_base"] for r in rows),
    }
    print("letters won: " + ", ".join(f"{k} {v}/{len(rows)}" for k, v in wins.items()))
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
