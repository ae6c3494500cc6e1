"""The study of the paper's section III, end to end, for one task.

``run_study(config, out_dir)``, for every seed of ``config.seeds``:

1. records demonstrations with the simulated teacher (:mod:`hsmmgmr.robots.teacher`; raw
   biceps/triceps sEMG at 200 Hz, joints at 100 Hz, rest/MVC calibration recordings);
2. extracts joint stiffness from their sEMG with the calibration recordings
   (:func:`hsmmgmr.skill.stiffness_from_emg`, paper section II-B);
3. trains the two HSMMs (:class:`hsmmgmr.skill.Skill`: data-derived variance floor, rest
   trimmed); the demonstrations are compared on the same trimmed windows everywhere;
4. runs every condition over the same seeded randomised trials (trial ``i`` of a seed uses the
   same perturbed scene, start pose and hold under every condition), as tasks of the chosen
   executor (:mod:`experiments.executor`: this machine's process pool or a Ray cluster; each
   seed's steps 1-3 are a task too, :mod:`experiments.cells`);
5. computes the statistics (:mod:`experiments.common`), pools the seeds, runs paired exact
   tests, writes ``results.json``, CSV tables and figures (:mod:`experiments.report`,
   :mod:`experiments.figures`).

Conditions (docs/experiments.md has the full protocol):

- ``1``: the paper's condition 1, kinesthetic teaching + position control without stiffness
  regulation: the MEASURED demonstrated joint path (demo ``i mod M``, which stops where the
  cap stopped it) replayed time-indexed under stiff joint position control with libfranka's
  example joint-impedance gains; no HSMM. ``1x3``/``1x10``: the same with 3x / 10x the
  stiffness (damping x sqrt of it, same damping ratio); ``-low`` suffix: button 5 mm lower.
- ``const``: HSMM motion + constant stiffness = the per-joint mean demonstrated stiffness (the
  previous version's condition 1, kept as an extra).
- ``2a``, ``2b``, ``3``: one motion pipeline (HSMM motion, anti-windup, no safety nets); the
  stiffness from a time-driven DMP, a time-driven GMM/GMR, or the stiffness HSMM driven by the
  measured angles. ``4``: ``3`` with the button 5 mm lower (box: 2 cm towards the robot).
- ``high``: HSMM motion + constant K_max.
- ``<c>-hold``: condition ``c`` while a person holds the end-effector for 0.5-1.5 s at a
  random phase of the approach (:class:`hsmmgmr.robots.perturbation.HoldPerturbation`), the
  same hold per trial for every condition: the reproduction's timing then departs from the
  demonstrations', which is where posture-indexed and time-indexed stiffness differ.

Modules: :mod:`.config` (settings, conditions, the paper's configurations), :mod:`.metrics`
(statistics of a rollout and of the demonstrations, paired tests), :mod:`.trials` (the rollouts
and their jobs), :mod:`.study` (seeds, the whole study, the command line), :mod:`.outputs`
(results.json, tables, figures). ``experiments.conditions`` keeps these names importable.
"""

from experiments.paper.config import (
    ARMATURE,
    BOX_SHIFT_M,
    DESCRIPTIONS,
    FRAGILE_FACTOR,
    FREE_MOTION_FORCE_N,
    GAIN_SWEEP,
    HOLD_DURATION_S,
    HOLD_START_S,
    HORIZON_FACTOR,
    LIBFRANKA_D,
    LIBFRANKA_K,
    SWEEP_TRIALS,
    StudyConfig,
    describe,
    paper_config,
    perturbed,
    study_preset,
)
from experiments.paper.metrics import (
    PLACEMENT_KEYS,
    DemoRefs,
    demo_references,
    demo_statistics,
    motion_scc,
    paired_tests,
    phase_lag,
    stiff_threshold,
    trial_statistics,
)
from experiments.paper.outputs import write_study
from experiments.paper.study import (
    DEFAULT_OUT,
    finish_seed,
    main_for,
    make_study_executor,
    prepare_seed,
    run_seed,
    run_seeds_parallel,
    run_study,
)
from experiments.paper.trials import StudyInterrupted, report_rollout
from experiments.tasks import make_task, paper_joint, task_axis

__all__ = [
    "ARMATURE", "BOX_SHIFT_M", "DEFAULT_OUT", "DESCRIPTIONS", "FRAGILE_FACTOR",
    "FREE_MOTION_FORCE_N", "GAIN_SWEEP", "HOLD_DURATION_S", "HOLD_START_S", "HORIZON_FACTOR",
    "LIBFRANKA_D", "LIBFRANKA_K", "PLACEMENT_KEYS", "SWEEP_TRIALS", "DemoRefs", "StudyConfig",
    "StudyInterrupted", "demo_references", "demo_statistics", "describe", "finish_seed",
    "main_for", "make_study_executor", "make_task", "motion_scc", "paired_tests", "paper_config",
    "paper_joint", "perturbed", "phase_lag", "prepare_seed", "report_rollout", "run_seed",
    "run_seeds_parallel", "run_study", "stiff_threshold", "study_preset", "task_axis",
    "trial_statistics", "write_study",
]  # fmt: skip
