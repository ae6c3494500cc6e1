"""Offscreen rendering (skipped, with the reason, where no OpenGL backend loads)."""

import numpy as np
import pytest

from hsmmgmr.robots.panda import Panda
from hsmmgmr.robots.render import (
    OffscreenRenderer,
    RenderUnavailable,
    gl_backend,
    render_rollout,
    render_scene_png,
)
from hsmmgmr.robots.rollout import constant_policy, rollout
from hsmmgmr.robots.scenes import BoxTask, ButtonTask, make_scene


@pytest.fixture(scope="module")
def backend():
    try:
        return gl_backend()
    except RenderUnavailable as err:
        pytest.skip(f"no OpenGL backend: {err}")


def test_png_of_both_scenes(backend, tmp_path):
    from PIL import Image

    for task in (ButtonTask(), BoxTask()):
        path = render_scene_png(task, tmp_path / "s.png", width=160, height=120)
        img = np.asarray(Image.open(path))
        assert img.shape == (120, 160, 3)
        assert img.std() > 5  # not a blank frame


def test_the_picture_changes_with_the_configuration(backend):
    scene = make_scene(BoxTask())
    with OffscreenRenderer(scene.model, 96, 72) as r:
        a = r.render(scene.data, "front").astype(float)
        scene.data.qpos[:7] = Panda().q_ready
        scene.set_object_state(scene.object_pos())
        b = r.render(scene.data, "front").astype(float)
        c = r.render(scene.data, "front").astype(float)
    assert np.abs(a - b).mean() > 1.0
    np.testing.assert_array_equal(b, c)  # deterministic


def test_gif_of_a_rollout(backend, tmp_path):
    from PIL import Image

    task = ButtonTask(duration=0.4)
    log = rollout(task, constant_policy(Panda().q_ready, np.full(7, 50.0)))
    path = render_rollout(task, log, tmp_path / "r.gif", fps=10, width=96, height=72)
    with Image.open(path) as im:
        assert im.n_frames == 4


def test_bad_paths_raise(tmp_path):
    with pytest.raises(ValueError, match=".png"):
        render_scene_png(ButtonTask(), tmp_path / "x.jpg")


def test_missing_backend_raises_a_clear_error(monkeypatch):
    # Runs everywhere: a failing probe must surface as RenderUnavailable naming the fix.
    from hsmmgmr.robots import render

    monkeypatch.setattr(render, "_probe_backend", lambda: (None, "egl: OSError: no libEGL"))
    with pytest.raises(RenderUnavailable, match="libosmesa6"):
        gl_backend()
    with pytest.raises(RenderUnavailable, match="no libEGL"):
        render_scene_png(ButtonTask(), "unused.png")


def test_backend_fallback_is_probed_for_real_and_leaves_this_process_alone(capfd):
    # No stub: each backend is tried in its own interpreter. An unknown backend fails there
    # (MuJoCo refuses the MUJOCO_GL value), and the probe must fall through to the same answer
    # as without it; the environment of this process is unchanged and no traceback reaches its
    # stderr.
    import os

    from hsmmgmr.robots.render import probe_backends

    env_before = dict(os.environ)
    name, why = probe_backends(("nosuch", "egl", "osmesa", "glfw"))
    assert why.startswith("nosuch: ")
    assert name == probe_backends(("egl", "osmesa", "glfw"))[0]
    assert dict(os.environ) == env_before
    assert "Traceback" not in capfd.readouterr().err


def test_osmesa_is_tried_with_its_own_platform_after_egl_fails(capfd):
    # EGL made to fail for real in its probe (a device index that does not exist; where EGL is
    # missing it fails anyway). OSMesa must then be tried with PYOPENGL_PLATFORM=osmesa, not
    # the 'egl' the EGL attempt needed: it either works or fails for a reason of its own.
    import os

    from hsmmgmr.robots.render import probe_backends

    env = dict(os.environ, MUJOCO_EGL_DEVICE_ID="999")
    name, why = probe_backends(("egl", "osmesa"), env=env)
    assert why.startswith("egl: ")
    assert "set to 'egl'" not in why
    assert name == "osmesa" or "osmesa: " in why
    assert "Traceback" not in capfd.readouterr().err
