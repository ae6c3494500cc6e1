"""Demonstration files: one CSV per demonstration, validated on load.

The schema is documented in ``docs/data.md``; in short:

* optional comment lines starting with ``#`` (``# key=value`` lines are kept as metadata),
* one header row; column names are case-sensitive, surrounding whitespace is ignored,
* ``time`` (s, required), ``q1..qn`` (rad, required for a demonstration, ``n >= 1``),
  optional ``dq1..dqn`` (rad/s), ``k1..kn`` (Nm/rad), ``fx, fy, fz`` (N), optional EMG columns
  ``emg_<muscle>`` (raw sEMG) *or* ``env_<muscle>`` (envelope), any other column is an extra
  per-sample signal of the joint stream,
* joints and EMG may be sampled at different rates: the file holds one row per timestamp of the
  union of both streams, sorted by time (strictly increasing). In a row, the joint cells
  (``q``, ``dq``, ``k``, force and extra columns) are either all filled or all empty, and so are
  the EMG cells. A row with the joint cells filled is a joint sample, one with the EMG cells
  filled an EMG sample, and a row may be both.

A calibration recording (rest or MVC) is the same format without joint columns; read it with
:func:`read_emg_recording`.

Every error raised while reading is a :class:`CSVFormatError` whose message names the file, the
row (1-based line number in the file, counting comment and header lines) and the column, and says
what to change.

Why this module is one file of more than 600 lines (the project's limit elsewhere): most of it
is those messages and the checks behind them (delimiter and decimal-comma detection, "did you
mean" suggestions, unit warnings, calibration checks), written next to the one parser whose
rows and columns they name. Split, each check would need the parser's state passed around.
"""

from __future__ import annotations

import csv
import difflib
import math
import os
import re
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import numpy as np

from hsmmgmr._atomic import atomic_write
from hsmmgmr.exceptions import DataWarning

__all__ = [
    "CSVFormatError",
    "Demonstration",
    "EMGRecording",
    "read_demo",
    "read_demos",
    "read_demos_for_fit",
    "fit_problems",
    "check_stiffness",
    "write_demo",
    "read_emg_recording",
    "write_emg_recording",
    "read_calibration",
    "check_calibration",
    "emg_rms",
    "expand_demo_paths",
    "describe_demo",
    "DataWarning",
    "EMG_KINDS",
    "FORCE_COLUMNS",
]

#: EMG kinds and their column prefixes.
EMG_KINDS: dict[str, str] = {"raw": "emg_", "envelope": "env_"}
#: Names of the contact-force columns, in order (N, expressed in the world/base frame).
FORCE_COLUMNS: tuple[str, str, str] = ("fx", "fy", "fz")

_INDEXED = re.compile(r"^(q|dq|k)([1-9][0-9]*)$")
# A plain decimal number. Python's float() would also accept '1_000', 'infinity', ' nan ' and
# hex-like forms; data files should not depend on those, so cells are matched explicitly.
_NUMBER = re.compile(r"^[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?$")
_NONFINITE = re.compile(r"^[+-]?(?:nan|inf|infinity)$", re.IGNORECASE)
_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")
_META = re.compile(r"^#\s*([A-Za-z_][A-Za-z0-9_.\-]*)\s*=\s*(.*?)\s*$")


class CSVFormatError(ValueError):
    """A demonstration file does not follow the schema of ``docs/data.md``.

    Attributes
    ----------
    file : str
        The file that was read.
    row : int or None
        1-based line number in the file (comment and header lines count), if one applies.
    column : str or None
        The column name (or ``"column <i>"`` when the header has none), if one applies.
    """

    def __init__(self, file, row: int | None, column: str | None, problem: str):
        self.file = str(file)
        self.row = row
        self.column = column
        where = [self.file]
        if row is not None:
            where.append(f"row {row}")
        if column is not None:
            where.append(f"column {column!r}")
        super().__init__(", ".join(where) + ": " + problem)


# ----------------------------------------------------------------------------- validation helpers


def _float_array(value, name: str, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"{name} contains a non-finite value at index {tuple(int(i) for i in bad)}; "
            "remove or interpolate missing samples before building a Demonstration"
        )
    arr.setflags(write=False)
    return arr


def _check_time(t: np.ndarray, name: str) -> None:
    if t.size > 1:
        dt = np.diff(t)
        if np.any(dt <= 0):
            i = int(np.argmax(dt <= 0))
            raise ValueError(
                f"{name} must be strictly increasing, but {name}[{i + 1}]={t[i + 1]!r} <= "
                f"{name}[{i}]={t[i]!r}; sort the samples and drop duplicates"
            )


def _normalise_emg_columns(columns, n_channels: int, name: str) -> tuple[str, ...]:
    cols = tuple(str(c) for c in columns)
    out = []
    for c in cols:
        # Accept full column names too ('emg_biceps' -> 'biceps'), so a name read from a
        # header can be passed back unchanged.
        for prefix in EMG_KINDS.values():
            if c.startswith(prefix) and len(c) > len(prefix):
                c = c[len(prefix) :]
                break
        if not _NAME.match(c):
            raise ValueError(
                f"{name} entry {c!r} is not a valid muscle name (letters, digits, '_', '.', '-')"
            )
        out.append(c)
    if len(out) != n_channels:
        raise ValueError(f"{name} has {len(out)} names but the EMG array has {n_channels} channels")
    if len(set(out)) != len(out):
        raise ValueError(f"{name} contains duplicated names: {out}")
    return tuple(out)


def _check_metadata(metadata) -> dict[str, str]:
    out = {}
    for key, val in dict(metadata).items():
        # stripped, as the reader strips them: the round trip is exact
        key, val = str(key).strip(), str(val).strip()
        if not re.match(r"^[A-Za-z_][A-Za-z0-9_.\-]*$", key):
            raise ValueError(f"metadata key {key!r} must be an identifier-like name")
        if "\n" in val or "\r" in val:
            raise ValueError(f"metadata value for {key!r} must be a single line")
        out[key] = val
    return out


@dataclass(frozen=True, eq=False)
class EMGRecording:
    """An EMG-only recording, e.g. a rest or MVC calibration trial.

    Parameters
    ----------
    time : (Te,) array, s
        Strictly increasing sample times.
    emg : (Te, C) array
        Raw sEMG (``emg_kind="raw"``, sensor units, e.g. mV) or envelope (``"envelope"``).
    emg_columns : tuple of str
        One muscle name per channel, without the ``emg_``/``env_`` prefix (a prefix given is
        removed).
    emg_kind : {"raw", "envelope"}
    path : str or None
        File it was read from.
    metadata : dict of str to str
        ``# key=value`` comment lines of the file.
    """

    time: np.ndarray
    emg: np.ndarray
    emg_columns: tuple[str, ...]
    emg_kind: str = "raw"
    path: str | None = None
    metadata: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        t = _float_array(self.time, "time", 1)
        _check_time(t, "time")
        emg = _float_array(self.emg, "emg", 2)
        if emg.shape[0] != t.shape[0]:
            raise ValueError(f"emg has {emg.shape[0]} rows but time has {t.shape[0]} samples")
        if emg.shape[1] < 1:
            raise ValueError("emg must have at least one channel")
        if self.emg_kind not in EMG_KINDS:
            raise ValueError(f"emg_kind must be one of {sorted(EMG_KINDS)}, got {self.emg_kind!r}")
        object.__setattr__(self, "time", t)
        object.__setattr__(self, "emg", emg)
        object.__setattr__(
            self,
            "emg_columns",
            _normalise_emg_columns(self.emg_columns, emg.shape[1], "emg_columns"),
        )
        object.__setattr__(self, "path", None if self.path is None else str(self.path))
        object.__setattr__(self, "metadata", _check_metadata(self.metadata))

    @property
    def n_channels(self) -> int:
        """Number of EMG channels C."""
        return self.emg.shape[1]

    def channel(self, muscle: str) -> np.ndarray:
        """The (Te,) signal of one muscle, by name (e.g. ``"biceps"``)."""
        return self.emg[:, _channel_index(self.emg_columns, muscle)]


