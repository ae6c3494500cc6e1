"""The button and box study of one task, end to end: each seed's preparation (demonstrations,
stiffness, training, policies, jobs) and summary, the seeds on an executor, the whole study
(:func:`run_study`) and its command line (:func:`main_for`).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from experiments.paper.config import (
    FRAGILE_FACTOR,
    StudyConfig,
    _log,
    paper_config,
    study_preset,
)
from experiments.paper.metrics import demo_references, demo_statistics, stiff_threshold
from experiments.paper.outputs import write_study
from experiments.paper.trials import (
    StudyInterrupted,
    _jobs_for_seed,
    _n_jobs,
    _policies,
    _run_jobs,
)
from experiments.tasks import make_task, paper_joint, task_axis


def prepare_seed(cfg: StudyConfig, seed: int, out: Path) -> dict:
    """Everything of one seed before its rollouts: demonstrations, stiffness, training, the
    policies and the rollout jobs (picklable: a worker process can run it)."""
    from hsmmgmr.robots.model import panda_model
    from hsmmgmr.robots.panda import Panda
    from hsmmgmr.robots.teacher import record_demonstrations
    from hsmmgmr.skill import Skill, stiffness_from_emg

    timings = {}
    tag = f"{cfg.task} seed {seed}"
    task0 = make_task(cfg.task)
    _log(f"[{tag}] recording {cfg.n_demos} demonstrations with the simulated teacher")
    tic = time.perf_counter()
    demo_dir = out / "demos" if len(cfg.seeds) == 1 else out / f"seed_{seed}" / "demos"
    demos = record_demonstrations(task0, cfg.n_demos, seed=seed, out_dir=demo_dir)
    timings["demonstrations_s"] = time.perf_counter() - tic

    _log(f"[{tag}] stiffness from sEMG (calibration: {demo_dir}/calibration_*.csv)")
    tic = time.perf_counter()
    panda = Panda()
    preset = study_preset(cfg)
    ks, calibration = stiffness_from_emg(
        demos,
        preset=preset,
        calibration_rest=demo_dir / "calibration_rest.csv",
        calibration_mvc=demo_dir / "calibration_mvc.csv",
        jacobian=panda.jacobian,
        return_calibration=True,
    )
    k_teacher_dev = [
        float(np.sqrt(np.mean((k - d.k) ** 2)))
        for k, d in zip(ks, demos, strict=True)
        if d.k is not None
    ]
    timings["stiffness_s"] = time.perf_counter() - tic
    _log(
        f"[{tag}] training the HSMMs: K={cfg.states_motion} on [q, dq], "
        f"K={cfg.states_stiffness} on [q, k], up to {cfg.n_iter} EM iterations"
    )
    tic = time.perf_counter()
    skill = Skill(
        n_states_motion=cfg.states_motion,
        n_states_stiffness=cfg.states_stiffness,
        n_iter=cfg.n_iter,
        seed=seed,
        var_floor=cfg.var_floor,
        reg_covar=cfg.reg_covar,
    ).fit(
        demos,
        stiffness=ks,
        progress=_log,
        reference=cfg.reference,
        calibration=calibration,
        robot=panda_model(),
    )
    skill.save(demo_dir.parent / "skill.npz")
    timings["training_s"] = time.perf_counter() - tic

    pols, q0s, _, _ = _policies(cfg, skill, demos, ks, preset)
    refs = demo_references(demos, ks, panda, skill.windows_)
    axis, joint = task_axis(cfg.task), paper_joint(cfg.task)
    duration = cfg.duration if cfg.duration is not None else float(task0.duration)
    if cfg.quick:
        duration = min(duration, max(2.5, 1.1 * float(np.max(skill.durations_))))
    demo_stats = demo_statistics(refs, joint)
    k_stiff = stiff_threshold(refs, joint)
    f_cap = FRAGILE_FACTOR * demo_stats["peak_force_max_n"] if cfg.task == "button" else None
    state = {
        "policies": pols,
        "refs": refs,
        "axis": axis,
        "joint": joint,
        "k_stiff": k_stiff,
        "f_cap": f_cap,
        "duration": duration,
    }
    jobs = _jobs_for_seed(cfg, seed, task0, len(demos), q0s)
    for j in jobs:
        j["state"], j["tag"] = seed, tag
    return {
        "seed": seed,
        "tag": tag,
        "skill": skill,
        "demos": demos,
        "ks": ks,
        "refs": refs,
        "pols": pols,
        "state": state,
        "jobs": jobs,
        "demo_stats": demo_stats,
        "k_stiff": k_stiff,
        "f_cap": f_cap,
        "duration": duration,
        "timings": timings,
        "k_teacher_dev": k_teacher_dev,
    }


def finish_seed(prep: dict, results: list, interrupted: bool, trials_s: float) -> dict:
    """One seed's summary from its :func:`prepare_seed` and its rollouts (in job order)."""
    per_cond: dict = {}
    examples = {}
    for r in results:
        per_cond.setdefault(r["condition"], []).append(r["stats"])
        if r["log"] is not None:
            examples[r["condition"]] = r["log"]
    return {
        "seed": prep["seed"],
        "skill": prep["skill"],
        "demos": prep["demos"],
        "ks": prep["ks"],
        "refs": prep["refs"],
        "pols": prep["pols"],
        "per_cond": per_cond,
        "examples": examples,
        "demo_stats": prep["demo_stats"],
        "k_stiff": prep["k_stiff"],
        "f_cap": prep["f_cap"],
        "duration": prep["duration"],
        "timings": {**prep["timings"], "trials_s": trials_s},
        "k_teacher_dev": prep["k_teacher_dev"],
        "condition_1_stiffness": np.vstack(prep["ks"]).mean(axis=0),
        "interrupted": interrupted,
    }


