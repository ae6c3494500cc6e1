"""Choosing the number of HSMM states: BIC and leave-one-demo-out GMR error.

BIC (lower is better) ``= -2 log L + p log N`` with ``N`` the number of samples over all
demonstrations and ``p`` the free parameters of an explicit-duration HSMM with ``K`` states on
``D`` columns (:func:`n_parameters`):

    initial probabilities                      K - 1
    transitions (zero diagonal, rows sum to 1)  K (K - 2)      (0 for K <= 2)
    duration means and variances               2 K
    Gaussian means                             K D
    full Gaussian covariances                  K D (D + 1) / 2

A variance floor or a ridge constrains the covariances without removing parameters, so the
count stays that of the unconstrained model.

Held-out error (lower is better): for every demonstration ``m``, the model is fitted on the
others and regresses ``m``'s ``out_dims`` from its ``in_dims`` (:meth:`HSMM.regress`, eq. 20);
the error is the root mean square over all held-out samples and output columns, each column
divided by its standard deviation over all demonstrations (dimensionless, so joint velocities
and stiffness can be mixed). A held-out demonstration the model cannot explain at all (the
filter loses every state) makes the score infinite: that K does not generalise.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from hsmmgmr.models.gmr import _as_dims

if TYPE_CHECKING:
    from hsmmgmr.models.hsmm import HSMM

__all__ = ["bic", "heldout_error", "n_parameters", "select"]

CRITERIA = ("bic", "heldout")


def n_parameters(n_states: int, n_dims: int) -> int:
    """Free parameters of an HSMM with ``n_states`` states on ``n_dims`` columns (module doc)."""
    K, D = int(n_states), int(n_dims)
    return (K - 1) + K * max(K - 2, 0) + 2 * K + K * D + K * D * (D + 1) // 2


def bic(log_likelihood: float, n_states: int, n_dims: int, n_samples: int) -> float:
    """``-2 log L + p log N`` (:func:`n_parameters`); ``log_likelihood`` in nats."""
    return -2.0 * float(log_likelihood) + n_parameters(n_states, n_dims) * math.log(n_samples)


def heldout_error(
    make_model: Any,
    demos: Sequence[np.ndarray],
    in_dims: np.ndarray,
    out_dims: np.ndarray,
) -> tuple[float, int]:
    """Leave-one-demo-out normalised GMR error (module docstring).

    Parameters
    ----------
    make_model : callable returning a fresh unfitted :class:`HSMM`.
    demos : validated (T_m, D) arrays, at least two.
    in_dims, out_dims : validated, disjoint column indices.

    Returns
    -------
    error : float, normalised RMSE (inf if a held-out demonstration could not be explained).
    n_failed : int, held-out demonstrations the model could not explain.
    """
    Y = np.concatenate([z[:, out_dims] for z in demos])
    sd = np.std(Y, axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    sq, n, failed = 0.0, 0, 0
    for m in range(len(demos)):
        model = make_model().fit([z for k, z in enumerate(demos) if k != m])
        try:
            y = model.regress(demos[m], in_dims, out_dims)
        except ValueError:  # the filter lost every state on this demonstration
            failed += 1
            continue
        sq += float(np.sum(((y - demos[m][:, out_dims]) / sd) ** 2))
        n += y.size
    return (math.inf if failed else math.sqrt(sq / n)), failed


def select(
    cls: type[HSMM],
    demos: Sequence[np.ndarray],
    n_states: Iterable[int],
    criterion: str,
    in_dims: ArrayLike | None,
    out_dims: ArrayLike | None,
    settings: dict[str, Any],
) -> tuple[HSMM, dict[str, np.ndarray]]:
    """The driver of :meth:`HSMM.select` (validated demos)."""
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    if "n_states" in settings:
        raise ValueError("n_states is the list of candidates here, not a setting")
    if criterion == "heldout":
        if in_dims is None or out_dims is None:
            raise ValueError("criterion='heldout' needs in_dims and out_dims")
        D = demos[0].shape[1]
        in_dims, out_dims = _as_dims(in_dims, D, "in_dims"), _as_dims(out_dims, D, "out_dims")
        if np.intersect1d(in_dims, out_dims).size:
            raise ValueError(
                f"in_dims {in_dims.tolist()} and out_dims {out_dims.tolist()} must not overlap"
            )
    Ks = sorted({int(k) for k in n_states})
    if not Ks or Ks[0] < 1:
        raise ValueError(f"n_states must hold positive integers, got {Ks!r}")
    rows: dict[str, list] = {"n_states": [], "score": []}
    fitted: dict[int, HSMM] = {}
    if criterion == "bic":
        rows |= {"log_likelihood": [], "n_parameters": [], "n_iter": [], "converged": []}
        N = sum(z.shape[0] for z in demos)
        D = demos[0].shape[1]
        for K in Ks:
            m = cls(n_states=K, **settings).fit(demos)
            ll = m.log_likelihood(demos)
            fitted[K] = m
            rows["n_states"].append(K)
            rows["score"].append(bic(ll, K, D, N))
            rows["log_likelihood"].append(ll)
            rows["n_parameters"].append(n_parameters(K, D))
            rows["n_iter"].append(m.n_iter_)
            rows["converged"].append(m.converged_)
    else:
        if len(demos) < 2:
            raise ValueError("criterion='heldout' needs at least 2 demonstrations")
        rows["n_failed"] = []
        for K in Ks:
            err, failed = heldout_error(
                lambda K=K: cls(n_states=K, **settings), demos, in_dims, out_dims
            )
            rows["n_states"].append(K)
            rows["score"].append(err)
            rows["n_failed"].append(failed)
    table = {k: np.asarray(v) for k, v in rows.items()}
    if not np.any(np.isfinite(table["score"])):
        raise ValueError(
            f"criterion={criterion!r}: no number of states in {Ks} gave a finite score "
            f"(n_failed={table.get('n_failed', np.array([])).tolist()}); check the "
            "demonstrations or try other n_states"
        )
    best_i = int(np.argmin(table["score"]))  # ties: the smaller K (sorted ascending)
    K_best = Ks[best_i]
    best = fitted[K_best] if K_best in fitted else cls(n_states=K_best, **settings).fit(demos)
    return best, table
