"""EMG of an antagonistic pair -> robot joint stiffness: the mapper and its streaming form.

The chain of section II-B of the main paper (``../shared/seeds/001_*``, ``docs/method.md``
section 2): envelope -> rest/MVC normalisation -> p (eq. 8) -> c(p) (eq. 9) -> human hand
stiffness (eqs. 7, 5) -> ``K_r = gamma K_c`` -> ``k = diag(J_r^T K_r J_r)`` (eq. 23) ->
per-joint clamp (eq. 10). The equations themselves are in :mod:`hsmmgmr.emg.cocontraction`,
:mod:`hsmmgmr.emg.human_arm` and :mod:`hsmmgmr.emg.robot_stiffness`; this module composes them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import (
    check_fs,
    finite_1d,
    finite_2d,
    increasing_time,
    int_at_least,
    positive,
)
from hsmmgmr.emg.calibration import Calibration, EnvelopeCalibration
from hsmmgmr.emg.cocontraction import (
    CocontractionStream,
    c_of_p,
    check_gammas,
    cocontraction_index,
    stiffness_factor,
)
from hsmmgmr.emg.envelopes import Envelope, envelope
from hsmmgmr.emg.human_arm import HumanArm
from hsmmgmr.emg.robot_stiffness import (
    DEFAULT_GAMMA,
    HAND_SHAPES,
    PRESETS,
    StiffnessLimits,
    clamp_joints,
    joint_stiffness_diag,
    translational_jacobian,
)

__all__ = ["CalibrationLike", "StiffnessMapper", "StiffnessStream"]

FloatArray = NDArray[np.float64]

#: What ``calibration`` accepts: a calibration object (:class:`hsmmgmr.emg.calibration.
#: Calibration` or anything with its ``apply``, ``envelope_kind`` and ``fs``), a tuple
#: ``(rest, mvc)`` of per-channel envelope levels, or None (self-calibration, batch only).
CalibrationLike = EnvelopeCalibration | tuple[ArrayLike, ArrayLike] | None

_P_HINT = "clean or interpolate the envelope before computing the co-contraction index"


@dataclass
class StiffnessMapper:
    """EMG of an antagonistic pair -> robot joint stiffness (paper section II-B).

    Chain: envelope -> rest/MVC normalisation -> co-contraction index p (eq. 8) -> c(p)
    (eq. 9) -> human joint stiffness (eq. 7) -> hand stiffness ``K_c`` (eq. 5, G_J dropped)
    -> normalisation -> ``K_r = gamma K_c`` -> ``k = diag(J_r^T K_r J_r)`` (eq. 23) -> per-joint
    clamp (eq. 10).

    Normalisation (``normalize=True``, default): the paper maps "the normalized human arm
    endpoint stiffness" to the robot (text before eq. 10) without saying how. Because the human
    posture is fixed, ``K_c(p) = c(p) K_c(0)``, and two normalisations are offered
    (``hand_shape``):

    - ``"isotropic"`` (the task presets): the hand stiffness relative to the relaxed hand,
      ``K_c(0)^{-1/2} K_c(p) K_c(0)^{-1/2} = c(p) I``, times ``hand_scale`` (N/m). The robot's
      endpoint stiffness is then ``gamma hand_scale c(p) I`` N/m and joint ``i`` gets
      ``gamma hand_scale c(p) |J_i|^2``, ``J_i`` the i-th column of the translational
      Jacobian. This drops the ellipsoid's shape, which with a fixed posture is a property of
      our nominal human posture, not of the person (docs/stiffness.md, section 1).
    - ``"human"`` (explicit limits without mapping constants): ``K_c(p)`` divided by the mean
      principal stiffness of the relaxed hand, ``tr(K_c(0)) / 3``, times ``hand_scale``: the
      shape of the stiffness ellipsoid is the human one (eigenvalues 28 : 57 : 343 N/m at the
      default posture), only its scale is normalised. With ``hand_scale = 1``, ``gamma = 15``
      and ``gamma1 = 19`` this is the mapping before the task presets (rest at 15 N/m, below
      ``k_min`` on most Panda joints).

    With ``normalize=False`` the physiological ``K_c`` (eigenvalues about 30-340 N/m for the
    default arm) is multiplied by gamma directly, as eq. (10) reads literally (``hand_shape``
    and ``hand_scale`` are then not used); on a Panda most joints then sit at ``k_max`` even
    at rest.

    Parameters
    ----------
    preset : str or StiffnessLimits
        Clamp limits and mapping constants: ``"button"`` or ``"box"`` (:data:`PRESETS`) or
        explicit limits.
    gamma : float
        Robot/human stiffness ratio of eq. (10) (paper: 15).
    gamma1, gamma2 : float or None
        Coefficients of eq. (9); None -> those of the preset.
    window : int
        Co-contraction window W of eq. (8), in EMG samples (paper: 40 at 200 Hz).
    arm : HumanArm or None
        Human arm model; ``None`` -> ``HumanArm()``.
    envelope_kind : str
        Envelope passed to ``hsmmgmr.emg.filters.envelope`` (``"paper"``: moving average +
        2nd-order 2.5 Hz low-pass).
    normalize : bool
        See above.
    hand_shape : {"human", "isotropic"} or None
        Shape of the normalised hand stiffness; None -> that of the preset.
    hand_scale : float or None
        Mean principal stiffness of the normalised relaxed hand, N/m; None -> the preset's.
    """

    preset: str | StiffnessLimits = "button"
    gamma: float = DEFAULT_GAMMA
    gamma1: float | None = None
    gamma2: float | None = None
    window: int = 40
    arm: HumanArm | None = None
    envelope_kind: str = "paper"
    normalize: bool = True
    hand_shape: str | None = None
    hand_scale: float | None = None
    limits_: StiffnessLimits = field(init=False, repr=False)
    k_hand_unit_: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if isinstance(self.preset, StiffnessLimits):
            self.limits_ = self.preset
        elif self.preset in PRESETS:
            self.limits_ = PRESETS[self.preset]
        else:
            raise ValueError(f"preset must be one of {sorted(PRESETS)} or StiffnessLimits")
        lim = self.limits_
        if self.gamma1 is None:
            self.gamma1 = lim.gamma1
        if self.gamma2 is None:
            self.gamma2 = lim.gamma2
        if self.hand_shape is None:
            self.hand_shape = lim.hand_shape
        if self.hand_scale is None:
            self.hand_scale = lim.hand_scale
        positive(self.gamma, "gamma")
        check_gammas(self.gamma1, self.gamma2)
        if self.hand_shape not in HAND_SHAPES:
            raise ValueError(f"hand_shape must be one of {HAND_SHAPES}, got {self.hand_shape!r}")
        positive(self.hand_scale, "hand_scale", "N/m")
        int_at_least(self.window, "window", 2)
        if self.arm is None:
            self.arm = HumanArm()
        kc0 = self.arm.cartesian_stiffness(1.0)
        # K_c(p) = c(p) * K_c(p=0) because the posture is fixed; keep the c = 1 matrix.
        if not self.normalize:
            self.k_hand_unit_ = kc0
        elif self.hand_shape == "isotropic":
            self.k_hand_unit_ = float(self.hand_scale) * np.eye(3)
        else:
            self.k_hand_unit_ = float(self.hand_scale) * kc0 / (float(np.trace(kc0)) / 3.0)

    # -- the chain from p on ------------------------------------------------------------------
    def _robot_gain(self, c: ArrayLike) -> FloatArray:
        """``gamma c(p)``: ``K_r = gamma K_c`` of eq. (10) with ``K_c = c(p) K_unit``."""
        return np.asarray(self.gamma * c)

    def robot_endpoint_stiffness(self, p: ArrayLike) -> FloatArray:
        """``K_r = gamma c(p) K_unit``, shape (T, 3, 3), N/m (``K_unit``: see the class notes)."""
        c = stiffness_factor(p, self.gamma1, self.gamma2)
        if c.ndim != 1:
            raise ValueError(f"p must be 1-D (T,), got shape {c.shape}")
        return self._robot_gain(c)[:, None, None] * self.k_hand_unit_

    def from_cocontraction(self, p: ArrayLike, jacobians: ArrayLike) -> FloatArray:
        """Joint stiffness from a co-contraction index and robot Jacobians.

        Parameters
        ----------
        p : array_like, shape (T,)
            Co-contraction index (eq. 8).
        jacobians : array_like, shape (T, 3, 7) or (T, 6, 7)
            Robot end-effector Jacobians in the base frame, translational rows first, m/rad.

        Returns
        -------
        k : ndarray, shape (T, 7)
            Clamped joint stiffness, Nm/rad.
        """
        p_arr = finite_1d(p, "p", hint=_P_HINT)
        if np.any(p_arr < 0):
            row = int(np.flatnonzero(p_arr < 0)[0])
            raise ValueError(
                f"p must be >= 0 (rest = 0), got {p_arr[row]} at row {row}; clip the "
                "normalised envelopes at 0 before eq. (8)"
            )
        jac = translational_jacobian(jacobians, "jacobians")
        if jac.ndim != 3 or jac.shape[0] != p_arr.shape[0]:
            raise ValueError(
                f"jacobians must be (T, 3|6, n) with T = len(p) = {p_arr.shape[0]}, "
                f"got {np.shape(jacobians)}"
            )
        if jac.shape[-1] != self.limits_.k_min.shape[0]:
            raise ValueError(
                f"jacobians have {jac.shape[-1]} joints, the preset limits have "
                f"{self.limits_.k_min.shape[0]}"
            )
        return self._joint_stiffness(stiffness_factor(p_arr, self.gamma1, self.gamma2), jac)

    def _joint_stiffness(self, c: FloatArray, jac_t: FloatArray) -> FloatArray:
        """Eqs. (10) and (23) from c(p) on, for checked inputs: c (T,) or (), J (T|-, 3, n).

        ``k = clamp(diag(J^T (gamma c K_unit) J))``. ``K_r = gamma c(p) K_unit`` is a scalar
        multiple of one matrix, so eq. (23) runs once on ``K_unit`` and the scalar multiplies
        the per-sample diagonal (a few small matmuls instead of one per ``K_r``; this runs
        every control tick).
        """
        d = joint_stiffness_diag(self.k_hand_unit_, jac_t)
        k = self._robot_gain(c)[..., None] * d
        return clamp_joints(k, self.limits_.k_min, self.limits_.k_max)

    # -- from raw EMG -------------------------------------------------------------------------
    def cocontraction_from_emg(
        self, emg: ArrayLike, emg_time: ArrayLike, calibration: CalibrationLike = None
    ) -> FloatArray:
        """Co-contraction index p on the EMG timestamps, shape (Te,).

        envelope (causal, ``envelope_kind``) -> normalisation -> eq. (8). See
        :meth:`from_emg` for ``calibration``.
        """
        x = np.asarray(emg, dtype=np.float64)
        t = increasing_time(emg_time, "emg_time")
        if x.ndim != 2 or x.shape[1] != 2:
            raise ValueError(f"emg must be (Te, 2) [agonist, antagonist], got shape {x.shape}")
        if x.shape[0] != t.shape[0]:
            raise ValueError(f"emg has {x.shape[0]} rows but emg_time has {t.shape[0]}")
        x = finite_2d(x, "emg")[0]
        fs = (t.shape[0] - 1) / (t[-1] - t[0])
        dt = np.diff(t)
        if np.max(np.abs(dt - 1.0 / fs)) > 0.05 / fs:
            raise ValueError(
                "emg_time must be uniformly sampled (within 5 % of the mean step); "
                "resample the EMG first"
            )
        normalise = _normaliser(calibration, self.envelope_kind, fs)
        env = np.asarray(envelope(x, fs, kind=self.envelope_kind, causal=True), dtype=np.float64)
        # below-rest values (noise after baseline subtraction) are set to rest: eq. (8) sums
        # activation levels, and a negative p would push c(p) below its rest value of 1
        env_n = np.maximum(normalise(env), 0.0)
        return cocontraction_index(env_n[:, 0], env_n[:, 1], window=self.window)

    def joint_stiffness_at(self, p: float, jacobian: ArrayLike) -> FloatArray:
        """One control tick of :meth:`from_cocontraction`: scalar p and one Jacobian.

        Same numbers as ``from_cocontraction([p], jacobian[None])[0]`` with the per-call
        overhead of a few small numpy operations (the batch method validates and broadcasts
        whole trajectories).

        Parameters
        ----------
        p : float
            Co-contraction index (eq. 8), ``>= 0``.
        jacobian : array_like, shape (3, n) or (6, n)
            Robot Jacobian in the base frame, translational rows first, m/rad.

        Returns
        -------
        k : ndarray, shape (n,)
            Clamped joint stiffness, Nm/rad.
        """
        pv = float(p)
        if not math.isfinite(pv) or pv < 0.0:
            raise ValueError(f"p must be finite and >= 0 (rest = 0), got {p!r}")
        jac = np.asarray(jacobian, dtype=np.float64)
        if jac.ndim != 2 or jac.shape[0] not in (3, 6):
            raise ValueError(f"jacobian must be (3, n) or (6, n), got shape {jac.shape}")
        jt = jac[:3]
        if jt.shape[1] != self.limits_.k_min.shape[0] or not np.isfinite(jt).all():
            raise ValueError(
                f"jacobian must be finite with {self.limits_.k_min.shape[0]} columns, got "
                f"shape {jac.shape}"
            )
        return self._joint_stiffness(c_of_p(pv, self.gamma1, self.gamma2), jt)

    def stream(self, fs: float, calibration: CalibrationLike) -> StiffnessStream:
        """A streaming processor (:class:`StiffnessStream`) for EMG sampled at ``fs`` Hz."""
        return StiffnessStream(self, fs, calibration)

    def from_emg(
        self,
        emg: ArrayLike,
        emg_time: ArrayLike,
        q: ArrayLike,
        q_time: ArrayLike,
        jacobian: Callable[[FloatArray], ArrayLike],
        calibration: CalibrationLike = None,
    ) -> FloatArray:
        """Raw EMG of the antagonistic pair + joint trajectory -> joint stiffness on ``q_time``.

        Parameters
        ----------
        emg : array_like, shape (Te, 2)
            Raw sEMG, columns [agonist (biceps), antagonist (triceps)], any unit.
        emg_time : array_like, shape (Te,)
            EMG timestamps, s, strictly increasing and uniform (the rate is taken from them).
        q : array_like, shape (T, 7)
            Robot joint angles, rad.
        q_time : array_like, shape (T,)
            Joint timestamps, s, strictly increasing, on the same clock as ``emg_time``.
        jacobian : callable
            ``jacobian(q_t) -> (3, 7) or (6, 7)`` robot end-effector Jacobian in the base
            frame, translational rows first (e.g. from Pinocchio, LOCAL_WORLD_ALIGNED).
        calibration : object, tuple or None
            How envelopes are made dimensionless (rest -> 0, MVC -> 1):

            - a :class:`hsmmgmr.emg.calibration.Calibration` (or another
              :class:`~hsmmgmr.emg.calibration.EnvelopeCalibration`: ``apply(envelope)``,
              ``envelope_kind``, ``fs``), applied to the (Te, 2) envelope; its
              ``envelope_kind`` and ``fs``, when not None, must match the mapper and the EMG;
            - a tuple ``(rest, mvc)`` of per-channel envelope levels, shape (2,) each:
              ``(env - rest) / (mvc - rest)``;
            - ``None``: self-calibration from this recording, rest = 5th percentile and
              MVC = maximum of each channel's envelope. This uses the whole recording and is
              therefore not causal; use a calibration for streaming.

        Returns
        -------
        k : ndarray, shape (T, 7)
            Clamped joint stiffness on ``q_time``, Nm/rad.

        Notes
        -----
        The scalar chain (envelope, p, c) runs causally at the EMG rate. It is resampled onto
        ``q_time`` by linear interpolation of ``p`` between the two EMG samples around each
        joint timestamp (c(p) is applied after interpolation, so k stays monotone in p).
        Linear interpolation looks at most one EMG sample period (5 ms at 200 Hz) ahead;
        joint timestamps outside the EMG time span take the first / last EMG value
        (a ValueError is raised if they lie more than one EMG period outside). The Jacobian is
        evaluated at each ``q_t``.
        """
        qa = np.asarray(q, dtype=np.float64)
        tq = increasing_time(q_time, "q_time")
        if qa.ndim != 2 or qa.shape[0] != tq.shape[0]:
            raise ValueError(
                f"q must be (T, n_joints) with T = len(q_time) = {tq.shape[0]}, got {qa.shape}"
            )
        qa = finite_2d(qa, "q")[0]
        te = increasing_time(emg_time, "emg_time")
        p_emg = self.cocontraction_from_emg(emg, te, calibration)
        period = (te[-1] - te[0]) / (te.shape[0] - 1)
        if tq[0] < te[0] - period or tq[-1] > te[-1] + period:
            raise ValueError(
                f"q_time [{tq[0]}, {tq[-1]}] s is outside the EMG span [{te[0]}, {te[-1]}] s "
                "by more than one EMG sample; the clocks must overlap"
            )
        p_q = np.interp(tq, te, p_emg)
        jacs = []
        for i, qi in enumerate(qa):
            ji = np.asarray(jacobian(qi), dtype=np.float64)
            if ji.ndim != 2 or ji.shape[0] not in (3, 6) or not np.all(np.isfinite(ji)):
                raise ValueError(
                    f"jacobian(q[{i}]) must return a finite (3, n) or (6, n) array, "
                    f"got shape {ji.shape}"
                )
            jacs.append(ji[:3])
        return self.from_cocontraction(p_q, np.stack(jacs))


class StiffnessStream:
    """Streaming EMG -> co-contraction index -> joint stiffness for a control loop.

    Built by :meth:`StiffnessMapper.stream`. Each :meth:`process` call takes a chunk of raw
    EMG of the pair, runs the causal envelope (:class:`hsmmgmr.emg.filters.Envelope`, state
    kept between calls), the calibration and eq. (8) (:class:`CocontractionStream`), and
    returns p for every sample of the chunk; :meth:`stiffness` maps the latest p and the
    current robot Jacobian to the clamped joint stiffness. Chunked output equals
    :meth:`StiffnessMapper.cocontraction_from_emg` on the whole signal (to rounding).

    A calibration is required: the batch default (self-calibration from the whole recording)
    needs the future. It is checked when the stream is built (envelope kind, rate, levels).
    """

    def __init__(self, mapper: StiffnessMapper, fs: float, calibration: CalibrationLike) -> None:
        if calibration is None:
            raise ValueError(
                "streaming needs a calibration (Calibration or (rest, mvc)): the batch "
                "self-calibration uses the whole recording"
            )
        self.mapper = mapper
        self.fs = check_fs(fs)
        self.calibration = calibration
        self._normalise = _normaliser(calibration, mapper.envelope_kind, self.fs)
        self._env = Envelope(kind=mapper.envelope_kind, fs=self.fs, n_channels=2)
        self._p = CocontractionStream(mapper.window)
        self.p_ = 0.0

    def reset(self) -> None:
        """Forget all filter states."""
        self._env.reset()
        self._p.reset()
        self.p_ = 0.0

    def process(self, chunk: ArrayLike) -> FloatArray:
        """Raw EMG chunk (n, 2) [agonist, antagonist] -> p (n,)."""
        x = np.asarray(chunk, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != 2:
            raise ValueError(f"chunk must be (n, 2) [agonist, antagonist], got {x.shape}")
        x = finite_2d(x, "chunk")[0]
        env = np.asarray(self._env.process(x), dtype=np.float64)
        env_n = np.maximum(self._normalise(env), 0.0)
        p = self._p.process(env_n[:, 0], env_n[:, 1])
        if p.size:
            self.p_ = float(p[-1])
        return p

    def stiffness(self, jacobian: ArrayLike, p: float | None = None) -> FloatArray:
        """Clamped joint stiffness (n_joints,) for the latest (or given) p and a (3|6, n) J."""
        jac = translational_jacobian(jacobian, "jacobian")
        if jac.ndim != 2:
            raise ValueError(f"jacobian must be (3, n) or (6, n), got {np.shape(jacobian)}")
        pv = self.p_ if p is None else float(p)
        return self.mapper.joint_stiffness_at(pv, jac)


def _span(rest: FloatArray, mvc: FloatArray) -> FloatArray:
    span = mvc - rest
    if not np.all(np.isfinite(span)) or np.any(span <= 0):
        raise ValueError(
            f"calibration needs mvc > rest per channel, got rest={rest}, mvc={mvc}; "
            "a flat (dead) channel cannot be normalised"
        )
    return span


def _normaliser(
    calibration: CalibrationLike, envelope_kind: str, fs: float
) -> Callable[[FloatArray], FloatArray]:
    """Rest/MVC normalisation of a (Te, 2) envelope (see StiffnessMapper.from_emg).

    The calibration is checked here, once: a stream then pays no type test per chunk (a
    runtime protocol check costs tens of microseconds).
    """
    if calibration is None:

        def self_calibrated(env: FloatArray) -> FloatArray:
            rest = np.percentile(env, 5.0, axis=0)
            return (env - rest) / _span(rest, env.max(axis=0))

        return self_calibrated
    if isinstance(calibration, (Calibration, EnvelopeCalibration)):
        kind = calibration.envelope_kind
        if kind is not None and kind != envelope_kind:
            raise ValueError(
                f"calibration was measured with envelope kind {kind!r} but the mapper uses "
                f"{envelope_kind!r}; the levels are not comparable"
            )
        cal_fs = calibration.fs
        if cal_fs is not None and abs(float(cal_fs) - fs) > 0.01 * fs:
            raise ValueError(
                f"calibration was recorded at {cal_fs} Hz but the EMG is at {fs:.6g} Hz"
            )

        def applied(env: FloatArray) -> FloatArray:
            out = np.asarray(calibration.apply(env), dtype=np.float64)
            if out.shape != env.shape or not np.all(np.isfinite(out)):
                raise ValueError("calibration returned a non-finite or mis-shaped envelope")
            return out

        return applied
    try:
        rest, mvc = (np.asarray(v, dtype=np.float64) for v in calibration)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            "calibration must be None, a Calibration (apply(), envelope_kind, fs) or a "
            "(rest, mvc) tuple"
        ) from exc
    rest = np.broadcast_to(rest, (2,))
    span = _span(rest, np.broadcast_to(mvc, (2,)))
    return lambda env: (env - rest) / span
