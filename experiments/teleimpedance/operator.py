"""Operator side of the tele-impedance study: what the operator does per trial (plan), the
8-channel sEMG it produces (real Myo recordings spliced into a timeline, or the synthesiser),
the amplitude and the per-operator calibration.

Units: s, Hz; the EMG in Myo counts (int8 range) or mV for the synthesiser. Reasons for every
choice: docs/teleimpedance.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from experiments.teleimpedance.robot import AFTER_RELEASE_S, HOLD_AFTER_PRESS_S, TaskParams
from hsmmgmr.emg.filters import Envelope, envelope
from hsmmgmr.emg.myo import MYO_CHANNELS, MYO_FS, label_periods, load_myo_readings
from hsmmgmr.emg.states import window_slope
from hsmmgmr.emg.synth import synthesize_emg

#: Real Myo recordings (MIT), read in place; fist = the seed's tight grasp.
MYO_DIR = (
    Path(__file__).resolve().parents[2]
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
#: Operator timeline: stiffening at the nominal contact time, shifted by the scenario.
SCENARIOS = ("on_time", "early", "late", "burst")
SCENARIO_SHIFT = {"on_time": 0.0, "early": -0.5, "late": 0.5, "burst": 0.0}
ONSET_JITTER_S = 0.1
#: A burst starts at this fraction of the contact time (always in free motion).
BURST_START_FRAC = (0.25, 0.6)
BURST_S = (0.05, 0.30)
LEVEL = (0.6, 1.0)  # synthetic grip relative to MVC; calibration at the seed's 80 % MVC
CAL_LEVEL = 0.8
#: Activation states: the values of docs/stiffness.md's real-Myo check.
DELTA_ACT = 0.3
DELTA_SLOPE_MIN = 1.0
SLOPE_HALF_WINDOW = 20
ENVELOPE_KIND = "rectify_lowpass"
#: The envelope's DC-removal high-pass needs fs > 2 * 20 Hz.
HIGHPASS_HZ = 20.0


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


def amplitude_offline(emg: np.ndarray, fs: float) -> np.ndarray:
    """The same amplitude with the zero-phase envelope (T,): the seed's labelling (III-B.2)."""
    x = check_emg(emg, fs)
    return np.linalg.norm(envelope(x, fs, ENVELOPE_KIND, causal=False), axis=1)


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


@dataclass(frozen=True)
class OperatorPlan:
    """What the operator does in one trial (times in s from the start)."""

    scenario: str
    t_on: float  # half-rise time of the stiffening
    t_off: float  # release (half-fall) time
    level: float
    burst: tuple[float, float] | None  # (start, duration)
    burst_level: float
    duration: float  # the trial's length, s (a whole number of EMG samples)

    @property
    def hold(self) -> float:
        return self.t_off - self.t_on

    @property
    def n_samples(self) -> int:
        return int(round(self.duration * EMG_FS))


def operator_plan(trial: int, seed: int, params: TaskParams) -> OperatorPlan:
    """Trial ``trial``'s plan on the task ``params``: scenario cycled over :data:`SCENARIOS`
    (onset at the contact time plus its shift and a jitter); the grip is held until
    :data:`HOLD_AFTER_PRESS_S` after the later of the onset and the end of the press; the trial
    ends :data:`AFTER_RELEASE_S` after the release."""
    rng = np.random.default_rng([seed, 31337, trial])
    sc = SCENARIOS[trial % len(SCENARIOS)]
    t_c = params.contact_time
    t_on = t_c + SCENARIO_SHIFT[sc] + rng.uniform(-ONSET_JITTER_S, ONSET_JITTER_S)
    t_off = max(t_on, params.press_end_time) + rng.uniform(*HOLD_AFTER_PRESS_S)
    level = rng.uniform(*LEVEL)
    b0 = rng.uniform(*BURST_START_FRAC) * t_c
    bd, bl = rng.uniform(*BURST_S), rng.uniform(*LEVEL)
    duration = round((t_off + AFTER_RELEASE_S) * EMG_FS) / EMG_FS
    return OperatorPlan(
        sc,
        float(t_on),
        float(t_off),
        float(level),
        (float(b0), float(bd)) if sc == "burst" else None,
        float(bl),
        float(duration),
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
        n = plan.n_samples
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
        n = plan.n_samples
        x = self._rest(sess, n, rng)
        g = int(rng.integers(len(sess.grips)))
        grip, onset = sess.grips[g]
        lead = min(int(0.1 * fs), onset)  # keep the recorded rise: from 0.1 s before onset
        i_on = int(round(plan.t_on * fs))
        want = int(round(plan.hold * fs)) + lead
        m = min(want, grip.shape[0] - (onset - lead), n - i_on + lead)
        x[i_on - lead : i_on - lead + m] = grip[onset - lead : onset - lead + m]
        # the hold is cut short only if the recorded fist period ends first
        info = {"session": sess.name, "grip_period": g, "hold_cut_s": max(0, want - m) / fs}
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
