"""Continuous 3-D reach and grasp from a trained sEMG velocity decoder (seed 003), simulated.

``python -m experiments.emg_reach --help``; docs/emg_reach.md has the protocol and results.

1. **Training phase** (seed section II-D): the robot moves centre-out-and-back along the cued
   axes (targets +X, -X, +Y, -Y, +Z, +Z at 0.25 m; the seed omits -Z and shows +Z twice, the
   -Z velocity comes from the way back), two repetitions per block in random order, and
   grasps at the centre after every return. A simulated impaired user (:class:`UserParams`:
   few motor units per channel, low firing rates, low SNR) "imitates" the motion with a
   reaction lag; raw sEMG of ``n_channels`` electrodes at 1 kHz comes from a motor-unit model
   (:class:`MotorUnitEMG`).
2. **Features** (section II-A): per-channel mean removal and normalisation to +-1 with the
   training block's constants, rectification, causal moving max (50 samples), Savitzky-Golay
   (500 samples, degree 5) = ``Envelope("movmax_savgol")`` (:func:`emg_features`).
3. **Decoders**: the seed's network (:class:`hsmmgmr.models.decoder.MLPDecoder`, 2 x 10 tanh,
   LM on randomly resampled points) and a ridge baseline (``LinearDecoder``), both mapping the
   features to 3-D end-effector velocity (m/s) and a grasp trigger.
4. **Assessment** (section III): targets 0.30 m from the centre in random directions (the same
   seeded targets for every condition); the decoded velocity drives the Panda in MuJoCo
   (task velocity -> joint velocity by damped least squares on the Pinocchio Jacobian,
   integrated into the reference of the joint impedance controller of eq. 22); success = the
   hand within 3 cm of the target when a grasp is evoked; after each task the robot is
   re-centred and the next starts after a 3 s pause. A second session replays the same targets
   with the electrode gains changed (drift) and the session-1 decoder and normalisation.
5. **Outputs**: ``results.json``, ``table_conditions.csv``, ``table_tasks.csv``,
   ``table_success_vs_time.csv`` and figures (success rate vs time allowed, completion times,
   direction dependence as the seed's Fig. 10, example trajectories as Fig. 11).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import pickle
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from experiments.common import mean_interval, wilson_interval
from hsmmgmr._atomic import atomic_write, save_figure
from hsmmgmr.emg import Envelope, fit_normalisation
from hsmmgmr.models.decoder import LinearDecoder, MLPDecoder

FloatArray = NDArray[np.float64]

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
    grasp_threshold: float = 0.5
    grasp_hold_s: float = 0.2
    drift_gain_sd: float = 0.4
    nn_points: int = 2000
    nn_epochs: int = 30
    ridge_alpha: float = 1e-3
    dls_damping: float = 0.05
    orientation_gain: float = 2.0
    decoders: tuple[str, ...] = ("nn", "linear")
    sessions: tuple[str, ...] = ("nominal", "drift")
    jobs: int = 1  # worker processes; 0: one per CPU core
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


# ----------------------------------------------------------------------------------------------
# Features (seed section II-A)
# ----------------------------------------------------------------------------------------------
def feature_envelope(fs: float, mean: ArrayLike, scale: ArrayLike) -> Envelope:
    """The streaming feature filter: ``Envelope("movmax_savgol")`` with the training constants."""
    fs = check_emg_fs(fs)
    mean = np.asarray(mean, dtype=np.float64)
    return Envelope("movmax_savgol", fs=fs, n_channels=mean.size, mean=mean, scale=scale)


def emg_features(raw: ArrayLike, fs: float, mean: ArrayLike, scale: ArrayLike) -> FloatArray:
    """Features of a whole recording (causal, as the control loop sees them).

    Parameters
    ----------
    raw : array_like, shape (T, C)
        Raw sEMG, any unit.
    fs : float
        Sampling rate, Hz (>= 900, see :func:`check_emg_fs`).
    mean, scale : array_like, shape (C,)
        Per-channel mean and normalisation factor from the training data
        (:func:`hsmmgmr.emg.fit_normalisation`).

    Returns
    -------
    ndarray, shape (T, C)

    Raises
    ------
    ValueError
        If ``raw`` has another channel count than ``mean``/``scale``, or ``fs`` is too low.
    """
    x = np.asarray(raw, dtype=np.float64)
    m = np.asarray(mean, dtype=np.float64).ravel()
    s = np.asarray(scale, dtype=np.float64).ravel()
    if x.ndim != 2:
        raise ValueError(f"raw must have shape (T, C), got {x.shape}")
    if m.shape != s.shape or x.shape[1] != m.size:
        raise ValueError(
            f"raw has {x.shape[1]} channels but the normalisation (mean {m.shape}, scale "
            f"{s.shape}) was fitted on {m.size}: use the electrodes of the training session"
        )
    return feature_envelope(fs, m, s).process(x)


# ----------------------------------------------------------------------------------------------
# The simulated user: activation patterns and a motor-unit sEMG model
# ----------------------------------------------------------------------------------------------
def activation_patterns(n_channels: int, secondary: float, rng: np.random.Generator) -> FloatArray:
    """Muscle pattern of each of :data:`PATTERN_NAMES` (rows) over the channels (columns).

    Each pattern has one primary channel (weight 1; a random assignment, distinct channels
    while there are enough) plus ``U(0, secondary)`` on every other channel.
    """
    n_pat = len(PATTERN_NAMES)
    P = rng.uniform(0.0, secondary, size=(n_pat, n_channels))
    primary = np.concatenate([rng.permutation(n_channels) for _ in range(-(-n_pat // n_channels))])[
        :n_pat
    ]
    P[np.arange(n_pat), primary] = 1.0
    return P


def intent_activation(
    intent: FloatArray, grasp: float, patterns: FloatArray, tonic: float, gain_noise: FloatArray
) -> FloatArray:
    """Channel activations (C,) in [0, 1] for a velocity intent (3,) and a grasp level.

    ``a = tonic + (sum_i max(u_i, 0) P[+i] + max(-u_i, 0) P[-i] + grasp P[grasp]) * g`` with the
    slow multiplicative fluctuation ``g`` (C,), clipped to [0, 1].
    """
    pos, neg = np.maximum(intent, 0.0), np.maximum(-intent, 0.0)
    w = np.array([pos[0], neg[0], pos[1], neg[1], pos[2], neg[2], grasp])
    return np.clip(tonic + (w @ patterns) * gain_noise, 0.0, 1.0)


class MotorUnitEMG:
    """Raw sEMG of a few motor units per electrode, generated chunk by chunk (streaming).

    Each channel sees ``n_motor_units`` units with recruitment thresholds ``thr`` spread over
    ``(0.02, recruit_max)``; a recruited unit fires at ``rate_min + (rate_max - rate_min)
    (a - thr) / (1 - thr)`` Hz. Spikes are a renewal process in time rescaled by the rate
    (a spike whenever the integrated rate crosses the next level; levels are spaced by
    ``1 + isi_cv N(0, 1)``, at least 0.2). Each spike adds the unit's MUAP, the derivative of a
    Gaussian (width ``muap_sigma_ms``, peak ``muap_uv``, random polarity), then white noise of
    ``noise_uv`` RMS is added and every channel is multiplied by its electrode gain.

    Parameters
    ----------
    user : UserParams
    fs : float
        Sampling rate, Hz.
    rng : numpy Generator
        Draws the units (at construction) and the spikes and noise (while emitting).
    gains : array_like, shape (C,), optional
        Electrode gains (1 by default; the drift session changes them).
    """

    def __init__(
        self, user: UserParams, fs: float, rng: np.random.Generator, gains: ArrayLike | None = None
    ) -> None:
        self.fs = check_emg_fs(fs)
        self.rng = rng
        c, m = user.n_channels, user.n_motor_units
        self.user = user
        self.thr = np.sort(rng.uniform(0.02, user.recruit_max, size=(c, m)), axis=1)
        # Size principle: later-recruited units have larger action potentials.
        rank = (self.thr - 0.02) / max(user.recruit_max - 0.02, 1e-9)
        amp = user.muap_uv[0] + (user.muap_uv[1] - user.muap_uv[0]) * rank
        sigma = rng.uniform(*user.muap_sigma_ms, size=(c, m)) * 1e-3 * self.fs
        half = int(np.ceil(4.0 * sigma.max()))
        tt = np.arange(-half, half + 1, dtype=np.float64)
        wave = -tt[None, None, :] / sigma[..., None] * np.exp(-0.5 * (tt / sigma[..., None]) ** 2)
        wave /= np.abs(wave).max(axis=-1, keepdims=True)
        polarity = rng.choice([-1.0, 1.0], size=(c, m))
        self.wave = wave * (amp * polarity)[..., None] * 1e-3  # mV
        self.L = tt.size
        self.level = rng.uniform(0.0, 1.0, size=(c, m))  # random phase at the start
        self.accum = np.zeros((c, m))
        self.tail = np.zeros((self.L - 1, c))
        g = np.ones(c) if gains is None else np.asarray(gains, dtype=np.float64)
        if g.shape != (c,) or not np.all(np.isfinite(g)) or np.any(g <= 0):
            raise ValueError(f"gains must be {c} finite numbers > 0, got {gains!r}")
        self.gains = g
        self.spikes = 0

    def emit(self, activation: ArrayLike) -> FloatArray:
        """Raw sEMG (n, C) in mV for the activations (n, C) of the next n samples."""
        a = np.asarray(activation, dtype=np.float64)
        n, c = a.shape
        u = self.user
        thr = self.thr[None]
        rate = np.where(
            a[:, :, None] > thr,
            u.rate_min_hz + (u.rate_max_hz - u.rate_min_hz) * (a[:, :, None] - thr) / (1 - thr),
            0.0,
        )
        cum = self.accum[None] + np.cumsum(rate, axis=0) / self.fs  # (n, c, m)
        out = np.zeros((n + self.L - 1, c))
        out[: self.L - 1] += self.tail
        for ci, mi in zip(*np.nonzero(cum[-1] >= self.level), strict=True):
            col = cum[:, ci, mi]
            while col[-1] >= self.level[ci, mi]:
                i = int(np.searchsorted(col, self.level[ci, mi]))
                out[i : i + self.L, ci] += self.wave[ci, mi]
                self.level[ci, mi] += max(0.2, 1.0 + u.isi_cv * self.rng.standard_normal())
                self.spikes += 1
        self.accum = cum[-1].copy()
        self.tail = out[n:].copy()
        raw = out[:n] + u.noise_uv * 1e-3 * self.rng.standard_normal((n, c))
        return raw * self.gains


class SlowNoise:
    """Ornstein-Uhlenbeck noise of unit variance, advanced in steps of ``dt`` (shape ``shape``)."""

    def __init__(self, shape: tuple[int, ...], tau_s: float, dt: float, rng) -> None:
        self.phi = math.exp(-dt / tau_s)
        self.rng = rng
        self.x = rng.standard_normal(shape)

    def step(self) -> FloatArray:
        self.x = self.phi * self.x + math.sqrt(1 - self.phi**2) * self.rng.standard_normal(
            self.x.shape
        )
        return self.x


class UserActivation:
    """Turns the user's intent (velocity direction x effort, grasp) into channel activations
    with the slow activation and direction noise of :class:`UserParams` (one call per 10 ms)."""

    def __init__(self, user: UserParams, patterns: FloatArray, rng: np.random.Generator) -> None:
        self.user = user
        self.patterns = patterns
        self.gain_noise = SlowNoise((user.n_channels,), user.act_noise_tau_s, CONTROL_DT, rng)
        self.dir_noise = SlowNoise((3,), user.dir_noise_tau_s, CONTROL_DT, rng)

    def __call__(self, intent: FloatArray, grasp: float) -> FloatArray:
        u = self.user
        g = np.maximum(0.0, 1.0 + u.act_noise_cv * self.gain_noise.step())
        mag = float(np.linalg.norm(intent))
        noisy = intent + u.dir_noise * mag * self.dir_noise.step()
        if mag > 0:
            noisy *= mag / max(float(np.linalg.norm(noisy)), 1e-12)
        return intent_activation(noisy, grasp, self.patterns, u.tonic, g)


# ----------------------------------------------------------------------------------------------
# Training phase (seed section II-D)
# ----------------------------------------------------------------------------------------------
def _min_jerk_velocity(s: FloatArray) -> FloatArray:
    """d/ds of the minimum-jerk profile 10 s^3 - 15 s^4 + 6 s^5 on s in [0, 1]."""
    return 30 * s**2 - 60 * s**3 + 30 * s**4


def training_plan(cfg: ReachConfig, rng: np.random.Generator) -> dict:
    """Robot velocity and grasp labels of the cued training blocks at the control rate.

    A block is two repetitions of :data:`TRAIN_CUES` in random order; each cue: 1 s target
    shown (robot still), out in ``train_move_s`` (minimum jerk), 0.5 s at the target, back,
    1 s grasp at the centre, 0.5 s rest.

    Returns
    -------
    dict with ``velocity`` (n, 3) m/s, ``grasp`` (n,) 0/1, ``cue`` (n,) str, ``dt``.
    """
    dt = CONTROL_DT
    n_move = int(round(cfg.train_move_s / dt))
    s = (np.arange(n_move) + 0.5) / n_move
    speed = cfg.train_distance_m / cfg.train_move_s * _min_jerk_velocity(s)
    segs_v, segs_g, segs_c = [], [], []

    def still(sec: float, grasp: float, cue: str) -> None:
        k = int(round(sec / dt))
        segs_v.append(np.zeros((k, 3)))
        segs_g.append(np.full(k, grasp))
        segs_c.extend([cue] * k)

    for _ in range(cfg.train_blocks):
        order = [c for _ in range(2) for c in rng.permutation(TRAIN_CUES)]
        for cue in order:
            axis, sign = CUE_AXES[cue]
            still(1.0, 0.0, "rest")
            for direction, label in ((sign, cue), (-sign, _opposite(cue))):
                v = np.zeros((n_move, 3))
                v[:, axis] = direction * speed
                segs_v.append(v)
                segs_g.append(np.zeros(n_move))
                segs_c.extend([label] * n_move)
                if direction == sign:
                    still(0.5, 0.0, "rest")
            still(1.0, 1.0, "grasp")
            still(0.5, 0.0, "rest")
    return {
        "velocity": np.concatenate(segs_v),
        "grasp": np.concatenate(segs_g),
        "cue": np.array(segs_c),
        "dt": dt,
        "peak_speed": float(speed.max()),
    }


def _opposite(cue: str) -> str:
    return ("-" if cue[0] == "+" else "+") + cue[1]


def record_training(
    cfg: ReachConfig,
    plan: dict,
    patterns: FloatArray,
    rng: np.random.Generator,
    gains: FloatArray | None = None,
    units_seed: int = 0,
) -> dict:
    """The user imitating the cued motion: raw sEMG at 1 kHz with the labels at 1 kHz.

    The imitation lags the robot by ``reaction_s``; its amplitude varies per cue (x U(0.7,
    1.3)) and follows the robot's speed (intent = velocity / peak speed x effort).
    """
    u = cfg.user
    dt = plan["dt"]
    lag = int(round(u.reaction_s / dt))
    v = plan["velocity"]
    g = plan["grasp"]
    n = v.shape[0]
    v_user = np.vstack([np.zeros((lag, 3)), v[: n - lag]])
    g_user = np.concatenate([np.zeros(lag), g[: n - lag]])
    # One amplitude factor per movement/grasp segment of the imitation.
    moving = (np.linalg.norm(v_user, axis=1) > 0) | (g_user > 0)
    starts = np.flatnonzero(moving & ~np.concatenate([[False], moving[:-1]]))
    seg_gain = np.ones(n)
    for i, st in enumerate(starts):
        end = starts[i + 1] if i + 1 < len(starts) else n
        seg_gain[st:end] = rng.uniform(0.7, 1.3)
    act_model = UserActivation(u, patterns, rng)
    intent = v_user / plan["peak_speed"] * u.effort * seg_gain[:, None]
    grasp = g_user * u.grasp_effort * seg_gain
    act = np.array([act_model(intent[i], grasp[i]) for i in range(n)])
    spc = int(round(dt * FS_EMG))
    emg = MotorUnitEMG(u, FS_EMG, np.random.default_rng(units_seed), gains)
    emg.rng = rng
    raw = emg.emit(np.repeat(act, spc, axis=0))
    return {
        "raw": raw,
        "velocity": np.repeat(v, spc, axis=0),
        "grasp": np.repeat(g, spc, axis=0),
        "activation": act,
        "spikes": emg.spikes,
    }


def snr_db(raw: FloatArray, velocity: FloatArray, grasp: FloatArray) -> FloatArray:
    """Per-channel SNR, dB: signal power while a movement or grasp is cued over rest power."""
    active = (np.linalg.norm(velocity, axis=1) > 1e-9) | (grasp > 0)
    p_act = np.mean(raw[active] ** 2, axis=0)
    p_rest = np.mean(raw[~active] ** 2, axis=0)
    return 10 * np.log10(np.maximum(p_act - p_rest, 1e-30) / p_rest)


def make_decoder(name: str, cfg: ReachConfig):
    """A fresh decoder of kind ``"nn"`` (the seed's network) or ``"linear"`` (ridge)."""
    if name == "nn":
        return MLPDecoder((10, 10), n_points=cfg.nn_points, epochs=cfg.nn_epochs, seed=cfg.seed)
    if name == "linear":
        return LinearDecoder(alpha=cfg.ridge_alpha)
    raise ValueError(f"decoder must be 'nn' or 'linear', got {name!r}")


def offline_scores(Y_true: FloatArray, Y_hat: FloatArray, threshold: float) -> dict:
    """R^2 of each velocity axis and the grasp-trigger accuracy on a labelled recording."""
    r2 = []
    for j in range(3):
        ss = float(np.sum((Y_true[:, j] - Y_true[:, j].mean()) ** 2))
        r2.append(1.0 - float(np.sum((Y_true[:, j] - Y_hat[:, j]) ** 2)) / ss)
    acc = float(np.mean((Y_hat[:, 3] > threshold) == (Y_true[:, 3] > 0.5)))
    return {"r2_velocity": r2, "r2_velocity_mean": float(np.mean(r2)), "grasp_accuracy": acc}


# ----------------------------------------------------------------------------------------------
# Assessment (seed section III)
# ----------------------------------------------------------------------------------------------
def sample_targets(
    n: int, distance: float, centre: ArrayLike, rng: np.random.Generator, reachable=None
) -> tuple[FloatArray, int]:
    """``n`` targets at ``distance`` from ``centre`` in uniformly random directions.

    Directions whose target ``reachable(p)`` rejects are drawn again; returns the targets
    (n, 3) and the number of rejected draws.
    """
    distance = check_target_distance(distance)
    c = np.asarray(centre, dtype=np.float64)
    out, rejected = [], 0
    while len(out) < n:
        d = rng.standard_normal(3)
        p = c + distance * d / np.linalg.norm(d)
        if reachable is None or reachable(p):
            out.append(p)
        else:
            rejected += 1
    return np.array(out), rejected


class _Robot:
    """The bare Panda in MuJoCo with the eq. 22 joint impedance controller (per worker)."""

    def __init__(self) -> None:
        import mujoco

        from hsmmgmr.robots.controller import LIBFRANKA_K_GAINS, ImpedanceController
        from hsmmgmr.robots.panda import Panda
        from hsmmgmr.robots.scenes import FR3_ARMATURE

        self.mujoco = mujoco
        self.panda = Panda()
        spec = self.panda.mjcf_spec(timestep=PHYSICS_DT)
        for name, a in zip(self.panda.model.names[1:], FR3_ARMATURE, strict=True):
            spec.joint(name).armature = float(a)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.site = self.model.site("ee").id
        self.ctrl = ImpedanceController(self.panda, "eigen")
        self.k = np.asarray(LIBFRANKA_K_GAINS, dtype=np.float64).copy()
        self.M = np.zeros((self.model.nv, self.model.nv))
        self.q_centre = self.panda.ik(
            np.asarray(CENTRE), self.panda.q_ready, R=R_DOWN, posture_gain=0.1
        )

    def reachable(self, p: FloatArray) -> bool:
        r = self.panda.ik(
            p, self.q_centre, R=R_DOWN, posture_gain=0.1, full_output=True, raise_on_failure=False
        )
        return bool(r.success)

    def reset(self) -> None:
        d = self.data
        self.mujoco.mj_resetData(self.model, d)
        d.qpos[:7] = self.q_centre
        self.mujoco.mj_forward(self.model, d)

    def ee(self) -> FloatArray:
        return self.data.site_xpos[self.site].copy()

    def run(self, q_cmd: FloatArray, dq_cmd: FloatArray, n: int) -> None:
        """``n`` physics steps tracking the reference advanced by first-order hold."""
        mj, m, d = self.mujoco, self.model, self.data
        M7 = self.M[:7, :7]
        for _ in range(n):
            q_cmd += dq_cmd * PHYSICS_DT
            mj.mj_step1(m, d)
            mj.mj_fullM(m, d, self.M)
            tau = self.ctrl.tick(d.qpos[:7], d.qvel[:7], q_cmd, dq_cmd, self.k, M7, d.qfrc_bias[:7])
            d.qfrc_applied[:7] = tau
            mj.mj_step2(m, d)


def _orientation_error(R_ref: FloatArray, R: FloatArray) -> FloatArray:
    """Rotation vector of ``R_ref R^T`` (world frame), rad."""
    import pinocchio as pin

    return np.asarray(pin.log3(R_ref @ R.T))


_WORKER: dict = {}


def _init_worker(blob: bytes) -> None:
    _WORKER.clear()
    _WORKER.update(pickle.loads(blob))
    _WORKER["robot"] = _Robot()


def run_task(job: dict) -> dict:
    """One assessment task: 3 s pause at the centre, then reach and grasp until success or
    ``max_task_s``. Uses the worker's shared state (decoders, normalisation, user)."""
    st = _WORKER
    cfg: ReachConfig = st["cfg"]
    u = cfg.user
    robot: _Robot = st["robot"]
    from hsmmgmr.robots.cartesian import dls_joint_velocity

    decoder = st["decoders"][job["decoder"]]
    rng = np.random.default_rng(job["seed"])
    gains = st["gains"][job["session"]]
    emg = MotorUnitEMG(u, FS_EMG, np.random.default_rng(st["units_seed"]), gains)
    emg.rng = rng
    act = UserActivation(u, st["patterns"], rng)
    env = feature_envelope(FS_EMG, st["norm_mean"], st["norm_scale"])
    spc = int(round(CONTROL_DT * FS_EMG))
    n_sub = int(round(CONTROL_DT / PHYSICS_DT))
    target = np.asarray(job["target"], dtype=np.float64)
    # Pause: the user rests for pause_s while the filters run (their state then depends on
    # the rest signal only, so tasks are independent and can run in any process).
    rest = np.array([act(np.zeros(3), 0.0) for _ in range(int(round(cfg.pause_s / CONTROL_DT)))])
    env.process(emg.emit(np.repeat(rest, spc, axis=0)))
    robot.reset()
    q_cmd = robot.q_centre.copy()
    delay = max(1, int(round(u.visual_delay_s / CONTROL_DT)))
    seen = [robot.ee()] * delay  # ring of past hand positions (what the user sees now)
    n_max = int(round(cfg.max_task_s / CONTROL_DT))
    hold_n = max(1, int(round(cfg.grasp_hold_s / CONTROL_DT)))
    above, fired = 0, False
    crossings_far = 0  # threshold crossings of any duration away from the target
    mode = "move"
    t_reach = t_done = None
    false_grasps = false_grasps_60 = 0
    grasps = []
    traj = []
    for k in range(n_max):
        t = k * CONTROL_DT
        p_seen = seen[k % delay]
        e = target - p_seen
        dist_seen = float(np.linalg.norm(e))
        if mode == "move" and dist_seen < u.aim_radius_m:
            mode = "grasp"
        elif mode == "grasp" and dist_seen > cfg.success_radius_m:
            mode = "move"
        if mode == "move":
            intent = u.effort * min(1.0, dist_seen / u.slow_radius_m) * e / dist_seen
            a = act(intent, 0.0)
        else:
            a = act(np.zeros(3), u.grasp_effort)
        feat = env.process(emg.emit(np.repeat(a[None], spc, axis=0)))[-1]
        out = decoder.predict(feat[None])[0]
        v = out[:3]
        p = robot.ee()
        dist = float(np.linalg.norm(target - p))
        if t_reach is None and dist <= cfg.success_radius_m:
            t_reach = t
        # Grasp trigger: output above threshold for grasp_hold_s, one event per crossing.
        if out[3] > cfg.grasp_threshold and above == 0 and dist > cfg.false_grasp_radius_m:
            crossings_far += 1
        above = above + 1 if out[3] > cfg.grasp_threshold else 0
        if above == 0:
            fired = False
        if above >= hold_n and not fired:
            fired = True
            grasps.append((t, dist))
            if dist <= cfg.success_radius_m:
                t_done = t
            elif dist > cfg.false_grasp_radius_m:
                false_grasps += 1
                false_grasps_60 += t < 60.0
        if k % 5 == 0:
            traj.append((t, *p, *v, out[3], mode == "grasp"))
        if t_done is not None:
            break
        # Task velocity -> joint velocity (DLS on the reference), orientation held.
        _, R = robot.panda.fk(q_cmd)
        J = robot.panda.jacobian(q_cmd)
        w = cfg.orientation_gain * _orientation_error(R_DOWN, R)
        dq = dls_joint_velocity(J, np.concatenate([v, w]), cfg.dls_damping)
        robot.run(q_cmd, dq, n_sub)
        seen[k % delay] = robot.ee()
        if not np.all(np.isfinite(robot.data.qpos[:7])):
            raise RuntimeError(f"simulation diverged in task {job['index']} at t={t:.2f} s")
    direction = (target - np.asarray(CENTRE)) / cfg.target_distance_m
    return {
        "decoder": job["decoder"],
        "session": job["session"],
        "index": job["index"],
        "target": target.tolist(),
        "direction": direction.tolist(),
        "success": t_done is not None,
        "completion_s": t_done,
        "reach_s": t_reach,
        "false_grasps": false_grasps,
        "false_grasps_before_60s": false_grasps_60,
        "grasps": len(grasps),
        "grasp_crossings_far": crossings_far,
        "final_distance_m": float(np.linalg.norm(target - robot.ee())),
        "duration_s": (k + 1) * CONTROL_DT,
        "trajectory": np.array(traj).tolist() if job["keep_traj"] else None,
    }


# ----------------------------------------------------------------------------------------------
# Statistics
# ----------------------------------------------------------------------------------------------
def success_curve(completion: list, t_grid: FloatArray) -> FloatArray:
    """Fraction of tasks completed within each time allowed (``None`` = not completed)."""
    done = np.array([np.inf if c is None else c for c in completion], dtype=np.float64)
    return (done[None, :] <= np.asarray(t_grid)[:, None]).mean(axis=1)


def direction_table(tasks: list) -> dict:
    """Completion time by the target's dominant signed axis and by X-Y azimuth octant
    (failed tasks count with their full duration, a lower bound)."""
    by_axis: dict[str, list] = {}
    by_oct: dict[str, list] = {}
    for t in tasks:
        d = np.asarray(t["direction"])
        j = int(np.argmax(np.abs(d)))
        key = ("+" if d[j] > 0 else "-") + "xyz"[j]
        time_s = t["completion_s"] if t["success"] else t["duration_s"]
        by_axis.setdefault(key, []).append(time_s)
        az = math.degrees(math.atan2(d[1], d[0])) % 360.0
        octant = f"{int(az // 45) * 45:03d}-{int(az // 45) * 45 + 45:03d}deg"
        by_oct.setdefault(octant, []).append(time_s)
    fmt = {k: {"n": len(v), "mean_s": float(np.mean(v))} for k, v in sorted(by_axis.items())}
    fo = {k: {"n": len(v), "mean_s": float(np.mean(v))} for k, v in sorted(by_oct.items())}
    return {"by_dominant_axis": fmt, "by_xy_octant": fo}


def summarise(tasks: list, cfg: ReachConfig) -> dict:
    """Per-condition statistics; every number finite (undefined ones are None)."""
    n = len(tasks)
    ok = [t for t in tasks if t["success"]]
    comp = [t["completion_s"] for t in ok]
    reach = [t["reach_s"] for t in tasks if t["reach_s"] is not None]
    lo, hi = wilson_interval(len(ok), n)
    under60 = [t for t in tasks if t["duration_s"] < 60.0]
    out = {
        "tasks": n,
        "successes": len(ok),
        "success_rate": len(ok) / n,
        "success_ci95": [lo, hi],
        "success_within_50s": float(success_curve([t["completion_s"] for t in tasks], [50.0])[0]),
        "completion_s_median": float(np.median(comp)) if comp else None,
        "completion_s_mean_ci95": list(mean_interval(comp)) if comp else None,
        "completion_s_max": float(np.max(comp)) if comp else None,
        "reach_s_mean": float(np.mean(reach)) if reach else None,
        "reached": len(reach),
        "false_grasps_per_task": float(np.mean([t["false_grasps"] for t in tasks])),
        "false_grasps_per_task_under_60s": (
            float(np.mean([t["false_grasps"] for t in under60])) if under60 else None
        ),
        "grasp_crossings_far_per_task": float(np.mean([t["grasp_crossings_far"] for t in tasks])),
        "direction": direction_table(tasks),
    }
    return out


def paired_time_test(a: list, b: list, max_task_s: float) -> dict:
    """Paired comparison of two conditions on the same targets (same order).

    Task time = completion time, or ``max_task_s`` for a target not grasped in time (a lower
    bound of its real time, so the difference is conservative when ``b`` fails more). Reports
    the mean of ``b - a`` with its 95 % t interval and the two-sided Wilcoxon signed-rank p.
    """
    import scipy.stats

    ta = np.array([t["completion_s"] if t["success"] else max_task_s for t in a])
    tb = np.array([t["completion_s"] if t["success"] else max_task_s for t in b])
    diff = tb - ta
    m, lo, hi = mean_interval(diff)
    p = float(scipy.stats.wilcoxon(ta, tb).pvalue) if np.any(diff != 0) and diff.size > 1 else 1.0
    return {"n": int(diff.size), "mean_diff_s": m, "diff_ci95": [lo, hi], "wilcoxon_p": p}


# ----------------------------------------------------------------------------------------------
# Study
# ----------------------------------------------------------------------------------------------
def quick_config(**kw) -> ReachConfig:
    """Smoke-size settings: 2 targets per condition, 30 s per task."""
    base = {"targets": 2, "max_task_s": 30.0, "quick": True, "nn_points": 1000}
    base.update(kw)
    return ReachConfig(**base)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _n_jobs(cfg: ReachConfig) -> int:
    if cfg.jobs and cfg.jobs > 0:
        return int(cfg.jobs)
    return max(1, os.cpu_count() or 1)


def train(cfg: ReachConfig) -> dict:
    """Training phase: patterns, recordings, normalisation, features, both decoders."""
    u = cfg.user
    rng = np.random.default_rng([cfg.seed, 1])
    patterns = activation_patterns(u.n_channels, u.secondary, rng)
    units_seed = int(rng.integers(2**31))
    plan = training_plan(cfg, rng)
    rec = record_training(cfg, plan, patterns, rng, units_seed=units_seed)
    mean, scale = fit_normalisation(rec["raw"])
    X = emg_features(rec["raw"], FS_EMG, mean, scale)
    Y = np.column_stack([rec["velocity"], rec["grasp"]])
    skip = int(round(0.5 * FS_EMG))  # filter start-up (the Savitzky-Golay window)
    decoders, fit_info = {}, {}
    for name in cfg.decoders:
        tic = time.perf_counter()
        dec = make_decoder(name, cfg).fit(X[skip:], Y[skip:])
        fit_info[name] = {"fit_s": time.perf_counter() - tic}
        if name == "nn":
            fit_info[name].update(
                loss_init=dec.loss_init_,
                loss=dec.loss_,
                nfev=dec.nfev_,
                n_params=dec.theta_.size,
                loss_history=dec.loss_history_,
            )
        decoders[name] = dec
    # Offline check on a second, independent block (nominal and drifted electrodes).
    gains = {"nominal": np.ones(u.n_channels)}
    g_rng = np.random.default_rng([cfg.seed, 2])
    gains["drift"] = np.exp(cfg.drift_gain_sd * g_rng.standard_normal(u.n_channels))
    offline = {}
    for sess in cfg.sessions:
        vrng = np.random.default_rng([cfg.seed, 3])
        vplan = training_plan(cfg, vrng)
        vrec = record_training(cfg, vplan, patterns, vrng, gains[sess], units_seed=units_seed)
        Xv = emg_features(vrec["raw"], FS_EMG, mean, scale)[skip:]
        Yv = np.column_stack([vrec["velocity"], vrec["grasp"]])[skip:]
        for name, dec in decoders.items():
            offline[f"{name}/{sess}"] = offline_scores(Yv, dec.predict(Xv), cfg.grasp_threshold)
    return {
        "patterns": patterns,
        "units_seed": units_seed,
        "plan": plan,
        "rec": rec,
        "X": X,
        "Y": Y,
        "norm_mean": mean,
        "norm_scale": scale,
        "decoders": decoders,
        "fit_info": fit_info,
        "gains": gains,
        "offline": offline,
        "snr_db": snr_db(rec["raw"], rec["velocity"], rec["grasp"]),
    }


def _run_tasks(jobs: list, state: dict, n_jobs: int, t0: float) -> list:
    blob = pickle.dumps(state)
    out = []

    def report(r):
        _log(
            f"[emg_reach] {r['decoder']:>6}/{r['session']:<7} target {r['index'] + 1:>2}: "
            f"{'grasped' if r['success'] else 'timeout'} "
            f"{(r['completion_s'] or r['duration_s']):6.1f} s, false grasps {r['false_grasps']} "
            f"({len(out)}/{len(jobs)}, {time.perf_counter() - t0:5.1f} s)"
        )

    if n_jobs <= 1:
        _init_worker(blob)
        for j in jobs:
            out.append(run_task(j))
            report(out[-1])
        return out
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(
        n_jobs, mp_context=mp.get_context("spawn"), initializer=_init_worker, initargs=(blob,)
    ) as ex:
        for r in ex.map(run_task, jobs):
            out.append(r)
            report(r)
    return out


def run_study(cfg: ReachConfig, out_dir: str | Path) -> dict:
    """Train, assess every decoder x session on the same targets, write the outputs."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    timings = {}
    tr = train(cfg)
    timings["training_s"] = time.perf_counter() - t0
    _log(f"[emg_reach] trained in {timings['training_s']:.1f} s: {tr['fit_info']}")
    robot = _Robot()
    targets, rejected = sample_targets(
        cfg.targets,
        cfg.target_distance_m,
        CENTRE,
        np.random.default_rng([cfg.seed, 4]),
        robot.reachable,
    )
    jobs = [
        {
            "decoder": d,
            "session": s,
            "index": i,
            "target": targets[i],
            # Same user noise for a target in every condition (paired comparison).
            "seed": [cfg.seed, 5, i],
            "keep_traj": True,
        }
        for d in cfg.decoders
        for s in cfg.sessions
        for i in range(cfg.targets)
    ]
    state = {
        "cfg": cfg,
        "decoders": tr["decoders"],
        "patterns": tr["patterns"],
        "units_seed": tr["units_seed"],
        "norm_mean": tr["norm_mean"],
        "norm_scale": tr["norm_scale"],
        "gains": tr["gains"],
    }
    tic = time.perf_counter()
    tasks = _run_tasks(jobs, state, _n_jobs(cfg), t0)
    timings["assessment_s"] = time.perf_counter() - tic
    t_grid = np.arange(0.0, cfg.max_task_s + 1e-9, 1.0)
    conditions, curves = {}, {}
    for d in cfg.decoders:
        for s in cfg.sessions:
            name = f"{d}/{s}"
            ts = sorted(
                (t for t in tasks if t["decoder"] == d and t["session"] == s),
                key=lambda t: t["index"],
            )
            conditions[name] = summarise(ts, cfg)
            conditions[name]["offline"] = tr["offline"].get(name)
            curves[name] = success_curve([t["completion_s"] for t in ts], t_grid)
    by_cond = {
        n: sorted(
            (t for t in tasks if f"{t['decoder']}/{t['session']}" == n), key=lambda t: t["index"]
        )
        for n in conditions
    }
    pairs = [(f"{d}/nominal", f"{d}/drift") for d in cfg.decoders]
    pairs += [(f"nn/{s}", f"linear/{s}") for s in cfg.sessions]
    paired = {
        f"{b} - {a}": paired_time_test(by_cond[a], by_cond[b], cfg.max_task_s)
        for a, b in pairs
        if a in by_cond and b in by_cond
    }
    results = {
        "study": "emg_reach (seed 003)",
        "settings": {
            **{k: v for k, v in asdict(cfg).items() if k != "user"},
            "user": asdict(cfg.user),
            "fs_emg_hz": FS_EMG,
            "control_dt_s": CONTROL_DT,
            "physics_dt_s": PHYSICS_DT,
            "centre_m": list(CENTRE),
            "train_cues": list(TRAIN_CUES),
            "training_duration_s": len(tr["plan"]["velocity"]) * CONTROL_DT,
            "rejected_target_draws": rejected,
            "jobs": _n_jobs(cfg),
            "controller": "eq. 22, eigen damping, libfranka joint stiffness, FR3 armature",
        },
        "training": {
            "snr_db_per_channel": tr["snr_db"].tolist(),
            "snr_db_mean": float(np.mean(tr["snr_db"])),
            "spikes_per_s": tr["rec"]["spikes"] / (len(tr["rec"]["raw"]) / FS_EMG),
            "normalisation_mean": tr["norm_mean"].tolist(),
            "normalisation_scale": tr["norm_scale"].tolist(),
            "drift_gains": tr["gains"]["drift"].tolist() if "drift" in tr["gains"] else None,
            "fit": tr["fit_info"],
            "patterns": tr["patterns"].tolist(),
        },
        "seed_paper": {
            "success_near_100pct_after_s": 50,
            "half_of_targets_under_s": 30,
            "longest_task_s": {"SH": 363, "SV": 261},
            "targets_per_trial": 30,
            "trials_per_subject": 2,
            "false_grasps": "occur in many tasks; more in the second trial (Fig. 12)",
            "direction": "SH trial 2: +Y slower; SV: +X/-Y slower (Fig. 10)",
        },
        "conditions": conditions,
        "paired_time_tests": paired,
        "success_vs_time": {"t_s": t_grid.tolist(), **{k: v.tolist() for k, v in curves.items()}},
        "tasks": tasks,
    }
    if cfg.figures:
        tic = time.perf_counter()
        try:
            results["figures"] = make_figures(out, results, tr)
        except Exception as exc:  # noqa: BLE001 - a figure must not lose the numbers
            _log(f"[emg_reach] figures failed: {exc!r}")
            results["figures_error"] = repr(exc)
        timings["figures_s"] = time.perf_counter() - tic
    timings["total_s"] = time.perf_counter() - t0
    results["timings"] = timings
    write_results(out, results)
    return results


# ----------------------------------------------------------------------------------------------
# Outputs
# ----------------------------------------------------------------------------------------------
def _clean(x):
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        if not math.isfinite(v):
            raise ValueError(f"non-finite number {v} in the results")
        return v
    return x


def write_results(out_dir: Path, results: dict) -> None:
    """``results.json`` and the CSV tables."""
    clean = _clean(results)
    with atomic_write(out_dir / "results.json", "w") as fh:
        json.dump(clean, fh, indent=1, allow_nan=False)
    with atomic_write(out_dir / "table_conditions.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "condition", "tasks", "successes", "success_rate", "ci_lo", "ci_hi",
                "success_within_50s", "completion_median_s", "completion_max_s", "reach_mean_s",
                "false_grasps_per_task", "grasp_crossings_far_per_task", "offline_r2_velocity",
                "offline_grasp_accuracy",
            ]
        )  # fmt: skip
        for name, c in clean["conditions"].items():
            off = c.get("offline") or {}
            w.writerow(
                [
                    name, c["tasks"], c["successes"], c["success_rate"], *c["success_ci95"],
                    c["success_within_50s"], c["completion_s_median"], c["completion_s_max"],
                    c["reach_s_mean"], c["false_grasps_per_task"],
                    c["grasp_crossings_far_per_task"],
                    off.get("r2_velocity_mean"), off.get("grasp_accuracy"),
                ]
            )  # fmt: skip
    keys = ["decoder", "session", "index", "success", "completion_s", "reach_s", "false_grasps",
            "false_grasps_before_60s", "grasps", "grasp_crossings_far", "final_distance_m",
            "duration_s"]  # fmt: skip
    with atomic_write(out_dir / "table_tasks.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*keys, "target_x", "target_y", "target_z", "dir_x", "dir_y", "dir_z"])
        for t in clean["tasks"]:
            w.writerow([t[k] for k in keys] + t["target"] + t["direction"])
    svt = clean["success_vs_time"]
    names = [k for k in svt if k != "t_s"]
    with atomic_write(out_dir / "table_success_vs_time.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_allowed_s", *names])
        for i, t in enumerate(svt["t_s"]):
            w.writerow([t, *(svt[n][i] for n in names)])


def make_figures(out: Path, results: dict, tr: dict) -> list[str]:
    """The study's PNG figures; returns their file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    conds = results["conditions"]
    svt = results["success_vs_time"]
    tasks = results["tasks"]

    fig, ax = plt.subplots(figsize=(6, 4))
    for name in conds:
        ax.plot(svt["t_s"], np.asarray(svt[name]) * 100, label=name)
    ax.set_xlabel("time allowed per target [s]")
    ax.set_ylabel("targets grasped [%]")
    ax.set_ylim(0, 102)
    ax.axvline(50, color="0.7", lw=0.8, ls="--")
    ax.legend()
    ax.set_title("Success rate vs time allowed (seed Figs. 7-8)")
    fig.tight_layout()
    save_figure(fig, out / "success_vs_time.png", dpi=120)
    plt.close(fig)
    names.append("success_vs_time.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    data = [[t["completion_s"] for t in tasks if f"{t['decoder']}/{t['session']}" == n
             and t["success"]] for n in conds]  # fmt: skip
    ax.boxplot([d if d else [np.nan] for d in data])
    ax.set_xticks(range(1, len(conds) + 1), list(conds))
    ax.set_ylabel("completion time [s] (grasped targets)")
    ax.set_title("Completion times")
    fig.tight_layout()
    save_figure(fig, out / "completion_times.png", dpi=120)
    plt.close(fig)
    names.append("completion_times.png")

    fig, axes = plt.subplots(1, len(conds), figsize=(3.2 * len(conds), 3.4), squeeze=False)
    for ax, n in zip(axes[0], conds, strict=True):
        for t in tasks:
            if f"{t['decoder']}/{t['session']}" != n:
                continue
            d = np.asarray(t["direction"])
            tt = t["completion_s"] if t["success"] else t["duration_s"]
            ax.plot([0, d[0] * tt], [0, d[1] * tt], color="C0" if t["success"] else "C3", lw=1)
        ax.set_aspect("equal")
        ax.set_title(n, fontsize=9)
        ax.set_xlabel("x * time [s]")
    axes[0][0].set_ylabel("y * time [s]")
    fig.suptitle("Direction dependence (seed Fig. 10; red = not grasped in time)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out / "direction_dependence.png", dpi=120)
    plt.close(fig)
    names.append("direction_dependence.png")

    fig, axes = plt.subplots(1, len(conds), figsize=(3.2 * len(conds), 3.4), squeeze=False)
    for ax, n in zip(axes[0], conds, strict=True):
        shown = [t for t in tasks if f"{t['decoder']}/{t['session']}" == n][:3]
        for i, t in enumerate(shown):
            tr_ = np.asarray(t["trajectory"])
            ax.plot(tr_[:, 1], tr_[:, 2], color=f"C{i}", lw=0.8)
            ax.plot(*t["target"][:2], "o", color=f"C{i}", ms=6, mfc="none")
        ax.plot(CENTRE[0], CENTRE[1], "k+")
        ax.set_aspect("equal")
        ax.set_title(n, fontsize=9)
        ax.set_xlabel("x [m]")
    axes[0][0].set_ylabel("y [m]")
    fig.suptitle("Top view of the first three tasks (seed Fig. 11)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out / "trajectories.png", dpi=120)
    plt.close(fig)
    names.append("trajectories.png")

    # Training data: raw, features and the decoders' outputs on it (seed Fig. 2).
    t_end = int(30 * FS_EMG)
    tt = np.arange(t_end) / FS_EMG
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    axes[0].plot(tt, tr["rec"]["raw"][:t_end, :3] * 1e3, lw=0.3)
    axes[0].set_ylabel("raw [uV]\n(3 channels)")
    axes[1].plot(tt, tr["X"][:t_end], lw=0.8)
    axes[1].set_ylabel("features")
    yhat = {n: d.predict(tr["X"][:t_end:10]) for n, d in tr["decoders"].items()}
    for j, c in enumerate("xyz"):
        axes[2].plot(tt, tr["Y"][:t_end, j], color=f"C{j}", lw=1.2, label=f"v{c} cued")
        if "nn" in yhat:
            axes[2].plot(tt[::10], yhat["nn"][:, j], color=f"C{j}", lw=0.6, ls="--")
    axes[2].set_ylabel("velocity [m/s]\n(-- nn)")
    axes[2].legend(fontsize=7, ncol=3)
    axes[3].plot(tt, tr["Y"][:t_end, 3], "k", lw=1.2, label="cued")
    for n, y in yhat.items():
        axes[3].plot(tt[::10], y[:, 3], lw=0.7, label=n)
    axes[3].set_ylabel("grasp")
    axes[3].set_xlabel("training time [s]")
    axes[3].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out / "training.png", dpi=110)
    plt.close(fig)
    names.append("training.png")
    return names


def format_table(results: dict) -> str:
    """The per-condition numbers as printed at the end of a run."""
    lines = [
        f"{'condition':<16} {'grasped':>9} {'<=50s':>6} {'median s':>9} {'false/task':>10} "
        f"{'R2 off':>7} {'grasp acc':>9}"
    ]
    for n, c in results["conditions"].items():
        off = c.get("offline") or {}
        med = c["completion_s_median"]
        lines.append(
            f"{n:<16} {c['successes']:>4}/{c['tasks']:<4} {c['success_within_50s']:>6.2f} "
            f"{(med if med is not None else float('nan')):>9.1f} "
            f"{c['false_grasps_per_task']:>10.2f} {off.get('r2_velocity_mean', float('nan')):>7.2f}"
            f" {off.get('grasp_accuracy', float('nan')):>9.2f}"
        )
    for name, t in results.get("paired_time_tests", {}).items():
        lo, hi = t["diff_ci95"]
        lines.append(
            f"time {name}: {t['mean_diff_s']:+.1f} s [{lo:+.1f}, {hi:+.1f}], "
            f"Wilcoxon p = {t['wilcoxon_p']:.3g} (n = {t['n']})"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    """Command line: ``python -m experiments.emg_reach [--quick] [--out DIR] ...``."""
    ap = argparse.ArgumentParser(
        prog="python -m experiments.emg_reach",
        description="Seed 003 simulated: train an sEMG velocity + grasp decoder (2x10 tanh "
        "network by Levenberg-Marquardt, ridge baseline) on a simulated impaired user's cued "
        "imitation, then reach 0.30 m targets with the Panda in MuJoCo, with nominal and "
        "drifted electrodes; write results.json, CSV tables and figures.",
    )
    ap.add_argument("--out", default="results/emg_reach", help="output folder")
    ap.add_argument("--seed", type=int, default=3, help="random seed (default 3)")
    ap.add_argument("--trials", type=int, default=None, help="targets per condition (30)")
    ap.add_argument(
        "--jobs", type=int, default=1, help="worker processes (default 1; 0: one per CPU core)"
    )
    ap.add_argument("--quick", action="store_true", help="smoke-size run (2 targets, 30 s each)")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    args = ap.parse_args(argv)
    if args.trials is not None and args.trials < 1:
        ap.error(f"--trials must be >= 1, got {args.trials}")
    kw = {"seed": args.seed, "jobs": args.jobs, "figures": not args.no_figures}
    if args.trials is not None:
        kw["targets"] = args.trials
    cfg = quick_config(**kw) if args.quick else ReachConfig(**kw)
    results = run_study(cfg, args.out)
    print(format_table(results))
    print(f"wrote {Path(args.out) / 'results.json'} ({results['timings']['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
