"""Argument checks shared by every layer (bottom layer: imports nothing from hsmmgmr).

Each check returns a float64 array (or float) and raises a ``ValueError`` that names the
argument, the offending row/column and, where there is one, what to do. Callers add their own
``hint`` (one sentence, e.g. "clean or interpolate the envelope first") so the message stays
specific to the place it is raised from.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

__all__ = [
    "check_fs",
    "finite_1d",
    "finite_2d",
    "increasing_time",
    "int_at_least",
    "matrix",
    "positive",
    "positive_int",
    "vector",
]


def _suffix(hint: str) -> str:
    return f"; {hint}" if hint else ""


def positive(value: float, name: str, unit: str = "", hint: str = "") -> float:
    """``value`` as a float, finite and > 0 (``hint``: advice appended to the message)."""
    msg = f"{name} must be a finite number > 0{unit and ' ' + unit}, got {value!r}{_suffix(hint)}"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(msg) from None
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(msg)
    return v


def positive_int(value: int, name: str, what: str = "") -> int:
    """``value`` as an int >= 1 (bools and non-integral floats refused)."""
    if isinstance(value, bool) or not np.isscalar(value) or int(value) != value or int(value) < 1:
        raise ValueError(f"{name} must be a positive integer{what and ' ' + what}, got {value!r}")
    return int(value)


def int_at_least(value: int, name: str, low: int, what: str = "") -> int:
    """``value`` as an int >= ``low`` (bools and non-integral values refused).

    ``what`` names the unit or meaning, e.g. ``"(samples)"``: the message reads
    "``name`` must be an integer >= ``low`` ``what``, got ...".
    """
    try:
        ok = (
            not isinstance(value, bool)
            and np.isscalar(value)
            and int(value) == value
            and int(value) >= low
        )
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise ValueError(f"{name} must be an integer >= {low}{what and ' ' + what}, got {value!r}")
    return int(value)


def check_fs(fs: float, name: str = "fs") -> float:
    """Sampling rate in Hz: finite and > 0."""
    try:
        f = float(fs)
    except (TypeError, ValueError):
        f = float("nan")
    if not np.isfinite(f) or f <= 0:
        raise ValueError(f"{name} (sampling rate, Hz) must be finite and > 0, got {fs!r}")
    return f


def finite_1d(x: ArrayLike, name: str, hint: str = "", min_len: int = 0) -> FloatArray:
    """A finite float64 vector, shape (T,)."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D (T,), got shape {arr.shape}")
    if arr.shape[0] < min_len:
        raise ValueError(f"{name} must hold at least {min_len} samples, got {arr.shape[0]}")
    bad = ~np.isfinite(arr)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} has a non-finite value ({arr[row]}) at row {row}{_suffix(hint)}")
    return arr


def finite_2d(
    x: ArrayLike, name: str, hint: str = "", min_rows: int = 0, check_finite: bool = True
) -> tuple[FloatArray, bool]:
    """A float64 (T, C) array (a (T,) input becomes (T, 1)) and whether the input was 1-D."""
    arr = np.asarray(x, dtype=np.float64)
    was_1d = arr.ndim == 1
    if was_1d:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (T, C) or (T,), got {np.shape(x)}")
    if arr.shape[0] < min_rows:
        raise ValueError(
            f"{name} must hold at least {min_rows} samples (rows), got shape {np.shape(x)}"
        )
    if check_finite:
        bad = ~np.isfinite(arr)
        if bad.any():
            row, col = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"{name} has a non-finite value ({arr[row, col]}) at row {row}, column {col}"
                f"{_suffix(hint)}"
            )
    return arr, was_1d


def increasing_time(t: ArrayLike, name: str, min_len: int = 2) -> FloatArray:
    """Finite, strictly increasing sample times in seconds, shape (T,)."""
    arr = finite_1d(t, name, min_len=min_len)
    d = np.diff(arr)
    if np.any(d <= 0):
        row = int(np.flatnonzero(d <= 0)[0]) + 1
        raise ValueError(
            f"{name} must be strictly increasing; row {row} ({float(arr[row])!r} s) is not "
            f"after row {row - 1} ({float(arr[row - 1])!r} s): sort the samples and drop "
            "duplicates"
        )
    return arr


def vector(name: str, x: ArrayLike, n: int) -> FloatArray:
    """A finite float64 vector of shape (n,)."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf: {arr}")
    return arr


def matrix(name: str, x: ArrayLike, n: int) -> FloatArray:
    """A finite, C-contiguous float64 matrix of shape (n, n)."""
    arr = np.ascontiguousarray(x, dtype=np.float64)
    if arr.shape != (n, n):
        raise ValueError(f"{name} must have shape ({n}, {n}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr
