"""Per-session metrics of the cooperative-holding study (definitions in
docs/cooperative_holding.md). Moved out of :mod:`experiments.coop.sim` unchanged (that module
re-exports the names)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from experiments.coop.calibration import FS
from hsmmgmr.emg import r2_score

if TYPE_CHECKING:
    from experiments.coop.sim import SessionConfig

SUMMARY_KEYS = (
    "rms_error_m",
    "final_error_m",
    "rms_error_last_m",
    "person_mean_force_n",
    "person_effort",
    "force_rmse_n",
    "force_r2",
    "input_rmse_n",
    "input_rmse_last_n",
    "reward_total",
)


def axis_names(cfg: SessionConfig) -> list[str]:
    """Names of the task axes: ["z"] (1-D) or ["x", "y", "z"]."""
    return ["xyz"[a] for a in cfg.axes]


def log_columns(cfg: SessionConfig) -> list[str]:
    """Per-axis log columns: load position, plan, robot reference, true/estimated/input
    force, learner action (``z_load``, ..., ``f_true_z``, ...)."""
    ax = axis_names(cfg)
    out = []
    for q in ("{}_load", "{}_des", "{}_ref", "f_true_{}", "f_est_{}", "f_inp_{}", "action_{}"):
        out += [q.format(a) for a in ax]
    return out


def summarise(log: np.ndarray, cols: list[str], targets: np.ndarray, cfg: SessionConfig) -> dict:
    """Metrics of one session (definitions in docs/cooperative_holding.md).

    Errors are Euclidean over the task axes (1-D: the height error); force errors over the
    force vector along the task axes; ``force_r2`` pools the axes (1 - SS_res / SS_tot with
    each axis about its own mean; 1-D: the R^2 of the vertical force); the person's mean
    force is the mean vertical force (1-D) or the mean force magnitude (3-D)."""
    c = {name: i for i, name in enumerate(cols)}
    ax = axis_names(cfg)

    def block(q: str) -> np.ndarray:
        return log[:, [c[q.format(a)] for a in ax]]

    t = log[:, c["t"]]
    seg_n = int(round(cfg.segment_s * FS))
    p_load = block("{}_load")
    err2 = np.sum((p_load - block("{}_des")) ** 2, axis=1)
    ev = t >= cfg.segment_s  # the first segment is the start-up
    last = t >= (cfg.n_segments - max(1, cfg.n_segments // 3)) * cfg.segment_s
    f_true, f_est, f_inp = block("f_true_{}"), block("f_est_{}"), block("f_inp_{}")
    fe2 = np.sum((f_est - f_true) ** 2, axis=1)
    fi2 = np.sum((f_inp - f_true) ** 2, axis=1)
    rows = []
    for s in range(cfg.n_segments):
        sl = slice(s * seg_n, (s + 1) * seg_n)
        d_end = p_load[sl][-1] - targets[s + 1]
        move = targets[s + 1] - targets[s]
        rows.append(
            {
                "segment": s,
                "axis": ax[int(np.argmax(np.abs(move)))] if np.any(move) else "-",
                "reward": float(np.sum(log[sl, c["reward"]])),
                "rms_error_m": float(np.sqrt(np.mean(err2[sl]))),
                "final_error_m": float(np.sqrt(np.sum(d_end**2))),
                "final_error_axes_m": [float(v) for v in d_end],
                "force_rmse_n": float(np.sqrt(np.mean(fe2[sl]))),
                "effort": float(np.mean(log[sl, c["effort"]])),
            }
        )
    fe = [r["final_error_m"] for r in rows[1:]]
    if len(ax) == 1:
        r2 = float(r2_score(f_true[ev, 0], f_est[ev, 0]))
        f_person = float(np.mean(f_true[ev, 0]))
    else:
        ss_res = np.sum((f_true[ev] - f_est[ev]) ** 2)
        ss_tot = np.sum((f_true[ev] - f_true[ev].mean(axis=0)) ** 2)
        r2 = float(1.0 - ss_res / ss_tot)
        f_person = float(np.mean(np.sqrt(np.sum(f_true[ev] ** 2, axis=1))))
    out = {
        "rms_error_m": float(np.sqrt(np.mean(err2[ev]))),
        "final_error_m": float(np.mean(fe)),
        "rms_error_last_m": float(np.sqrt(np.mean(err2[last]))),
        "person_mean_force_n": f_person,
        "person_effort": float(np.mean(log[ev, c["effort"]])),
        "force_rmse_n": float(np.sqrt(np.mean(fe2[ev]))),
        "force_r2": r2,
        "input_rmse_n": float(np.sqrt(np.mean(fi2[ev]))),
        "input_rmse_last_n": float(np.sqrt(np.mean(fi2[last]))),
        "reward_total": float(np.sum(log[ev, c["reward"]])),
        "segments": rows,
    }
    for i, a in enumerate(ax):
        out[f"force_rmse_{a}_n"] = float(np.sqrt(np.mean((f_est[ev, i] - f_true[ev, i]) ** 2)))
    return out
