"""Do the CLI's defaults give the study's skill? Train on the study's demonstrations with the
CLI's settings and with the study's, one setting changed at a time, and press the button.

    OPENBLAS_NUM_THREADS=1 python -m benchmarks.cli_defaults [--seed 0] [--out DIR]

Prints, per setting: EM iterations and convergence of both models, the final log-likelihoods,
and success / peak force of the simulated press from the first three demonstrations' starts.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from hsmmgmr.demo_stiffness import stiffness_from_emg
from hsmmgmr.policies import make_policy
from hsmmgmr.robots.model import panda_model
from hsmmgmr.robots.rollout import rollout
from hsmmgmr.robots.scenes import ButtonTask
from hsmmgmr.robots.teacher import record_demonstrations
from hsmmgmr.skill import DEFAULT_N_ITER, Skill

SETTINGS = {
    "study (K 15/20)": dict(n_states_motion=15, n_states_stiffness=20),
    "study, n_iter 60 (the former study limit)": dict(
        n_states_motion=15, n_states_stiffness=20, n_iter=60
    ),
    "CLI --states 15 (K2 = K)": dict(n_states_motion=15, n_states_stiffness=15),
}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="/tmp/hsmmgmr_cli_defaults")
    args = ap.parse_args(argv)
    out = Path(args.out) / f"seed_{args.seed}"
    demos = record_demonstrations(ButtonTask(), 6, seed=args.seed, out_dir=out, progress=False)
    ks, cal = stiffness_from_emg(
        demos,
        preset="button",
        calibration_rest=out / "calibration_rest.csv",
        calibration_mvc=out / "calibration_mvc.csv",
        return_calibration=True,
    )
    print(f"DEFAULT_N_ITER = {DEFAULT_N_ITER}; seed {args.seed}; 6 button demonstrations")
    for name, kw in SETTINGS.items():
        tic = time.perf_counter()
        sk = Skill(seed=args.seed, **kw).fit(
            demos, stiffness=ks, calibration=cal, robot=panda_model()
        )
        fit_s = time.perf_counter() - tic
        res = []
        for m in range(3):
            task = ButtonTask()
            pol = make_policy("3", sk, horizon=1.25 * float(np.max(sk.durations_)))
            log = rollout(task, pol, duration=float(task.duration), q0=demos[m].q[0])
            res.append(f"{'ok' if log.success else 'FAIL'} {float(np.max(log.force_norm)):.1f} N")
        mm, ms = sk.motion_model_, sk.stiffness_model_
        print(
            f"{name:<44} EM motion {mm.n_iter_} ({'conv' if mm.converged_ else 'NOT conv'}), "
            f"stiffness {ms.n_iter_} ({'conv' if ms.converged_ else 'NOT conv'}); "
            f"fit {fit_s:.0f} s; presses: {', '.join(res)}"
        )


if __name__ == "__main__":
    main()
