"""The reproduction side of :class:`hsmmgmr.models.HSMM` (docs/method.md §4), a base class of
it: the online filter, the online regressor (eq. 20), the online tracker (the predicted state
sequence and a receding-horizon LQT) and batch GMR. The objects live in
:mod:`hsmmgmr.models.online` and :mod:`hsmmgmr.models.tracking`; these methods validate the
column indices and build them from a fitted model."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hsmmgmr.models.gmr import conditional_factors, contracting_factors, mixture_regression
from hsmmgmr.models.online import HSMMFilter, OnlineRegressor
from hsmmgmr.models.tracking import OnlineTracker

__all__ = ["_Reproduction"]


class _Reproduction:
    """Methods of :class:`hsmmgmr.models.HSMM` that reproduce from a fitted model (they use its
    ``params_``, ``_check_fitted``, ``_dims``, ``_inputs`` and ``forward``)."""

    def filter(self, dims: ArrayLike) -> HSMMFilter:
        """Online filter on ``dims``: ``f.step(x_t) -> h_t`` (the same numbers as forward).

        Parameters
        ----------
        dims : column indices the filter reads.

        Returns
        -------
        :class:`hsmmgmr.models.online.HSMMFilter`
        """
        self._check_fitted()
        return HSMMFilter(self, self._dims(dims))

    def online_regressor(
        self, in_dims: ArrayLike, out_dims: ArrayLike, contracting: bool = False
    ) -> OnlineRegressor:
        """Online filter + GMR: ``r.step(x_t) -> y*_t`` (optionally ``return_cov``).

        Parameters
        ----------
        in_dims, out_dims : disjoint column indices.
        contracting : the outputs are the velocity of the inputs; use
            :func:`hsmmgmr.models.gmr.contracting_factors` (every state's field contracting).

        Returns
        -------
        :class:`hsmmgmr.models.online.OnlineRegressor`
        """
        self._check_fitted()
        return OnlineRegressor(
            self,
            self._dims(in_dims, "in_dims"),
            self._dims(out_dims, "out_dims"),
            contracting=contracting,
        )

    def online_tracker(
        self,
        pos_dims: ArrayLike,
        vel_dims: ArrayLike,
        dt: float,
        horizon: int | None = None,
        control_cost: ArrayLike | float | None = None,
        position_offsets: ArrayLike | None = None,
        final_state: int | None = None,
        evidence_weight: float = 1.0,
    ) -> OnlineTracker:
        """Receding-horizon LQT of the predicted state sequence: ``tr.step(x, v=None) ->
        (x_next, v_next)`` (docs/method.md §4, :class:`hsmmgmr.models.tracking.OnlineTracker`).

        Parameters
        ----------
        pos_dims, vel_dims : disjoint column indices of the positions and their velocities.
        dt : sample step of the training data [s].
        horizon : H [samples]; None -> the mean expected state duration
            (:func:`.tracking.default_horizon`).
        control_cost : R (d, d) or a scalar; None -> ``dt^2`` times the inverse of the
            states' mean velocity covariance (:func:`.tracking.default_control_cost`).
        position_offsets : optional (K, d) added to the states' position means.
        final_state : the state the demonstrations end in (its transitions are not followed
            in the prediction); None: follow every transition.
        evidence_weight : beta in [0, 1], the power of the emission densities in the filter
            (1: the plain filter; :func:`.tracking.default_evidence_weight` gives the
            effective-sample-size rule from the training sequences, which the skills use).
        """
        self._check_fitted()
        return OnlineTracker(
            self,
            self._dims(pos_dims, "pos_dims"),
            self._dims(vel_dims, "vel_dims"),
            dt,
            horizon=horizon,
            control_cost=control_cost,
            position_offsets=position_offsets,
            final_state=final_state,
            evidence_weight=evidence_weight,
        )

    def regress(
        self,
        x: ArrayLike,
        in_dims: ArrayLike,
        out_dims: ArrayLike,
        return_cov: bool = False,
        contracting: bool = False,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """GMR (eqs. 20-21) driven by ``forward(x, in_dims)``.

        Parameters
        ----------
        x : (T, D) or (T, len(in_dims)) inputs.
        in_dims, out_dims : disjoint column indices.
        return_cov : also return the (T, Dout, Dout) conditional covariances.
        contracting : the outputs are the velocity of the inputs; regress with
            :func:`hsmmgmr.models.gmr.contracting_factors`.

        Returns
        -------
        y : (T, Dout) [, cov : (T, Dout, Dout)]
        """
        self._check_fitted()
        i_in = self._dims(in_dims, "in_dims")
        i_out = self._dims(out_dims, "out_dims")
        f = conditional_factors(self.params_.means, self.params_.covs, i_in, i_out)
        if contracting:
            f = contracting_factors(f)
        xin = self._inputs(x, i_in)
        h = self.forward(xin, i_in)
        return mixture_regression(h, xin, f, return_cov=return_cov)
