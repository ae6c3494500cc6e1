"""Cooperative holding with virtual force sensing (seed 002).

``python -m experiments.cooperative_holding [--task 1d|3d] [--quick] [--out DIR] [--seed N]
[--trials N] [--segments N] [--jobs N]``

The Panda and a simulated person carry a 2 kg load; the robot feels the person only through
sEMG (tapped-delay estimator fitted in a calibration phase), moves under the seed's admittance
law, and - under drift of the sEMG - adapts on line by the seed's GPOMDP or by the task-error
RLS (:mod:`experiments.coop`, docs/cooperative_holding.md). Six conditions over seeded
trials; writes results.json, CSV tables and figures.
"""

from __future__ import annotations

import sys
from pathlib import Path


def main(argv=None) -> int:
    import argparse

    from experiments.coop.study import StudyConfig, format_tables, run_study

    ap = argparse.ArgumentParser(
        prog="python -m experiments.cooperative_holding",
        description="Seed 002's cooperative holding, simulated: oracle, fixed estimator, "
        "fixed estimator under sEMG drift, estimator + GPOMDP under drift, no estimator, "
        "estimator + task-error RLS under drift; "
        "seeded trials, 95 %% intervals, results.json, CSV tables and figures.",
    )
    ap.add_argument(
        "--task",
        choices=("1d", "3d"),
        default="1d",
        help="1d: load height (section 3.3), 20 segments of 2 s; 3d: reaching 0.2 m along x or "
        "z (section 4.3), 9 segments of 2.5 s (the seed's episode)",
    )
    ap.add_argument("--out", default=None, help="output folder (results/cooperative[_3d])")
    ap.add_argument("--seed", type=int, default=None, help="study seed (default 1)")
    ap.add_argument("--trials", type=int, default=None, help="trials per condition (10)")
    ap.add_argument(
        "--segments", type=int, default=None, help="segments per session (1d: 20, 3d: 9)"
    )
    from experiments import executor as engines

    engines.add_jobs_argument(ap)
    ap.add_argument("--quick", action="store_true", help="6 trials of 14 (3d: 9) segments")
    ap.add_argument(
        "--variant",
        choices=("delay", "activation"),
        default="delay",
        help="estimator and learner state: 30-tap delay line (sec. 4.3) or the activation "
        "filter (sec. 4.4)",
    )
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    engines.add_arguments(ap)
    args = ap.parse_args(argv)
    args.jobs = engines.default_jobs(args)
    if args.out is None:
        args.out = "results/cooperative" + ("_3d" if args.task == "3d" else "")
    try:
        cfg = StudyConfig.make(
            quick=args.quick,
            trials=args.trials,
            seed=args.seed,
            segments=args.segments,
            task=args.task,
            jobs=args.jobs,
            variant=args.variant,
            figures=not args.no_figures,
        )
    except ValueError as exc:
        ap.error(str(exc))
    ex = engines.from_args(args, ap)  # the warm start too (JAX's compilation cache)
    try:
        results = run_study(cfg, args.out, executor=ex)
    finally:
        ex.close()
    print()
    print(format_tables(results))
    print()
    print(f"wrote {Path(args.out) / 'results.json'} ({results['timings']['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
