"""A variable-impedance skill: the two HSMMs of the method, trained from demonstrations.

Model 1 is an HSMM on ``z1 = [q, dq]`` (reproduces the joint velocity command from the measured
joint angles), model 2 an HSMM on ``z2 = [q, k]`` (reproduces the joint stiffness from the same
angles); docs/method.md sections 1 and 4, paper eq. (11).

Durations of an HSMM are counted in samples, so every demonstration is first resampled onto a
uniform grid of step ``dt`` (by default the median sampling step of the demonstrations) by
linear interpolation; the reproduction filter then has to be stepped once per ``dt`` (the
policies in :mod:`hsmmgmr.policies` do that).

Both models and the metadata needed to reproduce (``dt``, the demonstrated stiffness range,
start pose, duration) are saved in one ``.npz`` file (:meth:`Skill.save`, :meth:`Skill.load`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from hsmmgmr._skill_fit import fit_inputs, var_floor_for
from hsmmgmr._skill_io import FORMAT, VERSION, read_skill, write_skill
from hsmmgmr.data import check_stiffness
from hsmmgmr.demo_stiffness import stiffness_from_emg
from hsmmgmr.exceptions import NotFittedError
from hsmmgmr.models import HSMM
from hsmmgmr.models.tracking import default_evidence_weight
from hsmmgmr.preprocess import motion_window, phase_variance, resample_uniform, training_data
from hsmmgmr.robots.equilibrium import equilibrium_reference

__all__ = [
    "Skill",
    "resample_uniform",
    "equilibrium_reference",
    "phase_variance",
    "motion_window",
    "stiffness_from_emg",
    "DEFAULT_N_ITER",
    "SKILL_FORMAT",
    "SKILL_VERSION",
    "REPRODUCTIONS",
]

#: EM iteration limit of both HSMMs, for the CLI and the studies alike. The study's models
#: converge (relative change <= 1e-6) in 43-49 iterations on the button task (docs/quickstart.md),
#: so the limit only matters where EM has not converged, which ConvergenceWarning reports.
DEFAULT_N_ITER = 100

#: The reproductions a skill's policies run (:class:`Skill`'s ``reproduction``).
REPRODUCTIONS = ("gmr", "lqt")

SKILL_FORMAT = FORMAT
SKILL_VERSION = VERSION


class Skill:
    """Two HSMMs (motion ``[q, dq]`` and stiffness ``[q, k]``) learned from demonstrations.

    Parameters
    ----------
    n_states_motion : K of model 1 (paper: 15 for the button, 12 for the box), or ``"auto"``:
        chosen among ``state_candidates`` by :meth:`HSMM.select` with ``selection``.
    n_states_stiffness : K of model 2 (paper: 20 for the button, 15 for the box), or ``"auto"``.
    state_candidates : the K tried for an ``"auto"`` model.
    selection : ``"bic"`` or ``"heldout"`` (leave-one-demo-out GMR error of ``dq`` resp. ``k``
        from ``q``), see :meth:`HSMM.select`; the scores are kept in ``selection_``.
    max_duration : d_max in samples for both models; None -> ``ceil(2.5 T_max / K)`` per model.
    n_iter : maximum EM iterations per model.
    tol : EM convergence tolerance, passed to :meth:`HSMM.fit` (None: the model's default).
    verbose : show each HSMM's EM progress (a tqdm bar on a terminal, see
        :class:`hsmmgmr.models.HSMM`).
    dt : resampling step [s]; None -> median sampling step of the demonstrations.
    seed : seed of the HSMM initialisation.
    reg_covar : relative covariance regularisation of both HSMMs (``reg_covar * var(column)``
        added to every covariance, see :class:`hsmmgmr.models.HSMM`). Why 1e-2 and not the
        model's 1e-6: within one state the demonstrated joint angles lie close to a curve in
        7-D, so ``Sigma_qq`` is nearly singular and the GMR gain ``Sigma_yq Sigma_qq^-1``
        becomes huge across that curve; a measured angle slightly off the demonstrations then
        commands large velocities and the integrated reference drifts away (measured on the
        button demos: end-pose errors of 1-2 rad at 1e-6, a few 0.01 rad at 1e-2). 1e-2 is a
        noise floor of 10 % of each column's standard deviation.
    var_floor : variance floor of the HSMMs' covariances (:class:`hsmmgmr.models.HSMM`).
        ``"auto"`` (default): :func:`phase_variance` of each model's training data, i.e. the
        across-demonstration variance of each column at the same normalised time. Why: while
        pressing, every demonstration is nearly static, so a contact state's covariance spans
        at most M-1 of the 7 joint directions and its spread (a few mrad) is 5-10x smaller
        than how far demonstrations differ at the same phase (0.016-0.049 rad); a new
        execution's contact posture then has a Mahalanobis distance of hundreds to every
        contact state (the filter puts no weight on them, stiffness stays low) and the GMR
        gains along the missing directions are huge (the reference runs away). Flooring
        each covariance at the phase variance makes a held-out demonstration as likely as a
        training one. None: no floor; or a scalar / (2J,) array for both models; or a dict
        ``{"motion": ..., "stiffness": ...}``.
    trim_rest : the rest at the start and end of each demonstration is cut where the speed of
        the learned reference is below this fraction of its peak (:func:`motion_window`);
        None: keep it. Why: in closed loop nothing moves the robot while the model believes
        it is in a rest state (|mu_dq| near 0), so the first state is left only when its
        duration runs out (d_max), ~0.5-0.7 s later than in every demonstration, and the rest
        of the skill is late by that much. Cutting the rest makes the first state one that
        moves. Each demonstration's kept window is in ``windows_`` (s, from its first sample);
        time-indexed baselines should use the same windows.
    contracting : the velocity regression of model 1 uses the nearest contracting gains
        (:func:`hsmmgmr.models.gmr.contracting_factors`): every state's linear field
        ``dq* = mu_dq + G (q - mu_q)`` converges instead of running away along directions the
        demonstrations never varied in. Measured on the box task: without it a reproduction
        pushed off the path (a hand held on the arm at the start of the push) accelerated to
        0.55 m from the demonstrations; with it the same trials stay within 3 cm. It needs
        states that are short compared with the motion's acceleration phases: a state that
        spans a whole acceleration needs a positive gain along the path, which the projection
        removes (tests/test_policies.py: 4 states for a whole reach miss the end by 0.17 rad,
        10 do not). False: the plain GMR gains of eq. (20). Used by ``reproduction="gmr"``.
    reproduction : how the policies turn the motion model into the commanded reference.
        ``"gmr"``: the paper's eq. (20), the GMR velocity ``dq*`` from the measured angles,
        integrated (with the anti-windup bound of :class:`hsmmgmr.policies.ImpedancePolicy`).
        ``"lqt"``: the motion model's predicted state sequence tracked by a receding-horizon
        LQT (:meth:`motion_tracker`, docs/method.md §4): the reference is planned, re-planned
        every ``dt_`` from where it is and the filter's belief from the measured angles, and
        is attracted to the demonstrated states' postures (each with the demonstrations'
        mean lead ``lead_mean_per_state_`` of the command over the measured angles), so a
        push or a hold cannot carry it away from the task.

    Attributes (after :meth:`fit` or :meth:`load`)
    ----------
    motion_model_, stiffness_model_ : fitted :class:`hsmmgmr.models.HSMM`.
    dt_ : float, the sampling step the models were trained on [s].
    n_joints_ : int.
    k_min_, k_max_ : (J,) demonstrated stiffness range per joint [Nm/rad] (policies clip to it).
    q_start_ : (J,) mean start pose of the demonstrations [rad].
    duration_ : float, mean demonstration duration [s]; durations_ : (M,).
    final_state_ : int, the motion model's state in which the demonstrations end.
    dq_max_ : (J,) largest demonstrated reference speed per joint [rad/s].
    q_lo_, q_hi_ : (J,) joint range of the demonstrations and their reference [rad].
    reference_ : ``"measured"`` or ``"equilibrium"``, what the velocity model learned.
    offset_max_ : (J,) largest ``|q_ref - q|`` of the demonstrations (0 for ``"measured"``): how
        far the command led the measured angles (the policies' anti-windup bound uses it).
    lead_per_state_ : (K_motion, J) largest ``|q_ref - q|`` in each state of the motion model.
    lead_range_per_state_ : (2, K_motion, J) smallest and largest signed ``q_ref - q`` in each
        state (each range contains 0; the anti-windup bound of the policies, weighted by the
        filtered state).
    lead_mean_per_state_ : (K_motion, J) mean signed ``q_ref - q`` over the samples of each
        state (0 for ``"measured"``): the tracking reproduction's position target is the
        state's mean angle plus this lead (the lead that makes the contact force).
    evidence_weight_ : float in (0, 1], the power of the emission densities in the tracking
        reproduction's filter: 1 / tau_int of the training angles' residuals inside their
        segments (:func:`hsmmgmr.models.tracking.default_evidence_weight`; docs/models.md).
    windows_ : (M, 2) kept time window of each demonstration [s from its first sample].
    var_floor_motion_, var_floor_stiffness_ : the floors used ((2J,) arrays or None).
    log_likelihood_motion_, log_likelihood_stiffness_ : final training log-likelihoods.
    """

    def __init__(
        self,
        n_states_motion: int | str = 15,
        n_states_stiffness: int | str = 20,
        max_duration: int | None = None,
        n_iter: int = DEFAULT_N_ITER,
        tol: float | None = None,
        dt: float | None = None,
        seed: int = 0,
        reg_covar: float = 1e-2,
        var_floor="auto",
        trim_rest: float | None = 0.05,
        contracting: bool = True,
        verbose: bool = False,
        state_candidates: Sequence[int] = (4, 6, 8, 10, 12, 15, 20),
        selection: str = "bic",
        reproduction: str = "gmr",
    ) -> None:
        if reproduction not in REPRODUCTIONS:
            raise ValueError(
                f"reproduction must be one of {REPRODUCTIONS}, got {reproduction!r}"
            )
        self.reproduction = reproduction
        for name, K in (
            ("n_states_motion", n_states_motion),
            ("n_states_stiffness", n_states_stiffness),
        ):
            if K != "auto" and (
                isinstance(K, bool) or not isinstance(K, int | np.integer) or K < 1
            ):
                raise ValueError(f"{name} must be a positive integer or 'auto', got {K!r}")
        if selection not in ("bic", "heldout"):
            raise ValueError(f"selection must be 'bic' or 'heldout', got {selection!r}")
        self.n_states_motion = n_states_motion
        self.n_states_stiffness = n_states_stiffness
        self.state_candidates = [int(k) for k in state_candidates]
        if not self.state_candidates or min(self.state_candidates) < 1:
            raise ValueError(
                f"state_candidates must be positive integers, got {state_candidates!r}"
            )
        self.selection = selection
        self.max_duration = max_duration
        self.n_iter = n_iter
        self.tol = tol
        self.dt = dt
        self.seed = seed
        self.reg_covar = reg_covar
        self.var_floor = var_floor
        if trim_rest is not None and not 0.0 <= float(trim_rest) < 1.0:
            raise ValueError(f"trim_rest must be None or in [0, 1), got {trim_rest!r}")
        self.trim_rest = trim_rest
        self.contracting = bool(contracting)
        self.verbose = bool(verbose)

    # ------------------------------------------------------------------ data preparation
    def prepare(
        self,
        times: Sequence[np.ndarray],
        qs: Sequence[np.ndarray],
        ks: Sequence[np.ndarray],
        q_refs: Sequence[np.ndarray] | None = None,
    ) -> tuple[float, list[np.ndarray], list[np.ndarray]]:
        """Resample demonstrations onto the uniform grid and build ``z1``, ``z2``.

        Parameters
        ----------
        times : M arrays (T_m,) [s]; qs : M arrays (T_m, J) [rad]; ks : M arrays (T_m, J)
            [Nm/rad], on the same timestamps as ``qs``.
        q_refs : optional M arrays (T_m, J): the reference the velocity is taken from (e.g.
            :func:`equilibrium_reference`); None -> ``qs``.

        Returns
        -------
        dt : grid step [s]; z1 : M arrays (N_m, 2J) ``[q, dq]``; z2 : M arrays (N_m, 2J)
        ``[q, k]``. ``dq`` is the central-difference derivative (``np.gradient``) of the
        resampled reference (``q_refs`` or ``qs``); the inputs ``q`` are always ``qs``.
        """
        return training_data(times, qs, ks, q_refs, self.dt)

    # ------------------------------------------------------------------ training
    def fit_arrays(
        self,
        times: Sequence[np.ndarray],
        qs: Sequence[np.ndarray],
        ks: Sequence[np.ndarray],
        progress: Callable[[str], None] | None = None,
        q_refs: Sequence[np.ndarray] | None = None,
    ) -> Skill:
        """Train both HSMMs from arrays (see :meth:`prepare` for shapes). Returns self."""
        self.calibration_ = None  # fit() sets the sEMG calibration the stiffness came from
        for m, k in enumerate(ks):  # fit() has named the files already
            if np.all(np.isfinite(np.asarray(k, dtype=np.float64))):  # NaN: prepare() says
                check_stiffness(k, f"demo {m}")
        dt, z1, z2 = self.prepare(times, qs, ks, q_refs)
        self.reference_ = "measured" if q_refs is None else "equilibrium"
        J0 = z1[0].shape[1] // 2
        windows = []
        for m in range(len(z1)):
            if self.trim_rest is None:
                a, b = 0, z1[m].shape[0]
            else:
                a, b = motion_window(np.linalg.norm(z1[m][:, J0:], axis=1), self.trim_rest)
            windows.append((a, b))
            z1[m], z2[m] = z1[m][a:b], z2[m][a:b]
        self.windows_ = np.array([(a * dt, (b - 1) * dt) for (a, b) in windows])
        if progress is not None and self.trim_rest is not None:
            w = self.windows_
            progress(
                f"rest below {self.trim_rest:g} x peak speed trimmed: motion starts "
                f"{w[:, 0].min():.2f}-{w[:, 0].max():.2f} s into the demos and lasts "
                f"{(w[:, 1] - w[:, 0]).min():.2f}-{(w[:, 1] - w[:, 0]).max():.2f} s"
            )
        if progress is not None:
            progress(
                "velocity model learns the "
                + (
                    "measured joint angles' velocity"
                    if q_refs is None
                    else "command reconstructed from q, dq, k and the contact force "
                    "(equilibrium_reference)"
                )
            )
        J = J0
        shortest = min(z.shape[0] for z in z1)
        for K, name in ((self.n_states_motion, "motion"), (self.n_states_stiffness, "stiffness")):
            K = max(self.state_candidates) if K == "auto" else K
            if shortest <= K:
                raise ValueError(
                    f"the shortest demonstration has {shortest} samples at dt={dt:g} s"
                    + (" after the rest was trimmed" if self.trim_rest is not None else "")
                    + f", not more than the {K} states of the {name} model: use fewer states "
                    "or longer demos"
                )
        kw = {"n_iter": self.n_iter}
        if self.tol is not None:
            kw["tol"] = self.tol
        models = []
        lls = []
        floors = {}
        self.selection_: dict[str, dict] = {}
        for K, z, name, key in (
            (self.n_states_motion, z1, "motion [q, dq]", "motion"),
            (self.n_states_stiffness, z2, "stiffness [q, k]", "stiffness"),
        ):
            floor = var_floor_for(self.var_floor, key, z)
            floors[key] = floor
            if progress is not None:
                progress(f"training the {name} HSMM: K={K}, {len(z)} demos, dt={dt:g} s")
                if floor is not None:
                    sd = np.sqrt(np.asarray(floor))
                    progress(
                        f"  variance floor (std) of q: {sd[:J].min():.3g}-{sd[:J].max():.3g} rad"
                    )
            settings = dict(
                max_duration=self.max_duration,
                seed=self.seed,
                reg_covar=self.reg_covar,
                var_floor=floor,
                verbose=self.verbose,
            )
            if K == "auto":
                m, table = HSMM.select(
                    z,
                    n_states=self.state_candidates,
                    criterion=self.selection,
                    in_dims=list(range(J)),
                    out_dims=list(range(J, 2 * J)),
                    **settings,
                    **kw,
                )
                self.selection_[key] = table
                if progress is not None:
                    scores = ", ".join(
                        f"K={k}: {v:.6g}"
                        for k, v in zip(table["n_states"], table["score"], strict=True)
                    )
                    progress(f"  {self.selection} by K ({scores}) -> K={m.n_states}")
            else:
                m = HSMM(n_states=K, **settings).fit(z, **kw)
            ll = float(m.log_likelihood_history_[-1])
            if progress is not None:
                state = "converged" if m.converged_ else "NOT converged (iteration limit)"
                progress(f"  {name}: {m.n_iter_} EM iterations, {state}, log-likelihood {ll:.6g}")
            models.append(m)
            lls.append(ll)
        self.motion_model_, self.stiffness_model_ = models
        self.var_floor_motion_ = floors["motion"]
        self.var_floor_stiffness_ = floors["stiffness"]
        self.log_likelihood_motion_, self.log_likelihood_stiffness_ = lls
        self.dt_ = float(dt)
        self.n_joints_ = int(J)
        self.dq_max_ = np.max(np.abs(np.vstack([z[:, J:] for z in z1])), axis=0)
        # Joint range of the demonstrations (measured angles and the learned reference).
        both = [np.asarray(q, float) for q in qs] + (
            [] if q_refs is None else [np.asarray(r, float) for r in q_refs]
        )
        self.q_lo_ = np.min([b.min(axis=0) for b in both], axis=0)
        self.q_hi_ = np.max([b.max(axis=0) for b in both], axis=0)
        self.offset_max_ = (
            np.zeros(J)
            if q_refs is None
            else np.max(
                [
                    np.max(np.abs(np.asarray(r, float) - np.asarray(q, float)), axis=0)
                    for q, r in zip(qs, q_refs, strict=True)
                ],
                axis=0,
            )
        )
        k_all = np.vstack([z[:, J:] for z in z2])
        self.k_min_ = k_all.min(axis=0)
        self.k_max_ = k_all.max(axis=0)
        self.q_start_ = np.mean([z[0, :J] for z in z1], axis=0)
        self.durations_ = np.array([(z.shape[0] - 1) * dt for z in z1])
        # The state the demonstrations end in (most frequent argmax of the motion model's
        # smoothed state at their last sample): the policies stop the skill when the
        # reproduction leaves it again. Not the filtered h_T: the start and end postures can
        # coincide, and a filter that lets the last segment run on may prefer the first state.
        q_dims = list(range(J))
        ends = [int(np.argmax(self.motion_model_.end_state_probabilities(z, q_dims))) for z in z1]
        # The range of the command's lead over the measured angles, signed per joint, in each
        # state of the motion model (the policies' anti-windup bound, phase by phase): min and
        # max of q_ref - q over the samples whose filtered state is i. Pressing / pushing
        # states lead by K^-1 J^T f; free-motion states hardly; a state that releases a push
        # brings the lead back to 0 but never reverses it.
        lead_lo = np.zeros((self.motion_model_.n_states, J))
        lead_hi = np.zeros((self.motion_model_.n_states, J))
        lead_sum = np.zeros((self.motion_model_.n_states, J))
        lead_n = np.zeros(self.motion_model_.n_states)
        if q_refs is not None:
            for m, (t, q, r) in enumerate(zip(times, qs, q_refs, strict=True)):
                _, q_u = resample_uniform(t, q, dt)
                _, r_u = resample_uniform(t, r, dt)
                a, b = windows[m]
                e = (r_u - q_u)[a:b]
                state = np.argmax(self.motion_model_.forward(z1[m], q_dims), axis=1)
                for i in np.unique(state):
                    ei = e[state == i]
                    lead_lo[i] = np.minimum(lead_lo[i], ei.min(axis=0))
                    lead_hi[i] = np.maximum(lead_hi[i], ei.max(axis=0))
                    lead_sum[i] += ei.sum(axis=0)
                    lead_n[i] += ei.shape[0]
        self.lead_range_per_state_ = np.stack([lead_lo, lead_hi])
        self.lead_mean_per_state_ = lead_sum / np.maximum(lead_n, 1.0)[:, None]
        # the tracker's evidence weight: the effective-sample-size rule on the positions the
        # filter reads (hsmmgmr.models.tracking.default_evidence_weight)
        self.evidence_weight_ = default_evidence_weight(self.motion_model_, z1, q_dims)
        self.final_state_ = int(np.bincount(ends).argmax())
        self.duration_ = float(self.durations_.mean())
        return self

    def fit(
        self,
        demos: Sequence,
        stiffness: Sequence[np.ndarray] | None = None,
        progress: Callable[[str], None] | None = None,
        reference: str = "auto",
        jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
        mass_matrix: Callable[[np.ndarray], np.ndarray] | None = None,
        damping: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        calibration=None,
        robot=None,
    ) -> Skill:
        """Train both HSMMs from :class:`hsmmgmr.data.Demonstration` objects.

        Parameters
        ----------
        demos : demonstrations with ``time`` (T,) and ``q`` (T, J).
        stiffness : optional M arrays (T_m, J) [Nm/rad] on each demo's timestamps (e.g. from
            :class:`hsmmgmr.emg.stiffness.StiffnessMapper`); None -> each demo's ``k`` column.
        progress : optional callable receiving progress lines.
        reference : what the velocity model learns to command.
            ``"measured"``: the velocity of the measured angles (the literal reading of the
            method); ``"equilibrium"``: the velocity of :func:`equilibrium_reference` computed
            from the demos' angles, stiffness and contact force (the teleoperation master's
            position; needed for contact tasks, see docs/experiments.md); ``"auto"``:
            equilibrium when every demo has force columns and the robot model is known (``robot``
            or ``jacobian`` given), else measured.
        jacobian, mass_matrix, damping : the robot model for ``"equilibrium"`` (see
            :func:`equilibrium_reference`); None -> ``robot``'s.
        calibration : the sEMG :class:`hsmmgmr.emg.calibration.Calibration` the stiffness was
            extracted with (from ``stiffness_from_emg(..., return_calibration=True)``); stored
            as ``calibration_`` and saved with the skill, so that the same rest/MVC
            normalisation can be applied to new recordings.
        robot : :class:`hsmmgmr.robots.model.RobotModel` of the arm the demonstrations were
            recorded on (``RobotModel.from_urdf``, or ``panda_model()`` for the built-in
            Panda): supplies ``jacobian`` and ``mass_matrix`` where they are not given.

        Returns
        -------
        self
        """
        ks, q_refs = fit_inputs(
            demos, stiffness, reference, jacobian, mass_matrix, damping, calibration, robot
        )
        self.fit_arrays([d.time for d in demos], [d.q for d in demos], ks, progress, q_refs=q_refs)
        self.calibration_ = calibration
        return self

    @property
    def lead_per_state_(self) -> np.ndarray:
        """(K_motion, J) largest ``|q_ref - q|`` in each state (from the signed range)."""
        return np.max(np.abs(self.lead_range_per_state_), axis=0)

    # ------------------------------------------------------------------ helpers
    def check_fitted(self) -> None:
        """Raise :class:`hsmmgmr.exceptions.NotFittedError` unless fitted or loaded."""
        if not hasattr(self, "motion_model_"):
            raise NotFittedError("this Skill is not fitted: call fit() or Skill.load() first")

    @property
    def q_dims(self) -> list[int]:
        """Column indices of ``q`` in ``z1`` and ``z2``."""
        self.check_fitted()
        return list(range(self.n_joints_))

    @property
    def out_dims(self) -> list[int]:
        """Column indices of ``dq`` in ``z1`` (and of ``k`` in ``z2``)."""
        self.check_fitted()
        return list(range(self.n_joints_, 2 * self.n_joints_))

    def regress_stiffness(self, q: np.ndarray) -> np.ndarray:
        """Batch GMR of model 2 along a measured joint trajectory on the ``dt_`` grid.

        Parameters
        ----------
        q : (T, J) joint angles sampled every ``dt_`` seconds [rad].

        Returns
        -------
        k : (T, J) stiffness [Nm/rad] (not clipped).
        """
        self.check_fitted()
        q = self._angles(q, "regress_stiffness")
        x = np.hstack([q, np.zeros_like(q)])
        return self.stiffness_model_.regress(x, self.q_dims, self.out_dims)

    def _angles(self, q, method: str) -> np.ndarray:
        """``q`` as a (T, J) float array, or a ValueError naming the method and the shape (the
        model's own message would count the columns of ``[q, dq]``, twice J)."""
        q = np.asarray(q, dtype=np.float64)
        J = self.n_joints_
        if q.ndim != 2 or q.shape[1] != J:
            raise ValueError(
                f"{method}: q must be a (T, {J}) array of joint angles (one column per joint of "
                f"the skill), got shape {q.shape}"
            )
        return q

    def start_distance(self, q0: np.ndarray) -> float:
        """Mahalanobis distance of a start pose to the nearest state of the motion model.

        Measured in the model's own units: ``min_k sqrt((q0 - mu_k)^T Sigma_k,qq^-1 (q0 - mu_k))``
        over the states' joint-angle marginals. Compare with :meth:`start_distance_limit`.
        """
        self.check_fitted()
        q0 = np.asarray(q0, dtype=np.float64)
        J = self.n_joints_
        if q0.shape != (J,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be {J} finite joint angles, got {q0!r}")
        p = self.motion_model_.params_
        mu = np.asarray(p.means)[:, :J]
        S = np.asarray(p.covs)[:, :J, :J]
        d = q0[None, :] - mu
        m2 = np.einsum("ki,ki->k", d, np.linalg.solve(S, d[..., None])[..., 0])
        return float(np.sqrt(np.min(m2)))

    def start_distance_limit(self, p: float = 0.999) -> float:
        """Distance within which a sample of a state's Gaussian falls with probability ``p``
        (``sqrt(chi2.ppf(p, J))``): a start farther than this from every state was never
        demonstrated."""
        self.check_fitted()
        return float(np.sqrt(chi2.ppf(p, self.n_joints_)))

    def regress_velocity(self, q: np.ndarray) -> np.ndarray:
        """Batch GMR of model 1: (T, J) angles on the ``dt_`` grid -> (T, J) velocities."""
        self.check_fitted()
        q = self._angles(q, "regress_velocity")
        x = np.hstack([q, np.zeros_like(q)])
        return self.motion_model_.regress(
            x, self.q_dims, self.out_dims, contracting=self.contracting
        )

    def motion_regressor(self):
        """Model 1's online regressor ``q -> dq*`` as the policies run it (contracting gains
        when ``contracting``)."""
        self.check_fitted()
        return self.motion_model_.online_regressor(
            self.q_dims, self.out_dims, contracting=self.contracting
        )

    def motion_tracker(self, horizon: int | None = None, control_cost=None):
        """Model 1's receding-horizon tracker as the ``"lqt"`` policies run it
        (:meth:`hsmmgmr.models.HSMM.online_tracker` on ``[q, dq]`` with step ``dt_``, the
        position targets shifted by ``lead_mean_per_state_``, the prediction stopped at
        ``final_state_``, the filter's evidence weighted by ``evidence_weight_``; H and R by the
        model's rule when None)."""
        self.check_fitted()
        return self.motion_model_.online_tracker(
            self.q_dims,
            self.out_dims,
            self.dt_,
            horizon=horizon,
            control_cost=control_cost,
            position_offsets=self.lead_mean_per_state_,
            final_state=self.final_state_,
            evidence_weight=self.evidence_weight_,
        )

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write both models and the metadata to one ``.npz`` file; returns the path.

        Each HSMM is stored through :meth:`HSMM.save` (format in :mod:`hsmmgmr._skill_io`)."""
        self.check_fitted()
        return write_skill(self, path)

    @classmethod
    def load(cls, path: str | Path) -> Skill:
        """Read a skill written by :meth:`save`; ValueError if the file is not one."""
        return read_skill(cls, path)
