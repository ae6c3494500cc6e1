"""Training phase (seed section II-D), the decoders, their grasp thresholds and the offline
scores beside trivial baselines."""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import ArrayLike, NDArray

from experiments.reach.config import (
    CONTROL_DT,
    CUE_AXES,
    DECODERS,
    FS_EMG,
    TRAIN_CUES,
    ReachConfig,
)
from experiments.reach.features import emg_features
from experiments.reach.user import MotorUnitEMG, UserActivation, activation_patterns
from hsmmgmr.emg import fit_normalisation
from hsmmgmr.models.decoder import LinearDecoder, MLPDecoder

FloatArray = NDArray[np.float64]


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
    """A fresh decoder of kind ``"nn"`` / ``"nn_shuffled"`` (the seed's network) or
    ``"linear"`` / ``"linear_shuffled"`` (ridge); the ``_shuffled`` kinds are the same models,
    trained on permuted labels by :func:`train`."""
    if name in ("nn", "nn_shuffled"):
        return MLPDecoder((10, 10), n_points=cfg.nn_points, epochs=cfg.nn_epochs, seed=cfg.seed)
    if name in ("linear", "linear_shuffled"):
        return LinearDecoder(alpha=cfg.ridge_alpha)
    raise ValueError(f"decoder must be one of {DECODERS}, got {name!r}")


def f1_threshold(label: ArrayLike, score: ArrayLike) -> tuple[float, float]:
    """The threshold ``c`` whose rule ``score > c`` maximises the F1 score of ``label``.

    Exact over every cut between distinct scores (ties in F1: the highest threshold). The
    returned threshold is the midpoint between the lowest score called positive and the next
    lower score (below the lowest score: that score minus 1e-9).

    Parameters
    ----------
    label : array_like of bool, shape (N,)
    score : array_like, shape (N,)

    Returns
    -------
    threshold, f1 : float
    """
    y = np.asarray(label, dtype=bool).ravel()
    s = np.asarray(score, dtype=np.float64).ravel()
    if y.shape != s.shape or y.size == 0 or not np.all(np.isfinite(s)):
        raise ValueError("label and score must be equal-length, non-empty, finite")
    if not y.any():
        raise ValueError("no positive label: F1 is undefined")
    vals, inv = np.unique(-s, return_inverse=True)  # distinct scores, descending
    tp = np.cumsum(np.bincount(inv, weights=y, minlength=vals.size))
    called = np.cumsum(np.bincount(inv, minlength=vals.size))
    f1 = 2.0 * tp / (called + y.sum())
    k = int(np.argmax(f1))  # first maximum = highest threshold
    lo = -vals[k + 1] if k + 1 < vals.size else -vals[k] - 1e-9
    return float(0.5 * (-vals[k] + lo)), float(f1[k])


def grasp_scores(label: ArrayLike, called: ArrayLike) -> dict:
    """Accuracy, balanced accuracy, precision, recall and F1 of grasp calls (bool arrays)."""
    y = np.asarray(label, dtype=bool)
    c = np.asarray(called, dtype=bool)
    tp, fp = float(np.sum(y & c)), float(np.sum(~y & c))
    fn, tn = float(np.sum(y & ~c)), float(np.sum(~y & ~c))
    prec = tp / (tp + fp) if tp + fp else 0.0
    rec = tp / (tp + fn) if tp + fn else 0.0
    spec = tn / (tn + fp) if tn + fp else 0.0
    return {
        "accuracy": (tp + tn) / y.size,
        "balanced_accuracy": 0.5 * (rec + spec),
        "precision": prec,
        "recall": rec,
        "f1": 2 * prec * rec / (prec + rec) if prec + rec else 0.0,
        "called_fraction": float(c.mean()),
    }


