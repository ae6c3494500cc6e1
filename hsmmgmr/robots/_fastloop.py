"""The compiled eq. (22) and 1 kHz rollout stretch (``csrc/impedance.cc``), when it is built.

:func:`gain_torque` is the one implementation of eq. (22) per backend: the compiled
``GainTorque`` or, without the extension, numpy's. :func:`stretch` runs the physics steps
between two ticks of a rollout in C (first-order hold, ``mj_step1``, eq. (22) through the
same ``GainTorque`` into ``qfrc_applied``, ``mj_step2``, the button's events); it calls
MuJoCo's ``mj_step1``/``mj_step2`` at the addresses read here, with ctypes, from the
libmujoco that the ``mujoco`` package has already loaded, so the extension needs neither
MuJoCo's headers nor its library to build.

``HSMMGMR_DISABLE_LOOP=1`` in the environment (read at import) turns both off: the numpy
product and the Python loop of :mod:`hsmmgmr.robots.rollout` are used. :func:`status` says
which is active and why.
"""

from __future__ import annotations

import ctypes
import glob
import os
from collections.abc import Callable

import mujoco
import numpy as np

try:
    from hsmmgmr.robots import _impedance
except ImportError as _exc:  # not built (no compiler at install time)
    _impedance = None
    _REASON = f"not built ({_exc})"
else:
    _REASON = ""

__all__ = ["available", "gain_torque", "status", "stretch"]


def _mujoco_steps() -> tuple[int, int] | None:
    """Addresses of ``mj_step1`` and ``mj_step2`` in the loaded libmujoco, or None."""
    here = os.path.dirname(mujoco.__file__)
    names = glob.glob(os.path.join(here, "libmujoco.so*")) + glob.glob(
        os.path.join(here, "libmujoco*.dylib")
    )
    for name in sorted(names):
        try:
            lib = ctypes.CDLL(name)
            return (
                ctypes.cast(lib.mj_step1, ctypes.c_void_p).value,
                ctypes.cast(lib.mj_step2, ctypes.c_void_p).value,
            )
        except (OSError, AttributeError):
            continue
    return None


if os.environ.get("HSMMGMR_DISABLE_LOOP", "") not in ("", "0"):
    _impedance, _REASON = None, "disabled by HSMMGMR_DISABLE_LOOP"
_STEPS = _mujoco_steps() if _impedance is not None else None
if _impedance is not None and _STEPS is None:
    _REASON = f"libmujoco's mj_step1/mj_step2 not found next to {mujoco.__file__}"


def available() -> bool:
    """Whether the compiled stretch runs (the extension loaded and MuJoCo's steps found)."""
    return _STEPS is not None


def status() -> str:
    """One line: which implementation of eq. (22) and of the 1 kHz stretch is active."""
    if available():
        return "hsmmgmr control loop: compiled (hsmmgmr.robots._impedance)"
    if _impedance is not None:
        return f"hsmmgmr control loop: compiled eq. (22), Python stretch ({_REASON})"
    return f"hsmmgmr control loop: numpy eq. (22), Python stretch ({_REASON})"


def gain_torque(G, err, h, tau_lo, tau_hi, buf, out=None) -> np.ndarray:
    """Eq. (22) as one product: ``tau = G err + h`` clipped to ``[tau_lo, tau_hi]``.

    ``G = [diag(k) | D]`` (n, 2n), ``err = [q_cmd - q, dq_cmd - dq]`` (2n,), ``h``, ``tau_lo``,
    ``tau_hi`` (n,): C-contiguous float64 (no checks: the 1 kHz path). ``buf`` (n,) is
    scratch; the result goes to ``out`` if given, else to a new array.
    """
    if _impedance is not None:
        if out is None:
            out = np.empty(len(h))
        _impedance.gain_torque(G, err, h, tau_lo, tau_hi, out)
        return out
    tau = G.dot(err, buf)
    tau += h
    np.minimum(tau, tau_hi, out=tau)
    if out is None:
        return np.maximum(tau, tau_lo)
    return np.maximum(tau, tau_lo, out=out)


def stretch(scene) -> Callable[..., None]:
    """The compiled 1 kHz stretch of ``scene`` (needs :func:`available`): a function
    ``hold(steps, q_cmd, dq_step, dq_cmd, G, tau_lo, tau_hi)``.

    Each of its ``steps`` physics steps: ``q_cmd += dq_step`` (in place), ``mj_step1``, eq. (22)
    with gains ``G`` (n, 2n) and MuJoCo's bias forces as the compensation torque into
    ``qfrc_applied[:n]``, ``mj_step2``; for the button (``scene.is_button``) its events
    ``scene.button_events`` are updated in place as
    :meth:`~hsmmgmr.robots.scenes.Scene.update_events` does. The MuJoCo views and addresses
    are read once here (each costs a binding call).
    """
    m, d = scene.model, scene.data
    step1, step2 = _STEPS
    fixed = (d.qpos, d.qvel, d.qfrc_bias, d.qfrc_applied, scene.button_events, scene.button_qadr,
             scene.task.trigger_depth if scene.is_button else 0.0)  # fmt: skip
    head = (m._address, d._address, step1, step2)
    dt = float(m.opt.timestep)
    run = _impedance.hold

    def hold(steps, q_cmd, dq_step, dq_cmd, G, tau_lo, tau_hi) -> None:
        run(*head, steps, q_cmd, dq_step, dq_cmd, G, tau_lo, tau_hi, *fixed, d.time, dt)

    return hold
