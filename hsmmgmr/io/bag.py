"""Demonstrations from ROS bags (ROS 1 ``.bag``; ROS 2 bags: MCAP or sqlite3), through
``rosbags`` (pure Python: no ROS installation).

Topics read:

* ``joints``: ``sensor_msgs/JointState`` (``position`` in rad; ``velocity`` becomes the
  ``dq`` columns when every message has it). ``joint_names`` picks and orders the joints;
  messages on the same topic that carry none of the chosen joints (another joint group, e.g. a
  gripper) are skipped;
* ``wrench`` (optional): ``geometry_msgs/WrenchStamped``, its ``force`` becomes ``fx, fy, fz``
  (N) as recorded, in the message's ``frame_id`` (kept in the metadata as ``force_frame``);
* ``emg`` (optional): a numeric array message, one sample of every channel per message:
  ``std_msgs/Float64MultiArray`` (or Float32/Int16/... MultiArray) or any message with a
  numeric ``data`` array, optionally a ``header`` and a string array of channel names
  (``name``, ``names``, ``channel_names``, ``channels`` or ``labels``). Channel names come
  from ``emg_channels``, else from that field, else from a MultiArray layout whose single
  dimension's label lists them comma-separated (``"biceps,triceps"``);
* ``segment`` (optional): a ``std_msgs/Bool`` topic (True starts a demonstration, False stops
  it) or ``std_msgs/Empty`` (each message is a cut between two demonstrations).

Time: every message is placed at its ``header.stamp`` (``stamps="header"``; messages without a
header, the markers and MultiArrays, at the bag's receive time) or at the bag's receive time
(``stamps="log"``); the sEMG stamps are shifted by ``emg_offset`` seconds onto the joints'
clock. Times in messages and segment times are seconds from the start of the bag (its first
message), as ``rosbag info``, rqt_bag and Foxglove show them.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from os import PathLike
from pathlib import Path

import numpy as np

from hsmmgmr.data import Demonstration
from hsmmgmr.io._align import DEFAULT_MAX_GAP, Events, Stream, assemble
from hsmmgmr.io._common import (
    RecordingError,
    check_channel_names,
    joint_spec,
    parse_channel_spec,
    require,
    select_names,
)

__all__ = ["read_bag", "bag_format"]

JOINT_TYPES = ("sensor_msgs/msg/JointState",)
WRENCH_TYPES = ("geometry_msgs/msg/WrenchStamped",)
MARKER_TYPES = ("std_msgs/msg/Bool", "std_msgs/msg/Empty")
_NAME_FIELDS = ("name", "names", "channel_names", "channels", "labels")
_MULTIARRAY = re.compile(r"^std_msgs/msg/\w+MultiArray$")


def bag_format(path: str | PathLike) -> str | None:
    """``"ROS 1 bag"``, ``"ROS 2 bag (mcap)"``, ``"ROS 2 bag (sqlite3)"`` or None (not a bag):
    a ``.bag`` file, a ROS 2 bag folder (with ``metadata.yaml``), or its ``.mcap``/``.db3``."""
    p = Path(path)
    if p.is_dir():
        meta = p / "metadata.yaml"
        if not meta.is_file():
            return None
        text = meta.read_text(encoding="utf-8", errors="replace")
        m = re.search(r"storage_identifier:\s*(\S+)", text)
        return f"ROS 2 bag ({m.group(1) if m else 'unknown storage'})"
    return {".bag": "ROS 1 bag", ".mcap": "ROS 2 bag (mcap)", ".db3": "ROS 2 bag (sqlite3)"}.get(
        p.suffix.lower()
    )


def _ns_text(ns: int) -> str:
    sign, ns = ("-", -ns) if ns < 0 else ("", ns)
    return f"{sign}{ns // 10**9}.{ns % 10**9:09d}"


def read_bag(
    path: str | PathLike,
    joints: str,
    *,
    joint_names: str | Sequence[str] | None = None,
    urdf: str | PathLike | None = None,
    wrench: str | None = None,
    emg: str | None = None,
    emg_channels: str | Sequence[str] | None = None,
    emg_offset: float = 0.0,
    segment: str | Sequence[tuple[float, float]] | None = None,
    stamps: str = "header",
    max_gap: float = DEFAULT_MAX_GAP,
) -> list[Demonstration]:
    """Read the demonstrations of one ROS bag (see the module docstring for the topics).

    Parameters
    ----------
    path : str or path-like
        A ROS 1 ``.bag`` file, or a ROS 2 bag: its folder or its ``.mcap`` / ``.db3`` file.
    joints : str
        ``sensor_msgs/JointState`` topic, e.g. ``"/joint_states"``.
    joint_names : str or sequence of str, optional
        Joints to read, in the order of the ``q1..qn`` columns (``"a,b"``; ``"src=name"``
        renames). Default: the URDF's joints with ``urdf``, else those of the first message.
    urdf : str or path-like, optional
        The robot's URDF: the joints must be joints of it.
    wrench : str, optional
        ``geometry_msgs/WrenchStamped`` topic: force columns, resampled onto the joint stamps.
    emg : str, optional
        Raw sEMG topic (a numeric array message), kept at its own rate in ``emg_*`` columns.
    emg_channels : str or sequence of str, optional
        sEMG channels to keep (by the message's names, ``"src=name"`` renames), or their names
        when the message has none.
    emg_offset : float
        Seconds added to the sEMG stamps to put them on the joints' clock.
    segment : str or sequence of (start, stop), optional
        A ``std_msgs/Bool`` or ``std_msgs/Empty`` marker topic, or windows in seconds from the
        bag's start. Default: the whole bag is one demonstration.
    stamps : {"header", "log"}
        Place messages at their ``header.stamp`` or at the bag's receive time.
    max_gap : float
        Longest interval inside a demonstration, in median intervals of its stream.

    Returns
    -------
    list of Demonstration
        One per segment, time from 0 at its first joint sample; ``metadata`` records the
        source, topics, joint names, rates and ``source_time0`` (the bag stamp of time 0).

    Raises
    ------
    RecordingError
        A missing topic or one of the wrong type, joint names not in the messages (or the
        URDF), stamps out of order or repeated, a gap, an empty segment, an unreadable bag:
        one line naming the file, topic and time (a ``ValueError``).
    MissingExtraError
        ``rosbags`` is not installed (``pip install -e '.[import]'``).
    FileNotFoundError
        No such file or folder.
    """
    highlevel = require("rosbags.highlevel", "reading ROS bags")
    typesys = require("rosbags.typesys", "reading ROS bags")
    file, p = str(path), Path(path)
    if not p.exists():
        raise FileNotFoundError(f"no such file: {file}")
    fmt = bag_format(p)
    if fmt is None:
        raise RecordingError(
            file, None, None, "not a ROS bag (a .bag file, or a ROS 2 bag folder, .mcap or .db3)"
        )
    if stamps not in ("header", "log"):
        raise ValueError(f"stamps must be 'header' or 'log', got {stamps!r}")
    wanted_emg = parse_channel_spec(emg_channels)
    store = typesys.Stores.ROS1_NOETIC if fmt == "ROS 1 bag" else typesys.Stores.ROS2_HUMBLE
    try:
        with highlevel.AnyReader([p], default_typestore=typesys.get_typestore(store)) as reader:
            raw = _read_topics(file, reader, joints, wrench, emg, segment)
            start = int(reader.start_time)
    except highlevel.AnyReaderError as exc:
        raise RecordingError(file, None, None, f"rosbags cannot read it ({exc})") from None
    offset_ns = int(round(float(emg_offset) * 1e9))

    def when(rec, shift_ns: int = 0) -> np.ndarray:
        """Seconds from the bag's start of each message (header stamp or receive time)."""
        ns = [(h if h is not None and stamps == "header" else lg) + shift_ns for lg, h, _ in rec]
        return (np.asarray(ns, dtype=np.int64) - start).astype(np.float64) * 1e-9

    meta = {
        "source": file,
        "source_format": fmt,
        "clock": "header stamps" if stamps == "header" else "bag receive times",
        "joints_topic": joints,
    }
    jrec = raw[joints]
    tj = when(jrec)
    # checked against the URDF here, at the first message, so that the error has a time
    wanted_joints = joint_spec(
        joint_names, urdf, lambda m: RecordingError(file, f"topic {joints!r}", float(tj[0]), m)
    )
    jstream = _joint_stream(file, joints, jrec, tj, wanted_joints, meta)
    force = None
    if wrench is not None:
        frec = raw[wrench]
        vals = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for *_, m in frec])
        force = Stream(f"topic {wrench!r}", when(frec), vals.reshape(-1, 3), ["fx", "fy", "fz"])
        meta["wrench_topic"] = wrench
        if frec:
            meta["force_frame"] = str(frec[0][2].header.frame_id) or "(empty frame_id)"
    emg_stream = None
    if emg is not None:
        erec = raw[emg]
        emg_stream = _emg_stream(file, emg, erec, when(erec, offset_ns), wanted_emg)
        meta["emg_topic"] = emg
        meta["emg_offset_s"] = repr(float(emg_offset))
    events = times = None
    if isinstance(segment, str):
        mrec = raw[segment]
        kinds = [
            ("start" if bool(m.data) else "stop") if hasattr(m, "data") else "cut" for *_, m in mrec
        ]
        # Bool and Empty have no header: the receive time
        events = Events(f"topic {segment!r}", when([(lg, None, m) for lg, _, m in mrec]), kinds)
        meta["marker_topic"] = segment
    elif segment is not None:
        times = [(float(a), float(b)) for a, b in segment]
    return assemble(
        file,
        jstream,
        force=force,
        emg=emg_stream,
        events=events,
        times=times,
        max_gap=max_gap,
        metadata=meta,
        absolute=lambda t0: _ns_text(start + int(round(t0 * 1e9))),
    )


