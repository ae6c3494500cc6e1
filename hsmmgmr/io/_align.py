"""One clock for the streams of a recording, cut into demonstrations.

Both readers (:mod:`hsmmgmr.io.bag`, :mod:`hsmmgmr.io.xdf`) bring their streams here as
:class:`Stream` objects, already on one clock and in seconds from the start of the recording:

* the **joint** stream sets the demonstration's samples (its own timestamps, never resampled);
* the **force** stream is resampled onto the joint timestamps: linear interpolation, after a
  zero-phase low-pass (4th-order Butterworth run forwards and backwards, cut-off 0.4 x the joint
  rate, i.e. below the joints' Nyquist frequency) when it is sampled faster than the joints, so
  that what lies above the joint rate does not alias into the resampled force;
* the **sEMG** stream keeps its own timestamps and values, in the ``emg_*`` columns of the CSV
  schema (docs/data.md, "Two sampling rates in one file"): nothing is resampled.

Nothing is interpolated across a defect: stamps that go backwards or repeat anywhere in a
stream, and gaps (an interval longer than ``max_gap`` median intervals) inside a
demonstration, are :class:`RecordingError` naming the file, the stream and the time.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hsmmgmr.data import Demonstration, _warn_angle_unit
from hsmmgmr.exceptions import DataWarning
from hsmmgmr.io._common import RecordingError, fmt_time

__all__ = ["DEFAULT_MAX_GAP", "Events", "Stream", "assemble", "parse_segment_times"]

#: An interval longer than this many median intervals of a stream is a gap (one lost message
#: gives 2; jitter of the stamps stays well below 2.5).
DEFAULT_MAX_GAP = 2.5
# the anti-aliasing low-pass of the force: cut-off as a fraction of the joint rate
_FORCE_CUTOFF = 0.4
_FORCE_ORDER = 4
# the filter's edge transient has died out after this many periods of its cut-off
_SETTLE_CYCLES = 5


@dataclass
class Stream:
    """One stream of a recording on the common clock.

    Attributes
    ----------
    label : str
        How errors name it: ``"topic '/joint_states'"``, ``"stream 'EMG'"``.
    t : (N,) array, s
        Sample times from the start of the recording, in the order recorded.
    values : (N, C) array
    columns : list of str
        One name per value column (joint names, sEMG channel names, ``fx, fy, fz``).
    dq : (N, C) array or None
        Joint velocities of a joint stream, when every sample has them.
    """

    label: str
    t: np.ndarray
    values: np.ndarray
    columns: list[str]
    dq: np.ndarray | None = None

    @property
    def period(self) -> float:
        """Median sample interval, s (nan with fewer than two samples)."""
        return float(np.median(np.diff(self.t))) if self.t.size > 1 else float("nan")


@dataclass
class Events:
    """Markers that cut a recording: ``kind`` per event is ``"cut"`` (a boundary between two
    demonstrations) or ``"start"`` / ``"stop"`` (a demonstration runs from a start to the next
    stop; repeated starts or stops are the same level, as a Bool topic published at a rate)."""

    label: str
    t: np.ndarray
    kinds: list[str]
    ignored: list[str] = field(default_factory=list)


def parse_segment_times(text: str | Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """``"0:5.2,6:11"`` (seconds from the start of the recording) -> ``[(0, 5.2), (6, 11)]``."""
    if not isinstance(text, str):
        pairs = [(float(a), float(b)) for a, b in text]
    else:
        pairs = []
        for item in text.split(","):
            a, sep, b = item.partition(":")
            try:
                pairs.append((float(a), float(b)))
            except ValueError:
                raise ValueError(
                    f"segment {item.strip()!r} is not START:STOP in seconds (e.g. 0:5.2,6:11)"
                ) from None
            if not sep:
                raise ValueError(f"segment {item.strip()!r} needs START:STOP")
    for a, b in pairs:
        if not (np.isfinite(a) and np.isfinite(b) and b > a):
            raise ValueError(f"segment {a:g}:{b:g} must have STOP > START (seconds)")
    return pairs


def check_order(file, s: Stream) -> None:
    """Stamps that go backwards or repeat are recording faults: report the first one."""
    if s.t.size < 2:
        return
    dt = np.diff(s.t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = (
            "duplicate stamp (two samples at the same time)"
            if dt[i - 1] == 0
            else f"stamp out of order: it follows a sample at {fmt_time(s.t[i - 1])} s"
        )
        raise RecordingError(
            file,
            s.label,
            float(s.t[i]),
            f"{what}; sample {i + 1} of {s.t.size}. The importer neither sorts nor drops "
            "samples: fix the recorder's stamps, cut this part out with --segment, or (a ROS "
            "bag) place the messages at their receive times with --stamps log",
        )


def _check_gaps(file, s: Stream, lo: int, hi: int, max_gap: float) -> None:
    """No interval in samples ``lo..hi`` (inclusive) longer than ``max_gap`` median periods."""
    if hi <= lo:
        return
    dt = np.diff(s.t[lo : hi + 1])
    limit = max_gap * s.period
    bad = np.flatnonzero(dt > limit)
    if bad.size:
        i = lo + int(bad[0])
        raise RecordingError(
            file,
            s.label,
            float(s.t[i]),
            f"gap of {fmt_time(dt[bad[0]])} s to the next sample ({dt[bad[0]] / s.period:.3g} "
            f"sample intervals of {fmt_time(s.period)} s; at most {max_gap:g} allowed); the "
            "importer does not interpolate across gaps: cut the recording there with --segment, "
            "or allow longer intervals with --max-gap",
        )


def windows(file, events: Events | None, times) -> list[tuple[float, float, bool]]:
    """Demonstration windows ``(start, stop, stop_included)`` in recording seconds."""
    if times is not None:
        return [(a, b, True) for a, b in times]
    if events is None:
        return [(-np.inf, np.inf, True)]
    kinds = set(events.kinds)
    if not kinds:
        raise RecordingError(file, events.label, None, "no markers to cut the recording at")
    if kinds == {"cut"}:
        edges = [-np.inf, *[float(t) for t in np.sort(events.t)], np.inf]
        return [(a, b, False) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    out, start = [], None
    for t, k in sorted(zip(events.t.tolist(), events.kinds, strict=True)):
        if k == "start" and start is None:
            start = t
        elif k == "stop" and start is not None:
            out.append((start, t, True))
            start = None
    if start is not None:
        warnings.warn(
            DataWarning(
                f"{file}, {events.label}, time {fmt_time(start)} s: a start marker without a "
                "stop; that demonstration runs to the end of the recording"
            ),
            stacklevel=3,
        )
        out.append((start, np.inf, True))
    if not out:
        raise RecordingError(file, events.label, None, "no start marker followed by a stop")
    return out


def _span(file, s: Stream, t0: float, t1: float, what: str, max_gap: float) -> tuple[int, int]:
    """Indices ``lo..hi`` of the samples that bracket ``[t0, t1]`` (one sample before and after
    when there is one), checked for gaps."""
    lo = int(np.searchsorted(s.t, t0, side="right")) - 1
    hi = int(np.searchsorted(s.t, t1, side="left"))
    lo, hi = max(lo, 0), min(hi, s.t.size - 1)
    if s.t.size == 0 or s.t[hi] < t0 or s.t[lo] > t1:
        raise RecordingError(
            file, s.label, t0, f"no samples in {what} ({fmt_time(t0)}-{fmt_time(t1)} s)"
        )
    _check_gaps(file, s, lo, hi, max_gap)
    return lo, hi


def _lowpass(x: np.ndarray, fs: float, cutoff: float) -> np.ndarray:
    from scipy.signal import butter, sosfiltfilt

    sos = butter(_FORCE_ORDER, cutoff, fs=fs, output="sos")
    pad = min(3 * (2 * len(sos) + 1), x.shape[0] - 1)
    return sosfiltfilt(sos, x, axis=0, padlen=pad)


def assemble(
    file,
    joints: Stream,
    *,
    force: Stream | None = None,
    emg: Stream | None = None,
    events: Events | None = None,
    times: Sequence[tuple[float, float]] | None = None,
    max_gap: float = DEFAULT_MAX_GAP,
    metadata: dict[str, str] | None = None,
    absolute: Callable[[float], str] | None = None,
) -> list[Demonstration]:
    """Cut the streams into demonstrations on the joint timestamps.

    Parameters
    ----------
    file : str
        The recording (for messages).
    joints : Stream
        Joint angles, rad, ``(N, n)``; sets the samples.
    force : Stream or None
        ``(Nf, 3)`` force, N; resampled onto the joint timestamps (see the module docstring).
    emg : Stream or None
        ``(Ne, C)`` raw sEMG; kept at its own timestamps.
    events, times : Events or sequence of (start, stop) or None
        How to cut (at most one); neither: the whole recording is one demonstration.
    max_gap : float
        Longest interval, in median intervals of the stream, that is not a gap.
    metadata : dict of str to str
        Common metadata of the demonstrations (source, topics, ...).
    absolute : callable(float) -> str, optional
        The source's own stamp (its clock, decimal seconds) of a recording second: written
        as ``source_time0`` for the demonstration's first sample, so that CSV ``time`` +
        ``source_time0`` is the stamp the recording holds.

    Returns
    -------
    list of Demonstration
        One per window, time starting at 0 at its first joint sample, ``metadata`` holding
        ``segment``, ``segment_start_s`` (recording seconds), ``fs_joint``, ``fs_emg``.

    Raises
    ------
    RecordingError
        Stamps out of order or repeated, a gap, a window without joint samples (an empty
        segment), a stream without samples in a window.
    """
    if not max_gap > 1:
        raise ValueError(f"max_gap must be > 1 (median intervals), got {max_gap}")
    streams = [s for s in (joints, force, emg) if s is not None]
    for s in streams:
        check_order(file, s)
    if joints.t.size < 2:
        raise RecordingError(file, joints.label, None, "fewer than two joint samples")
    wins = windows(file, events, times)
    demos = []
    for w, (a, b, incl) in enumerate(wins):
        inside = (joints.t >= a) & ((joints.t <= b) if incl else (joints.t < b))
        idx = np.flatnonzero(inside)
        seg = f"segment {w + 1} of {len(wins)}" if len(wins) > 1 else "the recording"
        if idx.size < 2:
            where = max(a, float(joints.t[0])) if np.isfinite(a) else float(joints.t[0])
            raise RecordingError(
                file,
                joints.label,
                where,
                f"empty segment: {seg} ({_fmt_span(a, b)}) holds {idx.size} joint samples, a "
                "demonstration needs at least two; check the markers or --segment times",
            )
        lo, hi = int(idx[0]), int(idx[-1])
        _check_gaps(file, joints, lo, hi, max_gap)
        # the other streams must cover the joint samples: trim the joints to their overlap
        # (interpolation never extrapolates), and say so when more than a sample goes
        t_first, t_last = joints.t[lo], joints.t[hi]
        for s in (force, emg):
            if s is None:
                continue
            slo, shi = _span(file, s, t_first, t_last, seg, max_gap)
            new_lo = lo + int(np.searchsorted(joints.t[lo : hi + 1], s.t[slo], side="left"))
            new_hi = lo + int(np.searchsorted(joints.t[lo : hi + 1], s.t[shi], side="right")) - 1
            dropped = (new_lo - lo, hi - new_hi)
            if max(dropped) > 1:
                warnings.warn(
                    DataWarning(
                        f"{file}, {s.label}, time {fmt_time(s.t[slo])} s: covers "
                        f"{fmt_time(s.t[slo])}-{fmt_time(s.t[shi])} s of {seg} "
                        f"({fmt_time(t_first)}-{fmt_time(t_last)} s); {dropped[0]} joint "
                        f"samples at the start and {dropped[1]} at the end are dropped"
                    ),
                    stacklevel=2,
                )
            lo, hi = new_lo, new_hi
        if hi - lo < 1:
            raise RecordingError(
                file,
                joints.label,
                float(t_first),
                f"empty segment: {seg} keeps {hi - lo + 1} joint samples where the other "
                "streams overlap the joints",
            )
        demos.append(
            _demo(file, joints, force, emg, lo, hi, w, len(wins), metadata or {}, absolute, max_gap)
        )
    return demos


def _fmt_span(a: float, b: float) -> str:
    left = "start" if not np.isfinite(a) else f"{fmt_time(a)} s"
    right = "end" if not np.isfinite(b) else f"{fmt_time(b)} s"
    return f"{left} to {right}"


def _rate(t: np.ndarray) -> str:
    return f"{1.0 / float(np.median(np.diff(t))):.6g}" if t.size > 1 else "nan"


def _demo(file, joints, force, emg, lo, hi, w, n_win, meta, absolute, max_gap) -> Demonstration:
    tj = joints.t[lo : hi + 1]
    t0 = float(tj[0])
    md = dict(meta)
    md["segment"] = f"{w + 1}/{n_win}"
    md["segment_start_s"] = f"{t0:.9f}".rstrip("0").rstrip(".")
    if absolute is not None:
        md["source_time0"] = absolute(t0)
    md["fs_joint"] = _rate(tj)
    f_out = None
    if force is not None:
        slo, shi = (
            max(int(np.searchsorted(force.t, tj[0], side="right")) - 1, 0),
            min(int(np.searchsorted(force.t, tj[-1], side="left")), force.t.size - 1),
        )
        fs_f, fs_j = 1.0 / force.period, 1.0 / joints.period
        filtered = fs_f > fs_j and shi > slo
        if filtered:
            # run the filter through the force samples around the demonstration too, as far as
            # they go on without a gap, so that its edge transient falls outside the demo (it
            # stays where the force topic has no samples beyond the joints')
            margin, limit = _SETTLE_CYCLES / (_FORCE_CUTOFF * fs_j), max_gap * force.period
            ft = force.t
            while slo > 0 and ft[slo] > tj[0] - margin and ft[slo] - ft[slo - 1] <= limit:
                slo -= 1
            while (
                shi < ft.size - 1 and ft[shi] < tj[-1] + margin and ft[shi + 1] - ft[shi] <= limit
            ):
                shi += 1
        tf, fv = force.t[slo : shi + 1], force.values[slo : shi + 1]
        if filtered:
            fv = _lowpass(fv, fs_f, _FORCE_CUTOFF * fs_j)
            md["force_filter"] = (
                f"zero-phase Butterworth low-pass order {_FORCE_ORDER} at "
                f"{_FORCE_CUTOFF * fs_j:.4g} Hz, then linear interpolation"
            )
        else:
            md["force_filter"] = "linear interpolation"
        f_out = np.column_stack([np.interp(tj, tf, fv[:, c]) for c in range(3)])
        md["fs_force_source"] = f"{fs_f:.6g}"
    e_out = et = None
    cols: tuple[str, ...] = ()
    if emg is not None:
        keep = (emg.t >= tj[0]) & (emg.t <= tj[-1])
        et, e_out, cols = emg.t[keep] - t0, emg.values[keep], tuple(emg.columns)
        md["fs_emg"] = _rate(emg.t[keep])
    q = joints.values[lo : hi + 1]
    label = f"{file} ({md['segment']})"
    _warn_angle_unit(label, q)
    return Demonstration(
        time=tj - t0,
        q=q,
        dq=None if joints.dq is None else joints.dq[lo : hi + 1],
        force=f_out,
        emg=e_out,
        emg_time=et,
        emg_columns=cols,
        metadata=md,
    )
