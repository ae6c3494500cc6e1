"""One session of the cooperative-holding study (seed 002): calibration, then the task.

Two tasks share this one code path (``SessionConfig.task_kind``): "1d", the seed's section
3.3 (load height between three targets, a planar 4-muscle person, the force along z), and
"3d", section 4.3 (reaching 0.2 m along x or z in 2.0 s, 2.5-s segments, the 3-DoF 8-muscle
person of :class:`hsmmgmr.robots.cooperative.SpatialArm`, the 3-D force).

A *trial* (session) of trial index ``i`` draws, from ``seed`` and ``i`` only, the person's
calibration forces, the drift and every noise realisation, so every condition of trial ``i``
sees the same person and the same drift (``docs/cooperative_holding.md``).

Loop rates: physics and the joint impedance controller (eq. 22 of the paper) at 1 kHz; the
person model, sEMG, envelope, force estimator, learner, admittance law and the differential
inverse kinematics at 200 Hz (the sEMG rate), their outputs held over the five physics steps.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from hsmmgmr.emg import (
    Envelope,
    TappedDelayEstimator,
    activation_filter,
    envelope,
    fit_activation_filter,
    r2_score,
)
from hsmmgmr.models.gpomdp import GPOMDP
from hsmmgmr.robots.admittance import admittance_step
from hsmmgmr.robots.cartesian import dls_joint_velocity
from hsmmgmr.robots.controller import LIBFRANKA_K_GAINS, ImpedanceController
from hsmmgmr.robots.cooperative import (
    GRAVITY,
    CooperativeScene,
    CooperativeTask,
    Drift,
    EMGModel,
    MuscleSet,
    PlanarArm,
    SpatialArm,
    muscle_set_3d,
    solve_transpose_2x2,
)

#: Conditions of issue 11, in order.
CONDITIONS = ("oracle", "fixed", "drift", "drift+gpomdp", "no-estimator")
CONDITION_LABELS = {
    "oracle": "1 oracle (true hand force)",
    "fixed": "2 fixed estimator, no drift",
    "drift": "3 fixed estimator, drift",
    "drift+gpomdp": "4 estimator + GPOMDP, drift",
    "no-estimator": "5 no estimator (robot holds)",
}
R_DOWN = np.diag([1.0, -1.0, -1.0])
FS = 200.0
SUB = 5  # physics steps per 200 Hz tick
TASKS = ("1d", "3d")
BASELINES = ("phase", "move", "running")
#: moves in the task's target cycle (1-D mid-high-mid-low, 3-D A-x-A-z: target_points)
N_MOVES = 4
#: 3-D task geometry (docs/cooperative_holding.md): end-effector start, person's shoulder
EE_START_3D = (0.45, 0.0, 0.45)
SHOULDER_3D = (1.05, 0.15, 0.70)


@dataclass
class SessionConfig:
    """Every setting of a session (documented in docs/cooperative_holding.md).

    Admittance: the seed's eq. (10) ``M z'' + C z' + K z = A (f_est - f_u)`` with
    ``f_u = m/2 (g + z'')``; the acceleration part is moved to the left side
    (``M_eff = M_a + A m / 2``) so the law is solved without an algebraic loop.
    """

    n_segments: int = 20
    segment_s: float = 2.0
    move_s: float = 1.0
    # admittance (seed: M 0.2 kg, C 1.0 N s/m, K 0.1 N/m, A 2.0; C changed, see docs)
    adm_mass: float = 0.2
    adm_damping: float = 45.0
    adm_stiffness: float = 0.1
    adm_gain: float = 2.0
    # person
    person_kp: float = 150.0
    person_kd: float = 20.0
    person_kx: float = 100.0
    person_dx: float = 10.0
    drift_magnitude: float = 0.3
    #: person-to-person spread of the feedback gains (uniform, +-) and signal-dependent motor
    #: noise (relative std of the neural drive per 5 ms sample; Harris & Wolpert 1998)
    person_spread: float = 0.2
    motor_noise: float = 0.05
    # estimator
    variant: str = "delay"  # "delay": 30-tap line (sec. 4.3); "activation": eq. 23 + eq. 30
    n_taps: int = 30
    calib_postures: int = 5
    calib_s_per_posture: float = 8.0
    # learner (eqs. 18-21, appendix B)
    alpha_p: float = 3e-3
    #: 200 Hz ticks per learner decision: the action is held, the reward is averaged over it
    policy_ticks: int = 20
    #: "phase": one baseline per decision index within a segment; "move": one per decision
    #: index and move of the task's 4-move cycle; "running": appendix B's single mean
    baseline: str = "phase"
    #: trace discount (seed: 0.99), per 200 Hz tick ("tick": beta ** policy_ticks = 0.82 per
    #: decision, a 0.5-s memory) or per decision ("decision": appendix B's step, 10 s)
    beta: float = 0.99
    beta_per: str = "tick"
    sigma_scale: float = 1.0
    #: initial spread of the policy, N (None: sigma_scale / 2, the seed's w_i9 = 0)
    sigma0: float | None = None
    #: initial mean weights w_ij, shape (n_axes, n_channels) (None: zero, as the study)
    policy_w0: tuple | None = None
    #: False: the policy acts but never updates (a frozen linear correction; diagnostics)
    learn: bool = True
    reward_sigma: tuple[float, float] = (0.2, 0.002)
    gamma_a: float = 0.1
    gamma_emg: float = 0.1
    # robot
    #: constant action added to f_est when no learner runs (finite-difference diagnostics)
    action_offset: float = 0.0
    ik_gain: float = 20.0
    ik_damping: float = 0.01
    task: CooperativeTask = field(default_factory=CooperativeTask)
    muscles: MuscleSet = field(default_factory=MuscleSet)
    #: "1d" (section 3.3) or "3d" (section 4.3); build a 3-D config with :meth:`for_task`
    task_kind: str = "1d"
    #: 3-D: distance of each reaching move, m (seed: 0.2)
    reach_m: float = 0.2
    #: 3-D: the person's shoulder (x, y, z), m
    shoulder_3d: tuple[float, float, float] = SHOULDER_3D

    @classmethod
    def for_task(cls, task_kind: str = "1d", **kw) -> SessionConfig:
        """Defaults of a task: "3d" sets 2.5-s segments with t_target = 2.0 s (seed section
        4.3), the 3-D start pose and the eight-muscle person; ``kw`` override anything."""
        if task_kind == "3d":
            base = {
                "segment_s": 2.5,
                "move_s": 2.0,
                # chosen on seed 0 from {3e-3 (the 1-D value), 3.8e-5, 1e-5}: the 4-D density
                # of eq. 21 peaks 80x higher than the 1-D task's 2-D one (docs)
                "alpha_p": 1e-5,
                "task": CooperativeTask(ee_start=EE_START_3D),
                "muscles": muscle_set_3d(),
            }
            base.update(kw)
            return cls(task_kind="3d", **base)
        return cls(task_kind=task_kind, **kw)

    @property
    def axes(self) -> tuple[int, ...]:
        """World axes the robot's admittance and the force estimate act along."""
        return (2,) if self.task_kind == "1d" else (0, 1, 2)

    @property
    def n_channels(self) -> int:
        return self.muscles.n_muscles

    def arm(self) -> PlanarArm | SpatialArm:
        """The person's arm of this task."""
        if self.task_kind == "1d":
            return PlanarArm(self.task.shoulder)
        return SpatialArm(self.shoulder_3d)

    def __post_init__(self) -> None:
        if self.task_kind not in TASKS:
            raise ValueError(f"task_kind must be one of {TASKS}, got {self.task_kind!r}")
        want = 4 if self.task_kind == "1d" else 8
        if self.muscles.n_muscles != want:
            raise ValueError(
                f"muscles: the {self.task_kind} person needs {want} muscles (sEMG channels), "
                f"got {self.muscles.n_muscles}"
            )
        if self.variant not in ("delay", "activation"):
            raise ValueError(f"variant must be 'delay' or 'activation', got {self.variant!r}")
        for name in ("adm_mass", "segment_s", "move_s", "person_kp", "alpha_p"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if self.move_s > self.segment_s:
            raise ValueError("move_s must not exceed segment_s")
        if self.beta_per not in ("decision", "tick"):
            raise ValueError(f"beta_per must be 'decision' or 'tick', got {self.beta_per!r}")
        if self.baseline not in BASELINES:
            raise ValueError(f"baseline must be one of {BASELINES}, got {self.baseline!r}")
        if int(self.n_segments) < 3:
            raise ValueError(f"n_segments must be >= 3, got {self.n_segments}")
        if self.sigma0 is not None and not 0.0 < float(self.sigma0) < self.sigma_scale:
            raise ValueError(
                f"sigma0 must be in (0, sigma_scale = {self.sigma_scale}) N, got {self.sigma0!r}"
            )
        if self.policy_w0 is not None:
            w0 = np.asarray(self.policy_w0, dtype=np.float64)
            want_w = (len(self.axes), self.n_channels)
            if w0.shape != want_w or not np.all(np.isfinite(w0)):
                raise ValueError(
                    f"policy_w0 must be finite with shape {want_w} (axes x sEMG channels), "
                    f"got shape {w0.shape}"
                )

    def to_dict(self) -> dict:
        d = asdict(self)
        d["task"] = asdict(self.task)
        d["muscles"] = asdict(self.muscles)
        return d


def n_baselines(cfg: SessionConfig) -> int:
    """Number of the learner's baselines (:attr:`SessionConfig.baseline`)."""
    n_phases = max(1, int(round(cfg.segment_s * FS)) // cfg.policy_ticks)
    return {"phase": n_phases, "move": N_MOVES * n_phases, "running": 1}[cfg.baseline]


def baseline_index(cfg: SessionConfig, k: int) -> int:
    """The baseline of the reward whose last tick is ``k`` (200 Hz): its decision index within
    the segment ("phase"), and the segment's move in the 4-move cycle ("move"), or 0.

    Any action-independent baseline keeps GPOMDP unbiased; the reward of eq. 21 repeats with
    the decision phase and, since up/down or out/back moves differ, with the move
    (benchmarks/coop_diagnostics.py measures how much of its spread each removes)."""
    if cfg.baseline == "running":
        return 0
    seg_ticks = int(round(cfg.segment_s * FS))
    n_phases = max(1, seg_ticks // cfg.policy_ticks)
    phase = min((k % seg_ticks) // cfg.policy_ticks, n_phases - 1)
    if cfg.baseline == "phase":
        return phase
    seg = min(k // seg_ticks, cfg.n_segments - 1)
    return (seg % N_MOVES) * n_phases + phase


def make_learner(cfg: SessionConfig, rng: np.random.Generator) -> GPOMDP:
    """The GPOMDP learner of condition 4: one Gaussian per task axis on the envelopes.

    The trace discount is ``cfg.beta`` per 200 Hz tick (``beta_per="tick"``, the study's
    default: 0.82 per 0.1-s decision, a 0.5-s memory) or per decision (``"decision"``:
    appendix B's step, 0.99 = a 10-s memory). The per-tick trace credits an action only with
    the next half second of reward, shorter than the person-robot loop's response: its
    estimate is biased (measured once with the wrong sign); the per-decision trace is
    unbiased there but several times noisier, and neither learns measurably within a
    session (docs/cooperative_holding.md, "Why the learner learns little";
    tests/models/test_gpomdp.py shows the mechanism on a toy problem).
    """
    nc, na = cfg.n_channels, len(cfg.axes)
    W0 = None
    if cfg.policy_w0 is not None:
        s0 = cfg.sigma0 if cfg.sigma0 is not None else 0.5 * cfg.sigma_scale
        p_s = s0 / cfg.sigma_scale
        W0 = np.zeros((na, nc + 1))
        W0[:, :-1] = np.asarray(cfg.policy_w0, dtype=np.float64)
        W0[:, -1] = np.log(p_s / (1.0 - p_s))
    return GPOMDP(
        nc,
        na,
        alpha_p=cfg.alpha_p,
        beta=cfg.beta if cfg.beta_per == "decision" else cfg.beta**cfg.policy_ticks,
        sigma_scale=cfg.sigma_scale,
        sigma0=cfg.sigma0,
        W0=W0,
        n_baselines=n_baselines(cfg),
        seed=rng,
    )


# ------------------------------------------------------------------------------------------
# targets and reward
# ------------------------------------------------------------------------------------------
def target_sequence(task: CooperativeTask, n_segments: int) -> np.ndarray:
    """Target heights (n_segments + 1,) m: start at the middle, then mid-high-mid-low cycle."""
    lo, mid, hi = task.targets
    cyc = (hi, mid, lo, mid)
    return np.array([mid] + [cyc[k % 4] for k in range(n_segments)])


def target_points(cfg: SessionConfig) -> np.ndarray:
    """Load-centre targets (n_segments + 1, n_axes) m along :attr:`SessionConfig.axes`.

    1-D: :func:`target_sequence`. 3-D: from the start point A the cycle A + reach x, A,
    A + reach z, A (every move is ``reach_m`` along x or z, as the seed's Tasks 1 and 2)."""
    if cfg.task_kind == "1d":
        return target_sequence(cfg.task, cfg.n_segments)[:, None]
    a = load_start(cfg.task)
    cyc = (a + [cfg.reach_m, 0, 0], a, a + [0, 0, cfg.reach_m], a)
    return np.array([a] + [cyc[k % 4] for k in range(cfg.n_segments)])


def load_start(task: CooperativeTask) -> np.ndarray:
    """Centre of the bar at the start pose, m (3,)."""
    return np.asarray(task.ee_start, dtype=np.float64) + [0.5 * task.load_length, 0, 0]


def min_jerk(t: float, t0: float, dur: float, z0: float, z1: float) -> tuple[float, float, float]:
    """Minimum-jerk position, velocity, acceleration from z0 to z1 over [t0, t0 + dur]."""
    s = min(max((t - t0) / dur, 0.0), 1.0)
    dz = z1 - z0
    p = z0 + dz * (10 * s**3 - 15 * s**4 + 6 * s**5)
    if s <= 0.0 or s >= 1.0:
        return p, 0.0, 0.0
    v = dz * (30 * s**2 - 60 * s**3 + 30 * s**4) / dur
    a = dz * (60 * s - 180 * s**2 + 120 * s**3) / dur**2
    return p, v, a


def reward(
    t: float,
    z,
    t_target: float,
    z_target,
    ddq: np.ndarray,
    m: np.ndarray,
    sigma: tuple[float, float],
    gamma_a: float,
    gamma_emg: float,
) -> float:
    """Eq. (21): load state x = (t, z), target d = (t_target, z_target), ``z`` a height (1-D)
    or a position (n,) m with ``Sigma = diag(sigma_t, sigma_p, ..., sigma_p)``.

    ``N(x; d, Sigma) - gamma_A sum_k exp(-ddq_k^2) - gamma_EMG sum_j m_j`` with the
    (1 + n)-D normal density (n = 3: the seed's ``(2 pi)^2 |Sigma|^(1/2)``).
    The second term is implemented as printed (a penalty that is largest for a still robot);
    docs/cooperative_holding.md discusses it.
    """
    st, sz = sigma
    if np.ndim(z) == 0:
        q = (t - t_target) ** 2 / st + (z - z_target) ** 2 / sz
        dens = np.exp(-0.5 * q) / (2.0 * np.pi * np.sqrt(st * sz))
    else:
        d = np.asarray(z) - np.asarray(z_target)
        n = d.size
        q = (t - t_target) ** 2 / st + float(d @ d) / sz
        dens = np.exp(-0.5 * q) / ((2.0 * np.pi) ** (0.5 * (1 + n)) * np.sqrt(st * sz**n))
    return float(dens - gamma_a * np.sum(np.exp(-(ddq**2))) - gamma_emg * np.sum(m))


def rotation_error(R: np.ndarray, R_des: np.ndarray) -> np.ndarray:
    """Small-angle orientation error ``0.5 sum_i R[:, i] x R_des[:, i]`` (rad, world axes)."""
    a, b = R, R_des
    return 0.5 * np.array(
        [
            np.dot(a[1], b[2]) - np.dot(a[2], b[1]),
            np.dot(a[2], b[0]) - np.dot(a[0], b[2]),
            np.dot(a[0], b[1]) - np.dot(a[1], b[0]),
        ]
    )


# ------------------------------------------------------------------------------------------
# calibration
# ------------------------------------------------------------------------------------------
@dataclass
class Calibration:
    """Fitted force estimator of one person (torques from sEMG, force via the arm posture)."""

    estimator: TappedDelayEstimator
    scale: np.ndarray  # per-channel envelope normalisation
    variant: str
    act_params: dict | None
    r2_torque: np.ndarray  # validation R^2 of the two joint torques
    adj_r2_torque: np.ndarray
    r2_force_z: float
    rmse_force_z: float

    def envelope_stream(self) -> Envelope:
        nc = int(self.scale.shape[0])
        if self.variant == "delay":
            return Envelope("paper", fs=FS, n_channels=nc, ma_window_s=5 / FS, lowpass_hz=3.6)
        p = self.act_params
        return Envelope(
            "activation",
            fs=FS,
            n_channels=nc,
            gamma1=p["gamma1"],
            gamma2=p["gamma2"],
            delay=p["delay"],
            scale=self.scale,
        )


class StreamingEstimator:
    """Sample-by-sample form of the fitted tapped-delay estimator (same output as
    ``TappedDelayEstimator.predict`` on the whole signal, row by row).

    Raises ``ValueError`` when a sample's sEMG channel count differs from the fit's.
    """

    def __init__(self, est: TappedDelayEstimator, n_channels: int) -> None:
        self.n_channels = int(n_channels)
        if est.coef_.shape[0] != est.n_lags * self.n_channels:
            raise ValueError(
                f"the estimator was fitted on {est.coef_.shape[0] // est.n_lags} sEMG channels, "
                f"not {self.n_channels}"
            )
        self.coef = est.coef_
        self.icpt = est.intercept_
        self.hist = np.zeros((est.n_lags, self.n_channels))

    def update(self, m: np.ndarray) -> np.ndarray:
        """Push one envelope sample (n_channels,) and return the estimate (n_outputs,)."""
        if m.shape != (self.n_channels,):
            raise ValueError(
                f"sEMG sample has {m.shape} channels but the estimator was fitted on "
                f"{self.n_channels}; record the calibration with the same electrodes"
            )
        self.hist[1:] = self.hist[:-1]
        self.hist[0] = m
        return self.hist.reshape(-1) @ self.coef + self.icpt


def _smooth_profile(rng, n: int, lo: float, hi: float, knot_s: float = 0.8) -> np.ndarray:
    n_knots = int(np.ceil(n / (knot_s * FS))) + 2
    knots = rng.uniform(lo, hi, n_knots)
    t = np.arange(n) / FS
    y = np.interp(t, np.arange(n_knots) * knot_s, knots)
    w = int(0.2 * FS)
    return np.convolve(np.pad(y, (w, w), mode="edge"), np.ones(w) / w, mode="same")[w:-w]


def force_from_torque(J: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Hand force ``J^-T tau`` (closed form for the planar arm's 2x2 ``J``)."""
    if J.shape == (2, 2):
        return solve_transpose_2x2(J, tau)
    return np.linalg.solve(J.T, tau)


def hand_coords(cfg: SessionConfig, p: np.ndarray):
    """The arm's view of a world hand position: (x, z) for the planar arm, (x, y, z) in 3-D."""
    return (p[0], p[2]) if cfg.task_kind == "1d" else p


def calibration_postures(cfg: SessionConfig, rng: np.random.Generator) -> np.ndarray:
    """Hand positions (calib_postures, 3) m of the calibration, shuffled: 1-D heights spanning
    the targets at the start x; 3-D the corners and centre of the reaching square
    (A, A + r x, A + r z, A + r (x + z), A + r (x + z) / 2) at the hand."""
    task = cfg.task
    if cfg.task_kind == "1d":
        lo, _, hi = task.targets
        heights = rng.permutation(np.linspace(lo - 0.01, hi + 0.01, cfg.calib_postures))
        h = np.tile(task.hand_start, (len(heights), 1))
        h[:, 2] = heights
        return h
    r = cfg.reach_m
    off = np.array([[0, 0, 0], [r, 0, 0], [0, 0, r], [r, 0, r], [r / 2, 0, r / 2]])
    idx = rng.permutation(np.arange(cfg.calib_postures) % len(off))
    return task.hand_start + off[idx]


def calibrate(cfg: SessionConfig, arm, rng: np.random.Generator) -> Calibration:
    """Isometric calibration: the person pushes in known directions at five postures.

    The hand is held at ``calib_postures`` postures spanning the task
    (:func:`calibration_postures`), pushing with smooth random forces (vertical 0-25 N,
    horizontal +-5 N, along x only in 1-D, along x and y in 3-D); sEMG without drift (s = 0).
    The estimator maps the normalised envelopes to the two joint torques (teacher:
    ``J^T F`` of the true force and posture, the seed's inverse-dynamics teacher of eq. 6);
    the hand force is then ``J^-T tau`` from the posture (eq. 9's role). Fitted on the first
    80 % of the recording, scored on the last 20 % (a posture not in the fit).
    """
    mus = cfg.muscles
    per = int(cfg.calib_s_per_posture * FS)
    hands = calibration_postures(cfg, rng)
    n = per * cfg.calib_postures
    fz = _smooth_profile(rng, n, 0.0, 25.0)
    fx = _smooth_profile(rng, n, -5.0, 5.0)
    if cfg.task_kind == "1d":
        F = np.stack([fx, fz], axis=1)
    else:
        F = np.stack([fx, _smooth_profile(rng, n, -5.0, 5.0), fz], axis=1)
    J_post = np.array([arm.jacobian(arm.ik(hand_coords(cfg, h))) for h in hands])
    J = np.repeat(J_post, per, axis=0)
    tau_des = np.einsum("tij,ti->tj", J, F)
    e = mus.excitation(tau_des)
    b, a = mus.filter_coeffs()
    import scipy.signal

    act = scipy.signal.lfilter(b, a, e, axis=0)
    tau = mus.torque(act)
    f_true = np.linalg.solve(np.transpose(J, (0, 2, 1)), tau[..., None])[..., 0]
    nc = cfg.n_channels
    drift0 = Drift.none(nc)
    emg = EMGModel(n, FS, seed=rng, n_channels=nc)
    raw = emg.batch(e, drift0.gains(0.0), drift0.mixing(0.0, emg.crosstalk))
    n_fit = int(0.8 * n)
    if cfg.variant == "delay":
        env = envelope(raw, FS, kind="paper", ma_window_s=5 / FS, lowpass_hz=3.6)
        scale = np.percentile(env[:n_fit], 95, axis=0)
        feats = env / scale
        est = TappedDelayEstimator(n_lags=cfg.n_taps)
        act_params = None
    else:
        env = envelope(raw, FS, kind="rectify_lowpass")
        scale = np.percentile(env[:n_fit], 95, axis=0)
        e_n = env / scale
        # BB (channel 2) against the elbow torque (the last joint in both arms)
        p = fit_activation_filter(e_n[:n_fit, 2], tau[:n_fit, -1], FS)
        feats = activation_filter(e_n, p.gamma1, p.gamma2, p.delay)
        est = TappedDelayEstimator(n_lags=1)
        act_params = {"gamma1": p.gamma1, "gamma2": p.gamma2, "delay": int(p.delay)}
    est.fit(feats[:n_fit], tau[:n_fit])
    tau_hat = est.predict(feats)[n_fit:]
    r2_t = np.atleast_1d(r2_score(tau[n_fit:], tau_hat))
    from hsmmgmr.emg import adjusted_r2

    adj = np.atleast_1d(adjusted_r2(tau[n_fit:], tau_hat, est.n_features_))
    f_hat = np.linalg.solve(np.transpose(J[n_fit:], (0, 2, 1)), tau_hat[..., None])[..., 0]
    r2_f = float(r2_score(f_true[n_fit:, -1], f_hat[:, -1]))
    rmse_f = float(np.sqrt(np.mean((f_true[n_fit:, -1] - f_hat[:, -1]) ** 2)))
    return Calibration(est, scale, cfg.variant, act_params, r2_t, adj, r2_f, rmse_f)


# ------------------------------------------------------------------------------------------
# the session
# ------------------------------------------------------------------------------------------
def trial_rng(seed: int, trial: int, stream: int) -> np.random.Generator:
    """Independent generator of trial ``trial``, stream 0 calibration, 1 drift, 2 task sEMG,
    3 learner, 4 the person's gains and motor noise (the same for every condition)."""
    return np.random.default_rng([int(seed), int(trial), int(stream)])


class RobotLoop:
    """The robot side: admittance reference (seed eq. 10), differential IK, joint impedance.

    :meth:`reference` runs at 200 Hz on the force error ``f_inp - f_u`` (None: hold still);
    :meth:`run` then plays the five 1 kHz physics steps of eq. (22) with the held commands
    and the feed-forward of the robot's own share ``m/2 (g + z''_ref)`` of the load
    (``carry_share``; the robot knows the load's mass, as the seed's ``f_u`` does).
    """

    def __init__(self, scene, ctrl, cfg: SessionConfig, *, carry_share: bool = True) -> None:
        self.sc, self.ctrl, self.panda, self.cfg = scene, ctrl, scene.panda, cfg
        task = cfg.task
        self.x0 = np.asarray(task.ee_start, dtype=np.float64)
        self.q_cmd = scene.q_start.copy()
        self.dq_cmd = np.zeros(7)
        self.k_joint = np.asarray(LIBFRANKA_K_GAINS, dtype=np.float64)
        self.m_share = 0.5 * task.load_mass if carry_share else 0.0
        self.axes = list(cfg.axes)
        na = len(self.axes)
        one = np.ones(na)
        self.adm = (
            one * (cfg.adm_mass + cfg.adm_gain * 0.5 * task.load_mass),
            one * cfg.adm_damping,
            one * cfg.adm_stiffness,
            one * cfg.adm_gain,
            self.x0[self.axes].copy(),
        )
        self.z_ref = self.x0[self.axes].copy()
        self.v_ref = np.zeros(na)
        self.a_ref = np.zeros(na)
        self.tau_ff = np.zeros(7)
        self.dt_slow = SUB * scene.dt

    def reference(self, force_error) -> None:
        """Admittance step on ``force_error`` (N, float or (n_axes,); None: no input, hold),
        IK, feed-forward."""
        cfg, panda = self.cfg, self.panda
        if force_error is not None:
            u = np.atleast_1d(np.asarray(force_error, dtype=np.float64))
            self.z_ref, self.v_ref, self.a_ref = admittance_step(
                self.z_ref, self.v_ref, u, self.dt_slow, *self.adm
            )
        p_cmd, R_cmd = panda.fk(self.q_cmd)
        p_ref = self.x0.copy()
        p_ref[self.axes] = self.z_ref
        v_ref = np.zeros(3)
        v_ref[self.axes] = self.v_ref
        g_a = np.array([0.0, 0.0, GRAVITY])
        g_a[self.axes] += self.a_ref
        e_p = p_ref - p_cmd
        e_r = rotation_error(R_cmd, R_DOWN)
        v6 = np.concatenate([v_ref + cfg.ik_gain * e_p, cfg.ik_gain * e_r])
        self.dq_cmd = dls_joint_velocity(panda.jacobian(self.q_cmd), v6, cfg.ik_damping)
        Jr = panda.jacobian(self.sc.data.qpos[:7].copy())
        self.tau_ff = Jr[:3].T @ (self.m_share * g_a)

    def run(self, hand_force: np.ndarray | None = None) -> None:
        """The 1 kHz joint impedance of eq. (22) for one 200 Hz period."""
        sc, ctrl = self.sc, self.ctrl
        for _ in range(SUB):
            self.q_cmd = self.q_cmd + self.dq_cmd * sc.dt
            qm = sc.data.qpos[:7].copy()
            dqm = sc.data.qvel[:7].copy()
            tau = ctrl.tick(
                qm, dqm, self.q_cmd, self.dq_cmd, self.k_joint, sc.mass_matrix(), sc.bias()
            )
            sc.step(tau + self.tau_ff, hand_force)


def robot_step_response(force: float, duration: float, cfg: SessionConfig | None = None) -> dict:
    """The robot loop alone (scene without load or person) driven by a constant force error.

    Returns times (s), the measured end-effector height and the admittance reference (m), for
    comparison with the closed form of the admittance law.
    """
    cfg = cfg if cfg is not None else SessionConfig()
    sc = CooperativeScene(cfg.task, load=False)
    ctrl = ImpedanceController(sc.panda)
    robot = RobotLoop(sc, ctrl, cfg, carry_share=False)
    n = int(round(duration * FS))
    t, z, zr = np.zeros(n), np.zeros(n), np.zeros(n)
    for k in range(n):
        robot.reference(force)
        robot.run(None)
        t[k] = (k + 1) / FS
        z[k] = sc.panda.fk(sc.data.qpos[:7].copy())[0][2]
        zr[k] = robot.z_ref[0]
    return {"t": t, "z": z, "z_ref": zr, "z0": float(robot.x0[2])}


class _Workspace:
    """Per-process objects reused between sessions (the compiled scene and the controller)."""

    def __init__(self, cfg: SessionConfig) -> None:
        self.scene = CooperativeScene(cfg.task)
        self.ctrl = ImpedanceController(self.scene.panda)


_WS: dict[int, _Workspace] = {}


def workspace(cfg: SessionConfig) -> _Workspace:
    key = hash(repr(cfg.task))
    if key not in _WS:
        _WS[key] = _Workspace(cfg)
    return _WS[key]


def run_session(
    condition: str, trial: int, seed: int, cfg: SessionConfig, keep_log: bool = False
) -> dict:
    """Run one condition of one trial; returns metrics, per-segment rows and (optionally) a log.

    Parameters
    ----------
    condition : one of :data:`CONDITIONS`
    trial, seed : int
        Trial index and study seed (they fix the person's calibration, drift and noise).
    cfg : SessionConfig
    keep_log : bool
        Also return the 200 Hz time series (for figures).
    """
    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {CONDITIONS}, got {condition!r}")
    t_wall = time.perf_counter()
    task, mus = cfg.task, cfg.muscles
    ws = workspace(cfg)
    sc, ctrl = ws.scene, ws.ctrl
    arm = cfg.arm()
    nc, axes = cfg.n_channels, list(cfg.axes)
    na = len(axes)
    cal = calibrate(cfg, arm, trial_rng(seed, trial, 0))
    drifting = condition in ("drift", "drift+gpomdp")
    drift = Drift.draw(trial_rng(seed, trial, 1), magnitude=cfg.drift_magnitude, n_channels=nc)
    if not drifting:
        drift = Drift.none(nc)
    n_ticks = int(round(cfg.n_segments * cfg.segment_s * FS))
    emg = EMGModel(n_ticks, FS, seed=trial_rng(seed, trial, 2), n_channels=nc)
    prng = trial_rng(seed, trial, 4)
    kp, kd = (
        g * prng.uniform(1 - cfg.person_spread, 1 + cfg.person_spread)
        for g in (cfg.person_kp, cfg.person_kd)
    )
    motor = 1.0 + cfg.motor_noise * prng.standard_normal((n_ticks, nc))
    learner = None
    if condition == "drift+gpomdp":
        learner = make_learner(cfg, trial_rng(seed, trial, 3))
    env_stream = cal.envelope_stream()
    est = StreamingEstimator(cal.estimator, n_channels=emg.carrier.shape[1])
    b_act, a_act = mus.filter_coeffs()
    d_act = len(b_act) - 1
    alpha_act = b_act[-1]
    e_buf = np.zeros((d_act + 1, nc))
    u1 = np.zeros(nc)
    u2 = np.zeros(nc)
    targets = target_points(cfg)

    sc.reset()
    robot = RobotLoop(sc, ctrl, cfg, carry_share=True)
    share = task.share_force * (np.array(axes) == 2)
    m_load = task.load_mass
    hand_off = task.hand_start - load_start(task)
    x_h0 = task.hand_start[0]
    g_z = np.array([0.0, 0.0, GRAVITY])
    a_pol = np.full(na, cfg.action_offset)
    r_acc = 0.0
    hand_force = np.zeros(3)

    cols = ["t"] + log_columns(cfg) + ["reward", "effort"]
    cols += [f"a{i}" for i in range(nc)] + [f"m{i}" for i in range(nc)]
    log = np.zeros((n_ticks, len(cols)))
    diverged_at = None
    try:
        for k in range(n_ticks):
            t = k / FS
            seg = min(int(t // cfg.segment_s), cfg.n_segments - 1)
            t0 = seg * cfg.segment_s
            p_d, v_d, acc_d = min_jerk(t, t0, cfg.move_s, targets[seg], targets[seg + 1])
            p_d, v_d, acc_d = (
                np.broadcast_to(np.asarray(x, float), (na,)) for x in (p_d, v_d, acc_d)
            )
            # --- measurements (motion capture of the hand, robot encoders, validation sensor)
            hp, hv = sc.hand_pos(), sc.hand_vel()
            theta = arm.ik(hand_coords(cfg, hp))
            Jh = arm.jacobian(theta)
            f_true = sc.hand_force()[axes]
            p_load = sc.load_pos()[axes]
            # --- the person: intended force, muscles, activation dynamics, hand force
            s_drift = float(drift.level(t))
            if na == 1:
                fz_des = 0.5 * m_load * (GRAVITY + acc_d[0]) + kp * (p_d[0] - hp[2])
                fz_des += kd * (v_d[0] - hv[2])
                fx_des = cfg.person_kx * (x_h0 - hp[0]) - cfg.person_dx * hv[0]
                f_des = np.array([fx_des, fz_des])
            else:
                # the seed's f_u = m/2 (g + a) along the plan, plus the person's feedback
                f_des = 0.5 * m_load * (g_z + acc_d) + kp * (p_d + hand_off - hp)
                f_des += kd * (v_d - hv)
            tau_des = Jh.T @ f_des
            exc = mus.excitation(tau_des, drift.cocontraction_rise * s_drift)
            exc = np.clip(exc * motor[k], 0.0, 1.0)
            e_buf[1:] = e_buf[:-1]
            e_buf[0] = exc
            u = alpha_act * e_buf[d_act] - a_act[1] * u1 - a_act[2] * u2
            u2, u1 = u1, u
            f_mus = force_from_torque(Jh, mus.torque(u))
            if na == 1:
                hand_force[0], hand_force[2] = f_mus[0], f_mus[1]
            else:
                hand_force[:] = f_mus
            # --- sEMG, envelope, force estimate (eq. 14 on the torques, eq. 9's posture map)
            raw = emg.sample(k, exc, drift.gains(s_drift), drift.mixing(s_drift, emg.crosstalk))
            env = env_stream.process(raw[None, :])[0]
            m = env if cal.variant == "activation" else env / cal.scale
            tau_est = est.update(m)
            f_est = force_from_torque(Jh, tau_est)[-na:]
            # --- learner: reward of the state reached by the previous action, then a new action
            r = reward(
                t,
                p_load[0] if na == 1 else p_load,
                t0 + cfg.move_s,
                targets[seg + 1][0] if na == 1 else targets[seg + 1],
                sc.data.qacc[:7],
                m,
                cfg.reward_sigma,
                cfg.gamma_a,
                cfg.gamma_emg,
            )
            r_acc += r
            if learner is not None and k % cfg.policy_ticks == 0:
                if k > 0 and cfg.learn:
                    learner.update(r_acc / cfg.policy_ticks, phase=baseline_index(cfg, k - 1))
                a_pol = learner.act(m)
                r_acc = 0.0
            # --- robot: admittance reference, differential IK, feed-forward of its share
            if condition == "oracle":
                f_inp = f_true
            elif condition == "no-estimator":
                f_inp = share  # nothing drives the admittance: the robot holds its pose
            else:
                f_inp = f_est + a_pol
            robot.reference(f_inp - share if condition != "no-estimator" else None)
            log[k] = (
                t,
                *p_load,
                *p_d,
                *robot.z_ref,
                *f_true,
                *f_est,
                *f_inp,
                *a_pol,
                r,
                float(u @ u),
                *u,
                *m,
            )
            robot.run(hand_force)
            if not np.isfinite(sc.data.qpos).all():
                raise RuntimeError(
                    f"physics diverged at t = {t:.3f} s ({condition}, trial {trial})"
                )
    except ValueError as err:
        # The person's hand left the arm's reach: the robot ran away with the load (a
        # diverged learner); the person would let go. Reported, never hidden.
        if "out of the arm's reach" not in str(err):
            raise
        diverged_at = k / FS
    if diverged_at is None:
        out = summarise(log, cols, targets, cfg)
    else:
        out = {name: float("nan") for name in SUMMARY_KEYS}
        out.update({f"force_rmse_{a}_n": float("nan") for a in axis_names(cfg)})
        out["segments"] = []
    out.update(
        diverged=diverged_at is not None,
        diverged_at_s=diverged_at,
        condition=condition,
        trial=trial,
        seed=seed,
        wall_s=time.perf_counter() - t_wall,
        sim_s=n_ticks / FS,
        calib_r2_torque=cal.r2_torque.tolist(),
        calib_adj_r2_torque=cal.adj_r2_torque.tolist(),
        calib_r2_force_z=cal.r2_force_z,
        calib_rmse_force_z=cal.rmse_force_z,
        learner_w=None if learner is None else learner.W.tolist(),
    )
    if keep_log:
        # a diverged session keeps only the ticks it ran
        n_run = n_ticks if diverged_at is None else int(round(diverged_at * FS))
        out["log"] = {c: log[:n_run, i].tolist() for i, c in enumerate(cols)}
    return out


SUMMARY_KEYS = (
    "rms_error_m",
    "final_error_m",
    "rms_error_last_m",
    "person_mean_force_n",
    "person_effort",
    "force_rmse_n",
    "force_r2",
    "input_rmse_n",
    "input_rmse_last_n",
    "reward_total",
)


def axis_names(cfg: SessionConfig) -> list[str]:
    """Names of the task axes: ["z"] (1-D) or ["x", "y", "z"]."""
    return ["xyz"[a] for a in cfg.axes]


def log_columns(cfg: SessionConfig) -> list[str]:
    """Per-axis log columns: load position, plan, robot reference, true/estimated/input
    force, learner action (``z_load``, ..., ``f_true_z``, ...)."""
    ax = axis_names(cfg)
    out = []
    for q in ("{}_load", "{}_des", "{}_ref", "f_true_{}", "f_est_{}", "f_inp_{}", "action_{}"):
        out += [q.format(a) for a in ax]
    return out


def summarise(log: np.ndarray, cols: list[str], targets: np.ndarray, cfg: SessionConfig) -> dict:
    """Metrics of one session (definitions in docs/cooperative_holding.md).

    Errors are Euclidean over the task axes (1-D: the height error); force errors over the
    force vector along the task axes; ``force_r2`` pools the axes (1 - SS_res / SS_tot with
    each axis about its own mean; 1-D: the R^2 of the vertical force); the person's mean
    force is the mean vertical force (1-D) or the mean force magnitude (3-D)."""
    c = {name: i for i, name in enumerate(cols)}
    ax = axis_names(cfg)

    def block(q: str) -> np.ndarray:
        return log[:, [c[q.format(a)] for a in ax]]

    t = log[:, c["t"]]
    seg_n = int(round(cfg.segment_s * FS))
    p_load = block("{}_load")
    err2 = np.sum((p_load - block("{}_des")) ** 2, axis=1)
    ev = t >= cfg.segment_s  # the first segment is the start-up
    last = t >= (cfg.n_segments - max(1, cfg.n_segments // 3)) * cfg.segment_s
    f_true, f_est, f_inp = block("f_true_{}"), block("f_est_{}"), block("f_inp_{}")
    fe2 = np.sum((f_est - f_true) ** 2, axis=1)
    fi2 = np.sum((f_inp - f_true) ** 2, axis=1)
    rows = []
    for s in range(cfg.n_segments):
        sl = slice(s * seg_n, (s + 1) * seg_n)
        d_end = p_load[sl][-1] - targets[s + 1]
        move = targets[s + 1] - targets[s]
        rows.append(
            {
                "segment": s,
                "axis": ax[int(np.argmax(np.abs(move)))] if np.any(move) else "-",
                "reward": float(np.sum(log[sl, c["reward"]])),
                "rms_error_m": float(np.sqrt(np.mean(err2[sl]))),
                "final_error_m": float(np.sqrt(np.sum(d_end**2))),
                "final_error_axes_m": [float(v) for v in d_end],
                "force_rmse_n": float(np.sqrt(np.mean(fe2[sl]))),
                "effort": float(np.mean(log[sl, c["effort"]])),
            }
        )
    fe = [r["final_error_m"] for r in rows[1:]]
    if len(ax) == 1:
        r2 = float(r2_score(f_true[ev, 0], f_est[ev, 0]))
        f_person = float(np.mean(f_true[ev, 0]))
    else:
        ss_res = np.sum((f_true[ev] - f_est[ev]) ** 2)
        ss_tot = np.sum((f_true[ev] - f_true[ev].mean(axis=0)) ** 2)
        r2 = float(1.0 - ss_res / ss_tot)
        f_person = float(np.mean(np.sqrt(np.sum(f_true[ev] ** 2, axis=1))))
    out = {
        "rms_error_m": float(np.sqrt(np.mean(err2[ev]))),
        "final_error_m": float(np.mean(fe)),
        "rms_error_last_m": float(np.sqrt(np.mean(err2[last]))),
        "person_mean_force_n": f_person,
        "person_effort": float(np.mean(log[ev, c["effort"]])),
        "force_rmse_n": float(np.sqrt(np.mean(fe2[ev]))),
        "force_r2": r2,
        "input_rmse_n": float(np.sqrt(np.mean(fi2[ev]))),
        "input_rmse_last_n": float(np.sqrt(np.mean(fi2[last]))),
        "reward_total": float(np.sum(log[ev, c["reward"]])),
        "segments": rows,
    }
    for i, a in enumerate(ax):
        out[f"force_rmse_{a}_n"] = float(np.sqrt(np.mean((f_est[ev, i] - f_true[ev, i]) ** 2)))
    return out
