"""Figures of the cooperative-holding study (PNG, matplotlib Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from experiments.coop.sim import CONDITION_LABELS, SessionConfig, axis_names
from hsmmgmr._atomic import save_figure

_COLORS = {
    "oracle": "0.3",
    "fixed": "tab:blue",
    "drift": "tab:red",
    "drift+gpomdp": "tab:green",
    "no-estimator": "tab:purple",
    "drift+rls": "tab:orange",
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def height_vs_target(logs: dict, scfg: SessionConfig, path: Path) -> Path:
    """Load position and the person's plan along each moving axis, trial 0 (seed Fig. 15,
    bottom; 3-D: x and z, the axes of the seed's Tasks 1 and 2, and y, which should stay)."""
    plt = _plt()
    ax_names = axis_names(scfg)
    fig, axes = plt.subplots(len(ax_names), 1, figsize=(9, 3.0 * len(ax_names)), sharex=True)
    axes = np.atleast_1d(axes)
    first = next(iter(logs.values()))
    t = np.asarray(first["t"])
    tt = np.arange(scfg.n_segments) * scfg.segment_s + scfg.move_s
    for ax, a in zip(axes, ax_names, strict=True):
        ax.plot(t, first[f"{a}_des"], "k--", lw=1, label="person's plan")
        for c, lg in logs.items():
            ax.plot(lg["t"], lg[f"{a}_load"], color=_COLORS[c], lw=1.1, label=CONDITION_LABELS[c])
        ax.plot(
            tt,
            np.interp(tt, t, first[f"{a}_des"]),
            "o",
            mfc="none",
            color="k",
            label="targets (at t_target)",
        )
        ax.set_ylabel(f"load {a} (m)")
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(fontsize=7, ncol=3, loc="upper right")
    axes[0].set_title("Load position vs target, trial 0")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def force_estimate(logs: dict, path: Path) -> Path:
    """Estimated vs true hand force (seed Fig. 15, top; 3-D: Fig. 20), per axis, without and
    with drift, trial 0."""
    plt = _plt()
    show = [c for c in ("fixed", "drift", "drift+gpomdp", "drift+rls") if c in logs]
    lg0 = logs[show[0]]
    ax_names = [k[len("f_true_") :] for k in lg0 if k.startswith("f_true_")]
    fig, axes = plt.subplots(
        len(show),
        len(ax_names),
        figsize=(9 if len(ax_names) == 1 else 13, 2.4 * len(show)),
        sharex=True,
        squeeze=False,
    )
    for row, c in zip(axes, show, strict=True):
        lg = logs[c]
        for ax, a in zip(row, ax_names, strict=True):
            ax.plot(lg["t"], lg[f"f_true_{a}"], "k", lw=1, label="true hand force (validation)")
            ax.plot(lg["t"], lg[f"f_est_{a}"], color=_COLORS[c], lw=0.9, label="f_est from sEMG")
            if c in ("drift+gpomdp", "drift+rls"):
                ax.plot(
                    lg["t"], lg[f"f_inp_{a}"], color="tab:brown", lw=0.7, label="f_inp = f_est + a"
                )
            ax.set_ylabel(f"force {a} (N)")
            ax.set_title(CONDITION_LABELS[c], fontsize=9)
        row[0].legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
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
            ("rms_error_last_m", "load error RMS, last third (cm)", 100.0),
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
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def learning_curve(results: dict, path: Path) -> Path:
    """Accumulated reward and final error per segment (seed Figs. 24-26), mean and 95 %.

    3-D: one row per move axis (segments moving along x: the seed's Task 1, Fig. 24; along z:
    Task 2, Fig. 25), against the move's index along that axis."""
    plt = _plt()
    first = next(iter(results["conditions"].values()))["learning_curve"]
    moves = sorted({r["axis"] for r in first if r["axis"] not in (None, "-")})
    groups = [None] if len(moves) <= 1 else moves
    fig, axes = plt.subplots(len(groups), 2, figsize=(10, 3.5 * len(groups)), squeeze=False)
    for g, row in zip(groups, axes, strict=True):
        for c in ("fixed", "drift", "drift+gpomdp", "drift+rls"):
            if c not in results["conditions"]:
                continue
            lc = results["conditions"][c]["learning_curve"]
            if g is not None:
                lc = [r for r in lc if r["axis"] == g]
            seg = np.arange(len(lc)) + 1
            for ax, q, s in ((row[0], "reward", 1.0), (row[1], "final_error_m", 100.0)):
                mean = np.array([np.nan if r[q]["mean"] is None else r[q]["mean"] for r in lc])
                lo = np.array([np.nan if r[q]["lo"] is None else r[q]["lo"] for r in lc])
                hi = np.array([np.nan if r[q]["hi"] is None else r[q]["hi"] for r in lc])
                ax.plot(seg, s * mean, "-o", ms=3, color=_COLORS[c], label=CONDITION_LABELS[c])
                ax.fill_between(seg, s * lo, s * hi, color=_COLORS[c], alpha=0.15)
        which = "" if g is None else f" (moves along {g})"
        row[0].set_ylabel(
            "accumulated reward per segment (eq. 21)" if g is None else f"reward, moves along {g}"
        )
        row[1].set_ylabel("final error (cm)" + which)
        for ax in row:
            ax.set_xlabel("segment" if g is None else f"move along {g} (index)")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def scene_render(path: Path, log=print, task=None) -> Path | None:
    """A picture of the scene at its start pose; None (and a log line) without OpenGL."""
    from hsmmgmr.robots.cooperative import CooperativeScene
    from hsmmgmr.robots.render import OffscreenRenderer, RenderUnavailable

    try:
        sc = CooperativeScene(task)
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
    p = scene_render(out / "scene.png", log, scfg.task)
    if p is not None:
        paths.append(p)
    return paths