def _read_topics(file, reader, joints, wrench, emg, segment) -> dict[str, list]:
    """Check the topics and read their messages: ``{topic: [(log ns, header ns | None, msg)]}``."""
    topics = reader.topics
    want: dict[str, tuple[tuple[str, ...] | None, str]] = {joints: (JOINT_TYPES, "--joints")}
    if wrench is not None:
        want[wrench] = (WRENCH_TYPES, "--wrench")
    if emg is not None:
        want[emg] = (None, "--emg")
    if isinstance(segment, str):
        want[segment] = (MARKER_TYPES, "--segment")
    start = int(reader.start_time)
    for name, (types, option) in want.items():
        info = topics.get(name)
        if info is None:
            have = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(topics.items())) or "none"
            span = (int(reader.end_time) - start) * 1e-9
            raise RecordingError(
                file,
                f"topic {name!r}",
                None,
                f"not in the bag (0-{span:.3f} s), given as {option}; its topics: {have}",
            )
        if types is not None and info.msgtype not in types:
            first = next(iter(reader.messages(connections=info.connections)), None)
            t = None if first is None else (int(first[1]) - start) * 1e-9
            raise RecordingError(
                file,
                f"topic {name!r}",
                t,
                f"has type {info.msgtype}; {option} needs {' or '.join(types)}",
            )
        if info.msgcount == 0:
            raise RecordingError(file, f"topic {name!r}", None, f"has no messages ({option})")
    conns = [c for name in want for c in topics[name].connections]
    out: dict[str, list] = {name: [] for name in want}
    for conn, log_ns, data in reader.messages(connections=conns):
        msg = reader.deserialize(data, conn.msgtype)
        header = getattr(msg, "header", None)
        stamp = getattr(header, "stamp", None)
        hns = None if stamp is None else int(stamp.sec) * 10**9 + int(stamp.nanosec)
        out[conn.topic].append((int(log_ns), hns, msg))
    return out


