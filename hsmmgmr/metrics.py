"""Comparing a reproduction with demonstrations: dynamic time warping.

:func:`dtw_path` / :func:`dtw_paths` (classic DTW, Sakoe & Chiba, Euclidean local cost, steps
(1, 0), (0, 1), (1, 1), both ends anchored). The recursion runs compiled (``csrc/dtw.cc``,
built at install time beside the HSMM kernel) when the extension loads, else in numpy; both do
the same operations in the same order and give the same paths (tested). :func:`backend` says
which one runs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

try:  # optional compiled extension (setup.py); the numpy version below is the fallback
    from hsmmgmr import _dtw
except ImportError:  # pragma: no cover - exercised where the extension is not built
    _dtw = None

__all__ = ["backend", "dtw_path", "dtw_paths"]


def backend() -> str:
    """``"compiled"`` when ``hsmmgmr._dtw`` loads, else ``"numpy"``."""
    return "numpy" if _dtw is None else "compiled"


def _dtw_sequence(x: np.ndarray, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or len(x) == 0:
        raise ValueError(f"{name} must be a non-empty (N,) or (N, C) sequence, got {x.shape}")
    return x


def _dtw_paths_numpy(
    a: np.ndarray, bs: Sequence[np.ndarray]
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The numpy implementation of :func:`dtw_paths` (validated, non-empty inputs): the
    fallback when the compiled one is not built, and its reference in the tests. The
    accumulated-cost rows of all ``bs`` are advanced together (padded to the longest), which
    amortises numpy's per-call overhead over the batch."""
    N, C, B = len(a), a.shape[1], len(bs)
    Ms = [len(b) for b in bs]
    Mx = max(Ms)
    # cost[i, k, j]: Euclidean distance of a_i and bs[k]_j, inf beyond M_k (the squares are
    # summed channel by channel, in the order of a sum over the channel axis)
    cost = np.full((N, B, Mx), np.inf)
    for k, b in enumerate(bs):
        sq = (a[:, None, 0] - b[None, :, 0]) ** 2
        for c in range(1, C):
            sq += (a[:, None, c] - b[None, :, c]) ** 2
        np.sqrt(sq, out=cost[:, k, : Ms[k]])
    acc = np.empty((N, B, Mx))
    acc[0] = np.cumsum(cost[0], axis=1)
    shifted = np.full((B, Mx), np.inf)
    # the padding gives inf - inf = nan beyond each M_k; it stays there (the running minimum
    # runs left to right) and the backtrack never reads it
    with np.errstate(invalid="ignore"):
        for i in range(1, N):
            # diagonal and vertical moves from row i-1, vectorised; the horizontal move within
            # row i: acc[i, j] = min(best[j], acc[i, j-1] + cost[i, j]), i.e. with
            # c = cumsum(cost[i]), acc[i, j] - c[j] = min_{k<=j} (best[k] - c[k])
            prev = acc[i - 1]
            shifted[:, 1:] = prev[:, :-1]
            best = np.minimum(prev, shifted)
            best += cost[i]
            c = np.cumsum(cost[i], axis=1)
            best -= c
            np.minimum.accumulate(best, axis=1, out=acc[i])
            acc[i] += c
    out = []
    for k in range(B):
        A = acc[:, k, :]
        i, j = N - 1, Ms[k] - 1
        ia, ib = [i], [j]
        while i > 0 or j > 0:
            if i == 0:
                j -= 1
            elif j == 0:
                i -= 1
            else:
                # the first of (diagonal, vertical, horizontal) with the least cost
                d, u, h = A[i - 1, j - 1], A[i - 1, j], A[i, j - 1]
                if d <= u and d <= h:
                    i, j = i - 1, j - 1
                elif u <= h:
                    i -= 1
                else:
                    j -= 1
            ia.append(i)
            ib.append(j)
        out.append((np.array(ia[::-1]), np.array(ib[::-1])))
    return out


def dtw_paths(a: np.ndarray, bs: Sequence[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`dtw_path` of one sequence against several.

    Parameters
    ----------
    a : (N, C) or (N,); bs : B arrays (M_b, C) or (M_b,).

    Returns
    -------
    B pairs ``(ia, ib)`` of (L_b,) int64 index arrays, as :func:`dtw_path`.
    """
    a = _dtw_sequence(a, "a")
    bs = [_dtw_sequence(b, f"b[{k}]") for k, b in enumerate(bs)]
    for k, b in enumerate(bs):
        if b.shape[1] != a.shape[1]:
            raise ValueError(f"a (N, C) and b[{k}] (M, C) must have equal C: {a.shape}, {b.shape}")
    if not bs:
        return []
    if _dtw is None:
        return _dtw_paths_numpy(a, bs)
    a = np.ascontiguousarray(a)
    out = []
    for b in bs:
        raw = _dtw.path(a, len(a), np.ascontiguousarray(b), len(b), a.shape[1])
        ab = np.frombuffer(raw, dtype=np.int64)
        L = ab.size // 2
        out.append((ab[:L].copy(), ab[L:].copy()))
    return out


def dtw_path(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dynamic time warping between two multivariate sequences (Euclidean local cost).

    Classic DTW (Sakoe & Chiba) with steps (1, 0), (0, 1), (1, 1), both ends anchored; ties go
    to the diagonal, then the vertical step. The squared channel differences are summed in
    channel order.

    Parameters
    ----------
    a : (N, C) or (N,); b : (M, C) or (M,).

    Returns
    -------
    ia, ib : (L,) index pairs of the optimal warping path, from (0, 0) to (N-1, M-1).

    Examples
    --------
    >>> import numpy as np
    >>> ia, ib = dtw_path(np.array([0.0, 1.0, 2.0]), np.array([0.0, 0.0, 1.0, 2.0]))
    >>> list(zip(ia.tolist(), ib.tolist()))
    [(0, 0), (0, 1), (1, 2), (2, 3)]
    """
    return dtw_paths(a, [b])[0]
