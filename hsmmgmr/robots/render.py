"""Offscreen pictures of the scenes: a PNG of one state, an animated GIF (or MP4) of a rollout.

The OpenGL backend is chosen at the first render: ``MUJOCO_GL`` if set, else EGL (headless, works
with Mesa or NVIDIA drivers), then OSMesa (software; needs ``libosmesa6``), then GLFW (needs a
display). Each is probed in a fresh Python process (:func:`probe_backends`), so a failed one
changes nothing here and the next can still load; only the chosen backend is imported into this
process. :func:`gl_backend` reports which one works, or raises :class:`RenderUnavailable`
naming what failed, so callers and tests can skip cleanly.

The robot is drawn with the URDF's coloured ``.dae`` visuals, converted once to STL and cached
(:func:`hsmmgmr.robots.urdf.visual_meshes`), falling back to the collision meshes if the
conversion fails; the probe is red.
"""

from __future__ import annotations

import functools
import importlib
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import mujoco
import numpy as np

from hsmmgmr.robots.scenes import Scene, make_scene

__all__ = [
    "CAMERAS",
    "OffscreenRenderer",
    "RenderUnavailable",
    "gl_backend",
    "probe_backends",
    "render_rollout",
    "render_scene_png",
]

#: Named free-camera views: (lookat xyz m, distance m, azimuth deg, elevation deg).
CAMERAS: dict[str, tuple[tuple[float, float, float], float, float, float]] = {
    "front": ((0.40, 0.0, 0.20), 1.55, 150.0, -22.0),
    "side": ((0.45, -0.05, 0.15), 1.35, 90.0, -15.0),
    "top": ((0.45, -0.05, 0.05), 1.30, 180.0, -75.0),
    "close": ((0.50, -0.05, 0.06), 0.60, 135.0, -25.0),
}


class RenderUnavailable(RuntimeError):
    """No OpenGL backend could be loaded (message lists what was tried and why it failed)."""


#: Run in a fresh interpreter per backend: create and free a 16 x 16 context; on failure print
#: the exception (the context's own ``__del__`` noise goes to the discarded stderr).
_PROBE = """
import importlib, sys
try:
    mod = importlib.import_module("mujoco." + sys.argv[1])
    ctx = mod.GLContext(16, 16)
    ctx.make_current()
    ctx.free()
except Exception as err:
    print(f"{type(err).__name__}: {err}")
    sys.exit(1)
"""
#: Seconds a backend probe may take (importing mujoco and creating a context: ~0.5 s).
PROBE_TIMEOUT = 60.0


def _backend_env(name: str, env: dict[str, str]) -> dict[str, str]:
    """``env`` with what backend ``name`` needs before OpenGL is first imported."""
    out = dict(env)
    out["MUJOCO_GL"] = name
    if name in ("egl", "osmesa"):
        out["PYOPENGL_PLATFORM"] = name
    return out


def probe_backends(
    order: tuple[str, ...] = ("egl", "osmesa", "glfw"), env: dict[str, str] | None = None
) -> tuple[str | None, str]:
    """The first backend of ``order`` that creates an OpenGL context, and why the others failed.

    Each backend is tried in its own fresh Python process (with ``MUJOCO_GL`` and, for EGL and
    OSMesa, ``PYOPENGL_PLATFORM`` set for it there), so a failed attempt leaves nothing behind
    in this process: no environment variable, no half-imported OpenGL platform, no traceback.

    Parameters
    ----------
    order : tuple of str
        Backends to try, e.g. ``("egl", "osmesa", "glfw")``.
    env : dict, optional
        Environment of the probe processes (default ``os.environ``).

    Returns
    -------
    name : str or None
        The first backend that worked, None if none did.
    why : str
        ``"name: Error: message"`` of each failed attempt, ``"; "``-joined ("" if the first
        one worked).
    """
    base = dict(os.environ if env is None else env)
    errors = []
    for name in order:
        try:
            r = subprocess.run(
                [sys.executable, "-c", _PROBE, name],
                env=_backend_env(name, base),
                capture_output=True,
                text=True,
                timeout=PROBE_TIMEOUT,
            )
        except subprocess.TimeoutExpired:
            errors.append(f"{name}: no context within {PROBE_TIMEOUT:g} s")
            continue
        if r.returncode == 0:
            return name, "; ".join(errors)
        reason = r.stdout.strip().splitlines()[-1:] or [f"exit status {r.returncode}"]
        errors.append(f"{name}: {reason[0]}")
    return None, "; ".join(errors)


