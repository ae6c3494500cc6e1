"""The simulated user: activation patterns, slow noise and a motor-unit sEMG model."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from experiments.reach.config import CONTROL_DT, PATTERN_NAMES, UserParams, check_emg_fs

FloatArray = NDArray[np.float64]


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


