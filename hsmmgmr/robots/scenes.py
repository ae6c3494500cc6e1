"""The two contact tasks of the paper (section III) as MuJoCo scenes built in code.

Frames and units: world frame = robot base frame (``panda_link0``), z up, metres, seconds,
newtons, kilograms. The robot is bolted to the table top, which is the plane z = ``table_height``
(0 by default, as in most Panda lab set-ups).

The tasks and their physical parameters are defined in :mod:`hsmmgmr.robots.tasks` (re-exported
here).

Contact: only the end-effector probe (a sphere of radius
:data:`hsmmgmr.robots.panda.TIP_RADIUS`) of the robot collides; contacts use a stiffer solver
reference than MuJoCo's default (time constant 4 ms at the 1 ms step) so that the probe does not
sink visibly into the cap or the box under tens of newtons.
"""

from __future__ import annotations

import mujoco
import numpy as np

from hsmmgmr.robots.panda import Panda
from hsmmgmr.robots.tasks import GRAVITY, BoxTask, ButtonTask, make_task, task_kind

__all__ = [
    "FR3_ARMATURE",
    "GRAVITY",
    "BoxTask",
    "ButtonTask",
    "Scene",
    "make_scene",
    "make_task",
]

#: Reflected motor-rotor inertia ("armature") of the Franka arm's joints 1-7, kg m^2, added to
#: the diagonal of M(q). The example-robot-data URDF has none. Values: MuJoCo Menagerie's
#: ``franka_fr3/fr3.xml`` (google-deepmind/mujoco_menagerie; CHANGELOG 2025-04-25: "armature,
#: damping, friction parameters, identified in torque control"): 0.195 on joints 1-4 and 0.074
#: on joints 5-7. They are the FR3's; the Panda's drives are of the same family (Menagerie's
#: un-identified Panda model uses 0.1 on every joint). Opt-in (``make_scene(...,
#: armature=FR3_ARMATURE)``): it is needed for stiff fixed-damping control (libfranka's gains),
#: whose damping rate d/m is unstable at 1 kHz on the bare wrist link inertias.
FR3_ARMATURE = (0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074)

#: Solver reference (time constant s, damping ratio) of contacts and of the button's hard stop.
CONTACT_SOLREF = (0.004, 1.0)
CONTACT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
STOP_SOLREF = (0.002, 1.0)
STOP_SOLIMP = (0.99, 0.9999, 0.0001, 0.5, 2.0)


# ---------------------------------------------------------------------- scene construction
def _set_contact(geom, friction: float = 0.5) -> None:
    geom.contype = 1
    geom.conaffinity = 1
    geom.condim = 3
    geom.friction = [friction, 0.005, 0.0001]
    geom.solref = list(CONTACT_SOLREF)
    geom.solimp = list(CONTACT_SOLIMP)


def _static(geom) -> None:
    # Static geoms: contype 2 / conaffinity 1 -> they touch the probe, cap and box (contype 1)
    # but never each other.
    geom.contype = 2
    geom.conaffinity = 1


def _add_table(spec: mujoco.MjSpec, height: float, friction: float) -> None:
    wb = spec.worldbody
    top = wb.add_geom()
    top.name = "table"
    top.type = mujoco.mjtGeom.mjGEOM_BOX
    top.size = [0.55, 0.8, 0.02]
    top.pos = [0.35, 0.0, height - 0.02]
    top.rgba = [0.62, 0.47, 0.33, 1.0]
    _set_contact(top, friction)
    _static(top)
    floor = wb.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [2.0, 2.0, 0.05]
    floor.pos = [0.0, 0.0, height - 0.75]
    floor.rgba = [0.3, 0.32, 0.35, 1.0]
    floor.contype = 0
    floor.conaffinity = 0
    light = wb.add_light()
    light.pos = [0.5, -0.5, 1.8]
    light.dir = [-0.2, 0.3, -1.0]
    light.castshadow = True
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960


