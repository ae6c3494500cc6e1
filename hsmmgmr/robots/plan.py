"""The simulated teacher's plan of one demonstration: minimum-jerk motion through task
via-points, the co-contraction intention, and the human-like variation between demonstrations.

Pure functions and the two frozen records :class:`Variation` (what varies between
demonstrations) and :class:`DemoPlan` (the teacher's intention before the robot executes it).
The model of the person is described in :mod:`hsmmgmr.robots.teacher`; the teleoperation that
executes a plan is :mod:`hsmmgmr.robots.teleoperation`, the recording
:mod:`hsmmgmr.robots.recording`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.signal

from hsmmgmr.robots.panda import TIP_RADIUS
from hsmmgmr.robots.tasks import task_kind

__all__ = [
    "APPROACH_DIRECTION",
    "CHAIN_LAG",
    "COCONTRACTION_LEVEL",
    "FLUCTUATION",
    "FORCE_MARGIN",
    "MUSCLES",
    "ONSET_DISTANCE",
    "PHASES",
    "PREDICTION_LEAD",
    "REST_TONE",
    "RETREAT_KNOT",
    "TOUCH_GAP",
    "TOUCH_KNOT",
    "TRACKING_LAG",
    "DemoPlan",
    "Variation",
    "activation",
    "box_goal",
    "cocontraction_profile",
    "contact_distance",
    "draw_variation",
    "force_weight",
    "ik_path",
    "intended_path",
    "min_jerk_path",
    "minimum_jerk",
    "needed_force",
    "nominal_variation",
    "random_sweep",
    "slow_noise",
    "smooth_step",
    "task_cocontraction",
    "task_geometry",
    "task_kind",
    "tip_points",
]

#: The two recorded muscles (EMG column names).
MUSCLES = ("biceps", "triceps")


# ----------------------------------------------------------------------------- pure maths


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk time scaling ``10 s^3 - 15 s^4 + 6 s^5`` on ``s`` clipped to [0, 1].

    Zero velocity and acceleration at both ends (Flash & Hogan 1985).
    """
    s = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


def smooth_step(t: np.ndarray, t0: float, duration: float) -> np.ndarray:
    """0 before ``t0``, 1 after ``t0 + duration``, minimum-jerk in between."""
    if duration <= 0:
        raise ValueError(f"duration must be > 0 s, got {duration!r}")
    return minimum_jerk((np.asarray(t, dtype=np.float64) - t0) / duration)


