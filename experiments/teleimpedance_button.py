"""Tele-impedance button press from muscle-activation states (seed 000, section IV-C, Fig. 10).

``python -m experiments.teleimpedance_button [--quick] [--out DIR] [--seed N] [--trials N]
[--jobs N] [--no-figures]``

The robot's end-effector moves down at 5 cm/s on a pre-programmed vertical path from 20 cm
above an emergency-stop button that needs 40 N; the operator, synchronised with the motion,
makes a fist at contact. The operator's 8-channel sEMG (200 Hz) comes from (i) real Myo
recordings spliced into the operator's timeline or (ii) the synthesiser. Its amplitude gives
static/temporal activation states; four conditions set the robot's Cartesian z stiffness:

- ``low``: constant low stiffness (no EMG);
- ``high``: constant high stiffness (no EMG);
- ``fsm``: the states drive :class:`hsmmgmr.emg.states.TeleImpedanceFSM`
  (low -> increasing -> high -> decreasing, isolated wrong states filtered);
- ``raw``: the normalised envelope mapped proportionally to stiffness, no FSM.

The Cartesian stiffness is mapped to joint stiffness with the Jacobian at the measured posture
(eq. 23, ``hsmmgmr.emg.stiffness.robot_joint_stiffness``, plus the rotational rows), clamped,
into the eq. 22 controller. Every modelling choice and its reason: ``docs/teleimpedance.md``.
Outputs in ``--out``: ``results.json``, ``table_conditions.csv``, ``table_trials.csv`` and
figures.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from experiments.common import mean_interval, wilson_interval
from hsmmgmr._atomic import atomic_write, save_figure
from hsmmgmr.emg.filters import Envelope, envelope
from hsmmgmr.emg.myo import MYO_CHANNELS, MYO_FS, label_periods, load_myo_readings
from hsmmgmr.emg.states import (
    TeleImpedanceFSM,
    activation_states,
    window_slope,
)
from hsmmgmr.emg.stiffness import PRESETS, StiffnessLimits, clamp_stiffness, robot_joint_stiffness
from hsmmgmr.emg.synth import synthesize_emg
from hsmmgmr.robots.controller import LIBFRANKA_K_GAINS

# ------------------------------------------------------------------------------ constants
#: Real Myo recordings (MIT), read in place; fist = the seed's tight grasp.
MYO_DIR = (
    Path(__file__).resolve().parents[1]
    / ".."
    / "shared"
    / "data"
    / "emg"
    / "myo_readings_dataset"
    / "_readings_right_hand"
)
MYO_SESSIONS = ("12345-1", "21547-1")
FIST = 7
EMG_FS = MYO_FS  # the operator's EMG runs at the Myo's rate for both sources
SOURCES = ("myo", "synth")
CONDITIONS = ("low", "high", "fsm", "raw")
DESCRIPTIONS = {
    "low": "constant low Cartesian stiffness (150 N/m), no EMG",
    "high": "constant high z stiffness (3000 N/m), no EMG",
    "fsm": "static/temporal states -> TeleImpedanceFSM -> z stiffness (seed 000)",
    "raw": "normalised EMG amplitude -> z stiffness proportionally, no FSM",
}

#: Seed 000: 5 cm/s downwards, start about 20 cm above the button.
SPEED = 0.05
HEIGHT = 0.20
#: libfranka examples/cartesian_impedance_control.cpp: translational 150 N/m, rotational
#: 10 Nm/rad (its compliant example); examples_common.cpp setDefaultBehavior: Cartesian
#: impedance 3000 N/m translational (the stiff internal default).
K_LOW = 150.0
K_ROT = 10.0
K_HIGH = 3000.0
#: Joint clamp: the paper's K_min (button preset) and libfranka's joint-impedance gains.
LIMITS = StiffnessLimits(k_min=PRESETS["button"].k_min, k_max=LIBFRANKA_K_GAINS)
#: The pre-programmed path presses this far below the contact point, as a multiple of the
#: button's force at the high stiffness: depth = PRESS_MARGIN * F_trigger / K_HIGH.
PRESS_MARGIN = 1.5
#: IDEC AB6E emergency stop (datasheet): push-to-lock operating force 10.5 N, minimum force
#: for the direct opening action 40 N, operator stroke 4.5 mm, button 30/40 mm, 13/16 g.
ESTOP = {
    "spring_preload": 10.5,
    "trigger_force": 40.0,
    "trigger_depth": 0.0040,
    "travel": 0.0045,
    "cap_radius": 0.020,
    "cap_mass": 0.016,
    "cap_protrusion": 0.010,
    "trigger_force_source": "IDEC AB6E emergency stop switch datasheet: operating force push "
    "to lock 10.5 N, minimum force for direct opening action 40 N, operator stroke 4.5 mm, "
    "40 mm button 16 g",
}
#: Operator timeline: stiffening at the nominal contact time, shifted by the scenario.
SCENARIOS = ("on_time", "early", "late", "burst")
SCENARIO_SHIFT = {"on_time": 0.0, "early": -0.5, "late": 0.5, "burst": 0.0}
ONSET_JITTER_S = 0.1
HOLD_S = (1.5, 2.5)
BURST_START_S = (1.0, 2.5)
BURST_S = (0.05, 0.30)
LEVEL = (0.6, 1.0)  # synthetic grip relative to MVC; calibration at the seed's 80 % MVC
CAL_LEVEL = 0.8
DURATION = 8.0
#: Activation states and FSM: the values of docs/stiffness.md's real-Myo check.
DELTA_ACT = 0.3
DELTA_SLOPE_MIN = 1.0
SLOPE_HALF_WINDOW = 20
FSM_RAMP_S = 0.3
FSM_CONFIRM = 20
ENVELOPE_KIND = "rectify_lowpass"
#: The envelope's DC-removal high-pass needs fs > 2 * 20 Hz.
HIGHPASS_HZ = 20.0
#: Schmitt thresholds on the normalised stiffness command for counting changes.
SCHMITT = (0.4, 0.6)
FREE_FORCE_N = 0.5


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------ robot side
@lru_cache(maxsize=1)
def _panda():
    from hsmmgmr.robots.panda import Panda

    return Panda()


def estop_task(button_xy: tuple[float, float] = (0.0, 0.0)):
    """The stiff button scene's task: ``ButtonTask`` with the e-stop's parameters
    (:data:`ESTOP`), the arm 20 cm above it, shifted by ``button_xy`` (m) in x, y."""
    from hsmmgmr.robots.scenes import ButtonTask

    base = ButtonTask()
    x, y, z = base.button_pos
    return ButtonTask(
        button_pos=(x + button_xy[0], y + button_xy[1], z),
        q_start=tuple(_path()[1][0]),
        duration=DURATION,
        **ESTOP,
    )


@lru_cache(maxsize=1)
def _path():
    """Knot times (s), joint knots (K, 7), contact time: IK of the vertical path at 5 mm steps
    from 20 cm above the contact point to the contact point, hand pointing down."""
    from hsmmgmr.robots.panda import TIP_RADIUS
    from hsmmgmr.robots.scenes import ButtonTask

    panda = _panda()
    x, y, z = ButtonTask().button_pos
    zc = z + TIP_RADIUS
    z_knots = np.linspace(zc + HEIGHT, zc, int(round(HEIGHT / 0.005)) + 1)
    R = np.diag([1.0, -1.0, -1.0])
    q0 = panda.ik([x, y, z_knots[0]], ButtonTask().q_start, R, posture_gain=0.1)
    Q = panda.ik_path([[x, y, zz] for zz in z_knots], q0, R)
    tk = (z_knots[0] - z_knots) / SPEED
    return tk, Q, float(tk[-1])


def press_depth() -> float:
    """Depth of the path's end below the contact point, m (:data:`PRESS_MARGIN`)."""
    return PRESS_MARGIN * ESTOP["trigger_force"] / K_HIGH


