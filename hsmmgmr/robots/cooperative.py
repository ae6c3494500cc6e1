"""Cooperative holding of seed 002 (section 3.3): the Panda and a simulated person carry a load.

Scene (:class:`CooperativeScene`, MuJoCo, built in code from :meth:`Panda.mjcf_spec`):

- a rigid bar of ``load_mass`` = 2 kg (seed section 3.3), ``load_length`` = 0.30 m along the
  world x axis, free joint. Its near end is **welded** to ``panda_link7`` at the end-effector
  point (a gripper that holds the bar firmly: force and torque), its far end is **connected**
  (a 3-row ball-joint constraint: force only, no torque - a grip that lets the bar pivot) to
  the person's hand. Both constraints use a stiff solver reference (4 ms time constant), so
  the bar moves rigidly with the end-effector to about a millimetre.
- the person's hand: a 0.1 kg sphere on a free joint. The person model pushes it with the force
  its muscles produce (``xfrc_applied``) and carries its weight; the hand reaches the bar only
  through the ball constraint, whose force is the **true hand force** (:meth:`hand_force`,
  read from MuJoCo's constraint solution). The robot controller never reads it: it is the
  seed's "force sensor for validation purposes", logged for evaluation and given to the
  oracle condition only.
- nothing collides (contype = conaffinity = 0 everywhere): the task has no contacts.

The bar's centre of mass is midway between the two holds, so at rest each side carries
``m g / 2`` (the seed's ``f_u = m/2 (g + a)`` at a = 0).

The person, its muscles, sEMG and drift live in :mod:`hsmmgmr.robots.person` (re-exported
here).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from hsmmgmr._validate import positive
from hsmmgmr.robots.panda import Panda
from hsmmgmr.robots.person import (
    GRAVITY,
    MUSCLES,
    MUSCLES_3D,
    Drift,
    EMGModel,
    MuscleSet,
    PlanarArm,
    SpatialArm,
    muscle_excitation,
    muscle_set_3d,
    solve_transpose_2x2,
)

__all__ = [
    "GRAVITY",
    "MUSCLES",
    "CooperativeScene",
    "CooperativeTask",
    "Drift",
    "EMGModel",
    "MUSCLES_3D",
    "MuscleSet",
    "PlanarArm",
    "SpatialArm",
    "muscle_excitation",
    "muscle_set_3d",
    "solve_transpose_2x2",
]

FloatArray = NDArray[np.float64]

_R_DOWN = np.diag([1.0, -1.0, -1.0])
_EQ_SOLREF = (0.004, 1.0)


@dataclass(frozen=True)
class CooperativeTask:
    """Geometry and physical parameters of the cooperative-holding task.

    Parameters
    ----------
    load_mass : float
        kg (seed section 3.3: 2 kg), > 0; a negative or zero mass raises ``ValueError``.
    load_length : float
        Distance between the robot's and the person's holds, m.
    hand_mass : float
        Mass of the simulated hand body, kg (carried by the person model).
    ee_start : (float, float, float)
        End-effector start point = near end of the bar, m (world = robot base frame, z up).
    z_span : (float, float)
        Vertical workspace used by the 1-D task, m: the seed's 0.8/1.0/1.2 m targets become
        0.3/0.5/0.7 of this span.
    shoulder : (float, float)
        Person's shoulder (x, z), m, in the robot's x-z plane (y = 0).
    """

    load_mass: float = 2.0
    load_length: float = 0.30
    hand_mass: float = 0.1
    ee_start: tuple[float, float, float] = (0.45, 0.0, 0.50)
    z_span: tuple[float, float] = (0.10, 0.90)
    shoulder: tuple[float, float] = (1.05, 0.80)

    def __post_init__(self) -> None:
        positive(self.load_mass, "load_mass", "kg")
        positive(self.load_length, "load_length", "m")
        positive(self.hand_mass, "hand_mass", "kg")
        lo, hi = self.z_span
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"z_span must be (low, high) with low < high, m, got {self.z_span}")

    @property
    def targets(self) -> tuple[float, float, float]:
        """The 1-D task's three target heights (0.3, 0.5, 0.7 of ``z_span``), m."""
        lo, hi = self.z_span
        return tuple(lo + f * (hi - lo) for f in (0.3, 0.5, 0.7))  # type: ignore[return-value]

    @property
    def hand_start(self) -> FloatArray:
        """Far end of the bar (the person's hand) at the start, m."""
        return np.asarray(self.ee_start, dtype=np.float64) + np.array([self.load_length, 0, 0])

    @property
    def share_force(self) -> float:
        """Each side's static share ``m g / 2``, N."""
        return 0.5 * self.load_mass * GRAVITY


