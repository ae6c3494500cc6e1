"""Figures of the tele-impedance study: a Fig. 10-like timeline per source, the force margins
and the per-condition metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from experiments.teleimpedance import commands as C
from experiments.teleimpedance import operator as O
from hsmmgmr._atomic import save_figure

COLORS = {
    "low": "C0",
    "high": "C3",
    "raw": "C1",
    "threshold": "C5",
    "fsm": "C2",
    "fsm_stable": "C8",
    "threshold_vision": "C6",
    "fsm_vision": "C4",
    "fsm_vision_stable": "C9",
}


def _timeline(out: Path, res: list, source: str, trial: int, seed: int, plt) -> str | None:
    kept = {}
    for r in res:
        if r["trial"] == trial and r["keep"] and r["source"] in (None, source):
            kept.update(r["keep"])
    if "fsm" not in kept:
        return None
    cmds = C.operator_commands(source, trial, seed)
    plan, params = cmds["plan"], cmds["params"]
    t = np.arange(cmds["a"].size) / O.EMG_FS
    fig, ax = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    ax[0].plot(t, cmds["n"], "k", lw=0.8, label="normalised amplitude n (causal)")
    ax[0].axhline(O.DELTA_ACT, color="grey", ls=":", label="delta_act")
    ax[0].fill_between(t, 0, 1, where=cmds["activated"], color="C2", alpha=0.15,
                       transform=ax[0].get_xaxis_transform(), label="EMG: activated")  # fmt: skip
    obs = cmds["vision_obs"]
    ax[0].plot(obs.t, np.where(obs.activated, 1.1, -0.1), "|", color="C4", ms=6,
               label="vision: predicted activated (top) / not (bottom)")  # fmt: skip
    ax[0].plot(t, 0.5 * cmds["temporal"] - 0.75, "C5", lw=0.8, label="EMG temporal (shifted)")
    ax[0].plot(obs.t, 0.5 * obs.temporal - 1.6, ".", color="C4", ms=3,
               label="vision temporal (shifted)")  # fmt: skip
    ax[0].set_ylabel("states")
    ax[0].legend(fontsize=6, loc="upper left", ncol=2)
    ax[1].plot(t, cmds["fsm_state"], "C2", drawstyle="steps-post", label="fsm")
    ax[1].plot(t, cmds["fsm_vision_state"] + 0.08, "C4", drawstyle="steps-post",
               label="fsm_vision")  # fmt: skip
    ax[1].set_yticks([0, 1, 2, 3], ["low", "incr.", "high", "decr."])
    ax[1].set_ylabel("FSM")
    ax[1].legend(fontsize=7)
    for c in ("low", "high", "raw", "threshold", "fsm", "threshold_vision", "fsm_vision"):
        if c in kept:
            k = kept[c]
            ax[2].plot(np.arange(k["k_z"].size) / O.EMG_FS, k["k_z"], COLORS[c], lw=0.9, label=c)
            ax[3].plot(k["time"], k["force"], COLORS[c], lw=0.9, label=c)
    ax[2].set_ylabel("z stiffness (N/m)")
    ax[2].legend(fontsize=7, ncol=2)
    ax[3].axhline(params.trigger_force, color="k", ls=":", lw=0.8, label="needed")
    ax[3].set_ylabel("contact force (N)")
    ax[3].set_xlabel("time (s)")
    ax[3].legend(fontsize=7, ncol=2)
    for a_ in ax:
        a_.axvline(plan.t_on, color="k", ls="--", lw=0.6)
        a_.axvline(plan.t_off, color="k", ls="--", lw=0.6)
    fig.suptitle(
        f"trial {trial} ({plan.scenario}), operator EMG: {source}; button "
        f"{params.trigger_force:.0f} N, depth {100 * params.press_depth:.1f} cm, "
        f"{100 * params.speed:.1f} cm/s",
        fontsize=9,
    )
    fig.tight_layout()
    name = f"fig10_timeline_{source}.png"
    save_figure(fig, out / name, dpi=110)
    plt.close(fig)
    return name


def make_figures(out: Path, res: list, results: dict, cfg) -> list[str]:
    """``fig10_timeline_<source>.png`` (states, FSM, commands, force of trial 3, a 'burst'
    trial), ``force_margin.png`` (static force against the needed force per trial) and
    ``metrics.png`` (per-condition means with 95 % intervals)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    trial = 3 if cfg.trials > 3 else 0
    for source in cfg.sources:
        n = _timeline(out, res, source, trial, cfg.seed, plt)
        if n:
            names.append(n)
    trials = results["per_trial"]
    fig, axes = plt.subplots(1, len(cfg.sources), figsize=(5 * len(cfg.sources), 4.2),
                             sharey=True, squeeze=False)  # fmt: skip
    axes = axes[0]
    for ax, src in zip(axes, cfg.sources, strict=True):
        for c in ("high", "threshold", "fsm", "fsm_vision"):
            ts = [t for t in trials if t["condition"] == c and t["source"] in ("none", src)]
            x = [t["needed_force_n"] for t in ts]
            y = [t["static_force_n"] for t in ts]
            ok = [t["success"] for t in ts]
            ax.scatter(x, y, s=14, c=COLORS[c], marker="o", label=c, alpha=0.7)
            ax.scatter([a for a, o in zip(x, ok, strict=True) if not o],
                       [b for b, o in zip(y, ok, strict=True) if not o],
                       s=40, facecolors="none", edgecolors="k", lw=0.6)  # fmt: skip
        lim = [20, 60]
        ax.plot(lim, lim, "k:", lw=0.8)
        ax.set_xlabel("needed (trigger) force (N)")
        ax.set_title(f"source {src} (black ring: not pressed)", fontsize=9)
    axes[0].set_ylabel("static force held (N)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out / "force_margin.png", dpi=110)
    plt.close(fig)
    names.append("force_margin.png")
    conds = results["conditions"]
    keys = list(conds)
    fig, ax = plt.subplots(1, 4, figsize=(15, 4))
    for j, (metric, label) in enumerate(
        (
            ("success", "success rate"),
            ("free_motion_kz_n_per_m", "free-motion k_z (N/m)"),
            ("reaction_delay_s", "reaction delay (s)"),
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
            ax[j].bar(i, m, color=COLORS[c["condition"]], alpha=0.8)
            ax[j].errorbar(i, m, yerr=[[m - lo], [hi - m]], color="k", capsize=2)
        ax[j].set_xticks(range(len(keys)), keys, rotation=70, fontsize=6)
        ax[j].set_title(label, fontsize=9)
    fig.tight_layout()
    save_figure(fig, out / "metrics.png", dpi=110)
    plt.close(fig)
    names.append("metrics.png")
    return names
