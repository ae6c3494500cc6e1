"""A grid of model settings x seeds of the button or box study: ``python -m experiments.sweep``.

``python -m experiments.sweep --study button_press --seeds 0-19 --set n_states_motion=10,15,20
--set var_floor=auto,none --executor ray --out results/sweep``

Each *cell* is one combination of the ``--set`` values and one seed: a study of that seed
(:func:`experiments.conditions.run_study`'s numbers) written to
``OUT/<setting>/seed_<s>/results.json`` (with its CSV tables and ``cell.json``, the cell's
own settings). ``OUT/cells.csv`` has one row per cell and condition (the primary metrics),
``OUT/summary.csv`` one per setting and condition: each primary metric's mean over the seeds
with its 95 % Student-t interval; ``OUT/summary.png`` draws them.

Resuming: a cell whose folder holds a complete results.json (not partial) for the same
``cell.json`` is not run again, so a rerun after an interruption runs only what is left, and a
rerun of a finished sweep runs nothing. Ctrl-C stops the running cells (each writes its
finished trials, marked partial, which a rerun replaces) and leaves every finished cell as it
is; the summary is written for the finished cells and the exit status is 130.

All cells run on one executor (:mod:`experiments.executor`), pipelined: while one cell's
rollouts run, the next cells' teacher runs and trainings are tasks beside them.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path

from hsmmgmr._atomic import atomic_write

#: Studies a sweep runs (the button and box studies share their runner; the others join the
#: executor seam when their restructuring lands).
STUDIES = {"button_press": "button", "box_push": "box"}
#: Primary metrics of the summary, per condition (results.json's condition entries).
PRIMARY = ("success_rate", "fragile_success_rate", "scc_paper_joint", "rmse_position_m")
#: Those <= 1 (all are >= 0): their Student-t intervals over a few seeds are clipped.
BOUNDED = ("success_rate", "fragile_success_rate", "scc_paper_joint")


def _floor(text: str):
    t = text.strip().lower()
    if t == "auto":
        return "auto"
    if t == "none":
        return None
    return float(text)


def _choice(*names):
    def parse(text: str) -> str:
        if text not in names:
            raise ValueError(f"must be one of {names}, got {text!r}")
        return text

    return parse


def _positive_int(text: str) -> int:
    v = int(text)
    if v < 1:
        raise ValueError(f"must be >= 1, got {v}")
    return v


def _positive_float(text: str) -> float:
    v = float(text)
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"must be a positive number, got {text!r}")
    return v


#: What each ``--set`` name changes (the sweep's --help).
SETTING_HELP = {
    "n_states_motion": "K of the motion HSMM on [q, dq] (paper: 15 button, 12 box)",
    "n_states_stiffness": "K of the stiffness HSMM on [q, k] (paper: 20 button, 15 box)",
    "n_demos": "demonstrations recorded per seed (paper: 6 button, 5 box)",
    "n_iter": "EM iterations at most",
    "trials": "randomised trials per condition",
    "var_floor": "the HSMMs' variance floor: auto (from the demonstrations' spread), none, or "
    "a number",
    "reg_covar": "relative covariance regularisation of both HSMMs (default 0.01)",
    "reproduction": "the HSMM conditions' reproduction: gmr (eq. 20, the paper's) or lqt (the "
    "tracker); the -lqt conditions always track",
    "k_max_scale": "eq. 10's upper stiffness limits (and condition high's K_max) times this",
    "reference": "what the velocity model learns: auto, measured or equilibrium",
}

#: ``--set`` names: the StudyConfig field each sets, and its parser.
SETTINGS = {
    "n_states_motion": ("states_motion", _positive_int),
    "n_states_stiffness": ("states_stiffness", _positive_int),
    "n_demos": ("n_demos", _positive_int),
    "n_iter": ("n_iter", _positive_int),
    "trials": ("trials", _positive_int),
    "var_floor": ("var_floor", _floor),
    "reg_covar": ("reg_covar", _positive_float),
    "reproduction": ("reproduction", _choice("gmr", "lqt")),
    "k_max_scale": ("k_max_scale", _positive_float),
    "reference": ("reference", _choice("auto", "measured", "equilibrium")),
}


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-19"``, ``"0,1,5"`` or ``"0-3,7"`` -> the seeds, in order, without repeats."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        a, dash, b = part.partition("-")
        try:
            lo, hi = (int(a), int(b)) if dash else (int(a), int(a))
        except ValueError:
            raise ValueError(f"--seeds: {part!r} is not a seed or a range a-b") from None
        if hi < lo:
            raise ValueError(f"--seeds: empty range {part!r}")
        seeds += [s for s in range(lo, hi + 1) if s not in seeds]
    if not seeds:
        raise ValueError("--seeds is empty")
    return tuple(seeds)


def parse_set(items: Sequence[str]) -> list[tuple[str, list]]:
    """``["n_states_motion=10,15", ...]`` -> ``[("n_states_motion", [10, 15]), ...]``."""
    out: list[tuple[str, list]] = []
    for item in items:
        name, eq, values = item.partition("=")
        name = name.strip()
        if not eq or not values.strip():
            raise ValueError(f"--set needs NAME=V1,V2,..., got {item!r}")
        if name not in SETTINGS:
            raise ValueError(f"--set: unknown setting {name!r} (one of {', '.join(SETTINGS)})")
        if any(n == name for n, _ in out):
            raise ValueError(f"--set {name} given twice")
        parse = SETTINGS[name][1]
        try:
            vals = [parse(v.strip()) for v in values.split(",")]
        except ValueError as exc:
            raise ValueError(f"--set {name}: {exc}") from None
        out.append((name, vals))
    return out


def _label(setting: dict) -> str:
    """The setting's row label and folder name (``default`` without --set)."""
    if not setting:
        return "default"
    return ",".join(f"{k}={'none' if v is None else v}" for k, v in setting.items())


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.=," else "_" for c in label).replace(",", "__")