def roc_auc(label: ArrayLike, score: ArrayLike) -> float:
    """Area under the ROC curve of ``score`` for ``label`` (Mann-Whitney, ties count 1/2)."""
    import scipy.stats

    y = np.asarray(label, dtype=bool)
    r = scipy.stats.rankdata(np.asarray(score, dtype=np.float64))
    n1, n0 = int(y.sum()), int((~y).sum())
    return float((r[y].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def r2_scores(V_true: FloatArray, V_hat: FloatArray) -> list[float]:
    """R^2 of each velocity axis: ``1 - SS_res / SS_tot`` about the recording's own mean."""
    out = []
    for j in range(V_true.shape[1]):
        ss = float(np.sum((V_true[:, j] - V_true[:, j].mean()) ** 2))
        out.append(1.0 - float(np.sum((V_true[:, j] - V_hat[:, j]) ** 2)) / ss)
    return out


def offline_scores(Y_true: FloatArray, Y_hat: FloatArray, threshold: float) -> dict:
    """Velocity R^2 per axis and the grasp scores of ``output > threshold`` (and its ROC AUC)
    on a labelled recording (rows: samples; columns vx, vy, vz, grasp)."""
    r2 = r2_scores(Y_true[:, :3], Y_hat[:, :3])
    label = Y_true[:, 3] > 0.5
    g = grasp_scores(label, Y_hat[:, 3] > threshold)
    return {
        "r2_velocity": r2,
        "r2_velocity_mean": float(np.mean(r2)),
        **{f"grasp_{k}": v for k, v in g.items()},
        "grasp_auc": roc_auc(label, Y_hat[:, 3]),
        "threshold": float(threshold),
    }


def trivial_baselines(Y_true: FloatArray, Y_train: FloatArray) -> dict:
    """Scores that need no EMG, on the recording ``Y_true`` (closed forms).

    - ``always_no_grasp``: never grasp, zero velocity;
    - ``chance``: grasp at random with the training prevalence ``p`` (expected scores:
      accuracy ``p q + (1 - p)(1 - q)`` for a recording prevalence ``q``, precision ``q``,
      recall ``p``, balanced accuracy 0.5), velocity = the training mean.
    """
    label = Y_true[:, 3] > 0.5
    q = float(label.mean())
    p = float(np.mean(Y_train[:, 3] > 0.5))
    zero = r2_scores(Y_true[:, :3], np.zeros_like(Y_true[:, :3]))
    v_mean = np.broadcast_to(Y_train[:, :3].mean(axis=0), Y_true[:, :3].shape)
    mean = r2_scores(Y_true[:, :3], v_mean)
    none = grasp_scores(label, np.zeros(label.shape, bool))
    chance = {
        "accuracy": p * q + (1 - p) * (1 - q),
        "balanced_accuracy": 0.5,
        "precision": q,
        "recall": p,
        "f1": 2 * p * q / (p + q),
        "called_fraction": p,
    }
    return {
        "grasp_prevalence": q,
        "always_no_grasp": {"r2_velocity": zero, "r2_velocity_mean": float(np.mean(zero)),
                            **{f"grasp_{k}": v for k, v in none.items()}, "grasp_auc": 0.5},
        "chance": {"r2_velocity": mean, "r2_velocity_mean": float(np.mean(mean)),
                   **{f"grasp_{k}": v for k, v in chance.items()}, "grasp_auc": 0.5},
    }  # fmt: skip


def train(cfg: ReachConfig) -> dict:
    """Training phase: patterns, recordings, normalisation, features, every decoder and its
    grasp threshold (by ``cfg.threshold_rule`` on its own training block), offline scores on a
    second independent block beside the trivial baselines."""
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
    Xt, Yt = X[skip:], Y[skip:]
    # the shuffled-label controls: the same rows, labels permuted (seeded)
    perm = np.random.default_rng([cfg.seed, 6]).permutation(Yt.shape[0])
    decoders, fit_info, thresholds = {}, {}, {}
    for name in dict.fromkeys((*cfg.decoders, *cfg.controls)):
        tic = time.perf_counter()
        Yfit = Yt[perm] if name.endswith("_shuffled") else Yt
        dec = make_decoder(name, cfg).fit(Xt, Yfit)
        fit_info[name] = {"fit_s": time.perf_counter() - tic}
        if isinstance(dec, MLPDecoder):
            fit_info[name].update(
                loss_init=dec.loss_init_,
                loss=dec.loss_,
                nfev=dec.nfev_,
                n_params=dec.theta_.size,
                loss_history=dec.loss_history_,
            )
        if cfg.threshold_rule == "train_f1":
            # the decoder's own training rows and labels (the permuted ones for a control)
            thr, f1 = f1_threshold(Yfit[:, 3] > 0.5, dec.predict(Xt)[:, 3])
            fit_info[name]["train_grasp_f1"] = f1
        else:
            thr = float(cfg.fixed_threshold)
        thresholds[name] = thr
        decoders[name] = dec
    # Offline check on a second, independent block (nominal and drifted electrodes).
    gains = {"nominal": np.ones(u.n_channels)}
    g_rng = np.random.default_rng([cfg.seed, 2])
    gains["drift"] = np.exp(cfg.drift_gain_sd * g_rng.standard_normal(u.n_channels))
    offline, baselines = {}, {}
    for sess in cfg.sessions:
        vrng = np.random.default_rng([cfg.seed, 3])
        vplan = training_plan(cfg, vrng)
        vrec = record_training(cfg, vplan, patterns, vrng, gains[sess], units_seed=units_seed)
        Xv = emg_features(vrec["raw"], FS_EMG, mean, scale)[skip:]
        Yv = np.column_stack([vrec["velocity"], vrec["grasp"]])[skip:]
        for name, dec in decoders.items():
            offline[f"{name}/{sess}"] = offline_scores(Yv, dec.predict(Xv), thresholds[name])
        baselines[sess] = trivial_baselines(Yv, Yt)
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
        "thresholds": thresholds,
        "fit_info": fit_info,
        "gains": gains,
        "offline": offline,
        "offline_baselines": baselines,
        "train_grasp_prevalence": float(np.mean(Yt[:, 3] > 0.5)),
        "snr_db": snr_db(rec["raw"], rec["velocity"], rec["grasp"]),
    }