def _joint_stream(file, topic, rec, t, wanted, meta) -> Stream:
    label = f"topic {topic!r}"
    cache: dict[tuple[str, ...], list[int] | None] = {}
    rows, vel, keep = [], [], []
    for i, (_, _, m) in enumerate(rec):
        names = tuple(str(n) for n in m.name)
        err = lambda msg, i=i: RecordingError(file, label, float(t[i]), msg)
        pos = np.asarray(m.position, dtype=np.float64)
        if pos.size != len(names) and names:
            raise err(f"JointState has {len(names)} names but {pos.size} positions")
        if wanted is None:  # the joints of the first message, in its order
            if not names:
                raise err("JointState names no joints; name them with --joint-names a,b,...")
            wanted = [(n, n) for n in names]
        if names not in cache:
            if names and not {src for src, _ in wanted} & set(names):
                cache[names] = None  # another joint group published on the same topic
            else:
                cache[names] = select_names(
                    names or None, wanted, pos.size, what="joint", option="--joint-names", err=err
                )[0]
        idx = cache[names]
        if idx is None:
            continue
        keep.append(i)
        rows.append(pos[idx])
        v = np.asarray(m.velocity, dtype=np.float64)
        vel.append(v[idx] if v.size == pos.size else None)
    chosen = [dst for _, dst in wanted or []]
    if not rows:
        raise RecordingError(
            file, label, None, f"no message carries the joints {', '.join(chosen)}"
        )
    meta["joint_names"] = ",".join(chosen)
    if len(keep) < len(rec):
        meta["joints_skipped_messages"] = str(len(rec) - len(keep))
    dq = np.array(vel) if all(v is not None for v in vel) else None
    return Stream(label, t[keep], np.array(rows), chosen, dq)


