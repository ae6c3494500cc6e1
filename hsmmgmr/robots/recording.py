"""The simulated teacher's recordings: :class:`Teacher` (calibration, plan, teleoperated
rollout, demonstration file) and the entry points :func:`record_demonstrations`,
:func:`record_calibration`, :func:`derive_mapping_constants` (see :mod:`hsmmgmr.robots.teacher`
for the model of the person).
"""

from __future__ import annotations

import dataclasses
import sys
from os import PathLike
from pathlib import Path

import numpy as np

from hsmmgmr.data import Demonstration, EMGRecording, write_demo, write_emg_recording
from hsmmgmr.emg import stiffness as st
from hsmmgmr.emg.calibration import Calibration
from hsmmgmr.emg.stiffness import StiffnessMapper
from hsmmgmr.emg.synth import synthesize_emg
from hsmmgmr.robots.panda import Panda
from hsmmgmr.robots.plan import (
    COCONTRACTION_LEVEL,
    FORCE_MARGIN,
    MUSCLES,
    RETREAT_KNOT,
    TOUCH_KNOT,
    DemoPlan,
    Variation,
    activation,
    box_goal,
    cocontraction_profile,
    contact_distance,
    draw_variation,
    force_weight,
    ik_path,
    intended_path,
    min_jerk_path,
    needed_force,
    nominal_variation,
    slow_noise,
    task_geometry,
    tip_points,
)
from hsmmgmr.robots.rollout import rollout
from hsmmgmr.robots.tasks import make_task, task_kind
from hsmmgmr.robots.teleoperation import TeleopPolicy, failure_summary

__all__ = [
    "Teacher",
    "build_calibration",
    "derive_mapping_constants",
    "record_calibration",
    "record_demonstrations",
]


