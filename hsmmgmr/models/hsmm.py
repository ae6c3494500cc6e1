"""Explicit-duration hidden semi-Markov model with true Baum-Welch (docs/method.md §3-4).

``HSMM`` trains the model of method.md section 3 by explicit-duration EM (Yu 2010): the E-step
runs over segments, the M-step re-estimates ``pi``, ``A``, the Gaussian duration of every
state and the Gaussian emissions. The reproduction side (section 4) is the filtered state
probability ``h_t(i) = P(s_t = i | x_1..x_t)`` (running segments weighed by the duration
survival; not the segment-end forward variable of eq. 18) computed from a subset of the columns
(the robot's measured positions) and Gaussian mixture regression driven by it, in batch
(:meth:`HSMM.forward`, :meth:`HSMM.regress`) and online, one control tick at a time
(:meth:`HSMM.filter`, :meth:`HSMM.online_regressor`; the classes live in
:mod:`hsmmgmr.models.online`). :meth:`HSMM.decode` gives the most likely segmentation (Viterbi)
and :meth:`HSMM.select` chooses the number of states (BIC or held-out GMR error).

Float64
-------
Every kernel runs inside ``jax.enable_x64(True)`` (a thread-local context manager, see
:mod:`hsmmgmr.models._jax`); the global ``jax_enable_x64`` flag is never changed, so the rest
of a user's JAX program keeps its own dtype. All public results are numpy float64 arrays.

Conventions
-----------
* ``trans[j, i] = P(next i | j)``, zero diagonal.
* Durations are in samples: the Gaussian ``N(d; dur_mean_i, dur_var_i)`` evaluated at
  ``d = 1..d_max`` and normalised.
* The last segment of every demonstration ends exactly at its last sample.
* ``d_max`` defaults to ``ceil(2.5 * T_max / K)`` (eq. 13).
* Covariance regularisation: ``reg_covar * var(column)`` (over all training samples) is added
  to every covariance diagonal at every M-step; a constant column uses
  ``reg_covar * max(1, mean variance)`` (:func:`._gaussian.ridge`, shared with the GMM).
  Durations: ``dur_var >= min_dur_var``.
* Variance floor (``var_floor``, scalar or (D,), optional): every covariance is raised to
  ``Sigma >= diag(var_floor)`` in the Loewner order, the exact constrained M-step, so EM stays
  monotone (:func:`._hsmm_ops.floor_covariances`). Use it when the demonstrations hold a state
  on a lower-dimensional set (a posture held still) while a new execution varies more:
  :func:`hsmmgmr.skill.phase_variance` derives it from the demonstrations.
* Initialisation: ``init="kbins"`` (deterministic, K equal time bins per demonstration, as
  pbdlib's ``init_hmm_kbins``) or ``"kmeans"`` (k-means++ seeded by ``seed``, states ordered
  by mean time), then left-to-right ``A`` and ``pi`` (:mod:`._hsmm_init`).
* Convergence: EM stops when the relative change of the total log-likelihood is at most
  ``tol`` (the GMM's rule, :mod:`._em`); at ``n_iter`` without that it warns
  :class:`hsmmgmr.exceptions.ConvergenceWarning`.
* Kernels: ``backend="auto"`` (default) runs the compiled FFI kernels when they load, else
  JAX (:func:`._hsmm_ops.resolve_backend`, resolved at every call); ``"jax"`` / ``"ffi"``
  force one.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from os import PathLike
from typing import Any

import jax.numpy as jnp
import numpy as np
from numpy.typing import ArrayLike

from hsmmgmr._validate import positive, positive_int
from hsmmgmr.exceptions import NotFittedError
from hsmmgmr.models import _data, _hsmm_io, _selection
from hsmmgmr.models import _hsmm_filter as filt
from hsmmgmr.models import _hsmm_ops as ops
from hsmmgmr.models._em import EMMonitor, Progress, check_n_iter_tol, check_progress
from hsmmgmr.models._gaussian import (
    log_gaussian,
    ridge,
    training_ridge,
    whitened_log_densities,
)
from hsmmgmr.models._hsmm_init import (
    check_var_floor,
    effective_floor,
    initial_labels,
    initial_params,
)
from hsmmgmr.models._hsmm_io import FORMAT, FORMAT_VERSION
from hsmmgmr.models._hsmm_repro import _Reproduction
from hsmmgmr.models._jax import x64
from hsmmgmr.models._sampling import sample_sequences
from hsmmgmr.models._viterbi import Segmentation, viterbi_segments
from hsmmgmr.models.gmr import _as_dims
from hsmmgmr.models.online import (
    FilterLostError,
    ForwardRecursion,
    HSMMFilter,
    OnlineRegressor,
    OnlineRegressorGroup,
)
from hsmmgmr.models.params import HSMMParams, HSMMTables, check_params

__all__ = [
    "HSMM",
    "HSMMFilter",
    "OnlineRegressor",
    "OnlineRegressorGroup",
    "FilterLostError",
    "Segmentation",
    "FORMAT",
    "FORMAT_VERSION",
]

# benchmarks/hsmm.py and tests import these two from here
_pad, _reg_diag = _data.pad, ridge
_SAVED = ("reg_covar", "min_dur_var", "seed", "n_iter", "tol", "backend", "var_floor")
_BACKENDS = ("auto", *ops.BACKENDS)


def _jnp_params(p: HSMMParams) -> HSMMParams:
    return HSMMParams(*(jnp.asarray(a) for a in p))


class HSMM(_Reproduction):
    """Explicit-duration hidden semi-Markov model with Gaussian durations and emissions.

    Parameters
    ----------
    n_states : K.
    max_duration : d_max in samples; None -> ``ceil(eta * T_max / K)`` at fit time (eq. 13).
    seed : seed of the ``"kmeans"`` initialisation (``"kbins"`` is deterministic anyway).
    reg_covar : relative covariance regularisation (see module docstring).
    min_dur_var : floor of the duration variances [samples^2].
    init : ``"kbins"`` (default) or ``"kmeans"``.
    eta : factor of the default d_max.
    var_floor : None, a scalar or a (D,) array of per-column variance floors (units of the
        column squared; see module docstring). Entries 0 mean "no floor" for that column.
    n_iter : maximum number of EM iterations (:meth:`fit` may override it).
    tol : EM stops when the relative change of the total log-likelihood is at most ``tol``.
    verbose : show EM progress (iteration, log-likelihood, relative change): a tqdm bar when
        stderr is a terminal, one summary line per model otherwise. Silent by default.
    progress : ``"auto"``, ``"bar"``, ``"line"`` or a callable receiving the summary line: how
        ``verbose`` shows it (:mod:`hsmmgmr.models._em`).
    backend : ``"auto"`` (default), ``"jax"`` or ``"ffi"``: the kernels; stored as given and
        resolved with :func:`._hsmm_ops.resolve_backend` at every call.

    Attributes
    ----------
    params_ : HSMMParams (numpy float64), after fit / from_params / load.
    max_duration_ : resolved d_max.
    log_likelihood_history_ : list of float, total log-likelihood at each EM iteration (of the
        parameters entering that iteration) [nats].
    n_iter_ : EM iterations run (0 for a model made from parameters).
    converged_ : whether ``tol`` was reached (False for a model made from parameters).

    Raises
    ------
    hsmmgmr.exceptions.NotFittedError
        From every method that needs parameters, before fit / from_params / load.
    """

    def __init__(
        self,
        n_states: int = 15,
        max_duration: int | None = None,
        seed: int = 0,
        reg_covar: float = 1e-6,
        min_dur_var: float = 1.0,
        init: str = "kbins",
        eta: float = 2.5,
        var_floor: float | ArrayLike | None = None,
        *,
        n_iter: int = 100,
        tol: float = 1e-6,
        verbose: bool = False,
        progress: Progress = "auto",
        backend: str = "auto",
    ) -> None:
        if not (np.isfinite(reg_covar) and reg_covar >= 0):
            raise ValueError(f"reg_covar must be finite and >= 0, got {reg_covar!r}")
        if init not in ("kbins", "kmeans"):
            raise ValueError(f"init must be 'kbins' or 'kmeans', got {init!r}")
        if backend not in _BACKENDS:
            raise ValueError(f"backend must be one of {_BACKENDS}, got {backend!r}")
        self.n_states = positive_int(n_states, "n_states")
        self.max_duration = (
            None if max_duration is None else positive_int(max_duration, "max_duration", "or None")
        )
        self.seed = int(seed)
        self.reg_covar = float(reg_covar)
        self.min_dur_var = positive(min_dur_var, "min_dur_var", "[samples^2]")
        self.init = init
        self.eta = float(eta)
        self.var_floor = check_var_floor(var_floor)
        self.n_iter, self.tol = check_n_iter_tol(n_iter, tol)
        self.verbose = bool(verbose)
        self.progress = check_progress(progress)
        self.backend = backend
        self.params_: HSMMParams | None = None
        self.max_duration_: int | None = None
        self.log_likelihood_history_: list[float] = []
        self.n_iter_ = 0
        self.converged_ = False

    # --- construction ---------------------------------------------------------------------
    @classmethod
    def from_params(cls, params: HSMMParams, max_duration: int, **kwargs: Any) -> HSMM:
        """A fitted model from given parameters (validated by :func:`.params.check_params`).

        Parameters
        ----------
        params : HSMMParams of K states on D columns.
        max_duration : d_max in samples.
        **kwargs : other settings of ``__init__`` (``n_states`` is taken from ``params``).
        """
        p = check_params(params)
        max_duration = positive_int(max_duration, "max_duration")
        m = cls(n_states=p.init.shape[0], max_duration=max_duration, **kwargs)
        m.params_ = p
        m.max_duration_ = max_duration
        return m

    @property
    def n_dims(self) -> int:
        """D, the number of columns the model was fitted on."""
        self._check_fitted()
        return self.params_.means.shape[1]

    def _check_fitted(self) -> None:
        if self.params_ is None:
            raise NotFittedError("this HSMM is not fitted: call fit() or HSMM.from_params() first")

    def _backend(self) -> str:
        return ops.resolve_backend(self.backend)

    # --- training -------------------------------------------------------------------------
    def fit(
        self,
        demos: ArrayLike | Sequence[ArrayLike],
        n_iter: int | None = None,
        tol: float | None = None,
        verbose: bool | None = None,
    ) -> HSMM:
        """Explicit-duration Baum-Welch on a list of (T_m, D) demonstrations.

        Parameters
        ----------
        demos : list of (T_m, D) arrays (lengths may differ), or one (T, D) array.
        n_iter, tol, verbose : override the settings of ``__init__`` for this call (None: use
            them); EM stops when the relative change of the total log-likelihood is <= tol.

        Returns
        -------
        self

        Warns
        -----
        hsmmgmr.exceptions.ConvergenceWarning
            When EM stops at ``n_iter`` iterations before reaching ``tol``.
        """
        demos = _data.check_demos(demos, min_length=self.n_states)
        n_iter, tol = check_n_iter_tol(
            self.n_iter if n_iter is None else n_iter, self.tol if tol is None else tol
        )
        backend = self._backend()
        T_max = max(z.shape[0] for z in demos)
        # eq. 13 unless set (max_duration is None or a positive int)
        self.max_duration_ = self.max_duration or int(math.ceil(self.eta * T_max / self.n_states))
        X = np.concatenate(demos)
        reg = training_ridge(X, self.reg_covar)
        floor = effective_floor(self.var_floor, X.shape[1], reg)
        labels = initial_labels(demos, self.n_states, self.init, self.seed)
        p0 = initial_params(demos, labels, self.n_states, reg, self.max_duration_, self.min_dur_var)
        if floor is not None:
            with x64():
                p0 = p0._replace(covs=np.asarray(ops.floor_covariances(p0.covs, floor)))
        Z, lengths = _pad(demos, self.max_duration_)
        verbose = self.verbose if verbose is None else bool(verbose)
        monitor = EMMonitor(f"HSMM K={self.n_states}", n_iter, tol, verbose, self.progress)
        converged = False
        with x64():
            params = _jnp_params(p0)
            Zj, Lj, Rj, mdv = (jnp.asarray(a) for a in (Z, lengths, reg, self.min_dur_var))
            Fj = None if floor is None else jnp.asarray(floor)
            for _ in range(n_iter):
                new, ll = ops.em_step(
                    params, Zj, Lj, Rj, mdv, d_max=self.max_duration_, floor=Fj, backend=backend
                )
                done = monitor.record(float(np.sum(np.asarray(ll))))
                if not np.all(np.isfinite(np.asarray(new.means))):
                    break  # pragma: no cover - guarded in the M-step
                params = new
                if done:
                    converged = True
                    break
            self.params_ = HSMMParams(*(np.array(a, dtype=np.float64) for a in params))
        monitor.finish(converged)
        self.converged_ = converged
        self.n_iter_ = len(monitor.history)
        self.log_likelihood_history_ = monitor.history
        return self

    @classmethod
    def select(
        cls,
        demos: ArrayLike | Sequence[ArrayLike],
        n_states: Iterable[int] = range(2, 11),
        criterion: str = "bic",
        in_dims: ArrayLike | None = None,
        out_dims: ArrayLike | None = None,
        **settings: Any,
    ) -> tuple[HSMM, dict[str, np.ndarray]]:
        """Choose the number of states: fit one model per ``K`` and keep the best.

        Parameters
        ----------
        demos : as :meth:`fit` (every demonstration longer than the largest K).
        n_states : the candidate K (>= 1).
        criterion : ``"bic"`` (``-2 log L + p log N``, N samples in all, p the HSMM's own
            count ``(K - 1) + K max(K - 2, 0) + 2 K + K D + K D (D + 1) / 2``: initial
            probabilities, transitions without self-transitions, duration means and variances,
            Gaussian means, full covariances) or ``"heldout"`` (leave-one-demo-out GMR error of
            ``out_dims`` from ``in_dims``, per-column standardised; needs >= 2 demonstrations).
            Lower is better, ties go to the smaller K (:mod:`hsmmgmr.models._selection`).
        in_dims, out_dims : disjoint column indices, required by ``"heldout"``.
        **settings : other ``__init__`` settings of every model (seed, var_floor, n_iter, ...).

        Returns
        -------
        model : the best HSMM, fitted on all demonstrations.
        table : dict of (n_candidates,) arrays by increasing K: ``n_states``, ``score`` and,
            for ``"bic"``, ``log_likelihood``, ``n_parameters``, ``n_iter``, ``converged``; for
            ``"heldout"``, ``n_failed`` (held-out demonstrations the model lost).
        """
        demos = _data.check_demos(demos)
        return _selection.select(cls, demos, n_states, criterion, in_dims, out_dims, settings)

    # --- likelihood, filtered state probabilities, segmentation ---------------------------
    def log_likelihood(
        self, demos: ArrayLike | Sequence[ArrayLike], per_demo: bool = False
    ) -> float | np.ndarray:
        """Log-likelihood under the segment-end convention of §3 [nats].

        Parameters
        ----------
        demos : list of (T_m, D) arrays, or one (T, D) array.
        per_demo : return one value per demonstration instead of the sum.

        Returns
        -------
        float, the sum over demos, or (M,) per demonstration with ``per_demo``.
        """
        self._check_fitted()
        demos = _data.check_demos(demos, n_dims=self.n_dims)
        Z, lengths = _pad(demos, self.max_duration_)
        with x64():
            args = (_jnp_params(self.params_), jnp.asarray(Z), jnp.asarray(lengths))
            ll = np.asarray(ops.loglik(*args, d_max=self.max_duration_, backend=self._backend()))
        return ll.astype(np.float64) if per_demo else float(np.sum(ll))

    def _dims(self, dims: ArrayLike, name: str = "dims") -> np.ndarray:
        return _as_dims(dims, self.n_dims, name)

    def _inputs(self, x: ArrayLike, dims: np.ndarray) -> np.ndarray:
        return _data.check_inputs(x, dims, self.n_dims)

    def _marginal(self, dims: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self.params_
        return p.means[:, dims], p.covs[:, dims][:, :, dims]

    def _filter_args(self, x: ArrayLike, dims: np.ndarray) -> tuple[list, int]:
        """Arguments of the filtering kernels (chain, durations, marginal on dims, padded x)."""
        x = self._inputs(x, dims)
        X = np.zeros((_data.filter_len(x.shape[0], self.max_duration_), dims.size))
        X[: x.shape[0]] = x
        p = self.params_
        chain = (p.init, p.trans, p.dur_mean, p.dur_var, *self._marginal(dims), X)
        # numpy float64 straight into the jitted kernels: their C++ dispatch transfers them
        # faster than one jnp.asarray per array
        return [np.asarray(v, dtype=np.float64) for v in chain], x.shape[0]

    def forward(self, x: ArrayLike, dims: ArrayLike) -> np.ndarray:
        """Filtered state probabilities ``h_t(i) = P(s_t = i | x_1..x_t)`` from the columns
        ``dims`` only (method.md §4: running segments weighed by the duration survival
        ``S_i(d)``, not the segment-end forward variable of eq. 18).

        Parameters
        ----------
        x : (T, D) full rows (columns ``dims`` are used) or (T, len(dims)) already restricted
            to ``dims`` (in that order).
        dims : column indices of the model's data the emissions are marginalised to.

        Returns
        -------
        (T, K) rows summing to one.
        """
        self._check_fitted()
        dims = self._dims(dims)
        if self._backend() == "ffi":
            # the control tick's own path (HSMMFilter: the same densities, the compiled
            # ForwardStep) over the whole sequence in one call: no JAX dispatch at all
            tables, emission = self._sequence_filter(dims)
            x = self._inputs(x, dims)
            rec = ForwardRecursion(tables, "ffi")  # its own state: thread-safe
            h, row = rec.run(whitened_log_densities(x, emission))
            bad = row < len(x)
        else:
            with x64():
                args, T = self._filter_args(x, dims)
                h = filt.forward_h(*args, d_max=self.max_duration_, backend=self._backend())
                h = np.array(np.asarray(h)[:T], dtype=np.float64)  # no eager JAX op
            lost = ~np.isfinite(h).all(axis=1)
            bad = bool(lost.any())
            row = int(np.flatnonzero(lost)[0]) if bad else 0
        if bad:
            raise ValueError(
                f"x: no state of the model can explain row {row} and the rows before it (the "
                "forward variable has no mass left); the input is far from every "
                "demonstration or longer than the model allows"
            )
        return h

    def _sequence_filter(self, dims: np.ndarray) -> tuple[HSMMTables, Any]:
        """The duration tables and the emission factors on ``dims`` of an :class:`HSMMFilter`,
        kept for :meth:`forward` (making them costs more than filtering a sequence); made anew
        when the parameters changed, in place or not (compared by value: microseconds)."""
        cache = self.__dict__.setdefault("_filters", {})
        key = tuple(int(d) for d in dims)
        hit = cache.get(key)
        p = self.params_
        if hit is not None and all(np.array_equal(a, b) for a, b in zip(hit[0], p, strict=True)):
            return hit[1]
        flt = HSMMFilter(self, dims)
        value = (flt.recursion._tables, flt.emission)
        cache[key] = (tuple(np.array(a, copy=True) for a in p), value)
        return value

    def end_state_probabilities(self, x: ArrayLike, dims: ArrayLike) -> np.ndarray:
        """(K,) probability that the demonstration ``x`` ENDS in state i (its last segment ends
        at its last sample, method.md §3), from the columns ``dims``: the normalised
        segment-end forward variable at T. Unlike ``forward(x, dims)[-1]`` (the filtered state
        of a sequence that may go on), this is the smoothed state at the end.

        Parameters
        ----------
        x : (T, D) full rows or (T, len(dims)) restricted to ``dims``.
        dims : column indices the emissions are marginalised to.

        Returns
        -------
        (K,) probabilities summing to one.
        """
        self._check_fitted()
        dims = self._dims(dims)
        with x64():
            args, T = self._filter_args(x, dims)
            a = filt.end_state_prob(*args, T, d_max=self.max_duration_, backend=self._backend())
            a = np.array(a, dtype=np.float64)
        if not np.all(np.isfinite(a)):
            raise ValueError(
                "x: no state of the model can explain the sequence up to its end (no mass left)"
            )
        return a

    def decode(self, x: ArrayLike, dims: ArrayLike | None = None) -> Segmentation:
        """Most likely segmentation (Viterbi): the state AND duration of every segment.

        Log space, numpy, O(T K (d_max + K)); the last segment ends exactly at the last
        sample (method.md §3). Recursion in :mod:`hsmmgmr.models._viterbi`.

        Parameters
        ----------
        x : (T, D) full rows, or (T, len(dims)) restricted to ``dims``.
        dims : columns the emissions are marginalised to; None: all D.

        Returns
        -------
        :class:`hsmmgmr.models.Segmentation` (``states``, ``starts``, ``durations``, ``path``
        (T,), ``log_prob``).
        """
        self._check_fitted()
        dims = np.arange(self.n_dims) if dims is None else self._dims(dims)
        x = self._inputs(x, dims)
        p = self.params_
        with np.errstate(divide="ignore"):
            log_init, log_trans = np.log(p.init), np.log(p.trans)
            log_dur = np.log(self.duration_pmf())
        return viterbi_segments(
            log_gaussian(x, *self._marginal(dims)), log_init, log_trans, log_dur
        )

    def tables(self) -> HSMMTables:
        """Chain and duration tables (numpy float64): ``init`` (K,), ``trans`` (K, K), and the
        duration ``pmf``, ``hazard`` (d_max, K) and ``cont`` (d_max - 1, K) of
        :class:`.params.HSMMTables`, as the kernels and the online filter use them."""
        self._check_fitted()
        with x64():
            t = ops.make_tables(_jnp_params(self.params_), self.max_duration_)
            return HSMMTables(*(np.array(a, dtype=np.float64) for a in t))

    def duration_pmf(self) -> np.ndarray:
        """Duration pmf.

        Returns
        -------
        (d_max, K) ``p_i(d)``, row d-1.
        """
        self._check_fitted()
        p = self.params_
        d = np.arange(1, self.max_duration_ + 1)[:, None]
        lg = -0.5 * (d - p.dur_mean) ** 2 / p.dur_var
        lg -= lg.max(0)
        e = np.exp(lg)
        return e / e.sum(0)

    # --- sampling -------------------------------------------------------------------------
    def sample(
        self,
        n: int = 1,
        rng: int | np.random.Generator | None = None,
        n_segments: int | None = None,
        length: int | None = None,
    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Draw ``n`` sequences of ``n_segments`` (default K) segments, the last one ending the
        sequence, or of ``length`` samples (:func:`._sampling.sample_sequences`).

        Returns
        -------
        data : list of (T, D) arrays; states : list of (T,) int state paths.
        """
        self._check_fitted()
        nseg = self.n_states if n_segments is None else int(n_segments)
        return sample_sequences(
            self.params_, self.duration_pmf(), int(n), np.random.default_rng(rng), nseg, length
        )

    # --- persistence ----------------------------------------------------------------------
    def save(self, path: str | PathLike) -> None:
        """Save to one ``.npz`` (format ``hsmmgmr.models.HSMM``, version 1, :mod:`._hsmm_io`).

        Parameters
        ----------
        path : the file; it holds the parameters, d_max and the settings.
        """
        self._check_fitted()
        settings = {k: getattr(self, k) for k in _SAVED}
        _hsmm_io.write(path, self.params_, self.max_duration_, settings)

    @classmethod
    def load(cls, path: str | PathLike) -> HSMM:
        """Load a model saved by :meth:`save`; ValueError if the file is not one or too new.

        Parameters
        ----------
        path : an ``.npz`` written by :meth:`save`; a setting missing from an older file takes
            its default (``backend="auto"``).

        Returns
        -------
        HSMM, fitted.
        """
        params, d_max, kw = _hsmm_io.read(path)
        try:
            return cls.from_params(params, d_max, **kw)
        except ValueError as exc:
            raise ValueError(f"{path}: invalid saved HSMM: {exc}") from None