def _channel_index(columns: tuple[str, ...], muscle: str) -> int:
    for prefix in EMG_KINDS.values():
        if muscle.startswith(prefix):
            muscle = muscle[len(prefix) :]
    try:
        return columns.index(muscle)
    except ValueError:
        raise KeyError(f"no EMG channel {muscle!r}; channels are {list(columns)}") from None


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One demonstration: a joint stream and an optional EMG stream with its own clock.

    All arrays are float64 copies, read-only, validated (finite, consistent shapes, strictly
    increasing times) on construction; bad input raises ``ValueError`` naming the argument.

    Parameters
    ----------
    time : (T,) array, s
        Joint-stream sample times (e.g. 100 Hz), strictly increasing.
    q : (T, n) array, rad
        Joint angles, ``n >= 1`` (the Panda experiments use 7).
    dq : (T, n) array, rad/s, or None
        Joint velocities as recorded (not re-derived from ``q``).
    k : (T, n) array, Nm/rad, or None
        Joint stiffness used by the robot during the demonstration.
    force : (T, 3) array, N, or None
        Measured contact force at the end-effector ``(fx, fy, fz)`` in the world frame.
    emg : (Te, C) array or None
        Raw sEMG (``emg_kind="raw"``) or its envelope (``"envelope"``), e.g. 200 Hz.
    emg_time : (Te,) array, s, or None
        EMG sample times, strictly increasing; given exactly when ``emg`` is.
    emg_columns : tuple of str
        One muscle name per EMG channel, without prefix (``("biceps", "triceps")``); empty when
        there is no EMG.
    emg_kind : {"raw", "envelope"}
    extra : dict of str to (T,) arrays
        Further per-sample signals of the joint stream (e.g. ``button_depth``); names must not
        clash with the reserved columns.
    path : str or None
        File it was read from.
    metadata : dict of str to str
        ``# key=value`` comment lines of the file (e.g. ``fs_emg=200``).
    """

    time: np.ndarray
    q: np.ndarray
    dq: np.ndarray | None = None
    k: np.ndarray | None = None
    force: np.ndarray | None = None
    emg: np.ndarray | None = None
    emg_time: np.ndarray | None = None
    emg_columns: tuple[str, ...] = ()
    emg_kind: str = "raw"
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    path: str | None = None
    metadata: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        t = _float_array(self.time, "time", 1)
        if t.size < 1:
            raise ValueError("time must hold at least one sample")
        _check_time(t, "time")
        q = _float_array(self.q, "q", 2)
        T, n = q.shape
        if T != t.size:
            raise ValueError(f"q has {T} rows but time has {t.size} samples")
        if n < 1:
            raise ValueError("q must have at least one joint column")
        set_ = lambda name, val: object.__setattr__(self, name, val)
        set_("time", t)
        set_("q", q)
        for name in ("dq", "k"):
            val = getattr(self, name)
            if val is not None:
                arr = _float_array(val, name, 2)
                if arr.shape != q.shape:
                    raise ValueError(f"{name} must have the shape of q {q.shape}, got {arr.shape}")
                set_(name, arr)
        if self.force is not None:
            f = _float_array(self.force, "force", 2)
            if f.shape != (T, 3):
                raise ValueError(f"force must have shape ({T}, 3), got {f.shape}")
            set_("force", f)
        if self.emg_kind not in EMG_KINDS:
            raise ValueError(f"emg_kind must be one of {sorted(EMG_KINDS)}, got {self.emg_kind!r}")
        if (self.emg is None) != (self.emg_time is None):
            raise ValueError("emg and emg_time must be given together (both or neither)")
        if self.emg is not None:
            et = _float_array(self.emg_time, "emg_time", 1)
            _check_time(et, "emg_time")
            emg = _float_array(self.emg, "emg", 2)
            if emg.shape[0] != et.size:
                raise ValueError(f"emg has {emg.shape[0]} rows but emg_time has {et.size}")
            if emg.shape[1] < 1:
                raise ValueError("emg must have at least one channel")
            set_("emg_time", et)
            set_("emg", emg)
            set_(
                "emg_columns", _normalise_emg_columns(self.emg_columns, emg.shape[1], "emg_columns")
            )
        else:
            if tuple(self.emg_columns):
                raise ValueError("emg_columns given without emg")
            set_("emg_columns", ())
        extra = {}
        for name, val in dict(self.extra).items():
            name = str(name)
            if not _NAME.match(name) or _is_reserved(name):
                raise ValueError(
                    f"extra column name {name!r} is reserved or invalid; use letters, digits and "
                    "'_' and avoid time/q*/dq*/k*/fx/fy/fz/emg_*/env_*"
                )
            arr = _float_array(val, f"extra[{name!r}]", 1)
            if arr.size != T:
                raise ValueError(f"extra[{name!r}] has {arr.size} samples, time has {T}")
            extra[name] = arr
        set_("extra", extra)
        set_("path", None if self.path is None else str(self.path))
        set_("metadata", _check_metadata(self.metadata))

    # -- convenience -------------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Number of joint samples T."""
        return self.time.size

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return self.q.shape[1]

    @property
    def duration(self) -> float:
        """``time[-1] - time[0]`` in s."""
        return float(self.time[-1] - self.time[0])

    @property
    def has_emg(self) -> bool:
        """Whether an EMG stream is present."""
        return self.emg is not None

    def emg_channel(self, muscle: str) -> np.ndarray:
        """The (Te,) EMG signal of one muscle, by name (``"biceps"`` or ``"emg_biceps"``)."""
        if self.emg is None:
            raise KeyError("this demonstration has no EMG stream")
        return self.emg[:, _channel_index(self.emg_columns, muscle)]

    def emg_recording(self) -> EMGRecording:
        """The EMG stream as an :class:`EMGRecording` (raises ValueError when there is none)."""
        if self.emg is None:
            raise ValueError("this demonstration has no EMG stream")
        return EMGRecording(
            self.emg_time, self.emg, self.emg_columns, self.emg_kind, self.path, self.metadata
        )


def _is_reserved(name: str) -> bool:
    return name in ("time", *FORCE_COLUMNS) or bool(_INDEXED.match(name)) or _is_emg_name(name)


def _is_emg_name(name: str) -> bool:
    return any(name.startswith(p) for p in EMG_KINDS.values())


# ----------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class _Parsed:
    path: str
    header: list[str]
    header_row: int
    rows: list[tuple[int, list[str]]]  # (line number, cells)
    metadata: dict[str, str]
    delimiter: str = ","


#: Delimiters recognised on the header line. Tab- and ';'-separated files whose numbers use a
#: decimal point are read as they are (nothing is guessed: the header fixes the delimiter and a
#: cell is a plain decimal number or an error); decimal commas are refused, see _DECIMAL_COMMA.
_DELIMITERS = ",;\t"
_DELIMITER_NAMES = {",": "','", ";": "';'", "\t": "tab"}
# A number written with a decimal comma ('0,01', '-1,5e-3'). It is refused rather than
# converted: '1,234' is 1.234 in one locale and 1234 in another, and a guess would be a silent
# wrong result; the message says how to export or convert the file.
_DECIMAL_COMMA = re.compile(r"^[+-]?[0-9]+,[0-9]+(?:[eE][+-]?[0-9]+)?$")


def _sniff_delimiter(line: str) -> str:
    """Delimiter of a header line (``,`` when it has a single column)."""
    try:
        return csv.Sniffer().sniff(line, delimiters=_DELIMITERS).delimiter
    except csv.Error:
        return ","


