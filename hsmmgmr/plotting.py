"""Figures of a trained skill with its demonstrations (``hsmmgmr plot``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")  # files only; no display needed
import matplotlib.pyplot as plt  # noqa: E402

from hsmmgmr._atomic import save_figure  # noqa: E402
from hsmmgmr.policies import reproduce_kinematic  # noqa: E402
from hsmmgmr.preprocess import resample_uniform  # noqa: E402

__all__ = ["plot_skill", "FIGURES"]

#: The files :func:`plot_skill` writes into its folder.
FIGURES = ("joint_angles.png", "stiffness_vs_angle.png", "stiffness_vs_time.png")


def _save(fig, path: Path) -> None:
    """Write a figure atomically (a failed save keeps the previous figure) and close it."""
    try:
        save_figure(fig, path, dpi=90)
    finally:
        plt.close(fig)


def plot_skill(
    skill,
    times: Sequence[np.ndarray],
    qs: Sequence[np.ndarray],
    ks: Sequence[np.ndarray],
    out_dir: str | Path,
    joints: Sequence[int] | None = None,
    q0: np.ndarray | None = None,
) -> list[Path]:
    """Figures of a skill with its demonstrations (like the paper's figs. 6, 7 and 9).

    Writes ``joint_angles.png`` (demonstrated angles and the kinematic reproduction over time),
    ``stiffness_vs_angle.png`` and ``stiffness_vs_time.png`` (demonstrated stiffness, the
    HSMM-GMR stiffness along each demonstration's angles, and along the reproduction).

    Parameters
    ----------
    skill : fitted :class:`hsmmgmr.skill.Skill`.
    times, qs, ks : the demonstrations (M arrays (T_m,), (T_m, J), (T_m, J)).
    out_dir : folder (created).
    joints : 0-based joints to plot; None -> all.
    q0 : start of the reproduction; None -> the skill's mean start pose.

    Returns
    -------
    list of the written paths.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    J = skill.n_joints_
    joints = list(range(J)) if joints is None else [int(j) for j in joints]
    for j in joints:
        if not 0 <= j < J:
            raise ValueError(f"joint {j + 1} out of range 1..{J}")
    rep = reproduce_kinematic(skill, skill.q_start_ if q0 is None else q0)
    learned = []
    for t, q in zip(times, qs, strict=True):
        t_u, q_u = resample_uniform(t, q, skill.dt_)
        # clipped to the demonstrated range, as the policies command it
        k_u = np.clip(skill.regress_stiffness(q_u), skill.k_min_, skill.k_max_)
        learned.append((t_u - t_u[0], q_u, k_u))
    ncol = min(4, len(joints))
    nrow = int(np.ceil(len(joints) / ncol))
    paths = []

    def grid(title):
        fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 2.6 * nrow), squeeze=False)
        fig.suptitle(title)
        for ax in axes.ravel()[len(joints) :]:
            ax.set_visible(False)
        return fig, axes.ravel()

    fig, axes = grid("Joint angles: demonstrations (grey) and HSMM-GMR reproduction")
    for ax, j in zip(axes, joints, strict=False):
        for t, q in zip(times, qs, strict=True):
            ax.plot(np.asarray(t) - t[0], np.asarray(q)[:, j], color="0.6", lw=0.8)
        ax.plot(rep["time"], rep["q"][:, j], color="C0", lw=1.8)
        ax.set_title(f"joint {j + 1}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("q [rad]")
    fig.tight_layout()
    paths.append(out / "joint_angles.png")
    _save(fig, paths[-1])

    for kind in ("angle", "time"):
        fig, axes = grid(
            f"Stiffness vs {kind}: demonstrations (grey), HSMM-GMR along each demo (thin), "
            "reproduction (bold)"
        )
        for ax, j in zip(axes, joints, strict=False):
            for (t, q, k), (tl, ql, kl) in zip(
                zip(times, qs, ks, strict=True), learned, strict=True
            ):
                x = np.asarray(q)[:, j] if kind == "angle" else np.asarray(t) - t[0]
                ax.plot(x, np.asarray(k)[:, j], color="0.6", lw=0.8)
                xl = ql[:, j] if kind == "angle" else tl
                ax.plot(xl, kl[:, j], color="C1", lw=0.7, alpha=0.8)
            xr = rep["q"][:, j] if kind == "angle" else rep["time"]
            ax.plot(xr, rep["k"][:, j], color="C3", lw=1.8)
            ax.set_title(f"joint {j + 1}")
            ax.set_xlabel("q [rad]" if kind == "angle" else "t [s]")
            ax.set_ylabel("k [Nm/rad]")
        fig.tight_layout()
        paths.append(out / f"stiffness_vs_{kind}.png")
        _save(fig, paths[-1])
    return paths
