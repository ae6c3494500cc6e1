"""The ``.npz`` file format of a saved HSMM (``hsmmgmr.models.HSMM``, version 1).

Keys: ``format``, ``format_version``, the six :class:`.params.HSMMParams` fields,
``max_duration`` and the settings ``reg_covar``, ``min_dur_var``, ``seed``, ``n_iter``, ``tol``,
``backend`` and (when set) ``var_floor``. New settings are added as optional keys within
version 1: a file written before a setting existed loads with its default (``backend="auto"``).
"""

from __future__ import annotations

import os
from os import PathLike
from typing import Any

import numpy as np

from hsmmgmr._atomic import atomic_write
from hsmmgmr.models.params import HSMMParams

__all__ = ["FORMAT", "FORMAT_VERSION", "read", "write"]

FORMAT = "hsmmgmr.models.HSMM"
FORMAT_VERSION = 1


def write(
    path: str | PathLike, params: HSMMParams, max_duration: int, settings: dict[str, Any]
) -> None:
    """Write one file; ``settings`` maps setting names to values (None values are left out).

    A path is replaced atomically (the name ``np.savez`` would write: ``.npz`` appended when
    missing); a file object is written as it is."""
    if hasattr(path, "write"):
        _savez(path, params, max_duration, settings)
        return
    target = os.fspath(path)
    target = target if target.endswith(".npz") else target + ".npz"
    with atomic_write(target, "wb") as fh:
        _savez(fh, params, max_duration, settings)


def _savez(fh, params: HSMMParams, max_duration: int, settings: dict[str, Any]) -> None:
    np.savez(
        fh,
        format=np.array(FORMAT),
        format_version=np.array(FORMAT_VERSION),
        max_duration=np.array(max_duration),
        **{k: np.asarray(v) for k, v in settings.items() if v is not None},
        **{f: np.asarray(getattr(params, f)) for f in HSMMParams._fields},
    )


def read(path: str | PathLike) -> tuple[HSMMParams, int, dict[str, Any]]:
    """``(params, max_duration, settings)`` of a saved model; ValueError naming the file if it
    is not one, is too new or misses a field."""
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable .npz file ({exc})") from None
    with z:
        keys = set(z.files)
        if "format" not in keys or str(z["format"]) != FORMAT:
            raise ValueError(f"{path}: not a saved hsmmgmr HSMM (no '{FORMAT}' format tag)")
        ver = int(z["format_version"]) if "format_version" in keys else -1
        if ver != FORMAT_VERSION:
            raise ValueError(
                f"{path}: HSMM file format version {ver}; this hsmmgmr reads version "
                f"{FORMAT_VERSION}"
            )
        missing = [f for f in (*HSMMParams._fields, "max_duration") if f not in keys]
        if missing:
            raise ValueError(f"{path}: saved HSMM is missing {missing}")
        params = HSMMParams(*(np.array(z[f]) for f in HSMMParams._fields))
        kw: dict[str, Any] = {}
        for k in ("reg_covar", "min_dur_var", "tol"):
            if k in keys:
                kw[k] = float(z[k])
        for k in ("seed", "n_iter"):
            if k in keys:
                kw[k] = int(z[k])
        kw["backend"] = str(z["backend"]) if "backend" in keys else "auto"
        if "var_floor" in keys:
            kw["var_floor"] = np.array(z["var_floor"], dtype=np.float64)
        return params, int(z["max_duration"]), kw