def run_seed(cfg: StudyConfig, seed: int, out: Path, t_start: float) -> dict:
    """Demonstrations, stiffness, training and every rollout of one seed."""
    prep = prepare_seed(cfg, seed, out)
    n_jobs = _n_jobs(cfg)
    _log(
        f"[{prep['tag']}] {len(prep['jobs'])} rollouts of {prep['duration']:g} s in "
        f"{n_jobs} process(es)"
    )
    tic = time.perf_counter()
    try:
        results = _run_jobs(prep["jobs"], {seed: prep["state"]}, n_jobs, t_start)
        interrupted = False
    except StudyInterrupted as exc:
        results, interrupted = exc.done, True
    return finish_seed(prep, results, interrupted, time.perf_counter() - tic)


def run_seeds_parallel(cfg: StudyConfig, out: Path, t_start: float, executor=None) -> list[dict]:
    """Every seed of ``cfg`` on an executor (default: the process pool of ``cfg.jobs``): the
    seeds' preparations (recording and training) are tasks side by side, then all their
    rollouts share the workers (:func:`experiments.cells.run_cells`). The numbers are those
    of :func:`run_seed` one seed after the other (tested)."""
    from experiments.cells import run_cells
    from experiments.executor import make_executor

    ex = executor if executor is not None else make_executor("process", _n_jobs(cfg))
    got: list = []
    try:
        run_cells([(cfg, out)], ex, lambda i, per_seed, intr, t0: got.extend(per_seed))
    finally:
        if executor is None:
            ex.close()
    return got


def make_study_executor(cfg: StudyConfig):
    """The executor of ``cfg`` (``executor``, ``jobs``, ``address``), without a warm start
    (the entry points add it: :func:`experiments.executor.from_args`)."""
    from experiments.executor import make_executor

    return make_executor(cfg.executor, cfg.jobs, cfg.address)