def _open_text(p: Path) -> list[str]:
    fname = str(p)
    if p.is_dir():
        raise CSVFormatError(
            fname,
            None,
            None,
            "is a folder, not a CSV file; give the files in it (hsmmgmr.data.expand_demo_paths "
            "and the command line accept a folder: every *.csv in it, sorted)",
        )
    try:
        with open(p, newline="", encoding="utf-8-sig") as fh:
            return fh.read().splitlines()
    except FileNotFoundError:
        # the bare OSError text ('[Errno 2] ...') says neither what was expected nor where
        raise FileNotFoundError(f"no such file: {fname}") from None
    except UnicodeDecodeError as exc:
        raise CSVFormatError(fname, None, None, f"not a UTF-8 text file ({exc})") from None


def _parse(path) -> _Parsed:
    p = Path(path)
    fname = str(p)
    lines = _open_text(p)
    metadata: dict[str, str] = {}
    header = None
    header_row = 0
    delimiter = ","
    rows: list[tuple[int, list[str]]] = []
    blank = None  # line number of a blank line seen after the header
    for lineno, line in enumerate(lines, start=1):
        stripped = line.strip()
        if stripped.startswith("#"):
            m = _META.match(stripped)
            if m:
                metadata[m.group(1)] = m.group(2)
            continue
        if not stripped:
            # Blank lines before the header or at the end of the file are harmless.
            if header is not None and blank is None:
                blank = lineno
            continue
        if blank is not None:
            # A blank line between data rows is a truncated or hand-edited file: say so.
            raise CSVFormatError(
                fname,
                blank,
                "time",
                "blank line between data rows; remove it (every data row needs a 'time' value)",
            )
        if header is None:
            delimiter = _sniff_delimiter(line)
        cells = next(csv.reader([line], delimiter=delimiter))
        cells = [c.strip() for c in cells]
        if header is None:
            header, header_row = cells, lineno
        else:
            rows.append((lineno, cells))
    if header is None:
        raise CSVFormatError(
            fname,
            max(1, len(lines)),
            "time",
            "file is empty (no header row); the first non-comment line must be a header such "
            "as 'time,q1,...,q7'",
        )
    if delimiter != ",":
        _refuse_decimal_commas(fname, header, rows, delimiter)
    return _Parsed(fname, header, header_row, rows, metadata, delimiter)


def _refuse_decimal_commas(fname, header, rows, delimiter) -> None:
    for lineno, cells in rows:
        for i, cell in enumerate(cells):
            if _DECIMAL_COMMA.match(cell):
                col = header[i] if i < len(header) else f"column {i + 1}"
                sep = _DELIMITER_NAMES[delimiter]
                convert = "-e 's/,/./g' -e 's/;/,/g'" if delimiter == ";" else "-e 's/,/./g'"
                raise CSVFormatError(
                    fname,
                    lineno,
                    col,
                    f"the file looks {sep}-separated with decimal commas ({cell!r}); numbers "
                    "need a decimal point. Export it again with '.' as the decimal separator "
                    f"(a spreadsheet's locale or CSV export options), or convert it: "
                    f"sed {convert} {fname} > fixed.csv",
                )


@dataclass(frozen=True)
class _Layout:
    """Column indices of each signal group, validated against the schema."""

    time: int
    q: list[int]
    dq: list[int]
    k: list[int]
    force: list[int]
    emg: list[int]
    emg_names: tuple[str, ...]
    emg_kind: str
    extra: list[tuple[str, int]]

    @property
    def joint_cols(self) -> list[int]:
        return self.q + self.dq + self.k + self.force + [i for _, i in self.extra]


def _layout(parsed: _Parsed) -> _Layout:
    f, hr, header = parsed.path, parsed.header_row, parsed.header
    seen: dict[str, int] = {}
    for i, name in enumerate(header):
        label = name if name else f"column {i + 1}"
        if not name:
            raise CSVFormatError(
                f, hr, label, "empty column name in the header; name it or delete it"
            )
        if name in seen:
            raise CSVFormatError(
                f,
                hr,
                name,
                f"duplicated column name (columns {seen[name] + 1} and {i + 1}); "
                "every column must appear once",
            )
        seen[name] = i
    if "time" not in seen:
        raise CSVFormatError(
            f,
            hr,
            "time",
            "required column 'time' (seconds) is missing from the header"
            + _time_hint(header, parsed.delimiter),
        )
    _refuse_zero_based(f, hr, header)
    groups: dict[str, dict[int, int]] = {"q": {}, "dq": {}, "k": {}}
    force: dict[str, int] = {}
    emg: list[tuple[str, str, int]] = []
    extra: list[tuple[str, int]] = []
    for i, name in enumerate(header):
        if name == "time":
            continue
        m = _INDEXED.match(name)
        if m:
            groups[m.group(1)][int(m.group(2))] = i
        elif name in FORCE_COLUMNS:
            force[name] = i
        elif _is_emg_name(name):
            kind = "raw" if name.startswith(EMG_KINDS["raw"]) else "envelope"
            muscle = name[len(EMG_KINDS[kind]) :]
            if not muscle or not _NAME.match(muscle):
                raise CSVFormatError(
                    f,
                    hr,
                    name,
                    "EMG column needs a muscle name after the prefix, e.g. 'emg_biceps'",
                )
            emg.append((kind, muscle, i))
        else:
            if not _NAME.match(name):
                raise CSVFormatError(
                    f, hr, name, "column name may only use letters, digits, '_', '.', '-'"
                )
            meant = _reserved_lookalike(name, seen)
            if meant is not None:
                # 'K2' or 'Q1' would otherwise be read as an extra signal and the stiffness or
                # joint silently missing
                raise CSVFormatError(
                    f,
                    hr,
                    name,
                    f"did you mean {meant!r}? Column names are case-sensitive and reserved "
                    f"names have no separators or leading zeros; rename it to {meant!r} (or, if "
                    "it is an extra signal, to a name that does not look like a reserved one)",
                )
            extra.append((name, i))
    n = len(groups["q"])
    if n and sorted(groups["q"]) != list(range(1, n + 1)):
        missing = min(set(range(1, max(groups["q"]) + 1)) - set(groups["q"]))
        raise CSVFormatError(
            f,
            hr,
            f"q{missing}",
            f"joint columns must be q1..qn without gaps; q{missing} is missing",
        )
    for g, unit in (("dq", "rad/s"), ("k", "Nm/rad")):
        idx = groups[g]
        if idx and sorted(idx) != list(range(1, n + 1)):
            want = set(range(1, n + 1))
            have = set(idx)
            if have - want:
                bad = f"{g}{min(have - want)}"
                why = (
                    f"there are only {n} joint columns q1..q{n}" if n else "there are no q columns"
                )
            else:
                bad = f"{g}{min(want - have)}"
                why = f"{g} columns must cover every joint q1..q{n}"
            raise CSVFormatError(f, hr, bad, f"{why}; give {g}1..{g}{n} ({unit}) or none of them")
    if force and len(force) != 3:
        missing = [c for c in FORCE_COLUMNS if c not in force][0]
        raise CSVFormatError(
            f, hr, missing, "force columns come as a triple fx,fy,fz (N); add the missing one"
        )
    kinds = {kind for kind, _, _ in emg}
    if len(kinds) > 1:
        first_env = next(name for name in header if name.startswith(EMG_KINDS["envelope"]))
        raise CSVFormatError(
            f,
            hr,
            first_env,
            "a file holds either raw EMG (emg_*) or envelopes (env_*), not both; "
            "split it into two files",
        )
    return _Layout(
        time=seen["time"],
        q=[groups["q"][j] for j in range(1, n + 1)],
        dq=[groups["dq"][j] for j in range(1, n + 1)] if groups["dq"] else [],
        k=[groups["k"][j] for j in range(1, n + 1)] if groups["k"] else [],
        force=[force[c] for c in FORCE_COLUMNS] if force else [],
        emg=[i for _, _, i in emg],
        emg_names=tuple(m for _, m, _ in emg),
        emg_kind=next(iter(kinds)) if kinds else "raw",
        extra=extra,
    )


