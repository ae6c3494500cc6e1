"""Run button/box study cells on an executor: the seeds' teacher runs and trainings, then
their rollouts, all as tasks of one engine (:mod:`experiments.executor`).

A *cell* is one study configuration with its output folder: :func:`experiments.conditions.
run_study` runs one, :mod:`experiments.sweep` a grid of them. The cells are pipelined: the
first ``max_open`` cells' preparations (one task per seed: recording, sEMG stiffness, the two
HSMMs, the policies) are submitted at once; a seed's rollouts are submitted as soon as its
preparation is back, with the seed's worker state shared once per worker; a cell is finished
(statistics, results.json, figures, by ``on_cell``) when its last rollout is back, and the
next cell is opened. Every number is a pure function of the cell's configuration and the
job's index, so the results are those of one cell after the other in one process (tested).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from experiments import conditions as C


@dataclass
class _Cell:
    index: int
    cfg: C.StudyConfig
    out: Path
    t_start: float = 0.0
    prep_tasks: dict = field(default_factory=dict)  # seed -> task
    preps: dict = field(default_factory=dict)  # seed -> prepare_seed's result
    jobs: dict = field(default_factory=dict)  # seed -> [(job, task)]
    results: dict = field(default_factory=dict)  # seed -> {job index: result}
    rollouts_started: dict = field(default_factory=dict)  # seed -> perf_counter
    rollouts_s: dict = field(default_factory=dict)
    shared: list = field(default_factory=list)  # the seeds' shared worker states
    total: int = 0
    done: int = 0

    def finished(self) -> bool:
        return len(self.preps) == len(self.cfg.seeds) and all(
            len(self.results[s]) == len(self.jobs[s]) for s in self.cfg.seeds
        )


def _n_rollouts(cfg: C.StudyConfig, seed: int) -> int:
    """How many rollouts a seed has (known before its preparation: for the progress lines)."""
    return len(C._jobs_for_seed(cfg, seed, C.make_task(cfg.task), cfg.n_demos, {}))


def run_cells(
    cells: Sequence[tuple[C.StudyConfig, Path]],
    executor,
    on_cell: Callable[[int, list[dict], bool, float], None],
    max_open: int | None = None,
    on_error: Callable[[int, BaseException], None] | None = None,
) -> bool:
    """Run ``cells`` on ``executor``; return True when Ctrl-C stopped them.

    ``on_cell(index, per_seed, interrupted, t_start)`` is called once per cell that got at
    least its preparations started, with :func:`experiments.conditions.finish_seed`'s
    summaries of its prepared seeds, in seed order (an interrupted cell: the finished
    rollouts, ``interrupted`` True). ``max_open``: cells prepared or running at a time
    (default: one per worker, at least 1; the process pool in this process: 1).
    ``on_error(index, exc)``: a cell whose task failed (its other tasks are dropped, the
    other cells go on); None: the failure stops everything and is raised.

    On Ctrl-C: the tasks not started are cancelled; the running ones are waited for when
    only rollouts run (a second Ctrl-C stops waiting), a running preparation is stopped at
    once (it would not be used); every open cell is handed to ``on_cell`` as interrupted.
    """
    n_open = max_open if max_open is not None else max(1, executor.n_workers)
    queue = [_Cell(i, cfg, Path(out)) for i, (cfg, out) in enumerate(cells)]
    queue.reverse()  # popped from the end: cells open in order
    open_: list[_Cell] = []
    owner: dict = {}  # task id -> (cell, kind, seed, job index)

    def open_cell() -> None:
        cell = queue.pop()
        cell.t_start = time.perf_counter()
        cell.out.mkdir(parents=True, exist_ok=True)
        cfg = cell.cfg
        cell.total = sum(_n_rollouts(cfg, s) for s in cfg.seeds)
        where = (
            "in this process"
            if executor.n_workers <= 1 and executor.name == "process"
            else f"on {executor.n_workers} {executor.name} worker(s)"
        )
        C._log(f"[{cfg.task}] preparing seeds {list(cfg.seeds)} {where}")
        for s in cfg.seeds:
            t = executor.submit(C.prepare_seed, cfg, s, cell.out)
            cell.prep_tasks[s] = t
            owner[id(t)] = (cell, "prep", s, None)
        open_.append(cell)

    def prepared(cell: _Cell, seed: int, prep: dict) -> None:
        cell.preps[seed] = prep
        shared = executor.share({seed: prep["state"]})
        cell.shared.append(shared)
        C._log(
            f"[{prep['tag']}] {len(prep['jobs'])} rollouts of {prep['duration']:g} s "
            + (
                "in 1 process"
                if executor.n_workers <= 1 and executor.name == "process"
                else f"on {executor.n_workers} {executor.name} worker(s)"
            )
        )
        cell.rollouts_started[seed] = time.perf_counter()
        cell.results[seed] = {}
        cell.jobs[seed] = []
        for k, job in enumerate(prep["jobs"]):
            t = executor.submit(C._run_job, job, shared=shared)
            cell.jobs[seed].append((job, t))
            owner[id(t)] = (cell, "job", seed, k)

    def finish(cell: _Cell, interrupted: bool) -> None:
        if not interrupted:  # after an interrupt a task may still be reading one
            for sh in cell.shared:
                executor.release(sh)
        per_seed = []
        for s in cell.cfg.seeds:
            if s not in cell.preps:
                continue
            res = cell.results.get(s, {})
            done = [res[k] for k in sorted(res)]  # job order
            trials_s = cell.rollouts_s.get(s, time.perf_counter() - cell.rollouts_started[s])
            per_seed.append(
                C.finish_seed(
                    cell.preps[s], done, interrupted and len(done) < len(cell.jobs[s]), trials_s
                )
            )
        on_cell(cell.index, per_seed, interrupted, cell.t_start)

    def drop(cell: _Cell) -> None:
        for t in cell.prep_tasks.values():
            t.cancel()
            owner.pop(id(t), None)
        for pairs in cell.jobs.values():
            for _, t in pairs:
                t.cancel()
                owner.pop(id(t), None)
        open_.remove(cell)

    def pending_tasks() -> list:
        out = []
        for cell in open_:
            out += [t for s, t in cell.prep_tasks.items() if s not in cell.preps]
            for s, pairs in cell.jobs.items():
                out += [t for k, (_, t) in enumerate(pairs) if k not in cell.results[s]]
        return out

    def collect(t) -> None:
        entry = owner.pop(id(t), None)
        if entry is None:
            return
        cell, kind, seed, k = entry
        if t.cancelled():
            return
        try:
            value = t.result()
        except Exception as exc:
            if on_error is None:
                raise
            drop(cell)
            on_error(cell.index, exc)
            return
        if kind == "prep":
            prepared(cell, seed, value)
            return
        cell.results[seed][k] = value
        cell.done += 1
        if len(cell.results[seed]) == len(cell.jobs[seed]):
            cell.rollouts_s[seed] = time.perf_counter() - cell.rollouts_started[seed]
        C.report_rollout(value, cell.done, cell.total, cell.t_start)

    try:
        while queue or open_:
            while queue and len(open_) < n_open:
                open_cell()
            tasks = pending_tasks()
            if tasks:
                for t in executor.wait(tasks):
                    collect(t)
            for cell in [c for c in open_ if c.finished()]:
                open_.remove(cell)
                finish(cell, False)
    except KeyboardInterrupt:
        preparing = any(len(c.preps) < len(c.prep_tasks) for c in open_)
        C._log(
            "interrupted: pending tasks cancelled, "
            + (
                "the running preparations stopped"
                if preparing
                else "waiting for the running rollouts (Ctrl-C again to stop waiting)"
            )
        )
        try:
            executor.stop(wait=not preparing)
        except KeyboardInterrupt:
            executor.stop(wait=False)
        for t in pending_tasks():
            if t.done() and not t.cancelled():
                entry = owner.get(id(t))
                if entry is not None and entry[1] == "job" and t.exception() is None:
                    collect(t)
        for cell in list(open_):
            open_.remove(cell)
            finish(cell, True)
        return True
    except BaseException:
        executor.stop(wait=False)  # a failed task: stop the others
        raise
    return False
