"""The Panda URDF of example-robot-data and its assets: the installed file, the text both
Pinocchio and MuJoCo read (see :mod:`hsmmgmr.robots.panda` for the rewriting), the joint limits
parsed from it, and the ``.dae`` visual meshes converted to STL for rendering.
"""

from __future__ import annotations

import functools
import json
import os
import re
import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import example_robot_data
import numpy as np

__all__ = [
    "ARM_JOINTS",
    "cache_root",
    "panda_urdf_path",
    "panda_urdf_xml",
    "urdf_limits",
    "urdf_visuals",
    "visual_meshes",
]

ARM_JOINTS: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))

_PACKAGE_PREFIX = "package://example-robot-data/robots/"


@functools.lru_cache(maxsize=1)
def _robots_dir() -> Path:
    base = Path(example_robot_data.getModelPath("panda_description/urdf/panda.urdf"))
    return base.resolve()


def panda_urdf_path() -> Path:
    """Path of the installed, unmodified Panda URDF of example-robot-data.

    Returns
    -------
    pathlib.Path
        ``.../share/example-robot-data/robots/panda_description/urdf/panda.urdf``.
    """
    path = _robots_dir() / "panda_description" / "urdf" / "panda.urdf"
    if not path.is_file():
        raise FileNotFoundError(
            f"Panda URDF not found at {path}; install the 'example-robot-data' package"
        )
    return path


@functools.lru_cache(maxsize=1)
def panda_urdf_xml() -> str:
    """The Panda URDF text as both Pinocchio and MuJoCo read it (see the module docstring).

    Returns
    -------
    str
        URDF with absolute mesh paths, locked fingers and ``.stl`` meshes only.
    """
    text = panda_urdf_path().read_text()
    text = text.replace(_PACKAGE_PREFIX, str(_robots_dir()) + "/")
    text = re.sub(r"meshes/visual/(\w+)\.dae", r"meshes/collision/\1.stl", text)
    # Lock the gripper: fingers closed (prismatic position 0) and rigidly attached to the hand.
    text = text.replace('type="prismatic"', 'type="fixed"')
    return text


def cache_root() -> Path:
    """Directory of converted assets: ``$HSMMGMR_CACHE`` or ``~/.cache/hsmmgmr``."""
    env = os.environ.get("HSMMGMR_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "hsmmgmr"


def urdf_visuals() -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """(link, dae stem, xyz, rpy) of every ``.dae`` visual in the original URDF."""
    root = ET.fromstring(panda_urdf_path().read_text())
    out = []
    for link in root.iter("link"):
        for vis in link.findall("visual"):
            mesh = vis.find("geometry/mesh")
            if mesh is None or not mesh.get("filename", "").endswith(".dae"):
                continue
            origin = vis.find("origin")
            xyz = (
                np.fromstring(origin.get("xyz", "0 0 0"), sep=" ")
                if origin is not None
                else np.zeros(3)
            )
            rpy = (
                np.fromstring(origin.get("rpy", "0 0 0"), sep=" ")
                if origin is not None
                else np.zeros(3)
            )
            out.append((link.get("name"), Path(mesh.get("filename")).stem, xyz, rpy))
    return out


@functools.lru_cache(maxsize=1)
def visual_meshes() -> dict[str, list[tuple[str, tuple[float, float, float, float]]]]:
    """The URDF's ``.dae`` visual meshes converted to STL (one file per colour), cached on disk.

    Conversion (trimesh + pycollada) happens once per machine into ``$HSMMGMR_CACHE`` or
    ``~/.cache/hsmmgmr`` (about 1 s); later calls read the index. Written atomically, so
    concurrent processes are safe.

    Returns
    -------
    dict
        dae stem (e.g. ``"link3"``) -> list of (STL path, rgba in 0..1).

    Raises
    ------
    RuntimeError
        If trimesh/pycollada cannot read the files (callers fall back to collision meshes).
    """
    src = _robots_dir() / "panda_description" / "meshes" / "visual"
    final = cache_root() / "panda_visual_v1"
    index = final / "index.json"
    if index.is_file():
        return {
            k: [(str(final / p), tuple(c)) for p, c in v]
            for k, v in json.loads(index.read_text()).items()
        }
    try:
        import trimesh
    except ImportError as err:  # pragma: no cover - trimesh is a dependency
        raise RuntimeError("converting the Panda .dae visuals needs trimesh and pycollada") from err
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="panda_visual_", dir=final.parent))
    table: dict[str, list[tuple[str, list[float]]]] = {}
    try:
        for dae in sorted(src.glob("*.dae")):
            scene = trimesh.load(dae, force="scene")
            groups: dict[tuple, list] = {}
            for mesh in scene.dump():
                mat = getattr(mesh.visual, "material", None)
                color = getattr(mat, "main_color", None)
                rgba = tuple(
                    np.asarray(color if color is not None else [200, 200, 200, 255]) / 255.0
                )
                groups.setdefault(rgba, []).append(mesh)
            entries = []
            for i, (rgba, meshes) in enumerate(groups.items()):
                name = f"{dae.stem}_{i}.stl"
                trimesh.util.concatenate(meshes).export(tmp / name)
                entries.append((name, [float(c) for c in rgba]))
            table[dae.stem] = entries
        (tmp / "index.json").write_text(json.dumps(table))
        try:
            os.replace(tmp, final)
        except OSError:  # another process won the race; use its files
            shutil.rmtree(tmp, ignore_errors=True)
    except Exception as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise RuntimeError(f"could not convert the Panda visual meshes in {src}: {err}") from err
    return {
        k: [(str(final / p), tuple(c)) for p, c in v]
        for k, v in json.loads(index.read_text()).items()
    }


def urdf_limits() -> dict[str, np.ndarray]:
    """Joint position, velocity and effort limits parsed from the URDF text (independent of
    Pinocchio, so tests can compare both)."""
    root = ET.fromstring(panda_urdf_xml())
    out: dict[str, list[float]] = {"lower": [], "upper": [], "velocity": [], "effort": []}
    joints = {j.get("name"): j for j in root.iter("joint")}
    for name in ARM_JOINTS:
        lim = joints[name].find("limit")
        for key in out:
            out[key].append(float(lim.get(key)))
    return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}
