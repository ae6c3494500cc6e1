"""The Franka Emika Panda arm: one URDF feeding Pinocchio (controller model) and MuJoCo (simulator).

The URDF is example-robot-data's ``panda_description/urdf/panda.urdf``, installed from the package
registry (no asset is fetched at run time). Before either library reads it, the text is rewritten
once (:func:`panda_urdf_xml`):

- ``package://example-robot-data/robots/`` becomes the installed directory;
- the two prismatic finger joints become ``fixed`` joints (the fingers are locked closed and their
  mass is lumped into the hand by both libraries), so the model has exactly the 7 arm joints;
- the ``.dae`` visual meshes (which MuJoCo cannot read) are replaced by the collision ``.stl``
  meshes of the same links. MuJoCo's URDF importer discards visual geoms anyway; the collision
  meshes are kept in MuJoCo as *visual-only* geoms (they do not collide, see below).

End-effector convention (used by :meth:`Panda.fk`, :meth:`Panda.jacobian`, the MuJoCo site ``ee``
and the contact tip): the URDF frame ``panda_hand_tcp`` (0.1034 m along the hand z axis from the
flange, i.e. between the closed fingertips). A rigid sphere of radius :data:`TIP_RADIUS` centred
on this point is the only robot geometry that collides in MuJoCo (a probe held by the closed
fingers); contact with the environment therefore happens ``TIP_RADIUS`` away from the reported
end-effector point, along the contact normal.

World frame = robot base frame (``panda_link0``), z up.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from hsmmgmr._validate import vector
from hsmmgmr.robots.urdf import (
    ARM_JOINTS,
    panda_urdf_path,
    panda_urdf_xml,
    urdf_limits,
    urdf_visuals,
    visual_meshes,
)

__all__ = [
    "ARM_JOINTS",
    "EE_FRAME",
    "TIP_RADIUS",
    "IKResult",
    "Panda",
    "panda_urdf_path",
    "panda_urdf_xml",
    "visual_meshes",
]

EE_FRAME = "panda_hand_tcp"
#: Radius of the spherical contact probe centred on the end-effector point, m.
TIP_RADIUS = 0.010


@functools.lru_cache(maxsize=1)
def _pin_model() -> pin.Model:
    model = pin.buildModelFromXML(panda_urdf_xml())
    names = tuple(model.names[i] for i in range(1, model.njoints))
    if names != ARM_JOINTS:
        raise RuntimeError(f"unexpected Panda joints {names}; expected {ARM_JOINTS}")
    return model


@dataclass(frozen=True)
class IKResult:
    """Outcome of :meth:`Panda.ik` with ``full_output=True``.

    Attributes
    ----------
    q : ndarray, shape (7,)
        Joint configuration, rad.
    success : bool
        Whether the position (and orientation) tolerance was met.
    pos_error : float
        Final end-effector position error norm, m.
    rot_error : float
        Final orientation error (angle of the rotation error), rad; 0 if no R was asked.
    iterations : int
        Iterations used.
    """

    q: np.ndarray
    success: bool
    pos_error: float
    rot_error: float
    iterations: int


class Panda:
    """Kinematics and rigid-body dynamics of the 7-DoF Panda arm (Pinocchio), plus its MuJoCo model.

    Each instance has its own Pinocchio ``Data`` (not shared between threads); the model itself is
    parsed once per process and cached.

    Attributes
    ----------
    nq : int
        Number of joints (7).
    q_lower, q_upper : ndarray, shape (7,)
        Joint position limits from the URDF, rad.
    dq_max : ndarray, shape (7,)
        Joint velocity limits from the URDF, rad/s.
    tau_max : ndarray, shape (7,)
        Joint torque limits (URDF ``effort``), N m.
    q_ready : ndarray, shape (7,)
        Franka's usual "ready" configuration, rad (hand pointing down in front of the base).
    """

    nq = 7

    def __init__(self) -> None:
        self.model = _pin_model()
        self.data = self.model.createData()
        self.ee_frame_id = self.model.getFrameId(EE_FRAME)
        lim = urdf_limits()
        self.q_lower = lim["lower"]
        self.q_upper = lim["upper"]
        self.dq_max = lim["velocity"]
        self.tau_max = lim["effort"]
        self.q_ready = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])

    # ------------------------------------------------------------------ kinematics
    def _q(self, q) -> np.ndarray:
        return vector("q", q, self.nq)

    def fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        """End-effector (``panda_hand_tcp``) pose.

        Parameters
        ----------
        q : array_like, shape (7,)
            Joint angles, rad.

        Returns
        -------
        pos : ndarray, shape (3,)
            Position in the world (base) frame, m.
        R : ndarray, shape (3, 3)
            Rotation matrix, columns = end-effector axes in the world frame.
        """
        q = self._q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        oMf = self.data.oMf[self.ee_frame_id]
        return oMf.translation.copy(), oMf.rotation.copy()

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian of the end-effector point, world-aligned axes.

        Parameters
        ----------
        q : array_like, shape (7,)
            Joint angles, rad.

        Returns
        -------
        ndarray, shape (6, 7)
            Rows 0-2: linear velocity of the end-effector point (m/s per rad/s); rows 3-5:
            angular velocity (rad/s per rad/s), both in world axes (``LOCAL_WORLD_ALIGNED``).
        """
        q = self._q(q)
        return pin.computeFrameJacobian(
            self.model, self.data, q, self.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).copy()

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia matrix M(q), shape (7, 7), kg m^2 (symmetric positive definite)."""
        q = self._q(q)
        M = pin.crba(self.model, self.data, q)
        # crba fills the upper triangle only.
        return np.triu(M) + np.triu(M, 1).T

    def gravity(self, q) -> np.ndarray:
        """Gravity torques g(q), shape (7,), N m (the torque that holds the arm still)."""
        q = self._q(q)
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def coriolis(self, q, dq) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, dq), shape (7, 7), such that C dq are those torques."""
        q = self._q(q)
        dq = vector("dq", dq, self.nq)
        return pin.computeCoriolisMatrix(self.model, self.data, q, dq).copy()

    def nonlinear_effects(self, q, dq) -> np.ndarray:
        """C(q, dq) dq + g(q), shape (7,), N m."""
        q = self._q(q)
        dq = vector("dq", dq, self.nq)
        return pin.nonLinearEffects(self.model, self.data, q, dq).copy()

    def static_deflection(self, q, k, force) -> np.ndarray:
        """Joint offset ``dq = K^-1 J_v(q)^T f`` of a joint-impedance command that makes the
        end-effector push with force ``f`` on a rigid obstacle at configuration q.

        In static equilibrium with gravity compensated, ``K (q_cmd - q) = J_v^T f`` where f is
        the force the robot exerts on the environment; commanding ``q_cmd = q + dq`` therefore
        yields exactly f at the contact (no tangential component, so no slip), which is how a
        teleoperator presses "straight" on a button.

        Parameters
        ----------
        q : array_like, shape (7,)
            Contact configuration, rad.
        k : array_like, shape (7,)
            Joint stiffness, N m/rad, > 0.
        force : array_like, shape (3,)
            Force on the environment, world frame, N (e.g. (0, 0, -10) presses down).

        Returns
        -------
        ndarray, shape (7,)
            Joint offset, rad.
        """
        k = vector("k", k, self.nq)
        if np.any(k <= 0):
            raise ValueError(f"k must be > 0 for a static deflection, got {k}")
        f = vector("force", force, 3)
        return self.jacobian(q)[:3].T @ f / k

    def within_limits(self, q, margin: float = 0.0) -> bool:
        """Whether ``q_lower + margin <= q <= q_upper - margin`` elementwise."""
        q = self._q(q)
        return bool(np.all(q >= self.q_lower + margin) and np.all(q <= self.q_upper - margin))

    # ------------------------------------------------------------------ inverse kinematics
    def ik(
        self,
        pos,
        q_init,
        R=None,
        *,
        rot_weight: float = 0.5,
        damping: float = 1e-3,
        pos_tol: float = 1e-5,
        rot_tol: float = 1e-4,
        max_iter: int = 500,
        limit_margin: float = 0.02,
        posture_gain: float = 0.0,
        full_output: bool = False,
        raise_on_failure: bool = True,
    ):
        """Damped-least-squares inverse kinematics of the end-effector, within joint limits.

        Iterates ``dq = J^T (J J^T + damping^2 I)^-1 e`` (+ an optional null-space pull towards
        ``q_init``), clipping q into ``[q_lower + limit_margin, q_upper - limit_margin]`` after
        every step.

        Parameters
        ----------
        pos : array_like, shape (3,)
            Target end-effector position, world frame, m.
        q_init : array_like, shape (7,)
            Initial guess, rad (the solution is the one "closest" to it that DLS reaches).
        R : array_like, shape (3, 3), optional
            Target orientation; position only if None.
        rot_weight : float
            Weight of the orientation error (rad) against the position error (m), in m/rad.
        damping : float
            DLS damping (m), keeps steps bounded near singularities.
        pos_tol, rot_tol : float
            Convergence tolerances, m and rad.
        max_iter : int
            Iteration limit.
        limit_margin : float
            Distance kept from the joint limits, rad.
        posture_gain : float
            Gain (0..1) of the null-space pull towards ``q_init``.
        full_output : bool
            Return an :class:`IKResult` instead of q.
        raise_on_failure : bool
            Raise RuntimeError if the tolerances are not met (else return the best q).

        Returns
        -------
        ndarray, shape (7,) or IKResult
        """
        target = vector("pos", pos, 3)
        q = np.clip(self._q(q_init), self.q_lower + limit_margin, self.q_upper - limit_margin)
        q0 = q.copy()
        R_t = None
        if R is not None:
            R_t = np.asarray(R, dtype=np.float64)
            if R_t.shape != (3, 3) or not np.all(np.isfinite(R_t)):
                raise ValueError(
                    f"R must be a finite (3, 3) rotation matrix, got shape {R_t.shape}"
                )
            if not np.allclose(R_t.T @ R_t, np.eye(3), atol=1e-6):
                raise ValueError("R is not orthonormal")
        lo, hi = self.q_lower + limit_margin, self.q_upper - limit_margin
        e_pos = e_rot = np.inf
        it = 0
        for it in range(1, max_iter + 1):  # noqa: B007 - it is reported
            p, Rc = self.fk(q)
            e = target - p
            e_pos = float(np.linalg.norm(e))
            J = self.jacobian(q)
            if R_t is None:
                e_rot = 0.0
                Je, err = J[:3], e
            else:
                w = pin.log3(R_t @ Rc.T)  # world-frame rotation error vector
                e_rot = float(np.linalg.norm(w))
                Je = np.vstack([J[:3], rot_weight * J[3:]])
                err = np.concatenate([e, rot_weight * w])
            if e_pos < pos_tol and e_rot < rot_tol:
                break
            A = Je @ Je.T + damping**2 * np.eye(Je.shape[0])
            dq = Je.T @ np.linalg.solve(A, err)
            if posture_gain > 0:
                N = np.eye(self.nq) - np.linalg.pinv(Je) @ Je
                dq = dq + posture_gain * N @ (q0 - q)
            # Limit the step so that linearisation stays valid far from the target.
            step = np.max(np.abs(dq))
            if step > 0.2:
                dq *= 0.2 / step
            q = np.clip(q + dq, lo, hi)
        success = e_pos < pos_tol and e_rot < rot_tol
        if not success and raise_on_failure:
            raise RuntimeError(
                f"IK did not converge to pos {target} (error {e_pos:.3g} m, rot {e_rot:.3g} rad) "
                f"in {max_iter} iterations; the target may be out of reach or need another q_init"
            )
        if full_output:
            return IKResult(q=q, success=success, pos_error=e_pos, rot_error=e_rot, iterations=it)
        return q

    def ik_path(self, positions, q_init, R=None, **kwargs) -> np.ndarray:
        """IK along a sequence of end-effector positions, each solve seeded by the previous one.

        Parameters
        ----------
        positions : array_like, shape (n, 3)
            End-effector positions, m (e.g. a straight line sampled finely enough, < ~2 cm apart,
            for the solutions to stay on one IK branch).
        q_init : array_like, shape (7,)
            Seed for the first point, rad.
        R : array_like, shape (3, 3), optional
            Orientation held along the path.
        **kwargs
            Passed to :meth:`ik`.

        Returns
        -------
        ndarray, shape (n, 7)
            Joint configurations, rad.
        """
        P = np.asarray(positions, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3:
            raise ValueError(f"positions must have shape (n, 3), got {P.shape}")
        out = np.empty((len(P), self.nq))
        q = self._q(q_init)
        for i, p in enumerate(P):
            q = self.ik(p, q, R=R, **kwargs)
            out[i] = q
        return out

    # ------------------------------------------------------------------ MuJoCo
    def ee_placement_in_link7(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose of the end-effector frame in the ``panda_link7`` (joint 7) frame.

        Returns
        -------
        pos : ndarray, shape (3,), m
        quat : ndarray, shape (4,), (w, x, y, z)
        """
        frame = self.model.frames[self.ee_frame_id]
        if frame.parentJoint != self.model.getJointId("panda_joint7"):
            raise RuntimeError("end-effector frame is not attached to panda_joint7")
        M = frame.placement
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(M.rotation).ravel())
        return M.translation.copy(), quat

    def mjcf_spec(self, *, timestep: float = 1e-3, visual: str = "collision") -> mujoco.MjSpec:
        """A fresh MuJoCo ``MjSpec`` of the arm built from the same URDF text.

        Robot meshes are visual only (``contype = conaffinity = 0``: the links neither collide
        with each other nor with the scene); a sphere of radius :data:`TIP_RADIUS` (geom ``tip``,
        ``contype = conaffinity = 1``, no mass) and a site ``ee`` sit at the end-effector point,
        plus a slightly larger site ``tip_touch`` for a touch sensor. Integrator ``implicitfast``
        (the URDF's joint damping of 0.003 N m s/rad is kept), elliptic friction cones with
        ``impratio = 10`` and the given timestep.

        Parameters
        ----------
        timestep : float
            Simulation step, s.
        visual : {"collision", "mesh"}
            Draw the robot with its collision meshes (fast to compile) or with the URDF's
            coloured ``.dae`` visuals converted to STL (:func:`visual_meshes`; the collision
            meshes are then kept in the hidden geom group 3). Physics are identical.

        Returns
        -------
        mujoco.MjSpec
        """
        if not (np.isfinite(timestep) and timestep > 0):
            raise ValueError(f"timestep must be a positive number of seconds, got {timestep}")
        if visual not in ("collision", "mesh"):
            raise ValueError(f"visual must be 'collision' or 'mesh', got {visual!r}")
        spec = mujoco.MjSpec.from_string(panda_urdf_xml())
        # Keep the (now non-colliding) meshes: with discardvisual MuJoCo would drop every geom
        # with contype = conaffinity = 0 at compile time.
        spec.compiler.discardvisual = False
        spec.option.timestep = timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        # Elliptic friction cones with a high impratio make static friction hold (creep of a
        # box loaded at 97 % of mu m g: ~3 mm/s with MuJoCo's defaults, < 0.1 mm/s with these).
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = 10.0
        for g in spec.geoms:
            g.contype = 0
            g.conaffinity = 0
            g.group = 1
            g.rgba = [0.92, 0.92, 0.95, 1.0]
        if visual == "mesh":
            self._add_visual_meshes(spec)
        link7 = spec.body("panda_link7")
        pos, quat = self.ee_placement_in_link7()
        tip = link7.add_geom()
        tip.name = "tip"
        tip.type = mujoco.mjtGeom.mjGEOM_SPHERE
        tip.size = [TIP_RADIUS, 0, 0]
        tip.pos = pos
        tip.contype = 1
        tip.conaffinity = 1
        tip.condim = 3
        # MuJoCo takes the larger friction of two touching geoms; the default 1.0 would override
        # every documented object friction (box 0.4, cap 0.5). A smooth steel/plastic probe is
        # given the lowest plausible value so the object's own coefficient is the one that acts.
        tip.friction = [0.2, 0.005, 0.0001]
        tip.mass = 0.0
        tip.density = 0.0
        tip.group = 0
        tip.rgba = [0.85, 0.2, 0.1, 1.0]
        site = link7.add_site()
        site.name = "ee"
        site.pos = pos
        site.quat = quat
        site.size = [0.005, 0, 0]
        touch = link7.add_site()
        touch.name = "tip_touch"
        touch.type = mujoco.mjtGeom.mjGEOM_SPHERE
        touch.pos = pos
        touch.size = [TIP_RADIUS * 1.5, 0, 0]
        touch.rgba = [0, 0, 0, 0]
        sens = spec.add_sensor()
        sens.name = "tip_touch"
        sens.type = mujoco.mjtSensor.mjSENS_TOUCH
        sens.objtype = mujoco.mjtObj.mjOBJ_SITE
        sens.objname = "tip_touch"
        return spec

    @staticmethod
    def _add_visual_meshes(spec: mujoco.MjSpec) -> None:
        meshes = visual_meshes()
        for g in spec.geoms:
            g.group = 3  # collision meshes: hidden in renders (MjvOption shows groups 0-2)
        for link, stem, xyz, rpy in urdf_visuals():
            body = spec.body(link)
            if body is None or stem not in meshes:
                continue
            quat = np.empty(4)
            mujoco.mju_euler2Quat(quat, rpy, "XYZ")
            for i, (path, rgba) in enumerate(meshes[stem]):
                mesh = spec.add_mesh()
                mesh.name = f"vis_{link}_{i}"
                mesh.file = path
                geom = body.add_geom()
                geom.type = mujoco.mjtGeom.mjGEOM_MESH
                geom.meshname = mesh.name
                geom.pos = xyz
                geom.quat = quat
                geom.rgba = list(rgba)
                geom.contype = 0
                geom.conaffinity = 0
                geom.group = 2
                geom.density = 0.0
                geom.mass = 0.0

    def mj_model(self, *, timestep: float = 1e-3, visual: str = "collision") -> mujoco.MjModel:
        """Compiled MuJoCo model of the bare arm (see :meth:`mjcf_spec`)."""
        return self.mjcf_spec(timestep=timestep, visual=visual).compile()
