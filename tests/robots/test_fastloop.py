"""The compiled eq. (22) and 1 kHz stretch (csrc/impedance.cc) against numpy and the Python loop.

Three implementations meet here: numpy's eq. (22) with the Python loop (no extension), the
compiled eq. (22) with the Python loop, and the compiled stretch. The last two run the same
C function for eq. (22), so their rollouts must be the same bits; numpy's product sums in
another order, so it agrees to rounding (and the contact outcome is the same).
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from benchmarks.sim import contact_script
from hsmmgmr.robots import _fastloop
from hsmmgmr.robots.panda import Panda
from hsmmgmr.robots.perturbation import HoldPerturbation
from hsmmgmr.robots.rollout import rollout
from hsmmgmr.robots.scenes import BoxTask, ButtonTask, make_scene
from tests import _kernels

K = np.array([80, 80, 80, 60, 30, 20, 10.0])
FIELDS = ("q", "dq", "q_cmd", "tau", "contact_force", "ee_pos")


@pytest.fixture(scope="module")
def panda():
    return Panda()


@pytest.fixture
def compiled():
    """Skip under HSMMGMR_DISABLE_LOOP=1 (or HSMMGMR_NO_EXTENSION=1), else fail when the
    compiled loop is not active (tests/_kernels.py)."""
    _kernels.require("loop")


def _numpy_gain_torque(G, err, h, lo, hi):
    return np.maximum(np.minimum(G @ err + h, hi), lo)


def test_compiled_gain_torque_is_numpys_to_rounding(compiled):
    rng = np.random.default_rng(0)
    for n in (1, 3, 7, 12):
        for _ in range(20):
            G = rng.normal(size=(n, 2 * n)) * rng.uniform(1, 300)
            err = rng.normal(size=2 * n)
            h = rng.normal(size=n) * 10
            hi = rng.uniform(0.5, 20, n)
            out = np.empty(n)
            got = _fastloop.gain_torque(G, err, h, -hi, hi, np.empty(n), out)
            assert got is out
            ref = _numpy_gain_torque(G, err, h, -hi, hi)
            scale = np.abs(G) @ np.abs(err) + np.abs(h)
            assert np.all(np.abs(got - ref) <= 1e-14 * scale)
            assert np.all(np.abs(got) <= hi)  # the clip is exact


def test_compiled_gain_torque_rejects_wrong_buffers(compiled):
    G, err, h = np.zeros((7, 14)), np.zeros(14), np.zeros(7)
    with pytest.raises(ValueError, match="err"):
        _fastloop.gain_torque(G, np.zeros(13), h, h, h, None, np.empty(7))
    with pytest.raises(ValueError, match="G"):
        _fastloop.gain_torque(np.asfortranarray(np.zeros((7, 14))), err, h, h, h, None,
                              np.empty(7))  # fmt: skip
    with pytest.raises(ValueError, match="G"):
        _fastloop.gain_torque(G.astype(np.float32), err, h, h, h, None, np.empty(7))


def _run(task, pol, monkeypatch, mode, **kw):
    """A rollout with the compiled stretch ("stretch"), the Python loop with the compiled eq.
    (22) ("python") or the Python loop with numpy's eq. (22) ("numpy")."""
    with monkeypatch.context() as mp:
        if mode != "stretch":
            mp.setattr(_fastloop, "_STEPS", None)
        if mode == "numpy":
            mp.setattr(_fastloop, "_impedance", None)
        return rollout(task, pol, **kw)


@pytest.mark.parametrize("task", [ButtonTask(), BoxTask()], ids=["button", "box"])
def test_compiled_stretch_is_the_python_loop_bit_for_bit(panda, monkeypatch, compiled, task):
    pol = contact_script(panda, task, K, 2.0)
    a = _run(task, pol, monkeypatch, "stretch", duration=2.0)
    b = _run(task, pol, monkeypatch, "python", duration=2.0)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert a.events.keys() == b.events.keys()
    for key in a.events:
        np.testing.assert_array_equal(a.events[key], b.events[key], err_msg=key)
    if task == ButtonTask():
        # the stretch's running time (t += dt per step) is MuJoCo's d.time, to the bit
        assert a.events["triggered"] and a.events["trigger_time"] is not None
        assert a.events["max_depth"] > task.trigger_depth


