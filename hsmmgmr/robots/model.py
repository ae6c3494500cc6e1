"""A robot's kinematics and inertia from a URDF (Pinocchio): what the skill needs of an arm.

The stiffness mapping (eq. 23) needs the end-effector Jacobian; the equilibrium reference of
contact demonstrations (the inverse of eq. 22) needs the mass matrix too. :class:`RobotModel`
gives both for any serial arm described by a URDF, so the CLI and :class:`hsmmgmr.skill.Skill`
work beyond the built-in Panda (:func:`panda_model`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import vector

__all__ = ["RobotModel", "panda_model"]


@dataclass
class RobotModel:
    """Kinematics of a fixed-base arm with one end-effector frame.

    Build with :meth:`from_urdf` (any arm) or :func:`panda_model` (the built-in Panda).

    Attributes
    ----------
    name : str
    n_joints : int
        Configuration size (revolute/prismatic joints; ``nq == nv`` is required).
    ee_frame : str
        Frame whose Jacobian :meth:`jacobian` returns.
    source : str
        The URDF path, or ``"panda"``.
    """

    model: pin.Model
    ee_frame: str
    source: str
    data: pin.Data = field(init=False, repr=False)
    frame_id: int = field(init=False)

    def __post_init__(self) -> None:
        if self.model.nq != self.model.nv:
            raise ValueError(
                f"{self.source}: the model has nq={self.model.nq} != nv={self.model.nv} "
                "(continuous or free joints); hsmmgmr needs one angle per joint"
            )
        if not self.model.existFrame(self.ee_frame):
            names = [f.name for f in self.model.frames if f.name != "universe"]
            raise ValueError(
                f"{self.source}: no frame named {self.ee_frame!r}; frames are {names} "
                "(give the end-effector with --ee-frame NAME)"
            )
        self.data = self.model.createData()
        self.frame_id = int(self.model.getFrameId(self.ee_frame))

    @classmethod
    def from_urdf(cls, path: str | Path, ee_frame: str) -> RobotModel:
        """Load a URDF (meshes are not needed: only kinematics and inertia are read)."""
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"{p}: no such URDF file")
        try:
            model = pin.buildModelFromUrdf(str(p))
        except (RuntimeError, ValueError) as exc:
            raise ValueError(f"{p}: Pinocchio could not read it as a URDF ({exc})") from None
        return cls(model=model, ee_frame=str(ee_frame), source=str(p))

    @property
    def name(self) -> str:
        return str(self.model.name)

    @property
    def n_joints(self) -> int:
        return int(self.model.nq)

    def _q(self, q: ArrayLike) -> NDArray[np.float64]:
        return vector("q", q, self.n_joints)

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """Geometric Jacobian of the end-effector frame, world-aligned axes.

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles, rad.

        Returns
        -------
        ndarray, shape (6, n)
            Rows 0-2 linear (m/s per rad/s), rows 3-5 angular velocity, world axes.
        """
        q = self._q(q)
        return pin.computeFrameJacobian(
            self.model, self.data, q, self.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).copy()

    def mass_matrix(self, q: ArrayLike) -> NDArray[np.float64]:
        """Joint-space inertia M(q), shape (n, n), kg m^2 (symmetrised)."""
        q = self._q(q)
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def ee_position(self, q: ArrayLike) -> NDArray[np.float64]:
        """End-effector position in the base frame, shape (3,), m."""
        q = self._q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id].translation.copy()


def panda_model() -> RobotModel:
    """The built-in Franka Panda (example-robot-data), end-effector at the flange/hand frame
    used by :class:`hsmmgmr.robots.panda.Panda`."""
    from hsmmgmr.robots.panda import Panda

    p = Panda()
    return RobotModel(model=p.model, ee_frame=p.model.frames[p.ee_frame_id].name, source="panda")
