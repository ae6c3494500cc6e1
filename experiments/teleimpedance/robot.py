"""Robot side of the tele-impedance study: the e-stop task, its per-trial randomisation, the
pre-programmed path and the policy that turns a z-stiffness command into joint commands.

Units: m, s, N, N/m, rad, Nm/rad. Every choice and its reason: docs/teleimpedance.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hsmmgmr.emg.stiffness import PRESETS, StiffnessLimits, clamp_stiffness, robot_joint_stiffness
from hsmmgmr.robots.controller import LIBFRANKA_K_GAINS

#: Seed 000: 5 cm/s downwards, start about 20 cm above the button (the nominal task).
SPEED = 0.05
HEIGHT = 0.20
#: libfranka examples/cartesian_impedance_control.cpp: translational 150 N/m, rotational
#: 10 Nm/rad (its compliant example); examples_common.cpp setDefaultBehavior: Cartesian
#: impedance 3000 N/m translational (the stiff internal default).
K_LOW = 150.0
K_ROT = 10.0
K_HIGH = 3000.0
#: Joint clamp: the paper's K_min (button preset) and libfranka's joint-impedance gains.
LIMITS = StiffnessLimits(k_min=PRESETS["button"].k_min, k_max=LIBFRANKA_K_GAINS)
#: The nominal task's path presses this far below the contact point, as a multiple of the
#: button's force at the high stiffness: depth = PRESS_MARGIN * F_trigger / K_HIGH (2 cm).
PRESS_MARGIN = 1.5
#: IDEC AB6E emergency stop (datasheet): push-to-lock operating force 10.5 N, minimum force
#: for the direct opening action 40 N, operator stroke 4.5 mm, button 30/40 mm, 13/16 g.
ESTOP = {
    "spring_preload": 10.5,
    "trigger_force": 40.0,
    "trigger_depth": 0.0040,
    "travel": 0.0045,
    "cap_radius": 0.020,
    "cap_mass": 0.016,
    "cap_protrusion": 0.010,
    "trigger_force_source": "IDEC AB6E emergency stop switch datasheet: operating force push "
    "to lock 10.5 N, minimum force for direct opening action 40 N, operator stroke 4.5 mm, "
    "40 mm button 16 g",
}
#: Per-trial task ranges (uniform), fixed before any run of the randomised study; reasons in
#: docs/teleimpedance.md. Forces N, depth m, speed m/s, offset m.
TASK_RANGES = {
    "trigger_force_n": (30.0, 50.0),  # +-25 % about the AB6E's 40 N
    "spring_preload_n": (5.0, 15.0),  # +-50 % about its 10.5 N
    "press_depth_m": (0.01, 0.04),  # programmed 1-4 cm below the expected contact
    "speed_m_per_s": (0.03, 0.07),  # +-40 % about the seed's 5 cm/s
    "button_offset_m": (-0.005, 0.005),  # the button's unknown x, y offset from the path
}
#: MuJoCo's soft friction lets a stuck contact creep (docs/teleimpedance.md, "creep"): the
#: study's scenes run the noslip solver so that static friction holds.
NOSLIP_ITERATIONS = 20
#: Time the operator keeps gripping after the robot's reference has reached its depth (or
#: after the own onset, if later), s.
HOLD_AFTER_PRESS_S = (1.0, 2.0)
#: The rollout ends this long after the operator's release, s.
AFTER_RELEASE_S = 1.5


@dataclass(frozen=True)
class TaskParams:
    """One trial's button and path (the program knows ``press_depth`` and ``speed``, not the
    button's forces or offset)."""

    trigger_force: float  # N, spring force at the trigger depth
    spring_preload: float  # N, spring force at rest
    press_depth: float  # m, path end below the expected contact point
    speed: float  # m/s, approach and press speed
    button_xy: tuple[float, float]  # m, the button's offset from the programmed path

    @property
    def contact_time(self) -> float:
        """Nominal contact time, s: ``HEIGHT / speed``."""
        return HEIGHT / self.speed

    @property
    def press_end_time(self) -> float:
        """Time the reference reaches ``press_depth``, s."""
        return self.contact_time + self.press_depth / self.speed

    @property
    def commanded_force_high(self) -> float:
        """Static force the path commands at ``K_HIGH`` at full depth, N."""
        return K_HIGH * self.press_depth

    def asdict(self) -> dict:
        return dataclasses.asdict(self)


def nominal_task_params() -> TaskParams:
    """The fixed task of the first version: 40 N / 10.5 N e-stop, 2 cm, 5 cm/s, no offset."""
    return TaskParams(
        trigger_force=ESTOP["trigger_force"],
        spring_preload=ESTOP["spring_preload"],
        press_depth=PRESS_MARGIN * ESTOP["trigger_force"] / K_HIGH,
        speed=SPEED,
        button_xy=(0.0, 0.0),
    )


