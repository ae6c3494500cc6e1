"""Demonstrations from real recordings: ROS bags and Lab Streaming Layer (XDF) sessions.

:func:`read_bag` (ROS 1 ``.bag``, ROS 2 MCAP or sqlite3, through ``rosbags``) and
:func:`read_xdf` (through ``pyxdf``) return :class:`hsmmgmr.data.Demonstration` objects in the
CSV schema of docs/data.md (:func:`write_demos` writes them; ``hsmmgmr import`` does both).
Their problems are :class:`RecordingError` (a ``ValueError``) naming the file, the topic or
stream and the time. ``rosbags`` and ``pyxdf`` are the optional ``import`` extra
(``pip install -e '.[import]'``): they are imported by the readers, not here, so
``import hsmmgmr.io`` works without them and the readers raise :class:`MissingExtraError`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from os import PathLike
from pathlib import Path

from hsmmgmr.data import Demonstration, write_demo
from hsmmgmr.io._align import DEFAULT_MAX_GAP, parse_segment_times
from hsmmgmr.io._common import EXTRA_HINT, MissingExtraError, RecordingError
from hsmmgmr.io.bag import bag_format, read_bag
from hsmmgmr.io.xdf import read_xdf

__all__ = [
    "DEFAULT_MAX_GAP",
    "EXTRA_HINT",
    "MissingExtraError",
    "RecordingError",
    "bag_format",
    "demo_file_names",
    "parse_segment",
    "parse_segment_times",
    "read_bag",
    "read_xdf",
    "source_kind",
    "write_demos",
]


_NUMBER = r"\s*[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\s*"
_WINDOWS = re.compile(f"{_NUMBER}:{_NUMBER}(?:,{_NUMBER}:{_NUMBER})*")


def source_kind(path: str | PathLike) -> str | None:
    """``"xdf"`` (``.xdf``, ``.xdfz``, ``.xdf.gz``), ``"bag"`` (:func:`bag_format`) or None."""
    name = str(path).lower()
    if name.endswith((".xdf", ".xdfz", ".xdf.gz")):
        return "xdf"
    return "bag" if bag_format(path) is not None else None


def parse_segment(text: str) -> str | list[tuple[float, float]]:
    """The value of ``--segment``: ``START:STOP,...`` windows (seconds from the start of the
    recording) as a list of pairs, anything else as a marker topic."""
    return parse_segment_times(text) if _WINDOWS.fullmatch(text) else text


def demo_file_names(source: str | PathLike, n: int, segmented: bool) -> list[str]:
    """``<stem>.csv`` for a recording read whole, ``<stem>_00.csv, <stem>_01.csv, ...`` for one
    cut into segments (the stem of a ROS 2 bag folder is its name)."""
    p = Path(source)
    stem = p.name if p.is_dir() else p.stem
    if not segmented and n == 1:
        return [f"{stem}.csv"]
    return [f"{stem}_{i:02d}.csv" for i in range(n)]


def write_demos(
    demos: Sequence[Demonstration], out_dir: str | PathLike, names: Sequence[str]
) -> list[Path]:
    """Write demonstrations as CSV files ``out_dir/name`` (the folder is created).

    Parameters
    ----------
    demos : sequence of Demonstration
    out_dir : str or path-like
    names : sequence of str
        File names, one per demonstration (:func:`demo_file_names`).

    Returns
    -------
    list of Path
        The files written.
    """
    if len(demos) != len(names):
        raise ValueError(f"{len(demos)} demonstrations but {len(names)} file names")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for d, name in zip(demos, names, strict=True):
        path = out / name
        write_demo(path, d)
        paths.append(path)
    return paths