_NUMBERED = re.compile(r"^(q|dq|k)(0|[1-9][0-9]*)$")


def _refuse_zero_based(f: str, hr: int, header: Sequence[str]) -> None:
    """Refuse ``q0`` (``dq0``, ``k0``): joints numbered from 0 would otherwise build a skill
    with one joint too few and keep ``q0`` as an extra signal, without a word."""
    for g in ("q", "dq", "k"):
        nums = sorted(
            int(m.group(2)) for m in map(_NUMBERED.match, header) if m and m.group(1) == g
        )
        if nums and nums[0] == 0:
            n = nums[-1] + 1
            raise CSVFormatError(
                f,
                hr,
                f"{g}0",
                f"joint columns are numbered from 1: did you mean {g}1..{g}{n}? Rename "
                f"{g}0..{g}{n - 1} to {g}1..{g}{n} (and the dq/k columns alike)",
            )


_LOOKALIKE = re.compile(r"^(q|dq|k)[_\-. ]?0*([1-9][0-9]*)$")


def _reserved_lookalike(name: str, header: Mapping[str, int]) -> str | None:
    """The reserved column a non-reserved ``name`` stands for ('K2' -> 'k2', 'q_01' -> 'q1',
    'Time' -> 'time', 'EMG_biceps' -> 'emg_biceps'), or None; None too when that column is
    in the header already (then ``name`` is a separate signal)."""
    low = name.lower()
    m = _LOOKALIKE.match(low)
    if m:
        meant = m.group(1) + m.group(2)
    elif low in ("time", *FORCE_COLUMNS):
        meant = low
    elif low.startswith(tuple(EMG_KINDS.values())) and len(name) > 4:
        meant = low[:4] + name[4:]
    else:
        return None
    return None if meant == name or meant in header else meant


def _time_hint(header: Sequence[str], delimiter: str) -> str:
    """'; did you mean ...' for a header without 'time' (case-insensitive close matches)."""
    if len(header) == 1 and delimiter == ",":
        for sep in ";\t ":
            if sep in header[0]:
                return (
                    f"; the header is one column {header[0]!r}: is the file separated by "
                    f"{_DELIMITER_NAMES.get(sep, repr(sep))} instead of ','?"
                )
    lower = {n.lower(): n for n in header if n}
    close = difflib.get_close_matches("time", list(lower), n=1, cutoff=0.6)
    if not close:
        return "; the first column is usually 'time' (s)"
    found = lower[close[0]]
    if close[0] == "time":
        return f"; found {found!r}: did you mean 'time'? (names are case-sensitive)"
    return f"; found {found!r}: did you mean 'time'? (rename the column)"


def _cell(f: str, lineno: int, name: str, text: str) -> float:
    if _NUMBER.match(text):
        val = float(text)
        if math.isfinite(val):
            return val
        raise CSVFormatError(f, lineno, name, f"value {text!r} overflows float64")
    if _NONFINITE.match(text):
        raise CSVFormatError(
            f,
            lineno,
            name,
            f"non-finite value {text!r}; leave the cell empty when a stream has no sample at this "
            "time, or interpolate the gap",
        )
    raise CSVFormatError(
        f, lineno, name, f"non-numeric value {text!r}; cells must be plain decimal numbers"
    )


def _read_streams(path):
    """Parse and validate a file; return (parsed, layout, joint arrays, emg arrays)."""
    parsed = _parse(path)
    lay = _layout(parsed)
    f, header = parsed.path, parsed.header
    ncol = len(header)
    jcols, ecols = lay.joint_cols, lay.emg
    jt, jv, et, ev = [], [], [], []
    jrows, erows = [], []  # line numbers of the joint / EMG samples, for the messages
    prev_t, prev_row = -math.inf, None
    for lineno, cells in parsed.rows:
        if len(cells) != ncol:
            if len(cells) < ncol:
                col = header[len(cells)]
                why = (
                    f"row has {len(cells)} cells but the header has {ncol}; "
                    f"column {col!r} and after are missing"
                )
            else:
                col = f"column {ncol + 1}"
                why = f"row has {len(cells)} cells but the header has only {ncol} columns"
                raise CSVFormatError(f, lineno, col, why + "; remove the extra cells or name them")
            raise CSVFormatError(
                f, lineno, col, why + "; write an empty cell (',,') where a stream has no sample"
            )
        ttext = cells[lay.time]
        if not ttext:
            raise CSVFormatError(f, lineno, "time", "empty time cell; every row needs a time (s)")
        t = _cell(f, lineno, "time", ttext)
        if t <= prev_t:
            raise CSVFormatError(
                f,
                lineno,
                "time",
                f"time {t!r} is not greater than {prev_t!r} on row {prev_row}; rows must be sorted "
                "by time with each timestamp once (put joint and EMG samples of the same instant "
                "on one row)",
            )
        prev_t, prev_row = t, lineno
        filled = False
        for cols, times, values, lines, what in (
            (jcols, jt, jv, jrows, "joint"),
            (ecols, et, ev, erows, "EMG"),
        ):
            if not cols:
                continue
            present = [bool(cells[i]) for i in cols]
            if all(present):
                values.append([_cell(f, lineno, header[i], cells[i]) for i in cols])
                times.append(t)
                lines.append(lineno)
                filled = True
            elif any(present):
                i = cols[present.index(False)]
                raise CSVFormatError(
                    f,
                    lineno,
                    header[i],
                    f"empty cell in a {what} sample; the {what} cells of a row are either all "
                    "filled or all empty",
                )
        if not filled:
            col = header[(jcols or ecols or [lay.time])[0]]
            raise CSVFormatError(
                f, lineno, col, "row has a time but no samples; fill its cells or delete the row"
            )
    return (
        parsed,
        lay,
        (np.array(jt), np.array(jv), np.array(jrows, dtype=int)),
        (np.array(et), np.array(ev), np.array(erows, dtype=int)),
    )


def read_demo(path: str | PathLike) -> Demonstration:
    """Read and validate one demonstration CSV.

    Parameters
    ----------
    path : str or path-like
        A file following ``docs/data.md``.

    Returns
    -------
    Demonstration
        Joint stream (time, q, dq, k, force, extra) and EMG stream (emg_time, emg) split from the
        union-of-timestamps rows.

    Raises
    ------
    CSVFormatError
        The file breaks the schema; the message names the file, row and column. An EMG-only file
        (no ``q`` columns) is refused with a pointer to :func:`read_emg_recording`.
    FileNotFoundError
        No such file.
    """
    return _read_demo(path)[0]


def _read_demo(path) -> tuple[Demonstration, np.ndarray, np.ndarray]:
    """:func:`read_demo` and the line numbers of its joint and EMG samples (for messages)."""
    parsed, lay, (jt, jv, jrows), (et, ev, erows) = _read_streams(path)
    f = parsed.path
    if not lay.q:
        raise CSVFormatError(
            f,
            parsed.header_row,
            "q1",
            "no joint columns q1..qn; a demonstration needs them (an EMG-only calibration "
            "recording is read with hsmmgmr.data.read_emg_recording)",
        )
    if jt.size == 0:
        raise CSVFormatError(
            f, parsed.header_row + 1, "q1", "no joint samples (no row with q1..qn filled)"
        )
    if lay.emg and et.size == 0:
        raise CSVFormatError(
            f,
            parsed.header_row + 1,
            parsed.header[lay.emg[0]],
            "EMG columns are declared but no row has EMG values; fill them or drop the columns",
        )
    o = 0
    arrays = {}
    for name, cols in (("q", lay.q), ("dq", lay.dq), ("k", lay.k), ("force", lay.force)):
        arrays[name] = jv[:, o : o + len(cols)] if cols else None
        o += len(cols)
    extra = {name: jv[:, o + j] for j, (name, _) in enumerate(lay.extra)}
    if arrays["k"] is not None:
        check_stiffness(arrays["k"], f, jrows)
    _warn_time_unit(f, "time", jt)
    if lay.emg:
        _warn_time_unit(f, "time", et, "EMG ")
    _warn_angle_unit(f, arrays["q"])
    demo = Demonstration(
        time=jt,
        q=arrays["q"],
        dq=arrays["dq"],
        k=arrays["k"],
        force=arrays["force"],
        emg=ev if lay.emg else None,
        emg_time=et if lay.emg else None,
        emg_columns=lay.emg_names,
        emg_kind=lay.emg_kind,
        extra=extra,
        path=f,
        metadata=parsed.metadata,
    )
    return demo, jrows, erows


