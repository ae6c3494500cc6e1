"""Assessment (seed section III): targets, the simulated Panda and one reach-and-grasp task."""

from __future__ import annotations

import pickle

import numpy as np
from numpy.typing import ArrayLike, NDArray

from experiments.reach.config import (
    CENTRE,
    CONTROL_DT,
    FS_EMG,
    PHYSICS_DT,
    R_DOWN,
    ReachConfig,
    check_target_distance,
)
from experiments.reach.features import feature_envelope
from experiments.reach.user import MotorUnitEMG, UserActivation

FloatArray = NDArray[np.float64]


def sample_targets(
    n: int, distance: float, centre: ArrayLike, rng: np.random.Generator, reachable=None
) -> tuple[FloatArray, int]:
    """``n`` targets at ``distance`` from ``centre`` in uniformly random directions.

    Directions whose target ``reachable(p)`` rejects are drawn again; returns the targets
    (n, 3) and the number of rejected draws.
    """
    distance = check_target_distance(distance)
    c = np.asarray(centre, dtype=np.float64)
    out, rejected = [], 0
    while len(out) < n:
        d = rng.standard_normal(3)
        p = c + distance * d / np.linalg.norm(d)
        if reachable is None or reachable(p):
            out.append(p)
        else:
            rejected += 1
    return np.array(out), rejected


class _Robot:
    """The bare Panda in MuJoCo with the eq. 22 joint impedance controller (per worker)."""

    def __init__(self) -> None:
        import mujoco

        from hsmmgmr.robots.controller import LIBFRANKA_K_GAINS, ImpedanceController
        from hsmmgmr.robots.panda import Panda
        from hsmmgmr.robots.scenes import FR3_ARMATURE

        self.mujoco = mujoco
        self.panda = Panda()
        spec = self.panda.mjcf_spec(timestep=PHYSICS_DT)
        for name, a in zip(self.panda.model.names[1:], FR3_ARMATURE, strict=True):
            spec.joint(name).armature = float(a)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.site = self.model.site("ee").id
        self.ctrl = ImpedanceController(self.panda, "eigen")
        self.k = np.asarray(LIBFRANKA_K_GAINS, dtype=np.float64).copy()
        self.M = np.zeros((self.model.nv, self.model.nv))
        self.q_centre = self.panda.ik(
            np.asarray(CENTRE), self.panda.q_ready, R=R_DOWN, posture_gain=0.1
        )

    def reachable(self, p: FloatArray) -> bool:
        r = self.panda.ik(
            p, self.q_centre, R=R_DOWN, posture_gain=0.1, full_output=True, raise_on_failure=False
        )
        return bool(r.success)

    def reset(self) -> None:
        d = self.data
        self.mujoco.mj_resetData(self.model, d)
        d.qpos[:7] = self.q_centre
        self.mujoco.mj_forward(self.model, d)

    def ee(self) -> FloatArray:
        return self.data.site_xpos[self.site].copy()

    def run(self, q_cmd: FloatArray, dq_cmd: FloatArray, n: int) -> None:
        """``n`` physics steps tracking the reference advanced by first-order hold."""
        mj, m, d = self.mujoco, self.model, self.data
        M7 = self.M[:7, :7]
        for _ in range(n):
            q_cmd += dq_cmd * PHYSICS_DT
            mj.mj_step1(m, d)
            mj.mj_fullM(m, d, self.M)
            tau = self.ctrl.tick(d.qpos[:7], d.qvel[:7], q_cmd, dq_cmd, self.k, M7, d.qfrc_bias[:7])
            d.qfrc_applied[:7] = tau
            mj.mj_step2(m, d)


def _orientation_error(R_ref: FloatArray, R: FloatArray) -> FloatArray:
    """Rotation vector of ``R_ref R^T`` (world frame), rad."""
    import pinocchio as pin

    return np.asarray(pin.log3(R_ref @ R.T))


_WORKER: dict = {}


def _init_worker(blob: bytes) -> None:
    _WORKER.clear()
    _WORKER.update(pickle.loads(blob))
    _WORKER["robot"] = _Robot()