def make_cells(args) -> list[dict]:
    """The grid: every setting (product of the --set values, in the order given) x seed."""
    from experiments import conditions as C

    grid = parse_set(args.set or [])
    names = [n for n, _ in grid]
    cells = []
    for values in itertools.product(*(v for _, v in grid)) if grid else [()]:
        setting = dict(zip(names, values, strict=True))
        label = _label(setting)
        for s in parse_seeds(args.seeds):
            cfg = C.paper_config(STUDIES[args.study], quick=args.quick, trials=args.trials)
            cfg.seeds = (s,)
            cfg.figures = args.figures
            cfg.sweep = not args.no_gain_sweep
            for name, v in setting.items():
                setattr(cfg, SETTINGS[name][0], v)
            out = Path(args.out) / _slug(label) / f"seed_{s}"
            key = {
                "study": args.study,
                "setting": {k: v for k, v in setting.items()},
                "seed": s,
                "quick": cfg.quick,
                "trials": cfg.trials,
                "gain_sweep": cfg.sweep,
            }
            cells.append({"label": label, "seed": s, "cfg": cfg, "out": out, "key": key})
    return cells


def is_complete(cell: dict) -> bool:
    """The cell's folder holds complete results of this very cell."""
    try:
        key = json.loads((cell["out"] / "cell.json").read_text())
        res = json.loads((cell["out"] / "results.json").read_text())
    except (OSError, ValueError):
        return False
    return key == json.loads(json.dumps(cell["key"])) and res.get("partial") is False


def _metric(entry: dict, name: str):
    v = entry.get(name)
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else None


