"""Online reproduction with a fitted HSMM, one control tick at a time (docs/method.md §4).

* :class:`HSMMFilter` -- the filtered state probabilities ``h_t(i) = P(s_t = i | x_1..x_t)``
  on a subset of the columns (the robot's measured positions), one :meth:`~HSMMFilter.step`
  per sample;
* :class:`OnlineRegressor` -- a filter step and Gaussian mixture regression (eqs. 20-21);
* :class:`OnlineRegressorGroup` -- several regressors on the same input (the method's motion
  and stiffness models) advanced in one stacked step.

The forward recursion of a tick is not written here: it is the batch pass's own step, run
one tick at a time (:class:`ForwardRecursion`): the compiled ``ForwardStep`` of
``csrc/hsmm_kernel.cc`` (the one the batch FFI kernel loops over) when the extension loads, else
the pure-JAX :func:`._hsmm_ops.forward_blocked` with blocks of one step (slower: a JAX call per
tick). On the compiled backend a regressor's whole tick (the emission densities, the step and
the regression) is one call of the kernel's ``online_regress``; the numpy densities and
regression are the reference it is tested against (1e-12) and the JAX backend's path. Online
and batch :meth:`hsmmgmr.models.HSMM.forward` agree to rounding (~1e-14, tested). The objects are
built from a fitted model by :meth:`HSMM.filter <hsmmgmr.models.HSMM.filter>` and
:meth:`HSMM.online_regressor <hsmmgmr.models.HSMM.online_regressor>`; this module only reads
the model's public ``params_``, ``n_dims``, ``backend`` and :meth:`~hsmmgmr.models.HSMM.tables`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np
from numpy.typing import ArrayLike

from hsmmgmr.models import _ffi
from hsmmgmr.models import _hsmm_filter as filt
from hsmmgmr.models import _hsmm_ops as ops
from hsmmgmr.models._gaussian import stack_whitened, whiten, whitened_log_density
from hsmmgmr.models._jax import x64
from hsmmgmr.models.gmr import ConditionalFactors, conditional_factors, contracting_factors
from hsmmgmr.models.params import HSMMTables

if TYPE_CHECKING:  # only for annotations: hsmm.py imports this module
    from hsmmgmr.models.hsmm import HSMM

__all__ = [
    "FilterLostError",
    "ForwardRecursion",
    "HSMMFilter",
    "OnlineRegressor",
    "OnlineRegressorGroup",
]


def _finite_input(x: np.ndarray) -> np.ndarray:
    """``x`` if every value is finite, else a ValueError naming the first bad column (a sum is
    the cheapest check at a few values: NaN and inf propagate into it)."""
    if math.isfinite(np.add.reduce(x)):
        return x
    j = int(np.flatnonzero(~np.isfinite(x))[0])
    raise ValueError(
        f"x_t: input column {j} is {x[j]} (not finite); pass the measured positions as finite "
        "numbers"
    )


class FilterLostError(ValueError):
    """The online filter has no mass left: no state of the model can explain the inputs seen
    since the last ``reset()`` (far from every demonstration, or longer than the model
    allows). A ``ValueError``; callers that recover (reset and go on) catch this one only."""


class ForwardRecursion:
    """The forward recursion of docs/method.md §4 advanced one sample at a time.

    The state is O(K d_max) (the normalised segment buffer and the start weights). ``backend``
    ``"ffi"`` runs ``ForwardStep`` of the compiled kernel (the function its batch pass loops
    over), ``"jax"`` runs :func:`._hsmm_filter.forward_tick` (the batch JAX pass with blocks of
    one step); ``"auto"`` picks the compiled one when it loads.

    Parameters
    ----------
    tables : :class:`.params.HSMMTables` of the model (numpy float64).
    backend : ``"auto"``, ``"ffi"`` or ``"jax"``.

    Attributes
    ----------
    backend : the resolved backend.
    """

    def __init__(self, tables: HSMMTables, backend: str = "auto") -> None:
        self.backend = ops.resolve_backend(backend)
        self._tables = HSMMTables(*(np.ascontiguousarray(a, dtype=np.float64) for a in tables))
        self._build()
        self.reset()

    def _build(self) -> None:
        tables = self._tables
        Dm, K = tables.pmf.shape
        self._K = K
        if self.backend == "ffi":
            self._kernel = _ffi.kernel()
            self._state = self._kernel.online_new(
                K, Dm, tables.init, tables.trans, tables.hazard, tables.cont
            )
        else:
            with x64():
                self._tab = HSMMTables(*(jnp.asarray(a, dtype=jnp.float64) for a in tables))

    # pickling (a policy sent to a worker process) keeps the position in the sequence: the
    # compiled state is saved as bytes, the JAX carry as numpy arrays
    def __getstate__(self) -> dict:
        if self.backend == "ffi":
            saved = self._kernel.online_save(self._state)
        else:
            saved = tuple(np.asarray(c) for c in self._carry)
        return {"backend": self.backend, "tables": self._tables, "saved": saved}

    def __setstate__(self, d: dict) -> None:
        self.backend = d["backend"]
        if self.backend == "ffi" and not _ffi.available():
            raise RuntimeError(
                "this online filter was pickled with the compiled HSMM kernel, which is not "
                f"available here: {_ffi.reason()}"
            )
        self._tables = d["tables"]
        self._build()
        if self.backend == "ffi":
            self._kernel.online_load(self._state, d["saved"])
        else:
            with x64():
                self._carry = tuple(jnp.asarray(c) for c in d["saved"])

    def reset(self) -> None:
        """Start a new sequence."""
        if self.backend == "ffi":
            self._kernel.online_reset(self._state)
        else:
            with x64():
                self._carry = filt.forward_carry(self._tab, 1)

    def step(self, log_emissions: np.ndarray) -> tuple[np.ndarray, float]:
        """Advance one sample.

        Parameters
        ----------
        log_emissions : (K,) float64 ``log b_t(i)`` [nats].

        Returns
        -------
        h : (K,) filtered state probabilities, summing to one (all 0 when no state can
            explain the sequence any more).
        ell : ``log p(x_t | x_1..x_t-1)`` [nats]; ``-inf`` when ``h`` is all 0.
        """
        if self.backend == "ffi":
            h = np.empty(self._K)
            return h, self._kernel.online_step(self._state, log_emissions, h)
        with x64():
            occ, ell, self._carry = filt.forward_tick(self._tab, log_emissions, self._carry)
        occ = np.asarray(occ, dtype=np.float64)
        so = float(occ.sum())
        if not so > 0.0:
            return np.zeros(self._K), -math.inf
        return occ / so, float(ell)

    def predict(self, n_steps: int, trans: np.ndarray | None = None) -> np.ndarray:
        """The predicted occupancy ``P(s_{t+tau} = i | z_1..z_t)``, tau = 1..``n_steps``
        (docs/method.md §4): the recursion continued with every log-emission 0 (no observation
        ahead) on a copy of the state; the recursion itself is not advanced. ``trans``: a
        (K, K) C-contiguous float64 transition matrix for the steps ahead instead of the
        model's.

        Returns
        -------
        (n_steps, K) rows summing to one (all 0 where no state can go on any more).
        """
        out = np.empty((n_steps, self._K))
        if n_steps == 0:
            return out
        if self.backend == "ffi":
            self._kernel.online_predict(self._state, out, trans)
            return out
        tab = self._tab
        if trans is not None:
            with x64():
                tab = tab._replace(trans=jnp.asarray(trans, dtype=jnp.float64))
        with x64():
            occ = filt.forward_predict(tab, self._carry, n_steps)
        out[:] = np.asarray(occ, dtype=np.float64)
        return out

    def run(self, log_emissions: np.ndarray) -> tuple[np.ndarray, int]:
        """Advance over a whole sequence: :meth:`step` for every row, in one call.

        Parameters
        ----------
        log_emissions : (T, K) float64 ``log b_t(i)`` [nats].

        Returns
        -------
        h : (T, K) filtered state probabilities of the rows ``< n``; the rest is undefined.
        n : the number of rows before the first one that no state can explain (T if none).
        """
        lb = np.ascontiguousarray(log_emissions, dtype=np.float64)
        if lb.ndim != 2 or lb.shape[1] != self._K:
            raise ValueError(f"log_emissions: expected (T, {self._K}) values, got {lb.shape}")
        h = np.empty_like(lb)
        if self.backend == "ffi":
            return h, self._kernel.online_run(self._state, lb, h)
        for t, row in enumerate(lb):
            h[t], ell = self.step(row)
            if ell == -math.inf:
                return h, t
        return h, len(lb)

    def regression(self, filter: HSMMFilter, offsets: np.ndarray, gain: np.ndarray):
        """The compiled tick's copy of a regressor's tables (emission factors of ``filter``,
        ``b`` (K, Dout), ``G`` (K, Dout Din)) for :meth:`regress`; None on the JAX backend."""
        if self.backend != "ffi":
            return None
        e = filter.emission
        return self._kernel.regression_new(
            filter.n_dims,
            [int(d) for d in filter.dims],
            *(np.ascontiguousarray(a, dtype=np.float64) for a in (e.centre, e.W, e.W_mu)),
            np.ascontiguousarray(e.const, dtype=np.float64),
            np.ascontiguousarray(offsets, dtype=np.float64),
            np.ascontiguousarray(gain, dtype=np.float64),
        )

    def regress(self, regression, x: np.ndarray, h: np.ndarray, y: np.ndarray) -> float | None:
        """One whole regressor tick in the kernel: densities of ``x`` ((Din,) or a full (D,)
        row, C-contiguous float64), :meth:`step`, eq. 20 into ``y`` (Dout,); writes ``h``
        (K,). Returns ``ell`` as :meth:`step` (-inf: ``y`` untouched), or None when ``x``
        has another size or a non-finite value (nothing advanced)."""
        return self._kernel.online_regress(self._state, regression, x, h, y)


class HSMMFilter:
    """Online filtered state probabilities ``h_t = P(s_t | x_1..x_t)`` on ``dims``.

    Emission densities use precomputed inverse Cholesky factors of the marginal covariances on
    ``dims``, stacked so that one matrix-vector product evaluates all K Mahalanobis vectors
    (:func:`._gaussian.whiten`); the recursion is a :class:`ForwardRecursion` (O(K d_max)
    state) on the model's backend.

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
    recursion : the :class:`ForwardRecursion`; ``recursion.backend`` says which one runs.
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
        # state-major (K, d_max) views of the duration tables, for readers of the attributes
        self.hazard = np.ascontiguousarray(tab.hazard.T)
        self.cont = np.ascontiguousarray(tab.cont.T)
        mu = p.means[:, self.dims]
        cov = p.covs[:, self.dims][:, :, self.dims]
        self.n_states, self.n_inputs = mu.shape
        self.emission = whiten(mu, cov)
        self.recursion = ForwardRecursion(tab, model.backend)
        self.reset()

    def reset(self) -> None:
        """Start a new sequence."""
        self.recursion.reset()
        self.t = 0
        self.log_norm_ = 0.0

    def inputs(self, x: ArrayLike) -> np.ndarray:
        """The (Din,) input vector of one sample given restricted ((Din,)) or as a full row
        ((D,), the columns ``dims`` are taken); ValueError naming both sizes otherwise."""
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        if x.size == self.n_dims and x.size != self.dims.size:
            x = x[self.dims]
        elif x.size != self.dims.size:
            raise ValueError(
                f"x_t: has {x.size} values; expected {self.dims.size} "
                f"(dims={self.dims.tolist()}) or {self.n_dims} (full row)"
            )
        return _finite_input(x)

    def predict(self, n_steps: int, final_state: int | None = None) -> np.ndarray:
        """Predicted occupancy ``h_{t+tau|t}(i) = P(s_{t+tau} = i | x_1..x_t)``, tau = 1..n_steps.

        The filter's own recursion continued from its current duration state with no
        observation ahead (every emission density of steps t+1..t+tau replaced by 1,
        docs/method.md §4); the filter is not advanced. Before the first :meth:`step` the
        prediction starts from the initial probabilities (tau = 1 is the first sample).

        Parameters
        ----------
        n_steps : number of steps ahead (>= 0), in samples of the model.
        final_state : optional state whose segments ending after t do not transition on (the
            state the demonstrations end in: its row of the transition matrix was learned from
            no data). A row is then the occupancy of the sequences that have not ended, all 0
            once every one has. (A segment of it that ends at t itself has already passed its
            mass on: that is the filter's state.)

        Returns
        -------
        (n_steps, K) rows summing to one.

        Raises
        ------
        ValueError
            ``n_steps`` not a non-negative integer.
        """
        if isinstance(n_steps, bool) or not isinstance(n_steps, int | np.integer) or n_steps < 0:
            raise ValueError(f"n_steps must be a non-negative integer, got {n_steps!r}")
        if final_state is None:
            return self.recursion.predict(int(n_steps))
        if (
            isinstance(final_state, bool)
            or not isinstance(final_state, int | np.integer)
            or not 0 <= final_state < self.n_states
        ):
            raise ValueError(
                f"final_state must be a state index in 0..{self.n_states - 1}, got "
                f"{final_state!r}"
            )
        trans = self.trans.copy()
        trans[final_state] = 0.0
        return self.recursion.predict(int(n_steps), trans)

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
        return self.advance(self.log_emissions(self.inputs(x)))

    def advance(self, log_emissions: np.ndarray) -> np.ndarray:
        """Advance one sample whose (K,) log-emission densities are given [nats] (what
        :meth:`step` does after :meth:`log_emissions`; a group of filters on the same input
        evaluates all their densities in one product). Returns ``h_t`` (K,); raises
        :class:`FilterLostError` as :meth:`step`."""
        lb = np.ascontiguousarray(log_emissions, dtype=np.float64)
        if lb.shape != (self.n_states,):
            raise ValueError(
                f"log_emissions: expected ({self.n_states},) values, got shape {lb.shape}"
            )
        h, ell = self.recursion.step(lb)
        return self._account(h, ell)

    def _account(self, h: np.ndarray, ell: float) -> np.ndarray:
        """Book one recursion step (``t``, ``log_norm_``); ``h`` or FilterLostError."""
        self.t += 1
        self.log_norm_ += ell
        # h_t(i) = P(s_t = i | x_1..x_t): the running segments weighed by the duration
        # survival, not the segment-end alpha (method.md §4)
        if ell > -math.inf:
            return h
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
        self._tick = self.filter.recursion.regression(self.filter, self.offsets, self._G)
        self.h_: np.ndarray | None = None

    # the compiled tick's tables are a PyCapsule: rebuilt, not pickled
    def __getstate__(self) -> dict:
        return {**self.__dict__, "_tick": None}

    def __setstate__(self, d: dict) -> None:
        self.__dict__.update(d)
        self._tick = self.filter.recursion.regression(self.filter, self.offsets, self._G)

    @property
    def compiled(self) -> bool:
        """Whether :meth:`step` runs as one call of the compiled kernel."""
        return self._tick is not None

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
        if self._tick is not None and not return_cov:
            xa = np.ascontiguousarray(x, dtype=np.float64)
            h = np.empty(self.filter.n_states)
            y = np.empty(self._shape[0])
            ell = self.filter.recursion.regress(self._tick, xa, h, y)
            if ell is not None:
                self.h_ = self.filter._account(h, ell)
                return y
            # another size or a non-finite value: inputs() names it (and raises)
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
    model 2 -> ``k*``; in the button study K = 15 and 20). On the compiled backend each
    member's tick is one kernel call (:attr:`OnlineRegressor.compiled`), so the group steps
    them in turn. Otherwise (JAX backend) the emission densities of all members are one
    stacked numpy product (their factors concatenated, re-centred on one common centre);
    each member's forward recursion then advances on its own rows
    (:meth:`HSMMFilter.advance`); the regressions are one batched product when the members
    share K and the output size, else one pair of small products per member. The numbers
    are those of the individual regressors (to rounding).

    Parameters
    ----------
    regressors : iterable of :class:`OnlineRegressor` (at least one), sharing the input dims.

    Attributes
    ----------
    regressors : the members.
    compiled : whether every member's tick is one compiled call (then nothing is stacked).
    stacked : whether the members' densities run stacked (more than one member, not
        compiled).
    h_ : (n, K) weights of the last step (a list of (K_i,) arrays when the members' K differ).

    ``step(x_t)`` returns a list of ``y*_t`` (one per member). When a member's filter has no
    mass left, :class:`FilterLostError` is raised (call ``reset()``).
    """

    def __init__(self, regressors: Iterable[OnlineRegressor]) -> None:
        regs = list(regressors)
        if not regs:
            raise ValueError("OnlineRegressorGroup needs at least one OnlineRegressor")
        fs = [r.filter for r in regs]
        f0 = fs[0]
        for k, f in enumerate(fs[1:], start=1):
            if not np.array_equal(f.dims, f0.dims):
                raise ValueError(
                    f"regressors[{k}] reads dims {f.dims.tolist()}, regressors[0] "
                    f"{f0.dims.tolist()}: the members of a group share their input dims"
                )
        self.regressors = regs
        self.compiled = all(r.compiled for r in regs)
        self._same_k = len({f.n_states for f in fs}) == 1  # h_: one (n, K) array or a list
        self.stacked = len(regs) > 1 and not self.compiled
        self.h_: np.ndarray | list[np.ndarray] | None = None
        if not self.stacked:
            return
        self._Din = f0.n_inputs
        self._filters = fs
        Ks = [f.n_states for f in fs]
        self._split = np.cumsum(Ks)[:-1]
        self._emission = stack_whitened([f.emission for f in fs])  # const (sum K_i,)
        gains = [r.factors.gain for r in regs]  # (K_i, Dout_i, Din)
        self._batched = len({g.shape for g in gains}) == 1
        if self._batched:
            n, (K, Dout, Din) = len(regs), gains[0].shape
            self._b = np.stack([r.offsets for r in regs])  # (n, K, Dout)
            self._G = np.stack([np.ascontiguousarray(g.reshape(K, Dout * Din)) for g in gains])
            self._shape = (n, Dout, Din)
        self.reset()

    def reset(self) -> None:
        """Start a new sequence for every member."""
        for r in self.regressors:
            r.reset()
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
            x = np.ascontiguousarray(x, dtype=np.float64)  # once for all members
            out = [r.step(x) for r in self.regressors]
            hs = [r.h_ for r in self.regressors]
            self.h_ = np.stack(hs) if self._same_k else hs
            return out
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        x = self._filters[0].inputs(x) if x.size != self._Din else _finite_input(x)
        lbs = np.split(whitened_log_density(x, self._emission), self._split)
        hs = [
            f.advance(lb) for f, lb in zip(self._filters, lbs, strict=True)
        ]  # one recursion step per member
        for r, h in zip(self.regressors, hs, strict=True):
            r.h_ = h
        if self._batched:
            h = np.stack(hs)
            self.h_ = h
            hb = np.matmul(h[:, None, :], self._b)[:, 0]
            hg = np.matmul(h[:, None, :], self._G)[:, 0].reshape(self._shape)
            return list(hb + np.matmul(hg, x))
        # (n, K) when the members share K, else a list of (K_i,) arrays
        self.h_ = np.stack(hs) if len({h.shape for h in hs}) == 1 else hs
        return [
            h @ r.offsets + (h @ r._G).reshape(r._shape) @ x
            for h, r in zip(hs, self.regressors, strict=True)
        ]
