"""Human arm model: joint stiffness (eq. 7), endpoint stiffness (eq. 5) and the arm's Jacobian.

Section II-B of the main paper (``../shared/seeds/001_*``) with the conventions of
``docs/method.md`` section 2: ``K_J = c(p) K_J^min`` (diagonal) and
``K_c = J^{+T} K_J J^{+}`` with ``G_J`` dropped, for a documented 3-DoF shoulder-elbow arm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import positive

__all__ = [
    "HumanArm",
    "cartesian_stiffness",
    "human_arm_jacobian",
    "human_joint_stiffness",
]

FloatArray = NDArray[np.float64]


def human_joint_stiffness(c: ArrayLike, k_joint_min: ArrayLike) -> FloatArray:
    """Human joint stiffness ``K_J = c(p) K_J^min``, eq. (7), with a diagonal ``K_J^min``.

    Parameters
    ----------
    c : array_like, shape () or (T,)
        Stiffness factor c(p), eq. (9), from
        :func:`hsmmgmr.emg.cocontraction.stiffness_factor` (dimensionless, ``>= 0``).
    k_joint_min : array_like, shape (n,)
        Diagonal of the minimal (relaxed) joint stiffness ``K_J^min``, Nm/rad.

    Returns
    -------
    K_J : ndarray, shape (n, n) or (T, n, n)
        Diagonal joint stiffness matrices, Nm/rad.
    """
    c_arr = np.asarray(c, dtype=np.float64)
    kmin = np.asarray(k_joint_min, dtype=np.float64)
    if kmin.ndim != 1 or not np.all(np.isfinite(kmin)) or np.any(kmin <= 0):
        raise ValueError(f"k_joint_min must be a 1-D array of positive finite values, got {kmin}")
    if c_arr.ndim > 1:
        raise ValueError(f"c must be a scalar or 1-D (T,), got shape {c_arr.shape}")
    if not np.all(np.isfinite(c_arr)) or np.any(c_arr < 0):
        raise ValueError("c must be finite and >= 0")
    return c_arr[..., None, None] * np.diag(kmin)


def cartesian_stiffness(
    k_joint: ArrayLike, jacobian: ArrayLike, rcond: float = 1e-10
) -> FloatArray:
    """Endpoint (Cartesian) stiffness ``K_c = J^{+T} K_J J^{+}``, eq. (5) with ``G_J`` dropped.

    The paper drops ``G_J`` (external force and gravity terms, eq. 6), following its ref. [23].
    ``J^+`` is the Moore-Penrose pseudo-inverse, so the formula also holds for a redundant arm.
    For a square, non-singular ``J`` it is the exact inverse and ``J^T K_c J = K_J``.

    Parameters
    ----------
    k_joint : array_like, shape (..., n, n)
        Joint stiffness, Nm/rad.
    jacobian : array_like, shape (..., m, n)
        Translational Jacobian of the arm endpoint, m/rad.
    rcond : float
        Cut-off for small singular values in the pseudo-inverse.

    Returns
    -------
    K_c : ndarray, shape (..., m, m)
        Endpoint stiffness, N/m (symmetric).
    """
    kj = np.asarray(k_joint, dtype=np.float64)
    jac = np.asarray(jacobian, dtype=np.float64)
    if kj.shape[-1] != kj.shape[-2] or jac.shape[-1] != kj.shape[-1]:
        raise ValueError(
            f"k_joint (..., n, n) and jacobian (..., m, n) do not match: {kj.shape}, {jac.shape}"
        )
    if not (np.all(np.isfinite(kj)) and np.all(np.isfinite(jac))):
        raise ValueError("k_joint and jacobian must be finite")
    jp = np.linalg.pinv(jac, rcond=rcond)  # (..., n, m)
    kc = np.swapaxes(jp, -1, -2) @ kj @ jp
    # symmetrise: removes round-off asymmetry so eigen-decompositions downstream stay real
    return 0.5 * (kc + np.swapaxes(kc, -1, -2))


def human_arm_jacobian(
    posture: ArrayLike, upper_arm_length: float, forearm_length: float
) -> FloatArray:
    """Translational Jacobian of a 3-DoF shoulder-elbow arm (wrist position w.r.t. shoulder).

    Frame (also the robot base frame, see :class:`HumanArm`): x forward, y left, z up, origin
    at the shoulder. Joint angles ``posture = (theta1, theta2, theta3)``, rad:

    - ``theta1`` shoulder flexion: 0 with the upper arm hanging down, pi/2 pointing forward;
    - ``theta2`` shoulder horizontal rotation about the vertical axis (positive to the left);
    - ``theta3`` elbow flexion (0 = straight arm), in the plane of the upper arm and z.

    Wrist position: with ``r = L1 sin(t1) + L2 sin(t1 + t3)``,
    ``x = cos(t2) r``, ``y = sin(t2) r``, ``z = -(L1 cos(t1) + L2 cos(t1 + t3))``.

    Returns
    -------
    J : ndarray, shape (3, 3)
        ``d(x, y, z) / d(theta1, theta2, theta3)``, m/rad.
    """
    q = np.asarray(posture, dtype=np.float64)
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        raise ValueError(f"posture must be 3 finite angles (rad), got {posture!r}")
    l1, l2 = float(upper_arm_length), float(forearm_length)
    t1, t2, t3 = q
    s1, c1 = np.sin(t1), np.cos(t1)
    s13, c13 = np.sin(t1 + t3), np.cos(t1 + t3)
    s2, c2 = np.sin(t2), np.cos(t2)
    r = l1 * s1 + l2 * s13
    dr1 = l1 * c1 + l2 * c13
    dr3 = l2 * c13
    return np.array(
        [
            [c2 * dr1, -s2 * r, c2 * dr3],
            [s2 * dr1, c2 * r, s2 * dr3],
            [r, 0.0, l2 * s13],
        ]
    )


@dataclass(frozen=True)
class HumanArm:
    """Documented human arm model for eqs. (5) and (7).

    A 3-DoF shoulder-elbow arm (shoulder flexion, shoulder horizontal rotation, elbow
    flexion; see :func:`human_arm_jacobian`); the wrist is the endpoint whose stiffness is
    mapped onto the robot end effector.

    Segment lengths (Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed.,
    2009, fig. 4.1, segment length as a fraction of body height H): upper arm (shoulder to
    elbow) 0.186 H, forearm (elbow to wrist) 0.146 H. Default H = 1.75 m gives 0.326 m and
    0.256 m.

    Minimal joint stiffness ``K_J^min`` (diagonal, Nm/rad): default (10, 10, 5) for
    (shoulder flexion, shoulder horizontal rotation, elbow). This is the order of the
    single-joint stiffness measured at the lowest co-contraction levels during posture
    maintenance in the horizontal plane (Mussa-Ivaldi, Hogan & Bizzi 1985, J. Neurosci.
    5(10):2732-2743; Gomi & Osu 1998, J. Neurosci. 18(21):8965-8978): about 10 Nm/rad at the
    shoulder and roughly half of that at the elbow. The value is representative, not a
    subject's identification (the paper leaves that calibration out, section II-B). With the
    default, normalised mapping of :class:`hsmmgmr.emg.mapper.StiffnessMapper` only the ratios
    between the three entries matter, not their scale.

    Posture: we have no human joint angles in the data, so the arm is held at a fixed nominal
    posture (``posture``, rad), default (30 deg, 0, 60 deg): upper arm 30 deg forward of
    vertical, forearm horizontal pointing forward, the typical posture for pressing a button
    or pushing a box in front of the body. The human frame is aligned with the robot base
    frame (x forward, y left, z up): in the paper's teleoperation set-up the demonstrator
    faces the same way as the robot. Because the posture is fixed, ``K_c`` depends on p only
    through the scalar c(p).

    Parameters
    ----------
    height : float
        Body height H, m.
    upper_arm_ratio, forearm_ratio : float
        Segment lengths as fractions of H (Winter).
    k_joint_min : tuple of 3 floats
        Diagonal of ``K_J^min``, Nm/rad.
    posture : tuple of 3 floats
        Nominal joint angles, rad.
    """

    height: float = 1.75
    upper_arm_ratio: float = 0.186
    forearm_ratio: float = 0.146
    k_joint_min: tuple[float, float, float] = (10.0, 10.0, 5.0)
    posture: tuple[float, float, float] = (float(np.radians(30.0)), 0.0, float(np.radians(60.0)))

    def __post_init__(self) -> None:
        for name in ("height", "upper_arm_ratio", "forearm_ratio"):
            positive(getattr(self, name), f"HumanArm.{name}")
        kmin = np.asarray(self.k_joint_min, dtype=np.float64)
        if kmin.shape != (3,) or not np.all(np.isfinite(kmin)) or np.any(kmin <= 0):
            raise ValueError(f"HumanArm.k_joint_min must be 3 positive values, got {kmin}")
        jac = self.jacobian()
        if np.linalg.matrix_rank(jac, tol=1e-6) < 3:
            raise ValueError(
                f"HumanArm.posture {self.posture} is singular (straight elbow or arm along "
                "the vertical); choose a bent elbow and a flexed shoulder"
            )

    @property
    def upper_arm_length(self) -> float:
        """Shoulder-to-elbow length, m."""
        return self.upper_arm_ratio * self.height

    @property
    def forearm_length(self) -> float:
        """Elbow-to-wrist length, m."""
        return self.forearm_ratio * self.height

    def jacobian(self, posture: ArrayLike | None = None) -> FloatArray:
        """Translational Jacobian (3, 3), m/rad, at ``posture`` (default: the nominal one)."""
        q = self.posture if posture is None else posture
        return human_arm_jacobian(q, self.upper_arm_length, self.forearm_length)

    def cartesian_stiffness(
        self, c: ArrayLike = 1.0, posture: ArrayLike | None = None
    ) -> FloatArray:
        """Hand stiffness ``K_c`` (3, 3) or (T, 3, 3), N/m, from eqs. (7) and (5)."""
        kj = human_joint_stiffness(c, self.k_joint_min)
        return cartesian_stiffness(kj, self.jacobian(posture))
