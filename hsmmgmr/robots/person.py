"""The simulated person of the cooperative-holding task (seed 002): arm, muscles, sEMG, drift.

Person (:class:`PlanarArm`, :func:`muscle_excitation`, :class:`MuscleSet`): a planar 2-link
arm (shoulder, elbow) in the sagittal x-z plane, standing at the far side of the load and
facing the robot, segment lengths of :class:`hsmmgmr.emg.HumanArm` (Winter 2009: 0.186 H and
0.146 H, H = 1.75 m). Four muscles, one flexor/extensor pair per joint: clavicular and
scapular deltoid at the shoulder (DELC, DELS), biceps and triceps at the elbow (BB, TB), with
constant moment arms, so ``tau_j = T_j (a_flexor - a_extensor)`` with the joint's maximal
torque ``T_j``. The excitation that realises a torque with co-contraction ``c`` is the smooth
positive solution ``e_f,e = sqrt((tau/2T)^2 + c^2) +- tau/2T`` (:func:`muscle_excitation`);
the force follows the excitation through the second-order activation dynamics of seed 002
eq. (23) with an electromechanical delay (:func:`hsmmgmr.emg.activation_filter_coeffs`).

sEMG (:class:`EMGModel`): each electrode picks up its own muscle and, with cross-talk, its
neighbour; each muscle has its own band-limited carrier from :func:`hsmmgmr.emg.synthesize_emg`
(so a mix of two muscles has the RMS of a sum of independent signals, not a sum of envelopes),
plus white sensor noise, at 200 Hz.

Drift (:class:`Drift`): the seed's failure case - the activation-to-sEMG relation changes over
the minutes after calibration. Three seeded components, all growing with the same saturating
clock ``s(t) = 1 - exp(-(t_gap + t) / tau)`` (calibration at s = 0; the task starts
``t_gap`` = 120 s later; ``tau`` = 180 s):

1. electrode gain of channel ``i``: ``1 + delta_i s`` with ``delta_i ~ U(-0.3, 0.3)``;
2. electrode shift / synergy mix: each agonist-antagonist pair is mixed by an angle
   ``phi s`` with ``|phi| ~ U(0.1, 0.3)`` rad (an electrode picks up ``cos(phi s)`` of its own
   muscle and the base cross-talk -/+ ``sin(phi s)`` of its pair, see :meth:`Drift.mixing`);
3. coordination: the co-contraction floor rises from ``c0`` by ``kappa s`` (``kappa ~
   U(0.02, 0.06)``), which changes the sEMG without changing the force.

3-D person (seed 002 section 4.3, :class:`SpatialArm`, :func:`muscle_set_3d`): the planar
2-link arm above in a vertical plane that turns about the vertical through the shoulder by a
shoulder azimuth ``psi`` (joints ``(psi, theta1, theta2)``; a 3x3 hand Jacobian, so the 3-D
hand force is ``J^-T tau``). Eight muscles in four agonist/antagonist pairs (:data:`MUSCLES_3D`):
shoulder flexion/extension (DELC/DELS) and elbow flexion/extension (BB/TB) as in 2-D, shoulder
horizontal adduction/abduction (PEC/INF, on ``psi``) and shoulder abduction/adduction
(DELM/LAT, whose moment arm has components on both ``psi`` and ``theta1``: 0.6 and 0.8 of
its maximal torque). Four pairs on three joints are redundant: the pair drives are the
minimum-norm solution (:meth:`MuscleSet.pair_drive`). The drift draws one gain per channel and
one mixing angle per pair, as above.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr.emg import HumanArm, activation_filter_coeffs, synthesize_emg

__all__ = [
    "GRAVITY",
    "MUSCLES",
    "Drift",
    "EMGModel",
    "MuscleSet",
    "MUSCLES_3D",
    "PlanarArm",
    "SpatialArm",
    "muscle_excitation",
    "muscle_set_3d",
    "solve_transpose_2x2",
]

FloatArray = NDArray[np.float64]

GRAVITY = 9.81
#: Muscle (and sEMG channel) order: shoulder flexor, shoulder extensor, elbow flexor, extensor.
MUSCLES = ("DELC", "DELS", "BB", "TB")
#: 3-D order: the four of :data:`MUSCLES`, then horizontal adduction/abduction (pectoralis
#: major, infraspinatus) and abduction/adduction (middle deltoid, latissimus dorsi).
MUSCLES_3D = ("DELC", "DELS", "BB", "TB", "PEC", "INF", "DELM", "LAT")


@dataclass(frozen=True)
class PlanarArm:
    """Planar shoulder-elbow arm in the robot's x-z plane, facing -x (towards the robot).

    Joint angles: ``theta1`` of the upper arm from the person's forward horizontal (up
    positive: shoulder flexion), ``theta2`` of the forearm relative to the upper arm (elbow
    flexion positive). Elbow below the shoulder-hand line.

    Parameters
    ----------
    shoulder : (float, float)
        Shoulder (x, z) in the world, m.
    l1, l2 : float
        Upper arm and forearm lengths, m (default: :class:`hsmmgmr.emg.HumanArm`'s).
    """

    shoulder: tuple[float, float] = (1.05, 0.80)
    l1: float = field(default_factory=lambda: HumanArm().upper_arm_length)
    l2: float = field(default_factory=lambda: HumanArm().forearm_length)

    def ik(self, hand_xz: ArrayLike) -> FloatArray:
        """Joint angles (2,) rad of the hand at world (x, z), m; ValueError if out of reach."""
        x, z = (float(v) for v in np.asarray(hand_xz, dtype=np.float64)[:2])
        u, w = self.shoulder[0] - x, z - self.shoulder[1]
        c2 = (u * u + w * w - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        if not -1.0 < c2 < 1.0:
            raise ValueError(f"hand (x, z) = ({x:.3f}, {z:.3f}) m is out of the arm's reach")
        t2 = float(np.arccos(c2))
        t1 = float(np.arctan2(w, u) - np.arctan2(self.l2 * np.sin(t2), self.l1 + self.l2 * c2))
        return np.array([t1, t2])

    def jacobian(self, theta: FloatArray) -> FloatArray:
        """d(hand world x, z)/d(theta1, theta2), (2, 2), m/rad."""
        t1, t12 = theta[0], theta[0] + theta[1]
        # person frame (u forward = -x world, w up): du = -l1 s1 - l2 s12, dw = l1 c1 + l2 c12
        du1 = -self.l1 * np.sin(t1) - self.l2 * np.sin(t12)
        du2 = -self.l2 * np.sin(t12)
        dw1 = self.l1 * np.cos(t1) + self.l2 * np.cos(t12)
        dw2 = self.l2 * np.cos(t12)
        return np.array([[-du1, -du2], [dw1, dw2]])

    def force_to_torque(self, theta: FloatArray, force_xz: FloatArray) -> FloatArray:
        """Joint torques (2,) N m that hold the hand force (x, z) N: ``J^T F``."""
        return self.jacobian(theta).T @ force_xz

    def torque_to_force(self, theta: FloatArray, tau: FloatArray) -> FloatArray:
        """Hand force (x, z) N from joint torques (2,) N m: ``J^-T tau`` (eq. 9's role)."""
        return solve_transpose_2x2(self.jacobian(theta), tau)


def solve_transpose_2x2(J: FloatArray, tau: FloatArray) -> FloatArray:
    """``F`` with ``J^T F = tau`` for a (2, 2) ``J`` (closed form; the 200 Hz loop's path).

    Raises ValueError at a singular posture (straight elbow)."""
    det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    if abs(det) < 1e-9:
        raise ValueError("arm Jacobian is singular (straight elbow): hand force undefined")
    # (J^T)^-1 = [[J11, -J10], [-J01, J00]] / det
    return (
        np.array([J[1, 1] * tau[0] - J[1, 0] * tau[1], -J[0, 1] * tau[0] + J[0, 0] * tau[1]]) / det
    )


@dataclass(frozen=True)
class SpatialArm:
    """3-DoF arm: :class:`PlanarArm`'s shoulder-elbow chain in a vertical plane that turns
    about the vertical through the shoulder by the azimuth ``psi`` (module docstring).

    Joints ``(psi, theta1, theta2)``: ``psi = 0`` faces -x (towards the robot), positive
    towards -y; ``theta1``, ``theta2`` as in :class:`PlanarArm` within the turned plane.

    Parameters
    ----------
    shoulder : (float, float, float)
        Shoulder (x, y, z) in the world, m.
    l1, l2 : float
        Upper arm and forearm lengths, m.
    """

    shoulder: tuple[float, float, float] = (1.15, 0.15, 0.75)
    l1: float = field(default_factory=lambda: HumanArm().upper_arm_length)
    l2: float = field(default_factory=lambda: HumanArm().forearm_length)

    def _planar(self) -> PlanarArm:
        return PlanarArm((0.0, 0.0), self.l1, self.l2)

    def forward(self, theta: ArrayLike) -> FloatArray:
        """Hand position (3,) m of joint angles ``(psi, theta1, theta2)`` rad."""
        psi, t1, t2 = (float(v) for v in np.asarray(theta, dtype=np.float64))
        u = self.l1 * np.cos(t1) + self.l2 * np.cos(t1 + t2)
        w = self.l1 * np.sin(t1) + self.l2 * np.sin(t1 + t2)
        sx, sy, sz = self.shoulder
        return np.array([sx - u * np.cos(psi), sy - u * np.sin(psi), sz + w])

    def ik(self, hand: ArrayLike) -> FloatArray:
        """Joint angles (3,) rad of the hand at world (x, y, z) m; ValueError if out of reach."""
        x, y, z = (float(v) for v in np.asarray(hand, dtype=np.float64)[:3])
        dx, dy = x - self.shoulder[0], y - self.shoulder[1]
        u = float(np.hypot(dx, dy))
        if u < 1e-6:
            raise ValueError(
                "hand is out of the arm's reach: directly above or below the shoulder, where "
                "the model's azimuth is undefined"
            )
        psi = float(np.arctan2(-dy, -dx))
        # the planar chain in the turned plane: forward distance u, height z - z_s
        t = self._planar().ik((-u, z - self.shoulder[2]))
        return np.array([psi, t[0], t[1]])

    def jacobian(self, theta: FloatArray) -> FloatArray:
        """d(hand x, y, z)/d(psi, theta1, theta2), (3, 3), m/rad."""
        psi, t1, t12 = theta[0], theta[1], theta[1] + theta[2]
        c, s = np.cos(psi), np.sin(psi)
        u = self.l1 * np.cos(t1) + self.l2 * np.cos(t12)
        du1 = -self.l1 * np.sin(t1) - self.l2 * np.sin(t12)
        du2 = -self.l2 * np.sin(t12)
        dw1 = self.l1 * np.cos(t1) + self.l2 * np.cos(t12)
        dw2 = self.l2 * np.cos(t12)
        return np.array(
            [[u * s, -c * du1, -c * du2], [-u * c, -s * du1, -s * du2], [0.0, dw1, dw2]]
        )

    def force_to_torque(self, theta: FloatArray, force: FloatArray) -> FloatArray:
        """Joint torques (3,) N m that hold the hand force (3,) N: ``J^T F``."""
        return self.jacobian(theta).T @ force

    def torque_to_force(self, theta: FloatArray, tau: FloatArray) -> FloatArray:
        """Hand force (3,) N from joint torques (3,) N m: ``J^-T tau``; ValueError if singular."""
        J = self.jacobian(theta)
        if abs(np.linalg.det(J)) < 1e-9:
            raise ValueError("arm Jacobian is singular (straight elbow or hand over shoulder)")
        return np.linalg.solve(J.T, tau)


def muscle_excitation(tau: ArrayLike, tau_max: ArrayLike, cocontraction: ArrayLike) -> FloatArray:
    """Flexor/extensor excitations that produce joint torques ``tau`` with co-contraction.

    ``e_flex = sqrt((tau / 2T)^2 + c^2) + tau / 2T``, ``e_ext = sqrt(...) - tau / 2T``: both
    >= 0, ``T (e_flex - e_ext) = tau`` exactly, and ``c`` is their common level at zero torque.
    Clipped to [0, 1] (a torque beyond ``T`` saturates).

    Parameters
    ----------
    tau : array_like, shape (..., n_joints)
        Joint torques, N m.
    tau_max : array_like, shape (n_joints,)
        Maximal torque of each flexor (and extensor), N m, > 0.
    cocontraction : array_like, broadcastable to ``tau``
        Co-contraction level ``c`` >= 0 (fraction of maximal activation).

    Returns
    -------
    e : ndarray, shape (..., 2 n_joints)
        Excitations in muscle order (flexor, extensor) per joint, in [0, 1].
    """
    t = np.asarray(tau, dtype=np.float64)
    half = t / (2.0 * np.asarray(tau_max, dtype=np.float64))
    root = np.sqrt(half * half + np.asarray(cocontraction, dtype=np.float64) ** 2)
    out = np.empty(t.shape[:-1] + (2 * t.shape[-1],))
    out[..., 0::2] = root + half
    out[..., 1::2] = root - half
    return np.clip(out, 0.0, 1.0)


@dataclass(frozen=True)
class MuscleSet:
    """Agonist/antagonist muscle pairs of an arm and their activation dynamics.

    Default: the four muscles (:data:`MUSCLES`) of :class:`PlanarArm`, one pair per joint;
    :func:`muscle_set_3d`: the eight of :data:`MUSCLES_3D` on :class:`SpatialArm`.

    Parameters
    ----------
    tau_max : tuple of float, shape (n_pairs,)
        Maximal torque of one muscle of each pair, N m (order of isometric maxima of a healthy
        adult's shoulder and elbow flexors: 40-70 N m; conservative 45/35).
    pair_moments : tuple of tuples, shape (n_joints, n_pairs), optional
        Share of each pair's torque on each joint (unit columns); None: one pair per joint
        (the identity). With more pairs than joints the drives are minimum-norm
        (:meth:`pair_drive`).
    cocontraction0 : float
        Co-contraction floor ``c0`` (fraction of maximal activation).
    cocontraction_gain : float
        Extra co-contraction per unit of normalised torque |tau| / T (people stiffen when they
        push harder).
    tau_activation : float
        Time constant of each of the two activation poles, s.
    delay : float
        Electromechanical delay, s (order of 30-50 ms).
    fs : float
        Rate of the person model, Hz (the sEMG rate).
    """

    tau_max: tuple[float, ...] = (45.0, 35.0)
    pair_moments: tuple[tuple[float, ...], ...] | None = None
    cocontraction0: float = 0.05
    cocontraction_gain: float = 0.3
    tau_activation: float = 0.03
    delay: float = 0.03
    fs: float = 200.0

    def filter_coeffs(self) -> tuple[FloatArray, FloatArray]:
        """``(b, a)`` of eq. (23) at ``fs`` (:func:`hsmmgmr.emg.activation_filter_coeffs`)."""
        g = -float(np.exp(-1.0 / (self.tau_activation * self.fs)))
        return activation_filter_coeffs(g, g, int(round(self.delay * self.fs)))

    @property
    def n_muscles(self) -> int:
        """Number of muscles (= sEMG channels), 2 per pair."""
        return 2 * len(self.tau_max)

    def moments(self) -> FloatArray:
        """Pair-to-joint torque matrix ``R diag(T)`` (n_joints, n_pairs), N m."""
        tm = np.asarray(self.tau_max, dtype=np.float64)
        if self.pair_moments is None:
            return np.diag(tm)
        return np.asarray(self.pair_moments, dtype=np.float64) * tm

    def pair_drive(self, tau: ArrayLike) -> FloatArray:
        """Pair torques ``T_k (a_flex - a_ext)`` (..., n_pairs) N m realising joint torques
        ``tau`` (..., n_joints): the least-squares minimum-norm solution of
        ``R diag(T) n = tau`` in normalised drives ``n`` (the identity when one pair per
        joint)."""
        t = np.asarray(tau, dtype=np.float64)
        if self.pair_moments is None:
            return t
        return (t @ self._drive_map) * np.asarray(self.tau_max, dtype=np.float64)

    @cached_property
    def _drive_map(self) -> FloatArray:
        # pinv(R diag(T))^T, (n_joints, n_pairs): constant, and the 200 Hz loop's largest
        # single cost when recomputed per tick (the same numbers: computed once)
        return np.linalg.pinv(self.moments()).T

    def excitation(self, tau: ArrayLike, extra_cocontraction: float = 0.0) -> FloatArray:
        """Excitations (..., n_muscles) for joint torques (..., n_joints) N m
        (:meth:`pair_drive`, then :func:`muscle_excitation` per pair)."""
        t = self.pair_drive(tau)
        tm = np.asarray(self.tau_max)
        c = self.cocontraction0 + extra_cocontraction + self.cocontraction_gain * np.abs(t) / tm
        return muscle_excitation(t, tm, c)

    def torque(self, activation: ArrayLike) -> FloatArray:
        """Joint torques (..., n_joints) N m of activations (..., n_muscles)."""
        a = np.asarray(activation, dtype=np.float64)
        pair = np.asarray(self.tau_max) * (a[..., 0::2] - a[..., 1::2])
        if self.pair_moments is None:
            return pair
        return (pair / np.asarray(self.tau_max)) @ self.moments().T


def muscle_set_3d(**kw) -> MuscleSet:
    """The eight muscles of :data:`MUSCLES_3D` on :class:`SpatialArm`'s joints (psi, theta1,
    theta2): pairs DELC/DELS (theta1), BB/TB (theta2), PEC/INF (psi) and DELM/LAT (0.6 psi +
    0.8 theta1), maximal torques 45, 35, 35, 35 N m (module docstring). ``kw`` override the
    other :class:`MuscleSet` fields."""
    moments = ((0.0, 0.0, 1.0, 0.6), (1.0, 0.0, 0.0, 0.8), (0.0, 1.0, 0.0, 0.0))
    return MuscleSet(tau_max=(45.0, 35.0, 35.0, 35.0), pair_moments=moments, **kw)


@dataclass(frozen=True)
class Drift:
    """Seeded drift of the activation-to-sEMG relation (module docstring).

    Parameters
    ----------
    gain_delta : array_like, shape (n_channels,)
        ``delta_i``: relative electrode-gain change at full drift.
    mix_angle : tuple of float, shape (n_channels / 2,)
        ``phi`` of each muscle pair at full drift, rad.
    cocontraction_rise : float
        ``kappa``: co-contraction floor increase at full drift.
    t_gap, tau : float
        Calibration-to-task gap and drift time constant, s.
    """

    gain_delta: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    mix_angle: tuple[float, ...] = (0.0, 0.0)
    cocontraction_rise: float = 0.0
    t_gap: float = 120.0
    tau: float = 180.0

    @classmethod
    def draw(
        cls, rng: np.random.Generator, *, magnitude: float = 0.3, n_channels: int = 4
    ) -> Drift:
        """A random drift of ``n_channels`` (even) electrodes: gains ``U(-magnitude,
        magnitude)``, one angle ``U(0.1, 0.3)`` rad with a random sign per pair,
        co-contraction rise ``U(0.02, 0.06)``."""
        n = int(n_channels)
        if n < 2 or n % 2:
            raise ValueError(f"n_channels must be an even number >= 2, got {n_channels!r}")
        gains = rng.uniform(-magnitude, magnitude, n)
        angles = rng.uniform(0.1, 0.3, n // 2) * rng.choice([-1.0, 1.0], n // 2)
        return cls(tuple(gains), tuple(angles), float(rng.uniform(0.02, 0.06)))

    @classmethod
    def none(cls, n_channels: int = 4) -> Drift:
        """No drift at all (the calibration holds), ``n_channels`` (even) electrodes."""
        n = int(n_channels)
        return cls((0.0,) * n, (0.0,) * (n // 2))

    def level(self, t: ArrayLike) -> FloatArray:
        """Drift clock ``s`` in [0, 1) at task time ``t`` s (``t_gap`` after calibration)."""
        return 1.0 - np.exp(-(self.t_gap + np.asarray(t, dtype=np.float64)) / self.tau)

    def mixing(self, s: float, crosstalk: float) -> FloatArray:
        """Electrode pick-up matrix X (n, n) at drift level ``s``: ``raw_i = g_i sum_j X_ij ...``.

        Each pair (0, 1), (2, 3), ...: own muscle ``cos(phi s)``; the first electrode picks up
        ``crosstalk + sin(phi s)`` of the pair muscle, the second ``|crosstalk - sin(phi s)|``
        (the shift moves one electrode towards and the other away from the pair muscle;
        ``crosstalk`` is the base cross-talk, present at calibration too).
        """
        n = 2 * len(self.mix_angle)
        X = np.zeros((n, n))
        for p, phi in enumerate(self.mix_angle):
            a = phi * s
            i, j = 2 * p, 2 * p + 1
            X[i, i] = X[j, j] = np.cos(a)
            X[i, j] = crosstalk + np.sin(a)
            X[j, i] = crosstalk - np.sin(a)
        return np.abs(X)

    def gains(self, s: float) -> FloatArray:
        """Electrode gains (n_channels,) at drift level ``s``."""
        return 1.0 + np.asarray(self.gain_delta) * s


class EMGModel:
    """Raw sEMG of ``n_channels`` muscles at ``fs`` (module docstring), pre-drawn carriers.

    Parameters
    ----------
    n_samples : int
        Length of the recording to prepare.
    fs : float
        Hz (200, as the seed's and the Myo's rate).
    seed : int or Generator
    amplitude_mv : float
        RMS sEMG at full activation, mV.
    noise_mv : float
        White sensor noise RMS, mV.
    crosstalk : float
        Base fraction of the pair muscle each electrode picks up.
    n_channels : int
        Muscles = electrodes (4 for :class:`PlanarArm`, 8 for :func:`muscle_set_3d`).
    """

    def __init__(
        self,
        n_samples: int,
        fs: float = 200.0,
        *,
        seed: int | np.random.Generator | None = None,
        amplitude_mv: float = 1.0,
        noise_mv: float = 0.005,
        crosstalk: float = 0.1,
        n_channels: int = 4,
    ) -> None:
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        n = int(n_samples)
        if n < 1:
            raise ValueError(f"n_samples must be >= 1, got {n_samples!r}")
        c = int(n_channels)
        if c < 1:
            raise ValueError(f"n_channels must be >= 1, got {n_channels!r}")
        # Unit-activation carriers, one per muscle (synthesize_emg with activation 1, no floor).
        self.carrier = synthesize_emg(
            np.ones((n, c)), fs, seed=rng, amplitude_mv=amplitude_mv, noise_floor_mv=0.0
        )
        self.noise = noise_mv * rng.standard_normal((n, c))
        self.crosstalk = float(crosstalk)
        self.fs = float(fs)

    def sample(self, k: int, excitation: FloatArray, gains: FloatArray, X: FloatArray):
        """Raw sEMG (n_channels,) mV of sample ``k`` for muscle excitations (n_channels,)."""
        return gains * (X @ (excitation * self.carrier[k])) + self.noise[k]

    def batch(self, excitation: FloatArray, gains: FloatArray, X: FloatArray) -> FloatArray:
        """Raw sEMG (T, n_channels) for excitations (T, n_channels) under a constant drift state."""
        n = excitation.shape[0]
        return (excitation * self.carrier[:n]) @ X.T * gains + self.noise[:n]
