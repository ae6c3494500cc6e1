"""What :meth:`hsmmgmr.skill.Skill.fit` checks and derives before training: the stiffness and
the reference of each demonstration (:func:`fit_inputs`), and the variance floor of each HSMM
(:func:`var_floor_for`). Moved out of :mod:`hsmmgmr.skill` unchanged.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hsmmgmr.data import check_stiffness
from hsmmgmr.preprocess import phase_variance
from hsmmgmr.robots.equilibrium import equilibrium_reference

__all__ = ["fit_inputs", "var_floor_for"]


def fit_inputs(
    demos: Sequence,
    stiffness: Sequence[np.ndarray] | None,
    reference: str,
    jacobian: Callable[[np.ndarray], np.ndarray] | None,
    mass_matrix: Callable[[np.ndarray], np.ndarray] | None,
    damping: Callable[[np.ndarray, np.ndarray], np.ndarray] | None,
    calibration,
    robot,
) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
    """``(ks, q_refs)`` of :meth:`hsmmgmr.skill.Skill.fit`'s arguments (same names, same
    meaning), checked: the stiffness of each demonstration and the reference its velocity model
    learns (None: the measured angles)."""
    if len(demos) == 0:
        raise ValueError("no demonstrations given")
    if calibration is not None and not hasattr(calibration, "to_dict"):
        raise ValueError(
            "calibration must be an hsmmgmr.emg.calibration.Calibration (or None), got "
            f"{type(calibration).__name__}"
        )
    if stiffness is None:
        ks = []
        for m, d in enumerate(demos):
            if getattr(d, "k", None) is None:
                src = getattr(d, "path", None) or f"demo {m}"
                n = int(np.shape(d.q)[1])
                raise ValueError(
                    f"{src}: has no stiffness columns k1..k{n}; add them or derive "
                    "stiffness from its EMG (--stiffness-from-emg)"
                )
            ks.append(d.k)
    else:
        if len(stiffness) != len(demos):
            raise ValueError(f"got {len(stiffness)} stiffness arrays for {len(demos)} demos")
        ks = list(stiffness)
    # a stiffness <= 0 drags the learned profile down and is commanded as such
    for m, (d, k) in enumerate(zip(demos, ks, strict=True)):
        check_stiffness(k, getattr(d, "path", None) or f"demo {m}")
    if reference not in ("auto", "measured", "equilibrium"):
        raise ValueError(
            f"reference must be 'auto', 'measured' or 'equilibrium', got {reference!r}"
        )
    has_force = all(getattr(d, "force", None) is not None for d in demos)
    if reference == "equilibrium" and not has_force:
        m = next(i for i, d in enumerate(demos) if getattr(d, "force", None) is None)
        src = getattr(demos[m], "path", None) or f"demo {m}"
        raise ValueError(f"{src}: no force columns fx, fy, fz; reference='equilibrium' needs them")
    q_refs = None
    if robot is not None:
        n = int(np.shape(demos[0].q)[1])
        if robot.n_joints != n:
            raise ValueError(
                f"the demonstrations have {n} joints, the robot model ({robot.source}) has "
                f"{robot.n_joints}"
            )
        jacobian = robot.jacobian if jacobian is None else jacobian
        mass_matrix = robot.mass_matrix if mass_matrix is None else mass_matrix
    auto_eq = has_force and jacobian is not None
    if reference == "equilibrium" or (reference == "auto" and auto_eq):
        if jacobian is None:
            raise ValueError(
                "the equilibrium reference needs the robot model: pass robot= (e.g. "
                "hsmmgmr.robots.model.panda_model() or RobotModel.from_urdf(...)) or "
                "jacobian=, or use reference='measured'"
            )
        q_refs = []
        for m, (d, k) in enumerate(zip(demos, ks, strict=True)):
            dq = d.dq if d.dq is not None else np.gradient(d.q, d.time, axis=0)
            try:
                q_refs.append(
                    equilibrium_reference(
                        d.time, d.q, dq, k, d.force, jacobian, mass_matrix, damping
                    )
                )
            except ValueError as exc:
                raise ValueError(f"{d.path or f'demo {m}'}: {exc}") from None
    return ks, q_refs


def var_floor_for(vf, key: str, z: list[np.ndarray]):
    """The variance floor of the HSMM ``key`` ("motion" or "stiffness") on its training data
    ``z`` from :class:`hsmmgmr.skill.Skill`'s ``var_floor`` setting ``vf``."""
    if isinstance(vf, dict):
        vf = vf.get(key)
    if vf is None:
        return None
    if isinstance(vf, str):
        if vf != "auto":
            raise ValueError(f"var_floor must be 'auto', None, a number or an array, got {vf!r}")
        if len(z) < 2:
            return None  # one demonstration: no across-demonstration spread to measure
        # Every column. The floor on the inputs (q) makes a new execution's measured
        # angles explainable (Mahalanobis distance); the floor on the outputs also
        # shrinks the cross-covariance's share in Sigma_yq Sigma_qq^-1 along directions the
        # demonstrations never varied in, which is what keeps the closed loop from running
        # away (box study: mean excursion 3.9 cm with every column floored, 6.5 cm with the
        # inputs only; 2Dletters closed loop: DTW 0.77 vs 0.79). The price is a smoother
        # regressed profile in open loop (2Dletters velocity RMSE 9.21 vs 8.71;
        # docs/models.md, docs/experiments.md).
        return phase_variance(z)
    return np.broadcast_to(np.asarray(vf, dtype=np.float64), (z[0].shape[1],)).copy()
