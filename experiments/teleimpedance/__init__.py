"""Tele-impedance button press from muscle-activation states (seed 000, section IV-C, Fig. 10).

``python -m experiments.teleimpedance_button [--quick] [--out DIR] [--seed N] [--trials N]
[--jobs N] [--no-figures]``

The robot's end-effector moves down on a pre-programmed vertical path from 20 cm above an
emergency-stop button and presses it; the operator, synchronised with the motion, makes a fist
at contact. Per trial the button's forces, the press depth and the speed are drawn from stated
ranges (:data:`TASK_RANGES`). The operator's 8-channel sEMG (200 Hz) comes from real Myo
recordings or the synthesiser; the z stiffness comes from nine conditions
(:data:`CONDITIONS`): constant low / high, the raw envelope, a plain threshold on the static
state and the FSM, each state-based one on the EMG's own states and on the seed's vision
estimator (modelled by :class:`hsmmgmr.emg.state_observer.VisionStateModel`), and the FSM with
its temporal state forced to "stable". Every modelling choice and its reason:
``docs/teleimpedance.md``.

Modules: :mod:`.robot` (task, path, policy), :mod:`.operator` (plans, EMG, calibration),
:mod:`.commands` (conditions), :mod:`.metrics`, :mod:`.study` (jobs, statistics, outputs,
command line), :mod:`.checks` (the creep and estimator checks), :mod:`.figures`.
"""

from experiments.teleimpedance.checks import creep_check, estimator_check
from experiments.teleimpedance.commands import (
    CONDITIONS,
    CONSTANT,
    DESCRIPTIONS,
    FSM_CONFIRM,
    FSM_CONFIRM_INCREASING,
    FSM_RAMP_S,
    VISION,
    VISION_CONFIRM_INCREASING_PREDICTIONS,
    VISION_CONFIRM_PREDICTIONS,
    operator_commands,
    operators,
    stiffness_commands,
)
from experiments.teleimpedance.metrics import (
    FREE_FORCE_N,
    SCHMITT,
    STATIC_WINDOW_S,
    command_metrics,
    reaction_delay,
    release_delay,
    schmitt_rises,
    spurious_changes,
    static_force,
    trial_metrics,
)
from experiments.teleimpedance.operator import (
    CAL_LEVEL,
    DELTA_ACT,
    DELTA_SLOPE_MIN,
    EMG_FS,
    ENVELOPE_KIND,
    FIST,
    HIGHPASS_HZ,
    LEVEL,
    MYO_DIR,
    MYO_SESSIONS,
    SCENARIO_SHIFT,
    SCENARIOS,
    SLOPE_HALF_WINDOW,
    SOURCES,
    MyoOperator,
    OperatorCalibration,
    OperatorPlan,
    SynthOperator,
    amplitude,
    amplitude_offline,
    calibrate,
    check_emg,
    operator_plan,
    synth_activation,
)
from experiments.teleimpedance.robot import (
    ESTOP,
    HEIGHT,
    K_HIGH,
    K_LOW,
    K_ROT,
    LIMITS,
    NOSLIP_ITERATIONS,
    PRESS_MARGIN,
    SPEED,
    TASK_RANGES,
    TaskParams,
    TeleImpedancePolicy,
    estop_task,
    joint_stiffness,
    nominal_task_params,
    path_geometry,
    run_rollout,
    study_scene,
    task_params,
)
from experiments.teleimpedance.study import (
    PAIRS,
    SENSITIVITY,
    Config,
    build_jobs,
    format_table,
    main,
    paired_comparisons,
    run_job,
    run_study,
    write_results,
)

__all__ = [
    "CAL_LEVEL", "CONDITIONS", "CONSTANT", "DELTA_ACT", "DELTA_SLOPE_MIN", "DESCRIPTIONS",
    "EMG_FS", "ENVELOPE_KIND", "ESTOP", "FIST", "FREE_FORCE_N", "FSM_CONFIRM",
    "FSM_CONFIRM_INCREASING", "FSM_RAMP_S", "HEIGHT", "HIGHPASS_HZ", "K_HIGH", "K_LOW", "K_ROT",
    "LEVEL", "LIMITS", "MYO_DIR", "MYO_SESSIONS", "NOSLIP_ITERATIONS", "PAIRS", "PRESS_MARGIN",
    "SCENARIOS", "SCENARIO_SHIFT", "SCHMITT", "SENSITIVITY", "SLOPE_HALF_WINDOW", "SOURCES",
    "SPEED", "STATIC_WINDOW_S", "TASK_RANGES", "VISION", "VISION_CONFIRM_INCREASING_PREDICTIONS",
    "VISION_CONFIRM_PREDICTIONS", "Config", "MyoOperator", "OperatorCalibration", "OperatorPlan",
    "SynthOperator", "TaskParams", "TeleImpedancePolicy", "amplitude", "amplitude_offline",
    "build_jobs", "calibrate", "check_emg", "command_metrics", "creep_check", "estimator_check",
    "estop_task", "format_table", "joint_stiffness", "main", "nominal_task_params",
    "operator_commands", "operator_plan", "operators", "paired_comparisons", "path_geometry",
    "reaction_delay", "release_delay", "run_job", "run_rollout", "run_study", "schmitt_rises",
    "spurious_changes", "static_force", "stiffness_commands", "study_scene", "synth_activation",
    "task_params", "trial_metrics", "write_results",
]  # fmt: skip