def joint_stiffness(jacobian: np.ndarray, k_z: float) -> np.ndarray:
    """Joint stiffness (7,) Nm/rad of the Cartesian stiffness ``diag(K_LOW, K_LOW, k_z)`` N/m
    and ``K_ROT`` Nm/rad: ``diag(J_v^T K_v J_v) + diag(J_w^T K_w J_w)`` (eq. 23 with the
    rotational rows), clamped to :data:`LIMITS`."""
    k = robot_joint_stiffness(np.diag([K_LOW, K_LOW, float(k_z)]), jacobian)
    jw = jacobian[3:]
    k = k + K_ROT * np.einsum("ai,ai->i", jw, jw)
    return clamp_stiffness(k, LIMITS)


class TeleImpedancePolicy:
    """Pre-programmed path plus a z-stiffness timeline (zero-order hold at the EMG rate).

    Above the contact point ``q_cmd`` follows the IK path. Below it the Cartesian reference
    keeps going down at 5 cm/s to :func:`press_depth`; the reference offset is mapped to the
    joint command through the current joint stiffness, ``q_cmd = q_c + K_j^-1 J^T f`` with
    ``f = (0, 0, -k_z (z_c - z_ref))``, so the commanded static force is vertical (as a
    Cartesian spring would give) and the joint clamp does not tilt it.

    Parameters
    ----------
    k_z : ndarray, shape (N,)
        z stiffness command, N/m, sample ``i`` valid on ``[i / fs, (i + 1) / fs)``.
    fs : float
        Rate of ``k_z``, Hz.
    """

    def __init__(self, k_z: np.ndarray, fs: float) -> None:
        self.k_z = np.asarray(k_z, dtype=np.float64)
        self.fs = float(fs)
        self.tk, self.Q, self.t_c = _path()
        self.q_c = self.Q[-1]
        self.t_end = self.t_c + press_depth() / SPEED
        self.panda = _panda()
        self.zero = np.zeros(7)

    def __call__(self, q, dq, t):
        i = min(int(t * self.fs + 1e-9), self.k_z.size - 1)
        kz = float(self.k_z[i])
        J = self.panda.jacobian(q)
        k = joint_stiffness(J, kz)
        if t < self.t_c:
            j = int(np.searchsorted(self.tk, t, side="right")) - 1
            a = (t - self.tk[j]) / (self.tk[j + 1] - self.tk[j])
            dq_c = (self.Q[j + 1] - self.Q[j]) / (self.tk[j + 1] - self.tk[j])
            return self.Q[j] + a * (self.Q[j + 1] - self.Q[j]), dq_c, k
        depth = SPEED * (min(t, self.t_end) - self.t_c)
        jv = J[:3].T[:, 2]  # joint torques per newton of vertical force
        q_cmd = self.q_c - jv * (kz * depth) / k
        dq_cmd = -jv * (kz * SPEED) / k if t < self.t_end else self.zero
        return q_cmd, dq_cmd, k


