"""The button and box study's settings and conditions: constants, the conditions'
descriptions, :class:`StudyConfig` and the paper's settings (:func:`paper_config`), condition
4's scene (:func:`perturbed`) and the stiffness limits (:func:`study_preset`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from hsmmgmr.robots.controller import LIBFRANKA_D_GAINS, LIBFRANKA_K_GAINS
from hsmmgmr.robots.scenes import FR3_ARMATURE
from hsmmgmr.skill import DEFAULT_N_ITER

#: Contact-force threshold separating free motion from contact [N].
FREE_MOTION_FORCE_N = 0.5
#: The policies hold their reference from this multiple of the longest demonstration on.
HORIZON_FACTOR = 1.25
#: Box perturbation of condition 4 [m] along y (towards the robot).
BOX_SHIFT_M = -0.02
#: libfranka's joint-impedance example gains (examples/joint_impedance_control.cpp, see
#: hsmmgmr.robots.controller): stiffness [Nm/rad] and damping [Nms/rad] of condition 1.
LIBFRANKA_K = tuple(float(v) for v in LIBFRANKA_K_GAINS)
LIBFRANKA_D = tuple(float(v) for v in LIBFRANKA_D_GAINS)
#: Every rollout of the study runs on the arm with its joints' rotor inertia (armature, the
#: FR3's identified values): libfranka's fixed damping cannot be integrated at 1 kHz on the
#: URDF's bare wrist inertias (docs/robots.md), and all conditions share one plant.
ARMATURE = FR3_ARMATURE
#: Gain factors of condition 1's sweep, run on the first SWEEP_TRIALS trials of each seed
#: (position control replays the same paths: its spread over trials is small).
GAIN_SWEEP = (1.0, 3.0, 10.0)
SWEEP_TRIALS = 10
#: Fragile button: the force cap is this multiple of the largest peak force of the demos.
FRAGILE_FACTOR = 1.2
#: Hold perturbation: start uniform in this range [s after the start], duration likewise.
HOLD_START_S = (0.3, 1.8)
HOLD_DURATION_S = (0.5, 1.5)


DESCRIPTIONS = {
    "1": "kinesthetic teaching + position control: the measured demonstrated path replayed "
    "time-indexed under libfranka's example joint gains (no HSMM, no stiffness regulation)",
    "const": "HSMM motion + constant stiffness = per-joint mean of the demonstrated stiffness",
    "2a": "HSMM motion + DMP stiffness (time-driven, fitted to the mean time-normalised profile)",
    "2b": "HSMM motion + GMM/GMR stiffness on [t, k] (time-driven)",
    "3": "proposed: HSMM motion + HSMM-GMR stiffness from the measured joint angles",
    "4": "proposed, perturbed scene (button 5 mm lower / box 2 cm towards the robot)",
    "3-lqt": "3 with the tracking reproduction: the motion HSMM's predicted state sequence "
    "followed by a receding-horizon LQT (not the paper's eq. 20), same HSMM stiffness",
    "4-lqt": "3-lqt on the perturbed scene (button 5 mm lower / box 2 cm towards the robot)",
    "high": "HSMM motion + constant high stiffness = the preset's K_max",
}


def describe(name: str) -> str:
    """Description of a condition name, including the sweep and hold variants."""
    if name in DESCRIPTIONS:
        return DESCRIPTIONS[name]
    if name.endswith("-hold") and name[: -len("-hold")] in DESCRIPTIONS:
        base, suffix = name[: -len("-hold")], "hold"
        return DESCRIPTIONS[base] + (
            "; the end-effector held by a person for 0.5-1.5 s during the approach"
        )
    base, _, suffix = name.partition("-")
    if base.startswith("1x"):
        text = f"condition 1 with {base[2:]}x libfranka's stiffness (damping x sqrt)"
    else:
        text = DESCRIPTIONS.get(base, base)
    if suffix == "low":
        text += "; button 5 mm lower"
    elif suffix == "hold":
        text += "; the end-effector held by a person for 0.5-1.5 s during the approach"
    return text


@dataclass
class StudyConfig:
    """Settings of one study (defaults: the paper's)."""

    task: str = "button"
    n_demos: int = 6
    states_motion: int = 15
    states_stiffness: int = 20
    trials: int = 20
    seeds: tuple[int, ...] = (0, 1)
    n_iter: int = DEFAULT_N_ITER  # the CLI's too (hsmmgmr.skill.DEFAULT_N_ITER)
    conditions: tuple[str, ...] = ("1", "const", "2a", "2b", "3", "4", "high", "3-lqt", "4-lqt")
    sweep: bool = True  # condition 1's gain sweep (x1, x3, x10; nominal and lowered button)
    # conditions also run under the hold
    hold: tuple[str, ...] = ("2a", "2b", "3", "3-lqt")
    duration: float | None = None  # rollout duration [s]; None: the task's default
    quick: bool = False
    figures: bool = True
    reference: str = "auto"  # what the velocity model learns (Skill.fit)
    jobs: int = 1  # workers for the rollouts and trainings; 0: one per CPU core
    executor: str = "process"  # experiments.executor.ENGINES
    address: str | None = None  # --executor ray: the running cluster to join
    # model settings a sweep varies (defaults: the paper's, as before these existed)
    var_floor: object = "auto"  # the HSMMs' variance floor (Skill's var_floor)
    reg_covar: float = 1e-2  # Skill's covariance regularisation
    reproduction: str = "gmr"  # eq. 20 for the HSMM conditions ("lqt": the tracker); -lqt stay
    k_max_scale: float = 1.0  # eq. 10's upper stiffness limits (and "high") times this
    extra: dict = field(default_factory=dict)

    @property
    def seed(self) -> int:
        return int(self.seeds[0])


def paper_config(
    task: str,
    quick: bool = False,
    trials: int | None = None,
    seed: int | None = None,
    seeds: tuple[int, ...] | None = None,
):
    """The paper's settings for ``task`` ("button": M=6, K=15/20; "box": M=5, K=12/15).

    ``quick``: smoke size for tests (2 demos, 2 trials, one seed, K=4/5, 8 EM iterations).
    ``seed``: one seed (kept for scripts); ``seeds``: several (default 0, 1).
    """
    if task not in ("button", "box"):
        raise ValueError(f"task must be 'button' or 'box', got {task!r}")
    if task == "button":
        cfg = StudyConfig(task="button", n_demos=6, states_motion=15, states_stiffness=20)
    else:
        cfg = StudyConfig(task="box", n_demos=5, states_motion=12, states_stiffness=15)
    if quick:
        cfg.quick = True
        cfg.n_demos = 2
        cfg.states_motion = 4
        cfg.states_stiffness = 5
        cfg.trials = 2
        cfg.n_iter = 8
        cfg.seeds = (0,)
        cfg.hold = ("3", "3-lqt")
    if task == "box":  # the box has no lowered-button variant of the tracker (issue 19)
        cfg.conditions = tuple(c for c in cfg.conditions if c != "4-lqt")
    if seeds is not None:
        cfg.seeds = tuple(int(s) for s in seeds)
    elif seed is not None:
        cfg.seeds = (int(seed),)
    if trials is not None:
        if trials < 1:
            raise ValueError(f"trials must be >= 1, got {trials}")
        cfg.trials = trials
    return cfg


def _log(msg: str) -> None:
    print(msg, flush=True)


def perturbed(task):
    """Condition 4's scene (the package docstring, :mod:`experiments.paper`)."""
    if task.kind == "button":
        return task.lowered(0.005)
    x, y, yaw = task.box_start
    return dataclasses.replace(task, box_start=(x, y + BOX_SHIFT_M, yaw))


def study_preset(cfg: StudyConfig):
    """The task's stiffness limits of eq. 10 (:data:`hsmmgmr.emg.stiffness.PRESETS`), K_max
    times ``cfg.k_max_scale`` (1: the preset itself)."""
    from hsmmgmr.emg.stiffness import PRESETS

    preset = PRESETS[cfg.task]
    if cfg.k_max_scale == 1.0:
        return preset
    return dataclasses.replace(preset, k_max=cfg.k_max_scale * np.asarray(preset.k_max))
