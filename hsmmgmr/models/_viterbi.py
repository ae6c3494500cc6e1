"""Viterbi segmentation of an explicit-duration HSMM (most likely states AND durations).

Segment-end convention of docs/method.md §3 (the last segment ends exactly at T), in log space.
With ``lb_t(i)`` the log emission, ``C_t(i) = sum_{s <= t} lb_s(i)`` its prefix sum,
``lp_i(d)`` the log duration pmf and ``lA[j, i] = log P(next i | j)`` (zero diagonal, so
``-inf``):

    start_0(i) = log pi_i,        start_u(i) = max_j delta_u(j) + lA[j, i]      (u >= 1),
    delta_t(i) = max_{d = 1..min(d_max, t)} start_{t-d}(i) + lp_i(d) + C_t(i) - C_{t-d}(i),

``delta_t(i)`` being the log probability of the best segmentation of ``1..t`` whose last segment
is state ``i`` and ends at ``t``. The answer is ``max_i delta_T(i)``; back-pointers (the best
``d`` per ``(t, i)`` and the best predecessor per ``(u, i)``) give the segments.
Work O(T K (d_max + K)), memory O(T K).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Segmentation", "viterbi_segments"]


class Segmentation(NamedTuple):
    """The most likely segmentation of one sequence.

    Attributes
    ----------
    states : (S,) state of each segment, in time order.
    starts : (S,) first sample (0-based) of each segment.
    durations : (S,) length of each segment [samples]; they sum to T.
    path : (T,) state at every sample.
    log_prob : float, ``log p(x, segmentation)`` of this segmentation [nats].
    """

    states: np.ndarray
    starts: np.ndarray
    durations: np.ndarray
    path: np.ndarray
    log_prob: float


def viterbi_segments(
    log_b: np.ndarray, log_init: np.ndarray, log_trans: np.ndarray, log_dur: np.ndarray
) -> Segmentation:
    """Most likely segmentation (module docstring) of one sequence.

    Parameters
    ----------
    log_b : (T, K) log emission densities.
    log_init : (K,) log initial probabilities (``-inf`` allowed).
    log_trans : (K, K) log transitions, ``log_trans[j, i] = log P(next i | j)``.
    log_dur : (d_max, K) log duration pmf, row ``d - 1``.

    Returns
    -------
    Segmentation

    Raises
    ------
    ValueError
        When no segmentation has a finite probability (e.g. T longer than the model allows).
    """
    T, K = log_b.shape
    Dm = log_dur.shape[0]
    C = np.vstack([np.zeros((1, K)), np.cumsum(log_b, axis=0)])  # C[t] = sum_{s <= t} lb_s
    start = np.full((T + 1, K), -np.inf)
    start[0] = log_init
    prev = np.zeros((T + 1, K), dtype=np.int64)  # best predecessor of a segment starting at u+1
    delta = np.full((T + 1, K), -np.inf)
    best_d = np.zeros((T + 1, K), dtype=np.int64)
    for t in range(1, T + 1):
        n = min(Dm, t)
        d = np.arange(1, n + 1)
        # (n, K): a segment of length d ending at t started after sample t - d
        cand = start[t - d] + log_dur[:n] + (C[t] - C[t - d])
        j = np.argmax(cand, axis=0)
        best_d[t] = j + 1
        delta[t] = cand[j, np.arange(K)]
        if t < T:
            sc = delta[t][:, None] + log_trans  # (K from, K to)
            prev[t] = np.argmax(sc, axis=0)
            start[t] = sc[prev[t], np.arange(K)]
    last = int(np.argmax(delta[T]))
    log_prob = float(delta[T, last])
    if not np.isfinite(log_prob):
        raise ValueError(
            "x: no segmentation of the sequence has a finite probability under the model "
            "(it is longer than the model allows, or far from every state)"
        )
    states, durs = [], []
    t, i = T, last
    while t > 0:
        d = int(best_d[t, i])
        states.append(i)
        durs.append(d)
        t -= d
        if t > 0:
            i = int(prev[t, i])
    states_a = np.array(states[::-1], dtype=np.int64)
    durs_a = np.array(durs[::-1], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(durs_a)[:-1]]).astype(np.int64)
    return Segmentation(states_a, starts, durs_a, np.repeat(states_a, durs_a), log_prob)
