"""Is the refactor of issue 10 neutral? HEAD's button study with the three deliberate changes
since commit 10a925f switched back, compared trial by trial with 10a925f (run by hand).

The three changes, each made on purpose and each switched back here by a patch that lives in
this process only:

1. the EM limit: 60 iterations at 10a925f, ``hsmmgmr.skill.DEFAULT_N_ITER`` = 100 now;
2. the damping design: at 10a925f the eigen damping was designed at every 1 kHz step from
   MuJoCo's M(q); the held design of issue 13 redesigns at policy ticks only (and when q moved
   more than ``REDESIGN_DQ``). Patched back with a controller that redesigns at every step,
   in the teacher's recording and in the rollouts;
3. the GMM's stopping rule (condition 2b): at 10a925f the absolute change of the mean
   log-likelihood below ``tol``; issue 10 gave the GMM the HSMM's relative rule.

Usage (``--jobs 1``: the patches are not in worker processes)::

    git worktree add /tmp/old 10a925f
    (cd /tmp/old && PYTHONPATH=/tmp/old python -m experiments.button_press \\
        --seeds 0,1 --trials 4 --jobs 1 --no-figures --out /tmp/neutral/old)
    python -m benchmarks.refactor_neutral run --seeds 0,1 --trials 4 --no-figures \\
        --out /tmp/neutral/head
    python -m benchmarks.refactor_neutral compare /tmp/neutral/old/table_trials.csv \\
        /tmp/neutral/head/table_trials.csv

It prints, per condition, how many trials differ by more than the 6-digit rounding of HEAD's
CSV and the largest relative difference. Measured 2026-12-16: all 120 trials agree (largest
relative difference 4.9e-6); without patch 3 condition 2b differs by up to 0.9 %, without
patches 1 and 2 every condition does (the demonstrations move).
"""

from __future__ import annotations

import collections
import csv
import sys

import mujoco
import numpy as np

import experiments.conditions as C
import experiments.paper.study as S
import hsmmgmr.models._em as E
import hsmmgmr.robots.rollout as R
from hsmmgmr.robots.controller import ImpedanceController

OLD_N_ITER = 60
TOL_6_DIGITS = 2e-5


class PerStepDesign(ImpedanceController):
    """The control step of 10a925f: the damping designed at every 1 kHz step from MuJoCo's
    M(q) (``mj_fullM`` of the scene's state after ``mj_step1``, as the old rollout did)."""

    def __init__(self, scene, damping: str) -> None:
        super().__init__(scene.panda, damping=damping)
        self._scene = scene
        self._M = np.zeros((scene.model.nv, scene.model.nv))

    def apply(self, q, dq, q_cmd, dq_cmd, h, out=None):
        mujoco.mj_fullM(self._scene.model, self._scene.data, self._M)
        self.design(q, np.asarray(self._k_design), self._M[:7, :7])
        return super().apply(q, dq, q_cmd, dq_cmd, h, out)


def per_step_controllers() -> None:
    """Make every rollout that names its controller "eigen" or "diagonal" (the teacher's and
    the study's) use :class:`PerStepDesign`; undo with ``R._controller = R_CONTROLLER``."""

    def controller(c, scene):
        if isinstance(c, str) and c in ("eigen", "diagonal"):
            return PerStepDesign(scene, c)
        return R_CONTROLLER(c, scene)

    R._controller = controller


R_CONTROLLER = R._controller


def _patch() -> None:
    per_step_controllers()

    orig_record = E.EMMonitor.record

    def record(self, ll):
        if not self.name.startswith("GMM"):
            return orig_record(self, ll)
        self.history.append(float(ll))
        h = self.history
        return len(h) > 1 and abs(h[-1] - h[-2]) < self.tol

    E.EMMonitor.record = record

    orig_config = S.paper_config

    def paper_config(*a, **k):
        cfg = orig_config(*a, **k)
        cfg.n_iter = OLD_N_ITER
        return cfg

    S.paper_config = paper_config  # where main_for looks it up


def _seed(row: dict) -> str:
    s = row["seed"]  # 10a925f wrote the trial's seed sequence "[seed, 7919, i]"
    return s.strip("[").split(",")[0].strip() if s.startswith("[") else s


def compare(old_csv: str, new_csv: str) -> int:
    """Print the per-condition differences; 0 when every trial agrees to 6 digits."""
    a = {(_seed(r), r["condition"], r["trial"]): r for r in csv.DictReader(open(old_csv))}
    b = {(_seed(r), r["condition"], r["trial"]): r for r in csv.DictReader(open(new_csv))}
    common = sorted(a.keys() & b.keys())
    print(f"trials: {len(a)} old, {len(b)} new, {len(common)} in both")
    cols = [c for c in next(iter(a.values())) if c in next(iter(b.values())) and c != "seed"]
    per = collections.defaultdict(lambda: [0, 0, 0.0, ""])
    for k in common:
        worst, where = 0.0, ""
        for c in cols:
            x, y = a[k][c], b[k][c]
            if x == y:
                continue
            try:
                rel = abs(float(x) - float(y)) / max(abs(float(x)), abs(float(y)), 1e-12)
            except ValueError:
                rel = float("inf")
            if rel > worst:
                worst, where = rel, f"{c} {x} vs {y} (seed {k[0]}, trial {k[2]})"
        p = per[k[1]]
        p[0] += 1
        p[1] += worst > TOL_6_DIGITS
        if worst > p[2]:
            p[2], p[3] = worst, where
    bad = 0
    for c, (n, nd, w, where) in per.items():
        bad += nd
        print(f"{c:>9}: {n} trials, {nd} beyond 6-digit rounding; largest {w:.1e} {where}")
    return 1 if bad or len(common) != len(a) else 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["compare"] and len(argv) == 3:
        return compare(argv[1], argv[2])
    if argv[:1] == ["run"]:
        _patch()
        return C.main_for("button", [*argv[1:], "--jobs", "1"])
    print(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main())
