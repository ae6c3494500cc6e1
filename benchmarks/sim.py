"""Simulation speed with the impedance controller in the loop (run by hand, prints numbers).

    python -m benchmarks.sim [--duration 10] [--repeats 3]

For each scene (bare Panda, button, box) and each damping design ("eigen", "diagonal") it runs
a scripted contact rollout at 1 kHz (approach, press the button with 12 N / push the box with
20 N, hold) through :func:`hsmmgmr.robots.rollout.rollout`, and reports the real-time factor
(simulated s per wall-clock s; best of ``--repeats``), the cost per 1 ms step, and the same
factor in CPU time of this process (``time.process_time``; on a machine shared with other jobs
it is less inflated by waiting for a core than the wall-clock one). The bare
scene is the arm alone (``Panda.mj_model``), timed with ``mj_step`` only and with the eq. (22)
controller (``ImpedanceController.tick``) from MuJoCo's M(q)/bias. Further button rows:

- "MuJoCo only": ``mj_step1``/``mj_step2`` replaying the torques the eigen rollout applied (the
  same trajectory, no controller, no logging): the floor the rollout can approach;
- "eigen, k every tick": the stiffness ramps 1.0 -> 1.2x over the run, so the damping design
  is recomputed at every policy tick (100 Hz), as with a learned stiffness policy;
- "eigen, per-tick design": the previous control step, the generalised eigenproblem solved at
  every 1 ms tick (:class:`PerTickDesign`), for the before/after ratio in the same run;
- "fixed" damping with libfranka's joint impedance gains on the scene with rotor inertia
  (``FR3_ARMATURE``), and "eigen" with a 1 s hand hold (``HoldPerturbation``) in the approach.

Target (issue 13): >= 100x real time on the button scene with the eigen controller.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import mujoco
import numpy as np

from hsmmgmr.robots.controller import LIBFRANKA_D_GAINS, LIBFRANKA_K_GAINS, ImpedanceController
from hsmmgmr.robots.panda import TIP_RADIUS, Panda
from hsmmgmr.robots.perturbation import HoldPerturbation
from hsmmgmr.robots.rollout import rollout, trajectory_policy
from hsmmgmr.robots.scenes import FR3_ARMATURE, BoxTask, ButtonTask, make_scene

K_MAX_BUTTON = np.array([80, 80, 80, 60, 30, 20, 10.0])
K_MAX_BOX = np.array([100, 90, 80, 60, 30, 20, 10.0])
R_DOWN = np.diag([1.0, -1.0, -1.0])


class PerTickDesign(ImpedanceController):
    """The control step before the held design: the damping designed at every 1 kHz tick
    (from the Pinocchio M(q), equal to MuJoCo's to 1e-13 on scenes without armature)."""

    def apply(self, q, dq, q_cmd, dq_cmd, h, out=None):
        self.design(q, self.design_k, self.panda.mass_matrix(q))
        return super().apply(q, dq, q_cmd, dq_cmd, h, out)


def contact_script(panda: Panda, task, k, duration: float, k_ramp: float = 0.0):
    """Knots of a scripted contact: straight approach to the contact point, then a smooth joint
    offset K^-1 J^T f (12 N down on the button / 20 N along +y on the box), then hold.

    With ``k_ramp`` > 0 the stiffness grows linearly from ``k`` to ``(1 + k_ramp) k`` over the
    whole run (so it changes at every policy tick); the offset is computed for ``k``."""
    if isinstance(task, ButtonTask):
        contact = np.array(task.button_pos) + [0.0, 0.0, TIP_RADIUS]
        force = [0.0, 0.0, -12.0]
    else:
        x, y, _ = task.box_start
        contact = np.array(
            [x, y - task.box_size[1] / 2 - TIP_RADIUS, task.table_height + task.box_size[2] / 2]
        )
        force = [0.0, 20.0, 0.0]
    p0, _ = panda.fk(task.q_start)
    s = np.linspace(0.0, 1.0, 21)
    sm = 10 * s**3 - 15 * s**4 + 6 * s**5
    q_path = panda.ik_path(p0 + (contact - p0) * sm[:, None], task.q_start, R=R_DOWN)
    dq = panda.static_deflection(q_path[-1], k, force)
    t_app, t_push = 0.3 * duration, 0.3 * duration
    times = np.r_[t_app * s, t_app + t_push * s[1:]]
    Q = np.vstack([q_path, q_path[-1] + dq * sm[1:, None]])
    if k_ramp == 0.0:
        return trajectory_policy(times, Q, k)
    times = np.r_[times, duration]
    Q = np.vstack([Q, Q[-1]])
    return trajectory_policy(times, Q, np.outer(1.0 + k_ramp * times / duration, k))


def bench_task(
    task,
    k,
    controller,
    duration: float,
    repeats: int,
    panda: Panda,
    *,
    armature=None,
    perturbation=None,
    k_ramp: float = 0.0,
):
    scene = make_scene(task, panda, armature=armature)
    pol = contact_script(panda, task, k, duration, k_ramp)
    best = cpu = np.inf
    log = None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        log = rollout(
            task,
            pol,
            duration=duration,
            controller=controller,
            scene=scene,
            perturbation=perturbation,
        )
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return duration / best, best / (duration / 1e-3) * 1e6, duration / cpu, log


def bench_mujoco_only(task, k, duration: float, repeats: int, panda: Panda):
    """``mj_step1``/``mj_step2`` replaying the torques of the eigen rollout, step by step."""
    scene = make_scene(task, panda)
    pol = contact_script(panda, task, k, duration)
    taus = rollout(task, pol, duration=duration, scene=scene, log_dt=scene.dt).tau
    m, d = scene.model, scene.data
    applied = d.qfrc_applied[:7]
    best = cpu = np.inf
    for _ in range(repeats):
        scene.reset()
        t0, c0 = time.perf_counter(), time.process_time()
        for tau in taus:
            mujoco.mj_step1(m, d)
            applied[:] = tau
            mujoco.mj_step2(m, d)
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return duration / best, best / len(taus) * 1e6, duration / cpu


def bench_bare(duration: float, repeats: int, panda: Panda, with_controller: bool):
    m = panda.mj_model()
    d = mujoco.MjData(m)
    ctrl = ImpedanceController(panda, "eigen")
    k = K_MAX_BUTTON
    q_ref = panda.q_ready
    zero = np.zeros(7)
    M = np.zeros((7, 7))
    n = round(duration / m.opt.timestep)
    best = cpu = np.inf
    for _ in range(repeats):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q_ref + 0.05
        ctrl.reset()
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            if with_controller:
                mujoco.mj_step1(m, d)
                mujoco.mj_fullM(m, d, M)
                d.qfrc_applied[:] = ctrl.tick(d.qpos, d.qvel, q_ref, zero, k, M, d.qfrc_bias)
                mujoco.mj_step2(m, d)
            else:
                mujoco.mj_step(m, d)
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return duration / best, best / n * 1e6, duration / cpu


def _outcome(log) -> str:
    ev = log.events
    if "triggered" in ev:
        return f"triggered={ev['triggered']} max|f|={log.force_norm.max():.1f} N"
    return f"box dy={ev['box_displacement'][1] * 100:.1f} cm"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3, help="runs per case (best is reported)")
    args = ap.parse_args(argv)
    dur, rep = args.duration, args.repeats
    panda = Panda()
    print(
        f"# benchmarks.sim  python {platform.python_version()}  mujoco {mujoco.__version__}  "
        f"cpus {os.cpu_count()}  OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}  "
        f"load {os.getloadavg()[0]:.2f}"
    )
    print(f"# {dur:g} s simulated per run at 1 kHz, best of {rep}")
    head = f"{'scene':<8} {'controller':<26} {'x real time':>11} {'us/step':>8} {'x (CPU)':>8}"
    print(head + "  outcome")

    def row(scene: str, label: str, rt: float, us: float, rt_cpu: float, outcome: str = "") -> None:
        print(f"{scene:<8} {label:<26} {rt:11.1f} {us:8.1f} {rt_cpu:8.1f}  {outcome}", flush=True)

    row("bare", "none (mj_step)", *bench_bare(dur, rep, panda, with_controller=False))
    row("bare", "eigen (tick loop)", *bench_bare(dur, rep, panda, with_controller=True))
    button = ButtonTask()
    row("button", "MuJoCo only (replay)", *bench_mujoco_only(button, K_MAX_BUTTON, dur, rep, panda))
    for task, k in ((button, K_MAX_BUTTON), (BoxTask(), K_MAX_BOX)):
        name = "button" if task is button else "box"
        for controller in ("eigen", "diagonal"):
            *times, log = bench_task(task, k, controller, dur, rep, panda)
            row(name, controller + " (rollout)", *times, _outcome(log))
    fixed = ImpedanceController(panda, "fixed", d_gains=LIBFRANKA_D_GAINS)
    hold = HoldPerturbation(0.1 * dur, 1.0)
    extra = (
        ("eigen, k every tick", K_MAX_BUTTON, "eigen", {"k_ramp": 0.2}),
        ("eigen, per-tick design", K_MAX_BUTTON, PerTickDesign(panda), {}),
        ("fixed libfranka+arm.", LIBFRANKA_K_GAINS, fixed, {"armature": FR3_ARMATURE}),
        ("eigen + 1 s hold", K_MAX_BUTTON, "eigen", {"perturbation": hold}),
    )
    for label, k, controller, kw in extra:
        *times, log = bench_task(button, k, controller, dur, rep, panda, **kw)
        row("button", label, *times, _outcome(log))


if __name__ == "__main__":
    main()
