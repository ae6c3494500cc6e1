"""Robot side of the stiffness mapping: joint stiffness (eq. 23), the clamp (eq. 10), limits.

``k_j = diag(J_r^T K_r J_r)`` (eq. 23 of the main paper) and the per-joint clamp
``K_min <= k <= K_max`` of eq. (10) (``docs/method.md`` section 2), the paper's limits for the
two tasks (:data:`PRESETS`) and the mapping constants that go with them. Each equation is one
unchecked kernel (:func:`joint_stiffness_diag`, :func:`clamp_joints`) used by the validating
public function and by :class:`hsmmgmr.emg.mapper.StiffnessMapper`'s per-tick path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import positive
from hsmmgmr.emg.cocontraction import check_gammas

__all__ = [
    "BOX_GAMMA1",
    "BOX_HAND_SCALE",
    "BUTTON_GAMMA1",
    "BUTTON_HAND_SCALE",
    "DEFAULT_GAMMA",
    "DEFAULT_GAMMA1",
    "DEFAULT_GAMMA2",
    "HAND_SHAPES",
    "PRESETS",
    "RULE_REST_RATIO",
    "RULE_TASK_RATIO",
    "StiffnessLimits",
    "clamp_joints",
    "clamp_stiffness",
    "joint_stiffness_diag",
    "robot_joint_stiffness",
    "translational_jacobian",
]

FloatArray = NDArray[np.float64]


def translational_jacobian(jacobian: ArrayLike, name: str = "jacobian") -> FloatArray:
    """The translational rows of a robot Jacobian, checked: (3, n) or (T, 3, n), m/rad.

    Parameters
    ----------
    jacobian : array_like, shape (3, n), (6, n), (T, 3, n) or (T, 6, n)
        End-effector Jacobian in the base frame, translational rows first.
    name : str
        Argument name used in error messages.

    Returns
    -------
    ndarray, shape (3, n) or (T, 3, n)
        A view of the first three rows.
    """
    jac = np.asarray(jacobian, dtype=np.float64)
    if jac.ndim not in (2, 3) or jac.shape[-2] not in (3, 6):
        raise ValueError(
            f"{name} must be (3, n), (6, n), (T, 3, n) or (T, 6, n) with translational rows "
            f"first, got shape {jac.shape}"
        )
    bad = ~np.isfinite(jac)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} has a non-finite value at index {idx}")
    return jac[..., :3, :]


def joint_stiffness_diag(k_robot: FloatArray, jac_t: FloatArray) -> FloatArray:
    """Eq. (23) without argument checks: ``diag(J^T K J)``, shape (..., n).

    ``k_i = sum_ab J[a, i] K[a, b] J[b, i]`` for ``K`` (..., 3, 3) and translational ``J``
    (..., 3, n) (broadcast against each other). For callers that validated once; see
    :func:`robot_joint_stiffness`.
    """
    return np.sum(np.matmul(k_robot, jac_t) * jac_t, axis=-2)


def robot_joint_stiffness(k_robot: ArrayLike, jacobian: ArrayLike) -> FloatArray:
    """Robot joint stiffness ``k_j = diag(J_r^T K_r J_r)``, eq. (23).

    Only the diagonal is kept, as the paper's controller uses a diagonal ``K_j`` (eq. 22).

    Parameters
    ----------
    k_robot : array_like, shape (3, 3) or (T, 3, 3)
        Robot endpoint (translational) stiffness ``K_r``, N/m.
    jacobian : array_like, shape (T, 3, n) or (T, 6, n), or (3, n) / (6, n)
        Robot Jacobian of the end effector in the base frame with the translational rows
        first (rows 3: of a 6-row Jacobian are ignored), m/rad.

    Returns
    -------
    k : ndarray, shape (T, n) or (n,)
        Joint stiffness, Nm/rad (``>= 0`` for a positive semi-definite ``K_r``).
    """
    kr = np.asarray(k_robot, dtype=np.float64)
    jac = translational_jacobian(jacobian, "jacobian")
    if kr.shape[-2:] != (3, 3):
        raise ValueError(f"k_robot must be (..., 3, 3), got {kr.shape}")
    if not np.all(np.isfinite(kr)):
        raise ValueError("k_robot must be finite")
    return joint_stiffness_diag(kr, jac)


def clamp_joints(k: FloatArray, k_min: FloatArray, k_max: FloatArray) -> FloatArray:
    """Eq. (10)'s clamp without argument checks: ``min(max(k, k_min), k_max)`` per joint."""
    return np.minimum(np.maximum(k, k_min), k_max)


