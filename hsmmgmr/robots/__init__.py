"""Simulated robot: Panda model (Pinocchio + MuJoCo from one URDF), task scenes, the
variable-impedance controller of eq. (22), rollouts, rendering and the simulated teacher.

Submodules (import them directly; nothing heavy is imported here):
:mod:`~hsmmgmr.robots.panda` (kinematics, dynamics, MuJoCo model; its URDF and assets in
:mod:`~hsmmgmr.robots.urdf`), :mod:`~hsmmgmr.robots.tasks` (ButtonTask, BoxTask, the task kind),
:mod:`~hsmmgmr.robots.scenes` (MuJoCo scenes of the tasks), :mod:`~hsmmgmr.robots.controller`
(eq. 22), :mod:`~hsmmgmr.robots.rollout` (the 1 kHz loop; its log in
:mod:`~hsmmgmr.robots.rollout_log`), :mod:`~hsmmgmr.robots.perturbation` (external forces such
as a hand hold), :mod:`~hsmmgmr.robots.render`, and the simulated teacher
:mod:`~hsmmgmr.robots.teacher` (façade of :mod:`~hsmmgmr.robots.plan`,
:mod:`~hsmmgmr.robots.teleoperation`, :mod:`~hsmmgmr.robots.recording`).
"""