@functools.lru_cache(maxsize=1)
def _probe_backend() -> tuple[str | None, str]:
    env = os.environ.get("MUJOCO_GL")
    return probe_backends((env.lower(),) if env else ("egl", "osmesa", "glfw"))


def _load_backend(name: str):
    """Import MuJoCo's GL module of ``name`` in this process (the probed backend only)."""
    if name in ("egl", "osmesa") and "OpenGL" not in sys.modules:
        # PyOpenGL reads its platform once, at its first import.
        os.environ["PYOPENGL_PLATFORM"] = name
    return importlib.import_module(f"mujoco.{name}")


def gl_backend() -> str:
    """Name of the OpenGL backend that works here ("egl", "osmesa" or "glfw").

    Raises
    ------
    RenderUnavailable
        If none loads; the message says what each attempt reported (e.g. install ``libegl1``
        or ``libosmesa6``, or set ``MUJOCO_GL``).
    """
    name, why = _probe_backend()
    if name is None:
        raise RenderUnavailable(
            f"no OpenGL backend for MuJoCo offscreen rendering ({why}); install libegl1 (EGL) "
            "or libosmesa6 (OSMesa), or set MUJOCO_GL"
        )
    return name


class OffscreenRenderer:
    """Minimal offscreen renderer on MuJoCo's low-level API (independent of ``MUJOCO_GL``
    having been set before ``import mujoco``).

    Parameters
    ----------
    model : mujoco.MjModel
    width, height : int
        Image size in pixels (at most the model's offscreen buffer, 1280 x 960 for the scenes).
    """

    def __init__(self, model: mujoco.MjModel, width: int = 640, height: int = 480) -> None:
        name = gl_backend()
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(
                f"image {width}x{height} exceeds the model's offscreen buffer "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}"
            )
        self._ctx = _load_backend(name).GLContext(width, height)
        self._ctx.make_current()
        self.model = model
        self.width, self.height = int(width), int(height)
        self._mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self._scene = mujoco.MjvScene(model, maxgeom=5000)
        self._opt = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.zeros((self.height, self.width, 3), dtype=np.uint8)

    def render(self, data: mujoco.MjData, camera="front") -> np.ndarray:
        """RGB image (height, width, 3) uint8 of ``data`` seen from ``camera`` (a name in
        :data:`CAMERAS` or a tuple (lookat, distance, azimuth, elevation))."""
        lookat, dist, az, el = CAMERAS[camera] if isinstance(camera, str) else camera
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._cam.lookat[:] = lookat
        self._cam.distance = dist
        self._cam.azimuth = az
        self._cam.elevation = el
        self._ctx.make_current()
        mujoco.mjv_updateScene(
            self.model, data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        mujoco.mjr_render(self._rect, self._scene, self._mjr)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._mjr)
        return np.flipud(self._rgb).copy()

    def close(self) -> None:
        """Release the GL context."""
        if self._ctx is not None:
            self._mjr.free()
            self._ctx.free()
            self._ctx = None

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _picture_scene(task) -> Scene:
    """Scene with the coloured URDF visuals, or the collision meshes if conversion fails."""
    try:
        return make_scene(task, visual="mesh")
    except RuntimeError as err:
        warnings.warn(f"drawing collision meshes: {err}", RuntimeWarning, stacklevel=3)
        return make_scene(task)


