"""Figures of the study, like the paper's figs. 6-10, plus success rates and a scene render.

- ``fig6_joint_angles.png``: demonstrated joint angles (grey) and the commanded ``q_cmd`` of the
  proposed method (condition 3, trial 0).
- ``fig7_stiffness.png`` (button) / ``fig9_stiffness.png`` (box): stiffness of the paper's joint
  (and of the joint whose demonstrated stiffness varies most) versus (a) its angle and (b) time:
  demonstrations (from sEMG) and the commanded stiffness of conditions 2a (DMP), 2b (GMM) and
  3 (HSMM) in trial 0.
- ``fig8_position_force.png`` / ``fig10_position_force.png``: measured end-effector position and
  contact force on the task axis (z for the button, y for the box) in trial 0, one row per
  condition group (the paper's conditions, condition 1's sweep, the hold, the tracking
  reproduction), with the demonstrations in grey.
- ``success_rates.png``: success per condition with the 95 % interval and a legend of the
  condition codes.

Trials are numbered from 0, as in the console, ``results.json`` and the CSV tables. Every
legend lies outside the panels' data (tests/experiments/test_figures.py checks the bounding
boxes): figs. 6, 7 and 9 draw the same lines in every panel and have one legend below them,
figs. 8 and 10 one per row right of the force panel, the success rates one right of the bars.
- ``scene.png``: an offscreen render of the scene (skipped with a note when no GL backend).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from experiments.tasks import make_task, paper_joint, task_axis
from hsmmgmr._atomic import save_figure

COLORS = {"1": "k", "const": "C5", "2a": "C0", "2b": "C2", "3": "C3", "4": "C1", "high": "C4"}
#: Line style of a variant suffix (a base condition's lines are solid, condition 4's dashed).
LINESTYLES = {"": "-", "low": "-.", "hold": ":"}
#: Bar hatch of a variant (success_rates.png).
HATCHES = {"": "", "low": "..", "lqt": "--", "hold": "//"}
DEMO_COLOR = "0.65"


def style(name: str) -> dict:
    """Matplotlib line keywords of a condition: colour of its base condition (``1x3-low`` ->
    ``1``), dashed for 4 (it lies on 3 in free motion: both stay visible), dotted for
    ``-hold``, dash-dotted for ``-low``, thinner for the gain sweep."""
    base, _, suffix = name.partition("-")
    sweep = base.startswith("1x")
    color = COLORS.get("1" if sweep else base, "k")
    ls = "--" if base == "4" else LINESTYLES.get(suffix, "-")
    return {
        "color": color,
        "ls": ls,
        "lw": 0.9 if sweep else 1.4,
        "zorder": 3 if base == "4" else 2,
    }


def _title(fig, text: str) -> None:
    """A suptitle wrapped to the figure's width (a long title is otherwise cut at the edges
    of a narrow figure)."""
    width_in = fig.get_size_inches()[0]
    fig.suptitle(textwrap.fill(text, width=max(30, int(width_in * 9.5))), fontsize=11)


def _demo_lines(ax, xs, ys, label: bool = True) -> None:
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        name = "demonstrations" if i == 0 and label else None
        ax.plot(x, y, color=DEMO_COLOR, lw=0.8, label=name)


def joint_angle_figure(task: str, n_joints: int, refs, ex3, fig_no: str = "6"):
    """Fig. 6: demonstrated angles and condition 3's commanded and measured angles, trial 0;
    one panel per joint, each with its legend."""
    plt = _plt()
    ncols = min(4, n_joints)
    nrows = -(-n_joints // ncols)
    fig, axes = plt.subplots(
        nrows,
        ncols,
        figsize=(max(8.0, 3.0 * ncols), 2.6 * nrows + 0.9),
        squeeze=False,
        layout="constrained",
    )
    for j, ax in enumerate(axes.ravel()):
        if j >= n_joints:
            ax.set_visible(False)
            continue
        _demo_lines(ax, refs.time, [q[:, j] for q in refs.q])
        if ex3 is not None:
            t = ex3.time - ex3.time[0]
            ax.plot(t, ex3.q_cmd[:, j], color=COLORS["3"], lw=1.6, label="q_cmd (3)")
            ax.plot(t, ex3.q[:, j], color=COLORS["3"], lw=0.8, ls="--", label="q (3)")
        ax.set_title(f"joint {j + 1}", fontsize=10)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("rad")
    # every panel draws the same three kinds of line: one legend, below the panels (outside
    # the data of all of them)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncols=3)
    _title(fig, f"{task}: demonstrated and commanded joint angles, trial 0 (fig. {fig_no})")
    return fig


def stiffness_figure(task: str, refs, examples, joints, fig_no: str = "7"):
    """Fig. 7 / 9: stiffness of ``joints`` (0-based) against the joint angle and against time:
    demonstrations (from sEMG) and conditions 2a, 2b, 3 in trial 0."""
    plt = _plt()
    fig, axes = plt.subplots(
        len(joints),
        2,
        figsize=(10, 3.4 * len(joints) + 0.8),
        squeeze=False,
        layout="constrained",
    )
    for row, jj in enumerate(joints):
        a1, a2 = axes[row]
        _demo_lines(a1, [q[:, jj] for q in refs.q], [k[:, jj] for k in refs.k])
        _demo_lines(a2, refs.time, [k[:, jj] for k in refs.k])
        for c, lab in (("2a", "DMP (2a)"), ("2b", "GMM (2b)"), ("3", "HSMM (3)")):
            ex = examples.get(c)
            if ex is None:
                continue
            a1.plot(ex.q[:, jj], ex.k[:, jj], label=lab, **style(c))
            a2.plot(ex.time - ex.time[0], ex.k[:, jj], label=lab, **style(c))
        a1.set_xlabel(f"q{jj + 1} [rad]")
        a2.set_xlabel("t [s]")
        for a in (a1, a2):
            a.set_ylabel(f"k{jj + 1} [Nm/rad]")
    # the same lines in every panel: one legend, below the panels (outside their data)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncols=4)
    _title(
        fig,
        f"{task}: demonstrated (from sEMG) and commanded stiffness, trial 0, joint"
        f"{'s' if len(joints) > 1 else ''} {', '.join(str(j + 1) for j in joints)} (fig. {fig_no})",
    )
    return fig


#: The condition groups of fig. 8 / 10, one row each (a group is drawn when one of its
#: conditions ran); a condition may appear in two groups (3 is the reference of two).
GROUPS = (
    ("the paper's conditions", ("1", "const", "2a", "2b", "3", "4", "high")),
    ("condition 1's gain sweep", ("1", "1x3", "1x10", "1-low", "1x3-low", "1x10-low")),
    ("under the hold", ("2a-hold", "2b-hold", "3-hold", "3-lqt-hold")),
    ("tracking reproduction (LQT) vs eq. 20", ("3", "3-lqt", "4", "4-lqt")),
)
_GROUP_STYLES = ("-", "--", "-.", ":")


def position_force_figure(task: str, refs, examples, axis: int, fig_no: str = "8"):
    """Fig. 8 / 10: measured end-effector position and contact force on the task axis in trial
    0, one row per condition group (:data:`GROUPS`) with the demonstrations in grey; within a
    row every condition has its own colour and line style, the legend is outside the data, and
    a column shares its y-range so the rows compare at a glance."""
    plt = _plt()
    ax_name = "xyz"[axis]
    groups = [(g, [c for c in names if c in examples]) for g, names in GROUPS]
    groups = [(g, cs) for g, cs in groups if cs]
    rest = [c for c in examples if not any(c in cs for _, cs in groups)]
    if rest:
        groups.append(("other", rest))
    fig, axes = plt.subplots(
        len(groups),
        2,
        figsize=(13, 2.7 * len(groups) + 0.8),
        sharex=True,
        sharey="col",
        squeeze=False,
        layout="constrained",
    )
    for (gname, cs), (a1, a2) in zip(groups, axes, strict=True):
        # one legend a row, beside the force panel (the position panel's lines are the same)
        _demo_lines(a1, refs.time, [p[:, axis] for p in refs.ee_pos], label=False)
        _demo_lines(a2, refs.time, [f[:, axis] for f in refs.force])
        for i, c in enumerate(cs):
            ex = examples[c]
            t = ex.time - ex.time[0]
            kw = {"color": f"C{i % 10}", "ls": _GROUP_STYLES[i % 4], "lw": 1.4}
            a1.plot(t, ex.ee_pos[:, axis], **kw)
            a2.plot(t, ex.contact_force[:, axis], label=c, **kw)
        a1.set_ylabel(f"end-effector {ax_name} [m]")
        a2.set_ylabel(f"contact force f{ax_name} [N]")
        a1.set_title(gname, fontsize=9, loc="left")
        a2.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    # One-sample impact peaks would set the force column's range and flatten every press;
    # the range covers 99.5 % of the samples drawn (and the demonstrations), the clipped
    # peaks are named in the panels' titles.
    drawn = [
        ex.contact_force[:, axis]
        for cs in (g[1] for g in groups)
        for ex in (examples[c] for c in cs)
    ] + [f[:, axis] for f in refs.force]
    allf = np.concatenate(drawn)
    lo, hi = np.percentile(allf, [0.25, 99.75])
    pad = 0.15 * max(hi - lo, 1.0)
    lo, hi = lo - pad, hi + pad
    for (_, cs), (_, a2) in zip(groups, axes, strict=True):
        peaks = [
            (c, float(v)) for c in cs for v in (examples[c].contact_force[:, axis].min(),) if v < lo
        ] + [
            (c, float(v)) for c in cs for v in (examples[c].contact_force[:, axis].max(),) if v > hi
        ]
        if peaks:
            a2.set_title(
                "beyond the axis: " + ", ".join(f"{c} {v:.0f} N" for c, v in peaks),
                fontsize=8,
                loc="left",
            )
    axes[0, 1].set_ylim(lo, hi)
    for a in axes[-1]:
        a.set_xlabel("t [s]")
    _title(fig, f"{task}: measured position and force, trial 0 (fig. {fig_no})")
    return fig


def success_figure(task: str, results):
    """Success per condition with its 95 % Wilson interval; bars coloured by base condition,
    hatched for the variants, and a legend that says what each code is."""
    from matplotlib.patches import Patch

    from experiments.report import legend_entries

    plt = _plt()
    conds = list(results["conditions"])
    rates = [results["conditions"][c]["success_rate"] for c in conds]
    lo = [results["conditions"][c]["success_ci95"][0] for c in conds]
    hi = [results["conditions"][c]["success_ci95"][1] for c in conds]
    fig, ax = plt.subplots(figsize=(max(7.0, 0.55 * len(conds) + 5.5), 3.8), layout="constrained")
    x = np.arange(len(conds))
    for xi, c, r in zip(x, conds, rates, strict=True):
        st = style(c)
        ax.bar(
            xi,
            r,
            color=st["color"],
            # every variant adds its hatch: 3-lqt-hold is the tracker ("--") and a hold ("//")
            hatch="".join(HATCHES.get(v, "") for v in c.split("-")[1:]),
            edgecolor="k",
            lw=0.5,
        )
    ax.errorbar(
        x,
        rates,
        yerr=[np.subtract(rates, lo), np.subtract(hi, rates)],
        fmt="none",
        ecolor="k",
        capsize=4,
    )
    ax.set_xticks(x, conds, rotation=45, ha="right")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    handles = []
    for code, text in legend_entries(conds, task):
        if code.startswith("-"):
            h = Patch(facecolor="w", edgecolor="k", hatch=HATCHES[code[1:]])
        else:
            h = Patch(facecolor=style("1" if code == "1xN" else code)["color"], edgecolor="k")
        handles.append((h, f"{code}: {text}"))
    ax.legend(*zip(*handles, strict=True), fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1))
    n = sorted({results["conditions"][c]["trials"] for c in conds})
    trials = str(n[0]) if len(n) == 1 else f"{n[0]}-{n[-1]}"
    _title(fig, f"{task}: success over {trials} randomised trials per condition (95 % Wilson)")
    return fig


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def make_figures(out, cfg, skill, demos, ks, refs, examples, policies, results) -> list[Path]:
    """Write all figures into ``out``; returns their paths (see module docstring)."""

    plt = _plt()
    out = Path(out)
    paths = []
    axis = task_axis(cfg.task)
    joint = paper_joint(cfg.task)
    n6, n7, n8 = ("6", "7", "8") if cfg.task == "button" else ("6", "9", "10")

    ex3 = examples.get("3")

    def save(fig, name):
        paths.append(out / name)
        save_figure(fig, paths[-1], dpi=80)
        plt.close(fig)

    save(joint_angle_figure(cfg.task, skill.n_joints_, refs, ex3, n6), f"fig{n6}_joint_angles.png")
    # the joint standing for the paper's, and the joint whose demonstrated stiffness varies
    # most (if different)
    ranges = np.max([np.ptp(k, axis=0) for k in refs.k], axis=0)
    joints = [joint] + ([int(np.argmax(ranges))] if int(np.argmax(ranges)) != joint else [])
    save(stiffness_figure(cfg.task, refs, examples, joints, n7), f"fig{n7}_stiffness.png")
    save(position_force_figure(cfg.task, refs, examples, axis, n8), f"fig{n8}_position_force.png")
    save(success_figure(cfg.task, results), "success_rates.png")

    q_show = None
    if ex3 is not None and len(ex3.q):
        q_show = ex3.q[int(np.argmax(ex3.force_norm))]  # the moment of the largest force
    p = render_scene(out / "scene.png", cfg.task, q=q_show)
    if p is not None:
        paths.append(p)
    return paths


def render_scene(path: Path, task_name: str, q=None) -> Path | None:
    """Offscreen render of the task's scene at ``q``; None (with a printed note) without GL."""
    try:
        from hsmmgmr.robots.render import render_scene_png
    except Exception as exc:  # noqa: BLE001 - the renderer module is optional here
        print(f"[{task_name}] scene render skipped: {exc.__class__.__name__}: {exc}")
        return None

    try:
        render_scene_png(make_task(task_name), path, q=q)
    except Exception as exc:  # noqa: BLE001 - no GL backend is not an error of the study
        msg = str(exc).splitlines()[0][:200] if str(exc) else ""
        print(f"[{task_name}] scene render skipped: {exc.__class__.__name__}: {msg}")
        return None
    return Path(path)