def min_jerk_path(
    t: np.ndarray, knots: np.ndarray, points: np.ndarray, sweeps: np.ndarray | None = None
) -> np.ndarray:
    """Piecewise minimum-jerk path through via-points, resting at each one.

    Parameters
    ----------
    t : (N,) array, s
        Query times.
    knots : (P,) array, s
        Strictly increasing times at which the path is at ``points``; before the first and after
        the last knot it rests there.
    points : (P, D) array
        Via-points (e.g. m).
    sweeps : (P - 1, D) array or None
        Per segment, a sideways displacement added as ``sweep * sin^2(pi s)`` (zero, with zero
        velocity, at both ends of the segment): a curved rather than straight path.

    Returns
    -------
    (N, D) array
    """
    t = np.asarray(t, dtype=np.float64)
    knots = np.asarray(knots, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    if knots.ndim != 1 or points.shape[0] != knots.size or knots.size < 2:
        raise ValueError("need at least 2 knots and one point per knot")
    if np.any(np.diff(knots) <= 0):
        raise ValueError(f"knots must be strictly increasing, got {knots}")
    out = np.repeat(points[:1], t.size, axis=0)
    for j in range(knots.size - 1):
        t0, t1 = knots[j], knots[j + 1]
        s_lin = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
        s = minimum_jerk(s_lin)
        seg = points[j] + s[:, None] * (points[j + 1] - points[j])
        if sweeps is not None:
            seg = seg + (np.sin(np.pi * s_lin) ** 2)[:, None] * sweeps[j]
        mask = t >= t0
        out[mask] = seg[mask]
    return out


def cocontraction_profile(
    t: np.ndarray, rise_start: float, rise_time: float, relax_start: float, relax_time: float
) -> np.ndarray:
    """Smooth 0 → 1 → 0 bump: rises from ``rise_start`` over ``rise_time``, relaxes from
    ``relax_start`` over ``relax_time`` (both minimum-jerk ramps)."""
    up = smooth_step(t, rise_start, rise_time)
    down = 1.0 - smooth_step(t, relax_start, relax_time)
    return up * down


def task_cocontraction(distance: np.ndarray, onset_distance: float) -> np.ndarray:
    """Graded co-contraction (0..1) of the simulated person as a function of the task state.

    ``g(d) = minimum_jerk(1 - d / onset_distance)``: 0 while the hand is farther than
    ``onset_distance`` from the contact, rising smoothly over the last ``onset_distance`` of
    the approach to 1 at contact, and 1 while in contact (``d = 0``). A function of the
    distance only: the same at the same hand position on the approach and the retreat, and
    independent of speed and of the clock.

    Parameters
    ----------
    distance : array, m
        Distance of the hand from the contact (:func:`contact_distance`), ``>= 0``.
    onset_distance : float, m
        Where the stiffening starts, ``> 0``.

    Returns
    -------
    array, same shape as ``distance``
    """
    if not np.isfinite(onset_distance) or onset_distance <= 0:
        raise ValueError(f"onset_distance must be > 0 m, got {onset_distance!r}")
    d = np.asarray(distance, dtype=np.float64)
    return minimum_jerk(1.0 - d / float(onset_distance))


def contact_distance(x_tip: np.ndarray, touch: np.ndarray, kind: str) -> np.ndarray:
    """Distance (m) of the intended tip from the contact the person is heading for.

    The contact point is the touch via-point moved by :data:`TOUCH_GAP` along the approach
    direction ``n`` (button: down, box: +y), i.e. the tip touching the object. The distance is
    ``sqrt(lateral^2 + max(ahead, 0)^2)``: the tip's offset across ``n`` and how far the
    contact still lies ahead along ``n``. Pressing into the button gives 0 (the cap is
    there). The box moves with the tip while it is pushed: its face stays where the tip
    pushed it (the running maximum of the tip's progress along +y), so the distance is 0 during
    the push and grows again as the hand retreats from the pushed box.

    Parameters
    ----------
    x_tip : (T, 3) array, m
        Intended tip path.
    touch : (3,) array, m
        The touch via-point (:data:`TOUCH_KNOT`).
    kind : {"button", "box"}

    Returns
    -------
    (T,) array, m
    """
    x = np.asarray(x_tip, dtype=np.float64)
    n = APPROACH_DIRECTION[kind]
    c0 = np.asarray(touch, dtype=np.float64) + TOUCH_GAP * n
    along = (x - c0) @ n  # progress past the contact point along n
    face = np.maximum.accumulate(np.maximum(along, 0.0)) if kind == "box" else 0.0
    ahead = np.maximum(face - along, 0.0)
    lateral = np.linalg.norm((x - c0) - np.outer(along, n), axis=1)
    return np.hypot(lateral, ahead)


def slow_noise(rng: np.random.Generator, n: int, fs: float, cutoff_hz: float) -> np.ndarray:
    """Unit-RMS Gaussian noise low-passed at ``cutoff_hz`` (zero-phase), shape (n,)."""
    w = rng.standard_normal(n + int(2 * fs))
    sos = scipy.signal.butter(2, cutoff_hz, fs=fs, output="sos")
    y = scipy.signal.sosfiltfilt(sos, w)[int(fs) : int(fs) + n]
    return y / max(float(np.std(y)), 1e-12)


# ----------------------------------------------------------------------------- plan

#: Nominal phase durations (s) of the 7 segments between the 8 via-points: rest, approach,
#: slow final approach to touching distance, press / push, hold, retreat, rest.
PHASES = {
    "button": (0.4, 1.5, 0.8, 0.9, 0.6, 1.0, 0.4),
    "box": (0.4, 0.8, 0.6, 3.0, 0.4, 1.0, 0.4),
}
#: Index of the via-point where the tip is about to touch the object (contact expected right
#: after) and of the one where the retreat starts.
TOUCH_KNOT, RETREAT_KNOT = 3, 5
#: Force (N) the teacher means to apply, as a multiple of what the task needs. Button: its
#: operating force; people press "firmly", clearly past the click. Box: 80 % of its sliding
#: friction, a feed-forward below friction so that the motion stays led by the hand's path
#: (the spring of the controller adds the rest; a push force above friction would make the
#: box run ahead of the hand). The path is lengthened by the lag this leaves (see plan()).
FORCE_MARGIN = {"button": 1.5, "box": 0.8}
#: Gap (m) between tip and object at the touch via-point.
TOUCH_GAP = 0.003
#: Direction (world frame) in which the tip approaches the contact: down onto the button,
#: along +y onto the box's face.
APPROACH_DIRECTION = {"button": np.array([0.0, 0.0, -1.0]), "box": np.array([0.0, 1.0, 0.0])}

# The simulated person's muscles (fractions of MVC). See Teacher and docs/robots.md.
#: Rest tone of both muscles.
REST_TONE = 0.02
#: Co-contraction at and during contact (biceps, triceps), above the rest tone: moderate effort,
#: well below MVC; the triceps a little more (it pushes down / forward).
COCONTRACTION_LEVEL = {"button": (0.22, 0.30), "box": (0.25, 0.28)}
#: Range (m) of the distance to the contact at which the stiffening starts, drawn per demo.
ONSET_DISTANCE = (0.03, 0.05)
#: RMS of the slow (1 Hz) multiplicative fluctuations of each muscle's activation.
FLUCTUATION = 0.10
#: Lag (s) of the EMG -> stiffness chain of the default mapping at 200 Hz: the 10-sample moving
#: average (0.0225 s) and the 2nd-order 2.5 Hz Butterworth low-pass (sqrt(2) / (2 pi 2.5 Hz)
#: = 0.090 s at low frequency) of the "paper" envelope, a model of the muscle's activation
#: dynamics, plus eq. (8), the mean of the 39 past samples (0.100 s).
CHAIN_LAG = 0.21
#: Lag (s) of the robot's tip behind the commanded path under the compliant controller,
#: measured on the recorded demonstrations: 0.09-0.12 s on the approach (button and box),
#: 0.14-0.17 s on the button's retreat.
TRACKING_LAG = 0.12
#: How far ahead (s) of the commanded path the person's muscle activity runs: they stiffen for
#: where the robot's hand is (it reaches a commanded position TRACKING_LAG later), with EMG
#: that precedes the stiffness it produces by CHAIN_LAG.
PREDICTION_LEAD = CHAIN_LAG - TRACKING_LAG


@dataclass(frozen=True)
class Variation:
    """Human-like variation of one demonstration (drawn by :meth:`Teacher.variation`).

    Attributes
    ----------
    time_scale : float
        Overall duration factor (1 = nominal).
    phase_scale : (7,) array
        Extra per-phase duration factors.
    dq_start : (7,) array, rad
        Offset of the start configuration from the task's ``q_start``.
    sweep : (3,) array, m
        Sideways sweep of the approach segment.
    pre_height : float, m
        Height (button) / stand-off (box) of the pre-contact point.
    aim : (3,) array, m
        Aim error on the object.
    effort : float
        Factor on the intended contact force.
    goal_shift : float, m
        Box: where in the target region the teacher aims the box centre (from its middle).
    activation_scale : (2,) array
        Co-contraction level factor per muscle (biceps, triceps).
    onset_distance : float, m
        Distance of the hand from the contact point at which the co-contraction starts rising
        (:func:`task_cocontraction`).
    seed : int
        Seed of the stochastic parts (EMG carrier, fluctuations) of this demonstration.
    """

    time_scale: float
    phase_scale: np.ndarray
    dq_start: np.ndarray
    sweep: np.ndarray
    pre_height: float
    aim: np.ndarray
    effort: float
    goal_shift: float
    activation_scale: np.ndarray
    onset_distance: float
    seed: int


@dataclass(frozen=True)
class DemoPlan:
    """The teacher's intention for one demonstration (before the robot executes it).

    Attributes
    ----------
    time : (T,) array, s
        Command grid (100 Hz).
    x_tip : (T, 3) array, m
        Where the teacher wants the tip to be (stops at the object's surface).
    R : (3, 3) array
        Hand orientation held throughout (that of the start configuration).
    q : (T, 7) array, rad
        Joint path (IK of ``x_tip``), before the force offset.
    dq : (T, 7) array, rad/s
        Forward differences of ``q`` (the velocity command held until the next tick).
    emg_time : (Te,) array, s
        EMG grid (200 Hz).
    activation : (Te, 2) array
        Biceps, triceps activation in [0, 1] (fraction of MVC).
    emg : (Te, 2) array
        Raw sEMG synthesised from ``activation`` (mV).
    p : (Te,) array
        Co-contraction index the stiffness mapper computes from ``emg``.
    force : (3,) array, N
        Force the teacher means to apply on the object during the press / push (world frame).
    press_weight : (T,) array
        0..1 weight of ``force`` over time (0 in free motion).
    intended_force : float, N
    contact_time : float, s
        Time of the touch via-point.
    retreat_time : float, s
        When the retreat starts.
    """

    time: np.ndarray
    x_tip: np.ndarray
    R: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    emg_time: np.ndarray
    activation: np.ndarray
    emg: np.ndarray
    p: np.ndarray
    force: np.ndarray
    press_weight: np.ndarray
    intended_force: float
    contact_time: float
    retreat_time: float


def random_sweep(rng: np.random.Generator) -> np.ndarray:
    d = rng.standard_normal(3)
    d[2] = abs(d[2])  # humans arc over rather than under
    d /= np.linalg.norm(d)
    return d * rng.uniform(0.02, 0.04)


# ----------------------------------------------------------------------------- task geometry


def task_geometry(task, kind: str) -> dict:
    """Positions the teacher aims at, from the task dataclass (world frame, m)."""
    if kind == "button":
        return {
            "button_top": np.asarray(task.button_pos, dtype=np.float64),
            "travel": float(task.travel),
            "tip_radius": TIP_RADIUS,
        }
    bx, by, _yaw = task.box_start
    sx, sy, sz = task.box_size
    return {
        "box_xy": np.array([bx, by], dtype=np.float64),
        "face_y": by - 0.5 * sy,
        "push_z": task.table_height + 0.5 * sz,
        "target_y": np.asarray(task.target_y, dtype=np.float64),
        "tip_radius": TIP_RADIUS,
    }


def needed_force(task, kind: str) -> float:
    """Force (N) the task needs: the button's operating force, the box's sliding friction."""
    if kind == "button":
        return float(task.trigger_force)
    return float(task.sliding_force)


def tip_points(kind: str, geo: dict, x0: np.ndarray, v: Variation, correction: float):
    """The 8 via-points of the intended tip path (8, 3) and the approach-sweep scale."""
    r = geo["tip_radius"]
    if kind == "button":
        top = geo["button_top"] + v.aim
        pre = top + np.array([0.0, 0.0, r + v.pre_height])
        touch = top + np.array([0.0, 0.0, r + TOUCH_GAP])
        pressed = top + np.array([0.0, 0.0, r - geo["travel"]])  # cap at its stop
        up = pre + np.array([0.0, 0.0, 0.02])
        return np.array([x0, x0, pre, touch, pressed, pressed, up, up]), 1.0
    contact_y = geo["face_y"] - r
    z = geo["push_z"] + v.aim[1]
    x = geo["box_xy"][0] + v.aim[0]
    pre = np.array([x, contact_y - 0.5 * v.pre_height, z])
    touch = np.array([x, contact_y - TOUCH_GAP, z])
    pushed = touch.copy()
    pushed[1] = contact_y + (box_goal(geo, v) - geo["box_xy"][1]) + correction
    back = pushed + np.array([0.0, -0.05, 0.03])
    # the start pose is only a few cm behind the box: a smaller sweep
    return np.array([x0, x0, pre, touch, pushed, pushed, back, back]), 0.3


def force_weight(time: np.ndarray, knots: np.ndarray, kind: str) -> np.ndarray:
    """0..1 weight of the force offset: builds up while pressing / at the start of the push,
    held, released at the end of the hold (box: the box then stops) or during the retreat."""
    t_touch = knots[TOUCH_KNOT]
    if kind == "button":
        up = smooth_step(time, t_touch, knots[TOUCH_KNOT + 1] - t_touch)
        down = smooth_step(time, knots[RETREAT_KNOT], 0.5 * (knots[RETREAT_KNOT + 1] - knots[5]))
    else:
        up = smooth_step(time, t_touch, 0.6)
        down = smooth_step(time, knots[RETREAT_KNOT - 1], knots[RETREAT_KNOT] - knots[4])
    return up * (1.0 - down)


def intended_path(task, kind: str, panda, v: Variation, fs_joint: float, correction: float):
    """Start configuration, via-points and intended tip path of one demonstration.

    Returns ``q0`` (7,), ``x0`` (3,), ``R0`` (3, 3), ``knots`` (8,) s, ``time`` (T,) s,
    ``points`` (8, 3) m, ``sweeps`` (7, 3) m and ``x_tip`` (T, 3) m.
    """
    geo = task_geometry(task, kind)
    q0 = np.clip(
        np.asarray(task.q_start, dtype=np.float64) + v.dq_start,
        panda.q_lower + 0.05,
        panda.q_upper - 0.05,
    )
    x0, R0 = panda.fk(q0)
    durations = np.asarray(PHASES[kind]) * v.time_scale * v.phase_scale
    knots = np.concatenate([[0.0], np.cumsum(durations)])
    time = np.arange(int(np.floor(knots[-1] * fs_joint + 1e-9)) + 1) / fs_joint
    points, sweep_scale = tip_points(kind, geo, x0, v, correction)
    sweeps = np.zeros((len(points) - 1, 3))
    sweeps[1] = sweep_scale * v.sweep  # the approach segment (0 is the initial rest)
    x_tip = min_jerk_path(time, knots, points, sweeps)
    return q0, x0, R0, knots, time, points, sweeps, x_tip


def ik_path(panda, x_tip: np.ndarray, q0: np.ndarray, R0: np.ndarray) -> np.ndarray:
    """Joint path (T, 7) rad: damped-least-squares IK of ``x_tip``, warm-started per sample."""
    q = np.empty((x_tip.shape[0], 7))
    qi = q0
    for i in range(x_tip.shape[0]):
        qi = panda.ik(x_tip[i], qi, R0, posture_gain=0.05)
        q[i] = qi
    return q


def box_goal(geo: dict, v: Variation) -> float:
    """Box-centre y the teacher aims at: the middle of the target shifted by ``goal_shift``."""
    return float(np.mean(geo["target_y"])) + v.goal_shift


# ----------------------------------------------------------------------------- mapping rule


def nominal_variation(kind: str) -> Variation:
    """The variation-free demonstration: nominal speed, start, aim and force, no sweep,
    pre-contact height and onset distance in the middle of their ranges."""
    return Variation(
        time_scale=1.0,
        phase_scale=np.ones(len(PHASES[kind])),
        dq_start=np.zeros(7),
        sweep=np.zeros(3),
        pre_height=0.06,
        aim=np.zeros(3),
        effort=1.0,
        goal_shift=0.0,
        activation_scale=np.ones(2),
        onset_distance=float(np.mean(ONSET_DISTANCE)),
        seed=0,
    )


def draw_variation(
    kind: str, seed: int, index: int, attempt: int = 0, time_variation: float = 0.12
) -> Variation:
    """The variation of demonstration ``index`` of a teacher with base ``seed`` (deterministic:
    ``numpy.random.default_rng([seed, index])``).

    A repeated attempt (``attempt >= 1``) co-contracts 15 % more per attempt and (button)
    presses 25 % harder per attempt. ``time_variation`` is the half-width of the uniform overall
    speed variation (0.12 = +/-12 %).
    """
    rng = np.random.default_rng([seed, int(index)])
    tv = time_variation
    v = Variation(
        time_scale=float(1.0 + rng.uniform(-tv, tv)),
        phase_scale=1.0 + rng.uniform(-0.05, 0.05, size=len(PHASES[kind])),
        dq_start=rng.uniform(-0.03, 0.03, size=7),
        sweep=random_sweep(rng),
        pre_height=float(rng.uniform(0.05, 0.07)),
        aim=np.append(rng.uniform(-0.002, 0.002, size=2), 0.0),
        effort=float(rng.uniform(0.85, 1.15)),
        goal_shift=float(rng.uniform(-0.02, 0.02)),
        activation_scale=rng.uniform(0.85, 1.15, size=2),
        onset_distance=float(rng.uniform(*ONSET_DISTANCE)),
        seed=int(rng.integers(2**31)),
    )
    if attempt:
        v = dataclasses.replace(
            v,
            activation_scale=v.activation_scale * (1.15**attempt),
            effort=v.effort * (1.25**attempt if kind == "button" else 1.0),
        )
    return v


def activation(
    kind: str,
    te: np.ndarray,
    time: np.ndarray,
    dist: np.ndarray,
    v: Variation,
    fs_emg: float,
    fluctuate: bool = True,
) -> np.ndarray:
    """Biceps, triceps activation (Te, 2) on the EMG grid ``te`` (s), EMG rate ``fs_emg`` (Hz).

    ``REST_TONE + level_m * activation_scale_m * task_cocontraction(d(t + lead), onset)``,
    times slow fluctuations ``1 + 0.10 n(t)`` (``n``: unit-RMS noise low-passed at 1 Hz)
    unless ``fluctuate`` is False. ``dist`` (m) is the hand's distance to the contact on the
    command grid ``time`` (s); ``lead`` = :data:`PREDICTION_LEAD`, so that the stiffness
    the chain computes from the EMG belongs to the hand position it is meant for. Nothing
    in it depends on speed.
    """
    rng = np.random.default_rng([v.seed, 1])
    d_e = np.interp(te + PREDICTION_LEAD, time, dist)
    g = task_cocontraction(d_e, v.onset_distance)
    levels = COCONTRACTION_LEVEL[kind]
    acts = []
    for m in range(2):
        fluct = 1.0 + FLUCTUATION * slow_noise(rng, te.size, fs_emg, 1.0)
        a = REST_TONE + levels[m] * v.activation_scale[m] * g
        acts.append(a * fluct if fluctuate else a)
    return np.clip(np.stack(acts, axis=1), 0.0, 1.0)