def _scene_of(task_or_scene) -> Scene:
    return task_or_scene if isinstance(task_or_scene, Scene) else _picture_scene(task_or_scene)


def render_scene_png(
    task_or_scene, path, q=None, camera="front", width: int = 640, height: int = 480
) -> Path:
    """Render one state of a scene to a PNG file.

    Parameters
    ----------
    task_or_scene : ButtonTask, BoxTask or Scene
        A scene is rendered in its current state (after setting ``q`` if given); a task is
        rendered at its start (``q`` or ``task.q_start``).
    path : str or Path
        Output ``.png``.
    q : array_like, shape (7,), optional
        Arm configuration, rad.
    camera : str or tuple
        See :meth:`OffscreenRenderer.render`.
    width, height : int
        Pixels.

    Returns
    -------
    Path
    """
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"path must end in .png, got {path}")
    scene = _scene_of(task_or_scene)
    if not isinstance(task_or_scene, Scene):
        scene.reset(q)
    elif q is not None:
        qq = np.asarray(q, dtype=np.float64)
        if qq.shape != (7,) or not np.all(np.isfinite(qq)):
            raise ValueError(f"q must be 7 finite numbers, got {q}")
        scene.data.qpos[:7] = qq
        mujoco.mj_forward(scene.model, scene.data)
    with OffscreenRenderer(scene.model, width, height) as r:
        img = r.render(scene.data, camera)
    Image.fromarray(img).save(path)
    return path


def render_rollout(
    task,
    log,
    path,
    fps: float = 25.0,
    camera="front",
    width: int = 480,
    height: int = 360,
    speed: float = 1.0,
) -> Path:
    """Animate a :class:`~hsmmgmr.robots.rollout.RolloutLog` (kinematic replay) to GIF or MP4.

    Parameters
    ----------
    task : ButtonTask or BoxTask
        The task the log was recorded on.
    log : RolloutLog
        Logged arm configurations and object poses.
    path : str or Path
        ``.gif`` (Pillow) or ``.mp4`` (needs ffmpeg on PATH, via matplotlib).
    fps : float
        Frames per second of the output.
    camera : str or tuple
        See :meth:`OffscreenRenderer.render`.
    width, height : int
        Pixels.
    speed : float
        Playback speed relative to real time.

    Returns
    -------
    Path
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"path must end in .gif or .mp4, got {path}")
    if len(log.time) == 0:
        raise ValueError("log has no samples")
    if not (fps > 0 and speed > 0):
        raise ValueError(f"fps and speed must be > 0, got {fps}, {speed}")
    scene = _picture_scene(task)
    frame_times = np.arange(log.time[0], log.time[-1] + 1e-9, speed / fps)
    idx = np.searchsorted(log.time, frame_times).clip(0, len(log.time) - 1)
    frames = []
    with OffscreenRenderer(scene.model, width, height) as r:
        for j in idx:
            scene.data.qpos[:7] = log.q[j]
            quat = log.object_quat[j] if hasattr(log, "object_quat") else None
            scene.set_object_state(log.object_pos[j], quat)
            frames.append(r.render(scene.data, camera))
    if suffix == ".gif":
        from PIL import Image

        imgs = [Image.fromarray(f) for f in frames]
        imgs[0].save(
            path,
            save_all=True,
            append_images=imgs[1:],
            duration=int(round(1000 / fps)),
            loop=0,
            optimize=True,
        )
    else:
        if shutil.which("ffmpeg") is None:
            raise RenderUnavailable("writing .mp4 needs ffmpeg on PATH; use .gif instead")
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.animation as animation
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(width / 100, height / 100), dpi=100)
        ax = fig.add_axes([0, 0, 1, 1])
        ax.axis("off")
        im = ax.imshow(frames[0])
        anim = animation.FuncAnimation(
            fig, lambda i: (im.set_data(frames[i]), [im])[1], frames=len(frames)
        )
        anim.save(path, writer=animation.FFMpegWriter(fps=fps))
        plt.close(fig)
    return path