def read_demos(paths: Iterable[str | PathLike]) -> list[Demonstration]:
    """Read several demonstrations and check they are mutually consistent.

    Parameters
    ----------
    paths : iterable of str or path-like
        Demonstration files (at least one).

    Returns
    -------
    list of Demonstration, in the order given.

    Raises
    ------
    CSVFormatError
        A file is malformed, or its columns differ from the first file's (number of joints,
        presence of dq/k/force, EMG channels and kind): the message names the differing file.
    ValueError
        ``paths`` is empty or a single string (pass a list).
    """
    if isinstance(paths, (str, bytes, PathLike)):
        raise ValueError("read_demos expects a list of paths; use read_demo for a single file")
    demos = [read_demo(p) for p in paths]
    if not demos:
        raise ValueError("read_demos needs at least one path")
    _check_consistent(demos)
    return demos


def read_demos_for_fit(
    paths: Iterable[str | PathLike], allow_gaps: bool = False
) -> list[Demonstration]:
    """:func:`read_demos`, and refuse what :func:`fit_problems` finds (what ``hsmmgmr fit``
    reads its demonstrations with).

    Parameters
    ----------
    paths : demonstration files (at least one, each once).
    allow_gaps : accept time gaps longer than :data:`GAP_FACTOR` median steps.

    Returns
    -------
    list of Demonstration, in the order given.

    Raises
    ------
    CSVFormatError
        As :func:`read_demos`, or the first problem of :func:`fit_problems`. A
        :class:`DataWarning` of reading that became the refusal (time in ms) is not repeated
        as a warning; the other warnings are emitted.
    """
    if isinstance(paths, (str, bytes, PathLike)):
        raise ValueError("read_demos_for_fit expects a list of paths")
    paths = list(paths)
    _refuse_repeats(paths)
    if not paths:
        raise ValueError("read_demos_for_fit needs at least one path")
    demos = []
    for p in paths:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", DataWarning)
            demo, rows, emg_rows = _read_demo(p)
        problems = fit_problems(demo, rows, emg_rows, allow_gaps=allow_gaps)
        said = {str(e) for e in problems}
        for w in caught:
            if str(w.message) not in said:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if problems:
            raise problems[0]
        demos.append(demo)
    _check_consistent(demos)
    return demos


def _refuse_repeats(paths: Sequence[str | PathLike]) -> None:
    """Refuse a file given more than once: it would count as several demonstrations."""
    keys = [os.path.realpath(p) for p in paths]
    for key in keys:
        if keys.count(key) > 1:
            given = (str(p) for p, k in zip(paths, keys, strict=True) if k == key)
            names = list(dict.fromkeys(given))
            n = keys.count(key)
            also = f" (as {' and '.join(names)})" if len(names) > 1 else ""
            raise ValueError(
                f"{names[0]}: the same demonstration file is given {n} times{also}; it would "
                f"count as {n} demonstrations: give each file once (a folder already includes "
                "every *.csv in it)"
            )


def _check_consistent(demos: Sequence[Demonstration]) -> None:
    ref = demos[0]

    def signature(d: Demonstration):
        return {
            "joints": d.n_joints,
            "dq": d.dq is not None,
            "k": d.k is not None,
            "force": d.force is not None,
            "emg": (d.emg_kind, d.emg_columns) if d.has_emg else None,
        }

    sref = signature(ref)
    for d in demos[1:]:
        s = signature(d)
        for key in sref:
            if s[key] != sref[key]:
                raise CSVFormatError(
                    d.path,
                    None,
                    None,
                    f"columns differ from {ref.path}: {key} is {s[key]!r} here but "
                    f"{sref[key]!r} there; all demonstrations of one task need the same columns",
                )


def read_emg_recording(path: str | PathLike) -> EMGRecording:
    """Read the EMG stream of a file (an EMG-only calibration recording, or a demonstration).

    Parameters
    ----------
    path : str or path-like
        A file following ``docs/data.md`` with ``emg_*`` or ``env_*`` columns. Joint columns, if
        any, are validated and ignored.

    Returns
    -------
    EMGRecording

    Raises
    ------
    CSVFormatError
        Malformed file, or no EMG columns / samples.
    """
    parsed, lay, _, (et, ev, _) = _read_streams(path)
    if not lay.emg:
        raise CSVFormatError(
            parsed.path,
            parsed.header_row,
            "emg_<muscle>",
            "no EMG columns; an EMG recording needs emg_<muscle> (raw) or env_<muscle> columns",
        )
    if et.size == 0:
        raise CSVFormatError(
            parsed.path,
            parsed.header_row + 1,
            parsed.header[lay.emg[0]],
            "EMG columns are declared but no row has EMG values",
        )
    _warn_time_unit(parsed.path, "time", et, "EMG ")
    return EMGRecording(et, ev, lay.emg_names, lay.emg_kind, parsed.path, parsed.metadata)


# ----------------------------------------------------------------------------- plausibility

#: A median sample interval above this [s] (below 10 Hz) is taken for a unit mistake.
MAX_PLAUSIBLE_DT_S = 0.1
#: Joint angles beyond this [rad] in magnitude are taken for degrees.
MAX_PLAUSIBLE_ANGLE_RAD = 2.0 * math.pi


#: A step between two samples of a stream larger than this multiple of the stream's median
#: step is a dropout: ``hsmmgmr fit`` refuses the recording unless ``--allow-gaps``.
GAP_FACTOR = 10.0
#: A single sample whose steps to both neighbours go in opposite directions and are both larger
#: than this multiple of the largest step anywhere else in the recording is a spike.
SPIKE_FACTOR = 5.0
#: A recording whose joints all stay within this range [rad] (peak to peak) never moves.
MIN_MOTION_RAD = 1e-6
#: Largest magnitude of a value fit accepts. Beyond it a value is no measurement in the
#: schema's units (rad, rad/s, Nm/rad, N, s; even a UNIX time in s is 1.7e9) but an export
#: error, and the squares and products of the models' statistics overflow float64. The reader
#: itself keeps every finite float64 (exact round trip).
MAX_ABS_VALUE = 1e15


def _time_unit_problem(
    file: str, column: str, t: np.ndarray, stream: str = ""
) -> CSVFormatError | None:
    """The time-unit mistake (ms given as s) of a stream, or None. A warning when reading, an
    error for fit: at that rate the models would be trained on a handful of samples per
    second of motion, over minutes."""
    if t.size < 2:
        return None
    dt = float(np.median(np.diff(t)))
    if dt > MAX_PLAUSIBLE_DT_S:
        return CSVFormatError(
            file,
            None,
            column,
            f"the {stream}samples are {dt:g} apart (median), i.e. {1.0 / dt:.3g} Hz; time in "
            "ms? 'time' must be in seconds (divide by 1000 if it is in milliseconds)",
        )
    return None


def _warn_time_unit(file: str, column: str, t: np.ndarray, stream: str = "") -> None:
    err = _time_unit_problem(file, column, t, stream)
    if err is not None:
        warnings.warn(DataWarning(str(err)), stacklevel=3)


