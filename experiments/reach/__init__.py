"""Continuous 3-D reach and grasp from a trained sEMG velocity decoder (seed 003), simulated.

``python -m experiments.emg_reach --help``; docs/emg_reach.md has the protocol and results.

1. **Training phase** (seed section II-D, :mod:`.training`): the robot moves centre-out-and-back
   along the cued axes; a simulated impaired user (:mod:`.user`: few motor units per channel,
   low firing rates, low SNR) "imitates" the motion with a reaction lag; raw sEMG at 1 kHz.
2. **Features** (section II-A, :mod:`.features`): ``Envelope("movmax_savgol")``.
3. **Decoders**: the seed's network (:class:`hsmmgmr.models.decoder.MLPDecoder`), a ridge
   baseline, and both trained on shuffled labels as controls; each decoder's grasp threshold
   by one rule on its own training block (:data:`THRESHOLD_RULES`, default ``train_f1``).
4. **Assessment** (section III, :mod:`.assessment`): targets 0.30 m from the centre; the
   decoded velocity drives the Panda in MuJoCo; success = the hand within 3 cm of the target
   when a grasp is evoked; a drift session with changed electrode gains.
5. **Outputs** (:mod:`.study`, :mod:`.figures`): ``results.json``, CSV tables, figures.
"""

from experiments.reach.assessment import _init_worker, _Robot, run_task, sample_targets  # noqa: F401
from experiments.reach.config import (
    CENTRE,
    CONTROL_DT,
    CUE_AXES,
    DECODERS,
    EMG_BAND_HI_HZ,
    FS_EMG,
    PATTERN_NAMES,
    PHYSICS_DT,
    R_DOWN,
    THRESHOLD_RULES,
    TRAIN_CUES,
    ReachConfig,
    UserParams,
    check_emg_fs,
    check_target_distance,
    quick_config,
)
from experiments.reach.features import emg_features, feature_envelope
from experiments.reach.study import (
    direction_table,
    format_table,
    main,
    paired_time_test,
    run_study,
    success_curve,
    summarise,
    write_results,
)
from experiments.reach.training import (
    f1_threshold,
    grasp_scores,
    make_decoder,
    offline_scores,
    r2_scores,
    record_training,
    roc_auc,
    snr_db,
    train,
    training_plan,
    trivial_baselines,
)
from experiments.reach.user import (
    MotorUnitEMG,
    SlowNoise,
    UserActivation,
    activation_patterns,
    intent_activation,
)

__all__ = [
    "CENTRE", "CONTROL_DT", "CUE_AXES", "DECODERS", "EMG_BAND_HI_HZ", "FS_EMG", "PATTERN_NAMES",
    "PHYSICS_DT", "R_DOWN", "THRESHOLD_RULES", "TRAIN_CUES", "MotorUnitEMG", "ReachConfig",
    "SlowNoise", "UserActivation", "UserParams", "activation_patterns", "check_emg_fs",
    "check_target_distance", "direction_table", "emg_features", "f1_threshold",
    "feature_envelope", "format_table", "grasp_scores", "intent_activation", "main",
    "make_decoder", "offline_scores", "paired_time_test", "quick_config", "r2_scores",
    "record_training", "roc_auc", "run_study", "run_task", "sample_targets", "snr_db",
    "success_curve", "summarise", "train", "training_plan", "trivial_baselines",
    "write_results",
]  # fmt: skip
