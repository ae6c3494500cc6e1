"""Calibration of the cooperative-holding study's sEMG force estimator (seed 002, sec. 3.1-3.4).

Isometric calibration of one simulated person (:func:`calibrate`), the fitted estimator's
sample-by-sample form (:class:`StreamingEstimator`) and the posture map from joint torques to
the hand force (:func:`force_from_torque`). Moved out of :mod:`experiments.coop.sim`
unchanged (that module re-exports the names).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hsmmgmr.emg import (
    Envelope,
    TappedDelayEstimator,
    activation_filter,
    envelope,
    fit_activation_filter,
    r2_score,
)
from hsmmgmr.robots.cooperative import Drift, EMGModel, solve_transpose_2x2

if TYPE_CHECKING:
    from experiments.coop.sim import SessionConfig

#: sEMG, person, estimator and admittance rate, Hz (the seed's 200 Hz)
FS = 200.0


@dataclass
class Calibration:
    """Fitted force estimator of one person (torques from sEMG, force via the arm posture)."""

    estimator: TappedDelayEstimator
    scale: np.ndarray  # per-channel envelope normalisation
    variant: str
    act_params: dict | None
    r2_torque: np.ndarray  # validation R^2 of the two joint torques
    adj_r2_torque: np.ndarray
    r2_force_z: float
    rmse_force_z: float

    def envelope_stream(self) -> Envelope:
        nc = int(self.scale.shape[0])
        if self.variant == "delay":
            return Envelope("paper", fs=FS, n_channels=nc, ma_window_s=5 / FS, lowpass_hz=3.6)
        p = self.act_params
        return Envelope(
            "activation",
            fs=FS,
            n_channels=nc,
            gamma1=p["gamma1"],
            gamma2=p["gamma2"],
            delay=p["delay"],
            scale=self.scale,
        )


class StreamingEstimator:
    """Sample-by-sample form of the fitted tapped-delay estimator (same output as
    ``TappedDelayEstimator.predict`` on the whole signal, row by row).

    Raises ``ValueError`` when a sample's sEMG channel count differs from the fit's.
    """

    def __init__(self, est: TappedDelayEstimator, n_channels: int) -> None:
        self.n_channels = int(n_channels)
        if est.coef_.shape[0] != est.n_lags * self.n_channels:
            raise ValueError(
                f"the estimator was fitted on {est.coef_.shape[0] // est.n_lags} sEMG channels, "
                f"not {self.n_channels}"
            )
        self.coef = est.coef_
        self.icpt = est.intercept_
        self.hist = np.zeros((est.n_lags, self.n_channels))

    def update(self, m: np.ndarray) -> np.ndarray:
        """Push one envelope sample (n_channels,) and return the estimate (n_outputs,)."""
        if m.shape != (self.n_channels,):
            raise ValueError(
                f"sEMG sample has {m.shape} channels but the estimator was fitted on "
                f"{self.n_channels}; record the calibration with the same electrodes"
            )
        self.hist[1:] = self.hist[:-1]
        self.hist[0] = m
        return self.hist.reshape(-1) @ self.coef + self.icpt


def _smooth_profile(rng, n: int, lo: float, hi: float, knot_s: float = 0.8) -> np.ndarray:
    n_knots = int(np.ceil(n / (knot_s * FS))) + 2
    knots = rng.uniform(lo, hi, n_knots)
    t = np.arange(n) / FS
    y = np.interp(t, np.arange(n_knots) * knot_s, knots)
    w = int(0.2 * FS)
    return np.convolve(np.pad(y, (w, w), mode="edge"), np.ones(w) / w, mode="same")[w:-w]


def force_from_torque(J: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Hand force ``J^-T tau`` (closed form for the planar arm's 2x2 ``J``)."""
    if J.shape == (2, 2):
        return solve_transpose_2x2(J, tau)
    return np.linalg.solve(J.T, tau)


def hand_coords(cfg: SessionConfig, p: np.ndarray):
    """The arm's view of a world hand position: (x, z) for the planar arm, (x, y, z) in 3-D."""
    return (p[0], p[2]) if cfg.task_kind == "1d" else p


