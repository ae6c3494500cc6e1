"""hsmmgmr.emg: from raw sEMG to stiffness — envelopes, calibration, signal quality, synthesis,
co-contraction, stiffness mapping, activation states and force estimators.

Typical use::

    from hsmmgmr.emg import Envelope, envelope, cocontraction_index, stiffness_factor
    from hsmmgmr.emg import Calibration, StiffnessMapper, detect_saturation

Modules: filter design (``design``), streaming filters (``streaming``), envelopes and their
settings (``envelopes``, ``envelope_options``), seed 002's activation filter (``activation``),
calibration, signal quality, synthesis (``synth``), co-contraction and c(p)
(``cocontraction``, eqs. 8-9), the human arm (``human_arm``, eqs. 5, 7), robot stiffness and
limits (``robot_stiffness``, eqs. 23, 10), the mapper (``mapper``), activation states
(``states``) and force estimators (``estimators``); ``filters`` and ``stiffness`` gather the
envelope and stiffness names in one place each. See ``docs/emg.md`` (filters, calibration,
quality, synthesiser) and ``docs/stiffness.md`` (co-contraction, stiffness mapping, states,
estimators).
"""

from hsmmgmr.emg.activation import (
    ActivationFilterParams,
    activation_filter,
    fit_activation_filter,
)
from hsmmgmr.emg.calibration import Calibration, EnvelopeCalibration
from hsmmgmr.emg.cocontraction import CocontractionStream, cocontraction_index, stiffness_factor
from hsmmgmr.emg.design import activation_filter_coeffs
from hsmmgmr.emg.envelope_options import (
    KINDS,
    ActivationOptions,
    MovmaxSavgolOptions,
    PaperOptions,
    RectifyLowpassOptions,
)
from hsmmgmr.emg.envelopes import Envelope, envelope, fit_normalisation
from hsmmgmr.emg.estimators import TappedDelayEstimator, adjusted_r2, lagged_matrix, r2_score
from hsmmgmr.emg.human_arm import (
    HumanArm,
    cartesian_stiffness,
    human_arm_jacobian,
    human_joint_stiffness,
)
from hsmmgmr.emg.mapper import StiffnessMapper, StiffnessStream
from hsmmgmr.emg.quality import SignalReport, check_signal, detect_saturation
from hsmmgmr.emg.robot_stiffness import (
    DEFAULT_GAMMA,
    DEFAULT_GAMMA1,
    DEFAULT_GAMMA2,
    HAND_SHAPES,
    PRESETS,
    StiffnessLimits,
    clamp_stiffness,
    robot_joint_stiffness,
)
from hsmmgmr.emg.states import (
    DECREASING,
    FSM_DECREASING,
    FSM_HIGH,
    FSM_INCREASING,
    FSM_LOW,
    FSM_STATE_NAMES,
    INCREASING,
    STABLE,
    CausalStateEstimator,
    TeleImpedanceFSM,
    activation_states,
    minmax_normalise,
    static_state,
    temporal_state,
    window_slope,
)
from hsmmgmr.emg.streaming import CausalFIR, CausalLTI
from hsmmgmr.emg.synth import synthesize_emg

__all__ = [
    # envelopes and filters
    "KINDS",
    "ActivationFilterParams",
    "ActivationOptions",
    "CausalFIR",
    "CausalLTI",
    "Envelope",
    "MovmaxSavgolOptions",
    "PaperOptions",
    "RectifyLowpassOptions",
    "activation_filter",
    "activation_filter_coeffs",
    "envelope",
    "fit_activation_filter",
    "fit_normalisation",
    # calibration, quality, synthesis
    "Calibration",
    "EnvelopeCalibration",
    "SignalReport",
    "check_signal",
    "detect_saturation",
    "synthesize_emg",
    # stiffness (eqs. 5, 7-10, 23)
    "DEFAULT_GAMMA",
    "DEFAULT_GAMMA1",
    "DEFAULT_GAMMA2",
    "HAND_SHAPES",
    "PRESETS",
    "CocontractionStream",
    "HumanArm",
    "StiffnessLimits",
    "StiffnessMapper",
    "StiffnessStream",
    "cartesian_stiffness",
    "clamp_stiffness",
    "cocontraction_index",
    "human_arm_jacobian",
    "human_joint_stiffness",
    "robot_joint_stiffness",
    "stiffness_factor",
    # activation states and the tele-impedance FSM (seed 000)
    "DECREASING",
    "FSM_DECREASING",
    "FSM_HIGH",
    "FSM_INCREASING",
    "FSM_LOW",
    "FSM_STATE_NAMES",
    "INCREASING",
    "STABLE",
    "CausalStateEstimator",
    "TeleImpedanceFSM",
    "activation_states",
    "minmax_normalise",
    "static_state",
    "temporal_state",
    "window_slope",
    # force estimators (seed 002)
    "TappedDelayEstimator",
    "adjusted_r2",
    "lagged_matrix",
    "r2_score",
]
