"""Joint-space variable-impedance controller of the paper, eq. (22).

``tau = K (q_cmd - q) + D(q) (dq_cmd - dq) + g(q) + C(q, dq) dq``, clipped to the torque limits,
with ``K = diag(k)`` changing every tick and ``D(q)`` critically damped with respect to the
configuration-dependent inertia ``M(q)``. Three damping designs are offered:

``"eigen"`` (default; double diagonalisation)
    Solve the generalised eigenproblem ``K phi = lambda M phi`` (``Phi^T M Phi = I``,
    ``Phi^T K Phi = Lambda``) and set ``D = 2 zeta Phi^-T Lambda^(1/2) Phi^-1``. Every mode of the
    linearised closed loop ``M x'' + D x' + K x = 0`` then has damping ratio exactly ``zeta``.
    (Equivalently ``D = 2 zeta L sqrt(L^-1 K L^-T) L^T`` with ``M = L L^T``; the tests check
    both forms agree.)

``"diagonal"``
    The literal per-joint reading of eq. (22): ``D_ii = 2 zeta sqrt(k_i M_ii)``. It is only
    critically damped if M is diagonal. On the Panda it is badly wrong near ``q2 = 0``, where the
    axes of joints 1 and 3 align: the combination ``q1 - q3`` has a tiny inertia but receives the
    full damping ``D_11 + D_33``, so its damping rate ``d/m`` exceeds the ``2/dt`` that an explicit
    1 kHz loop can integrate and the loop goes unstable. Kept for comparison and documented as
    such; use ``"eigen"`` for experiments.

``"fixed"``
    A constant diagonal damping ``D = diag(d_gains)``, N m s/rad, independent of k and M: with a
    constant stiffness ``k = LIBFRANKA_K_GAINS`` from the policy and
    ``d_gains = LIBFRANKA_D_GAINS`` this is the joint impedance (stiff joint position) control of
    libfranka's ``examples/joint_impedance_control.cpp`` (paper condition 1: a replay under
    position control without stiffness regulation). Differences to that example: it damps the
    absolute velocity (``-d dq``) while this damps the velocity error ``d (dq_cmd - dq)``
    (identical when ``dq_cmd = 0``); it adds only the Coriolis torque because the robot
    compensates gravity itself (here ``h`` holds both); it limits the torque *rate*
    (``limitRate``, 1000 N m/s) where this clips the torque.

    Stability: a fixed damping ``d`` on a mode of inertia ``m`` is integrated explicitly by a
    1 kHz torque loop (the torque is held over the step), so the damping rate must stay below
    ``d / m < 2 / dt``. On the URDF's bare link inertias the wrist modes are far too light for
    libfranka's gains (largest generalised eigenvalue of ``(diag(d), M)`` at the button start
    pose: 3.3 / dt); the real drives carry rotor inertia, which the URDF lacks. Simulate the
    fixed mode with the scene's ``armature`` (:data:`hsmmgmr.robots.scenes.FR3_ARMATURE`), see
    docs/robots.md.

The control law is one per-tick method, :meth:`ImpedanceController.tick` (no input checks; the
rollout's 1 kHz loop calls it). The damping design is *held* between ticks and recomputed
(:meth:`ImpedanceController.design`) when the stiffness changes, i.e. at the policy rate, or
when the configuration has moved more than ``redesign_dq`` (:data:`REDESIGN_DQ`) from where it
was made: the generalised eigenproblem costs ~10 us, the matrix-vector work of the tick ~2 us.
:meth:`ImpedanceController.torque_from_dynamics` checks its inputs, designs at the given state
and ticks; :meth:`ImpedanceController.torque` adds Pinocchio's M(q) and h.

The torque is computed from the *controller's* model (Pinocchio). The rollout can instead pass
MuJoCo's own M(q) and bias torques (:meth:`ImpedanceController.torque_from_dynamics`); the two
models agree to ~1e-13 (tests/robots/test_panda.py).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg.lapack import dsygv as _dsygv

from hsmmgmr._validate import matrix, vector
from hsmmgmr.robots._fastloop import gain_torque
from hsmmgmr.robots.panda import Panda

__all__ = [
    "DAMPING_MODES",
    "LIBFRANKA_D_GAINS",
    "LIBFRANKA_K_GAINS",
    "REDESIGN_DQ",
    "ImpedanceController",
    "closed_loop_damping_ratios",
    "damping_diagonal",
    "damping_eigen",
    "gain_torque",
    "impedance_torque",
]

DAMPING_MODES = ("eigen", "diagonal", "fixed")

#: Default ``redesign_dq`` of :class:`ImpedanceController`, rad: the held damping design is
#: recomputed once the configuration has moved this far (Euclidean norm over the 7 joints)
#: from where it was made, even if the stiffness did not change. Why 0.02 rad: M(q) changes
#: by O(||dq||) relative, and so does the damping ratio of the held design; over random Panda
#: configurations (a quarter of them near the q2 = 0 singularity), random directions of norm
#: 0.02 rad and stiffness 0.05-2x the button preset, the smallest damping ratio of the
#: linearised closed loop with the held D was 0.98 (0.955 at 0.05 rad, 0.90 at 0.1 rad;
#: tests/robots/test_controller.py checks >= 0.97). In a rollout the stiffness changes at
#: every policy tick of a learned policy, so the design is recomputed at the policy rate
#: (100 Hz) and this bound only matters for slow policies or a constant stiffness.
REDESIGN_DQ = 0.02


def _frozen(x) -> np.ndarray:
    arr = np.array(x, dtype=np.float64)
    arr.setflags(write=False)
    return arr


#: Joint stiffness of libfranka's joint impedance example, N m/rad, shape (7,):
#: ``k_gains = {{600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0}}`` in
#: ``examples/joint_impedance_control.cpp`` of github.com/frankaemika/libfranka.
LIBFRANKA_K_GAINS = _frozen([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])
#: Joint damping of the same example, N m s/rad, shape (7,):
#: ``d_gains = {{50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0}}``.
LIBFRANKA_D_GAINS = _frozen([50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0])


def damping_eigen(k, M, zeta: float = 1.0) -> np.ndarray:
    """Critically damped damping matrix by double diagonalisation of (diag(k), M).

    Solves ``K Phi = M Phi Lambda`` with ``Phi^T M Phi = I`` (LAPACK ``dsygv``) and returns
    ``D = 2 zeta Phi^-T Lambda^(1/2) Phi^-1 = 2 zeta (M Phi) Lambda^(1/2) (M Phi)^T``
    (using ``Phi^-1 = Phi^T M``).

    Parameters
    ----------
    k : array_like, shape (n,)
        Joint stiffness, N m/rad, >= 0.
    M : array_like, shape (n, n)
        Joint-space inertia, kg m^2, symmetric positive definite.
    zeta : float
        Damping ratio of every mode (1 = critical).

    Returns
    -------
    ndarray, shape (n, n)
        Symmetric positive semi-definite D, N m s/rad.
    """
    k = np.asarray(k, dtype=np.float64)
    M = np.asarray(M, dtype=np.float64)
    w, Phi, info = _dsygv(np.diag(k), M)
    if info != 0:
        raise ValueError(
            f"mass matrix M is not symmetric positive definite (LAPACK dsygv info={info})"
        )
    MP = M @ Phi
    D = (MP * ((2.0 * zeta) * np.sqrt(np.maximum(w, 0.0)))) @ MP.T
    return 0.5 * (D + D.T)


def damping_diagonal(k, M, zeta: float = 1.0) -> np.ndarray:
    """Per-joint damping ``D = diag(2 zeta sqrt(k_i M_ii))`` (literal eq. 22; see module notes).

    Parameters
    ----------
    k : array_like, shape (n,)
        Joint stiffness, N m/rad.
    M : array_like, shape (n, n)
        Joint-space inertia, kg m^2.
    zeta : float
        Damping ratio used per joint.

    Returns
    -------
    ndarray, shape (n, n)
        Diagonal damping matrix, N m s/rad.
    """
    return np.diag(_diagonal_gains(np.asarray(k, dtype=np.float64), np.asarray(M), zeta))


def _diagonal_gains(k: np.ndarray, M: np.ndarray, zeta: float) -> np.ndarray:
    """The diagonal of :func:`damping_diagonal`, ``2 zeta sqrt(k_i M_ii)``, shape (n,)."""
    return 2.0 * zeta * np.sqrt(np.maximum(k, 0.0) * np.diag(M))


def impedance_torque(q, dq, q_cmd, dq_cmd, k, D, tau_dyn, tau_max=None) -> np.ndarray:
    """Eq. (22): ``K (q_cmd - q) + D (dq_cmd - dq) + tau_dyn``, clipped to ``+/- tau_max``.

    Parameters
    ----------
    q, dq, q_cmd, dq_cmd : array_like, shape (n,)
        Measured / commanded joint positions (rad) and velocities (rad/s).
    k : array_like, shape (n,)
        Joint stiffness, N m/rad.
    D : array_like, shape (n, n)
        Damping matrix, N m s/rad.
    tau_dyn : array_like, shape (n,)
        Dynamics compensation (gravity + Coriolis), N m.
    tau_max : array_like, shape (n,), optional
        Symmetric torque limits, N m.

    Returns
    -------
    ndarray, shape (n,)
        Joint torque command, N m (through :func:`gain_torque`, the controller's own kernel).
    """
    k = np.asarray(k, dtype=np.float64)
    n = k.shape[0]
    G = np.zeros((n, 2 * n))
    G[:, :n].flat[:: n + 1] = k
    G[:, n:] = np.asarray(D, dtype=np.float64)
    err = np.concatenate([np.subtract(q_cmd, q), np.subtract(dq_cmd, dq)]).astype(np.float64)
    hi = np.full(n, np.inf) if tau_max is None else np.ascontiguousarray(tau_max, np.float64)
    h = np.ascontiguousarray(tau_dyn, dtype=np.float64)
    return gain_torque(G, err, h, -hi, hi, np.empty(n))


def closed_loop_damping_ratios(k, M, D) -> np.ndarray:
    """Damping ratios of the linearised closed loop ``M x'' + D x' + diag(k) x = 0``.

    Parameters
    ----------
    k : array_like, shape (n,)
    M, D : array_like, shape (n, n)

    Returns
    -------
    ndarray, shape (2n,)
        ``-Re(lambda) / |lambda|`` for every eigenvalue of the state matrix
        ``[[0, I], [-M^-1 K, -M^-1 D]]`` (1 for a critically damped or over-damped real root).
    """
    k = np.asarray(k, dtype=np.float64)
    M = np.asarray(M, dtype=np.float64)
    D = np.asarray(D, dtype=np.float64)
    n = len(k)
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi * k, -Mi @ D]])
    lam = np.linalg.eigvals(A)
    return -lam.real / np.abs(lam)


class ImpedanceController:
    """Variable-impedance joint controller, eq. (22), critically damped w.r.t. M(q).

    Parameters
    ----------
    panda : Panda
        Robot model (Pinocchio) used for M(q), g(q) and C(q, dq) dq.
    damping : {"eigen", "diagonal", "fixed"}
        Damping design (module docstring). ``"diagonal"`` is unstable near q2 = 0;
        ``"fixed"`` uses the constant ``d_gains``.
    zeta : float
        Damping ratio (1 = critical) of the ``"eigen"`` and ``"diagonal"`` designs.
    tau_max : array_like, shape (7,), optional
        Torque limits, N m; default the URDF limits ``panda.tau_max``.
    compensate_coriolis : bool
        Add C(q, dq) dq to the gravity compensation (eq. 22's tau_dyn); gravity only if False.
    d_gains : array_like, shape (7,), optional
        Constant joint damping, N m s/rad, >= 0; required with ``damping="fixed"`` (e.g.
        :data:`LIBFRANKA_D_GAINS`) and rejected otherwise.
    redesign_dq : float
        Configuration change, rad (Euclidean norm over the joints), after which :meth:`tick`
        recomputes the held damping design although the stiffness did not change (default
        :data:`REDESIGN_DQ`; 0 recomputes it whenever q moved, i.e. the per-tick design).

    Attributes
    ----------
    n_designs : int
        Number of damping designs computed since construction or :meth:`reset`.
    design_q : ndarray, shape (7,)
        Configuration of the held design, rad (read-only view).
    design_k : ndarray, shape (7,) or None
        Stiffness of the held design, N m/rad; None before the first design.
    gain_matrix : ndarray, shape (7, 14) or None
        ``[diag(k) | D]`` of the held design, read-only; None before the first design.

    Notes
    -----
    Stiffness must be finite and >= 0; a negative stiffness raises ValueError.

    The damping design (``D`` of "eigen", the per-joint gains of "diagonal") is *held* between
    ticks: :meth:`tick` recomputes it only when ``k`` differs from the stiffness it was designed
    for (at most once per policy tick in a rollout) or when ``||q - q_design|| > redesign_dq``.
    The 1 kHz step is then matrix-vector work only. See :data:`REDESIGN_DQ` for what the hold
    costs in damping ratio.

    Examples
    --------
    libfranka's joint impedance example (stiff position control, paper condition 1)::

        ctrl = ImpedanceController(panda, "fixed", d_gains=LIBFRANKA_D_GAINS)
        log = rollout(task, trajectory_policy(t, q, LIBFRANKA_K_GAINS), controller=ctrl,
                      scene=make_scene(task, armature=FR3_ARMATURE))
    """

    def __init__(
        self,
        panda: Panda,
        damping: str = "eigen",
        *,
        zeta: float = 1.0,
        tau_max: ArrayLike | None = None,
        compensate_coriolis: bool = True,
        d_gains: ArrayLike | None = None,
        redesign_dq: float = REDESIGN_DQ,
    ) -> None:
        if damping not in DAMPING_MODES:
            raise ValueError(f"damping must be one of {DAMPING_MODES}, got {damping!r}")
        if not (np.isfinite(zeta) and zeta > 0):
            raise ValueError(f"zeta must be > 0, got {zeta}")
        if not (np.isfinite(redesign_dq) and redesign_dq >= 0):
            raise ValueError(f"redesign_dq must be a finite number >= 0 (rad), got {redesign_dq}")
        n = panda.nq
        if damping == "fixed":
            if d_gains is None:
                raise ValueError("d_gains (7,) N m s/rad is required with damping='fixed'")
            d_gains = vector("d_gains", d_gains, n).copy()
            if np.any(d_gains < 0):
                raise ValueError(f"d_gains must be >= 0 (N m s/rad), got {d_gains}")
            d_gains.setflags(write=False)
        elif d_gains is not None:
            raise ValueError(f"d_gains is only used with damping='fixed', not {damping!r}")
        self.panda = panda
        self.damping = damping
        self.zeta = float(zeta)
        self.d_gains = d_gains
        self.tau_max = panda.tau_max.copy() if tau_max is None else vector("tau_max", tau_max, n)
        self.compensate_coriolis = bool(compensate_coriolis)
        self.redesign_dq = float(redesign_dq)
        self._redesign_sq = self.redesign_dq**2
        self._neg_tau_max = -self.tau_max
        self._mode = DAMPING_MODES.index(damping)
        self._q_design = np.zeros(n)
        self.reset()

    @property
    def design_q(self) -> np.ndarray:
        view = self._q_design.view()
        view.setflags(write=False)
        return view

    @property
    def gain_matrix(self) -> np.ndarray | None:
        """``G = [diag(k) | D]`` (n, 2n) of the held design (read-only), None before one."""
        return self._G

    @property
    def design_k(self) -> np.ndarray | None:
        return None if self._k_design is None else np.array(self._k_design)

    def reset(self) -> None:
        """Forget the held damping design (the next :meth:`tick` computes a new one)."""
        n = self.panda.nq
        self._k_design: list[float] | None = None
        # The held law as one (n, 2n) gain matrix G = [diag(k) | D] applied to the stacked
        # error [q_cmd - q; dq_cmd - dq] (one matrix-vector product per tick).
        self._G: np.ndarray | None = None
        self._err = np.zeros(2 * n)
        self._err_q, self._err_dq = self._err[:n], self._err[n:]
        self._tau = np.zeros(n)
        self.n_designs = 0

    def design(self, q: np.ndarray, k: np.ndarray, M: np.ndarray) -> None:
        """Compute and hold the damping design for stiffness ``k`` at configuration ``q``.

        No input checks (the rollout's path; :meth:`torque_from_dynamics` checks them).

        Parameters
        ----------
        q : ndarray, shape (7,)
            Configuration the design is made at, rad (the reference of the ``redesign_dq``
            test).
        k : ndarray, shape (7,)
            Joint stiffness, N m/rad, finite and >= 0.
        M : ndarray, shape (7, 7)
            Joint-space inertia at ``q``, kg m^2, symmetric positive definite (ignored by
            "fixed").

        Raises
        ------
        ValueError
            "eigen" only: if LAPACK reports M not positive definite.
        """
        n = self.panda.nq
        G = np.zeros((n, 2 * n))
        G[:, :n].flat[:: n + 1] = k
        if self._mode == 0:
            G[:, n:] = damping_eigen(k, M, self.zeta)
        elif self._mode == 1:
            G[:, n:].flat[:: n + 1] = _diagonal_gains(k, M, self.zeta)
        else:
            G[:, n:].flat[:: n + 1] = self.d_gains
        G.setflags(write=False)
        self._G = G
        self._q_design[:] = q
        self._k_design = k.tolist()
        self.n_designs += 1

    def damping_matrix(self, q: ArrayLike, k: ArrayLike) -> np.ndarray:
        """D(q) for stiffness ``k`` (7,) at configuration ``q`` (7,), N m s/rad, (7, 7)."""
        return self._damp(self._k(k), self.panda.mass_matrix(q), self.zeta)

    def _damp(self, k: np.ndarray, M: np.ndarray, zeta: float) -> np.ndarray:
        if self.damping == "eigen":
            return damping_eigen(k, M, zeta)
        if self.damping == "diagonal":
            return damping_diagonal(k, M, zeta)
        return np.diag(self.d_gains)

    def _k(self, k: ArrayLike) -> np.ndarray:
        k = vector("k", k, self.panda.nq)
        if np.any(k < 0):
            raise ValueError(f"stiffness k must be >= 0 (N m/rad), got {k}")
        return k

    def update(self, q: np.ndarray, k: np.ndarray, M: np.ndarray) -> bool:
        """Recompute the held damping design if it is stale; call at the policy rate.

        Stale means: none yet, ``k`` differs from the stiffness it was made for, or
        ``||q - q_design|| > redesign_dq`` (eigen and diagonal designs; the fixed one does not
        depend on q). No input checks. Same parameters as :meth:`design`.

        Returns
        -------
        bool
            Whether the design was recomputed.
        """
        if k.tolist() != self._k_design:
            self.design(q, k, M)
            return True
        if self._mode != 2:
            e = q - self._q_design
            if e.dot(e) > self._redesign_sq:
                self.design(q, k, M)
                return True
        return False

    def apply(self, q, dq, q_cmd, dq_cmd, h, out: np.ndarray | None = None) -> np.ndarray:
        """Eq. (22) with the held design: matrix-vector work only, no checks (1 kHz path).

        ``tau = k (q_cmd - q) + D (dq_cmd - dq) + h`` clipped to ``+/- tau_max``, with ``k`` and
        ``D`` of the last :meth:`design` (raises ValueError if there is none yet).

        Parameters
        ----------
        q, dq : ndarray, shape (7,)
            Measured joint angles (rad) and velocities (rad/s); float64.
        q_cmd, dq_cmd : ndarray, shape (7,)
            Commanded joint angles (rad) and velocities (rad/s); float64.
        h : ndarray, shape (7,)
            Compensation torque (gravity + Coriolis, or gravity only), N m.
        out : ndarray, shape (7,), optional
            Where to write the torque (e.g. MuJoCo's ``qfrc_applied[:7]``); a new array if None.

        Returns
        -------
        ndarray, shape (7,)
            The torque command, N m, within ``+/- tau_max`` (``out`` if given).
        """
        G = self._G
        if G is None:
            raise ValueError("no damping design yet: call design(q, k, M) or tick(...) first")
        # Positional out= where numpy allows it: keyword parsing is a visible share of a
        # 7-element ufunc call.
        np.subtract(q_cmd, q, self._err_q)
        np.subtract(dq_cmd, dq, self._err_dq)
        return gain_torque(G, self._err, h, self._neg_tau_max, self.tau_max, self._tau, out)

    def tick(self, q, dq, q_cmd, dq_cmd, k, M, h) -> np.ndarray:
        """Eq. (22) for one control tick, without input checks: :meth:`update` then :meth:`apply`.

        ``tau = k (q_cmd - q) + D (dq_cmd - dq) + h`` clipped to ``+/- tau_max``, with D the
        held damping design, recomputed first when ``k`` differs from the stiffness it was made
        for or ``||q - q_design|| > redesign_dq``.

        Parameters
        ----------
        q, dq : ndarray, shape (7,)
            Measured joint angles (rad) and velocities (rad/s); float64.
        q_cmd, dq_cmd : ndarray, shape (7,)
            Commanded joint angles (rad) and velocities (rad/s); float64.
        k : ndarray, shape (7,)
            Joint stiffness, N m/rad, finite and >= 0 (not checked).
        M : ndarray, shape (7, 7)
            Joint-space inertia at ``q``, kg m^2, symmetric positive definite (read only when
            the design is recomputed; ignored by "fixed").
        h : ndarray, shape (7,)
            Compensation torque (gravity + Coriolis, or gravity only), N m.

        Returns
        -------
        ndarray, shape (7,)
            A new array: the torque command, N m, within ``+/- tau_max``.

        Raises
        ------
        ValueError
            "eigen" only: if LAPACK reports M not positive definite.
        """
        self.update(q, k, M)
        return self.apply(q, dq, q_cmd, dq_cmd, h)

    def torque(self, q: ArrayLike, dq: ArrayLike, q_cmd: ArrayLike, dq_cmd: ArrayLike,
               k: ArrayLike) -> np.ndarray:  # fmt: skip
        """Joint torque of eq. (22) from the Pinocchio model, with the damping designed at ``q``.

        Parameters
        ----------
        q, dq : array_like, shape (7,)
            Measured joint angles (rad) and velocities (rad/s).
        q_cmd, dq_cmd : array_like, shape (7,)
            Commanded joint angles (rad) and velocities (rad/s).
        k : array_like, shape (7,)
            Joint stiffness, N m/rad (>= 0).

        Returns
        -------
        ndarray, shape (7,)
            Torque command, N m, within ``+/- tau_max``.
        """
        n = self.panda.nq
        q = vector("q", q, n)
        dq = vector("dq", dq, n)
        M = self.panda.mass_matrix(q)
        if self.compensate_coriolis:
            h = self.panda.nonlinear_effects(q, dq)
        else:
            h = self.panda.gravity(q)
        return self.torque_from_dynamics(q, dq, q_cmd, dq_cmd, k, M, h)

    def torque_from_dynamics(self, q: ArrayLike, dq: ArrayLike, q_cmd: ArrayLike,
                             dq_cmd: ArrayLike, k: ArrayLike, M: ArrayLike,
                             h: ArrayLike) -> np.ndarray:  # fmt: skip
        """Eq. (22) with externally supplied ``M`` (7, 7) and compensation torque ``h`` (7,).

        Checks every input (shape, finiteness, ``k >= 0``; ValueError naming the argument),
        computes the damping design at this state (:meth:`design`, which the controller then
        holds) and calls :meth:`tick`: the torque of the per-tick design. The rollout passes
        MuJoCo's M(q) and ``qfrc_bias`` (= C dq + g), which agree with Pinocchio's to ~1e-13.
        Same parameters and return as :meth:`torque`.
        """
        n = self.panda.nq
        q = vector("q", q, n)
        dq = vector("dq", dq, n)
        q_cmd = vector("q_cmd", q_cmd, n)
        dq_cmd = vector("dq_cmd", dq_cmd, n)
        k = self._k(k)
        M = matrix("M", M, n)
        h = vector("h", h, n)
        self.design(q, k, M)
        return self.tick(q, dq, q_cmd, dq_cmd, k, M, h)
