"""Make the pictures of docs/robots.md (run by hand; needs an OpenGL backend, e.g. EGL).

    python docs/make_robot_figures.py

Writes docs/figures/robots_button.png, robots_box.png, robots_button_press.gif,
robots_box_push.gif (offscreen MuJoCo renders of the scenes and of scripted rollouts) and
robots_button_stiffness.png (contact force and cap depth of the same scripted press executed
with the K_max and the K_min presets).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hsmmgmr._atomic import save_figure
from hsmmgmr.robots.panda import TIP_RADIUS, Panda  # noqa: E402
from hsmmgmr.robots.render import render_rollout, render_scene_png  # noqa: E402
from hsmmgmr.robots.rollout import rollout, trajectory_policy  # noqa: E402
from hsmmgmr.robots.scenes import BoxTask, ButtonTask  # noqa: E402

OUT = Path(__file__).resolve().parent / "figures"
K_MAX_BUTTON = np.array([80, 80, 80, 60, 30, 20, 10.0])
K_MAX_BOX = np.array([100, 90, 80, 60, 30, 20, 10.0])
K_MIN = np.array([10, 10, 10, 10, 1, 1, 0.5])
R_DOWN = np.diag([1.0, -1.0, -1.0])


def scripted(panda, task, contact, force, k_design, t_app=2.0, t_push=1.5, t_back=1.5):
    """Approach along a straight line, push with a joint offset K^-1 J^T f, retract."""
    p0, _ = panda.fk(task.q_start)
    s = np.linspace(0.0, 1.0, 21)
    sm = 10 * s**3 - 15 * s**4 + 6 * s**5
    q_path = panda.ik_path(p0 + (contact - p0) * sm[:, None], task.q_start, R=R_DOWN)
    dq = panda.static_deflection(q_path[-1], k_design, force)
    q_push = q_path[-1] + dq * sm[1:, None]
    hold = 1.0
    times = np.r_[
        t_app * s,
        t_app + t_push * s[1:],
        t_app + t_push + hold + t_back * s,
    ]
    Q = np.vstack([q_path, q_push, q_push[-1], q_path[::-1][1:]])
    return times, Q


def main() -> None:
    OUT.mkdir(exist_ok=True)
    panda = Panda()
    button, box = ButtonTask(), BoxTask()
    render_scene_png(button, OUT / "robots_button.png", width=640, height=480)
    render_scene_png(box, OUT / "robots_box.png", width=640, height=480)

    top = np.array(button.button_pos) + [0, 0, TIP_RADIUS]
    times, Q = scripted(panda, button, top, [0, 0, -12.0], K_MAX_BUTTON)
    logs = {}
    for name, k in (("K_max", K_MAX_BUTTON), ("K_min", K_MIN)):
        logs[name] = rollout(button, trajectory_policy(times, Q, k), duration=times[-1] + 0.5)
    render_rollout(
        button,
        logs["K_max"],
        OUT / "robots_button_press.gif",
        fps=8,
        width=240,
        height=180,
        camera="close",
    )
    fig, ax = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    for name, log in logs.items():
        ax[0].plot(
            log.time, -log.contact_force[:, 2], label=f"{name}: triggered={log.events['triggered']}"
        )
        ax[1].plot(log.time, (button.button_height - log.object_pos[:, 2]) * 1e3, label=name)
    ax[0].axhline(button.trigger_force, color="k", ls=":", lw=1, label="operating force 8 N")
    ax[1].axhline(button.trigger_depth * 1e3, color="k", ls=":", lw=1, label="trigger depth")
    ax[0].set_ylabel("push force -f_z [N]")
    ax[1].set_ylabel("cap depth [mm]")
    ax[1].set_xlabel("time [s]")
    ax[0].legend(fontsize=8)
    ax[1].legend(fontsize=8)
    ax[0].set_title("Same scripted press (12 N at K_max), two stiffness presets")
    fig.tight_layout()
    save_figure(fig, OUT / "robots_button_stiffness.png", dpi=100)
    plt.close(fig)

    x, y, _ = box.box_start
    face = np.array([x, y - box.box_size[1] / 2 - TIP_RADIUS, box.box_size[2] / 2])
    p0, _ = panda.fk(box.q_start)
    s = np.linspace(0.0, 1.0, 21)
    sm = 10 * s**3 - 15 * s**4 + 6 * s**5
    q_app = panda.ik_path(p0 + (face - p0) * sm[:, None], box.q_start, R=R_DOWN)
    # Push: the command moves 0.15 m along +y, offset by K^-1 J^T f for f = 15 N along +y.
    line = face + np.outer(sm, [0.0, 0.15, 0.0])
    q_line = panda.ik_path(line, q_app[-1], R=R_DOWN)
    dq = panda.static_deflection(q_app[-1], K_MAX_BOX, [0.0, 15.0, 0.0])
    q_push = q_line + dq * np.minimum(1.0, 4 * s)[:, None]
    times_b = np.r_[2.0 * s, 2.0 + 5.0 * s[1:]]
    Q_b = np.vstack([q_app, q_push[1:]])
    log = rollout(box, trajectory_policy(times_b, Q_b, K_MAX_BOX), duration=times_b[-1] + 1.0)
    render_rollout(box, log, OUT / "robots_box_push.gif", fps=8, width=240, height=180)
    print("box in target:", log.events["box_in_target"], "dy", log.events["box_displacement"])
    print(
        "button K_max triggered:",
        logs["K_max"].events["triggered"],
        "K_min:",
        logs["K_min"].events["triggered"],
    )


if __name__ == "__main__":
    main()