def task_params(trial: int, seed: int) -> TaskParams:
    """Trial ``trial``'s task, uniform over :data:`TASK_RANGES` (seeded per trial)."""
    rng = np.random.default_rng([seed, 7919, trial])
    r = TASK_RANGES
    xy = rng.uniform(*r["button_offset_m"], size=2)
    return TaskParams(
        trigger_force=float(rng.uniform(*r["trigger_force_n"])),
        spring_preload=float(rng.uniform(*r["spring_preload_n"])),
        press_depth=float(rng.uniform(*r["press_depth_m"])),
        speed=float(rng.uniform(*r["speed_m_per_s"])),
        button_xy=(float(xy[0]), float(xy[1])),
    )


@lru_cache(maxsize=1)
def _panda():
    from hsmmgmr.robots.panda import Panda

    return Panda()


@lru_cache(maxsize=1)
def path_geometry() -> tuple[np.ndarray, np.ndarray]:
    """Distance travelled (K,) m and joint knots (K, 7) of the vertical path: IK at 5 mm steps
    from 20 cm above the nominal contact point down to it, hand pointing down."""
    from hsmmgmr.robots.panda import TIP_RADIUS
    from hsmmgmr.robots.scenes import ButtonTask

    panda = _panda()
    x, y, z = ButtonTask().button_pos
    zc = z + TIP_RADIUS
    z_knots = np.linspace(zc + HEIGHT, zc, int(round(HEIGHT / 0.005)) + 1)
    R = np.diag([1.0, -1.0, -1.0])
    q0 = panda.ik([x, y, z_knots[0]], ButtonTask().q_start, R, posture_gain=0.1)
    Q = panda.ik_path([[x, y, zz] for zz in z_knots], q0, R)
    return z_knots[0] - z_knots, Q


def estop_task(params: TaskParams, duration: float):
    """The e-stop :class:`~hsmmgmr.robots.scenes.ButtonTask` of ``params`` (the geometry of
    :data:`ESTOP`, its forces from ``params``), shifted by ``params.button_xy``."""
    from hsmmgmr.robots.scenes import ButtonTask

    base = ButtonTask()
    x, y, z = base.button_pos
    geo = {k: v for k, v in ESTOP.items() if k not in ("spring_preload", "trigger_force")}
    return ButtonTask(
        button_pos=(x + params.button_xy[0], y + params.button_xy[1], z),
        q_start=tuple(path_geometry()[1][0]),
        duration=float(duration),
        spring_preload=float(params.spring_preload),
        trigger_force=float(params.trigger_force),
        **geo,
    )


def study_scene(task, noslip: bool = True):
    """The task's MuJoCo scene, with the noslip solver (:data:`NOSLIP_ITERATIONS`) unless
    ``noslip`` is False (MuJoCo's soft friction, the first version's physics)."""
    from hsmmgmr.robots.scenes import make_scene

    scene = make_scene(task)
    scene.model.opt.noslip_iterations = NOSLIP_ITERATIONS if noslip else 0
    return scene


def joint_stiffness(jacobian: np.ndarray, k_z: float) -> np.ndarray:
    """Joint stiffness (7,) Nm/rad of the Cartesian stiffness ``diag(K_LOW, K_LOW, k_z)`` N/m
    and ``K_ROT`` Nm/rad: ``diag(J_v^T K_v J_v) + diag(J_w^T K_w J_w)`` (eq. 23 with the
    rotational rows), clamped to :data:`LIMITS`."""
    k = robot_joint_stiffness(np.diag([K_LOW, K_LOW, float(k_z)]), jacobian)
    jw = jacobian[3:]
    k = k + K_ROT * np.einsum("ai,ai->i", jw, jw)
    return clamp_stiffness(k, LIMITS)


#: The hand points down (world frame), the press's orientation reference.
R_DOWN = np.diag([1.0, -1.0, -1.0])
#: How the press below the contact point is commanded (TeleImpedancePolicy ``press``).
PRESS_MODES = ("cartesian", "joint")


