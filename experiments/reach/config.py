"""Settings of the seed-003 reach study: rates, the workspace, the simulated user and the
study configuration (every value documented in docs/emg_reach.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Acquisition rate of the seed's real-time system (section II-A), Hz.
FS_EMG = 1000.0
#: Upper edge of the seed's Delsys Trigno band-pass (20-450 Hz): the sampling rate must be
#: above twice it for the MUAP content, and the seed's windows are given at 1 kHz.
EMG_BAND_HI_HZ = 450.0
#: Policy / decoder period, s (the decoder runs on the newest feature sample every 10 ms).
CONTROL_DT = 0.01
#: Physics and joint-controller step, s (1 kHz).
PHYSICS_DT = 1e-3
#: Hand pointing down, world frame (as the project's scenes).
R_DOWN = np.diag([1.0, -1.0, -1.0])
#: Centre of the target area, m (base frame). Chosen so that every 0.30 m target stays above
#: z = 0.10 m and inside the Panda's reach with the hand pointing down.
CENTRE = (0.42, 0.0, 0.40)
#: The seed's cued training directions (Table II; -Z omitted, +Z twice, section II-D).
TRAIN_CUES = ("+x", "-x", "+y", "-y", "+z", "+z")
CUE_AXES = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0), "+z": (2, 1.0)}
#: Decoder kinds: the seed's network, the ridge baseline and both trained on shuffled labels
#: (the training rows' labels permuted: a decoder that has learned nothing from the EMG).
DECODERS = ("nn", "linear", "nn_shuffled", "linear_shuffled")
#: Grasp-threshold rules: ``train_f1`` = the threshold that maximises the F1 score of the
#: grasp label on the decoder's own training block (:func:`~experiments.reach.training.\
#: f1_threshold`); ``fixed`` = ``ReachConfig.fixed_threshold`` for every decoder.
THRESHOLD_RULES = ("train_f1", "fixed")
#: Activation patterns: one per signed axis and one for the grasp (row order).
PATTERN_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z", "grasp")


# ----------------------------------------------------------------------------------------------
# Settings
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class UserParams:
    """The simulated impaired (SMA-like) user and the electrodes; every value is a modelling
    choice documented in docs/emg_reach.md.

    Attributes
    ----------
    n_channels : int
        Electrodes (the seed: 6 for SH, 7 for SV; 7 here).
    n_motor_units : int
        Surviving motor units seen by each electrode (few: atrophic muscle).
    recruit_max : float
        Recruitment thresholds are spread uniformly over ``(0.02, recruit_max)`` of activation.
    rate_min_hz, rate_max_hz : float
        Firing rate at recruitment and at full activation (rate coding is linear between).
    isi_cv : float
        Coefficient of variation of the inter-spike intervals.
    muap_uv : (float, float)
        Range of MUAP peak amplitudes at the skin, microvolts (larger for later-recruited
        units, size principle).
    muap_sigma_ms : (float, float)
        Range of the MUAP widths (the waveform is the derivative of a Gaussian of this sigma).
    noise_uv : float
        RMS of the white amplifier/ambient noise at every electrode, microvolts (low SNR).
    effort : float
        Activation the user produces for a full-speed movement (the impaired user's effort).
    grasp_effort : float
        Activation of the grasp pattern.
    tonic : float
        Resting activation on every channel.
    secondary : float
        Weight range ``U(0, secondary)`` of the non-primary muscles in every pattern.
    act_noise_cv, act_noise_tau_s : float
        Slow multiplicative fluctuation of each channel's voluntary activation (Ornstein-
        Uhlenbeck, relative SD and time constant).
    dir_noise, dir_noise_tau_s : float
        Slow error of the produced movement direction, relative to the intent's magnitude.
    reaction_s : float
        Lag of the imitation behind the robot's cued motion in the training phase, s.
    visual_delay_s : float
        Delay of the user's view of the hand in the assessment (visuomotor delay), s.
    slow_radius_m : float
        The user slows down proportionally inside this distance to the target.
    aim_radius_m : float
        The user starts the grasp when the hand looks closer than this (inside the seed's 3 cm).
    """

    n_channels: int = 7
    n_motor_units: int = 4
    recruit_max: float = 0.5
    rate_min_hz: float = 6.0
    rate_max_hz: float = 20.0
    isi_cv: float = 0.2
    muap_uv: tuple[float, float] = (20.0, 80.0)
    muap_sigma_ms: tuple[float, float] = (1.5, 3.0)
    noise_uv: float = 2.0
    effort: float = 0.6
    grasp_effort: float = 0.6
    tonic: float = 0.03
    secondary: float = 0.4
    act_noise_cv: float = 0.3
    act_noise_tau_s: float = 0.3
    dir_noise: float = 0.35
    dir_noise_tau_s: float = 0.8
    reaction_s: float = 0.2
    visual_delay_s: float = 0.2
    slow_radius_m: float = 0.08
    aim_radius_m: float = 0.02


@dataclass
class ReachConfig:
    """Settings of one study run (``--quick`` shrinks it)."""

    seed: int = 3
    targets: int = 30
    max_task_s: float = 100.0
    target_distance_m: float = 0.30
    success_radius_m: float = 0.03
    false_grasp_radius_m: float = 0.04
    pause_s: float = 3.0
    train_distance_m: float = 0.25
    train_move_s: float = 2.0
    train_blocks: int = 1
    threshold_rule: str = "train_f1"
    fixed_threshold: float = 0.5
    grasp_hold_s: float = 0.2
    drift_gain_sd: float = 0.4
    nn_points: int = 2000
    nn_epochs: int = 30
    ridge_alpha: float = 1e-3
    dls_damping: float = 0.05
    orientation_gain: float = 2.0
    decoders: tuple[str, ...] = ("nn", "linear")
    sessions: tuple[str, ...] = ("nominal", "drift")
    controls: tuple[str, ...] = ("nn_shuffled",)
    control_targets: int = 10
    jobs: int = 1  # workers; 0: one per CPU core (or every CPU of the Ray cluster)
    executor: str = "process"  # experiments.executor.ENGINES
    address: str | None = None  # --executor ray: the running cluster to join
    quick: bool = False
    figures: bool = True
    user: UserParams = field(default_factory=UserParams)

    def __post_init__(self) -> None:
        check_target_distance(self.target_distance_m)
        for name in ("max_task_s", "success_radius_m", "pause_s", "train_distance_m"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if int(self.targets) < 1:
            raise ValueError(f"targets must be >= 1, got {self.targets}")
        if self.threshold_rule not in THRESHOLD_RULES:
            raise ValueError(
                f"threshold_rule must be one of {THRESHOLD_RULES}, got {self.threshold_rule!r}"
            )
        for name in (*self.decoders, *self.controls):
            if name not in DECODERS:
                raise ValueError(f"decoder must be one of {DECODERS}, got {name!r}")


def check_target_distance(d: float) -> float:
    """The assessment's target distance, m: finite and > 0 (ValueError naming it otherwise)."""
    v = float(d)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(
            f"target_distance_m must be a finite distance > 0 m (the seed's 0.30), got {d!r}"
        )
    return v


def check_emg_fs(fs: float) -> float:
    """Sampling rate of the raw sEMG, Hz; ValueError below what the feature chain needs.

    The seed's windows (moving max 50, Savitzky-Golay 500 samples) are defined at 1 kHz and
    its electrodes pass 20-450 Hz; below ``2 x 450`` Hz the MUAP content aliases and the
    windows no longer mean what the seed's do.
    """
    f = float(fs)
    if not (math.isfinite(f) and f >= 2.0 * EMG_BAND_HI_HZ):
        raise ValueError(
            f"fs = {fs!r} Hz is below the {2.0 * EMG_BAND_HI_HZ:.0f} Hz the features need "
            f"(twice the 450 Hz upper edge of the seed's electrodes; its windows are given at "
            f"{FS_EMG:.0f} Hz): record at >= {2.0 * EMG_BAND_HI_HZ:.0f} Hz"
        )
    return f


def quick_config(**kw) -> ReachConfig:
    """Smoke-size settings: 2 targets per condition (1 for the controls), 30 s per task."""
    base = {"targets": 2, "max_task_s": 30.0, "quick": True, "nn_points": 1000,
            "control_targets": 1}  # fmt: skip
    base.update(kw)
    return ReachConfig(**base)