def _warn_angle_unit(file: str, q: np.ndarray) -> None:
    peak = np.max(np.abs(q), axis=0)
    bad = np.flatnonzero(peak > MAX_PLAUSIBLE_ANGLE_RAD)
    if bad.size:
        others = "".join(f", 'q{j + 1}' ({peak[j]:.4g})" for j in bad[1:])
        warnings.warn(
            DataWarning(
                f"{file}, column 'q{bad[0] + 1}': |q| reaches {peak[bad[0]]:.4g} rad, more "
                f"than 2*pi{' (also ' + others[2:] + ')' if others else ''}; degrees? joint "
                "angles must be in radians (multiply degrees by pi/180)"
            ),
            stacklevel=3,
        )


def _row(rows: np.ndarray | None, i: int) -> int | None:
    return None if rows is None or i >= len(rows) else int(rows[i])


def _where(rows: np.ndarray | None, i: int, t: np.ndarray) -> str:
    r = _row(rows, i)
    return f"row {r}" if r is not None else f"sample {i}, t={t[i]:.6g} s"


def check_stiffness(k: np.ndarray, source: str, rows: np.ndarray | None = None) -> None:
    """Refuse a stiffness that is not > 0, naming the source, the row and the column.

    Parameters
    ----------
    k : (T, n) joint stiffness [Nm/rad].
    source : the file (or ``"demo 3"``) it belongs to, named in the message.
    rows : (T,) line numbers of the samples in the file, if it was read from one.

    Raises
    ------
    CSVFormatError
        A cell is zero or negative: one demonstration with a negative stiffness drags the
        learned profile down (the policies then command a stiffness nobody demonstrated), and
        a negative stiffness pushes the arm away from its reference.
    """
    k = np.asarray(k, dtype=np.float64)
    k = k[:, None] if k.ndim == 1 else k  # (T,): one joint
    bad = ~(k > 0)
    if not np.any(bad):
        return
    i, j = (int(v) for v in np.argwhere(bad)[0])
    n_bad = int(np.count_nonzero(bad))
    where = "" if _row(rows, i) is not None else f" at sample {i}"
    raise CSVFormatError(
        source,
        _row(rows, i),
        f"k{j + 1}",
        f"stiffness {float(k[i, j])!r} Nm/rad{where} is not > 0 ({n_bad} such value"
        f"{'s' if n_bad > 1 else ''} in k1..k{k.shape[1]}); joint stiffness must be positive: "
        "fix the k columns (a sign or unit error?), or drop them and derive the stiffness from "
        "the EMG (--stiffness-from-emg)",
    )


def fit_problems(
    demo: Demonstration,
    rows: np.ndarray | None = None,
    emg_rows: np.ndarray | None = None,
    allow_gaps: bool = False,
) -> list[CSVFormatError]:
    """Why ``hsmmgmr fit`` refuses a demonstration that reads without error.

    The one place of these rules: ``hsmmgmr fit`` raises the first, ``hsmmgmr check`` (and
    :func:`describe_demo`) report them all with the same messages.

    Parameters
    ----------
    demo : a demonstration (``demo.path`` is named in the messages).
    rows, emg_rows : line numbers of its joint / EMG samples in the file, if read from one
        (the messages then name rows; else sample indices and times).
    allow_gaps : accept time gaps (``--allow-gaps``).

    Returns
    -------
    list of CSVFormatError, in this order, each naming the file, row and column and the fix:

    * a value beyond :data:`MAX_ABS_VALUE` (``1e300``; reported alone);
    * fewer than 2 joint samples (nothing moves in time);
    * a stream sampled slower than 10 Hz (median; time in ms taken for s: a warning of
      :func:`read_demo`, a refusal here); the gap test is skipped for that stream;
    * unless ``allow_gaps``: a step between two samples of a stream larger than
      :data:`GAP_FACTOR` times its median step (a dropout: the models would be trained on a
      straight line across it, and the reproduction would last as long);
    * no joint moves by more than :data:`MIN_MOTION_RAD` (a recording at rest);
    * a one-sample spike in a joint column (:data:`SPIKE_FACTOR`): the speed it implies would
      make the rest trimming of :class:`hsmmgmr.skill.Skill` take all the real motion for rest.
    """
    f = demo.path or "demonstration"
    T = demo.n_samples
    huge = _huge_problem(f, demo, rows, emg_rows)
    if huge is not None:
        return [huge]  # every other test would measure the bad value
    if T < 2:
        return [
            CSVFormatError(
                f,
                _row(rows, 0),
                "time",
                "the file has only 1 joint sample (one row with q1..qn filled); a demonstration "
                "is a motion over time: record at least as many samples as the model has states, "
                "in practice a few hundred",
            )
        ]
    out = []
    for t, r, stream in ((demo.time, rows, ""), (demo.emg_time, emg_rows, "EMG ")):
        if t is None:
            continue
        err = _time_unit_problem(f, "time", t, stream)
        if err is not None:
            out.append(err)
        elif not allow_gaps:
            err = _gap_problem(f, t, r, stream)
            if err is not None:
                out.append(err)
    q = demo.q
    if float(np.max(np.ptp(q, axis=0))) <= MIN_MOTION_RAD:
        out.append(
            CSVFormatError(
                f,
                None,
                "q1",
                f"no joint moves: q1..q{demo.n_joints} stay within {MIN_MOTION_RAD:g} rad over all "
                f"{T} samples; a recording of the arm at rest teaches no motion (are the q "
                "columns the measured angles? was the recorder connected?)",
            )
        )
    else:
        err = _spike_problem(f, demo.time, q, rows)
        if err is not None:
            out.append(err)
    return out


def _huge_problem(file: str, demo: Demonstration, rows, emg_rows) -> CSVFormatError | None:
    n = demo.n_joints
    groups = [("time", demo.time[:, None], ["time"], rows)]
    for g in ("q", "dq", "k"):
        if getattr(demo, g) is not None:
            groups.append((g, getattr(demo, g), [f"{g}{j}" for j in range(1, n + 1)], rows))
    if demo.force is not None:
        groups.append(("force", demo.force, list(FORCE_COLUMNS), rows))
    for name, v in demo.extra.items():
        groups.append((name, v[:, None], [name], rows))
    if demo.emg is not None:
        prefix = EMG_KINDS[demo.emg_kind]
        groups.append(("emg_time", demo.emg_time[:, None], ["time"], emg_rows))
        groups.append(("emg", demo.emg, [prefix + c for c in demo.emg_columns], emg_rows))
    for _, arr, names, r in groups:
        bad = np.abs(arr) > MAX_ABS_VALUE
        if np.any(bad):
            i, j = (int(v) for v in np.argwhere(bad)[0])
            where = "" if _row(r, i) is not None else f" at sample {i}"
            return CSVFormatError(
                file,
                _row(r, i),
                names[j],
                f"value {float(arr[i, j])!r}{where} is beyond +-{MAX_ABS_VALUE:.0e}, the largest "
                "magnitude fit accepts (the units are rad, rad/s, Nm/rad, N and s): fix the "
                "cell or the export",
            )
    return None


def _gap_problem(file: str, t: np.ndarray, rows, stream: str) -> CSVFormatError | None:
    if t.size < 3:
        return None
    d = np.diff(t)
    med = float(np.median(d))
    big = np.flatnonzero(d > GAP_FACTOR * med)
    if not big.size:
        return None
    i = int(big[np.argmax(d[big])])
    more = f" ({big.size - 1} more such gaps)" if big.size > 1 else ""
    return CSVFormatError(
        file,
        _row(rows, i + 1),
        "time",
        f"a gap of {d[i]:.4g} s in the {stream or 'joint '}samples, from t={t[i]:.6g} s "
        f"({_where(rows, i, t)}) to t={t[i + 1]:.6g} s: {d[i] / med:.3g} times the median step "
        f"{med:.3g} s, more than the {GAP_FACTOR:g} x fit accepts{more} (a dropout: the models "
        "would learn a straight line across it and the reproduction would last as long); cut "
        "the recording at the gap, or pass --allow-gaps (allow_gaps=True) to train on it anyway",
    )


