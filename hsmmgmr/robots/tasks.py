"""The two contact tasks of the paper (section III): what is pressed or pushed, with its
physical parameters, and the task kind (``"button"`` / ``"box"``) every consumer dispatches on.

Frames and units: world frame = robot base frame (``panda_link0``), z up, metres, seconds,
newtons, kilograms. The robot is bolted to the table top, which is the plane z = ``table_height``
(0 by default, as in most Panda lab set-ups).

Physical parameters are fixed here from physical reasoning and datasheets, *before* any method
is run, and are never tuned to make one experimental condition win:

**Push button** (:class:`ButtonTask`). Modelled on a sealed panel push button of the APEM FP
series class (general specification: total travel 2.5 mm +/- 0.5 mm, typical operating force
8 N +/- 2 N). The cap (30 mm diameter, 10 g) slides on a vertical joint against a linear return
spring; the spring is preloaded against the upper stop so that the cap rests at the top with
``preload`` = 4 N (half the operating force: release forces of snap switches are typically
30-60 % of the operating force); the spring rate follows from the operating force at the trigger
depth, ``k = (F_op - preload) / trigger_depth`` = 2000 N/m. The switch closes ("triggered") when
the cap depth passes ``trigger_depth`` = 2.0 mm (80 % of the travel); a hard stop at
``travel`` = 2.5 mm ends the stroke (a stiff joint limit; MuJoCo limits are soft, the stop's
solver reference is stiffened and tested to hold).

**Box** (:class:`BoxTask`). A 2.4 kg box (paper, section III-C), 0.20 x 0.20 x 0.15 m, on a wooden
table; friction coefficient 0.4 for cardboard/wood on dry wood (Engineering ToolBox, "Friction
and friction coefficients": wood on wood, clean and dry, 0.25-0.5). It starts in front of the
robot and is pushed along +y until its centre is inside the target interval.

The MuJoCo scenes of these tasks are built by :func:`hsmmgmr.robots.scenes.make_scene`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

__all__ = ["GRAVITY", "TASK_KINDS", "BoxTask", "ButtonTask", "make_task", "task_kind"]

#: Standard gravity, m/s^2 (the scenes' gravity and the box's sliding friction).
GRAVITY = 9.81
#: The task kinds, the ``kind`` class attribute of :class:`ButtonTask` and :class:`BoxTask`.
TASK_KINDS = ("button", "box")

# Start configurations: IK solutions (Panda.ik from Panda.q_ready, hand pointing down,
# R = diag(1, -1, -1), posture_gain 0.1) of the documented start poses; tests check them.
_Q_START_BUTTON = (0.0, 0.1513, 0.0, -2.398, 0.0, 2.5494, 0.7854)  # ee at (0.50, 0.00, 0.15)
_Q_START_BOX = (-0.4633, 0.5409, -0.1183, -2.0267, 0.1112, 2.5617, 0.1274)  # ee (0.5,-0.33,0.075)


def _tup(x, n: int, name: str) -> tuple[float, ...]:
    arr = np.asarray(x, dtype=np.float64).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {n} finite numbers, got {x!r}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class ButtonTask:
    """Button-pressing task (paper section III-B). All lengths m, forces N, times s.

    ``ButtonTask.kind == "button"`` (class attribute, not a field).

    Attributes
    ----------
    button_pos : tuple of 3 float
        Centre of the cap's top face at rest (world frame), m. Condition 4 lowers its z by 5 mm
        (:meth:`lowered`).
    cap_radius : float
        Cap radius, m (30 mm diameter cap).
    cap_mass : float
        Moving mass of cap + plunger, kg.
    spring_preload : float
        Return-spring force with the cap at rest against its upper stop, N.
    trigger_force : float
        Operating force of the switch: spring force at ``trigger_depth``, N.
    trigger_depth : float
        Cap depth at which the switch closes, m.
    travel : float
        Depth of the hard stop (end of travel), m.
    damping_ratio : float
        Damping ratio of the cap on its spring (plunger friction), dimensionless.
    trigger_force_source : str
        Where the force/travel numbers come from.
    table_height : float
        z of the table top, m.
    housing_size : tuple of 3 float
        Full extents (x, y, z) of the button housing, m; its top is ``cap_protrusion`` below the
        cap top.
    cap_protrusion : float
        Height of the cap above the housing top at rest, m (> travel).
    q_start : tuple of 7 float
        Start configuration, rad (end-effector at (0.50, 0.00, 0.15) m, pointing down).
    duration : float
        Default rollout duration, s.
    """

    kind: ClassVar[str] = "button"

    button_pos: tuple[float, float, float] = (0.50, 0.0, 0.05)
    cap_radius: float = 0.015
    cap_mass: float = 0.010
    spring_preload: float = 4.0
    trigger_force: float = 8.0
    trigger_depth: float = 0.0020
    travel: float = 0.0025
    damping_ratio: float = 0.5
    trigger_force_source: str = (
        "APEM FP series panel push button, general specification: typical operating force "
        "8 N +/- 2 N, total travel 2.5 mm +/- 0.5 mm"
    )
    table_height: float = 0.0
    housing_size: tuple[float, float, float] = (0.08, 0.08, 0.04)
    cap_protrusion: float = 0.006
    q_start: tuple[float, ...] = _Q_START_BUTTON
    duration: float = 8.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "button_pos", _tup(self.button_pos, 3, "button_pos"))
        object.__setattr__(self, "housing_size", _tup(self.housing_size, 3, "housing_size"))
        object.__setattr__(self, "q_start", _tup(self.q_start, 7, "q_start"))
        for name in ("cap_radius", "cap_mass", "trigger_depth", "travel", "duration"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"ButtonTask.{name} must be > 0, got {v}")
        if not 0 <= self.spring_preload < self.trigger_force:
            raise ValueError(
                f"ButtonTask needs 0 <= spring_preload ({self.spring_preload}) < trigger_force "
                f"({self.trigger_force})"
            )
        if not self.trigger_depth < self.travel < self.cap_protrusion:
            raise ValueError(
                "ButtonTask needs trigger_depth < travel < cap_protrusion, got "
                f"{self.trigger_depth}, {self.travel}, {self.cap_protrusion}"
            )

    @property
    def spring_stiffness(self) -> float:
        """Return-spring rate, N/m: ``(trigger_force - spring_preload) / trigger_depth``."""
        return (self.trigger_force - self.spring_preload) / self.trigger_depth

    @property
    def button_height(self) -> float:
        """z of the cap top at rest, m."""
        return self.button_pos[2]

    def spring_force(self, depth) -> np.ndarray:
        """Spring force (N, upward) at cap depth ``depth`` (m, 0 = rest, positive down)."""
        return self.spring_preload + self.spring_stiffness * np.asarray(depth, dtype=np.float64)

    def lowered(self, dz: float = 0.005) -> ButtonTask:
        """The same task with the button ``dz`` metres lower (condition 4 of the paper)."""
        x, y, z = self.button_pos
        return dataclasses.replace(self, button_pos=(x, y, z - float(dz)))

    def randomised(self, rng: np.random.Generator) -> ButtonTask:
        """Small seeded variation for repeated trials.

        Button x, y each uniform in +/- 5 mm (z unchanged: the height is the condition-4
        variable); each start joint angle uniform in +/- 0.02 rad.
        """
        x, y, z = self.button_pos
        dxy = rng.uniform(-0.005, 0.005, size=2)
        dq = rng.uniform(-0.02, 0.02, size=7)
        return dataclasses.replace(
            self,
            button_pos=(x + dxy[0], y + dxy[1], z),
            q_start=tuple(np.asarray(self.q_start) + dq),
        )


@dataclass(frozen=True)
class BoxTask:
    """Box-pushing task (paper section III-C). All lengths m, masses kg, times s.

    Attributes
    ----------
    box_mass : float
        Box mass, kg (2.4 kg in the paper).
    box_size : tuple of 3 float
        Full extents (x, y, z), m.
    box_start : tuple of 3 float
        Start (x, y, yaw) of the box centre, (m, m, rad); it rests on the table.
    friction : float
        Sliding friction coefficient box/table and box/probe (cardboard/wood on dry wood).
    friction_source : str
        Where the friction coefficient comes from.
    target_y : tuple of 2 float
        The task succeeds when the box centre's y ends inside [target_y[0], target_y[1]], m.
    max_tilt : float
        The box must also stay upright: tilt below this angle, rad.
    table_height : float
        z of the table top, m.
    q_start : tuple of 7 float
        Start configuration, rad (end-effector at (0.50, -0.33, 0.075) m, pointing down, 7 cm
        behind the box's -y face at half its height).
    duration : float
        Default rollout duration, s.
    """

    kind: ClassVar[str] = "box"

    box_mass: float = 2.4
    box_size: tuple[float, float, float] = (0.20, 0.20, 0.15)
    box_start: tuple[float, float, float] = (0.50, -0.15, 0.0)
    friction: float = 0.4
    friction_source: str = (
        "Engineering ToolBox, 'Friction and friction coefficients': wood on wood, clean and "
        "dry, 0.25-0.5; 0.4 taken for a cardboard/wooden box on a wooden table"
    )
    target_y: tuple[float, float] = (0.0, 0.10)
    max_tilt: float = np.deg2rad(10.0)
    table_height: float = 0.0
    q_start: tuple[float, ...] = _Q_START_BOX
    duration: float = 10.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "box_size", _tup(self.box_size, 3, "box_size"))
        object.__setattr__(self, "box_start", _tup(self.box_start, 3, "box_start"))
        object.__setattr__(self, "target_y", _tup(self.target_y, 2, "target_y"))
        object.__setattr__(self, "q_start", _tup(self.q_start, 7, "q_start"))
        for name in ("box_mass", "friction", "duration", "max_tilt"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"BoxTask.{name} must be > 0, got {v}")
        if min(self.box_size) <= 0:
            raise ValueError(f"BoxTask.box_size must be positive, got {self.box_size}")
        if not self.target_y[0] < self.target_y[1]:
            raise ValueError(f"BoxTask.target_y must be increasing, got {self.target_y}")

    @property
    def sliding_force(self) -> float:
        """Coulomb sliding threshold on the table, ``friction * box_mass * g``, N."""
        return self.friction * self.box_mass * GRAVITY

    def randomised(self, rng: np.random.Generator) -> BoxTask:
        """Small seeded variation for repeated trials.

        Box x, y each uniform in +/- 10 mm and yaw in +/- 2 deg; each start joint angle uniform
        in +/- 0.02 rad.
        """
        x, y, yaw = self.box_start
        d = rng.uniform(-1, 1, size=3) * np.array([0.01, 0.01, np.deg2rad(2.0)])
        dq = rng.uniform(-0.02, 0.02, size=7)
        return dataclasses.replace(
            self,
            box_start=(x + d[0], y + d[1], yaw + d[2]),
            q_start=tuple(np.asarray(self.q_start) + dq),
        )


def task_kind(task) -> str:
    """The kind of a task, ``"button"`` or ``"box"`` (its class attribute ``kind``).

    Raises
    ------
    ValueError
        If ``task`` is not a :class:`ButtonTask` or :class:`BoxTask` (or another object whose
        ``kind`` is one of :data:`TASK_KINDS`).
    """
    kind = getattr(task, "kind", None)
    if kind not in TASK_KINDS:
        raise ValueError(f"task must be a ButtonTask or BoxTask, got {task!r}")
    return kind


def make_task(task: str | ButtonTask | BoxTask) -> ButtonTask | BoxTask:
    """The default task of a kind (``"button"`` -> ``ButtonTask()``, ``"box"`` -> ``BoxTask()``);
    a task object is checked (:func:`task_kind`) and returned unchanged."""
    if isinstance(task, str):
        if task == "button":
            return ButtonTask()
        if task == "box":
            return BoxTask()
        raise ValueError(f"task must be 'button' or 'box', got {task!r}")
    task_kind(task)
    return task
