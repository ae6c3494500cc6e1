"""Costs behind docs/emg_reach.md: LM solvers on the seed-003 network, one assessment task.

``python -m benchmarks.emg_reach`` prints, for the 7 -> 10 -> 10 -> 4 network on 2000 rows of
the study's training features: the time and final loss of ``trainlm`` (normal equations) and of
MINPACK's LM (``scipy.optimize.least_squares(method="lm")``) for the same evaluation budget,
then the wall time of one assessment task per simulated second.
"""

from __future__ import annotations

import pickle
import time

import numpy as np

from experiments import emg_reach as er
from hsmmgmr.models.decoder import MLPDecoder


def main() -> None:
    cfg = er.ReachConfig(decoders=("linear",), sessions=("nominal",), controls=())
    tic = time.perf_counter()
    tr = er.train(cfg)
    print(f"training phase (recording, features, ridge): {time.perf_counter() - tic:.1f} s")
    skip = int(0.5 * er.FS_EMG)
    X, Y = tr["X"][skip:], tr["Y"][skip:]
    for solver, budget in (("trainlm", 30), ("minpack", 60)):
        tic = time.perf_counter()
        dec = MLPDecoder(n_points=2000, epochs=budget, solver=solver, seed=cfg.seed).fit(X, Y)
        print(
            f"{solver:>8} (budget {budget}): {time.perf_counter() - tic:6.2f} s, "
            f"loss {dec.loss_init_:.3f} -> {dec.loss_:.4f}, {dec.nfev_} residual evaluations"
        )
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
    er._init_worker(pickle.dumps(state))
    target = np.asarray(er.CENTRE) + np.array([0.0, 0.3, 0.0])
    job = {"decoder": "linear", "session": "nominal", "index": 0, "target": target}
    tic = time.perf_counter()
    r = er.run_task({**job, "seed": [cfg.seed, 5, 0], "keep_traj": False})
    wall = time.perf_counter() - tic
    sim = r["duration_s"] + cfg.pause_s
    print(f"one task: {sim:.1f} s simulated in {wall:.1f} s wall ({1e3 * wall / sim:.0f} ms/s)")


if __name__ == "__main__":
    main()
