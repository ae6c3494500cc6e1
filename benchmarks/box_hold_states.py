"""Why box trials under the hold tip over: the filtered state sequence of condition 3-hold
with models trained from two sets of demonstrations (run by hand, prints numbers).

    python -m benchmarks.box_hold_states [--seed 0] [--trials 0,2]

The demonstrations are recorded with the default held damping design ("held") or with the
damping designed at every 1 kHz step ("perstep": the teacher only, through
:func:`benchmarks.refactor_neutral.per_step_controllers`). The rollouts use the default
controller in both cases. For each trial the script prints success, largest excursion, the
lead ``|q_cmd - q|`` during the hold, and per state of the motion model its occupancy time and
mean commanded and measured joint speed (states from :meth:`HSMM.forward` on the rollout's
measured angles).
docs/experiments.md quotes the output of 2026-12-16.
"""

from __future__ import annotations

import argparse
import pickle
import tempfile
from pathlib import Path

import numpy as np

import experiments.conditions as C
import hsmmgmr.robots.rollout as R
from benchmarks.refactor_neutral import R_CONTROLLER, per_step_controllers


def _rollouts(world: str, seed: int, trials: list[int], out: Path) -> None:
    if world == "perstep":
        per_step_controllers()
    cfg = C.paper_config("box", seed=seed)
    cfg.trials = max(trials) + 1
    try:
        prep = C.prepare_seed(cfg, seed, out / world)
    finally:
        R._controller = R_CONTROLLER  # the rollouts: the default controller in both worlds
    C._init_worker(pickle.dumps({seed: prep["state"]}))
    sk = prep["skill"]
    for j in prep["jobs"]:
        if j["condition"] != "3-hold" or j["meta"]["trial"] not in trials:
            continue
        r = C._run_job(j)
        pol = C._WORKER[seed]["policies"]["3"]
        tr = {k: np.asarray(v) for k, v in pol.trace_.items()}
        t, q, dqc = tr["t"], tr["q"], tr["dq_cmd"]
        states = np.argmax(sk.motion_model_.forward(q, sk.q_dims), axis=1)
        h0, hd = j["hold"]
        held = (t >= h0) & (t < h0 + hd)
        lead = np.abs(tr["q_cmd"] - q)[held].max()
        dq = np.r_[np.zeros((1, q.shape[1])), np.diff(q, axis=0) / np.diff(t)[:, None]]
        st = r["stats"]
        print(
            f"{world:>7} trial {j['meta']['trial']}: success {st['success']}, excursion "
            f"{st['max_excursion_m']:.3f} m, hold {h0:.2f}-{h0 + hd:.2f} s, max lead during "
            f"the hold {lead:.3f} rad, motion ended at {st.get('motion_ended_at_s')} s"
        )
        for s in sorted(set(states.tolist())):
            m = states == s
            print(
                f"          state {s:2d}: {m.sum() * (t[1] - t[0]):.2f} s, from {t[m][0]:.2f} s, "
                f"|dq_cmd| {np.linalg.norm(dqc[m], axis=1).mean():.2f}, "
                f"|dq| {np.linalg.norm(dq[m], axis=1).mean():.2f} rad/s"
            )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", default="0,2", help="comma-separated trial indices")
    args = ap.parse_args(argv)
    trials = [int(x) for x in args.trials.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        for world in ("held", "perstep"):
            _rollouts(world, args.seed, trials, Path(tmp))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
