"""The simulated teacher's teleoperation: the command it issues at every control tick while
the robot executes a :class:`~hsmmgmr.robots.plan.DemoPlan` (step 4 of
:mod:`hsmmgmr.robots.teacher`).
"""

from __future__ import annotations

import numpy as np

from hsmmgmr.robots.plan import DemoPlan

__all__ = [
    "CORRECTED_AXES",
    "CORRECTION_GAIN",
    "CORRECTION_LEAK",
    "CORRECTION_MAX",
    "TeleopPolicy",
    "failure_summary",
]

#: Axes (world x, y, z) along which the operator corrects the tip's deviation from the intended
#: path: everything except the press / push direction.
CORRECTED_AXES = {"button": (1.0, 1.0, 0.0), "box": (1.0, 0.0, 1.0)}
#: Operator correction: integral gain (1/s), leak time constant (s) and bound (m). A person
#: steering a teleoperated arm by eye corrects slow drifts at about 0.5-1 Hz.
CORRECTION_GAIN = 4.0
CORRECTION_LEAK = 2.0
CORRECTION_MAX = 0.05


class TeleopPolicy:
    """The teacher's command at each control tick (see the module docstring, step 4).

    Path: IK of the intended tip position plus the operator's visual correction (a leaky
    integral of the measured tip's deviation along :data:`CORRECTED_AXES`, made in free motion
    only), warm-started from the previous tick. Force: the joint offset
    ``K^-1 J(q)^T f`` that makes the spring of the impedance controller push with the intended
    force ``f`` at the measured configuration (what the operator does by moving the master arm
    past the slave in a spring-coupled teleoperation). Velocity: the planned joint velocity
    plus the rate of the correction (the force offset is not a motion). Stiffness: from the sEMG
    co-contraction at this instant and
    the Jacobian at the MEASURED configuration, as ``StiffnessMapper.from_emg`` computes it from
    the recorded file.
    """

    def __init__(self, plan: DemoPlan, mapper, panda, fs_joint: float, kind: str):
        self.plan, self.mapper, self.panda = plan, mapper, panda
        # p on the command grid exactly as StiffnessMapper.from_emg interpolates it
        self.p = np.interp(plan.time, plan.emg_time, plan.p)
        self.fs = fs_joint
        self.axes = np.asarray(CORRECTED_AXES[kind], dtype=np.float64)
        self.hold_while_pressing = kind == "button"
        self.c = np.zeros(3)
        self.q_prev = plan.q[0]
        self.offset_prev = np.zeros(7)

    def __call__(self, q, dq, t):
        plan = self.plan
        i = min(max(int(round(float(t) * self.fs)), 0), plan.time.size - 1)
        dt = 1.0 / self.fs
        x_meas, _ = self.panda.fk(q)
        J = self.panda.jacobian(q)
        k = self.mapper.from_cocontraction(self.p[i : i + 1], J[None, :3])[0]
        w = plan.press_weight[i]
        # Button: corrections are made in free motion; while pressing, the operator holds the
        # correction rather than dragging the tip across the cap against friction. Box: the
        # height and line of the push are kept throughout the push.
        gain = 1.0 - w if self.hold_while_pressing else 1.0
        err = self.axes * (plan.x_tip[i] - x_meas)
        self.c = np.clip(
            self.c + gain * dt * (CORRECTION_GAIN * err - self.c / CORRECTION_LEAK),
            -CORRECTION_MAX,
            CORRECTION_MAX,
        )
        if np.any(self.c):
            q_path = self.panda.ik(
                plan.x_tip[i] + self.c, self.q_prev, plan.R, raise_on_failure=False
            )
        else:
            q_path = plan.q[i]
        self.q_prev = q_path
        # The force offset is a force command, not a motion: its rate is not fed forward as a
        # velocity (that would fling the arm when the force is released).
        offset = q_path - plan.q[i]
        dq_cmd = plan.dq[i] + ((offset - self.offset_prev) / dt if i else 0.0)
        self.offset_prev = offset
        return q_path + w * (J[:3].T @ plan.force) / k, dq_cmd, k


def failure_summary(log) -> str:
    events = {
        k: v
        for k, v in (getattr(log, "events", {}) or {}).items()
        if isinstance(v, (bool, int, float, type(None)))
    }
    peak = float(np.max(np.linalg.norm(np.asarray(log.contact_force), axis=1)))
    return f"events {events}, peak contact force {peak:.1f} N"
