"""The warm start: a seed's preparation with a cold and a warm JAX compilation cache (run by
hand, prints numbers).

    python -m benchmarks.warmstart [--task button] [--seed 0] [--repeats 2] [--quick]

A seed's preparation (:func:`experiments.conditions.prepare_seed`: the teacher's 6
demonstrations with sEMG, the stiffness, the two HSMMs, the baselines and policies) runs in a
fresh Python process each time, so that JAX's in-memory caches start empty as in a new study:

- "off": no persistent cache (``HSMMGMR_COMPILE_CACHE=0``, what the studies did before);
- "cold": the cache on, in a new empty folder (the first run on a machine);
- "warm": the cache on, in the folder the cold run just filled (every later run).

Interleaved off, cold, warm per repeat; each row is the wall time of ``prepare_seed`` inside
its process (imports and process start excluded) and the cache's size after it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = """
import json, sys, time
from pathlib import Path
from hsmmgmr import _compile_cache
folder = sys.argv[4]
if folder != "off":
    assert _compile_cache.enable(folder) is not None
from experiments import conditions as C
cfg = C.paper_config(sys.argv[1], quick=sys.argv[3] == "1", seed=int(sys.argv[2]))
tic = time.perf_counter()
prep = C.prepare_seed(cfg, int(sys.argv[2]), Path(sys.argv[5]))
print("RESULT", json.dumps({"prepare_s": time.perf_counter() - tic, **prep["timings"]}))
"""


def _run(task: str, seed: int, quick: bool, folder: str, out: str) -> dict:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    if folder == "off":
        env["HSMMGMR_COMPILE_CACHE"] = "0"
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, task, str(seed), "1" if quick else "0", folder, out],
        cwd=Path(__file__).resolve().parents[1],
        env=env,
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-3000:])
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT "))
    return json.loads(line[len("RESULT ") :])


def _size(folder: str) -> tuple[int, float]:
    files = [p for p in Path(folder).rglob("*") if p.is_file()]
    return len(files), sum(p.stat().st_size for p in files) / 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.warmstart", description=__doc__)
    ap.add_argument("--task", choices=("button", "box"), default="button")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="the --quick study's seed (smaller)")
    args = ap.parse_args(argv)
    print(f"{args.task} seed {args.seed}{' (quick)' if args.quick else ''}: prepare_seed [s]")
    print(f"{'run':>6} {'cache':>6} {'prepare':>8} {'training':>9} {'files':>6} {'MB':>7}")
    rows: dict[str, list[float]] = {"off": [], "cold": [], "warm": []}
    with tempfile.TemporaryDirectory(prefix="warmstart-") as tmp:
        for r in range(args.repeats):
            cache = str(Path(tmp) / f"cache{r}")
            for kind in ("off", "cold", "warm"):
                out = str(Path(tmp) / f"out{r}{kind}")
                t = _run(args.task, args.seed, args.quick, "off" if kind == "off" else cache, out)
                n, mb = _size(cache) if kind != "off" else (0, 0.0)
                rows[kind].append(t["prepare_s"])
                print(
                    f"{r:>6} {kind:>6} {t['prepare_s']:8.2f} {t['training_s']:9.2f} "
                    f"{n:>6} {mb:7.1f}",
                    flush=True,
                )
    for kind, v in rows.items():
        print(f"{kind:>5}: min {min(v):.2f} s, mean {sum(v) / len(v):.2f} s")
    gain = [c - w for c, w in zip(rows["cold"], rows["warm"], strict=True)]
    print(f"cold - warm, same repeat: {', '.join(f'{g:.2f}' for g in gain)} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
