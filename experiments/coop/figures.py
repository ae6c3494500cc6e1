"""Figures of the cooperative-holding study (PNG, matplotlib Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from experiments.coop.sim import CONDITION_LABELS, SessionConfig

_COLORS = {
    "oracle": "0.3",
    "fixed": "tab:blue",
    "drift": "tab:red",
    "drift+gpomdp": "tab:green",
    "no-estimator": "tab:purple",
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def height_vs_target(logs: dict, scfg: SessionConfig, path: Path) -> Path:
    """Load height and the person's intended trajectory, trial 0 (seed Fig. 15, bottom)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    first = next(iter(logs.values()))
    t = np.asarray(first["t"])
    ax.plot(t, first["z_des"], "k--", lw=1, label="person's intended height")
    for c, lg in logs.items():
        ax.plot(lg["t"], lg["z_load"], color=_COLORS[c], lw=1.1, label=CONDITION_LABELS[c])
    tt = np.arange(scfg.n_segments) * scfg.segment_s + scfg.move_s
    z_t = np.interp(tt, t, first["z_des"])
    ax.plot(tt, z_t, "o", mfc="none", color="k", label="targets (at t_target)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("load height (m)")
    ax.legend(fontsize=7, ncol=3, loc="upper right")
    ax.set_title("Load height vs target, trial 0")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def force_estimate(logs: dict, path: Path) -> Path:
    """Estimated vs true hand force (seed Fig. 15, top), without and with drift, trial 0."""
    plt = _plt()
    show = [c for c in ("fixed", "drift", "drift+gpomdp") if c in logs]
    fig, axes = plt.subplots(len(show), 1, figsize=(9, 2.4 * len(show)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, c in zip(axes, show, strict=True):
        lg = logs[c]
        ax.plot(lg["t"], lg["f_true"], "k", lw=1, label="true hand force (validation sensor)")
        ax.plot(lg["t"], lg["f_est"], color=_COLORS[c], lw=0.9, label="f_est from sEMG")
        if c == "drift+gpomdp":
            ax.plot(lg["t"], lg["f_inp"], color="tab:orange", lw=0.7, label="f_inp = f_est + a")
        ax.set_ylabel("force up (N)")
        ax.set_title(CONDITION_LABELS[c], fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def drift_effect(results: dict, path: Path) -> Path:
    """Per-condition height error and force-estimate error with 95 % intervals."""
    plt = _plt()
    conds = list(results["conditions"])
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    for ax, (m, lab, s) in zip(
        axes,
        (
            ("rms_error_last_m", "height RMS, last third (cm)", 100.0),
            ("force_rmse_n", "f_est RMSE (N)", 1.0),
            ("person_effort", "person effort (mean sum a^2)", 1.0),
        ),
        strict=True,
    ):
        for i, c in enumerate(conds):
            iv = results["conditions"][c]["metrics"][m]
            if iv["mean"] is None:
                continue
            err = [[s * (iv["mean"] - iv["lo"])], [s * (iv["hi"] - iv["mean"])]]
            ax.bar(i, s * iv["mean"], color=_COLORS[c], yerr=err, capsize=3)
        ax.set_xticks(range(len(conds)))
        ax.set_xticklabels([str(i + 1) for i in range(len(conds))])
        ax.set_xlabel("condition")
        ax.set_title(lab, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def learning_curve(results: dict, path: Path) -> Path:
    """Accumulated reward and final error per 2-s segment (seed Figs. 24-26), mean and 95 %."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    for c in ("fixed", "drift", "drift+gpomdp"):
        if c not in results["conditions"]:
            continue
        lc = results["conditions"][c]["learning_curve"]
        seg = np.array([r["segment"] for r in lc]) + 1
        for ax, q, s in ((axes[0], "reward", 1.0), (axes[1], "final_error_m", 100.0)):
            mean = np.array([np.nan if r[q]["mean"] is None else r[q]["mean"] for r in lc]) * s
            lo = np.array([np.nan if r[q]["lo"] is None else r[q]["lo"] for r in lc]) * s
            hi = np.array([np.nan if r[q]["hi"] is None else r[q]["hi"] for r in lc]) * s
            ax.plot(seg, mean, "-o", ms=3, color=_COLORS[c], label=CONDITION_LABELS[c])
            ax.fill_between(seg, lo, hi, color=_COLORS[c], alpha=0.15)
    axes[0].set_ylabel("accumulated reward per segment (eq. 21)")
    axes[1].set_ylabel("final height error (cm)")
    for ax in axes:
        ax.set_xlabel("segment (2 s each)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def scene_render(path: Path, log=print) -> Path | None:
    """A picture of the scene at its start pose; None (and a log line) without OpenGL."""
    from hsmmgmr.robots.cooperative import CooperativeScene
    from hsmmgmr.robots.render import OffscreenRenderer, RenderUnavailable

    try:
        sc = CooperativeScene()
        with OffscreenRenderer(sc.model, 640, 480) as r:
            img = r.render(sc.data, ((0.65, 0.0, 0.45), 1.9, 120.0, -15.0))
    except RenderUnavailable as err:
        log(f"[coop] scene render skipped: {err}")
        return None
    from PIL import Image

    Image.fromarray(img).save(path)
    return path


def make_all(results: dict, logs: dict, scfg: SessionConfig, out: Path, log=print) -> list:
    out = Path(out)
    paths = []
    if logs:
        paths.append(height_vs_target(logs, scfg, out / "height_vs_target.png"))
        paths.append(force_estimate(logs, out / "force_estimate.png"))
    paths.append(drift_effect(results, out / "drift_effect.png"))
    paths.append(learning_curve(results, out / "learning_curve.png"))
    p = scene_render(out / "scene.png", log)
    if p is not None:
        paths.append(p)
    return paths