def write_summary(out: Path, cells: list[dict]) -> dict[str, Path]:
    """cells.csv, summary.csv and summary.png of the complete cells; returns the paths."""
    from experiments.common import mean_interval

    rows, by_setting = [], {}
    for cell in cells:
        if not is_complete(cell):
            continue
        res = json.loads((cell["out"] / "results.json").read_text())
        for cond, entry in res["conditions"].items():
            row = {"setting": cell["label"], "seed": cell["seed"], "condition": cond}
            row.update({m: _metric(entry, m) for m in PRIMARY})
            row["trials"] = entry.get("trials")
            row["results"] = str(cell["out"].relative_to(out) / "results.json")
            rows.append(row)
            by_setting.setdefault((cell["label"], cond), []).append(row)
    paths = {"cells": out / "cells.csv", "summary": out / "summary.csv"}
    with atomic_write(paths["cells"], "w", newline="") as fh:
        w = csv.DictWriter(
            fh, fieldnames=["setting", "seed", "condition", "trials", *PRIMARY, "results"]
        )
        w.writeheader()
        w.writerows(rows)
    summary = []
    for (label, cond), rs in by_setting.items():
        row = {"setting": label, "condition": cond, "n_seeds": len(rs)}
        row["seeds"] = " ".join(str(r["seed"]) for r in rs)
        for m in PRIMARY:
            vals = [r[m] for r in rs if r[m] is not None]
            mean, lo, hi = mean_interval(vals) if vals else (None, None, None)
            if vals:  # every primary metric is >= 0, rates and |SCC| <= 1: clip the interval
                lo, hi = max(0.0, lo), (min(1.0, hi) if m in BOUNDED else hi)
            mean, lo, hi = (None if v is None else float(f"{v:.6g}") for v in (mean, lo, hi))
            row.update({m: mean, f"{m}_ci95_lo": lo, f"{m}_ci95_hi": hi})
        summary.append(row)
    cols = ["setting", "condition", "n_seeds", "seeds"]
    cols += [c for m in PRIMARY for c in (m, f"{m}_ci95_lo", f"{m}_ci95_hi")]
    with atomic_write(paths["summary"], "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(summary)
    if summary:
        paths["figure"] = _figure(out / "summary.png", summary)
    return paths


def _figure(path: Path, summary: list[dict]) -> Path:
    """One panel per primary metric: each condition's mean over the seeds with its 95 %
    interval, one marker colour per setting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(dict.fromkeys(r["setting"] for r in summary))
    conds = list(dict.fromkeys(r["condition"] for r in summary))
    metrics = [m for m in PRIMARY if any(r[m] is not None for r in summary)]
    fig, axes = plt.subplots(
        len(metrics),
        1,
        figsize=(max(6.0, 0.55 * len(conds) + 2), 2.4 * len(metrics)),
        squeeze=False,
    )
    width = 0.8 / max(1, len(labels))
    rows = {(r["setting"], r["condition"]): r for r in summary}
    for ax, m in zip(axes[:, 0], metrics, strict=True):
        for j, label in enumerate(labels):
            xs, ys, err = [], [], [[], []]
            for i, c in enumerate(conds):
                r = rows.get((label, c))
                if r is None or r[m] is None:
                    continue
                xs.append(i - 0.4 + width * (j + 0.5))
                ys.append(r[m])
                err[0].append(r[m] - r[f"{m}_ci95_lo"])
                err[1].append(r[f"{m}_ci95_hi"] - r[m])
            ax.errorbar(xs, ys, yerr=err, fmt="o", ms=4, capsize=2, label=label)
        ax.set_ylabel(m.replace("_", " "), fontsize=8)
        ax.set_xticks(range(len(conds)))
        ax.set_xticklabels(conds, fontsize=7, rotation=45)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="best")
    axes[0, 0].set_title("mean over seeds, 95 % interval", fontsize=9)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    import argparse

    from experiments import conditions as C
    from experiments import executor as engines
    from experiments.cells import run_cells

    ap = argparse.ArgumentParser(
        prog="python -m experiments.sweep",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="settings (--set NAME=V1,V2,...):\n"
        + "\n".join(f"  {k:<19} {v}" for k, v in SETTING_HELP.items())
        + "\n\noutputs: OUT/<setting>/seed_<s>/results.json (+ CSV tables, cell.json), "
        "OUT/cells.csv,\n  OUT/summary.csv, OUT/summary.png (docs/performance.md: on a cluster)",
        description=textwrap.fill(
            "A grid of settings x seeds of the button or box study: one results.json per "
            "cell, cells.csv, summary.csv (mean and 95 % interval over the seeds) and "
            "summary.png. Complete cells are not run again (resume after an interruption).",
            88,
        ),
    )
    ap.add_argument("--study", choices=sorted(STUDIES), default="button_press")
    ap.add_argument("--seeds", default="0,1", help="seeds: 0-19, 0,1,5 or 0-3,7 (default 0,1)")
    ap.add_argument(
        "--set",
        action="append",
        metavar="NAME=V1,V2",
        help=f"a setting's values (repeatable: the grid is their product); NAME one of "
        f"{', '.join(SETTINGS)}",
    )
    ap.add_argument("--out", default="results/sweep", help="output folder (default: %(default)s)")
    ap.add_argument("--trials", type=int, default=None, help="trials per condition (default 20)")
    ap.add_argument(
        "--jobs",
        type=int,
        default=0,
        help="workers (default 0: one per CPU core, or every CPU of the joined Ray cluster)",
    )
    ap.add_argument("--quick", action="store_true", help="smoke-size cells (2 demos, 2 trials)")
    ap.add_argument("--figures", action="store_true", help="each cell's own figures too")
    ap.add_argument("--no-gain-sweep", action="store_true", help="skip condition 1's gain sweep")
    engines.add_arguments(ap)
    args = ap.parse_args(argv)
    if args.trials is not None and args.trials < 1:
        ap.error(f"--trials must be >= 1, got {args.trials}")
    try:
        cells = make_cells(args)
    except ValueError as exc:
        ap.error(str(exc))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    todo = [c for c in cells if not is_complete(c)]
    C._log(
        f"[sweep] {len(cells)} cells ({len(cells) // len(parse_seeds(args.seeds))} settings x "
        f"{len(parse_seeds(args.seeds))} seeds): {len(cells) - len(todo)} complete, "
        f"{len(todo)} to run"
    )
    interrupted = False
    if todo:
        ex = engines.from_args(args, ap)
        tic = time.perf_counter()
        for c in todo:
            c["out"].mkdir(parents=True, exist_ok=True)
            with atomic_write(c["out"] / "cell.json", "w") as fh:
                json.dump(c["key"], fh, indent=1)

        def on_cell(i, per_seed, intr, t_start):
            c = todo[i]
            C.write_study(c["cfg"], c["out"], per_seed, intr, t_start, ex)
            state = "interrupted (partial, run again on resume)" if intr else "complete"
            n_done = sum(is_complete(x) for x in cells)
            C._log(
                f"[sweep] cell {c['label']} seed {c['seed']}: {state} ({n_done}/{len(cells)} "
                f"complete, {time.perf_counter() - tic:.0f} s)"
            )

        def on_error(i, exc):
            c = todo[i]
            print(f"[sweep] cell {c['label']} seed {c['seed']} failed: {exc!r}", file=sys.stderr)

        try:
            interrupted = run_cells(
                [(c["cfg"], c["out"]) for c in todo], ex, on_cell, on_error=on_error
            )
        except KeyboardInterrupt:  # before any task ran
            interrupted = True
        finally:
            ex.close()
    paths = write_summary(out, cells)
    n_done = sum(is_complete(c) for c in cells)
    C._log(f"[sweep] {n_done}/{len(cells)} cells complete; wrote {paths['summary']}")
    if interrupted:
        return 130
    return 0 if n_done == len(cells) else 1


if __name__ == "__main__":
    sys.exit(main())