def clamp_stiffness(k: ArrayLike, limits: StiffnessLimits) -> FloatArray:
    """Per-joint clamp of eq. (10): ``k_min <= k <= k_max``.

    The paper writes eq. (10) for the endpoint stiffness ``K_r`` but gives the limits per joint
    in Nm/rad (section III); ``docs/method.md`` fixes that the clamp is applied to each joint.

    Parameters
    ----------
    k : array_like, shape (..., n)
        Joint stiffness, Nm/rad.
    limits : StiffnessLimits
        Per-joint ``k_min`` and ``k_max`` of length ``n``.

    Returns
    -------
    k_clamped : ndarray, shape (..., n)
    """
    arr = np.asarray(k, dtype=np.float64)
    if arr.shape[-1:] != limits.k_min.shape:
        raise ValueError(f"k has {arr.shape[-1:]} joints, limits have {limits.k_min.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("k must be finite")
    return clamp_joints(arr, limits.k_min, limits.k_max)


#: gamma of eq. (10), the paper's value (section III-B). Kept for every preset: the task-specific
#: scale of the robot's stiffness is set by the normalisation (``StiffnessLimits.hand_scale``).
DEFAULT_GAMMA = 15.0
#: gamma1 of eq. (9) for explicit limits (a ``StiffnessLimits`` built without mapping constants)
#: and the mapping before the per-task presets: c from 1 to 20. The presets ``"button"`` and
#: ``"box"`` carry their own value, derived by the rule of docs/stiffness.md.
DEFAULT_GAMMA1 = 19.0
#: gamma2 of eq. (9), per unit p; not given in the paper. c covers 90 % of its range
#: (tanh(gamma2 p / 2) = 0.9) at p = 0.98, i.e. both muscles at 50 % MVC, so the realistic
#: co-contraction range of a demonstration (0-50 % MVC) is graded rather than saturated.
DEFAULT_GAMMA2 = 3.0

#: Shapes of the normalised hand stiffness (see :class:`hsmmgmr.emg.mapper.StiffnessMapper`).
HAND_SHAPES = ("human", "isotropic")


@dataclass(frozen=True)
class StiffnessLimits:
    """Per-joint robot stiffness limits of eq. (10) and the mapping constants that go with them.

    Attributes
    ----------
    k_min, k_max : (n,) arrays, Nm/rad
        ``K_r^min``, ``K_r^max`` of eq. (10), applied per joint.
    hand_scale : float, N/m
        Mean principal stiffness of the normalised relaxed hand: the robot's endpoint
        stiffness at rest has mean eigenvalue ``gamma * hand_scale`` N/m, and
        ``gamma * hand_scale * c(p)`` with co-contraction. 1.0 (the mapping before the
        per-task presets) for limits built without it.
    hand_shape : {"human", "isotropic"}
        Shape of the normalised hand stiffness: the human arm model's ellipsoid at its fixed
        posture (``"human"``, the default for explicit limits) or the relaxed hand taken as
        the unit, ``K_c(0)^{-1/2} K_c(p) K_c(0)^{-1/2} = c(p) I`` (``"isotropic"``, the task
        presets).
    gamma1, gamma2 : float
        Coefficients of eq. (9) (dimensionless; 1/p).
    """

    k_min: FloatArray
    k_max: FloatArray
    hand_scale: float = 1.0
    hand_shape: str = "human"
    gamma1: float = DEFAULT_GAMMA1
    gamma2: float = DEFAULT_GAMMA2

    def __post_init__(self) -> None:
        kmin = np.asarray(self.k_min, dtype=np.float64).copy()
        kmax = np.asarray(self.k_max, dtype=np.float64).copy()
        if kmin.ndim != 1 or kmin.shape != kmax.shape:
            raise ValueError(f"k_min and k_max must be 1-D of equal length: {kmin}, {kmax}")
        if not (np.all(np.isfinite(kmin)) and np.all(np.isfinite(kmax))):
            raise ValueError("k_min and k_max must be finite")
        if np.any(kmin < 0) or np.any(kmin > kmax):
            raise ValueError(f"need 0 <= k_min <= k_max per joint, got {kmin}, {kmax}")
        kmin.setflags(write=False)
        kmax.setflags(write=False)
        object.__setattr__(self, "k_min", kmin)
        object.__setattr__(self, "k_max", kmax)
        positive(self.hand_scale, "hand_scale", "N/m")
        if self.hand_shape not in HAND_SHAPES:
            raise ValueError(f"hand_shape must be one of {HAND_SHAPES}, got {self.hand_shape!r}")
        check_gammas(self.gamma1, self.gamma2)


#: Mapping constants of the task presets, from the rule of docs/stiffness.md section 1
#: (``hsmmgmr.robots.teacher.derive_mapping_constants`` recomputes them from the limits, the
#: Panda's Jacobians along the teacher's nominal path and the person's nominal co-contraction;
#: a test checks that these rounded values match it):
#:
#: - ``hand_shape="isotropic"``: with the fixed human posture the ellipsoid's shape is ours,
#:   not the person's, and the human one (eigenvalues 28 : 57 : 343 N/m) makes joint 4 of the
#:   Panda 5-7 times stiffer than joint 2 at the same c(p), more than K_max / K_min allows.
#: - ``hand_scale``: the relaxed hand at the least favourable free-motion posture of the task's
#:   nominal path puts the least loaded of joints 1-4 at ``RULE_REST_RATIO`` (1.25) x K_min.
#: - ``gamma1`` (``gamma2 = 3``): the person's nominal task co-contraction puts the most loaded
#:   of joints 1-4 at the least favourable contact posture at ``RULE_TASK_RATIO`` (0.8) x K_max.
RULE_REST_RATIO = 1.25
RULE_TASK_RATIO = 0.8
BUTTON_HAND_SCALE = 3.33
BUTTON_GAMMA1 = 2.36
BOX_HAND_SCALE = 3.22
BOX_GAMMA1 = 2.48

#: Paper section III-B (button pressing) and III-C (box pushing), Nm/rad; the paper gives the
#: same K_min for both tasks. With the mapping constants above.
PRESETS: dict[str, StiffnessLimits] = {
    "button": StiffnessLimits(
        k_min=np.array([10.0, 10.0, 10.0, 10.0, 1.0, 1.0, 0.5]),
        k_max=np.array([80.0, 80.0, 80.0, 60.0, 30.0, 20.0, 10.0]),
        hand_scale=BUTTON_HAND_SCALE,
        hand_shape="isotropic",
        gamma1=BUTTON_GAMMA1,
        gamma2=DEFAULT_GAMMA2,
    ),
    "box": StiffnessLimits(
        k_min=np.array([10.0, 10.0, 10.0, 10.0, 1.0, 1.0, 0.5]),
        k_max=np.array([100.0, 90.0, 80.0, 60.0, 30.0, 20.0, 10.0]),
        hand_scale=BOX_HAND_SCALE,
        hand_shape="isotropic",
        gamma1=BOX_GAMMA1,
        gamma2=DEFAULT_GAMMA2,
    ),
}
