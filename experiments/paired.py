"""Paired comparisons of two conditions run on the same trials (same seeds, same order).

- :func:`paired_difference`: continuous outcome, mean of ``b - a`` with a Student-t 95 %
  interval and the two-sided Wilcoxon signed-rank p (pairs with a missing value dropped);
- :func:`paired_proportions`: binary outcome, difference of the success rates ``b - a`` with
  Newcombe's (1998) hybrid-score interval for paired proportions ("method 10", Wilson
  intervals of each rate combined with the pairs' correlation) and the exact McNemar p.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.stats

from experiments.common import mcnemar_exact, mean_interval, wilson_interval

__all__ = ["paired_difference", "paired_proportions"]


def paired_difference(a: Sequence[float | None], b: Sequence[float | None]) -> dict | None:
    """Mean of ``b - a`` over the pairs where both are numbers, with its 95 % t interval.

    Returns
    -------
    dict with ``n`` (pairs used), ``n_dropped``, ``mean_a``, ``mean_b``, ``mean_diff``,
    ``diff_ci95`` and ``wilcoxon_p`` (1 without any non-zero difference); None without a pair.
    """
    if len(a) != len(b):
        raise ValueError(f"a and b must pair up, got {len(a)} and {len(b)} values")
    ok = [
        (float(x), float(y))
        for x, y in zip(a, b, strict=True)
        if x is not None and y is not None and math.isfinite(x) and math.isfinite(y)
    ]
    if not ok:
        return None
    xa, xb = np.array(ok).T
    d = xb - xa
    m, lo, hi = mean_interval(d)
    p = float(scipy.stats.wilcoxon(xa, xb).pvalue) if np.any(d != 0) and d.size > 1 else 1.0
    return {
        "n": int(d.size),
        "n_dropped": len(a) - int(d.size),
        "mean_a": float(xa.mean()),
        "mean_b": float(xb.mean()),
        "mean_diff": m,
        "diff_ci95": [lo, hi],
        "wilcoxon_p": p,
    }


def paired_proportions(a: Sequence[bool], b: Sequence[bool]) -> dict:
    """Difference of paired success rates ``rate_b - rate_a`` with Newcombe's interval.

    With ``n11`` pairs where both succeed, ``n10`` only ``a``, ``n01`` only ``b``, ``n00``
    neither: ``rate_a = (n11 + n10) / n``, ``rate_b = (n11 + n01) / n``; ``(l_i, u_i)`` the
    Wilson intervals of the two rates, ``phi`` the correlation of the pairs
    ``(n11 n00 - n10 n01) / sqrt(product of the four margins)`` (0 if a margin is 0); the
    interval of ``d = rate_b - rate_a`` is
    ``[d - sqrt((rate_b - l_b)^2 - 2 phi (rate_b - l_b)(u_a - rate_a) + (u_a - rate_a)^2),
    d + sqrt((u_b - rate_b)^2 - 2 phi (u_b - rate_b)(rate_a - l_a) + (rate_a - l_a)^2)]``
    (Newcombe, Stat. Med. 17, 2635-2650, 1998, method 10).

    Returns
    -------
    dict with ``n``, ``rate_a``, ``rate_b``, ``diff``, ``diff_ci95``, ``a_only``, ``b_only``
    and the exact McNemar ``mcnemar_p``.
    """
    xa = np.asarray(a, dtype=bool)
    xb = np.asarray(b, dtype=bool)
    if xa.shape != xb.shape or xa.ndim != 1 or xa.size == 0:
        raise ValueError(
            f"a and b must be 1-D of equal, non-zero length, got {xa.shape}, {xb.shape}"
        )
    n = xa.size
    n11 = int(np.sum(xa & xb))
    n10 = int(np.sum(xa & ~xb))
    n01 = int(np.sum(~xa & xb))
    n00 = n - n11 - n10 - n01
    pa, pb = (n11 + n10) / n, (n11 + n01) / n
    la, ua = wilson_interval(n11 + n10, n)
    lb, ub = wilson_interval(n11 + n01, n)
    margins = (n11 + n10) * (n01 + n00) * (n11 + n01) * (n10 + n00)
    phi = (n11 * n00 - n10 * n01) / math.sqrt(margins) if margins > 0 else 0.0
    d = pb - pa
    lo = d - math.sqrt(max(0.0, (pb - lb) ** 2 - 2 * phi * (pb - lb) * (ua - pa) + (ua - pa) ** 2))
    hi = d + math.sqrt(max(0.0, (ub - pb) ** 2 - 2 * phi * (ub - pb) * (pa - la) + (pa - la) ** 2))
    _, _, p = mcnemar_exact(xa, xb)
    return {
        "n": n,
        "rate_a": pa,
        "rate_b": pb,
        "diff": d,
        "diff_ci95": [max(-1.0, lo), min(1.0, hi)],
        "a_only": n10,
        "b_only": n01,
        "mcnemar_p": p,
    }
