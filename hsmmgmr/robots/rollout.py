"""Run a policy on a task scene with the impedance controller in the loop, and log the result.

Timing (all in simulated seconds):

- the physics and the controller of eq. (22) run every ``dt`` (1 ms);
- the policy is called every ``policy_dt`` with the MEASURED state (q, dq, t) and returns
  ``(q_cmd, dq_cmd, k)``; between calls the controller holds ``k`` and advances the command by a
  first-order hold, ``q_cmd <- q_cmd + dq_cmd * dt``;
- the log is sampled every ``log_dt`` (state before the step, torque applied during it).

The controller of eq. (22) is the :class:`~hsmmgmr.robots.controller.ImpedanceController`'s
own step: at every policy tick its ``update`` (the damping design, recomputed when ``k``
changed or ``q`` moved more than ``redesign_dq``; M(q) from MuJoCo's ``mj_fullM``) and at every
physics step its ``apply`` with MuJoCo's bias torques after ``mj_step1`` (or Pinocchio's,
``dynamics="pinocchio"``); the rollout holds no copy of the control law. The steps between two
ticks run compiled where the extension is built (:mod:`hsmmgmr.robots._fastloop`: the same
``GainTorque`` as ``apply``, the same bits as the Python loop; ``HSMMGMR_DISABLE_LOOP=1`` turns
it off), unless a perturbation acts during them or the controller overrides ``apply``. Optional
perturbations (:mod:`hsmmgmr.robots.perturbation`) add external forces after the controller's
torque is written and before ``mj_step2``; the controller does not see them.

A rollout that diverges (non-finite state, MuJoCo's bad-acceleration warning, or joint speeds
above 10x the URDF limits) stops early: the log holds the samples before the divergence,
``events["diverged"]`` is True and ``success`` False (a warning is issued too).
"""

from __future__ import annotations

import bisect
import math
import operator
import warnings
from collections.abc import Callable

import mujoco
import numpy as np
import scipy.linalg
from tqdm import tqdm

from hsmmgmr.robots import _fastloop
from hsmmgmr.robots.controller import ImpedanceController
from hsmmgmr.robots.rollout_log import ARRAY_FIELDS, RolloutLog
from hsmmgmr.robots.scenes import Scene, make_scene

__all__ = ["Policy", "RolloutLog", "constant_policy", "rollout", "trajectory_policy"]

Policy = Callable[[np.ndarray, np.ndarray, float], tuple]


def constant_policy(q_cmd, k) -> Policy:
    """A policy that always commands ``q_cmd`` (7,) with zero velocity and stiffness ``k`` (7,)."""
    qc = np.asarray(q_cmd, dtype=np.float64).copy()
    kc = np.asarray(k, dtype=np.float64).copy()
    zero = np.zeros(7)

    def policy(q, dq, t):
        return qc, zero, kc

    return policy