# ------------------------------------------------------------------------------ EMG side
def check_emg(emg: np.ndarray, fs: float, n_channels: int = MYO_CHANNELS) -> np.ndarray:
    """Validate an operator EMG stream: shape (T, n_channels), finite, and a rate the filters
    can use (the envelope's 20 Hz DC-removal high-pass needs fs > 40 Hz).

    Raises
    ------
    ValueError
        Naming the channel count or the sampling rate and what is needed.
    """
    x = np.asarray(emg, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != n_channels:
        raise ValueError(
            f"operator EMG must have shape (T, {n_channels}) ({n_channels} Myo channels), got "
            f"{x.shape}"
        )
    f = float(fs)
    if not np.isfinite(f) or f <= 2.0 * HIGHPASS_HZ:
        raise ValueError(
            f"EMG sampling rate fs = {fs!r} Hz is below the filters' need: the {HIGHPASS_HZ:g} Hz "
            f"DC-removal high-pass of the envelope needs fs > {2 * HIGHPASS_HZ:g} Hz"
        )
    if not np.all(np.isfinite(x)):
        row, col = (int(v) for v in np.argwhere(~np.isfinite(x))[0])
        raise ValueError(f"operator EMG has a non-finite value at row {row}, column {col}")
    return x


def amplitude(emg: np.ndarray, fs: float) -> np.ndarray:
    """Seed 000's amplitude ``a(t) = ||envelope(t)||_2`` over the channels, causal (T,)."""
    x = check_emg(emg, fs)
    return np.linalg.norm(Envelope(ENVELOPE_KIND, fs).process(x), axis=1)


@dataclass(frozen=True)
class OperatorCalibration:
    """Per-operator levels: ``lo``/``hi`` amplitude at rest / in the calibration grip, and the
    slope threshold ``delta`` (1/s) of the temporal state."""

    lo: float
    hi: float
    delta: float


def calibrate(a_rest: np.ndarray, a_grip: np.ndarray, fs: float) -> OperatorCalibration:
    """Levels from a rest and a steady-grip amplitude recording (settled parts only).

    ``lo``, ``hi``: medians. ``delta``: the 99th percentile of ``|slope|`` of the normalised
    amplitude over both recordings (a steady state should read "stable" 99 % of the time), at
    least :data:`DELTA_SLOPE_MIN`: the seed picks its thresholds per subject.
    """
    lo, hi = float(np.median(a_rest)), float(np.median(a_grip))
    if not hi > lo:
        raise ValueError(f"grip amplitude {hi} is not above the rest amplitude {lo}")
    s = [
        window_slope((a - lo) / (hi - lo), SLOPE_HALF_WINDOW, fs, causal=True)[
            2 * SLOPE_HALF_WINDOW :
        ]
        for a in (a_rest, a_grip)
    ]
    delta = max(DELTA_SLOPE_MIN, float(np.quantile(np.abs(np.concatenate(s)), 0.99)))
    return OperatorCalibration(lo=lo, hi=hi, delta=delta)


def stiffness_commands(a: np.ndarray, fs: float, cal: OperatorCalibration) -> dict:
    """z-stiffness commands (N/m) of the ``fsm`` and ``raw`` conditions from an amplitude.

    Returns a dict with ``fsm``, ``raw`` (T,), ``activated``, ``temporal``, ``fsm_state`` and
    the normalised amplitude ``n``.
    """
    act, temp, n = activation_states(
        a,
        fs,
        DELTA_ACT,
        cal.delta,
        -cal.delta,
        d=SLOPE_HALF_WINDOW,
        causal=True,
        lo=cal.lo,
        hi=cal.hi,
    )
    fsm = TeleImpedanceFSM(
        fs=fs, k_low=K_LOW, k_high=K_HIGH, ramp_time=FSM_RAMP_S, n_confirm=FSM_CONFIRM
    )
    k_fsm, st = fsm.run(act, temp)
    k_raw = K_LOW + (K_HIGH - K_LOW) * np.clip(n, 0.0, 1.0)
    return {"fsm": k_fsm, "raw": k_raw, "activated": act, "temporal": temp, "fsm_state": st, "n": n}


@dataclass(frozen=True)
class OperatorPlan:
    """What the operator does in one trial (times in s from the start)."""

    scenario: str
    t_on: float  # half-rise time of the stiffening
    hold: float
    level: float
    burst: tuple[float, float] | None  # (start, duration)
    burst_level: float

    @property
    def t_off(self) -> float:
        return self.t_on + self.hold


def operator_plan(trial: int, seed: int) -> OperatorPlan:
    """Trial ``trial``'s plan: scenario cycled over :data:`SCENARIOS`, jitter seeded."""
    rng = np.random.default_rng([seed, 31337, trial])
    sc = SCENARIOS[trial % len(SCENARIOS)]
    t_on = _path()[2] + SCENARIO_SHIFT[sc] + rng.uniform(-ONSET_JITTER_S, ONSET_JITTER_S)
    hold = rng.uniform(*HOLD_S)
    level = rng.uniform(*LEVEL)
    b0, bd, bl = rng.uniform(*BURST_START_S), rng.uniform(*BURST_S), rng.uniform(*LEVEL)
    return OperatorPlan(
        sc, float(t_on), float(hold), float(level), (b0, bd) if sc == "burst" else None, float(bl)
    )


def _raised_cosine_step(t: np.ndarray, t_half: float, rise: float) -> np.ndarray:
    """0 -> 1 step whose half point is at ``t_half``, rising over ``rise`` seconds."""
    u = np.clip((t - (t_half - rise / 2)) / rise, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * u)


def synth_activation(plan: OperatorPlan, fs: float, n: int) -> np.ndarray:
    """Operator activation (n,) in [0, 1]: 0.2 s rises/falls (about a voluntary grip's),
    hold at ``plan.level``, and the burst (same shape, shorter)."""
    t = np.arange(n) / fs
    a = plan.level * (
        _raised_cosine_step(t, plan.t_on, 0.2) - _raised_cosine_step(t, plan.t_off, 0.2)
    )
    if plan.burst is not None:
        b0, bd = plan.burst
        rise = min(0.1, bd / 2)
        a = a + plan.burst_level * (
            _raised_cosine_step(t, b0 + rise / 2, rise)
            - _raised_cosine_step(t, b0 + bd - rise / 2, rise)
        )
    return np.clip(a, 0.0, 1.0)


class SynthOperator:
    """Synthetic Myo: 8 channels with fixed per-channel gains, int8 counts at 200 Hz."""

    NOISE_MV = 0.1  # 4 counts RMS at rest: the real recordings' rest level, in order

    def __init__(self, seed: int) -> None:
        self.gains = np.random.default_rng([seed, 8]).uniform(0.4, 1.0, MYO_CHANNELS)
        self.seed = seed
        n = int(5 * EMG_FS)
        rest = self.emg(np.zeros(n), [seed, 9, 0])
        grip = self.emg(np.full(n, CAL_LEVEL), [seed, 9, 1])
        settle = int(EMG_FS)
        self.calibration = calibrate(
            amplitude(rest, EMG_FS)[settle:], amplitude(grip, EMG_FS)[settle:], EMG_FS
        )

    def emg(self, activation: np.ndarray, seed) -> np.ndarray:
        act = activation[:, None] * self.gains[None, :]
        return synthesize_emg(
            act,
            EMG_FS,
            seed=np.random.default_rng(seed),
            noise_floor_mv=self.NOISE_MV,
            quantization="myo_int8",
        )

    def timeline(self, plan: OperatorPlan, trial: int) -> tuple[np.ndarray, dict]:
        n = int(round(DURATION * EMG_FS))
        return self.emg(synth_activation(plan, EMG_FS, n), [self.seed, 10, trial]), {}


@dataclass
class _Session:
    name: str
    rest: list[np.ndarray]  # settled rest pieces (each (m, 8))
    grips: list[tuple[np.ndarray, int]]  # (fist period samples, onset index within it)
    calibration: OperatorCalibration = field(default=None)


class MyoOperator:
    """Real Myo recordings (fist file ``7.txt`` and rest file ``0.txt``) spliced into a timeline.

    Per session: ``0.txt`` from 1 s to 11 s and the first fist period are the calibration and
    are never used in trials. Rest pieces: ``0.txt`` after 11 s. Fist pieces: the other fist
    periods, each with its EMG onset (the zero-phase amplitude's first crossing of the middle
    between the session's rest and grip levels), spliced from 0.1 s before the onset so that
    the recorded rise is kept. All at the recorded 200 Hz.
    """

    def __init__(self, data_dir: Path = MYO_DIR, sessions=MYO_SESSIONS) -> None:
        self.sessions = []
        for s in sessions:
            fist = load_myo_readings(Path(data_dir) / s / f"{FIST}.txt")
            rest0 = load_myo_readings(Path(data_dir) / s / "0.txt")
            if fist.fs != EMG_FS:
                raise ValueError(f"{fist.path}: fs {fist.fs} Hz, the study runs at {EMG_FS} Hz")
            periods = label_periods(fist.labels)
            fists = [(a, b) for a, b, lab in periods if lab == FIST and b - a >= 4 * fist.fs]
            a_off = np.linalg.norm(envelope(fist.emg, fist.fs, ENVELOPE_KIND, causal=False), axis=1)
            a_cau = np.linalg.norm(envelope(fist.emg, fist.fs, ENVELOPE_KIND, causal=True), axis=1)
            a_rest = np.linalg.norm(envelope(rest0.emg, rest0.fs, ENVELOPE_KIND), axis=1)
            # calibration: 0.txt from 1 s (filter settled) to 11 s, and the first fist
            # period's hold (from 1 s after its cue); neither is used in trials
            settle, cal_end = int(fist.fs), int(11 * fist.fs)
            f0a, f0b = fists[0]
            cal = calibrate(a_rest[settle:cal_end], a_cau[f0a + settle : f0b], fist.fs)
            mid = cal.lo + 0.5 * (cal.hi - cal.lo)
            grips = []
            for a, b in fists[1:]:
                above = np.flatnonzero(a_off[a:b] > mid)
                if above.size:
                    grips.append((fist.emg[a:b], int(above[0])))
            # rest: the rest recording only. Between fists the subject of session 12345-1
            # stays at about 3x the rest file's amplitude (not relaxed), which is not the
            # relaxed free motion of the seed's demonstration.
            rest_pieces = [rest0.emg[cal_end:]]
            self.sessions.append(_Session(s, rest_pieces, grips, cal))

    @staticmethod
    def _rest(sess: _Session, n: int, rng: np.random.Generator) -> np.ndarray:
        out, have = [], 0
        while have < n:
            piece = sess.rest[int(rng.integers(len(sess.rest)))]
            m = min(n - have, piece.shape[0])
            a = int(rng.integers(0, piece.shape[0] - m + 1))
            out.append(piece[a : a + m])
            have += m
        return np.concatenate(out)

    def timeline(self, plan: OperatorPlan, trial: int, seed: int) -> tuple[np.ndarray, dict]:
        rng = np.random.default_rng([seed, 11, trial])
        sess = self.sessions[trial % len(self.sessions)]
        fs = EMG_FS
        n = int(round(DURATION * fs))
        x = self._rest(sess, n, rng)
        g = int(rng.integers(len(sess.grips)))
        grip, onset = sess.grips[g]
        lead = min(int(0.1 * fs), onset)  # keep the recorded rise: from 0.1 s before onset
        i_on = int(round(plan.t_on * fs))
        m = min(int(round(plan.hold * fs)) + lead, grip.shape[0] - (onset - lead), n - i_on + lead)
        x[i_on - lead : i_on - lead + m] = grip[onset - lead : onset - lead + m]
        info = {"session": sess.name, "grip_period": g}
        if plan.burst is not None:
            b0, bd = plan.burst
            gb, ob = sess.grips[int(rng.integers(len(sess.grips)))]
            nb = max(1, int(round(bd * fs)))
            src = ob + int(0.5 * fs) + int(rng.integers(0, int(1.0 * fs)))
            i0 = int(round(b0 * fs))
            x[i0 : i0 + nb] = gb[src : src + nb]
        return x, info

    def calibration_of(self, trial: int) -> OperatorCalibration:
        return self.sessions[trial % len(self.sessions)].calibration


# ------------------------------------------------------------------------------ metrics
def schmitt_rises(u: np.ndarray, lo: float = SCHMITT[0], hi: float = SCHMITT[1]) -> np.ndarray:
    """Indices where ``u`` rises above ``hi`` after having been below ``lo`` (starts low)."""
    u = np.asarray(u, dtype=np.float64)
    out, high = [], False
    for i, v in enumerate(u):
        if not high and v > hi:
            high = True
            out.append(i)
        elif high and v < lo:
            high = False
    return np.asarray(out, dtype=np.int64)


def spurious_changes(t: np.ndarray, k_z: np.ndarray, t_on: float, t_off: float) -> int:
    """Stiffness rises (Schmitt, normalised command) other than the one the operator meant:
    rises outside ``[t_on - 0.25, t_off + 1]`` s plus any beyond the first inside it."""
    u = (np.asarray(k_z) - K_LOW) / (K_HIGH - K_LOW)
    tr = np.asarray(t)[schmitt_rises(u)]
    inside = (tr >= t_on - 0.25) & (tr <= t_off + 1.0)
    return int(np.sum(~inside) + max(0, int(np.sum(inside)) - 1))


def reaction_delay(t: np.ndarray, k_z: np.ndarray, t_on: float) -> float | None:
    """Time from the operator's stiffening ``t_on`` to the command's first crossing of the
    middle of [K_LOW, K_HIGH] at or after it, s (0 if already above; None if never)."""
    t = np.asarray(t)
    mid = 0.5 * (K_LOW + K_HIGH)
    sel = t >= t_on
    if not sel.any():
        return None
    idx = np.flatnonzero(sel & (np.asarray(k_z) >= mid))
    return None if idx.size == 0 else float(max(0.0, t[idx[0]] - t_on))


def trial_metrics(log, k_z: np.ndarray, plan: OperatorPlan, uses_emg: bool) -> dict:
    """Per-trial statistics of one rollout (see docs/teleimpedance.md)."""
    t_emg = np.arange(k_z.size) / EMG_FS
    contact = np.flatnonzero(log.force_norm > FREE_FORCE_N)
    t_contact = float(log.time[contact[0]]) if contact.size else None
    free_e = t_emg < (t_contact if t_contact is not None else DURATION)
    free_l = log.time < (t_contact if t_contact is not None else DURATION)
    st = {
        "success": bool(log.success),
        "trigger_time_s": log.events.get("trigger_time"),
        "peak_force_n": float(log.force_norm.max()),
        "max_depth_mm": 1e3 * float(log.events.get("max_depth", 0.0)),
        "contact_time_s": t_contact,
        "free_motion_kz_n_per_m": float(np.mean(k_z[free_e])),
        "free_motion_joint_k_nm_per_rad": float(np.mean(log.k[free_l])),
        "reaction_delay_s": reaction_delay(t_emg, k_z, plan.t_on) if uses_emg else None,
        "spurious_changes": spurious_changes(t_emg, k_z, plan.t_on, plan.t_off) if uses_emg else 0,
        "diverged": bool(log.events.get("diverged", False)),
        "scenario": plan.scenario,
        "t_on_s": plan.t_on,
        "hold_s": plan.hold,
        "burst_s": None if plan.burst is None else list(plan.burst),
    }
    if plan.burst is not None and uses_emg:
        b0, bd = plan.burst
        rises = t_emg[schmitt_rises((k_z - K_LOW) / (K_HIGH - K_LOW))]
        st["burst_followed"] = bool(np.any((rises >= b0) & (rises <= b0 + bd + 0.5)))
    return st


# ------------------------------------------------------------------------------ study
@dataclass
class Config:
    trials: int = 24
    seed: int = 0
    jobs: int = 1  # worker processes; 0: one per CPU core
    quick: bool = False
    figures: bool = True
    out: Path = Path("results/teleimpedance")


_OPS: dict = {}


def _operators(seed: int) -> dict:
    if seed not in _OPS:
        _OPS[seed] = {"synth": SynthOperator(seed), "myo": MyoOperator()}
    return _OPS[seed]


def operator_commands(source: str, trial: int, seed: int) -> dict:
    """Operator EMG of one trial and its stiffness commands (see :func:`stiffness_commands`)."""
    ops = _operators(seed)
    plan = operator_plan(trial, seed)
    if source == "synth":
        emg, info = ops["synth"].timeline(plan, trial)
        cal = ops["synth"].calibration
    elif source == "myo":
        emg, info = ops["myo"].timeline(plan, trial, seed)
        cal = ops["myo"].calibration_of(trial)
    else:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    a = amplitude(emg, EMG_FS)
    out = stiffness_commands(a, EMG_FS, cal)
    out.update(emg=emg, a=a, plan=plan, info=info, calibration=cal)
    return out


def _button_shift(trial: int, seed: int) -> tuple[float, float]:
    """The button's unknown offset from the programmed path, uniform +/- 5 mm in x and y."""
    d = np.random.default_rng([seed, 7919, trial]).uniform(-0.005, 0.005, 2)
    return float(d[0]), float(d[1])


def run_job(job: dict) -> dict:
    """One rollout: ``job = {"condition", "source" (None for constant), "trial", "seed"}``."""
    from hsmmgmr.robots.rollout import rollout
    from hsmmgmr.robots.scenes import make_scene

    cond, source, trial, seed = job["condition"], job["source"], job["trial"], job["seed"]
    n = int(round(DURATION * EMG_FS))
    plan = operator_plan(trial, seed)
    info: dict = {}
    if cond == "low":
        k_z = np.full(n, K_LOW)
    elif cond == "high":
        k_z = np.full(n, K_HIGH)
    else:
        cmds = operator_commands(source, trial, seed)
        k_z = cmds[cond]
        info = cmds["info"]
    task = estop_task(_button_shift(trial, seed))
    log = rollout(
        task,
        TeleImpedancePolicy(k_z, EMG_FS),
        duration=DURATION,
        policy_dt=1.0 / EMG_FS,
        scene=make_scene(task),
    )
    st = trial_metrics(log, k_z, plan, uses_emg=cond in ("fsm", "raw"))
    st.update(condition=cond, source=source or "none", trial=trial, **info)
    keep = None
    if job.get("keep"):
        keep = {
            "time": log.time,
            "ee_z": log.ee_pos[:, 2],
            "force": log.force_norm,
            "k_z": k_z,
            "depth_mm": 1e3 * (task.button_pos[2] - log.object_pos[:, 2]),
        }
    return {"stats": st, "keep": keep}


def _n_jobs(jobs: int) -> int:
    return int(jobs) if jobs and jobs > 0 else max(1, os.cpu_count() or 1)


def build_jobs(cfg: Config) -> list[dict]:
    jobs = []
    for i in range(cfg.trials):
        for c in CONDITIONS:
            for s in (None,) if c in ("low", "high") else SOURCES:
                keep = i == 3 or (i == 0 and c in ("low", "high"))
                jobs.append(
                    {"condition": c, "source": s, "trial": i, "seed": cfg.seed, "keep": keep}
                )
    return jobs


def _summary(trials: list[dict]) -> dict:
    n = len(trials)
    s = sum(t["success"] for t in trials)
    out = {
        "trials": n,
        "successes": int(s),
        "success_rate": s / n,
        "success_ci95": list(wilson_interval(int(s), n)),
    }
    for key in (
        "peak_force_n",
        "free_motion_kz_n_per_m",
        "free_motion_joint_k_nm_per_rad",
        "reaction_delay_s",
        "spurious_changes",
    ):
        v = [t[key] for t in trials if t.get(key) is not None]
        if v:
            m, lo, hi = mean_interval(v)
            out[key] = {"mean": m, "ci95": [lo, hi], "n": len(v)}
        else:
            out[key] = None
    out["never_stiffened"] = int(
        sum(1 for t in trials if t["condition"] in ("fsm", "raw") and t["reaction_delay_s"] is None)
    )
    bursts = [t["burst_followed"] for t in trials if "burst_followed" in t]
    out["bursts_followed"] = f"{sum(bursts)}/{len(bursts)}" if bursts else None
    return out


def run_study(cfg: Config) -> dict:
    """Run every condition and source; write results.json, CSV tables and figures."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs = build_jobs(cfg)
    n_jobs = _n_jobs(cfg.jobs)
    _log(f"[teleimpedance] {len(jobs)} rollouts on {n_jobs} process(es)")
    if n_jobs <= 1:
        res = [run_job(j) for j in jobs]
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(n_jobs, mp_context=mp.get_context("spawn")) as ex:
            res = list(ex.map(run_job, jobs, chunksize=4))
    t_roll = time.perf_counter() - t0
    trials = [r["stats"] for r in res]
    groups: dict[str, list] = {}
    for t in trials:
        key = t["condition"] if t["source"] == "none" else f"{t['condition']}/{t['source']}"
        groups.setdefault(key, []).append(t)
    conditions = {}
    for key, ts in groups.items():
        c = ts[0]["condition"]
        entry = {"condition": c, "source": ts[0]["source"], "description": DESCRIPTIONS[c]}
        entry.update(_summary(ts))
        entry["per_scenario"] = {
            sc: _summary([t for t in ts if t["scenario"] == sc])
            for sc in SCENARIOS
            if any(t["scenario"] == sc for t in ts)
        }
        conditions[key] = entry
    tk, Q, t_c = _path()
    task = estop_task()
    results = {
        "study": "teleimpedance_button (seed 000, section IV-C, Fig. 10)",
        "settings": {
            "trials": cfg.trials,
            "seed": cfg.seed,
            "quick": cfg.quick,
            "jobs": n_jobs,
            "duration_s": DURATION,
            "speed_m_per_s": SPEED,
            "start_height_m": HEIGHT,
            "nominal_contact_time_s": t_c,
            "press_depth_m": press_depth(),
            "k_low_n_per_m": K_LOW,
            "k_high_n_per_m": K_HIGH,
            "k_rot_nm_per_rad": K_ROT,
            "joint_k_min": LIMITS.k_min,
            "joint_k_max": LIMITS.k_max,
            "button": {**ESTOP, "spring_rate_n_per_m": task.spring_stiffness},
            "emg_fs_hz": EMG_FS,
            "envelope": ENVELOPE_KIND,
            "delta_act": DELTA_ACT,
            "slope_half_window": SLOPE_HALF_WINDOW,
            "fsm_ramp_s": FSM_RAMP_S,
            "fsm_confirm_samples": FSM_CONFIRM,
            "scenarios": SCENARIO_SHIFT,
            "onset_jitter_s": ONSET_JITTER_S,
            "hold_s": HOLD_S,
            "burst_start_s": BURST_START_S,
            "burst_s": BURST_S,
            "synth_level": LEVEL,
            "synth_calibration_level": CAL_LEVEL,
            "schmitt": SCHMITT,
            "calibration": {
                "synth": dataclasses.asdict(_operators(cfg.seed)["synth"].calibration),
                **{
                    f"myo/{s.name}": dataclasses.asdict(s.calibration)
                    for s in _operators(cfg.seed)["myo"].sessions
                },
            },
        },
        "seed_paper": {
            "fig10": "FSM low -> increasing -> high while the subject grips at contact; the "
            "button is pushed (qualitative, one demonstration, no numbers)",
        },
        "conditions": conditions,
        "per_trial": trials,
        "timings": {"rollouts_s": t_roll},
    }
    if cfg.figures:
        tic = time.perf_counter()
        try:
            results["figures"] = make_figures(out, res, results, cfg)
        except Exception as exc:  # noqa: BLE001 - a figure must not lose the numbers
            _log(f"[teleimpedance] figures failed: {exc!r}")
            results["figures_error"] = repr(exc)
        results["timings"]["figures_s"] = time.perf_counter() - tic
    results["timings"]["total_s"] = time.perf_counter() - t0
    write_results(out, results)
    return results


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def write_results(out: Path, results: dict) -> None:
    """``results.json``, ``table_conditions.csv`` (one row per condition/source) and
    ``table_trials.csv`` (one row per rollout)."""
    clean = _clean(results)
    with atomic_write(out / "results.json", "w") as fh:
        json.dump(clean, fh, indent=1, allow_nan=False)
    with atomic_write(out / "table_conditions.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        keys = (
            "peak_force_n",
            "free_motion_kz_n_per_m",
            "free_motion_joint_k_nm_per_rad",
            "reaction_delay_s",
            "spurious_changes",
        )
        w.writerow(
            [
                "condition",
                "trials",
                "success_rate",
                "success_lo",
                "success_hi",
                *[f"{k}_{s}" for k in keys for s in ("mean", "lo", "hi")],
                "never_stiffened",
                "bursts_followed",
            ]
        )
        for name, c in clean["conditions"].items():
            row = [name, c["trials"], c["success_rate"], *c["success_ci95"]]
            for k in keys:
                v = c[k]
                row += ["", "", ""] if v is None else [v["mean"], *v["ci95"]]
            w.writerow([*row, c["never_stiffened"], c["bursts_followed"] or ""])
    cols = [
        "condition",
        "source",
        "trial",
        "scenario",
        "success",
        "trigger_time_s",
        "peak_force_n",
        "max_depth_mm",
        "contact_time_s",
        "free_motion_kz_n_per_m",
        "free_motion_joint_k_nm_per_rad",
        "reaction_delay_s",
        "spurious_changes",
        "burst_followed",
        "t_on_s",
        "hold_s",
        "session",
    ]
    with atomic_write(out / "table_trials.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for t in clean["per_trial"]:
            w.writerow(t)


# ------------------------------------------------------------------------------ figures
def make_figures(out: Path, res: list, results: dict, cfg: Config) -> list[str]:
    """``fig10_timeline_<source>.png`` (EMG amplitude and states, stiffness commands, force
    and button depth of one 'burst' trial, like the seed's Fig. 10) and ``metrics.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    kept = {
        (r["stats"]["condition"], r["stats"]["source"], r["stats"]["trial"]): r["keep"]
        for r in res
        if r["keep"] is not None
    }
    colors = {"low": "C0", "high": "C3", "fsm": "C2", "raw": "C1"}
    trial = 3 if cfg.trials > 3 else 0
    for source in SOURCES:
        if ("fsm", source, trial) not in kept:
            continue
        cmds = operator_commands(source, trial, cfg.seed)
        t = np.arange(cmds["a"].size) / EMG_FS
        fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
        ax[0].plot(t, cmds["n"], "k", lw=0.8, label="normalised amplitude n")
        ax[0].axhline(DELTA_ACT, color="grey", ls=":", label="delta_act")
        ax[0].fill_between(
            t,
            0,
            1,
            where=cmds["activated"],
            color="C2",
            alpha=0.15,
            transform=ax[0].get_xaxis_transform(),
            label="activated",
        )
        ax[0].plot(
            t, 0.5 * cmds["temporal"] - 0.75, "C4", lw=0.8, label="temporal (-1/0/+1, shifted)"
        )
        plan = cmds["plan"]
        for a_ in ax:
            a_.axvline(plan.t_on, color="k", ls="--", lw=0.6)
        ax[0].set_ylabel("EMG state")
        ax[0].legend(fontsize=7, loc="upper left")
        ax[1].plot(t, cmds["fsm_state"], "C2", drawstyle="steps-post")
        ax[1].set_yticks([0, 1, 2, 3], ["low", "incr.", "high", "decr."])
        ax[1].set_ylabel("FSM")
        for c in CONDITIONS:
            key = (
                c,
                "none" if c in ("low", "high") else source,
                0 if c in ("low", "high") else trial,
            )
            if key in kept:
                k = kept[key]
                tt = np.arange(k["k_z"].size) / EMG_FS
                ax[2].plot(tt, k["k_z"], colors[c], label=c)
                ax[3].plot(k["time"], k["force"], colors[c], label=c)
        ax[2].set_ylabel("z stiffness (N/m)")
        ax[2].legend(fontsize=7)
        ax[3].axhline(ESTOP["trigger_force"], color="k", ls=":", lw=0.8, label="40 N")
        ax[3].set_ylabel("contact force (N)")
        ax[3].set_xlabel("time (s)")
        ax[3].legend(fontsize=7)
        fig.suptitle(f"trial {trial} ({plan.scenario}), operator EMG: {source}")
        fig.tight_layout()
        name = f"fig10_timeline_{source}.png"
        save_figure(fig, out / name, dpi=110)
        plt.close(fig)
        names.append(name)
    conds = results["conditions"]
    keys = list(conds)
    fig, ax = plt.subplots(1, 4, figsize=(13, 3.6))
    for j, (metric, label) in enumerate(
        (
            ("success", "success rate"),
            ("peak_force_n", "peak force (N)"),
            ("free_motion_kz_n_per_m", "free-motion k_z (N/m)"),
            ("spurious_changes", "spurious changes"),
        )
    ):
        for i, k in enumerate(keys):
            c = conds[k]
            if metric == "success":
                m, (lo, hi) = c["success_rate"], c["success_ci95"]
            elif c[metric] is None:
                continue
            else:
                m, (lo, hi) = c[metric]["mean"], c[metric]["ci95"]
            ax[j].bar(i, m, color=colors[c["condition"]], alpha=0.8)
            ax[j].errorbar(i, m, yerr=[[m - lo], [hi - m]], color="k", capsize=3)
        ax[j].set_xticks(range(len(keys)), keys, rotation=45, fontsize=7)
        ax[j].set_title(label, fontsize=9)
    fig.tight_layout()
    save_figure(fig, out / "metrics.png", dpi=110)
    plt.close(fig)
    names.append("metrics.png")
    return names


def format_table(results: dict) -> str:
    """The conditions as a printed table."""
    lines = [
        f"{'condition':<12} {'success':>16} {'peak F (N)':>18} {'free k_z (N/m)':>20} "
        f"{'delay (s)':>18} {'spurious':>16}"
    ]

    def f(v, fmt=".2f"):
        if v is None:
            return "-"
        return f"{v['mean']:{fmt}} [{v['ci95'][0]:{fmt}}, {v['ci95'][1]:{fmt}}]"

    for name, c in results["conditions"].items():
        lo, hi = c["success_ci95"]
        lines.append(
            f"{name:<12} {c['success_rate']:.2f} [{lo:.2f}, {hi:.2f}] "
            f"{f(c['peak_force_n'], '.1f'):>18} {f(c['free_motion_kz_n_per_m'], '.0f'):>20} "
            f"{f(c['reaction_delay_s']):>18} {f(c['spurious_changes']):>16}"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m experiments.teleimpedance_button",
        description="Tele-impedance button press from sEMG activation states (seed 000, "
        "section IV-C): constant low / high stiffness, the FSM and the raw envelope, with real "
        "Myo and synthetic operator EMG; writes results.json, CSV tables and figures.",
    )
    ap.add_argument("--out", default="results/teleimpedance", help="output folder")
    ap.add_argument("--seed", type=int, default=0, help="study seed (default 0)")
    ap.add_argument("--trials", type=int, default=None, help="trials per condition (default 24)")
    ap.add_argument(
        "--jobs", type=int, default=1, help="worker processes (default 1; 0: one per CPU core)"
    )
    ap.add_argument("--quick", action="store_true", help="4 trials (one per scenario)")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    args = ap.parse_args(argv)
    trials = args.trials if args.trials is not None else (4 if args.quick else 24)
    if trials < 1:
        ap.error(f"--trials must be >= 1, got {trials}")
    cfg = Config(
        trials=trials,
        seed=args.seed,
        jobs=args.jobs,
        quick=args.quick,
        figures=not args.no_figures,
        out=Path(args.out),
    )
    results = run_study(cfg)
    print(format_table(results))
    print(f"wrote {cfg.out / 'results.json'} ({results['timings']['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
