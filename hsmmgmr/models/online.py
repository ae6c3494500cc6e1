"""Online reproduction with a fitted HSMM, one control tick at a time (docs/method.md §4).

* :class:`HSMMFilter` -- the filtered state probabilities ``h_t(i) = P(s_t = i | x_1..x_t)``
  on a subset of the columns (the robot's measured positions), one :meth:`~HSMMFilter.step`
  per sample;
* :class:`OnlineRegressor` -- a filter step and Gaussian mixture regression (eqs. 20-21);
* :class:`OnlineRegressorGroup` -- several regressors on the same input (the method's motion
  and stiffness models) advanced in one stacked step.

Everything is pure numpy and runs the same recursion and scalings as the batch
:meth:`hsmmgmr.models.HSMM.forward` (JAX), so both agree to rounding (~1e-14). The objects are
built from a fitted model by :meth:`HSMM.filter <hsmmgmr.models.HSMM.filter>` and
:meth:`HSMM.online_regressor <hsmmgmr.models.HSMM.online_regressor>`; this module only reads
the model's public ``params_``, ``n_dims`` and :meth:`~hsmmgmr.models.HSMM.tables`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from hsmmgmr.models._gaussian import stack_whitened, whiten, whitened_log_density
from hsmmgmr.models.gmr import ConditionalFactors, conditional_factors, contracting_factors

if TYPE_CHECKING:  # only for annotations: hsmm.py imports this module
    from hsmmgmr.models.hsmm import HSMM

__all__ = ["FilterLostError", "HSMMFilter", "OnlineRegressor", "OnlineRegressorGroup"]

_CLIP = 700.0  # exp(700) ~ 1e304: finite; as the batch kernels (_hsmm_ops._CLIP)


class FilterLostError(ValueError):
    """The online filter has no mass left: no state of the model can explain the inputs seen
    since the last ``reset()`` (far from every demonstration, or longer than the model
    allows). A ``ValueError``; callers that recover (reset and go on) catch this one only."""


class HSMMFilter:
    """Online filtered state probabilities ``h_t = P(s_t | x_1..x_t)`` on ``dims``.

    O(K d_max) state (the normalised segment buffer ``F`` of :mod:`._hsmm_ops`, laid out
    state-major (K, d_max), and the start weights). Emission densities use precomputed inverse
    Cholesky factors of the marginal covariances on ``dims``, stacked so that one matrix-vector
    product evaluates all K Mahalanobis vectors (:func:`._gaussian.whiten`).

    Parameters
    ----------
    model : fitted :class:`hsmmgmr.models.HSMM`.
    dims : (Din,) validated column indices of the model's data the filter reads.

    Attributes
    ----------
    dims : (Din,) the input columns.
    n_dims : D, the model's full row size (a step accepts a full row too).
    n_states, n_inputs : K and Din.
    emission : :class:`._gaussian.WhitenedGaussians` of the K marginals on ``dims``.
    init : (K,) initial state probabilities.
    trans : (K, K) transitions ``trans[j, i] = P(next i | j)``.
    hazard : (K, d_max) ``p_i(d) / S_i(d)`` (end of a segment that has lasted d samples).
    cont : (K, d_max - 1) ``S_i(d + 1) / S_i(d)`` (it goes on).
    t : number of steps since the last :meth:`reset`.
    log_norm_ : ``log p(x_1..x_t)`` accumulated by the steps [nats].
    """

    def __init__(self, model: HSMM, dims: np.ndarray) -> None:
        p = model.params_
        self.dims = np.asarray(dims)
        self.n_dims = int(model.n_dims)
        tab = model.tables()
        self.init = tab.init
        self.trans = np.ascontiguousarray(tab.trans)
        # state-major (K, d_max) layout: reductions over d run along contiguous rows
        self.hazard = np.ascontiguousarray(tab.hazard.T)
        self.cont = np.ascontiguousarray(tab.cont.T)
        mu = p.means[:, self.dims]
        cov = p.covs[:, self.dims][:, :, self.dims]
        self.n_states, self.n_inputs = mu.shape
        self.emission = whiten(mu, cov)
        K, Dm = self.n_states, tab.pmf.shape[0]
        self._ones = np.ones(Dm)
        self._bufs = (np.zeros((K, Dm)), np.zeros((K, Dm)))
        self._logp = np.empty(K)
        self.reset()

    def reset(self) -> None:
        """Start a new sequence."""
        self._i = 0
        self._bufs[0][:] = 0.0
        self._s = self.init.copy()
        self.t = 0
        self.log_norm_ = 0.0

    def inputs(self, x: ArrayLike) -> np.ndarray:
        """The (Din,) input vector of one sample given restricted ((Din,)) or as a full row
        ((D,), the columns ``dims`` are taken); ValueError naming both sizes otherwise."""
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        if x.size == self.dims.size:
            return x
        if x.size == self.n_dims:
            return x[self.dims]
        raise ValueError(
            f"x_t: has {x.size} values; expected {self.dims.size} (dims={self.dims.tolist()}) "
            f"or {self.n_dims} (full row)"
        )

    def log_emissions(self, x: np.ndarray) -> np.ndarray:
        """(K,) ``log N(x; mu_i^x, Sigma_i^xx)`` of one (Din,) input vector [nats]."""
        return whitened_log_density(x, self.emission)

    def step(self, x: ArrayLike) -> np.ndarray:
        """Advance one sample.

        Parameters
        ----------
        x : (Din,) input or (D,) full row.

        Returns
        -------
        (K,) ``h_t``, summing to one.

        Raises
        ------
        FilterLostError
            When no state can explain the sequence any more (call :meth:`reset`).
        """
        x = self.inputs(x)
        lb = self.log_emissions(x)
        F = self._bufs[self._i]
        S = self._bufs[1 - self._i]
        S[:, 0] = self._s
        np.multiply(F[:, :-1], self.cont, out=S[:, 1:])
        pred = S @ self._ones
        pos = pred > 0
        lp = np.log(pred, out=self._logp, where=pos)
        if not pos.all():
            lp[~pos] = -np.inf
        m = np.max(lb + lp)
        if not np.isfinite(m):
            m = np.max(lb)
        bt = np.exp(np.minimum(lb - m, _CLIP))
        c = pred @ bt
        w = bt / c if c > 0 else np.zeros_like(bt)
        S *= w[:, None]
        alpha = np.einsum("kd,kd->k", self.hazard, S)
        self._s = alpha @ self.trans
        self._i = 1 - self._i
        self.t += 1
        self.log_norm_ += (math.log(c) + m) if c > 0 else -math.inf
        # h_t(i) = P(s_t = i | x_1..x_t): the running segments weighed by the duration
        # survival (the buffer rows), not the segment-end alpha (method.md §4)
        occ = pred * w
        so = occ.sum()
        if so > 0:
            return occ / so
        raise FilterLostError(
            f"x_t at tick {self.t - 1}: no state of the model can explain the input sequence "
            "(the forward variable has no mass left: the input is far from every "
            "demonstration or longer than the model allows); call reset() to start again"
        )


class OnlineRegressor:
    """Filter step + GMR (eq. 20) in one call, for control loops.

    With the conditional means written as ``m_i(x) = b_i + G_i x`` (``b_i = mu_i^y - G_i
    mu_i^x``), eq. 20 is ``y* = h @ b + (sum_i h_i G_i) x``: two small matrix products per tick.

    Parameters
    ----------
    model : fitted :class:`hsmmgmr.models.HSMM`.
    in_dims, out_dims : validated, disjoint column indices.
    contracting : the outputs are the velocity of the inputs; use
        :func:`hsmmgmr.models.gmr.contracting_factors` (every state's field contracting).

    Attributes
    ----------
    filter : the :class:`HSMMFilter` on ``in_dims``.
    factors : :class:`hsmmgmr.models.gmr.ConditionalFactors` of the regression.
    offsets : (K, Dout) ``b_i``.
    h_ : (K,) weights of the last step (None after :meth:`reset`).
    """

    def __init__(
        self,
        model: HSMM,
        in_dims: np.ndarray,
        out_dims: np.ndarray,
        contracting: bool = False,
    ) -> None:
        self.filter = HSMMFilter(model, in_dims)
        f = conditional_factors(model.params_.means, model.params_.covs, in_dims, out_dims)
        if contracting:
            f = contracting_factors(f)
        self.factors: ConditionalFactors = f
        K, Dout, Din = f.gain.shape
        self.offsets = f.mu_y - np.einsum("koi,ki->ko", f.gain, f.mu_x)
        self._G = np.ascontiguousarray(f.gain.reshape(K, Dout * Din))
        self._shape = (Dout, Din)
        self.h_: np.ndarray | None = None

    @property
    def n_outputs(self) -> int:
        """Dout."""
        return self._shape[0]

    def reset(self) -> None:
        """Start a new sequence."""
        self.filter.reset()
        self.h_ = None

    def step(
        self, x: ArrayLike, return_cov: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Advance one sample and regress.

        Parameters
        ----------
        x : (Din,) input or (D,) full row.
        return_cov : also return the (Dout, Dout) covariance of eq. 21.

        Returns
        -------
        y : (Dout,) ``y*_t`` [, cov : (Dout, Dout)].
        """
        x = self.filter.inputs(x)
        h = self.filter.step(x)
        self.h_ = h
        y = h @ self.offsets + (h @ self._G).reshape(self._shape) @ x
        if not return_cov:
            return y
        m = self.offsets + np.einsum("koi,i->ko", self.factors.gain, x)
        dm = m - y
        cov = np.einsum("k,kop->op", h, self.factors.cond_cov) + np.einsum("k,ko,kp->op", h, dm, dm)
        return y, 0.5 * (cov + cov.T)


class OnlineRegressorGroup:
    """Several :class:`OnlineRegressor` s driven by the same input, advanced in one call.

    The method runs two HSMMs per control tick on the same measured ``q`` (model 1 -> ``dq*``,
    model 2 -> ``k*``). When the models share ``K``, ``d_max`` and the input/output sizes, their
    filter buffers are stacked and every numpy operation of :meth:`HSMMFilter.step` is done once
    for all of them, which halves the per-tick interpreter overhead for two models. The numbers
    are those of the individual regressors (to rounding); other combinations fall back to
    stepping the members one after the other.

    Parameters
    ----------
    regressors : iterable of :class:`OnlineRegressor` (at least one), sharing the input dims.

    Attributes
    ----------
    regressors : the members.
    stacked : whether the members run as one stacked step.
    h_ : (n, K) weights of the last step (a list of (K_i,) arrays when the members' K differ).

    ``step(x_t)`` returns a list of ``y*_t`` (one per member). When a member's filter has no
    mass left, :class:`FilterLostError` is raised (call ``reset()``).
    """

    def __init__(self, regressors: Iterable[OnlineRegressor]) -> None:
        regs = list(regressors)
        if not regs:
            raise ValueError("OnlineRegressorGroup needs at least one OnlineRegressor")
        self.regressors = regs
        fs = [r.filter for r in regs]
        f0 = fs[0]
        same = all(
            f.n_states == f0.n_states
            and f.n_inputs == f0.n_inputs
            and f.hazard.shape == f0.hazard.shape
            and r.factors.gain.shape == regs[0].factors.gain.shape
            for r, f in zip(regs, fs, strict=True)
        )
        self.stacked = same and len(regs) > 1
        self.h_: np.ndarray | list[np.ndarray] | None = None
        if not self.stacked:
            return
        n, K, Din = len(regs), f0.n_states, f0.n_inputs
        self._n, self._K, self._Din = n, K, Din
        self._emission = stack_whitened([f.emission for f in fs])  # const (n, K)
        self._hazard = np.concatenate([f.hazard for f in fs])  # (nK, Dm)
        self._cont = np.concatenate([f.cont for f in fs])
        self._trans = np.stack([f.trans for f in fs])  # (n, K, K)
        self._init = np.stack([f.init for f in fs])
        Dm = self._hazard.shape[1]
        self._HW = np.ascontiguousarray(
            np.stack([np.ones_like(self._hazard), self._hazard], axis=1)
        )  # (nK, 2, Dm): row sums and hazard-weighted sums of the buffer in one matmul
        self._bufs = (np.zeros((n * K, Dm)), np.zeros((n * K, Dm)))
        self._logp = np.empty((n, K))
        self._b = np.stack([r.offsets for r in regs])  # (n, K, Dout)
        Dout = regs[0].factors.gain.shape[1]
        self._G = np.stack(
            [np.ascontiguousarray(r.factors.gain.reshape(K, Dout * Din)) for r in regs]
        )  # (n, K, Dout*Din)
        self._shape = (n, Dout, Din)
        self.reset()

    def reset(self) -> None:
        """Start a new sequence for every member."""
        for r in self.regressors:
            r.reset()
        if self.stacked:
            self._i = 0
            self._bufs[0][:] = 0.0
            self._s = self._init.copy()
        self.h_ = None

    def step(self, x: ArrayLike) -> list[np.ndarray]:
        """Advance every member one sample with input ``x`` ((Din,) or a (D,) full row).

        Returns
        -------
        list of (Dout_i,) outputs, one per member.

        Raises
        ------
        FilterLostError
            When a member's filter has no mass left (call :meth:`reset`).
        """
        if not self.stacked:
            out = [r.step(x) for r in self.regressors]
            hs = [r.h_ for r in self.regressors]
            # (n, K) when the members share K, else a list of (K_i,) arrays
            self.h_ = np.stack(hs) if len({h.shape for h in hs}) == 1 else hs
            return out
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        if x.size != self._Din:
            x = self.regressors[0].filter.inputs(x)
        n, K = self._n, self._K
        lb = whitened_log_density(x, self._emission)  # (n, K)
        F = self._bufs[self._i]
        S = self._bufs[1 - self._i]
        S[:, 0] = self._s.reshape(-1)
        np.multiply(F[:, :-1], self._cont, out=S[:, 1:])
        # pred (before the emission) and the hazard-weighted sum in one product
        r = np.matmul(self._HW, S[:, :, None])[:, :, 0]  # (nK, 2)
        pred = r[:, 0].reshape(n, K)
        pos = pred > 0
        lp = np.log(pred, out=self._logp, where=pos)
        if not pos.all():
            lp[~pos] = -np.inf
        lp += lb
        m = lp.max(axis=1, keepdims=True)
        if not np.isfinite(m).all():
            m = np.where(np.isfinite(m), m, np.max(lb, axis=1, keepdims=True))
        lb -= m
        np.minimum(lb, _CLIP, out=lb)
        bt = np.exp(lb, out=lb)
        c = np.sum(pred * bt, axis=1, keepdims=True)
        w = np.divide(bt, c, out=bt, where=c > 0)
        if not (c > 0).all():
            w[(c <= 0)[:, 0]] = 0.0
        wf = w.reshape(-1)
        S *= wf[:, None]
        alpha = (r[:, 1] * wf).reshape(n, K)
        self._s = np.matmul(alpha[:, None, :], self._trans)[:, 0]
        self._i = 1 - self._i
        # filtered state probabilities (survival-weighted running segments, method.md §4)
        h = pred * w
        so = h.sum(1, keepdims=True)
        if not (so > 0).all():
            raise FilterLostError(
                "x_t: no state of a model can explain the input sequence (the forward "
                "variable has no mass left); call reset() to start again"
            )
        h /= so
        self.h_ = h
        hb = np.matmul(h[:, None, :], self._b)[:, 0]
        hg = np.matmul(h[:, None, :], self._G)[:, 0].reshape(self._shape)
        out = hb + np.matmul(hg, x)
        return list(out)
