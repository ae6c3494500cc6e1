"""Demonstration lists for the batch HSMM kernels: validation and padding to bucketed lengths.

The JAX kernels are compiled per array shape. Demonstrations are padded to a common length
that is a multiple of the kernels' block and lies on a coarse grid (:func:`bucket`, at most
~12 % above the longest demonstration), so refits on similar data reuse compiled kernels; the
padded rows are masked inside the kernels.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from hsmmgmr.models import _hsmm_ops as ops

__all__ = ["bucket", "check_demos", "check_inputs", "filter_len", "pad", "padded_len"]


def bucket(T: int) -> int:
    """Padded length: at most ~12% above T, few distinct shapes (reuses compiled kernels)."""
    if T <= 64:
        return T if T <= 16 else int(math.ceil(T / 16) * 16)
    step = 2 ** (int(math.floor(math.log2(T))) - 3)
    return int(math.ceil(T / step) * step)


def check_demos(
    demos: ArrayLike | Sequence[ArrayLike],
    n_dims: int | None = None,
    min_length: int = 1,
    what: str = "demo",
) -> list[np.ndarray]:
    """Validate a list of (T_m, D) arrays (or one (T, D) / (M, T, D) array).

    Returns float64 copies; every ValueError names the demonstration index (``what m``), and
    for NaN/inf the first row and column.
    """
    if isinstance(demos, np.ndarray) and demos.ndim == 2:
        demos = [demos]
    if isinstance(demos, np.ndarray) and demos.ndim == 3:
        demos = list(demos)
    if not isinstance(demos, (list, tuple)) or len(demos) == 0:
        raise ValueError(f"expected a non-empty list of (T, D) arrays, got {type(demos).__name__}")
    out = []
    for m, z in enumerate(demos):
        try:
            z = np.asarray(z, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{what} {m}: not convertible to a float array ({exc})") from None
        if z.ndim != 2:
            raise ValueError(f"{what} {m}: expected a 2-D array (T, D), got shape {z.shape}")
        if n_dims is None:
            n_dims = z.shape[1]
        if z.shape[1] != n_dims or n_dims == 0:
            raise ValueError(
                f"{what} {m}: has {z.shape[1]} columns, expected {n_dims} "
                "(all demonstrations must have the model's dimension)"
            )
        if z.shape[0] < min_length:
            raise ValueError(
                f"{what} {m}: length {z.shape[0]} is shorter than {min_length}"
                + (" (the number of states)" if min_length > 1 else "")
            )
        bad = ~np.isfinite(z)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise ValueError(
                f"{what} {m}: contains {int(bad.sum())} NaN/inf value(s), first at row {r}, "
                f"column {c}"
            )
        out.append(z)
    return out


def check_inputs(x: ArrayLike, dims: np.ndarray, n_dims: int, name: str = "x") -> np.ndarray:
    """Inputs of a model on the columns ``dims``: x (T, D) full rows (``n_dims`` = D columns)
    or (T, len(dims)) already restricted -> (T, len(dims)) float64, finite, T >= 1."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[None]
    if x.ndim != 2:
        raise ValueError(f"{name}: expected a (T, D) array, got shape {x.shape}")
    if x.shape[1] == n_dims:
        x = x[:, dims]
    elif x.shape[1] != dims.size:
        raise ValueError(
            f"{name}: has {x.shape[1]} columns; expected {n_dims} (full rows) or {dims.size} "
            f"(the columns dims={dims.tolist()})"
        )
    if not np.all(np.isfinite(x)):
        r = int(np.argwhere(~np.isfinite(x))[0, 0])
        raise ValueError(f"{name}: contains NaN/inf (first at row {r})")
    if x.shape[0] == 0:
        raise ValueError(f"{name}: is empty")
    return x


def padded_len(T: int, d_max: int) -> int:
    """Length the kernels run on for a sequence of T samples: a multiple of the block."""
    B = ops.block_size(d_max)
    return int(math.ceil(bucket(T) / B) * B)


def filter_len(T: int, d_max: int) -> int:
    """Length the filtering kernels (``HSMM.forward``, ``end_state_probabilities``) run a
    sequence of T samples on: the next power of two up to 8192 samples, then
    :func:`padded_len`. Reproductions and demonstrations of different lengths then share one
    compiled kernel (~0.5 s of compile time each); the padded rows cost microseconds."""
    B = ops.block_size(d_max)
    if T <= 8192:
        return int(math.ceil(max(2 ** math.ceil(math.log2(max(T, 1))), B) / B) * B)
    return padded_len(T, d_max)


def pad(demos: Sequence[np.ndarray], d_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Zero-padded (M, T_pad, D) stack of the demonstrations and their (M,) int32 lengths."""
    M = len(demos)
    D = demos[0].shape[1]
    lengths = np.array([z.shape[0] for z in demos], dtype=np.int32)
    T = padded_len(int(lengths.max()), d_max)
    Z = np.zeros((M, T, D))
    for m, z in enumerate(demos):
        Z[m, : z.shape[0]] = z
    return Z, lengths