class Teacher:
    """Simulated teleoperating demonstrator for :class:`ButtonTask` / :class:`BoxTask`.

    Parameters
    ----------
    task : ButtonTask, BoxTask, "button" or "box"
    seed : int
        Base seed; demonstration ``i`` uses ``numpy.random.default_rng([seed, i])``, so a demo
        does not depend on how many others are recorded.
    fs_joint : float, Hz
        Command / joint logging rate (paper: 100 Hz).
    fs_emg : float, Hz
        EMG rate (paper: MYO armband, 200 Hz); an integer multiple of ``fs_joint``.
    time_variation : float
        Half-width of the uniform overall speed variation (0.12 = ±12 %).
    max_attempts : int
        Attempts per demonstration before giving up (see module docstring).
    mapper : StiffnessMapper or None
        sEMG → stiffness mapping; default ``StiffnessMapper(preset=<task kind>)``.
    panda : Panda or None
        Kinematic model; default ``Panda()``.
    """

    def __init__(
        self,
        task,
        *,
        seed: int = 0,
        fs_joint: float = 100.0,
        fs_emg: float = 200.0,
        time_variation: float = 0.12,
        max_attempts: int = 4,
        mapper=None,
        panda=None,
    ) -> None:
        self.task = make_task(task)
        self.kind = task_kind(self.task)
        if isinstance(seed, bool) or int(seed) != seed:
            raise ValueError(f"seed must be an integer, got {seed!r}")
        self.seed = int(seed)
        for name, v in (("fs_joint", fs_joint), ("fs_emg", fs_emg)):
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a positive rate in Hz, got {v!r}")
        ratio = fs_emg / fs_joint
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"fs_emg ({fs_emg}) must be an integer multiple of fs_joint")
        self.fs_joint = float(fs_joint)
        self.fs_emg = float(fs_emg)
        if not 0 <= time_variation < 0.5:
            raise ValueError(f"time_variation must be in [0, 0.5), got {time_variation!r}")
        self.time_variation = float(time_variation)
        if int(max_attempts) < 1:
            raise ValueError(f"max_attempts must be >= 1, got {max_attempts!r}")
        self.max_attempts = int(max_attempts)
        self.mapper = StiffnessMapper(preset=self.kind) if mapper is None else mapper
        self.panda = Panda() if panda is None else panda
        self._calibration = None

    # ---------------------------------------------------------------- calibration
    def calibration_recordings(self) -> tuple[EMGRecording, EMGRecording]:
        """Rest and MVC recordings (5 s each, EMG only), deterministic for the seed.

        Rest: relaxed arm, rest tone 2 % MVC with slow fluctuations. MVC: the person
        co-contracts as hard as possible for about 2.5 s (activation ramps to ~1) after 1 s rest.
        """
        fs = self.fs_emg
        n = int(round(5.0 * fs))
        t = np.arange(n) / fs
        rng = np.random.default_rng([self.seed, 10_000])
        rest_act = np.stack(
            [0.02 * (1.0 + 0.2 * slow_noise(rng, n, fs, 0.5)) for _ in MUSCLES], axis=1
        )
        bump = cocontraction_profile(t, 1.0, 0.5, 3.5, 0.5)
        mvc_act = np.stack(
            [
                0.02 + 0.98 * bump * (1.0 - 0.03 * np.abs(slow_noise(rng, n, fs, 2.0)))
                for _ in MUSCLES
            ],
            axis=1,
        )
        rest_act, mvc_act = np.clip(rest_act, 0, 1), np.clip(mvc_act, 0, 1)
        rest = synthesize_emg(rest_act, fs, seed=int(rng.integers(2**31)))
        mvc = synthesize_emg(mvc_act, fs, seed=int(rng.integers(2**31)))
        meta = {"fs_emg": _num(fs), "seed": str(self.seed)}
        return (
            EMGRecording(t, rest, MUSCLES, "raw", metadata={"kind": "rest", **meta}),
            EMGRecording(t, mvc, MUSCLES, "raw", metadata={"kind": "mvc", **meta}),
        )

    def calibration(self):
        """The ``Calibration`` the stiffness mapping uses (built once from the recordings)."""
        if self._calibration is None:
            rest, mvc = self.calibration_recordings()
            self._calibration = build_calibration(rest, mvc, kind=self.mapper.envelope_kind)
        return self._calibration

    # ---------------------------------------------------------------- variation and plan
    def variation(self, index: int, attempt: int = 0) -> Variation:
        """Draw the variation of demonstration ``index`` (deterministic;
        :func:`hsmmgmr.robots.plan.draw_variation`).

        A repeated attempt (``attempt >= 1``) co-contracts 15 % more per attempt and (button)
        presses 25 % harder per attempt.
        """
        return draw_variation(self.kind, self.seed, index, attempt, self.time_variation)

    def plan(self, index: int, attempt: int = 0, correction: float = 0.0) -> DemoPlan:
        """The teacher's motion, muscle activity and sEMG for demonstration ``index``.

        Order: timing (via-point times) → intended tip path → activation → sEMG →
        co-contraction ``p`` → intended force (box: path lengthened by the expected lag, from
        the tip compliance with the stiffness ``p`` will give) → joint path by IK.

        Parameters
        ----------
        index : int
        attempt : int
            0 for the first try (see :meth:`variation`).
        correction : float, m
            Box only: added to the planned push distance (from a previous miss).
        """
        v = self.variation(index, attempt)
        geo = task_geometry(self.task, self.kind)
        # Intended tip path (through the surface of the object, not into it).
        q0, x0, R0, knots, time, points, sweeps, x_tip = intended_path(
            self.task, self.kind, self.panda, v, self.fs_joint, correction
        )
        te = np.arange(int(np.floor(knots[-1] * self.fs_emg + 1e-9)) + 1) / self.fs_emg
        t_c, t_r = float(knots[TOUCH_KNOT]), float(knots[RETREAT_KNOT])

        # Muscles and sEMG: co-contraction graded with the hand's distance to the contact.
        touch = points[TOUCH_KNOT]
        dist = contact_distance(x_tip, touch, self.kind)
        act = self.activation(te, time, dist, v)
        emg = synthesize_emg(act, self.fs_emg, seed=v.seed)
        p = self.mapper.cocontraction_from_emg(emg, te, self.calibration())

        force = FORCE_MARGIN[self.kind] * v.effort * needed_force(self.task, self.kind)
        direction = np.array([0.0, 0.0, -1.0]) if self.kind == "button" else np.eye(3)[1]
        weight = force_weight(time, knots, self.kind)
        if self.kind == "box":
            # The hand's spring supplies the friction the feed-forward leaves, so the box lags
            # the path by about (friction - force) * C_yy, C = J K^-1 J^T the tip compliance at
            # the contact configuration with the stiffness of the push: aim that much further.
            q_touch = self.panda.ik(points[TOUCH_KNOT], q0, R0, posture_gain=0.05)
            J = self.panda.jacobian(q_touch)[:3]
            pushing = (te >= t_c) & (te <= t_r)
            k_push = self.mapper.from_cocontraction(
                np.array([float(np.mean(p[pushing]))]), J[None]
            )[0]
            c_yy = float(((J / k_push) @ J.T)[1, 1])
            lag = max(needed_force(self.task, self.kind) - force, 0.0) * c_yy
            points, _ = tip_points(self.kind, geo, x0, v, correction + min(lag, 0.1))
            x_tip = min_jerk_path(time, knots, points, sweeps)
            # the longer push moves where the box ends, and so the distances of the retreat
            dist = contact_distance(x_tip, points[TOUCH_KNOT], self.kind)
            act = self.activation(te, time, dist, v)
            emg = synthesize_emg(act, self.fs_emg, seed=v.seed)
            p = self.mapper.cocontraction_from_emg(emg, te, self.calibration())

        q = ik_path(self.panda, x_tip, q0, R0)
        dq = np.zeros_like(q)
        dq[:-1] = np.diff(q, axis=0) * self.fs_joint
        return DemoPlan(
            time,
            x_tip,
            R0,
            q,
            dq,
            te,
            act,
            emg,
            p,
            force * direction,
            weight,
            float(force),
            t_c,
            t_r,
        )

    def activation(
        self, te: np.ndarray, time: np.ndarray, dist: np.ndarray, v: Variation, fluctuate=True
    ) -> np.ndarray:
        """Biceps, triceps activation (Te, 2) on the EMG grid ``te`` (s)
        (:func:`hsmmgmr.robots.plan.activation` at this teacher's EMG rate)."""
        return activation(self.kind, te, time, dist, v, self.fs_emg, fluctuate)

    # ---------------------------------------------------------------- recording
    def record(self, index: int) -> Demonstration:
        """Record demonstration ``index`` (repeated on failure, see module docstring)."""
        failures = []
        correction = 0.0
        for attempt in range(self.max_attempts):
            plan = self.plan(index, attempt, correction)
            policy = TeleopPolicy(plan, self.mapper, self.panda, self.fs_joint, self.kind)
            # one period past the last command, so the log ends on the plan's last sample
            duration = float(plan.time[-1]) + 1.0 / self.fs_joint
            log = rollout(
                self.task,
                policy,
                duration=duration,
                q0=plan.q[0],
                policy_dt=1.0 / self.fs_joint,
                log_dt=1.0 / self.fs_joint,
            )
            if log.success:
                return self._to_demo(index, attempt, plan, log)
            failures.append(failure_summary(log))
            if self.kind == "box":
                # the box missed the goal by this much: push that much further next time
                v = self.variation(index, attempt)
                final_y = float(np.asarray(log.object_pos)[-1, 1])
                correction += box_goal(task_geometry(self.task, self.kind), v) - final_y
        raise RuntimeError(
            f"demonstration {index} of the {self.kind} task failed {self.max_attempts} times "
            f"(seed {self.seed}): {'; '.join(failures)}"
        )

    def _to_demo(self, index, attempt, plan: DemoPlan, log) -> Demonstration:
        t_log = np.asarray(log.time, dtype=np.float64)
        # Exact multiples of the period, so that joint and EMG rows share timestamps in the
        # CSV (i/100 == 2i/200 in floating point as well).
        time = np.arange(t_log.size) / self.fs_joint
        if not np.allclose(time, t_log, atol=1e-6):
            raise RuntimeError("rollout log is not on the expected joint-rate grid")
        te = plan.emg_time
        keep = te <= time[-1] + 0.5 / self.fs_emg
        meta = {
            "task": self.kind,
            "seed": str(self.seed),
            "index": str(int(index)),
            "attempts": str(attempt + 1),
            "fs_joint": _num(self.fs_joint),
            "fs_emg": _num(self.fs_emg),
            "contact_time_planned": _num(plan.contact_time),
            "retreat_time_planned": _num(plan.retreat_time),
            "intended_force_n": _num(plan.intended_force),
            "success": "true",
        }
        for key, val in dict(getattr(log, "events", {}) or {}).items():
            if isinstance(val, (bool, int, float, np.floating, np.integer)) or val is None:
                meta[f"event_{key}"] = "none" if val is None else str(val)
        obj = np.asarray(log.object_pos, dtype=np.float64)
        return Demonstration(
            time=time,
            q=np.asarray(log.q),
            dq=np.asarray(log.dq),
            k=np.asarray(log.k),
            force=np.asarray(log.contact_force),
            emg=plan.emg[keep],
            emg_time=te[keep],
            emg_columns=MUSCLES,
            emg_kind="raw",
            extra={"object_x": obj[:, 0], "object_y": obj[:, 1], "object_z": obj[:, 2]},
            metadata=meta,
        )


