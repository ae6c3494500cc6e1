"""Speed of the cooperative-holding simulation with the person model and the learner in the loop.

    python -m benchmarks.cooperative [--task 1d|3d] [--segments 10] [--repeats 3]

Runs sessions of condition 4 (sEMG synthesis, envelope, 30-tap estimator, GPOMDP learner,
admittance, DLS IK, 1 kHz joint impedance, MuJoCo) and of condition 2 (no learner) in this
process and prints the real-time factor (simulated s per wall-clock s and per CPU s; best of
``--repeats``), with the machine's load average, since the study's machine is shared.
Target (issue 11): >= 10x real time.
"""

from __future__ import annotations

import argparse
import os
import time

from experiments.coop.sim import SessionConfig, run_session, workspace


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.cooperative")
    ap.add_argument("--segments", type=int, default=10, help="2-s segments per session")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--task", choices=("1d", "3d"), default="1d")
    args = ap.parse_args(argv)
    cfg = SessionConfig.for_task(args.task, n_segments=args.segments)
    workspace(cfg)  # build the scene outside the timing
    print(f"task {args.task}; load average before: {os.getloadavg()}, cores: {os.cpu_count()}")
    for cond in ("drift+gpomdp", "fixed"):
        best_wall = best_cpu = 0.0
        for rep in range(args.repeats):
            w0, c0 = time.perf_counter(), time.process_time()
            r = run_session(cond, rep, 0, cfg)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            best_wall = max(best_wall, r["sim_s"] / wall)
            best_cpu = max(best_cpu, r["sim_s"] / cpu)
        print(
            f"{cond:>13}: {r['sim_s']:.0f} s simulated per session; real-time factor "
            f"{best_wall:5.1f}x wall, {best_cpu:5.1f}x CPU (best of {args.repeats}); "
            f"per 5 ms tick {1e3 * r['sim_s'] / best_wall / (r['sim_s'] * 200):.3f} ms"
        )
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