def _emg_stream(file, topic, rec, t, wanted) -> Stream:
    label = f"topic {topic!r}"
    rows, names, idx, n = [], [], [], 0
    for i, (_, _, m) in enumerate(rec):
        err = lambda msg, i=i: RecordingError(file, label, float(t[i]), msg)
        data = getattr(m, "data", None)
        arr = None if isinstance(data, (str, bytes)) or data is None else np.asarray(data)
        if arr is None or arr.ndim != 1 or not np.issubdtype(arr.dtype, np.number):
            raise err(
                f"has type {m.__msgtype__}, which has no numeric 'data' array; --emg needs a "
                "numeric array message (e.g. std_msgs/msg/Float64MultiArray)"
            )
        if i == 0:
            dims = list(getattr(getattr(m, "layout", None), "dim", []) or [])
            if len(dims) > 1:
                raise err(
                    f"a {len(dims)}-D MultiArray (several samples per message); the importer "
                    "reads one sample of every channel per message"
                )
            n = arr.size
            idx, names = select_names(
                _message_channel_names(m, n),
                wanted,
                n,
                what="sEMG channel",
                option="--emg-channels",
                err=err,
            )
            check_channel_names(names, err)
        if arr.size != n:
            raise err(f"holds {arr.size} values, the first message {n}; one sample per message")
        rows.append(arr[idx].astype(np.float64))
    return Stream(label, t, np.array(rows).reshape(len(rows), -1), names)


def _message_channel_names(m, n: int) -> list[str] | None:
    for f in _NAME_FIELDS:
        v = getattr(m, f, None)
        if isinstance(v, (list, tuple)) and v and all(isinstance(x, str) for x in v):
            return list(v)
    layout = getattr(m, "layout", None)
    dims = list(getattr(layout, "dim", []) or [])
    if _MULTIARRAY.match(getattr(m, "__msgtype__", "")) and len(dims) == 1:
        parts = [s.strip() for s in str(dims[0].label).split(",")]
        if len(parts) == n and all(parts):
            return parts
    return None