def _quat_conj(q: FloatArray) -> FloatArray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _quat_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    out = np.empty(4)
    mujoco.mju_mulQuat(out, a, b)
    return out


class CooperativeScene:
    """The MuJoCo scene of :class:`CooperativeTask` (module docstring), with its start pose.

    Parameters
    ----------
    task : CooperativeTask
    panda : Panda, optional
    timestep : float
        Physics step, s (1 ms: the joint controller's rate).
    load : bool
        False: the bare arm (no bar, no hand, no constraints), e.g. to check the robot loop
        alone; the load and hand accessors are then unavailable.

    Attributes
    ----------
    q_start : ndarray, shape (7,)
        Arm configuration with the end-effector at ``task.ee_start``, hand pointing down.
    model, data : MuJoCo model and data.
    """

    def __init__(
        self,
        task: CooperativeTask | None = None,
        panda: Panda | None = None,
        *,
        timestep: float = 1e-3,
        load: bool = True,
    ) -> None:
        self.task = task if task is not None else CooperativeTask()
        self.panda = panda if panda is not None else Panda()
        t = self.task
        self.q_start = self.panda.ik(
            np.asarray(t.ee_start), self.panda.q_ready, _R_DOWN, posture_gain=0.1
        )
        spec = self.panda.mjcf_spec(timestep=float(timestep))
        for g in spec.geoms:
            g.contype = 0
            g.conaffinity = 0
        spec.visual.global_.offwidth = 1280
        spec.visual.global_.offheight = 960
        wb = spec.worldbody
        floor = wb.add_geom()
        floor.type = mujoco.mjtGeom.mjGEOM_PLANE
        floor.size = [2.0, 2.0, 0.05]
        floor.rgba = [0.3, 0.32, 0.35, 1.0]
        floor.contype = floor.conaffinity = 0
        light = wb.add_light()
        light.pos = [0.6, -0.6, 1.8]
        light.dir = [-0.2, 0.3, -1.0]
        self.has_load = bool(load)
        if self.has_load:
            ee = np.asarray(t.ee_start, dtype=np.float64)
            load = wb.add_body()
            load.name = "load"
            load.pos = ee + np.array([0.5 * t.load_length, 0.0, 0.0])
            load.add_freejoint().name = "load"
            g = load.add_geom()
            g.name = "load"
            g.type = mujoco.mjtGeom.mjGEOM_BOX
            g.size = [0.5 * t.load_length, 0.03, 0.015]
            g.mass = t.load_mass
            g.rgba = [0.2, 0.45, 0.8, 1.0]
            g.contype = g.conaffinity = 0
            hand = wb.add_body()
            hand.name = "hand"
            hand.pos = t.hand_start
            hand.add_freejoint().name = "hand"
            h = hand.add_geom()
            h.name = "hand"
            h.type = mujoco.mjtGeom.mjGEOM_SPHERE
            h.size = [0.035, 0, 0]
            h.mass = t.hand_mass
            h.rgba = [0.9, 0.7, 0.55, 1.0]
            h.contype = h.conaffinity = 0
            # The weld's relative pose is that of the start configuration (not of qpos0 = zeros):
            # computed from a first compile with the arm at q_start.
            m0 = spec.compile()
            d0 = mujoco.MjData(m0)
            d0.qpos[:7] = self.q_start
            mujoco.mj_kinematics(m0, d0)
            b7 = m0.body("panda_link7").id
            p7, q7 = d0.xpos[b7].copy(), d0.xquat[b7].copy()
            R7 = d0.xmat[b7].reshape(3, 3)
            weld = spec.add_equality()
            weld.name = "grip"
            weld.type = mujoco.mjtEq.mjEQ_WELD
            weld.objtype = mujoco.mjtObj.mjOBJ_BODY
            weld.name1, weld.name2 = "panda_link7", "load"
            data = np.zeros(mujoco.mjNEQDATA)
            data[3:6] = R7.T @ (np.asarray(load.pos) - p7)
            data[6:10] = _quat_mul(_quat_conj(q7), np.array([1.0, 0, 0, 0]))
            data[10] = 1.0
            weld.data = data
            weld.solref = list(_EQ_SOLREF)
            ball = spec.add_equality()
            ball.name = "hand_grip"
            ball.type = mujoco.mjtEq.mjEQ_CONNECT
            ball.objtype = mujoco.mjtObj.mjOBJ_BODY
            # body1 = load, anchor at its far end: the constraint force f acts on the load as +f.
            ball.name1, ball.name2 = "load", "hand"
            data = np.zeros(mujoco.mjNEQDATA)
            data[:3] = [0.5 * t.load_length, 0.0, 0.0]
            ball.data = data
            ball.solref = list(_EQ_SOLREF)
        self.spec = spec
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.dt = float(m.opt.timestep)
        if self.has_load:
            self.load_body = m.body("load").id
            self.hand_body = m.body("hand").id
            self.ball_eq = m.equality("hand_grip").id
            self._load_qadr = int(m.joint("load").qposadr[0])
            self._load_dadr = int(m.joint("load").dofadr[0])
            self._hand_qadr = int(m.joint("hand").qposadr[0])
            self._hand_dadr = int(m.joint("hand").dofadr[0])
        self._M = np.zeros((m.nv, m.nv))
        self._ball_row = 6
        self.reset()

    def reset(self) -> None:
        """Arm at :attr:`q_start`, bar and hand at their start poses, at rest; time 0."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:7] = self.q_start
        mujoco.mj_forward(m, d)

    # -- state -------------------------------------------------------------------------------
    @property
    def q(self) -> FloatArray:
        """Arm joint angles, rad (7,) (copy)."""
        return self.data.qpos[:7].copy()

    @property
    def dq(self) -> FloatArray:
        """Arm joint velocities, rad/s (7,) (copy)."""
        return self.data.qvel[:7].copy()

    def load_pos(self) -> FloatArray:
        """Centre of the bar, world, m (3,)."""
        a = self._load_qadr
        return self.data.qpos[a : a + 3].copy()

    def load_vel(self) -> FloatArray:
        """Linear velocity of the bar's centre, world, m/s (3,)."""
        a = self._load_dadr
        return self.data.qvel[a : a + 3].copy()

    def hand_pos(self) -> FloatArray:
        """Person's hand, world, m (3,)."""
        a = self._hand_qadr
        return self.data.qpos[a : a + 3].copy()

    def hand_vel(self) -> FloatArray:
        """Person's hand velocity, world, m/s (3,)."""
        a = self._hand_dadr
        return self.data.qvel[a : a + 3].copy()

    def hand_force(self) -> FloatArray:
        """TRUE force the hand exerts on the bar, world, N (3,) (evaluation only).

        From MuJoCo's constraint solution of the ball constraint (``efc_force`` of its three
        rows, world-aligned; with body1 = the bar it acts on the bar as given).
        """
        d = self.data
        # Equality rows come first in MuJoCo's constraint list, in equality order: the weld's
        # six, then the ball's three. Checked on every call (cheap) rather than searched.
        i = self._ball_row
        if (
            d.nefc < i + 3
            or d.efc_id[i] != self.ball_eq
            or d.efc_type[i] != mujoco.mjtConstraint.mjCNSTR_EQUALITY
        ):
            rows = np.flatnonzero(
                (d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id == self.ball_eq)
            )
            return d.efc_force[rows].copy()
        return d.efc_force[i : i + 3].copy()

    def mass_matrix(self) -> FloatArray:
        """Arm block of MuJoCo's joint-space inertia, (7, 7)."""
        mujoco.mj_fullM(self.model, self.data, self._M)
        return self._M[:7, :7].copy()

    def bias(self) -> FloatArray:
        """Arm bias torques (gravity + Coriolis of the arm alone), (7,)."""
        return self.data.qfrc_bias[:7].copy()

    def step(self, tau: FloatArray, hand_force: FloatArray | None) -> None:
        """One physics step with arm torques ``tau`` (7,) N m and the muscle force on the hand
        ``hand_force`` (3,) N (the hand's own weight is added here: the person carries it)."""
        d = self.data
        d.qfrc_applied[:7] = tau
        if self.has_load:
            d.xfrc_applied[self.hand_body, :3] = 0.0 if hand_force is None else hand_force
            d.xfrc_applied[self.hand_body, 2] += self.task.hand_mass * GRAVITY
        mujoco.mj_step(self.model, d)
