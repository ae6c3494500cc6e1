"""Reader for the Myo armband recordings of the myo-readings-dataset format.

Format (github.com/aljazfrancic/myo-readings-dataset, MIT; a subset lies in
``../shared/data/emg/myo_readings_dataset``, whose README this follows): CSV text without a
header, one row per sample at the Myo's 200 Hz (the files carry no timestamps), columns 1-8 the
armband's EMG channels as signed int8 counts in [-128, 127] (arbitrary unit), column 9 the
gesture label of that sample (0 rest, 1 flexion, 2 extension, 3 radial deviation, 4 ulnar
deviation, 5 pronation, 6 supination, 7 fist). The label follows the visual cue; the EMG
follows it 200-400 ms later (data README).

Only reading and splitting into labelled periods is done here; no filtering.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "MYO_CHANNELS",
    "MYO_FS",
    "MYO_GESTURES",
    "MyoRecording",
    "label_periods",
    "load_myo_readings",
]

#: Sampling rate of the Myo armband's EMG stream, Hz (Myo specification; files have no time).
MYO_FS = 200.0
#: EMG channels of the armband.
MYO_CHANNELS = 8
#: Gesture codes of column 9.
MYO_GESTURES = {
    0: "rest",
    1: "flexion",
    2: "extension",
    3: "radial deviation",
    4: "ulnar deviation",
    5: "pronation",
    6: "supination",
    7: "fist",
}


@dataclass(frozen=True)
class MyoRecording:
    """One Myo file.

    Attributes
    ----------
    emg : ndarray, shape (T, 8)
        EMG counts (int8 values as float64), arbitrary unit.
    labels : ndarray of int, shape (T,)
        Gesture code per sample (:data:`MYO_GESTURES`).
    fs : float
        Sampling rate, Hz.
    path : pathlib.Path
        The file read.
    """

    emg: NDArray[np.float64]
    labels: NDArray[np.int64]
    fs: float
    path: Path

    @property
    def duration(self) -> float:
        """Length of the recording, s."""
        return self.emg.shape[0] / self.fs


def load_myo_readings(
    path: str | Path, fs: float = MYO_FS, n_channels: int = MYO_CHANNELS
) -> MyoRecording:
    """Read one file of the myo-readings-dataset format.

    Parameters
    ----------
    path : str or Path
        CSV file, ``n_channels + 1`` integer columns per row.
    fs : float
        Sampling rate the file was recorded at, Hz (200 for the Myo; the files do not store it).
    n_channels : int
        EMG channels expected (8 for the Myo); the file must have exactly one more column.

    Returns
    -------
    MyoRecording

    Raises
    ------
    ValueError
        If the file is empty, a row has another column count (file, row and count named), a
        value is not an integer, an EMG value lies outside the int8 range, a label is not a
        gesture code, or ``fs`` / ``n_channels`` are invalid.
    FileNotFoundError
        If the file does not exist.
    """
    p = Path(path)
    f = float(fs)
    if not np.isfinite(f) or f <= 0:
        raise ValueError(f"fs must be a positive sampling rate in Hz, got {fs!r}")
    if isinstance(n_channels, bool) or int(n_channels) != n_channels or n_channels < 1:
        raise ValueError(f"n_channels must be a positive integer, got {n_channels!r}")
    n_cols = int(n_channels) + 1
    rows: list[list[str]] = []
    with open(p) as fh:
        for i, line in enumerate(fh):
            text = line.strip()
            if not text:
                raise ValueError(f"{p}: row {i + 1} is blank; remove blank lines")
            cells = text.split(",")
            if len(cells) != n_cols:
                raise ValueError(
                    f"{p}: row {i + 1} has {len(cells)} columns, expected {n_cols} "
                    f"({n_channels} EMG channels + 1 label); is this a "
                    f"{len(cells) - 1}-channel recording? pass n_channels={len(cells) - 1}"
                )
            rows.append(cells)
    if not rows:
        raise ValueError(f"{p}: the file has no samples")
    try:
        data = np.array(rows, dtype=np.int64)
    except ValueError:
        for i, cells in enumerate(rows):
            for j, c in enumerate(cells):
                try:
                    int(c)
                except ValueError:
                    raise ValueError(
                        f"{p}: row {i + 1}, column {j + 1} is {c!r}, not an integer count"
                    ) from None
        raise
    emg = data[:, :n_channels]
    bad = (emg < -128) | (emg > 127)
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise ValueError(
            f"{p}: row {i + 1}, column {j + 1} is {emg[i, j]}, outside the Myo's int8 range "
            "[-128, 127]"
        )
    labels = data[:, n_channels]
    bad_l = ~np.isin(labels, list(MYO_GESTURES))
    if bad_l.any():
        i = int(np.flatnonzero(bad_l)[0])
        raise ValueError(
            f"{p}: row {i + 1}, column {n_cols} (label) is {labels[i]}, not a gesture code 0-7"
        )
    return MyoRecording(emg=emg.astype(np.float64), labels=labels, fs=f, path=p)


def label_periods(labels: NDArray[np.integer]) -> list[tuple[int, int, int]]:
    """Runs of equal label: ``[(start, stop, label), ...]`` with ``labels[start:stop] == label``.

    Parameters
    ----------
    labels : array_like of int, shape (T,)

    Returns
    -------
    list of (int, int, int)
        Consecutive runs, in order, covering ``0 .. T``.
    """
    lab = np.asarray(labels)
    if lab.ndim != 1 or lab.size == 0:
        raise ValueError(f"labels must be a non-empty 1-D array, got shape {lab.shape}")
    edges = np.flatnonzero(np.diff(lab) != 0) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [lab.size]])
    return [(int(a), int(b), int(lab[a])) for a, b in zip(starts, stops, strict=True)]