def _num(x: float) -> str:
    return repr(float(x))


# ----------------------------------------------------------------------------- calibration


def build_calibration(rest: EMGRecording, mvc: EMGRecording, *, kind: str = "paper"):
    """``hsmmgmr.emg.calibration.Calibration`` from rest and MVC recordings.

    Causal envelopes of kind ``kind`` (the stiffness mapper's), first second dropped (filter
    start-up), rest level = median, MVC level = 95th percentile (B1's defaults).
    """
    fs = _rate(rest.time)
    if abs(_rate(mvc.time) - fs) > 1e-6 * fs:
        raise ValueError("rest and MVC recordings must have the same sampling rate")
    return Calibration.from_recordings(
        rest.emg, mvc.emg, fs, kind=kind, channel_names=list(rest.emg_columns)
    )


def _rate(t: np.ndarray) -> float:
    return float((t.size - 1) / (t[-1] - t[0]))


def derive_mapping_constants(
    task,
    *,
    rest_ratio: float | None = None,
    task_ratio: float | None = None,
    gamma: float | None = None,
    gamma2: float | None = None,
    window: int = 40,
    joints: int = 4,
    panda=None,
) -> dict:
    """The sEMG -> stiffness mapping constants of a task preset, by the rule of docs/stiffness.md.

    With the isotropic normalisation (``hand_shape="isotropic"``) joint ``i`` gets
    ``k_i = G c(p) |J_i(q)|^2`` with ``G = gamma * hand_scale`` (N/m) and ``J_i`` the i-th
    column of the translational Jacobian (m/rad). On the task's nominal path
    (:func:`nominal_variation`, IK as :meth:`Teacher.plan`; box: without the lag correction):

    - free motion = the samples where the person is relaxed (distance to the contact
      ``>= onset_distance``), contact = the samples at the contact (distance 0);
    - rest: ``G = rest_ratio * max over free samples and joints 1..joints of
      K_min_i / |J_i|^2``, i.e. the relaxed hand puts the least loaded joint at the least
      favourable free posture ``rest_ratio`` above K_min;
    - task: the person's nominal co-contraction index
      ``p_task = (W - 1) / W * (level_biceps + level_triceps)`` (eq. 8 for constant calibrated
      envelopes) must give ``G c(p_task) = task_ratio * min over contact samples and joints
      of K_max_i / |J_i|^2``, which with ``gamma2`` fixed gives
      ``gamma1 = (c_task - 1) / tanh(gamma2 p_task / 2)``.

    Parameters
    ----------
    task : ButtonTask, BoxTask, "button" or "box"
    rest_ratio, task_ratio : float or None
        Defaults ``RULE_REST_RATIO`` (1.25) and ``RULE_TASK_RATIO`` (0.8) of
        :mod:`hsmmgmr.emg.stiffness`.
    gamma : float or None
        Eq. (10); default the paper's 15.
    gamma2 : float or None
        Eq. (9) shape; default 3 per unit p.
    window : int
        W of eq. (8), samples.
    joints : int
        The rule covers joints 1..joints (4: the Panda's shoulder and elbow; 5-7 have lever
        arms of a few cm or none).
    panda : Panda or None

    Returns
    -------
    dict
        ``hand_scale`` (N/m), ``gamma1``, ``gamma2``, ``gamma``, ``g_rest`` and ``g_task``
        (N/m), ``c_task``, ``p_task`` and the limiting joints ``rest_joint``, ``task_joint``
        (1-based).
    """
    task = make_task(task)
    kind = task_kind(task)
    panda = Panda() if panda is None else panda
    rest_ratio = st.RULE_REST_RATIO if rest_ratio is None else float(rest_ratio)
    task_ratio = st.RULE_TASK_RATIO if task_ratio is None else float(task_ratio)
    gamma = st.DEFAULT_GAMMA if gamma is None else float(gamma)
    gamma2 = st.DEFAULT_GAMMA2 if gamma2 is None else float(gamma2)
    limits = st.PRESETS[kind]
    v = nominal_variation(kind)
    q0, _x0, R0, _knots, _time, points, _sw, x_tip = intended_path(task, kind, panda, v, 100.0, 0)
    q = ik_path(panda, x_tip, q0, R0)
    dist = contact_distance(x_tip, points[TOUCH_KNOT], kind)
    lever = np.stack([np.sum(panda.jacobian(qi)[:3, :joints] ** 2, axis=0) for qi in q])
    free = dist >= v.onset_distance
    contact = dist <= 1e-9
    lo = limits.k_min[:joints] / lever[free]  # (n_free, joints): G needed to leave K_min
    hi = limits.k_max[:joints] / lever[contact]  # G at which K_max is reached
    g_rest = rest_ratio * float(lo.max())
    g_task = task_ratio * float(hi.min())
    p_task = (window - 1) / window * float(sum(COCONTRACTION_LEVEL[kind]))
    c_task = g_task / g_rest
    if c_task <= 1.0:
        raise ValueError(
            f"{kind}: no room between K_min and K_max for joints 1-{joints} "
            f"(rest needs G = {g_rest:.1f} N/m, contact allows {g_task:.1f} N/m)"
        )
    return {
        "hand_scale": g_rest / gamma,
        "gamma1": (c_task - 1.0) / float(np.tanh(0.5 * gamma2 * p_task)),
        "gamma2": gamma2,
        "gamma": gamma,
        "g_rest": g_rest,
        "g_task": g_task,
        "c_task": c_task,
        "p_task": p_task,
        "rest_joint": int(np.unravel_index(np.argmax(lo), lo.shape)[1]) + 1,
        "task_joint": int(np.unravel_index(np.argmin(hi), hi.shape)[1]) + 1,
    }


