"""Demonstrations from Lab Streaming Layer sessions saved as XDF (LabRecorder), through
``pyxdf``.

Streams read, by name:

* ``joint_stream``: numeric, one channel per joint (rad); channel labels
  (``<desc><channels><channel><label>``) name the joints, ``joint_names`` picks and orders them;
* ``emg_stream`` (optional): numeric raw sEMG, one channel per muscle, kept at its own rate in
  ``emg_*`` columns; ``emg_channels`` picks (``"EMG1=biceps"`` renames) or names them;
* ``force_stream`` (optional): numeric, the channels labelled ``fx, fy, fz`` (any case), else
  the first three of a 3- or 6-channel stream (N), resampled onto the joint timestamps;
* ``marker_stream`` (optional): markers that cut the session into demonstrations. Markers
  reading ``start``/``begin`` and ``stop``/``end`` (any case) delimit the demonstrations (any
  other marker is then ignored, with a warning); otherwise every marker is a cut between two
  demonstrations.

Time: each stream's stamps are put on the recording computer's clock with the ClockOffset
chunks the file carries (pyxdf's ``synchronize_clocks``: a robust linear fit of the offsets),
and are otherwise kept as recorded (no de-jittering: the CSV holds the stamps of the file).
Times in messages and segment times are seconds from the earliest stamp in the file.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Sequence
from os import PathLike
from pathlib import Path

import numpy as np

from hsmmgmr.data import Demonstration
from hsmmgmr.exceptions import DataWarning
from hsmmgmr.io._align import DEFAULT_MAX_GAP, Events, Stream, assemble
from hsmmgmr.io._common import (
    RecordingError,
    check_channel_names,
    joint_spec,
    parse_channel_spec,
    require,
    select_names,
)

__all__ = ["read_xdf"]

_START = ("start", "begin")
_STOP = ("stop", "end")


def _first(info: dict, key: str, default: str = "") -> str:
    v = info.get(key)
    if isinstance(v, list):
        v = v[0] if v else None
    return default if v is None else str(v)


def _labels(info: dict) -> list[str] | None:
    """Channel labels of an XDF stream header, or None when it has none."""
    try:
        chans = info["desc"][0]["channels"][0]["channel"]
    except (KeyError, IndexError, TypeError):
        return None
    labels = [_first(c, "label").strip() if isinstance(c, dict) else "" for c in chans]
    return labels if any(labels) else None


class _Collect(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


def _load(pyxdf, file: str) -> list[dict]:
    """``pyxdf.load_xdf`` with the clock offsets applied and the stamps as recorded; its log
    warnings become one DataWarning each (but the note that a stream without ClockOffset
    chunks has no clock segments, which says nothing about the data)."""
    if not file.endswith((".xdfz", ".gz")):
        # checked here: pyxdf leaves the file open when it refuses the magic bytes
        with open(file, "rb") as f:
            if f.read(4) != b"XDF:":
                raise RecordingError(
                    file, None, None, "not an XDF file (it does not start with 'XDF:')"
                )
    log = logging.getLogger("pyxdf.pyxdf")
    handler, propagate = _Collect(), log.propagate
    log.addHandler(handler)
    log.propagate = False
    try:
        streams, _ = pyxdf.load_xdf(file, synchronize_clocks=True, dejitter_timestamps=False)
    except Exception as exc:  # a third-party parser of a binary file: any failure is the file's
        raise RecordingError(file, None, None, f"pyxdf cannot read it as XDF ({exc})") from None
    finally:
        log.removeHandler(handler)
        log.propagate = propagate
    for msg in handler.messages:
        if "Segments and clock-segments differ" not in msg:
            warnings.warn(DataWarning(f"{file}: pyxdf: {' '.join(msg.split())}"), stacklevel=3)
    return streams


def read_xdf(
    path: str | PathLike,
    joint_stream: str,
    *,
    joint_names: str | Sequence[str] | None = None,
    urdf: str | PathLike | None = None,
    emg_stream: str | None = None,
    emg_channels: str | Sequence[str] | None = None,
    emg_offset: float = 0.0,
    force_stream: str | None = None,
    marker_stream: str | None = None,
    segment: Sequence[tuple[float, float]] | None = None,
    max_gap: float = DEFAULT_MAX_GAP,
) -> list[Demonstration]:
    """Read the demonstrations of one XDF file (see the module docstring for the streams).

    Parameters
    ----------
    path : str or path-like
        An ``.xdf`` (or ``.xdfz``) file.
    joint_stream : str
        Name of the joint-angle stream.
    joint_names : str or sequence of str, optional
        Joints to read by channel label, in the order of the ``q1..qn`` columns (or their
        names when the stream has no labels). Default: the URDF's joints with ``urdf``, else
        every channel.
    urdf : str or path-like, optional
        The robot's URDF: the joints must be joints of it.
    emg_stream, force_stream, marker_stream : str, optional
        Names of the sEMG, force and marker streams.
    emg_channels : str or sequence of str, optional
        sEMG channels to keep by label (``"src=name"`` renames), or their names.
    emg_offset : float
        Seconds added to the sEMG stamps after the file's clock offsets (normally 0).
    segment : sequence of (start, stop), optional
        Windows in seconds from the file's earliest stamp (instead of ``marker_stream``).
    max_gap : float
        Longest interval inside a demonstration, in median intervals of its stream.

    Returns
    -------
    list of Demonstration
        One per segment, time from 0 at its first joint sample; ``metadata`` records the
        source, streams, clock offsets, rates and ``source_time0`` (the synchronised LSL
        stamp of time 0, s).

    Raises
    ------
    RecordingError
        A missing stream or one of the wrong kind, joint names not in the stream (or the URDF),
        stamps out of order or repeated, a gap, an empty segment, an unreadable file: one line
        naming the file, stream and time (a ``ValueError``).
    MissingExtraError
        ``pyxdf`` is not installed (``pip install -e '.[import]'``).
    FileNotFoundError
        No such file.
    """
    pyxdf = require("pyxdf", "reading XDF files")
    file, p = str(path), Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no such file: {file}")
    if marker_stream is not None and segment is not None:
        raise ValueError("give marker_stream or segment times, not both")
    streams = _load(pyxdf, file)
    stamped = [np.asarray(s["time_stamps"], dtype=np.float64) for s in streams]
    firsts = [float(t[0]) for t in stamped if t.size]
    if not firsts:
        raise RecordingError(file, None, None, "the file holds no samples")
    ref = min(firsts)
    meta = {"source": file, "source_format": "XDF", "clock": "LSL, clock offsets applied"}

    def find(name: str, option: str, numeric: bool = True) -> tuple[dict, np.ndarray]:
        hits = [i for i, s in enumerate(streams) if _first(s["info"], "name") == name]
        label = f"stream {name!r}"
        if not hits:
            have = ", ".join(
                f"{_first(s['info'], 'name')!r} ({_first(s['info'], 'type') or 'no type'}, "
                f"{_first(s['info'], 'channel_count')} channels)"
                for s in streams
            )
            raise RecordingError(file, label, None, f"not in the file ({option}); streams: {have}")
        if len(hits) > 1:
            raise RecordingError(file, label, None, f"{len(hits)} streams have this name")
        s = streams[hits[0]]
        t = stamped[hits[0]] - ref
        fmt = _first(s["info"], "channel_format")
        if numeric and fmt == "string":
            raise RecordingError(
                file,
                label,
                float(t[0]) if t.size else None,
                f"holds {fmt} samples; {option} needs a numeric stream",
            )
        if t.size == 0:
            raise RecordingError(file, label, None, f"has no samples ({option})")
        offsets = s.get("clock_values") or []
        meta[f"{option.strip('-').replace('-', '_')}_clock_offset_s"] = (
            f"{float(np.median(offsets)):.9g}" if offsets else "none"
        )
        return s, t

    def values(s, t, label) -> np.ndarray:
        x = np.asarray(s["time_series"], dtype=np.float64)
        x = x.reshape(t.size, -1)
        if not np.all(np.isfinite(x)):
            i = int(np.argwhere(~np.isfinite(x))[0, 0])
            raise RecordingError(
                file, label, float(t[i]), "a non-finite value (NaN or inf) in the samples"
            )
        return x

    js, jt = find(joint_stream, "--joint-stream")
    jlabel = f"stream {joint_stream!r}"
    jx = values(js, jt, jlabel)
    wanted_joints = joint_spec(
        joint_names, urdf, lambda m: RecordingError(file, jlabel, float(jt[0]), m)
    )
    idx, names = select_names(
        _labels(js["info"]),
        wanted_joints,
        jx.shape[1],
        what="joint",
        option="--joint-names",
        err=lambda m: RecordingError(file, jlabel, float(jt[0]), m),
    )
    joints = Stream(jlabel, jt, jx[:, idx], names)
    meta["joint_stream"] = joint_stream
    meta["joint_names"] = ",".join(names)

    force = None
    if force_stream is not None:
        fs_, ft = find(force_stream, "--force-stream")
        flabel = f"stream {force_stream!r}"
        fx = values(fs_, ft, flabel)
        labels = [x.lower() for x in (_labels(fs_["info"]) or [])]
        if all(c in labels for c in ("fx", "fy", "fz")):
            cols = [labels.index(c) for c in ("fx", "fy", "fz")]
        elif fx.shape[1] in (3, 6):
            cols = [0, 1, 2]
        else:
            raise RecordingError(
                file,
                flabel,
                float(ft[0]),
                f"{fx.shape[1]} channels without labels fx, fy, fz; label them or record "
                "3 (force) or 6 (wrench) channels",
            )
        force = Stream(flabel, ft, fx[:, cols], ["fx", "fy", "fz"])
        meta["force_stream"] = force_stream

    emg = None
    if emg_stream is not None:
        es, et = find(emg_stream, "--emg-stream")
        elabel = f"stream {emg_stream!r}"
        ex = values(es, et, elabel)
        err = lambda m: RecordingError(file, elabel, float(et[0]), m)
        eidx, enames = select_names(
            _labels(es["info"]),
            parse_channel_spec(emg_channels),
            ex.shape[1],
            what="sEMG channel",
            option="--emg-channels",
            err=err,
        )
        check_channel_names(enames, err)
        emg = Stream(elabel, et + float(emg_offset), ex[:, eidx], enames)
        meta["emg_stream"] = emg_stream
        meta["emg_offset_s"] = repr(float(emg_offset))

    events = None
    if marker_stream is not None:
        ms, mt = find(marker_stream, "--marker-stream", numeric=False)
        texts = [
            str(row[0] if isinstance(row, (list, tuple, np.ndarray)) else row).strip()
            for row in ms["time_series"]
        ]
        low = [x.lower() for x in texts]
        if any(x in _START + _STOP for x in low):
            keep = [i for i, x in enumerate(low) if x in _START + _STOP]
            kinds = ["start" if low[i] in _START else "stop" for i in keep]
            ignored = [texts[i] for i in range(len(texts)) if i not in set(keep)]
            events = Events(f"stream {marker_stream!r}", mt[keep], kinds, ignored)
            if ignored:
                warnings.warn(
                    DataWarning(
                        f"{file}, stream {marker_stream!r}: {len(ignored)} markers other than "
                        f"start/stop are ignored (e.g. {ignored[0]!r})"
                    ),
                    stacklevel=2,
                )
        else:
            events = Events(f"stream {marker_stream!r}", mt, ["cut"] * len(texts))
        meta["marker_stream"] = marker_stream
    return assemble(
        file,
        joints,
        force=force,
        emg=emg,
        events=events,
        times=None if segment is None else [(float(a), float(b)) for a, b in segment],
        max_gap=max_gap,
        metadata=meta,
        absolute=lambda t0: repr(ref + t0),
    )