def calibration_postures(cfg: SessionConfig, rng: np.random.Generator) -> np.ndarray:
    """Hand positions (calib_postures, 3) m of the calibration, shuffled: 1-D heights spanning
    the targets at the start x; 3-D the corners and centre of the reaching square
    (A, A + r x, A + r z, A + r (x + z), A + r (x + z) / 2) at the hand."""
    task = cfg.task
    if cfg.task_kind == "1d":
        lo, _, hi = task.targets
        heights = rng.permutation(np.linspace(lo - 0.01, hi + 0.01, cfg.calib_postures))
        h = np.tile(task.hand_start, (len(heights), 1))
        h[:, 2] = heights
        return h
    r = cfg.reach_m
    off = np.array([[0, 0, 0], [r, 0, 0], [0, 0, r], [r, 0, r], [r / 2, 0, r / 2]])
    idx = rng.permutation(np.arange(cfg.calib_postures) % len(off))
    return task.hand_start + off[idx]


def calibrate(cfg: SessionConfig, arm, rng: np.random.Generator) -> Calibration:
    """Isometric calibration: the person pushes in known directions at five postures.

    The hand is held at ``calib_postures`` postures spanning the task
    (:func:`calibration_postures`), pushing with smooth random forces (vertical 0-25 N,
    horizontal +-5 N, along x only in 1-D, along x and y in 3-D); sEMG without drift (s = 0).
    The estimator maps the normalised envelopes to the two joint torques (teacher:
    ``J^T F`` of the true force and posture, the seed's inverse-dynamics teacher of eq. 6);
    the hand force is then ``J^-T tau`` from the posture (eq. 9's role). Fitted on the first
    80 % of the recording, scored on the last 20 % (a posture not in the fit).
    """
    mus = cfg.muscles
    per = int(cfg.calib_s_per_posture * FS)
    hands = calibration_postures(cfg, rng)
    n = per * cfg.calib_postures
    fz = _smooth_profile(rng, n, 0.0, 25.0)
    fx = _smooth_profile(rng, n, -5.0, 5.0)
    if cfg.task_kind == "1d":
        F = np.stack([fx, fz], axis=1)
    else:
        F = np.stack([fx, _smooth_profile(rng, n, -5.0, 5.0), fz], axis=1)
    J_post = np.array([arm.jacobian(arm.ik(hand_coords(cfg, h))) for h in hands])
    J = np.repeat(J_post, per, axis=0)
    tau_des = np.einsum("tij,ti->tj", J, F)
    e = mus.excitation(tau_des)
    b, a = mus.filter_coeffs()
    import scipy.signal

    act = scipy.signal.lfilter(b, a, e, axis=0)
    tau = mus.torque(act)
    f_true = np.linalg.solve(np.transpose(J, (0, 2, 1)), tau[..., None])[..., 0]
    nc = cfg.n_channels
    drift0 = Drift.none(nc)
    emg = EMGModel(n, FS, seed=rng, n_channels=nc)
    raw = emg.batch(e, drift0.gains(0.0), drift0.mixing(0.0, emg.crosstalk))
    n_fit = int(0.8 * n)
    if cfg.variant == "delay":
        env = envelope(raw, FS, kind="paper", ma_window_s=5 / FS, lowpass_hz=3.6)
        scale = np.percentile(env[:n_fit], 95, axis=0)
        feats = env / scale
        est = TappedDelayEstimator(n_lags=cfg.n_taps)
        act_params = None
    else:
        env = envelope(raw, FS, kind="rectify_lowpass")
        scale = np.percentile(env[:n_fit], 95, axis=0)
        e_n = env / scale
        # BB (channel 2) against the elbow torque (the last joint in both arms)
        p = fit_activation_filter(e_n[:n_fit, 2], tau[:n_fit, -1], FS)
        feats = activation_filter(e_n, p.gamma1, p.gamma2, p.delay)
        est = TappedDelayEstimator(n_lags=1)
        act_params = {"gamma1": p.gamma1, "gamma2": p.gamma2, "delay": int(p.delay)}
    est.fit(feats[:n_fit], tau[:n_fit])
    tau_hat = est.predict(feats)[n_fit:]
    r2_t = np.atleast_1d(r2_score(tau[n_fit:], tau_hat))
    from hsmmgmr.emg import adjusted_r2

    adj = np.atleast_1d(adjusted_r2(tau[n_fit:], tau_hat, est.n_features_))
    f_hat = np.linalg.solve(np.transpose(J[n_fit:], (0, 2, 1)), tau_hat[..., None])[..., 0]
    r2_f = float(r2_score(f_true[n_fit:, -1], f_hat[:, -1]))
    rmse_f = float(np.sqrt(np.mean((f_true[n_fit:, -1] - f_hat[:, -1]) ** 2)))
    return Calibration(est, scale, cfg.variant, act_params, r2_t, adj, r2_f, rmse_f)
