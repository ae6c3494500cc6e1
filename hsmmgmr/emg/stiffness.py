"""sEMG-based stiffness, section II-B of the main paper: one import place for four modules.

- :mod:`hsmmgmr.emg.cocontraction`: co-contraction index p (eq. 8) and c(p) (eq. 9);
- :mod:`hsmmgmr.emg.human_arm`: the human arm, ``K_J = c(p) K_J^min`` (eq. 7) and
  ``K_c = J^{+T} K_J J^{+}`` (eq. 5);
- :mod:`hsmmgmr.emg.robot_stiffness`: ``k = diag(J_r^T K_r J_r)`` (eq. 23), the per-joint clamp
  (eq. 10), the task limits :data:`PRESETS` and their mapping constants;
- :mod:`hsmmgmr.emg.mapper`: :class:`StiffnessMapper` and :class:`StiffnessStream`, the chain
  from raw EMG to clamped joint stiffness.

Every name below is importable from here as before (``from hsmmgmr.emg.stiffness import
StiffnessMapper``); new code may import from the module that defines it.
"""

from hsmmgmr.emg.cocontraction import (
    CocontractionStream,
    c_of_p,
    check_gammas,
    cocontraction_index,
    stiffness_factor,
)
from hsmmgmr.emg.human_arm import (
    HumanArm,
    cartesian_stiffness,
    human_arm_jacobian,
    human_joint_stiffness,
)
from hsmmgmr.emg.mapper import CalibrationLike, StiffnessMapper, StiffnessStream
from hsmmgmr.emg.robot_stiffness import (
    BOX_GAMMA1,
    BOX_HAND_SCALE,
    BUTTON_GAMMA1,
    BUTTON_HAND_SCALE,
    DEFAULT_GAMMA,
    DEFAULT_GAMMA1,
    DEFAULT_GAMMA2,
    HAND_SHAPES,
    PRESETS,
    RULE_REST_RATIO,
    RULE_TASK_RATIO,
    StiffnessLimits,
    clamp_joints,
    clamp_stiffness,
    joint_stiffness_diag,
    robot_joint_stiffness,
    translational_jacobian,
)

__all__ = [
    "BOX_GAMMA1",
    "BOX_HAND_SCALE",
    "BUTTON_GAMMA1",
    "BUTTON_HAND_SCALE",
    "DEFAULT_GAMMA",
    "DEFAULT_GAMMA1",
    "DEFAULT_GAMMA2",
    "HAND_SHAPES",
    "PRESETS",
    "RULE_REST_RATIO",
    "RULE_TASK_RATIO",
    "CalibrationLike",
    "CocontractionStream",
    "HumanArm",
    "StiffnessLimits",
    "StiffnessMapper",
    "StiffnessStream",
    "c_of_p",
    "cartesian_stiffness",
    "check_gammas",
    "clamp_joints",
    "clamp_stiffness",
    "cocontraction_index",
    "human_arm_jacobian",
    "human_joint_stiffness",
    "joint_stiffness_diag",
    "robot_joint_stiffness",
    "stiffness_factor",
    "translational_jacobian",
]
