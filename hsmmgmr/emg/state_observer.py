"""Observation model of seed 000's vision state estimator (MAPE): rate, clip latency, confusion.

Seed ``../shared/seeds/000_*`` estimates the static state (inactivated / activated) and the
temporal state (decreasing / stable / increasing) of the forearm muscles from webcam video with
a network (MAPE, section III-C/F): a clip of 4 frames at 10 frames per second (0.4 s) gives one
prediction; "the estimated static/temporal state information is transferred to the robot
control loop whenever the MAPE outputs a prediction" (section IV-C). Its quality is reported as
per-class precision, recall and F1 of a subject-wise 6-fold cross-validation (Tables 1-2, the
"Proposed" columns) and confusion matrices (Fig. 9, whose numbers are not printed): for the
temporal state "when the ground truth label is 'increasing' or 'decreasing', only the
confusion with 'stable' occurs".

We have no forearm video, so the estimator itself cannot be rebuilt. This module stands in for
it with an *observation model* of the true (EMG-labelled) states:

- predictions at ``rate_hz`` (10 Hz), the first once a full clip exists;
- a prediction issued at ``t`` describes the true state at ``t - latency_s`` (default: the
  middle of the 0.4 s clip; the seed does not report its latency, see :class:`VisionStateModel`);
- the predicted class is drawn from the row of a per-class confusion matrix (``P(pred | true)``)
  for the true class; the matrices are reconstructed from the seed's precision and recall by
  :func:`confusion_from_scores` (recall gives the diagonal, precision the class priors of the
  seed's test data and, for the temporal state, how the stable row's errors split between
  decreasing and increasing; the two structural zeros are the seed's statement above);
- errors of successive predictions are independent by default; ``persistence`` > 0 makes a
  prediction repeat the previous one (while the true class is unchanged) with that probability,
  which keeps the confusion rows as the marginals but makes errors come in runs: a predicted
  class of probability ``q`` in its row lasts ``1 / ((1 - persistence) (1 - q))`` predictions
  on average (``1 / (1 - q)`` when independent). The seed gives no number for this.

The static and temporal errors are drawn independently (the seed reports the two separately).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import check_fs, int_at_least

__all__ = [
    "SEED000_STATIC_SCORES",
    "SEED000_TEMPORAL_SCORES",
    "StateObservations",
    "VisionStateModel",
    "confusion_from_scores",
    "empirical_scores",
    "scores_from_confusion",
]

FloatArray = NDArray[np.float64]

#: Seed 000, Table 1 ("Proposed"): static state, classes (inactivated, activated).
SEED000_STATIC_SCORES = {
    "classes": ("inactivated", "activated"),
    "precision": (0.937, 0.844),
    "recall": (0.886, 0.912),
    "f1": (0.911, 0.877),
}
#: Seed 000, Table 2 ("Proposed"): temporal state, classes (decreasing, stable, increasing).
SEED000_TEMPORAL_SCORES = {
    "classes": ("decreasing", "stable", "increasing"),
    "precision": (0.448, 0.974, 0.563),
    "recall": (0.753, 0.921, 0.770),
    "f1": (0.561, 0.947, 0.650),
}
#: The seed's temporal confusion has no decreasing <-> increasing errors (section IV-B).
SEED000_TEMPORAL_ZEROS = ((0, 2), (2, 0))


def scores_from_confusion(confusion: ArrayLike, priors: ArrayLike) -> dict:
    """Per-class precision, recall and F1 of a classifier with confusion ``P(pred | true)``.

    Parameters
    ----------
    confusion : array_like, shape (K, K)
        Row ``i``: distribution of the predicted class given true class ``i``.
    priors : array_like, shape (K,)
        Frequencies of the true classes.

    Returns
    -------
    dict with ``precision``, ``recall``, ``f1`` (each a list of K floats).
    """
    C = np.asarray(confusion, dtype=np.float64)
    p = np.asarray(priors, dtype=np.float64)
    joint = p[:, None] * C
    recall = np.diag(C)
    col = joint.sum(axis=0)
    precision = np.divide(np.diag(joint), col, out=np.zeros_like(col), where=col > 0)
    den = precision + recall
    f1 = np.divide(2 * precision * recall, den, out=np.zeros_like(den), where=den > 0)
    return {"precision": precision.tolist(), "recall": recall.tolist(), "f1": f1.tolist()}


def confusion_from_scores(
    precision: ArrayLike,
    recall: ArrayLike,
    zeros: tuple[tuple[int, int], ...] = (),
    tol: float = 5e-3,
) -> tuple[FloatArray, FloatArray]:
    """Confusion matrix ``P(pred | true)`` and class priors that reproduce reported scores.

    Recall fixes the diagonal. The unknowns are the class priors and, per row, the split of
    ``1 - recall`` over the off-diagonal entries not listed in ``zeros``; they are fitted so
    that the precisions match (least squares, bounded). With two classes the rows are fixed
    by the recalls and the two precisions overdetermine the one prior; with the seed's three
    temporal classes and its two structural zeros there are three unknowns for three
    precisions.

    Parameters
    ----------
    precision, recall : array_like, shape (K,)
        Reported per-class scores in (0, 1].
    zeros : tuple of (true, pred) pairs
        Off-diagonal entries known to be zero.
    tol : float
        Largest allowed misfit of a precision (the seed rounds to 3 decimals).

    Returns
    -------
    confusion : ndarray, shape (K, K)
        Rows sum to 1.
    priors : ndarray, shape (K,)
        Class frequencies of the data the scores were measured on.

    Raises
    ------
    ValueError
        If the scores are out of range or no confusion/prior reproduces them within ``tol``.
    """
    P = np.asarray(precision, dtype=np.float64)
    R = np.asarray(recall, dtype=np.float64)
    K = P.size
    if K < 2 or R.shape != (K,) or not (np.all((P > 0) & (P <= 1)) and np.all((R > 0) & (R <= 1))):
        raise ValueError(
            f"precision and recall must be K >= 2 values in (0, 1], got {P.tolist()}, "
            f"{R.tolist()}"
        )
    zero = set(zeros)
    free = [[j for j in range(K) if j != i and (i, j) not in zero] for i in range(K)]
    if any(not f for f in free):
        raise ValueError(f"every row needs an off-diagonal entry not in zeros, got {zeros}")
    # per row, len(free) - 1 split fractions (the last entry takes the rest of 1 - recall)
    n_split = [len(f) - 1 for f in free]

    def build(z: FloatArray) -> tuple[FloatArray, FloatArray]:
        pri = np.append(z[: K - 1], 1.0 - np.sum(z[: K - 1]))
        C = np.zeros((K, K))
        k = K - 1
        for i in range(K):
            C[i, i] = R[i]
            w = np.append(z[k : k + n_split[i]], 1.0 - np.sum(z[k : k + n_split[i]]))
            k += n_split[i]
            C[i, free[i]] = (1.0 - R[i]) * w
        return C, pri

    def resid(z: FloatArray) -> FloatArray:
        C, pri = build(z)
        prec = np.asarray(scores_from_confusion(C, pri)["precision"])
        # the priors and splits must stay a distribution: a penalty outside the simplex
        pen = [min(0.0, pri.min()), min(0.0, C.min())]
        return np.concatenate([prec - P, 10.0 * np.asarray(pen)])

    n_z = K - 1 + sum(n_split)
    z0 = np.concatenate([np.full(K - 1, 1.0 / K), *[np.full(n, 1.0 / (n + 1)) for n in n_split]])
    sol = scipy.optimize.least_squares(resid, z0, bounds=(np.zeros(n_z), np.ones(n_z)))
    C, pri = build(sol.x)
    misfit = float(np.max(np.abs(resid(sol.x))))
    if misfit > tol:
        raise ValueError(
            f"no confusion matrix with recall {R.tolist()} and zeros {sorted(zero)} reproduces "
            f"precision {P.tolist()} (misfit {misfit:.3g} > {tol})"
        )
    return C, pri


def empirical_scores(true: ArrayLike, pred: ArrayLike, classes: ArrayLike) -> dict:
    """Per-class precision, recall, F1 and support of predictions against true labels.

    Parameters
    ----------
    true, pred : array_like, shape (N,)
        Labels (values from ``classes``).
    classes : array_like, shape (K,)
        The class values, in the order of the returned lists.

    Returns
    -------
    dict with ``precision``, ``recall``, ``f1`` (lists of K floats, 0 where undefined),
    ``support`` (true count per class) and ``n``.
    """
    t = np.asarray(true).ravel()
    p = np.asarray(pred).ravel()
    cls = list(np.asarray(classes).ravel())
    out: dict = {"precision": [], "recall": [], "f1": [], "support": [], "n": int(t.size)}
    for c in cls:
        tp = float(np.sum((t == c) & (p == c)))
        n_true, n_pred = float(np.sum(t == c)), float(np.sum(p == c))
        prec = tp / n_pred if n_pred else 0.0
        rec = tp / n_true if n_true else 0.0
        out["precision"].append(prec)
        out["recall"].append(rec)
        out["f1"].append(2 * prec * rec / (prec + rec) if prec + rec else 0.0)
        out["support"].append(int(n_true))
    return out


@dataclass(frozen=True)
class StateObservations:
    """Predictions of the state estimator model.

    Attributes
    ----------
    t : ndarray, shape (M,)
        Issue times of the predictions, s.
    activated : ndarray of bool, shape (M,)
        Predicted static state.
    temporal : ndarray of int8, shape (M,)
        Predicted temporal state (-1 / 0 / +1, :mod:`hsmmgmr.emg.states` codes).
    true_activated, true_temporal : ndarray, shape (M,)
        The true states the predictions describe (at ``t - latency_s``).
    """

    t: FloatArray
    activated: NDArray[np.bool_]
    temporal: NDArray[np.int8]
    true_activated: NDArray[np.bool_]
    true_temporal: NDArray[np.int8]


def _default_static() -> FloatArray:
    s = SEED000_STATIC_SCORES
    return confusion_from_scores(s["precision"], s["recall"])[0]


def _default_temporal() -> FloatArray:
    s = SEED000_TEMPORAL_SCORES
    return confusion_from_scores(s["precision"], s["recall"], SEED000_TEMPORAL_ZEROS)[0]


@dataclass(frozen=True)
class VisionStateModel:
    """Seed 000's vision estimator as an observation model of the true activation states.

    Parameters
    ----------
    rate_hz : float
        Predictions per second (the seed's camera and MAPE: 10 fps, one prediction per frame).
    clip_frames : int
        Frames per clip (4 in the seed); the first prediction is issued once a full clip
        exists, at ``(clip_frames - 1) / rate_hz``.
    latency_s : float, optional
        Age of the true state a prediction describes, s. Default: half the clip duration
        ``clip_frames / rate_hz`` (0.2 s), the middle of the 0.4 s the clip spans. The seed
        scores each prediction against the label of its newest frame and reports no latency;
        a classifier of a 4-frame clip cannot see a change before it is in the clip, so a
        part of the clip's span is a lower bound on its effective lag. The confusion already
        contains the errors of the seed's alignment, so this is the pessimistic end; 0 gives
        the optimistic one.
    static_confusion : array_like, shape (2, 2)
        ``P(pred | true)`` for (inactivated, activated); default from
        :data:`SEED000_STATIC_SCORES`.
    temporal_confusion : array_like, shape (3, 3)
        ``P(pred | true)`` for (decreasing, stable, increasing); default from
        :data:`SEED000_TEMPORAL_SCORES` with the seed's two structural zeros.
    persistence : float
        Probability in [0, 1) that a prediction repeats the previous one while the true class
        has not changed (0: independent errors).
    """

    rate_hz: float = 10.0
    clip_frames: int = 4
    latency_s: float | None = None
    static_confusion: FloatArray = field(default_factory=_default_static)
    temporal_confusion: FloatArray = field(default_factory=_default_temporal)
    persistence: float = 0.0

    def __post_init__(self) -> None:
        check_fs(self.rate_hz, "rate_hz")
        int_at_least(self.clip_frames, "clip_frames", 1)
        lat = 0.5 * self.clip_frames / self.rate_hz if self.latency_s is None else self.latency_s
        if not (np.isfinite(lat) and lat >= 0):
            raise ValueError(f"latency_s must be a finite number >= 0 s, got {self.latency_s!r}")
        object.__setattr__(self, "latency_s", float(lat))
        for name, k in (("static_confusion", 2), ("temporal_confusion", 3)):
            C = np.array(getattr(self, name), dtype=np.float64)
            if C.shape != (k, k) or np.any(C < 0) or not np.allclose(C.sum(axis=1), 1.0):
                raise ValueError(f"{name} must be a ({k}, {k}) matrix of rows summing to 1")
            C.setflags(write=False)
            object.__setattr__(self, name, C)
        if not 0.0 <= self.persistence < 1.0:
            raise ValueError(f"persistence must be in [0, 1), got {self.persistence!r}")

    @property
    def clip_s(self) -> float:
        """Time the clip spans, s (``clip_frames / rate_hz``, 0.4 s in the seed)."""
        return self.clip_frames / self.rate_hz

    def prediction_times(self, duration_s: float) -> FloatArray:
        """Issue times (M,) of the predictions in ``[0, duration_s)``, s."""
        k0 = self.clip_frames - 1
        n = int(np.floor(duration_s * self.rate_hz - 1e-9)) + 1
        return np.arange(k0, max(k0, n)) / self.rate_hz

    def confirm_samples(self, n_predictions: int, fs: float) -> int:
        """FSM confirmation count, in samples at ``fs``, that ``n_predictions`` successive
        equal predictions held at ``fs`` (:meth:`hold`) reach: the count passes
        ``(n - 1) * fs / rate_hz + 1`` at the first sample of the n-th prediction."""
        n = int_at_least(n_predictions, "n_predictions", 1)
        per = int(round(check_fs(fs) / self.rate_hz))
        return (n - 1) * per + 1

    def _draw(self, true: NDArray, C: FloatArray, rng: np.random.Generator) -> NDArray:
        out = np.empty(true.size, dtype=np.int64)
        cdf = np.cumsum(C, axis=1)
        u = rng.random(true.size)
        keep = rng.random(true.size) < self.persistence
        for i, c in enumerate(true):
            if i > 0 and keep[i] and true[i - 1] == c:
                out[i] = out[i - 1]
            else:
                out[i] = min(int(np.searchsorted(cdf[c], u[i], side="right")), C.shape[1] - 1)
        return out

    def observe(
        self,
        activated: ArrayLike,
        temporal: ArrayLike,
        fs: float,
        rng: np.random.Generator,
    ) -> StateObservations:
        """Predictions of the true state streams ``activated``, ``temporal`` (both at ``fs``).

        Parameters
        ----------
        activated : array_like of bool, shape (T,)
            True static state per sample.
        temporal : array_like of int, shape (T,)
            True temporal state per sample (-1 / 0 / +1).
        fs : float
            Rate of the true streams, Hz.
        rng : numpy Generator
            Draws the errors.

        Returns
        -------
        StateObservations
        """
        fs = check_fs(fs)
        act = np.asarray(activated, dtype=bool)
        tmp = np.asarray(temporal).astype(np.int8)
        if act.ndim != 1 or act.shape != tmp.shape:
            raise ValueError(f"activated and temporal must be 1-D of equal length, got "
                             f"{act.shape}, {tmp.shape}")  # fmt: skip
        if not np.all(np.isin(tmp, (-1, 0, 1))):
            raise ValueError("temporal must hold -1, 0 or 1")
        t = self.prediction_times(act.size / fs)
        idx = np.clip(np.floor((t - self.latency_s) * fs + 1e-9).astype(np.int64), 0, act.size - 1)
        ta, tt = act[idx], tmp[idx]
        pa = self._draw(ta.astype(np.int64), self.static_confusion, rng).astype(bool)
        pt = (self._draw(tt.astype(np.int64) + 1, self.temporal_confusion, rng) - 1).astype(np.int8)
        return StateObservations(t, pa, pt, ta, tt)

    @staticmethod
    def hold(obs: StateObservations, fs: float, n: int) -> tuple[NDArray[np.bool_], NDArray]:
        """The predictions as the control loop sees them: zero-order hold at ``fs``.

        Sample ``j`` (time ``j / fs``) carries the newest prediction issued at or before it;
        before the first one, inactivated and stable.

        Returns
        -------
        activated : ndarray of bool, shape (n,)
        temporal : ndarray of int8, shape (n,)
        """
        fs = check_fs(fs)
        tj = np.arange(int(n)) / fs
        k = np.searchsorted(obs.t, tj + 1e-9, side="right") - 1
        act = np.where(k >= 0, obs.activated[np.maximum(k, 0)], False)
        tmp = np.where(k >= 0, obs.temporal[np.maximum(k, 0)], 0).astype(np.int8)
        return act.astype(bool), tmp