def _spike_problem(file: str, t: np.ndarray, q: np.ndarray, rows) -> CSVFormatError | None:
    if q.shape[0] < 3:
        return None
    d = np.diff(q, axis=0)
    into, out_of = d[:-1], d[1:]  # steps into and out of samples 1..T-2
    size = np.where(into * out_of < 0, np.minimum(np.abs(into), np.abs(out_of)), 0.0)
    i, j = (int(v) for v in np.unravel_index(np.argmax(size), size.shape))
    if size[i, j] == 0.0:
        return None
    rest = np.abs(d)
    rest[i : i + 2] = 0.0  # the two steps of the candidate sample, in every joint
    ref = float(rest.max())
    if not size[i, j] > SPIKE_FACTOR * ref:
        return None
    s = i + 1  # the spiking sample
    return CSVFormatError(
        file,
        _row(rows, s),
        f"q{j + 1}",
        f"a one-sample spike: q{j + 1} jumps by {into[i, j]:+.4g} rad from the previous sample "
        f"and back by {out_of[i, j]:+.4g} rad at the next, more than {SPIKE_FACTOR:g} times the "
        f"largest step anywhere else in the recording ({ref:.3g} rad); fix or delete "
        f"{_where(rows, s, t)} (a recorder glitch?)",
    )


# ----------------------------------------------------------------------------- calibration

CALIBRATION_KINDS = ("rest", "mvc")


def read_calibration(
    path: str | PathLike, kind: str = "rest", channels: Sequence[str] | None = None
) -> EMGRecording:
    """Read an EMG-only calibration recording (rest or MVC) and refuse anything else.

    Parameters
    ----------
    path : str or path-like
        A file with ``time`` and raw ``emg_<muscle>`` columns only (``docs/data.md``,
        "Calibration recordings").
    kind : {"rest", "mvc"}
        What the file is given as; used in the messages, and checked against a ``# kind=...``
        metadata line when the file has one (the simulated teacher writes it).
    channels : sequence of str, optional
        Muscle names to keep, in this order (``("biceps", "triceps")``); None keeps all.

    Returns
    -------
    EMGRecording
        ``time`` (Te,) s, ``emg`` (Te, C) raw sEMG, ``emg_columns`` the muscle names.

    Raises
    ------
    CSVFormatError
        The file is malformed; it has joint columns (a demonstration given as a calibration);
        its EMG are envelopes; its metadata says the other kind (files swapped); a channel of
        ``channels`` is missing. The message names the file (and the column).
    ValueError
        ``kind`` is not "rest" or "mvc".
    """
    if kind not in CALIBRATION_KINDS:
        raise ValueError(f"kind must be one of {CALIBRATION_KINDS}, got {kind!r}")
    parsed, lay, _, (et, ev, _) = _read_streams(path)
    f, hr = parsed.path, parsed.header_row
    what = f"the {'MVC' if kind == 'mvc' else 'rest'} calibration recording"
    if lay.joint_cols:
        first = parsed.header[lay.joint_cols[0]]
        looks = (
            f"a demonstration (joint columns q1..q{len(lay.q)})"
            if lay.q
            else "more than an EMG recording"
        )
        raise CSVFormatError(
            f,
            hr,
            first,
            f"given as {what}, but this file is {looks}; a calibration recording holds only "
            "'time' and raw emg_<muscle> columns (check the --calibration-rest / "
            "--calibration-mvc file names)",
        )
    if not lay.emg:
        raise CSVFormatError(
            f, hr, "emg_<muscle>", f"no EMG columns; {what} needs raw emg_<muscle> columns"
        )
    if lay.emg_kind != "raw":
        raise CSVFormatError(
            f,
            hr,
            parsed.header[lay.emg[0]],
            f"{what} must hold raw sEMG (emg_<muscle>), not envelopes (env_*): the "
            "calibration levels are measured with the envelope settings of the stiffness mapping",
        )
    said = parsed.metadata.get("kind", "").strip().lower()
    if said in CALIBRATION_KINDS and said != kind:
        raise CSVFormatError(
            f,
            None,
            None,
            f"given as {what}, but its metadata says kind={said}: are the rest and MVC files "
            "swapped?",
        )
    if et.size == 0:
        raise CSVFormatError(
            f, hr + 1, parsed.header[lay.emg[0]], f"{what} has EMG columns but no EMG values"
        )
    _warn_time_unit(f, "time", et, "EMG ")
    rec = EMGRecording(et, ev, lay.emg_names, "raw", f, parsed.metadata)
    if channels is None:
        return rec
    names = list(channels)
    missing = [c for c in names if c not in rec.emg_columns]
    if missing:
        raise CSVFormatError(
            f,
            hr,
            EMG_KINDS["raw"] + missing[0],
            f"{what} has no channel {missing[0]!r}; its channels are {list(rec.emg_columns)}",
        )
    idx = [rec.emg_columns.index(c) for c in names]
    return EMGRecording(rec.time, rec.emg[:, idx], tuple(names), "raw", f, rec.metadata)


def emg_rms(recording: EMGRecording) -> np.ndarray:
    """(C,) root-mean-square of each channel after removing its mean (sensor units): the
    amplitude of the raw sEMG, the level a rest/MVC swap is checked with."""
    x = recording.emg - recording.emg.mean(axis=0)
    return np.sqrt(np.mean(x * x, axis=0))


def check_calibration(rest: EMGRecording, mvc: EMGRecording) -> None:
    """Check that a rest and an MVC recording belong together, naming the file and channel.

    Parameters
    ----------
    rest, mvc : EMGRecording
        From :func:`read_calibration` (raw sEMG).

    Raises
    ------
    ValueError
        The channel names differ; the sampling rates differ by more than 1 %; or on a channel
        the MVC recording is not louder than the rest recording (RMS of the mean-removed raw
        signal, :func:`emg_rms`): files swapped, or no contraction on that channel. The message
        names both files and the channel by its name.
    """
    rf, mf = rest.path or "rest recording", mvc.path or "MVC recording"
    if set(rest.emg_columns) != set(mvc.emg_columns):
        only = sorted(set(rest.emg_columns) ^ set(mvc.emg_columns))[0]
        where = rf if only in rest.emg_columns else mf
        raise ValueError(
            f"channel {only!r} is only in {where}: rest ({rf}) has {list(rest.emg_columns)}, "
            f"MVC ({mf}) has {list(mvc.emg_columns)}; record both with the same channels"
        )
    rates = [_median_rate(r.time) for r in (rest, mvc)]
    if None not in rates and abs(rates[0] - rates[1]) > 0.01 * rates[0]:
        raise ValueError(
            f"the rest recording {rf} is sampled at {rates[0]:.4g} Hz but the MVC recording "
            f"{mf} at {rates[1]:.4g} Hz; record both at the demonstrations' EMG rate"
        )
    r_rms = dict(zip(rest.emg_columns, emg_rms(rest), strict=True))
    m_rms = dict(zip(mvc.emg_columns, emg_rms(mvc), strict=True))
    for c in rest.emg_columns:
        if not m_rms[c] > r_rms[c]:
            raise ValueError(
                f"channel {c!r}: the MVC recording {mf} (RMS {m_rms[c]:.4g}) is not louder than "
                f"the rest recording {rf} (RMS {r_rms[c]:.4g}); are the rest and MVC files "
                "swapped? Otherwise the MVC shows no contraction on this channel (electrode "
                "placement, channel order)"
            )


def _median_rate(t: np.ndarray) -> float | None:
    return 1.0 / float(np.median(np.diff(t))) if t.size > 1 else None


# ----------------------------------------------------------------------------- paths, summary


