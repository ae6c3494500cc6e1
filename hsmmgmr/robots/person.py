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
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr.emg import HumanArm, activation_filter_coeffs, synthesize_emg

__all__ = [
    "GRAVITY",
    "MUSCLES",
    "Drift",
    "EMGModel",
    "MuscleSet",
    "PlanarArm",
    "muscle_excitation",
    "solve_transpose_2x2",
]

FloatArray = NDArray[np.float64]

GRAVITY = 9.81
#: Muscle (and sEMG channel) order: shoulder flexor, shoulder extensor, elbow flexor, extensor.
MUSCLES = ("DELC", "DELS", "BB", "TB")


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
    """Four muscles (:data:`MUSCLES`) of :class:`PlanarArm` and their activation dynamics.

    Parameters
    ----------
    tau_max : (float, float)
        Maximal shoulder and elbow torque of one muscle of the pair, N m (order of isometric
        maxima of a healthy adult's shoulder and elbow flexors: 40-70 N m; conservative 45/35).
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

    tau_max: tuple[float, float] = (45.0, 35.0)
    cocontraction0: float = 0.05
    cocontraction_gain: float = 0.3
    tau_activation: float = 0.03
    delay: float = 0.03
    fs: float = 200.0

    def filter_coeffs(self) -> tuple[FloatArray, FloatArray]:
        """``(b, a)`` of eq. (23) at ``fs`` (:func:`hsmmgmr.emg.activation_filter_coeffs`)."""
        g = -float(np.exp(-1.0 / (self.tau_activation * self.fs)))
        return activation_filter_coeffs(g, g, int(round(self.delay * self.fs)))

    def excitation(self, tau: ArrayLike, extra_cocontraction: float = 0.0) -> FloatArray:
        """Excitations (..., 4) for joint torques (..., 2) N m (:func:`muscle_excitation`)."""
        t = np.asarray(tau, dtype=np.float64)
        tm = np.asarray(self.tau_max)
        c = self.cocontraction0 + extra_cocontraction + self.cocontraction_gain * np.abs(t) / tm
        return muscle_excitation(t, tm, c)

    def torque(self, activation: ArrayLike) -> FloatArray:
        """Joint torques (..., 2) N m of activations (..., 4)."""
        a = np.asarray(activation, dtype=np.float64)
        return np.asarray(self.tau_max) * (a[..., 0::2] - a[..., 1::2])


@dataclass(frozen=True)
class Drift:
    """Seeded drift of the activation-to-sEMG relation (module docstring).

    Parameters
    ----------
    gain_delta : array_like, shape (4,)
        ``delta_i``: relative electrode-gain change at full drift.
    mix_angle : (float, float)
        ``phi`` of the shoulder and elbow pairs at full drift, rad.
    cocontraction_rise : float
        ``kappa``: co-contraction floor increase at full drift.
    t_gap, tau : float
        Calibration-to-task gap and drift time constant, s.
    """

    gain_delta: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    mix_angle: tuple[float, float] = (0.0, 0.0)
    cocontraction_rise: float = 0.0
    t_gap: float = 120.0
    tau: float = 180.0

    @classmethod
    def draw(cls, rng: np.random.Generator, *, magnitude: float = 0.3) -> Drift:
        """A random drift: gains ``U(-magnitude, magnitude)``, angles ``U(0.1, 0.3)`` rad with a
        random sign, co-contraction rise ``U(0.02, 0.06)``."""
        gains = rng.uniform(-magnitude, magnitude, 4)
        angles = rng.uniform(0.1, 0.3, 2) * rng.choice([-1.0, 1.0], 2)
        return cls(tuple(gains), tuple(angles), float(rng.uniform(0.02, 0.06)))

    @classmethod
    def none(cls) -> Drift:
        """No drift at all (the calibration holds)."""
        return cls()

    def level(self, t: ArrayLike) -> FloatArray:
        """Drift clock ``s`` in [0, 1) at task time ``t`` s (``t_gap`` after calibration)."""
        return 1.0 - np.exp(-(self.t_gap + np.asarray(t, dtype=np.float64)) / self.tau)

    def mixing(self, s: float, crosstalk: float) -> FloatArray:
        """Electrode pick-up matrix X (4, 4) at drift level ``s``: ``raw_i = g_i sum_j X_ij ...``.

        Each pair (0, 1) and (2, 3): own muscle ``cos(phi s)``; the first electrode picks up
        ``crosstalk + sin(phi s)`` of the pair muscle, the second ``|crosstalk - sin(phi s)|``
        (the shift moves one electrode towards and the other away from the pair muscle;
        ``crosstalk`` is the base cross-talk, present at calibration too).
        """
        X = np.zeros((4, 4))
        for p, phi in enumerate(self.mix_angle):
            a = phi * s
            i, j = 2 * p, 2 * p + 1
            X[i, i] = X[j, j] = np.cos(a)
            X[i, j] = crosstalk + np.sin(a)
            X[j, i] = crosstalk - np.sin(a)
        return np.abs(X)

    def gains(self, s: float) -> FloatArray:
        """Electrode gains (4,) at drift level ``s``."""
        return 1.0 + np.asarray(self.gain_delta) * s


class EMGModel:
    """Raw sEMG of the four muscles at ``fs`` (module docstring), pre-drawn carriers.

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
    ) -> None:
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        n = int(n_samples)
        if n < 1:
            raise ValueError(f"n_samples must be >= 1, got {n_samples!r}")
        # Unit-activation carriers, one per muscle (synthesize_emg with activation 1, no floor).
        self.carrier = synthesize_emg(
            np.ones((n, 4)), fs, seed=rng, amplitude_mv=amplitude_mv, noise_floor_mv=0.0
        )
        self.noise = noise_mv * rng.standard_normal((n, 4))
        self.crosstalk = float(crosstalk)
        self.fs = float(fs)

    def sample(self, k: int, excitation: FloatArray, gains: FloatArray, X: FloatArray):
        """Raw sEMG (4,) mV of sample ``k`` for muscle excitations (4,)."""
        return gains * (X @ (excitation * self.carrier[k])) + self.noise[k]

    def batch(self, excitation: FloatArray, gains: FloatArray, X: FloatArray) -> FloatArray:
        """Raw sEMG (T, 4) for excitations (T, 4) under a constant drift state."""
        n = excitation.shape[0]
        return (excitation * self.carrier[:n]) @ X.T * gains + self.noise[:n]