class TeleImpedancePolicy:
    """Pre-programmed path plus a z-stiffness timeline (zero-order hold at the EMG rate).

    Above the contact point ``q_cmd`` follows the IK path at ``params.speed``. Below it the
    Cartesian reference ``p_ref`` keeps going down at that speed to ``params.press_depth``
    below the programmed contact point ``p_c``, and the joint command makes the joint
    springs exert a Cartesian spring's force:

    - ``press="cartesian"`` (the study): ``q_cmd = q + K_j^-1 J(q)^T f`` with the Cartesian
      spring at the *measured* pose, ``f = [K_v (p_ref - p); K_ROT log(R_down R^T)]``,
      ``K_v = diag(K_LOW, K_LOW, k_z)``: at every policy tick the joint springs' torque is
      exactly ``J^T f`` (no x-z coupling from the diagonal joint stiffness); ``dq_cmd`` is the
      reference's joint velocity ``J^+ (0, 0, -speed, 0, 0, 0)`` while it moves;
    - ``press="joint"`` (the first version): ``q_cmd = q_c + K_j^-1 J^T (0, 0, -k_z depth)``
      at the *programmed* contact posture ``q_c``; the torque is then ``J^T f + K_j (q_c - q)``,
      whose second term turns the probe's vertical deflection into a lateral force through the
      diagonal joint stiffness (13-15 N at 34 N normal, docs/teleimpedance.md, "creep").

    Parameters
    ----------
    k_z : ndarray, shape (N,)
        z stiffness command, N/m, sample ``i`` valid on ``[i / fs, (i + 1) / fs)``.
    fs : float
        Rate of ``k_z``, Hz.
    params : TaskParams
        The trial's path (speed, depth).
    press : {"cartesian", "joint"}
    """

    def __init__(
        self, k_z: np.ndarray, fs: float, params: TaskParams, press: str = "cartesian"
    ) -> None:
        if press not in PRESS_MODES:
            raise ValueError(f"press must be one of {PRESS_MODES}, got {press!r}")
        self.press = press
        self.k_z = np.asarray(k_z, dtype=np.float64)
        self.fs = float(fs)
        s, self.Q = path_geometry()
        self.speed = float(params.speed)
        self.tk = s / self.speed
        self.t_c = float(self.tk[-1])
        self.q_c = self.Q[-1]
        self.t_end = self.t_c + float(params.press_depth) / self.speed
        self.panda = _panda()
        self.p_c = self.panda.fk(self.q_c)[0]
        self.zero = np.zeros(7)
        self.v_ref = np.array([0.0, 0.0, -self.speed, 0.0, 0.0, 0.0])

    def __call__(self, q, dq, t):
        i = min(int(t * self.fs + 1e-9), self.k_z.size - 1)
        kz = float(self.k_z[i])
        J = self.panda.jacobian(q)
        k = joint_stiffness(J, kz)
        if t < self.t_c:
            j = int(np.searchsorted(self.tk, t, side="right")) - 1
            a = (t - self.tk[j]) / (self.tk[j + 1] - self.tk[j])
            dq_c = (self.Q[j + 1] - self.Q[j]) / (self.tk[j + 1] - self.tk[j])
            return self.Q[j] + a * (self.Q[j + 1] - self.Q[j]), dq_c, k
        depth = self.speed * (min(t, self.t_end) - self.t_c)
        moving = t < self.t_end
        if self.press == "joint":
            jv = J[:3].T[:, 2]  # joint torques per newton of vertical force
            q_cmd = self.q_c - jv * (kz * depth) / k
            dq_cmd = -jv * (kz * self.speed) / k if moving else self.zero
            return q_cmd, dq_cmd, k
        import pinocchio as pin

        p, R = self.panda.fk(q)
        p_ref = self.p_c - np.array([0.0, 0.0, depth])
        f = np.concatenate(
            [np.array([K_LOW, K_LOW, kz]) * (p_ref - p), K_ROT * np.asarray(pin.log3(R_DOWN @ R.T))]
        )
        q_cmd = np.asarray(q, dtype=np.float64) + (J.T @ f) / k
        dq_cmd = np.linalg.lstsq(J, self.v_ref, rcond=None)[0] if moving else self.zero
        return q_cmd, dq_cmd, k


def run_rollout(
    params: TaskParams,
    k_z: np.ndarray,
    fs: float,
    duration: float,
    noslip: bool = True,
    press: str = "cartesian",
):
    """Simulate one press: the e-stop of ``params`` under the command ``k_z`` (at ``fs``).

    Returns the :class:`~hsmmgmr.robots.rollout.RolloutLog` (logged at 1 kHz, so that the
    press's force peak is resolved) and the task.
    """
    from hsmmgmr.robots.rollout import rollout

    task = estop_task(params, duration)
    log = rollout(
        task,
        TeleImpedancePolicy(k_z, fs, params, press),
        duration=duration,
        policy_dt=1.0 / fs,
        log_dt=1e-3,
        scene=study_scene(task, noslip),
    )
    return log, task