def trajectory_policy(times, q, k) -> Policy:
    """A time-driven policy that follows a joint trajectory (ignores the measured state).

    ``q_cmd(t)`` is the piecewise-linear interpolation of ``q`` at ``times``, ``dq_cmd`` its
    slope on the current segment (0 after the end), ``k(t)`` the piecewise-linear
    interpolation of ``k``; before ``times[0]`` / after ``times[-1]`` the end values are held.

    Parameters
    ----------
    times : array_like, shape (T,)
        Strictly increasing knot times, s.
    q : array_like, shape (T, 7)
        Joint angles at the knots, rad.
    k : array_like, shape (T, 7) or (7,)
        Joint stiffness at the knots (or constant), N m/rad, >= 0.

    Returns
    -------
    callable
        ``policy(q, dq, t) -> (q_cmd, dq_cmd, k)``.
    """
    ts = np.asarray(times, dtype=np.float64)
    Q = np.asarray(q, dtype=np.float64)
    K = np.asarray(k, dtype=np.float64)
    if ts.ndim != 1 or len(ts) < 2 or not np.all(np.diff(ts) > 0):
        raise ValueError("times must be a strictly increasing 1-D array of at least 2 knots")
    if Q.shape != (len(ts), 7):
        raise ValueError(f"q must have shape ({len(ts)}, 7), got {Q.shape}")
    if K.shape == (7,):
        K = np.broadcast_to(K, Q.shape)
    if K.shape != Q.shape:
        raise ValueError(f"k must have shape (7,) or {Q.shape}, got {K.shape}")
    for name, arr in (("times", ts), ("q", Q), ("k", K)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
    if np.any(K < 0):
        raise ValueError("k must be >= 0")
    return TrajectoryPolicy(ts, Q, K)


class TrajectoryPolicy:
    """The callable :func:`trajectory_policy` returns (a class, so that it can be pickled to
    worker processes); arguments already validated there."""

    def __init__(self, ts: np.ndarray, Q: np.ndarray, K: np.ndarray) -> None:
        self.ts, self.Q, self.K = ts, Q, K
        self.slopes = np.diff(Q, axis=0) / np.diff(ts)[:, None]
        self.zero = np.zeros(Q.shape[1])
        # Per-call work at the policy rate: knot lookup on a list (bisect), knot differences
        # precomputed (the same values Q[j + 1] - Q[j] as computed per call).
        self._t = ts.tolist()
        self._dQ = np.diff(Q, axis=0)
        self._dK = np.diff(K, axis=0)

    def __call__(self, q_meas, dq_meas, t):
        ts, Q, K = self._t, self.Q, self.K
        if t <= ts[0]:
            return Q[0], self.zero, K[0]
        if t >= ts[-1]:
            return Q[-1], self.zero, K[-1]
        j = bisect.bisect_right(ts, t) - 1
        a = (t - ts[j]) / (ts[j + 1] - ts[j])
        return Q[j] + a * self._dQ[j], self.slopes[j], K[j] + a * self._dK[j]


def _check_policy_output(out, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(q_cmd, dq_cmd, k)`` as rows of one new float64 (3, 7) array (the policy may reuse
    its buffers), checked: shapes, finite, ``k >= 0``."""
    try:
        arr = np.array(out, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    # Fast path: one array, one finiteness test on plain floats (a sum is finite only if every
    # term is; an overflowing sum of finite values falls through to the checks below).
    if arr is not None and arr.shape == (3, 7):
        v = arr.ravel().tolist()
        if math.isfinite(sum(v)) and min(v[14:]) >= 0:
            return arr[0], arr[1], arr[2]
    try:
        q_cmd, dq_cmd, k = out
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"policy must return (q_cmd, dq_cmd, k), got {type(out).__name__} at t={t:.3f} s"
        ) from err
    res = []
    for name, v in (("q_cmd", q_cmd), ("dq_cmd", dq_cmd), ("k", k)):
        a = np.array(v, dtype=np.float64)
        if a.shape != (7,):
            raise ValueError(f"policy returned {name} of shape {a.shape} at t={t:.3f} s; need (7,)")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"policy returned non-finite {name} at t={t:.3f} s: {a}")
        res.append(a)
    if np.any(res[2] < 0):
        raise ValueError(f"policy returned negative stiffness k at t={t:.3f} s: {res[2]}")
    return res[0], res[1], res[2]


def _warn_if_fixed_damping_unstable(scene: Scene, ctrl: ImpedanceController, dt: float) -> None:
    """Warn when a constant damping is too large for the explicit loop at the start pose.

    The torque is held over each step, so a mode of inertia m with damping d decays only while
    ``d / m < 2 / dt``; the largest generalised eigenvalue of ``(diag(d_gains), M(q0))`` is that
    rate. (No clamp: the fix is a physical model with rotor inertia, see ``FR3_ARMATURE``.)
    """
    M = scene.mass_matrix()
    rate = float(scipy.linalg.eigh(np.diag(ctrl.d_gains), M, eigvals_only=True).max())
    if rate * dt >= 2.0:
        warnings.warn(
            f"fixed damping d_gains={ctrl.d_gains.tolist()} N m s/rad is unstable in the explicit "
            f"{1 / dt:g} Hz loop at the start pose: damping rate {rate:.0f} 1/s >= 2/dt = "
            f"{2 / dt:.0f} 1/s (inertia too small; the URDF has no rotor inertia: "
            "make_scene(task, armature=FR3_ARMATURE))",
            RuntimeWarning,
            stacklevel=4,
        )


def _periods(duration: float, dt: float, policy_dt: float, log_dt: float) -> tuple[int, int, int]:
    """Number of physics steps, steps per policy call and steps per log sample."""
    for name, v in (
        ("duration", duration),
        ("dt", dt),
        ("policy_dt", policy_dt),
        ("log_dt", log_dt),
    ):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number of seconds, got {v}")
    n_pol = round(policy_dt / dt)
    n_log = round(log_dt / dt)
    if (
        n_pol < 1
        or abs(n_pol * dt - policy_dt) > 1e-9
        or n_log < 1
        or abs(n_log * dt - log_dt) > 1e-9
    ):
        raise ValueError(
            f"policy_dt ({policy_dt}) and log_dt ({log_dt}) must be integer multiples of dt ({dt})"
        )
    return round(duration / dt), n_pol, n_log


def _controller(controller, scene: Scene) -> ImpedanceController:
    if isinstance(controller, ImpedanceController):
        return controller
    if controller == "fixed":
        raise ValueError(
            "controller='fixed' needs d_gains: pass ImpedanceController(panda, 'fixed', "
            "d_gains=...)"
        )
    return ImpedanceController(scene.panda, damping=controller)


def _perturbations(perturbation) -> list:
    if perturbation is None:
        perts = []
    elif isinstance(perturbation, (list, tuple)):
        perts = list(perturbation)
    else:
        perts = [perturbation]
    for pert in perts:
        if not (callable(getattr(pert, "apply", None)) and callable(getattr(pert, "reset", None))):
            raise ValueError(
                f"perturbation must have apply(scene, t) and reset(), got {type(pert).__name__}"
            )
    return perts


_JOINT_FIELDS = ("q", "dq", "q_cmd", "dq_cmd", "k", "tau")


class _LogBuffer:
    """Preallocated log arrays; a sample is written in two halves around ``mj_step2``.

    The six (7,) joint quantities of a sample are rows of one (n, 6, 7) array.
    """

    def __init__(self, n: int) -> None:
        self.joint = np.zeros((n, len(_JOINT_FIELDS), 7))
        shapes = {name: () for name in ("time", "force_norm", "touch_force")}
        shapes.update({"ee_quat": (4,), "object_quat": (4,)})
        shapes.update({n: (3,) for n in ("ee_pos", "contact_force", "object_pos")})
        shapes["perturbation_force"] = (3,)
        self.arrays = {name: np.zeros((n, *shape)) for name, shape in shapes.items()}
        self.n_done = 0

    def before_step(self, j, t, q, dq, q_cmd, dq_cmd, k, tau, scene: Scene) -> None:
        a = self.arrays
        a["time"][j] = t
        row = self.joint[j]
        row[0], row[1], row[2], row[3], row[4], row[5] = q, dq, q_cmd, dq_cmd, k, tau
        a["ee_pos"][j], a["ee_quat"][j] = scene.ee_pose()
        a["object_pos"][j] = scene.object_pos()
        a["object_quat"][j] = scene.object_quat()

    def after_step(self, j: int, scene: Scene) -> None:
        # Contact forces exist once the constraint solver of this step has run (mj_step2):
        # they are the forces acting during the step that starts at the logged time.
        a = self.arrays
        f = scene.contact_force()
        a["contact_force"][j] = f
        a["force_norm"][j] = math.sqrt(f.dot(f))  # = np.linalg.norm(f), bit for bit
        a["touch_force"][j] = scene.touch_force()
        self.n_done = j + 1

    def finish(self, diverged: bool) -> dict[str, np.ndarray]:
        """The logged samples as RolloutLog fields (after a divergence: the finite rows)."""
        n = min(self.n_done, len(self.joint))
        if diverged:
            # The last logged sample may already be corrupt; keep only finite rows.
            q, tau = self.joint[:n, 0], self.joint[:n, 5]
            ok = np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(tau), axis=1)
            n = int(np.argmin(ok)) if not ok.all() else n
        out = {name: self.joint[:n, c].copy() for c, name in enumerate(_JOINT_FIELDS)}
        out.update({name: v[:n].copy() for name, v in self.arrays.items()})
        return {name: out[name] for name in ARRAY_FIELDS}


def rollout(
    task,
    policy: Policy,
    *,
    duration: float | None = None,
    q0=None,
    dt: float = 1e-3,
    policy_dt: float = 0.01,
    log_dt: float = 0.01,
    controller="eigen",
    scene: Scene | None = None,
    dynamics: str = "mujoco",
    progress: bool = False,
    perturbation=None,
) -> RolloutLog:
    """Simulate ``task`` under ``policy`` with the impedance controller of eq. (22).

    Parameters
    ----------
    task : ButtonTask or BoxTask
        Task (its scene is built unless ``scene`` is given).
    policy : callable
        ``policy(q (7,), dq (7,), t) -> (q_cmd (7,), dq_cmd (7,), k (7,))``, called every
        ``policy_dt`` with the measured state; rad, rad/s, s, N m/rad.
    duration : float, optional
        Simulated time, s; default ``task.duration``.
    q0 : array_like, shape (7,), optional
        Start configuration, rad; default ``task.q_start``.
    dt : float
        Physics and controller step, s (1 kHz by default).
    policy_dt : float
        Policy period, s; an integer multiple of ``dt``.
    log_dt : float
        Logging period, s; an integer multiple of ``dt``.
    controller : {"eigen", "diagonal"} or ImpedanceController
        Damping design of eq. (22) or a ready controller (e.g. ``damping="fixed"`` with
        libfranka's gains for stiff joint position control); its :meth:`~hsmmgmr.robots.\
controller.ImpedanceController.tick` is called every step (its held damping design is reset
        first).
    scene : Scene, optional
        A scene of ``task`` to reuse (it is reset); must have timestep ``dt``.
    dynamics : {"mujoco", "pinocchio"}
        Source of M(q) and the gravity/Coriolis compensation: MuJoCo's own quantities at the
        current state (faster; identical model) or the Pinocchio model (plus the scene's
        ``armature`` on the diagonal of M, which the URDF lacks).
    progress : bool
        Show a tqdm progress bar.
    perturbation : perturbation or sequence of them, optional
        External forces (e.g. :class:`hsmmgmr.robots.perturbation.HoldPerturbation`): each is
        ``reset()`` before the run and ``apply(scene, t)`` every physics step after the
        controller's torque is written (it adds into ``qfrc_applied``); the sum of the returned
        forces is logged as ``perturbation_force``.

    Returns
    -------
    RolloutLog
    """
    duration = float(task.duration if duration is None else duration)
    n_steps, n_pol, n_log = _periods(duration, dt, policy_dt, log_dt)
    if dynamics not in ("mujoco", "pinocchio"):
        raise ValueError(f"dynamics must be 'mujoco' or 'pinocchio', got {dynamics!r}")
    if scene is None:
        scene = make_scene(task, timestep=dt)
    elif abs(scene.dt - dt) > 1e-12:
        raise ValueError(f"scene timestep {scene.dt} differs from dt {dt}")
    elif scene.task != task:
        raise ValueError("scene was built for a different task; pass make_scene(task) or None")
    ctrl = _controller(controller, scene)
    perts = _perturbations(perturbation)
    for pert in perts:
        pert.reset()
    scene.reset(q0)
    ctrl.reset()
    if ctrl.damping == "fixed":
        _warn_if_fixed_damping_unstable(scene, ctrl, dt)
    log = _LogBuffer((n_steps - 1) // n_log + 1)
    diverged = _simulate(scene, ctrl, policy, log, perts, n_steps, n_pol, n_log, dynamics,
                         progress)  # fmt: skip
    if diverged:
        warnings.warn(
            f"rollout diverged at t={scene.data.time:.3f} s (controller {ctrl.damping!r}); "
            "log truncated",
            RuntimeWarning,
            stacklevel=2,
        )
    events = scene.events()
    events["diverged"] = diverged
    success = bool(events.get("success", False)) and not diverged
    events["success"] = success
    meta = {
        "task": type(task).__name__,
        "dt": dt,
        "policy_dt": policy_dt,
        "log_dt": log_dt,
        "duration": duration,
        "controller": ctrl.damping,
        "zeta": ctrl.zeta,
        "dynamics": dynamics,
        "d_gains": None if ctrl.d_gains is None else ctrl.d_gains.tolist(),
        "armature": scene.armature.tolist(),
        "perturbation": [repr(p) for p in perts],
    }
    return RolloutLog(**log.finish(diverged), events=events, success=success, meta=meta)


def _runaway(qvel: list[float], dq_limit: list[float]) -> bool:
    """Whether any velocity is non-finite or an arm joint's speed exceeds its limit (plain
    floats: at a few values this is faster than numpy's reductions)."""
    return not (math.isfinite(sum(qvel)) and all(map(operator.le, map(abs, qvel), dq_limit)))


def _acting(perts: list, start: int, stop: int, dt: float) -> bool:
    """Whether a perturbation may act at one of the steps ``start..stop-1`` (one without an
    ``active(t)`` method is taken to act at every step)."""
    for pert in perts:
        active = getattr(pert, "active", None)
        if active is None or any(active(i * dt) for i in range(start, stop)):
            return True
    return False


def _apply_perturbations(perts: list, scene: Scene, t: float) -> np.ndarray:
    """Let every perturbation add its force at time ``t``; their sum (3,), N."""
    f = perts[0].apply(scene, t)
    for pert in perts[1:]:
        f = f + pert.apply(scene, t)
    return f


def _simulate(scene, ctrl, policy, log, perts, n_steps, n_pol, n_log, dynamics, progress) -> bool:
    """The 1 kHz loop (~10 us per step, so everything it touches is bound to locals).

    At a policy tick (every ``n_pol`` steps): the policy with the measured state, and the
    controller's :meth:`~hsmmgmr.robots.controller.ImpedanceController.update` of its damping
    design with M(q). At a log tick (every ``n_log`` steps): the log sample around the step.
    Every step: the first-order hold of the command, ``mj_step1`` (bias forces at the current
    state), the controller's ``apply`` (eq. 22, written into ``qfrc_applied``), the
    perturbations, ``mj_step2`` and the task events. The steps between ticks run in an inner
    loop that does only that; the divergence checks run at the ticks and after each stretch
    between them. Returns whether the run diverged
    (non-finite state, MuJoCo's bad-acceleration warning, or joint speeds above 10x the URDF
    limits).
    """
    m, d = scene.model, scene.data
    dt = scene.dt
    panda = scene.panda
    Mfull = np.zeros((m.nv, m.nv))
    armature = np.diag(scene.armature)
    dq_limit = (10.0 * panda.dq_max).tolist()
    bad_qacc = d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)]
    warn0 = int(bad_qacc.number)
    step1, step2 = mujoco.mj_step1, mujoco.mj_step2
    update, apply = ctrl.update, ctrl.apply
    coriolis = ctrl.compensate_coriolis
    use_mj = dynamics == "mujoco"
    update_events = scene.update_events if scene.is_button else None
    qvel = d.qvel
    q, dq, bias, applied = d.qpos[:7], qvel[:7], d.qfrc_bias[:7], d.qfrc_applied[:7]
    # MuJoCo's bias forces (C dq + g, updated in place by mj_step1) are the compensation torque
    # unless it is gravity only or comes from Pinocchio.
    h_is_bias = use_mj and coriolis
    h = bias
    # The stretches between ticks run compiled where they are plain: MuJoCo's bias forces as
    # the compensation, no perturbation acting during the stretch, and the controller's own
    # `apply` (the compiled stretch runs the same GainTorque; a subclass that overrides
    # `apply` keeps its steps).
    plain = type(ctrl).apply is ImpedanceController.apply
    compiled = _fastloop.available() and h_is_bias and plain
    hold = _fastloop.stretch(scene) if compiled else None
    lo, hi = ctrl._neg_tau_max, ctrl.tau_max
    bar = tqdm(total=n_steps, desc="rollout", unit="step", mininterval=0.5) if progress else None
    i = 0
    while i < n_steps:
        # ---- a policy and/or log tick
        t = i * dt
        policy_now = i % n_pol == 0
        if policy_now:
            q_cmd, dq_cmd, k = _check_policy_output(policy(q.copy(), dq.copy(), t), t)
            dq_step = dq_cmd * dt
        else:
            q_cmd += dq_step  # first-order hold (q_cmd is the rollout's own copy)
        step1(m, d)  # position and velocity stages: M(q) and the bias forces at this state
        if not h_is_bias:
            h = panda.gravity(q) if not coriolis else panda.nonlinear_effects(q, dq)
        if policy_now:
            if use_mj:
                mujoco.mj_fullM(m, d, Mfull)
                M = Mfull[:7, :7]
            else:
                M = panda.mass_matrix(q) + armature
            try:
                update(q, k, M)
            except ValueError as err:
                raise ValueError(f"controller failed at t={t:.3f} s: {err}") from err
        apply(q, dq, q_cmd, dq_cmd, h, applied)
        log_now = i % n_log == 0
        if log_now:
            j = i // n_log
            log.before_step(j, t, q, dq, q_cmd, dq_cmd, k, applied, scene)
        if perts:
            f_pert = _apply_perturbations(perts, scene, t)
            if log_now:
                log.arrays["perturbation_force"][j] = f_pert
        step2(m, d)
        if log_now:
            log.after_step(j, scene)
        if update_events is not None:
            update_events()
        # Divergence checks: MuJoCo's bad-acceleration warning (it would silently reset the
        # state); speeds and finiteness once per log sample (cheap enough at 100 Hz).
        if bad_qacc.number > warn0 or (log_now and _runaway(qvel.tolist(), dq_limit)):
            return True
        # ---- the steps up to the next tick: hold, physics, eq. (22), events, checks
        start = i + 1
        stop = min(n_steps, start + (-start) % n_pol, start + (-start) % n_log)
        if compiled and not (perts and _acting(perts, start, stop, dt)):
            # the same steps in C (hsmmgmr.robots._fastloop)
            hold(stop - start, q_cmd, dq_step, dq_cmd, ctrl.gain_matrix, lo, hi)
            start = stop
        for i in range(start, stop):
            q_cmd += dq_step
            step1(m, d)
            if not h_is_bias:
                h = panda.gravity(q) if not coriolis else panda.nonlinear_effects(q, dq)
            apply(q, dq, q_cmd, dq_cmd, h, applied)
            if perts:
                _apply_perturbations(perts, scene, i * dt)
            step2(m, d)
            if update_events is not None:
                update_events()
        # MuJoCo's bad-acceleration warning (it resets the state) is checked once per stretch:
        # before the next tick logs or calls the policy, at most n - 1 steps after it happened.
        if bad_qacc.number > warn0:
            return True
        if bar is not None:
            bar.update(stop - (start - 1))
        i = stop
    if bar is not None:
        bar.close()
    return False
