"""Figures of the reach study (seed Figs. 2, 7-8, 10, 11)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from experiments.reach.config import CENTRE, FS_EMG
from hsmmgmr._atomic import save_figure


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
    for i, (n, y) in enumerate(yhat.items()):
        axes[3].plot(tt[::10], y[:, 3], color=f"C{i}", lw=0.7, label=n)
        axes[3].axhline(tr["thresholds"][n], color=f"C{i}", ls=":", lw=0.8)
    axes[3].set_ylabel("grasp\n(: thresholds)")
    axes[3].set_xlabel("training time [s]")
    axes[3].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out / "training.png", dpi=110)
    plt.close(fig)
    names.append("training.png")
    return names