def _button_spec(task: ButtonTask, panda: Panda, timestep: float, visual: str) -> mujoco.MjSpec:
    spec = panda.mjcf_spec(timestep=timestep, visual=visual)
    _add_table(spec, task.table_height, friction=0.5)
    x, y, z = task.button_pos
    hx, hy, hz = (s / 2 for s in task.housing_size)
    housing_top = z - task.cap_protrusion
    housing = spec.worldbody.add_geom()
    housing.name = "button_housing"
    housing.type = mujoco.mjtGeom.mjGEOM_BOX
    housing.size = [hx, hy, hz]
    housing.pos = [x, y, housing_top - hz]
    housing.rgba = [0.25, 0.25, 0.28, 1.0]
    _set_contact(housing)
    _static(housing)

    cap_half = 0.5 * (task.cap_protrusion + 0.004)  # cap reaches 4 mm into the housing
    body = spec.worldbody.add_body()
    body.name = "button_cap"
    body.pos = [x, y, z - cap_half]
    body.mass = task.cap_mass
    body.inertia = [1e-6, 1e-6, 1e-6]
    body.explicitinertial = True
    jnt = body.add_joint()
    jnt.name = "button"
    jnt.type = mujoco.mjtJoint.mjJNT_SLIDE
    jnt.axis = [0.0, 0.0, -1.0]  # q = depth, positive when pressed
    jnt.range = [0.0, task.travel]
    jnt.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    jnt.solref_limit = list(STOP_SOLREF)
    jnt.solimp_limit = list(STOP_SOLIMP)
    k = task.spring_stiffness
    jnt.stiffness = [k, 0.0, 0.0]  # linear spring (no polynomial terms)
    # Spring force -k (q - springref) = -(preload + k q): springref sits preload/k above rest.
    jnt.springref = -task.spring_preload / k
    jnt.damping = [2.0 * task.damping_ratio * np.sqrt(k * task.cap_mass), 0.0, 0.0]
    cap = body.add_geom()
    cap.name = "button_cap"
    cap.type = mujoco.mjtGeom.mjGEOM_CYLINDER
    cap.size = [task.cap_radius, cap_half, 0]
    cap.rgba = [0.85, 0.1, 0.1, 1.0]
    _set_contact(cap)
    # The cap collides with the probe only (contype 2 & probe conaffinity 1); not the housing.
    cap.contype = 2
    cap.conaffinity = 1
    site = body.add_site()
    site.name = "button_top"
    site.pos = [0, 0, cap_half]
    return spec


def _box_spec(task: BoxTask, panda: Panda, timestep: float, visual: str) -> mujoco.MjSpec:
    spec = panda.mjcf_spec(timestep=timestep, visual=visual)
    _add_table(spec, task.table_height, friction=task.friction)
    x, y, yaw = task.box_start
    sx, sy, sz = (s / 2 for s in task.box_size)
    body = spec.worldbody.add_body()
    body.name = "box"
    body.pos = [x, y, task.table_height + sz]
    body.quat = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
    fj = body.add_freejoint()
    fj.name = "box"
    geom = body.add_geom()
    geom.name = "box"
    geom.type = mujoco.mjtGeom.mjGEOM_BOX
    geom.size = [sx, sy, sz]
    geom.mass = task.box_mass
    geom.rgba = [0.78, 0.62, 0.38, 1.0]
    _set_contact(geom, task.friction)
    # Target region marker on the table (visual only).
    mark = spec.worldbody.add_geom()
    mark.name = "target"
    mark.type = mujoco.mjtGeom.mjGEOM_BOX
    y0, y1 = task.target_y
    mark.size = [sx, 0.5 * (y1 - y0) + sy, 0.0005]
    mark.pos = [x, 0.5 * (y0 + y1), task.table_height + 0.0005]
    mark.rgba = [0.2, 0.7, 0.3, 0.5]
    mark.contype = 0
    mark.conaffinity = 0
    return spec