def run_task(job: dict) -> dict:
    """One assessment task: 3 s pause at the centre, then reach and grasp until success or
    ``max_task_s``. Uses the worker's shared state (decoders, normalisation, user)."""
    st = _WORKER
    cfg: ReachConfig = st["cfg"]
    u = cfg.user
    robot: _Robot = st["robot"]
    from hsmmgmr.robots.cartesian import dls_joint_velocity

    decoder = st["decoders"][job["decoder"]]
    threshold = float(st["thresholds"][job["decoder"]])  # by the study's rule, per decoder
    rng = np.random.default_rng(job["seed"])
    gains = st["gains"][job["session"]]
    emg = MotorUnitEMG(u, FS_EMG, np.random.default_rng(st["units_seed"]), gains)
    emg.rng = rng
    act = UserActivation(u, st["patterns"], rng)
    env = feature_envelope(FS_EMG, st["norm_mean"], st["norm_scale"])
    spc = int(round(CONTROL_DT * FS_EMG))
    n_sub = int(round(CONTROL_DT / PHYSICS_DT))
    target = np.asarray(job["target"], dtype=np.float64)
    # Pause: the user rests for pause_s while the filters run (their state then depends on
    # the rest signal only, so tasks are independent and can run in any process).
    rest = np.array([act(np.zeros(3), 0.0) for _ in range(int(round(cfg.pause_s / CONTROL_DT)))])
    env.process(emg.emit(np.repeat(rest, spc, axis=0)))
    robot.reset()
    q_cmd = robot.q_centre.copy()
    delay = max(1, int(round(u.visual_delay_s / CONTROL_DT)))
    seen = [robot.ee()] * delay  # ring of past hand positions (what the user sees now)
    n_max = int(round(cfg.max_task_s / CONTROL_DT))
    hold_n = max(1, int(round(cfg.grasp_hold_s / CONTROL_DT)))
    above, fired = 0, False
    crossings_far = 0  # threshold crossings of any duration away from the target
    mode = "move"
    t_reach = t_done = None
    false_grasps = false_grasps_60 = 0
    grasps = []
    traj = []
    for k in range(n_max):
        t = k * CONTROL_DT
        p_seen = seen[k % delay]
        e = target - p_seen
        dist_seen = float(np.linalg.norm(e))
        if mode == "move" and dist_seen < u.aim_radius_m:
            mode = "grasp"
        elif mode == "grasp" and dist_seen > cfg.success_radius_m:
            mode = "move"
        if mode == "move":
            intent = u.effort * min(1.0, dist_seen / u.slow_radius_m) * e / dist_seen
            a = act(intent, 0.0)
        else:
            a = act(np.zeros(3), u.grasp_effort)
        feat = env.process(emg.emit(np.repeat(a[None], spc, axis=0)))[-1]
        out = decoder.predict(feat[None])[0]
        v = out[:3]
        p = robot.ee()
        dist = float(np.linalg.norm(target - p))
        if t_reach is None and dist <= cfg.success_radius_m:
            t_reach = t
        # Grasp trigger: output above threshold for grasp_hold_s, one event per crossing.
        if out[3] > threshold and above == 0 and dist > cfg.false_grasp_radius_m:
            crossings_far += 1
        above = above + 1 if out[3] > threshold else 0
        if above == 0:
            fired = False
        if above >= hold_n and not fired:
            fired = True
            grasps.append((t, dist))
            if dist <= cfg.success_radius_m:
                t_done = t
            elif dist > cfg.false_grasp_radius_m:
                false_grasps += 1
                false_grasps_60 += t < 60.0
        if k % 5 == 0:
            traj.append((t, *p, *v, out[3], mode == "grasp"))
        if t_done is not None:
            break
        # Task velocity -> joint velocity (DLS on the reference), orientation held.
        _, R = robot.panda.fk(q_cmd)
        J = robot.panda.jacobian(q_cmd)
        w = cfg.orientation_gain * _orientation_error(R_DOWN, R)
        dq = dls_joint_velocity(J, np.concatenate([v, w]), cfg.dls_damping)
        robot.run(q_cmd, dq, n_sub)
        seen[k % delay] = robot.ee()
        if not np.all(np.isfinite(robot.data.qpos[:7])):
            raise RuntimeError(f"simulation diverged in task {job['index']} at t={t:.2f} s")
    direction = (target - np.asarray(CENTRE)) / cfg.target_distance_m
    return {
        "decoder": job["decoder"],
        "session": job["session"],
        "index": job["index"],
        "threshold": threshold,
        "target": target.tolist(),
        "direction": direction.tolist(),
        "success": t_done is not None,
        "completion_s": t_done,
        "reach_s": t_reach,
        "false_grasps": false_grasps,
        "false_grasps_before_60s": false_grasps_60,
        "grasps": len(grasps),
        "grasp_crossings_far": crossings_far,
        "final_distance_m": float(np.linalg.norm(target - robot.ee())),
        "duration_s": (k + 1) * CONTROL_DT,
        "trajectory": np.array(traj).tolist() if job["keep_traj"] else None,
    }