# ----------------------------------------------------------------------------- entry points


def record_calibration(task, *, seed: int = 0) -> tuple[EMGRecording, EMGRecording]:
    """The rest and MVC recordings :func:`record_demonstrations` writes for this seed."""
    return Teacher(task, seed=seed).calibration_recordings()


def record_demonstrations(
    task,
    n_demos: int,
    *,
    seed: int = 0,
    out_dir: str | PathLike | None = None,
    progress: bool = True,
) -> list[Demonstration]:
    """Record ``n_demos`` successful demonstrations of a task with the simulated teacher.

    Parameters
    ----------
    task : ButtonTask, BoxTask, "button" or "box"
    n_demos : int
        Number of demonstrations (paper: 6 for the button, 5 for the box).
    seed : int
        Seed; the same seed gives identical demonstrations.
    out_dir : str, path-like or None
        If given, writes ``demo_00.csv`` … and ``calibration_rest.csv``,
        ``calibration_mvc.csv`` there (created if needed), in the format of ``docs/data.md``.
    progress : bool
        Print one line per demonstration to stderr.

    Returns
    -------
    list of Demonstration
        Joints at 100 Hz (q, dq, k, contact force, object position as extra columns), raw
        biceps/triceps sEMG at 200 Hz. ``path`` is set when written.
    """
    if int(n_demos) != n_demos or n_demos < 1:
        raise ValueError(f"n_demos must be a positive integer, got {n_demos!r}")
    teacher = Teacher(task, seed=seed)
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        rest, mvc = teacher.calibration_recordings()
        write_emg_recording(out / "calibration_rest.csv", rest)
        write_emg_recording(out / "calibration_mvc.csv", mvc)
    demos = []
    for i in range(int(n_demos)):
        demo = teacher.record(i)
        if out is not None:
            path = out / f"demo_{i:02d}.csv"
            write_demo(path, demo)
            demo = dataclasses.replace(demo, path=str(path))
        if progress:
            print(
                f"[teacher] {teacher.kind} demo {i + 1}/{n_demos}: {demo.duration:.2f} s, "
                f"attempts {demo.metadata['attempts']}, peak force "
                f"{np.max(np.linalg.norm(demo.force, axis=1)):.1f} N",
                file=sys.stderr,
                flush=True,
            )
        demos.append(demo)
    return demos
