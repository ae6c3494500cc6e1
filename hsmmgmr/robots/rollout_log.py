"""The log of a rollout (:class:`RolloutLog`): samples at ``log_dt``, events, settings; with
``.npz`` and CSV writers. Written by :func:`hsmmgmr.robots.rollout.rollout` (which re-exports
it).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hsmmgmr._atomic import atomic_write

__all__ = ["ARRAY_FIELDS", "RolloutLog"]

#: The per-sample arrays of a :class:`RolloutLog`, in file order.
ARRAY_FIELDS = (
    "time",
    "q",
    "dq",
    "q_cmd",
    "dq_cmd",
    "k",
    "tau",
    "ee_pos",
    "ee_quat",
    "contact_force",
    "force_norm",
    "touch_force",
    "object_pos",
    "object_quat",
    "perturbation_force",
)
# Fields a file written before they existed may lack: name -> trailing shape (zeros when absent).
_OPTIONAL_FIELDS = {"perturbation_force": (3,)}
_COLS = {
    "q": [f"q{i}" for i in range(1, 8)],
    "dq": [f"dq{i}" for i in range(1, 8)],
    "q_cmd": [f"q_cmd{i}" for i in range(1, 8)],
    "dq_cmd": [f"dq_cmd{i}" for i in range(1, 8)],
    "k": [f"k{i}" for i in range(1, 8)],
    "tau": [f"tau{i}" for i in range(1, 8)],
    "ee_pos": ["ee_x", "ee_y", "ee_z"],
    "ee_quat": ["ee_qw", "ee_qx", "ee_qy", "ee_qz"],
    "contact_force": ["fx", "fy", "fz"],
    "object_pos": ["obj_x", "obj_y", "obj_z"],
    "object_quat": ["obj_qw", "obj_qx", "obj_qy", "obj_qz"],
    "perturbation_force": ["pert_fx", "pert_fy", "pert_fz"],
}


@dataclass
class RolloutLog:
    """Samples of one rollout at ``log_dt`` (N samples); SI units, world frame.

    Attributes
    ----------
    time : ndarray, shape (N,)
        Simulation time, s.
    q, dq : ndarray, shape (N, 7)
        Measured joint angles (rad) and velocities (rad/s).
    q_cmd, dq_cmd : ndarray, shape (N, 7)
        Commanded joint angles (rad) and velocities (rad/s) used by the controller at that tick.
    k : ndarray, shape (N, 7)
        Joint stiffness, N m/rad.
    tau : ndarray, shape (N, 7)
        Applied joint torque, N m (after the torque limits).
    ee_pos : ndarray, shape (N, 3)
        End-effector point (``panda_hand_tcp``, the probe centre), m.
    ee_quat : ndarray, shape (N, 4)
        End-effector orientation, quaternion (w, x, y, z).
    contact_force : ndarray, shape (N, 3)
        Force the probe exerts on the environment (``mj_contactForce``), N.
    force_norm : ndarray, shape (N,)
        Its norm, N.
    touch_force : ndarray, shape (N,)
        Touch-sensor reading at the probe (normal force), N.
    object_pos : ndarray, shape (N, 3)
        Button: cap-top centre; box: box centre; m.
    object_quat : ndarray, shape (N, 4)
        Box orientation (w, x, y, z); (1, 0, 0, 0) for the button.
    events : dict
        Task events (:meth:`hsmmgmr.robots.scenes.Scene.events`) plus ``diverged`` (bool) and,
        for the button, ``trigger_time`` in s or None.
    success : bool
        Task success (button triggered / box in the target region at the end), False if the
        rollout diverged.
    meta : dict
        Settings of the run (dt, policy_dt, log_dt, controller, task name, perturbations).
    perturbation_force : ndarray, shape (N, 3)
        Sum of the external forces the perturbations applied at the end-effector point during
        the step that starts at the sample time, N, world frame (zeros without perturbations;
        zeros when omitted, and when read from a file that predates the field).
    """

    time: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_cmd: np.ndarray
    dq_cmd: np.ndarray
    k: np.ndarray
    tau: np.ndarray
    ee_pos: np.ndarray
    ee_quat: np.ndarray
    contact_force: np.ndarray
    force_norm: np.ndarray
    touch_force: np.ndarray
    object_pos: np.ndarray
    object_quat: np.ndarray
    events: dict = field(default_factory=dict)
    success: bool = False
    meta: dict = field(default_factory=dict)
    perturbation_force: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.perturbation_force is None:
            self.perturbation_force = np.zeros((len(self.time), 3))

    def __len__(self) -> int:
        return len(self.time)

    def to_npz(self, path) -> Path:
        """Write all arrays plus ``events``/``success``/``meta`` (as JSON) to ``path`` (.npz)."""
        path = Path(path)
        arrays = {name: getattr(self, name) for name in ARRAY_FIELDS}
        extra = json.dumps(
            {"events": _jsonable(self.events), "success": self.success, "meta": self.meta}
        )
        # the name np.savez(path) would write (it appends .npz), replaced atomically
        target = path if str(path).endswith(".npz") else Path(f"{path}.npz")
        with atomic_write(target, "wb") as fh:
            np.savez(fh, **arrays, info=np.array(extra))
        return path

    @classmethod
    def from_npz(cls, path) -> RolloutLog:
        """Read a file written by :meth:`to_npz` (older files may lack ``_OPTIONAL_FIELDS``)."""
        with np.load(Path(path), allow_pickle=False) as z:
            n = len(z["time"])
            arrays = {
                name: np.zeros((n, *_OPTIONAL_FIELDS[name]))
                if name in _OPTIONAL_FIELDS and name not in z.files
                else z[name]
                for name in ARRAY_FIELDS
            }
            info = json.loads(str(z["info"]))
        return cls(**arrays, events=info["events"], success=info["success"], meta=info["meta"])

    def to_csv(self, path) -> Path:
        """Write the samples as CSV (header row; events/success as ``#`` comment lines)."""
        path = Path(path)
        header, cols = ["time"], [self.time[:, None]]
        for name in ARRAY_FIELDS[1:]:
            arr = getattr(self, name)
            if arr.ndim == 1:
                header.append(name)
                cols.append(arr[:, None])
            else:
                header += _COLS[name]
                cols.append(arr)
        data = np.hstack(cols) if len(self.time) else np.zeros((0, len(header)))
        comment = "# " + json.dumps({"events": _jsonable(self.events), "success": self.success})
        with atomic_write(path, "w") as f:
            f.write(comment + "\n")
            f.write(",".join(header) + "\n")
            np.savetxt(f, data, delimiter=",", fmt="%.9g")
        return path


def _jsonable(d: dict) -> dict:
    out = {}
    for key, v in d.items():
        if isinstance(v, np.ndarray):
            out[key] = v.tolist()
        elif isinstance(v, np.generic):
            out[key] = v.item()
        else:
            out[key] = v
    return out
