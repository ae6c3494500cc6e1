"""A minimal XDF 1.0 writer, byte by byte after the specification
(https://github.com/sccn/xdf/wiki/Specifications), for the importer's tests: the files are read
back by ``pyxdf.load_xdf`` as LabRecorder's would be.

Layout: the magic ``XDF:``, then chunks ``[NumLengthBytes][Length][Tag][Content]`` where
``NumLengthBytes`` is 1, 4 or 8, ``Length`` (little-endian, that many bytes) counts the tag and
the content, and the tag is a little-endian uint16:

1 FileHeader (XML), 2 StreamHeader (uint32 StreamId + XML), 3 Samples (StreamId,
``[NumSampleBytes][NumSamples]``, then per sample ``[TimeStampBytes (0 or 8)][TimeStamp
double][values]``, strings each as ``[NumLengthBytes][Length][bytes]``), 4 ClockOffset
(StreamId, CollectionTime double, OffsetValue double), 5 Boundary (a fixed 16-byte UUID),
6 StreamFooter (StreamId + XML). Chunks of different streams are interleaved in time order.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

__all__ = ["XDFStream", "write_xdf"]

BOUNDARY_UUID = bytes(
    [0x43, 0xA5, 0x46, 0xDC, 0xCB, 0xF5, 0x41, 0x0F, 0xB3, 0x0E, 0xD5, 0x46, 0x73, 0x83, 0xCB, 0xE4]
)
_FORMATS = {
    "double64": "<f8",
    "float32": "<f4",
    "int8": "<i1",
    "int16": "<i2",
    "int32": "<i4",
    "int64": "<i8",
}


@dataclass
class XDFStream:
    """One stream to write: samples on the stream's own clock, and the offsets to the recorder.

    ``clock_offsets`` are ``(collection time on the stream's clock, offset)`` pairs: the
    recorder's time is the stream's time plus the offset.
    """

    name: str
    type: str
    channel_format: str
    nominal_srate: float
    time_stamps: np.ndarray
    values: np.ndarray | list  # (N, C) numbers, or N lists of C strings
    labels: list[str] | None = None
    clock_offsets: list[tuple[float, float]] = field(default_factory=list)
    omit_regular_stamps: bool = False  # write TimeStampBytes=0 when a stamp is last + 1/srate

    @property
    def channel_count(self) -> int:
        if self.channel_format == "string":
            return len(self.values[0]) if len(self.values) else 1
        return int(np.asarray(self.values).reshape(len(self.time_stamps), -1).shape[1])


def _varlen(n: int) -> bytes:
    if n < 2**8:
        return b"\x01" + struct.pack("<B", n)
    if n < 2**32:
        return b"\x04" + struct.pack("<I", n)
    return b"\x08" + struct.pack("<Q", n)


def _chunk(tag: int, content: bytes) -> bytes:
    return _varlen(len(content) + 2) + struct.pack("<H", tag) + content


def _header_xml(s: XDFStream) -> bytes:
    desc = ""
    if s.labels:
        chans = "".join(
            f"<channel><label>{escape(lb)}</label><type>{escape(s.type)}</type></channel>"
            for lb in s.labels
        )
        desc = f"<channels>{chans}</channels>"
    xml = (
        '<?xml version="1.0"?><info>'
        f"<name>{escape(s.name)}</name><type>{escape(s.type)}</type>"
        f"<channel_count>{s.channel_count}</channel_count>"
        f"<nominal_srate>{s.nominal_srate!r}</nominal_srate>"
        f"<channel_format>{s.channel_format}</channel_format>"
        f"<source_id>{escape(s.name)}-test</source_id><version>1.1</version>"
        "<created_at>0</created_at><uid>00000000-0000-0000-0000-000000000000</uid>"
        "<session_id>default</session_id><hostname>test</hostname>"
        f"<desc>{desc}</desc></info>"
    )
    return xml.encode("utf-8")


def _footer_xml(s: XDFStream) -> bytes:
    t = np.asarray(s.time_stamps, dtype=np.float64)
    offs = "".join(
        f"<offset><time>{a!r}</time><value>{b!r}</value></offset>" for a, b in s.clock_offsets
    )
    xml = (
        '<?xml version="1.0"?><info>'
        f"<first_timestamp>{float(t[0])!r}</first_timestamp>"
        f"<last_timestamp>{float(t[-1])!r}</last_timestamp>"
        f"<sample_count>{t.size}</sample_count>"
        f"<clock_offsets>{offs}</clock_offsets></info>"
    )
    return xml.encode("utf-8")


def _samples(sid: int, s: XDFStream, lo: int, hi: int, last: float | None) -> bytes:
    t = np.asarray(s.time_stamps, dtype=np.float64)
    out = [struct.pack("<I", sid), _varlen(hi - lo)]
    step = 1.0 / s.nominal_srate if s.nominal_srate > 0 else 0.0
    if s.channel_format != "string":
        vals = np.asarray(s.values).reshape(t.size, -1).astype(_FORMATS[s.channel_format])
    for k in range(lo, hi):
        if s.omit_regular_stamps and last is not None and step and last + step == t[k]:
            out.append(b"\x00")  # the reader deduces last + 1/srate
        else:
            out.append(b"\x08" + struct.pack("<d", float(t[k])))
        last = float(t[k])
        if s.channel_format == "string":
            for v in s.values[k]:
                raw = str(v).encode("utf-8")
                out.append(_varlen(len(raw)) + raw)
        else:
            out.append(vals[k].tobytes())
    return b"".join(out)


def write_xdf(path: str | Path, streams: list[XDFStream], chunk_seconds: float = 0.5) -> Path:
    """Write ``streams`` to ``path`` as XDF, interleaving chunks of ``chunk_seconds``.

    Returns the path.
    """
    parts = [b"XDF:", _chunk(1, b'<?xml version="1.0"?><info><version>1.0</version></info>')]
    for sid, s in enumerate(streams, start=1):
        parts.append(_chunk(2, struct.pack("<I", sid) + _header_xml(s)))
    parts.append(_chunk(5, BOUNDARY_UUID))
    # (time, order, bytes) events, written sorted by time as a recorder would
    events: list[tuple[float, int, bytes]] = []
    for sid, s in enumerate(streams, start=1):
        t = np.asarray(s.time_stamps, dtype=np.float64)
        # interleaved on the recorder's clock, as LabRecorder receives them
        shift = float(np.median([off for _, off in s.clock_offsets])) if s.clock_offsets else 0.0
        if t.size:
            edges = np.arange(t.min(), t.max() + chunk_seconds, chunk_seconds)
            # chunks in the recorded order of the samples (an out-of-order stamp stays put)
            idx = np.searchsorted(np.maximum.accumulate(t), edges[1:], side="left")
            bounds = [0, *[int(i) for i in idx if 0 < i < t.size], t.size]
            last = None
            for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
                if hi > lo:
                    events.append((float(t[hi - 1]) + shift, 1, _samples(sid, s, lo, hi, last)))
                    last = float(t[hi - 1])
        for ct, off in s.clock_offsets:
            # the collection time is on the stream's clock (what pyxdf fits the offsets against)
            events.append((ct + shift, 0, _chunk(4, struct.pack("<Idd", sid, ct, off))))
    events.sort(key=lambda e: (e[0], e[1]))
    for _, order, payload in events:
        parts.append(payload if order == 0 else _chunk(3, payload))
    for sid, s in enumerate(streams, start=1):
        parts.append(_chunk(6, struct.pack("<I", sid) + _footer_xml(s)))
    path = Path(path)
    path.write_bytes(b"".join(parts))
    return path
