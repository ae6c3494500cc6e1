"""The studies' task helpers: the default task of a name, and the paper's plotted axis and joint.

``make_task`` is the library's :func:`hsmmgmr.robots.tasks.make_task` (one implementation; the
task kind is the ``kind`` class attribute of :class:`~hsmmgmr.robots.tasks.ButtonTask` and
:class:`~hsmmgmr.robots.tasks.BoxTask`).
"""

from __future__ import annotations

from hsmmgmr.robots.tasks import make_task

__all__ = ["make_task", "paper_joint", "task_axis"]


def task_axis(name: str) -> int:
    """Cartesian axis of the paper's position/force plots: z for the button, y for the box."""
    return 2 if name == "button" else 1


def paper_joint(name: str) -> int:
    """0-based Panda joint standing for the paper's plotted joint (Baxter S1 -> Panda joint 2
    for the button, Baxter E1 (elbow) -> Panda joint 4 for the box)."""
    return 1 if name == "button" else 3
