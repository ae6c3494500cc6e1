"""What the ROS bag and XDF importers share: the error, the optional dependencies, the choice
and renaming of joints and sEMG channels, and the joints of a URDF."""

from __future__ import annotations

import importlib
import re
from collections.abc import Sequence
from os import PathLike
from types import ModuleType

__all__ = [
    "EXTRA_HINT",
    "MissingExtraError",
    "RecordingError",
    "check_channel_names",
    "fmt_time",
    "joint_spec",
    "parse_channel_spec",
    "require",
    "select_names",
    "urdf_joint_names",
]

#: How to install what :mod:`hsmmgmr.io` needs beyond the toolkit (pyproject's ``import`` extra).
EXTRA_HINT = "pip install -e '.[import]'"
# names of sEMG channels become column names (emg_<name>): the CSV schema's rule
_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")


class RecordingError(ValueError):
    """A recording (ROS bag, XDF file) cannot be turned into demonstrations.

    The message is one line naming the file, the topic or stream, and the time (seconds from
    the start of the recording, see the reader), and says what to change; the attributes carry
    the same information. A ``ValueError``, like :class:`hsmmgmr.data.CSVFormatError`.

    Attributes
    ----------
    file : str
    source : str or None
        ``"topic '/joint_states'"`` or ``"stream 'EMG'"``, if one applies.
    time : float or None
        Seconds from the start of the recording, if one applies.
    """

    def __init__(self, file, source: str | None, time: float | None, problem: str):
        self.file = str(file)
        self.source = source
        self.time = time
        where = [self.file]
        if source is not None:
            where.append(source)
        if time is not None:
            where.append(f"time {fmt_time(time)} s")
        super().__init__(", ".join(where) + ": " + " ".join(problem.split()))


class MissingExtraError(ImportError):
    """An optional dependency of :mod:`hsmmgmr.io` (``rosbags``, ``pyxdf``) is not installed;
    the message names it and the command that installs it."""


def require(module: str, what: str) -> ModuleType:
    """Import an optional dependency, or raise :class:`MissingExtraError` saying which extra
    installs it (imported here, inside the readers, so that ``import hsmmgmr`` needs neither)."""
    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        raise MissingExtraError(
            f"{what} needs the '{top}' package of the optional 'import' extra: {EXTRA_HINT} "
            "(from the repository root)"
        ) from None


def fmt_time(t: float) -> str:
    """Seconds with up to microsecond digits and no trailing zeros (``3.21``, ``0.000125``)."""
    s = f"{t:.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("", "-0") else s


def parse_channel_spec(spec: str | Sequence[str] | None) -> list[tuple[str, str]] | None:
    """``"a,b=biceps"`` or ``["a", "b=biceps"]`` -> ``[("a", "a"), ("b", "biceps")]``: names as
    the recording calls them, each optionally renamed for the CSV (``source=column``)."""
    if spec is None:
        return None
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    out = []
    for item in items:
        item = str(item).strip()
        if not item:
            continue
        src, _, dst = item.partition("=")
        src, dst = src.strip(), (dst.strip() or src.strip())
        if not src:
            raise ValueError(f"channel entry {item!r} has no name before '='")
        out.append((src, dst))
    if not out:
        raise ValueError(f"no names in {spec!r}; give comma-separated names")
    return out


def select_names(
    available: Sequence[str] | None,
    wanted: list[tuple[str, str]] | None,
    n_values: int,
    *,
    what: str,
    option: str,
    err,
) -> tuple[list[int], list[str]]:
    """Indices into a sample and the output names, for joints or sEMG channels.

    Parameters
    ----------
    available : sequence of str or None
        Names the recording gives the values (None when it gives none).
    wanted : list of (source name, output name) or None
        From :func:`parse_channel_spec`: pick and order by name (or, when the recording has no
        names, name all values in order). None keeps every value under its own name.
    n_values : int
        Values per sample.
    what, option : str
        ``"joint"``/``"--joint-names"``, ``"sEMG channel"``/``"--emg-channels"`` (messages).
    err : callable(str) -> Exception
        Builds the error (file, topic and time already bound).
    """
    if available is not None and len(available) != n_values:
        raise err(f"{len(available)} {what} names but {n_values} values")
    if available is None or not any(available):
        if wanted is None:
            raise err(f"the recording does not name its {what}s; name them with {option} a,b,...")
        if len(wanted) != n_values:
            raise err(
                f"{option} gives {len(wanted)} names, the recording has {n_values} unnamed "
                f"{what}s; give one name per value, in order"
            )
        idx, names = list(range(n_values)), [dst for _, dst in wanted]
    elif wanted is None:
        idx, names = list(range(n_values)), list(available)
    else:
        pos = {n: i for i, n in enumerate(available)}
        missing = [src for src, _ in wanted if src not in pos]
        if missing:
            raise err(
                f"no {what} {missing[0]!r} in the recording (it has {', '.join(available)}); "
                f"check {option}"
            )
        idx, names = [pos[src] for src, _ in wanted], [dst for _, dst in wanted]
    if len(set(names)) != len(names):
        raise err(f"{what} names repeat: {', '.join(names)}")
    return idx, names


def check_channel_names(names: Sequence[str], err) -> None:
    """sEMG channel names become ``emg_<name>`` columns: letters, digits, '_', '.', '-'."""
    for n in names:
        if not _NAME.match(n):
            raise err(
                f"sEMG channel name {n!r} cannot be a column name (letters, digits, '_', '.', "
                f"'-'); rename it with --emg-channels '{n}=NEWNAME'"
            )


def urdf_joint_names(path: str | PathLike) -> list[str]:
    """The movable joints of a URDF in the order of its configuration vector (Pinocchio's, the
    order :class:`hsmmgmr.robots.model.RobotModel` and ``hsmmgmr fit --urdf`` use for q)."""
    from pathlib import Path

    import pinocchio as pin

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such URDF file")
    try:
        model = pin.buildModelFromUrdf(str(p))
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"{p}: Pinocchio could not read it as a URDF ({exc})") from None
    # joint 0 is the universe; fixed joints are not in the model
    return [str(model.names[j]) for j in range(1, model.njoints) if model.joints[j].nq > 0]


def joint_spec(
    joint_names: str | Sequence[str] | None, urdf: str | PathLike | None, err
) -> list[tuple[str, str]] | None:
    """The joints to read: ``--joint-names`` (checked against ``--urdf`` when given), else the
    URDF's joints in its order, else None (every joint of the recording)."""
    wanted = parse_channel_spec(joint_names)
    if urdf is None:
        return wanted
    in_urdf = urdf_joint_names(urdf)
    if wanted is None:
        return [(n, n) for n in in_urdf]
    for _, dst in wanted:
        if dst not in in_urdf:
            raise err(
                f"joint {dst!r} is not a joint of {urdf} (its joints: {', '.join(in_urdf)}); "
                "check --joint-names"
            )
    return wanted