def expand_demo_paths(paths: Sequence[str | PathLike]) -> list[Path]:
    """Demonstration files from command-line arguments: files, and folders (every ``*.csv``
    in the folder, sorted by name), in the order given.

    Parameters
    ----------
    paths : sequence of str or path-like
        Files or folders (at least one).

    Returns
    -------
    list of Path

    Raises
    ------
    ValueError
        ``paths`` is empty or a single string; a folder holds no ``*.csv`` ("no CSV files in
        DIR"); a path does not exist ("no such file: X", with a note when it is an unexpanded
        shell pattern such as ``emptydir/*.csv``); a file is given more than once (directly, by
        a link, or in a folder also given).
    """
    if isinstance(paths, (str, bytes, PathLike)):
        raise ValueError("expand_demo_paths expects a list of paths, got a single path")
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found = sorted(c for c in p.iterdir() if c.suffix.lower() == ".csv" and c.is_file())
            if not found:
                raise ValueError(f"no CSV files in {p}")
            out.extend(found)
        elif p.is_file():
            out.append(p)
        elif any(ch in str(raw) for ch in "*?["):
            # the shell passes a pattern that matched nothing through unchanged
            folder = p.parent
            if folder.is_dir():
                raise ValueError(f"no CSV files in {folder} (nothing matches {str(raw)!r})")
            raise ValueError(f"no such file: {raw} (a pattern that matches nothing)")
        else:
            raise ValueError(f"no such file: {raw}")
    if not out:
        raise ValueError("no demonstration files given")
    _refuse_repeats(out)
    return out


def describe_demo(path: str | PathLike, allow_gaps: bool = False) -> dict:
    """Validate one demonstration file and summarise what it holds (for ``hsmmgmr check``).

    Parameters
    ----------
    path : str or path-like
    allow_gaps : as ``hsmmgmr fit --allow-gaps`` (time gaps are not refused).

    Returns
    -------
    dict with
        ``path`` (str), ``joints`` (n), ``samples`` (T, joint samples), ``rate_hz`` (joint
        rate, 1 / median interval; None with one sample), ``duration_s``, ``columns`` (header,
        in file order), ``delimiter``, ``has_dq``, ``has_k``, ``has_force``, ``extra`` (names),
        ``emg_channels`` (muscle names), ``emg_kind`` (None without EMG), ``emg_samples``,
        ``emg_rate_hz``, ``metadata``, ``refusals``: the messages with which ``hsmmgmr fit``
        refuses the file (:func:`fit_problems`; a file that cannot be read at all raises
        instead), and ``warnings``: the other :class:`DataWarning` messages of reading it
        (recorded here, not re-emitted).

    Raises
    ------
    CSVFormatError, FileNotFoundError
        As :func:`read_demo`.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DataWarning)
        demo, rows, emg_rows = _read_demo(path)
    refusals = [str(e) for e in fit_problems(demo, rows, emg_rows, allow_gaps=allow_gaps)]
    notes = [
        str(w.message)
        for w in caught
        if issubclass(w.category, DataWarning) and str(w.message) not in refusals
    ]
    for w in caught:
        if not issubclass(w.category, DataWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    parsed = _parse(path)
    return {
        "path": str(demo.path),
        "joints": demo.n_joints,
        "samples": demo.n_samples,
        "rate_hz": _median_rate(demo.time),
        "duration_s": demo.duration,
        "columns": list(parsed.header),
        "delimiter": parsed.delimiter,
        "has_dq": demo.dq is not None,
        "has_k": demo.k is not None,
        "has_force": demo.force is not None,
        "extra": list(demo.extra),
        "emg_channels": list(demo.emg_columns),
        "emg_kind": demo.emg_kind if demo.has_emg else None,
        "emg_samples": 0 if demo.emg_time is None else int(demo.emg_time.size),
        "emg_rate_hz": None if demo.emg_time is None else _median_rate(demo.emg_time),
        "metadata": dict(demo.metadata),
        "refusals": refusals,
        "warnings": notes,
    }


# ----------------------------------------------------------------------------- writing


def _fmt(x: float) -> str:
    # repr() of a Python float is the shortest string that reads back to the same double
    # (exact round trip, like '%.17g' but without the noise digits).
    return repr(float(x))


def _write_rows(
    path,
    metadata: Mapping[str, str],
    joint_header: list[str],
    jt: np.ndarray | None,
    jv: np.ndarray | None,
    emg_header: list[str],
    et: np.ndarray | None,
    ev: np.ndarray | None,
) -> None:
    times = [a for a in (jt, et) if a is not None]
    allt = np.unique(np.concatenate(times)) if times else np.empty(0)
    ji = np.searchsorted(jt, allt) if jt is not None else None
    ei = np.searchsorted(et, allt) if et is not None else None
    nj, ne = len(joint_header), len(emg_header)
    lines = [f"# {k}={v}" for k, v in metadata.items()]
    lines.append(",".join(["time", *joint_header, *emg_header]))
    for r, t in enumerate(allt):
        cells = [_fmt(t)]
        if nj:
            i = ji[r]
            if i < jt.size and jt[i] == t:
                cells.extend(_fmt(v) for v in jv[i])
            else:
                cells.extend([""] * nj)
        if ne:
            i = ei[r]
            if i < et.size and et[i] == t:
                cells.extend(_fmt(v) for v in ev[i])
            else:
                cells.extend([""] * ne)
        lines.append(",".join(cells))
    # atomic: a write that fails part-way leaves the previous file as it was
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")


def write_demo(path: str | PathLike, demo: Demonstration) -> None:
    """Write a demonstration as CSV (schema of ``docs/data.md``), exact on read-back.

    Floats are written with the shortest repr that parses back to the same float64, so
    ``read_demo(path)`` returns identical arrays. Rows are the sorted union of the joint and EMG
    timestamps; a stream without a sample at a row's time leaves its cells empty.

    Parameters
    ----------
    path : str or path-like
        Output file (replaced atomically: if writing fails, the previous file is intact and
        :class:`hsmmgmr._atomic.WriteError` is raised; its folder must exist).
    demo : Demonstration
    """
    if not isinstance(demo, Demonstration):
        raise TypeError(f"demo must be a Demonstration, got {type(demo).__name__}")
    n = demo.n_joints
    header = [f"q{j}" for j in range(1, n + 1)]
    blocks = [demo.q]
    if demo.dq is not None:
        header += [f"dq{j}" for j in range(1, n + 1)]
        blocks.append(demo.dq)
    if demo.k is not None:
        header += [f"k{j}" for j in range(1, n + 1)]
        blocks.append(demo.k)
    if demo.force is not None:
        header += list(FORCE_COLUMNS)
        blocks.append(demo.force)
    for name, val in demo.extra.items():
        header.append(name)
        blocks.append(val[:, None])
    jv = np.hstack(blocks)
    if demo.has_emg:
        prefix = EMG_KINDS[demo.emg_kind]
        emg_header = [prefix + c for c in demo.emg_columns]
        et, ev = demo.emg_time, demo.emg
    else:
        emg_header, et, ev = [], None, None
    _write_rows(path, demo.metadata, header, demo.time, jv, emg_header, et, ev)


def write_emg_recording(path: str | PathLike, recording: EMGRecording) -> None:
    """Write an EMG-only recording (e.g. rest/MVC calibration) as CSV, exact on read-back.

    Parameters
    ----------
    path : str or path-like
        Output file (replaced atomically, as :func:`write_demo`).
    recording : EMGRecording
    """
    if not isinstance(recording, EMGRecording):
        raise TypeError(f"recording must be an EMGRecording, got {type(recording).__name__}")
    prefix = EMG_KINDS[recording.emg_kind]
    _write_rows(
        path,
        recording.metadata,
        [],
        None,
        None,
        [prefix + c for c in recording.emg_columns],
        recording.time,
        recording.emg,
    )