def run_study(cfg: StudyConfig, out_dir: str | Path, executor=None) -> dict:
    """Run the whole study of one task; write results into ``out_dir``; return the results.

    ``executor``: where the seeds' preparations and the rollouts run
    (:mod:`experiments.executor`; default: :func:`make_study_executor`, closed at the end).
    The results are the same for every executor and worker count."""
    from experiments.cells import run_cells

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ex = executor if executor is not None else make_study_executor(cfg)
    got: dict = {}

    def on_cell(i, per_seed, interrupted, t_start):
        got["results"] = write_study(cfg, out, per_seed, interrupted, t_start, ex)

    t_start = time.perf_counter()
    try:
        try:
            run_cells([(cfg, out)], ex, on_cell)
        except KeyboardInterrupt:  # before any task was submitted
            on_cell(0, [], True, t_start)
    finally:
        if executor is None:
            ex.close()
    return got["results"]


def _seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise ValueError(f"--seeds must be comma-separated integers, got {text!r}") from None
    if not seeds:
        raise ValueError("--seeds is empty")
    return seeds


def main_for(task: str, argv=None) -> int:
    """Command line of ``python -m experiments.button_press`` / ``experiments.box_push``."""
    import argparse

    from experiments import report

    ap = argparse.ArgumentParser(
        prog=f"python -m experiments.{'button_press' if task == 'button' else 'box_push'}",
        description=f"The paper's {task} study, simulated end to end: record demonstrations with "
        "sEMG, extract stiffness, train the two HSMMs, run conditions 1 (kinesthetic replay "
        "under stiff position control, with a gain sweep), const, 2a, 2b, 3, 4, high and the "
        "hold perturbation over seeded randomised trials and several seeds; write "
        "results.json, CSV tables and figures.",
    )
    ap.add_argument("--out", default=DEFAULT_OUT[task], help="output folder (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=None, help="run one seed only")
    ap.add_argument(
        "--seeds",
        default=None,
        help="comma-separated seeds, pooled with paired exact tests (default 0,1)",
    )
    ap.add_argument("--trials", type=int, default=None, help="trials per condition (default 20)")
    from experiments import executor as engines

    engines.add_jobs_argument(ap, "workers for the seeds' trainings and the rollouts")
    ap.add_argument("--quick", action="store_true", help="smoke-size run (2 demos, 2 trials)")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    ap.add_argument("--no-sweep", action="store_true", help="skip condition 1's gain sweep")
    ap.add_argument(
        "--reference",
        choices=("auto", "measured", "equilibrium"),
        default="auto",
        help="what the velocity model learns: the command reconstructed from the demos "
        "(auto/equilibrium, default) or the measured angles (ablation, docs/experiments.md)",
    )
    engines.add_arguments(ap)
    args = ap.parse_args(argv)
    if args.trials is not None and args.trials < 1:
        ap.error(f"--trials must be >= 1, got {args.trials}")
    try:
        seeds = _seeds(args.seeds) if args.seeds is not None else None
    except ValueError as exc:
        ap.error(str(exc))
    cfg = paper_config(task, quick=args.quick, trials=args.trials, seed=args.seed, seeds=seeds)
    cfg.figures = not args.no_figures
    cfg.reference = args.reference
    args.jobs = engines.default_jobs(args)
    cfg.jobs = args.jobs
    cfg.sweep = not args.no_sweep
    cfg.executor, cfg.address = args.executor, args.address
    ex = engines.from_args(args, ap)  # the warm start too (JAX's compilation cache)
    try:
        results = run_study(cfg, args.out, executor=ex)
    finally:
        ex.close()
    print()
    if results["conditions"]:
        print(report.format_tables(results))
        print()
    path = Path(args.out) / "results.json"
    if results.get("partial"):
        n = sum(c["trials"] for c in results["conditions"].values())
        print(f'interrupted: wrote {path} with the {n} finished rollouts ("partial": true)')
        return 130  # the shell's code for a process ended by SIGINT (128 + 2)
    print(f"wrote {path} ({results['timings']['total_s']:.0f} s)")
    return 0


#: Default output folders of the two studies (the README's commands).
DEFAULT_OUT = {"button": "results/button_press", "box": "results/box_push"}
