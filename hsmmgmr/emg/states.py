"""Discrete muscle-activation states and a tele-impedance finite state machine (seed 000).

Seed ``../shared/seeds/000_*`` (Ahn, Michel, Eiband, Lee, "Vision-based approximate estimation
of muscle activation patterns for tele-impedance"), section III-B.2 and IV-C:

- amplitude normalised by its minimum and maximum, ``n(t) = (a(t) - min a) / (max a - min a)``;
- static state: *activated* if ``n(t) > delta_act``;
- temporal state: slope ``s(t)`` of a least-squares line fitted to ``n`` over ``t-d .. t+d``;
  *increasing* if ``s > delta_inc``, *decreasing* if ``s < delta_dec``, else *stable*;
- a finite state machine (FSM) that turns the stream of states into a smooth
  low -> increasing -> high -> decreasing stiffness command and filters isolated wrong states.

The seed labels offline (zero-phase filtering, centred window). For a control loop this module
also offers a causal variant of the slope over ``t-2d .. t`` (the same 2d+1 samples, ending at
``t``): it is the centred slope delayed by ``d`` samples. The seed describes the FSM only in
words (its details are in supplementary material we do not have); :class:`TeleImpedanceFSM`
documents the transitions chosen here.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import check_fs, finite_1d, int_at_least

__all__ = [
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
]

FloatArray = NDArray[np.float64]

#: Temporal-state codes.
DECREASING = -1
STABLE = 0
INCREASING = 1

#: FSM state codes and names.
FSM_LOW = 0
FSM_INCREASING = 1
FSM_HIGH = 2
FSM_DECREASING = 3
FSM_STATE_NAMES = ("low", "increasing", "high", "decreasing")


def minmax_normalise(a: ArrayLike, lo: float | None = None, hi: float | None = None) -> FloatArray:
    """Min-max normalised amplitude ``n = (a - lo) / (hi - lo)`` (seed 000, section III-B.2).

    Parameters
    ----------
    a : array_like, shape (T,)
        Amplitude (e.g. an sEMG envelope or the norm over channels), any unit.
    lo, hi : float, optional
        Levels mapped to 0 and 1. Default: the minimum and maximum of ``a`` (the seed's
        choice, which uses the whole recording and is therefore offline). For streaming pass
        fixed levels from a calibration (rest and MVC envelope levels).

    Returns
    -------
    n : ndarray, shape (T,)
        Dimensionless; within [0, 1] with the default levels.
    """
    arr = finite_1d(a, "a")
    lo_ = float(arr.min()) if lo is None else float(lo)
    hi_ = float(arr.max()) if hi is None else float(hi)
    if not (np.isfinite(lo_) and np.isfinite(hi_)) or hi_ <= lo_:
        raise ValueError(
            f"need hi > lo for min-max normalisation, got lo={lo_}, hi={hi_} "
            "(a constant amplitude cannot be normalised: is the channel dead?)"
        )
    return (arr - lo_) / (hi_ - lo_)


def static_state(n: ArrayLike, delta_act: float) -> NDArray[np.bool_]:
    """Static state: activated where ``n > delta_act`` (strictly).

    Parameters
    ----------
    n : array_like, shape (T,)
        Normalised amplitude (:func:`minmax_normalise`).
    delta_act : float
        Activation threshold on ``n`` (the seed picks it per subject).

    Returns
    -------
    activated : ndarray of bool, shape (T,)
    """
    arr = finite_1d(n, "n")
    if not np.isfinite(delta_act):
        raise ValueError(f"delta_act must be finite, got {delta_act!r}")
    return arr > float(delta_act)


def _ls_slope(y: FloatArray, dt: float) -> float:
    """Least-squares slope of y over equally spaced samples (dt apart); 0 for < 2 samples."""
    m = y.shape[0]
    if m < 2:
        return 0.0
    x = np.arange(m) - 0.5 * (m - 1)
    return float(x @ y / (x @ x)) / dt


def window_slope(n: ArrayLike, d: int, fs: float, causal: bool = False) -> FloatArray:
    """Slope of a least-squares line fitted to ``n`` in a sliding window, per second.

    Parameters
    ----------
    n : array_like, shape (T,)
        Signal (normalised amplitude).
    d : int
        Half-width of the window in samples, ``d >= 1``; the window has ``2d + 1`` samples.
    fs : float
        Sampling rate, Hz (the slope is in units of ``n`` per second).
    causal : bool, default False
        False: the seed's centred window ``t-d .. t+d`` (offline). True: ``t-2d .. t``, which
        uses no future sample and equals the centred slope ``d`` samples later.

    Returns
    -------
    s : ndarray, shape (T,)
        Slope, units of ``n`` per second. Where the window runs past either end of the signal
        it is truncated to the available samples (at least 2; a single sample gives 0).
    """
    y = finite_1d(n, "n")
    fs = check_fs(fs)
    d = int_at_least(d, "d", 1)
    dt = 1.0 / fs
    t_len = y.shape[0]
    w = 2 * d + 1
    out = np.empty(t_len)
    # interior: a fixed linear combination (sum_k (k - d) y_k / sum_k (k - d)^2)
    x = np.arange(w) - d
    taps = x / (x @ x) / dt
    if t_len >= w:
        full = sliding_window_view(y, w) @ taps  # full[i] is the window y[i .. i + 2d]
    else:
        full = np.empty(0)
    offset = d if not causal else 2 * d  # window for sample t starts at t - offset
    # samples whose whole window lies inside the signal: t - offset >= 0, t - offset + w <= T
    t_lo, t_hi = offset, t_len - w + offset  # inclusive range of such t
    if t_hi >= t_lo:
        out[t_lo : t_hi + 1] = full[: t_hi - t_lo + 1]
    for t in (*range(0, min(t_lo, t_len)), *range(max(t_hi + 1, t_lo), t_len)):
        a = t - offset
        out[t] = _ls_slope(y[max(a, 0) : min(a + w, t_len)], dt)
    return out


def temporal_state(s: ArrayLike, delta_inc: float, delta_dec: float) -> NDArray[np.int8]:
    """Temporal state from a slope: +1 increasing (``s > delta_inc``), -1 decreasing
    (``s < delta_dec``), 0 stable otherwise (equality counts as stable).

    Parameters
    ----------
    s : array_like, shape (T,)
        Slope (:func:`window_slope`), per second.
    delta_inc, delta_dec : float
        Thresholds, per second, ``delta_dec <= delta_inc`` (typically ``delta_dec < 0``).

    Returns
    -------
    state : ndarray of int8, shape (T,)
        :data:`INCREASING`, :data:`STABLE` or :data:`DECREASING`.
    """
    arr = finite_1d(s, "s")
    if not (np.isfinite(delta_inc) and np.isfinite(delta_dec)) or delta_dec > delta_inc:
        raise ValueError(
            f"need finite delta_dec <= delta_inc, got delta_dec={delta_dec!r}, "
            f"delta_inc={delta_inc!r}"
        )
    out = np.zeros(arr.shape, dtype=np.int8)
    out[arr > delta_inc] = INCREASING
    out[arr < delta_dec] = DECREASING
    return out


def activation_states(
    a: ArrayLike,
    fs: float,
    delta_act: float,
    delta_inc: float,
    delta_dec: float,
    d: int,
    causal: bool = False,
    lo: float | None = None,
    hi: float | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.int8], FloatArray]:
    """Static and temporal states of an amplitude signal (seed 000), in one call.

    Parameters
    ----------
    a : array_like, shape (T,)
        Amplitude.
    fs : float
        Sampling rate, Hz.
    delta_act : float
        Threshold on the normalised amplitude.
    delta_inc, delta_dec : float
        Slope thresholds, normalised units per second.
    d : int
        Slope half-window, samples.
    causal : bool
        Window ``t-2d .. t`` instead of ``t-d .. t+d`` (see :func:`window_slope`).
    lo, hi : float, optional
        Normalisation levels (see :func:`minmax_normalise`).

    Returns
    -------
    activated : ndarray of bool, shape (T,)
    temporal : ndarray of int8, shape (T,)
    n : ndarray, shape (T,)
        The normalised amplitude.
    """
    n = minmax_normalise(a, lo, hi)
    return (
        static_state(n, delta_act),
        temporal_state(window_slope(n, d, fs, causal=causal), delta_inc, delta_dec),
        n,
    )


@dataclass
class CausalStateEstimator:
    """Streaming static/temporal states from an amplitude, one sample at a time.

    Same numbers as ``activation_states(..., causal=True, lo=lo, hi=hi)`` on the whole signal:
    fixed normalisation levels (from a calibration, since min/max of a stream are unknown in
    advance) and the causal slope over the last ``2d + 1`` samples (fewer at the start).

    Parameters
    ----------
    fs, d, delta_act, delta_inc, delta_dec, lo, hi
        As in :func:`activation_states`; ``lo`` and ``hi`` are required here.
    """

    fs: float
    d: int
    delta_act: float
    delta_inc: float
    delta_dec: float
    lo: float
    hi: float
    _buf: deque = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.fs = check_fs(self.fs)
        int_at_least(self.d, "d", 1)
        if not (np.isfinite(self.lo) and np.isfinite(self.hi)) or self.hi <= self.lo:
            raise ValueError(f"need finite hi > lo, got lo={self.lo!r}, hi={self.hi!r}")
        temporal_state(np.zeros(1), self.delta_inc, self.delta_dec)  # validates thresholds
        self.reset()

    def reset(self) -> None:
        """Forget the past samples."""
        self._buf = deque(maxlen=2 * int(self.d) + 1)

    def step(self, a: float) -> tuple[bool, int]:
        """Feed one amplitude sample; return (activated, temporal state)."""
        v = float(a)
        if not np.isfinite(v):
            raise ValueError(f"amplitude sample is not finite: {a!r}")
        n = (v - self.lo) / (self.hi - self.lo)
        self._buf.append(n)
        s = _ls_slope(np.fromiter(self._buf, dtype=np.float64), 1.0 / self.fs)
        temporal = INCREASING if s > self.delta_inc else DECREASING if s < self.delta_dec else 0
        return bool(n > self.delta_act), int(temporal)


def _smoothstep(s: float) -> float:
    """C1 ramp 3 s^2 - 2 s^3 on [0, 1]: zero slope at both ends, so the command has no kinks."""
    return s * s * (3.0 - 2.0 * s)


@dataclass
class TeleImpedanceFSM:
    """Finite state machine: activation states -> smooth stiffness command (seed 000, IV-C).

    FSM states: ``low`` (0), ``increasing`` (1), ``high`` (2), ``decreasing`` (3). The command
    is ``k_low + (k_high - k_low) * smoothstep(r)`` with a ramp variable ``r`` in [0, 1] that
    moves by ``1 / (ramp_time * fs)`` per sample while increasing or decreasing, so a full
    transition takes ``ramp_time`` seconds and the command is continuous with zero slope at
    both plateaus.

    Input per sample: static state (activated?) and temporal state (+1 / 0 / -1). Two
    triggers are derived from it:

    - ``up``: activated and not decreasing;
    - ``down``: decreasing, or not activated and not increasing.

    A trigger must hold for ``n_confirm`` consecutive samples before it acts; this rejects
    isolated wrong states (the seed's estimator confuses increasing/decreasing with stable,
    section IV-B). With ``n_confirm_increasing`` set, the seed's own rule (Fig. 10: "when MAPE
    estimates the static/temporal states as 'activated' and 'increasing', our FSM transits to
    the 'increasing' state") is a second, faster ``up``: *activated and increasing* for
    ``n_confirm_increasing`` consecutive samples. It needs two states to agree, so it can
    confirm sooner than the level trigger; then the temporal state decides *when* the ramp
    starts (a stream whose temporal state is always stable waits for the full ``n_confirm``),
    and without it (``None``, the default) the temporal state only vetoes ``up`` and adds to
    ``down``. Transitions:

    - low -> increasing on a confirmed ``up``;
    - increasing -> high when ``r`` reaches 1; increasing -> decreasing on a confirmed
      ``down`` (the ramp reverses from where it is, so the command stays continuous);
    - high -> decreasing on a confirmed ``down``;
    - decreasing -> low when ``r`` reaches 0; decreasing -> increasing on a confirmed ``up``.

    Parameters
    ----------
    fs : float
        Rate of the state stream, Hz.
    k_low, k_high : float
        Stiffness command in the low and high states (any unit, e.g. N/m), ``k_low < k_high``.
    ramp_time : float
        Duration of a full low -> high (or high -> low) ramp, s.
    n_confirm : int
        Consecutive samples a trigger must hold (1 = no filtering).
    n_confirm_increasing : int, optional
        Consecutive *activated + increasing* samples that confirm ``up`` on their own (the
        seed's rule); None (default): no such path.

    Attributes
    ----------
    state_ : int
        Current FSM state code.
    ramp_ : float
        Current ramp variable ``r``.
    """

    fs: float
    k_low: float = 0.0
    k_high: float = 1.0
    ramp_time: float = 0.5
    n_confirm: int = 3
    n_confirm_increasing: int | None = None
    state_: int = field(init=False, default=FSM_LOW)
    ramp_: float = field(init=False, default=0.0)
    _n_up: int = field(init=False, default=0, repr=False)
    _n_inc: int = field(init=False, default=0, repr=False)
    _n_down: int = field(init=False, default=0, repr=False)

    def __post_init__(self) -> None:
        self.fs = check_fs(self.fs)
        if not (np.isfinite(self.k_low) and np.isfinite(self.k_high)) or self.k_high <= self.k_low:
            raise ValueError(f"need finite k_low < k_high, got {self.k_low!r}, {self.k_high!r}")
        if not np.isfinite(self.ramp_time) or self.ramp_time <= 0:
            raise ValueError(f"ramp_time must be positive (s), got {self.ramp_time!r}")
        int_at_least(self.n_confirm, "n_confirm", 1)
        if self.n_confirm_increasing is not None:
            int_at_least(self.n_confirm_increasing, "n_confirm_increasing", 1)
        self.reset()

    def reset(self) -> None:
        """Back to ``low`` with the command at ``k_low``."""
        self.state_ = FSM_LOW
        self.ramp_ = 0.0
        self._n_up = 0
        self._n_inc = 0
        self._n_down = 0

    @property
    def command(self) -> float:
        """Current stiffness command."""
        return self.k_low + (self.k_high - self.k_low) * _smoothstep(self.ramp_)

    def step(self, activated: bool, temporal: int) -> float:
        """Advance one sample; return the stiffness command after it."""
        if temporal not in (DECREASING, STABLE, INCREASING):
            raise ValueError(f"temporal state must be -1, 0 or 1, got {temporal!r}")
        act = bool(activated)
        up = act and temporal != DECREASING
        down = temporal == DECREASING or (not act and temporal != INCREASING)
        self._n_up = self._n_up + 1 if up else 0
        self._n_inc = self._n_inc + 1 if act and temporal == INCREASING else 0
        self._n_down = self._n_down + 1 if down else 0
        up_ok = self._n_up >= self.n_confirm or (
            self.n_confirm_increasing is not None and self._n_inc >= self.n_confirm_increasing
        )
        down_ok = self._n_down >= self.n_confirm

        if self.state_ in (FSM_LOW, FSM_DECREASING) and up_ok:
            self.state_ = FSM_INCREASING
        elif self.state_ in (FSM_HIGH, FSM_INCREASING) and down_ok:
            self.state_ = FSM_DECREASING

        rate = 1.0 / (self.ramp_time * self.fs)
        # the 1e-9 snaps round-off (30 steps of 1/30 do not sum to exactly 1)
        if self.state_ == FSM_INCREASING:
            self.ramp_ = self.ramp_ + rate
            if self.ramp_ >= 1.0 - 1e-9:
                self.ramp_ = 1.0
                self.state_ = FSM_HIGH
        elif self.state_ == FSM_DECREASING:
            self.ramp_ = self.ramp_ - rate
            if self.ramp_ <= 1e-9:
                self.ramp_ = 0.0
                self.state_ = FSM_LOW
        return self.command

    def run(self, activated: ArrayLike, temporal: ArrayLike) -> tuple[FloatArray, NDArray[np.int8]]:
        """Batch: reset, then :meth:`step` through the whole stream.

        Parameters
        ----------
        activated : array_like of bool, shape (T,)
        temporal : array_like of int, shape (T,)

        Returns
        -------
        command : ndarray, shape (T,)
            Stiffness command after each sample.
        states : ndarray of int8, shape (T,)
            FSM state after each sample (:data:`FSM_STATE_NAMES`).
        """
        act = np.asarray(activated)
        tmp = np.asarray(temporal)
        if act.ndim != 1 or act.shape != tmp.shape:
            raise ValueError(
                f"activated and temporal must be 1-D of equal length, got {act.shape}, {tmp.shape}"
            )
        bad = ~np.isin(tmp, (DECREASING, STABLE, INCREASING))
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise ValueError(f"temporal has {tmp[row]!r} at row {row}; expected -1, 0 or 1")
        self.reset()
        cmd = np.empty(act.shape[0])
        states = np.empty(act.shape[0], dtype=np.int8)
        for i in range(act.shape[0]):
            cmd[i] = self.step(bool(act[i]), int(tmp[i]))
            states[i] = self.state_
        return cmd, states
