"""Drawing sequences from an explicit-duration HSMM (the generative model of method.md §3)."""

from __future__ import annotations

import numpy as np

from hsmmgmr.models.params import HSMMParams

__all__ = ["sample_sequences"]


def sample_sequences(
    params: HSMMParams,
    pmf: np.ndarray,
    n: int,
    rng: np.random.Generator,
    n_segments: int,
    length: int | None = None,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``n`` sequences: ``s_1 ~ pi``, ``s_{k+1} ~ A[s_k]``, durations ``d ~ pmf[:, s]`` + 1.

    Parameters
    ----------
    params : the model (K states, D columns).
    pmf : (d_max, K) duration pmf, row ``d - 1``.
    n : number of sequences.
    rng : the only source of randomness.
    n_segments : segments per sequence (the sequence ends with the last one), unless
    length : given: the chain runs until it covers ``length`` samples and is cut there.

    Returns
    -------
    data : list of (T, D) arrays; states : list of (T,) int state paths.
    """
    p = params
    K = p.init.shape[0]
    d_max = pmf.shape[0]
    chol = np.linalg.cholesky(p.covs)
    data, paths = [], []
    for _ in range(n):
        s = int(rng.choice(K, p=p.init))
        path: list[int] = []
        k = 0
        while True:
            d = int(rng.choice(d_max, p=pmf[:, s])) + 1
            path.extend([s] * d)
            k += 1
            if length is not None:
                if len(path) >= length:
                    path = path[:length]
                    break
            elif k >= n_segments:
                break
            s = int(rng.choice(K, p=p.trans[s])) if K > 1 else s
        st = np.array(path, dtype=int)
        eps = rng.standard_normal((st.size, p.means.shape[1]))
        data.append(p.means[st] + np.einsum("tde,te->td", chol[st], eps))
        paths.append(st)
    return data, paths