class Scene:
    """A compiled MuJoCo scene of one task, with measurement and task-event helpers.

    Use :func:`make_scene`. After :meth:`reset`, call :meth:`step` with joint torques; the arm
    state is read with :attr:`q`, :attr:`dq`; task events are tracked every step.

    Attributes
    ----------
    task : ButtonTask or BoxTask
    panda : Panda
    model : mujoco.MjModel
    data : mujoco.MjData
    dt : float
        Simulation step, s.
    qadr, dadr : ndarray of int, shape (7,)
        Addresses of the arm joints in ``qpos`` and ``qvel``.
    tip_geom, ee_site, touch_adr : int
        Probe geom id, end-effector site id, address of the touch sensor in ``sensordata``.
    armature : ndarray, shape (7,)
        Rotor inertia added to the arm joints, kg m^2 (zeros by default; see
        :data:`FR3_ARMATURE`).
    """

    def __init__(
        self,
        task,
        panda: Panda | None = None,
        *,
        timestep: float = 1e-3,
        visual: str = "collision",
        armature=None,
    ) -> None:
        self.task = task
        self.panda = panda if panda is not None else Panda()
        kind = task_kind(task)
        if kind == "button":
            spec = _button_spec(task, self.panda, timestep, visual)
        else:
            spec = _box_spec(task, self.panda, timestep, visual)
        arm = np.zeros(7) if armature is None else np.array(armature, dtype=np.float64)
        if arm.shape != (7,) or not np.all(np.isfinite(arm)) or np.any(arm < 0):
            raise ValueError(f"armature must be 7 finite numbers >= 0 (kg m^2), got {armature}")
        arm.setflags(write=False)
        self.armature = arm
        if np.any(arm > 0):
            for name, a in zip(self.panda.model.names[1:], arm, strict=True):
                spec.joint(name).armature = float(a)
        self.spec = spec
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        m = self.model
        jids = [m.joint(n).id for n in self.panda.model.names[1:]]
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self.dadr = np.array([m.jnt_dofadr[j] for j in jids])
        if not (
            np.array_equal(self.qadr, np.arange(7)) and np.array_equal(self.dadr, np.arange(7))
        ):
            raise RuntimeError("arm joints are expected first in qpos/qvel")
        self.tip_geom = m.geom("tip").id
        self.ee_site = m.site("ee").id
        self.touch_adr = int(m.sensor_adr[m.sensor("tip_touch").id])
        self.is_button = kind == "button"
        if self.is_button:
            j = m.joint("button")
            self._obj_qadr = int(j.qposadr[0])
            self._obj_site = m.site("button_top").id
            self.object_body = m.body("button_cap").id
        else:
            j = m.joint("box")
            self._obj_qadr = int(j.qposadr[0])
            self.object_body = m.body("box").id
        self._M = np.zeros((m.nv, m.nv))
        #: qpos address of the button joint (its depth, m), -1 for the box
        self.button_qadr = self._obj_qadr if self.is_button else -1
        # Views of the MjData arrays (fixed for the data's lifetime): the per-step readers below
        # avoid re-creating them through the bindings on every access.
        d = self.data
        self._qpos, self._site_xpos, self._site_xmat = d.qpos, d.site_xpos, d.site_xmat
        self._sensordata = d.sensordata
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, q0=None, dq0=None) -> None:
        """Put the arm at ``q0`` (default ``task.q_start``) with velocity ``dq0`` (default 0) and
        the object at rest at its start pose; clear events; time = 0."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q0 = np.asarray(self.task.q_start if q0 is None else q0, dtype=np.float64)
        dq0 = np.zeros(7) if dq0 is None else np.asarray(dq0, dtype=np.float64)
        for name, v in (("q0", q0), ("dq0", dq0)):
            if v.shape != (7,) or not np.all(np.isfinite(v)):
                raise ValueError(f"{name} must be 7 finite numbers, got {v}")
        d.qpos[:7] = q0
        d.qvel[:7] = dq0
        mujoco.mj_forward(m, d)
        # button events [max depth (m), triggered (0/1), trigger time (s)], one array so that
        # the compiled 1 kHz stretch (hsmmgmr.robots._fastloop.hold_steps) updates them in place
        self.button_events = np.zeros(3)
        self._start_obj = self.object_pos()

    @property
    def time(self) -> float:
        """Simulation time, s."""
        return float(self.data.time)

    @property
    def q(self) -> np.ndarray:
        """Measured joint angles, rad, shape (7,) (copy)."""
        return self.data.qpos[:7].copy()

    @property
    def dq(self) -> np.ndarray:
        """Measured joint velocities, rad/s, shape (7,) (copy)."""
        return self.data.qvel[:7].copy()

    def step(self, tau) -> None:
        """Apply joint torques ``tau`` (7,), N m, for one simulation step and update the events.

        No clipping here: torque limits are the controller's job (see
        :class:`hsmmgmr.robots.controller.ImpedanceController`).
        """
        d = self.data
        d.qfrc_applied[:7] = tau
        mujoco.mj_step(self.model, d)
        self.update_events()

    def update_events(self) -> None:
        """Update the task events from the current state (call once after every physics step;
        :meth:`step` and :func:`hsmmgmr.robots.rollout.rollout` do). Button: maximum cap depth
        and the first time it passes ``trigger_depth``; nothing to track for the box."""
        if self.is_button:
            ev = self.button_events
            depth = float(self._qpos[self._obj_qadr])
            if depth > ev[0]:
                ev[0] = depth
            if ev[1] == 0.0 and depth >= self.task.trigger_depth:
                ev[1] = 1.0
                ev[2] = float(self.data.time)

    def mass_matrix(self) -> np.ndarray:
        """Arm inertia matrix from MuJoCo at the current state (``mj_fullM``), (7, 7)."""
        mujoco.mj_fullM(self.model, self.data, self._M)
        return self._M[:7, :7].copy()

    def bias(self) -> np.ndarray:
        """Arm bias torques C(q, dq) dq + g(q) from MuJoCo at the current state, (7,)."""
        return self.data.qfrc_bias[:7].copy()

    # ------------------------------------------------------------------ measurements
    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """End-effector site pose: position (3,) m and quaternion (4,) (w, x, y, z), world."""
        pos = self._site_xpos[self.ee_site].copy()
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self._site_xmat[self.ee_site])
        return pos, quat

    def contact_force(self) -> np.ndarray:
        """Total force the probe exerts ON the environment, world frame, N, shape (3,).

        Sum over the active contacts involving the probe geom of ``mj_contactForce`` rotated to
        the world frame (pressing the button down gives a negative z; pushing the box along +y a
        positive y).
        """
        m, d = self.model, self.data
        if d.ncon == 0:
            return np.zeros(3)
        con = d.contact
        tip = self.tip_geom
        f6 = np.zeros(6)
        frames = None
        tx = ty = tz = 0.0
        # Plain floats: at a handful of contacts this is several times faster than numpy's
        # masking and 3 x 3 products (which cost microseconds each at this size).
        for i, ((g1, g2), adr) in enumerate(
            zip(con.geom.tolist(), con.efc_address.tolist(), strict=True)
        ):
            if adr < 0 or tip not in (g1, g2):
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            if frames is None:
                frames = con.frame.tolist()
            # Contact frame rows: normal (from geom1 to geom2) and tangents; f6[:3] is the force
            # geom1 exerts on geom2 expressed in that frame: world force = frame^T f.
            F = frames[i]
            f0, f1, f2 = f6[:3].tolist()
            sign = 1.0 if g1 == tip else -1.0
            tx += sign * (F[0] * f0 + F[3] * f1 + F[6] * f2)
            ty += sign * (F[1] * f0 + F[4] * f1 + F[7] * f2)
            tz += sign * (F[2] * f0 + F[5] * f1 + F[8] * f2)
        return np.array([tx, ty, tz])

    def touch_force(self) -> float:
        """Touch-sensor reading at the probe: summed normal contact force magnitude, N."""
        return float(self._sensordata[self.touch_adr])

    def object_pos(self) -> np.ndarray:
        """Button: centre of the cap top (3,); box: centre of the box (3,); world frame, m."""
        if self.is_button:
            return self._site_xpos[self._obj_site].copy()
        return self._qpos[self._obj_qadr : self._obj_qadr + 3].copy()

    def object_quat(self) -> np.ndarray:
        """Box orientation quaternion (w, x, y, z); (1, 0, 0, 0) for the (sliding) button cap."""
        if self.is_button:
            return np.array([1.0, 0.0, 0.0, 0.0])
        a = self._obj_qadr
        return self._qpos[a + 3 : a + 7].copy()

    def set_object_state(self, pos, quat=None) -> None:
        """Place the object kinematically (for replaying a log): button cap top at ``pos``
        (only its z is used, clipped to the travel), or the box at ``pos``/``quat``; then
        ``mj_forward``. Velocities are zeroed."""
        pos = np.asarray(pos, dtype=np.float64)
        a = self._obj_qadr
        if self.is_button:
            depth = self.task.button_pos[2] - pos[2]
            self.data.qpos[a] = np.clip(depth, 0.0, self.task.travel)
            self.data.qvel[self.model.joint("button").dofadr[0]] = 0.0
        else:
            self.data.qpos[a : a + 3] = pos
            if quat is not None:
                self.data.qpos[a + 3 : a + 7] = quat
            dof = self.model.joint("box").dofadr[0]
            self.data.qvel[dof : dof + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def button_depth(self) -> float:
        """Cap depth below its rest position, m (button scenes only)."""
        if not self.is_button:
            raise ValueError("button_depth is only defined for a ButtonTask scene")
        return float(self.data.qpos[self._obj_qadr])

    def box_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Box centre (3,) m and orientation quaternion (4,) (w, x, y, z) (box scenes only)."""
        if self.is_button:
            raise ValueError("box_pose is only defined for a BoxTask scene")
        a = self._obj_qadr
        return self.data.qpos[a : a + 3].copy(), self.data.qpos[a + 3 : a + 7].copy()

    def events(self) -> dict:
        """Task events so far.

        Button: ``triggered`` (bool), ``trigger_time`` (s or None), ``max_depth`` (m),
        ``success`` (= triggered). Box: ``box_in_target`` (centre y inside ``target_y`` and tilt
        below ``max_tilt``, now), ``box_displacement`` (m, (3,) since reset), ``box_tilt`` (rad),
        ``success`` (= box_in_target).
        """
        if self.is_button:
            max_depth, triggered, t_trig = self.button_events.tolist()
            return {
                "triggered": bool(triggered),
                "trigger_time": t_trig if triggered else None,
                "max_depth": max_depth,
                "success": bool(triggered),
            }
        pos, quat = self.box_pose()
        # Tilt = angle between the box's z axis and the world z axis.
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, quat)
        tilt = float(np.arccos(np.clip(R[8], -1.0, 1.0)))
        y0, y1 = self.task.target_y
        inside = bool(y0 <= pos[1] <= y1 and tilt < self.task.max_tilt)
        return {
            "box_in_target": inside,
            "box_displacement": pos - self._start_obj,
            "box_tilt": tilt,
            "success": inside,
        }


def make_scene(
    task,
    panda: Panda | None = None,
    *,
    timestep: float = 1e-3,
    visual: str = "collision",
    armature=None,
) -> Scene:
    """Build the MuJoCo scene of ``task`` (a :class:`ButtonTask` or :class:`BoxTask`).

    Parameters
    ----------
    task : ButtonTask or BoxTask
    panda : Panda, optional
        Robot model to reuse (a new one otherwise).
    timestep : float
        Simulation step, s (1 ms: the controller rate).
    visual : {"collision", "mesh"}
        Robot drawn with collision meshes (compiles in ~2 ms) or the coloured URDF visuals
        (~0.3 s; for pictures). Physics are identical.
    armature : array_like, shape (7,), optional
        Rotor inertia of the arm joints, kg m^2, added to M(q) (default none, as in the URDF;
        :data:`FR3_ARMATURE` for stiff fixed-gain control).

    Returns
    -------
    Scene
    """
    return Scene(task, panda, timestep=timestep, visual=visual, armature=armature)