@pytest.mark.parametrize("task", [ButtonTask(), BoxTask()], ids=["button", "box"])
def test_numpy_fallback_gives_the_same_rollout_to_rounding(panda, monkeypatch, task):
    pol = contact_script(panda, task, K, 2.0)
    a = _run(task, pol, monkeypatch, "stretch" if _fastloop.available() else "numpy",
             duration=2.0)  # fmt: skip
    b = _run(task, pol, monkeypatch, "numpy", duration=2.0)
    np.testing.assert_allclose(a.q, b.q, atol=1e-9)
    np.testing.assert_allclose(a.tau, b.tau, atol=1e-6)
    assert a.success == b.success
    if task == ButtonTask():
        assert a.events["triggered"] and b.events["triggered"]
        assert abs(a.events["trigger_time"] - b.events["trigger_time"]) <= 1e-3
        assert abs(a.events["max_depth"] - b.events["max_depth"]) < 1e-8


class _Push:
    """A perturbation without ``active``: the rollout must run every step in Python."""

    def __init__(self):
        self.calls = 0

    def reset(self):
        self.calls = 0

    def apply(self, scene, t):
        self.calls += 1
        return np.zeros(3)


def test_perturbed_rollouts_run_the_hold_in_python_and_agree(panda, monkeypatch):
    # The stretches while the hand holds run in Python (its force is added between the
    # steps), the others compiled; the compiled eq. (22) is the same function either way.
    task = ButtonTask()
    pol = contact_script(panda, task, K, 1.5)
    pert = HoldPerturbation(t_start=0.8, duration=0.3)
    a = _run(task, pol, monkeypatch, "stretch", duration=1.5, perturbation=pert)
    b = _run(task, pol, monkeypatch, "python", duration=1.5, perturbation=pert)
    for f in FIELDS + ("perturbation_force",):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert np.abs(a.perturbation_force).max() > 0
    push = _Push()
    rollout(task, pol, duration=0.1, perturbation=push)
    assert push.calls == 100


def test_stretch_rejects_a_wrong_command_buffer(compiled):
    task = ButtonTask()
    scene = make_scene(task)
    hold = _fastloop.stretch(scene)
    z, G, lim = np.zeros(7), np.zeros((7, 14)), np.full(7, 10.0)
    with pytest.raises(ValueError, match="dq_step"):
        hold(3, np.zeros(7), np.zeros(6), z, G, -lim, lim)
    with pytest.raises(ValueError, match="q_cmd"):
        hold(3, np.zeros(7)[::-1], z, z, G, -lim, lim)
    t0 = scene.data.time
    hold(3, np.zeros(7), z, z, G, -lim, lim)
    assert scene.data.time == pytest.approx(t0 + 3 * scene.dt)


def test_status_names_the_active_loop_and_the_switch():
    line = _fastloop.status()
    assert line.startswith("hsmmgmr control loop: ")
    code = "from hsmmgmr.robots import _fastloop as f; print(f.available(), f.status())"
    env = dict(os.environ, HSMMGMR_DISABLE_LOOP="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout  # fmt: skip
    assert out.startswith("False") and "numpy eq. (22)" in out and "HSMMGMR_DISABLE_LOOP" in out


def test_a_controller_that_overrides_apply_keeps_every_step(panda, compiled):
    # benchmarks.sim.PerTickDesign designs the damping in its own `apply` at every step: the
    # rollout must call it at every step, not run the compiled stretch past it.
    from benchmarks.sim import PerTickDesign

    task = ButtonTask()
    ctrl = PerTickDesign(panda)
    rollout(task, contact_script(panda, task, K, 0.2), duration=0.2, controller=ctrl)
    assert ctrl.n_designs >= 200
