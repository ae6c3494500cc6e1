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

from experiments.coop.calibration import (  # noqa: F401  (re-exported: moved from here)
    FS,
    Calibration,
    StreamingEstimator,
    calibrate,
    calibration_postures,
    force_from_torque,
    hand_coords,
)
from experiments.coop.learners import (  # noqa: F401  (re-exported: moved from here)
    N_MOVES,
    baseline_index,
    make_agent,
    make_learner,
    n_baselines,
)
from experiments.coop.metrics import SUMMARY_KEYS, axis_names, log_columns, summarise
from experiments.coop.targets import (  # noqa: F401  (re-exported: moved from here)
    load_start,
    min_jerk,
    reward,
    rotation_error,
    target_points,
    target_sequence,
)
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
)

#: Conditions of issue 11, in order.
CONDITIONS = ("oracle", "fixed", "drift", "drift+gpomdp", "no-estimator", "drift+rls")
CONDITION_LABELS = {
    "oracle": "1 oracle (true hand force)",
    "fixed": "2 fixed estimator, no drift",
    "drift": "3 fixed estimator, drift",
    "drift+gpomdp": "4 estimator + GPOMDP, drift",
    "no-estimator": "5 no estimator (robot holds)",
    "drift+rls": "6 estimator + task-error RLS, drift",
}
#: conditions whose sEMG drifts (the same drift per trial), and those that learn on line
DRIFTING = ("drift", "drift+gpomdp", "drift+rls")
LEARNERS = ("drift+gpomdp", "drift+rls")
R_DOWN = np.diag([1.0, -1.0, -1.0])
SUB = 5  # physics steps per 200 Hz tick
TASKS = ("1d", "3d")
BASELINES = ("phase", "move", "running")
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
    # task-error RLS (condition 6, hsmmgmr.models.task_error), chosen on seeds 0 and 2 by the
    # rule of benchmarks/coop_learners.py --sweep (docs; 3-D: for_task)
    #: the robot's assumed hold stiffness of the person, N/m (the teacher's scale)
    rls_kappa: float = 100.0
    #: prior precision of the weights against a 1 N^2 per-segment teacher noise
    rls_lambda: float = 0.1
    #: the hold window starts this long after t_target, s: about the person-robot loop's
    #: time constant C / (A K_p) = 45 / (2 x 150) = 0.15 s, rounded up (not tuned)
    rls_settle_s: float = 0.2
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
                # the rule of benchmarks/coop_learners.py --sweep on seeds 0 and 2 (docs)
                "rls_kappa": 50.0,
                "rls_lambda": 0.1,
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
        for name in (
            "adm_mass",
            "segment_s",
            "move_s",
            "person_kp",
            "alpha_p",
            "rls_kappa",
            "rls_lambda",
        ):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if self.move_s > self.segment_s:
            raise ValueError("move_s must not exceed segment_s")
        if not 0.0 <= self.rls_settle_s < self.segment_s - self.move_s:
            raise ValueError(
                f"rls_settle_s must be in [0, segment_s - move_s = "
                f"{self.segment_s - self.move_s:g}) s (inside the hold), got {self.rls_settle_s!r}"
            )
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
    drifting = condition in DRIFTING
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
    env_stream = cal.envelope_stream()
    est = StreamingEstimator(cal.estimator, n_channels=emg.carrier.shape[1])
    b_act, a_act = mus.filter_coeffs()
    d_act = len(b_act) - 1
    alpha_act = b_act[-1]
    e_buf = np.zeros((d_act + 1, nc))
    u1 = np.zeros(nc)
    u2 = np.zeros(nc)
    targets = target_points(cfg)
    agent = make_agent(condition, cfg, trial_rng(seed, trial, 3), targets)

    sc.reset()
    # the controller is reused between sessions of a process: forget its held damping design,
    # or a session's first ticks depend on the session run before it (results then differed
    # with --jobs by up to 5e-7 m)
    ctrl.reset()
    robot = RobotLoop(sc, ctrl, cfg, carry_share=True)
    share = task.share_force * (np.array(axes) == 2)
    m_load = task.load_mass
    hand_off = task.hand_start - load_start(task)
    x_h0 = task.hand_start[0]
    g_z = np.array([0.0, 0.0, GRAVITY])
    a_pol = np.full(na, cfg.action_offset)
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
            if agent is not None:
                a_pol = agent.step(k, m, r, p_load)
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
        learner_w=None if agent is None else agent.W.tolist(),
    )
    if keep_log:
        # a diverged session keeps only the ticks it ran
        n_run = n_ticks if diverged_at is None else int(round(diverged_at * FS))
        out["log"] = {c: log[:n_run, i].tolist() for i, c in enumerate(cols)}
    return out
