"""Rollouts per second and the cost of a task on each executor (run by hand, prints numbers).

    python -m benchmarks.executor [--rollouts 40] [--noop 1000] [--executors process,ray]

One seed of the button study is prepared once (the paper's size: 6 demonstrations, K = 15 /
20, the full 8 s rollouts); then for each executor and 1 and 2 workers:

- "rollouts/s": the seed's first ``--rollouts`` rollouts (every condition of the first trials),
  submitted at once with the seed's state shared, timed from the first submit to the last
  result; the executor's start (a pool's processes, a local Ray cluster) is timed apart;
- "per task": ``--noop`` tasks that return at once, the same way: what the engine adds to each
  task (submission, scheduling, the result's way back), in wall time per task.

The same rollouts give the same numbers on every executor (checked here on the success flags
and peak forces; tests/experiments/test_executor.py checks results.json).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path


def _noop(x: int, shared: dict) -> int:
    return x


def _time(ex, fn, items, shared) -> tuple[float, list]:
    tic = time.perf_counter()
    tasks = [ex.submit(fn, it, shared=shared) for it in items]
    out = [t.result() for t in tasks]
    return time.perf_counter() - tic, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.executor", description=__doc__)
    ap.add_argument("--rollouts", type=int, default=40)
    ap.add_argument("--noop", type=int, default=1000)
    ap.add_argument("--executors", default="process,ray")
    ap.add_argument("--workers", default="1,2")
    args = ap.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from experiments import conditions as C
    from experiments.executor import make_executor
    from hsmmgmr import _compile_cache

    folder = _compile_cache.enable()
    setup = _compile_cache.Enable(str(folder)) if folder else None
    cfg = C.paper_config("button", seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        tic = time.perf_counter()
        prep = C.prepare_seed(cfg, 0, Path(tmp))
        print(f"prepared button seed 0 in {time.perf_counter() - tic:.1f} s", flush=True)
    jobs = prep["jobs"][: args.rollouts]
    states = {0: prep["state"]}
    print(f"{len(jobs)} rollouts of {prep['duration']:g} s simulated; {args.noop} no-op tasks")
    print(
        f"{'executor':>9} {'workers':>7} {'start s':>8} {'rollouts/s':>10} "
        f"{'1st round s':>11} {'per task us':>11}"
    )
    ref = None
    for name in args.executors.split(","):
        for n in (int(w) for w in args.workers.split(",")):
            tic = time.perf_counter()
            ex = make_executor(name, n, setup=setup)
            shared = ex.share(states)
            # warm the workers (imports, the shared state, the first compile of each policy):
            # one round of rollouts, timed apart
            warm_s, _ = _time(ex, C._run_job, jobs[: max(n, 1) * 2], shared)
            start_s = time.perf_counter() - tic - warm_s
            wall, res = _time(ex, C._run_job, jobs, shared)
            noop_wall, _ = _time(ex, _noop, range(args.noop), ex.share({}))
            ex.close()
            got = [(r["stats"]["success"], round(r["stats"]["peak_force_n"], 9)) for r in res]
            same = "" if ref is None or got == ref else "  (RESULTS DIFFER)"
            ref = ref or got
            print(
                f"{name:>9} {n:>7} {start_s:8.1f} {len(jobs) / wall:10.2f} {warm_s:11.1f} "
                f"{1e6 * noop_wall / args.noop:11.0f}{same}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
