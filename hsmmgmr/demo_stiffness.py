"""Joint stiffness of recorded demonstrations from their sEMG (paper section II-B), file level.

The data/CLI layer between :mod:`hsmmgmr.data` (CSV files) and :mod:`hsmmgmr.emg` (the
mapping of eqs. 5-10 and 23): it reads the rest/MVC calibration recordings, picks the
antagonistic pair out of each demonstration's EMG columns, and maps it to joint stiffness
with the robot's Jacobian (:class:`hsmmgmr.robots.model.RobotModel`, any arm).
``hsmmgmr stiffness`` writes the result next to the demonstrations' own columns
(:func:`add_stiffness_columns`), so it can be inspected before training.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from hsmmgmr.emg.calibration import Calibration
from hsmmgmr.emg.stiffness import PRESETS, StiffnessLimits, StiffnessMapper

__all__ = ["stiffness_from_emg", "stiffness_limits", "add_stiffness_columns"]


def _pair(emg: np.ndarray, columns: Sequence[str], where: str) -> np.ndarray:
    """(Te, 2) [biceps (agonist), triceps (antagonist)] columns of an EMG stream."""
    cols = [c.lower() for c in columns]
    if "biceps" in cols and "triceps" in cols:
        return np.column_stack([emg[:, cols.index("biceps")], emg[:, cols.index("triceps")]])
    if emg.shape[1] == 2:
        return np.asarray(emg, dtype=np.float64)
    raise ValueError(
        f"{where}: need EMG columns emg_biceps and emg_triceps (or exactly two EMG columns, "
        f"agonist first); found {list(columns)}"
    )


def _pair_names(columns: Sequence[str]) -> list[str]:
    """Names of the two channels :func:`_pair` picks (agonist first)."""
    cols = [c.lower() for c in columns]
    if "biceps" in cols and "triceps" in cols:
        return ["biceps", "triceps"]
    return [str(c) for c in columns[:2]]


def stiffness_limits(
    preset: str | StiffnessLimits = "button",
    k_min: Sequence[float] | None = None,
    k_max: Sequence[float] | None = None,
) -> StiffnessLimits:
    """The clamp of eq. (10): explicit per-joint ``k_min``/``k_max`` (Nm/rad), else a preset.

    Explicit limits keep the preset's hand model constants (``hand_scale``, ``hand_shape``,
    ``gamma1``, ``gamma2``), so only the robot's range changes.
    """
    if (k_min is None) != (k_max is None):
        raise ValueError("give both k_min and k_max (--k-min and --k-max), or neither")
    base = preset if isinstance(preset, StiffnessLimits) else PRESETS.get(str(preset))
    if base is None:
        raise ValueError(
            f"preset must be one of {sorted(PRESETS)} or StiffnessLimits, got {preset!r}"
        )
    if k_min is None:
        return base
    return replace(
        base, k_min=np.asarray(k_min, dtype=np.float64), k_max=np.asarray(k_max, dtype=np.float64)
    )


def stiffness_from_emg(
    demos: Sequence,
    preset: str | StiffnessLimits = "button",
    calibration_rest: str | Path | None = None,
    calibration_mvc: str | Path | None = None,
    gamma: float = 15.0,
    jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
    return_calibration: bool = False,
    robot=None,
):
    """Joint stiffness of each demonstration from its raw biceps/triceps sEMG (paper II-B).

    Parameters
    ----------
    demos : :class:`hsmmgmr.data.Demonstration` with raw EMG (``emg_kind="raw"``).
    preset : stiffness limits: ``"button"`` or ``"box"`` (:data:`hsmmgmr.emg.stiffness.PRESETS`)
        or a :class:`hsmmgmr.emg.stiffness.StiffnessLimits` (:func:`stiffness_limits`), one
        value per joint of the demonstrations.
    calibration_rest, calibration_mvc : CSV files of a rest and an MVC recording
        (:func:`hsmmgmr.data.read_emg_recording`); both or neither. Neither: each demo is
        self-calibrated (5th percentile / maximum of its own envelope, not causal).
    gamma : robot/human stiffness ratio of eq. (10).
    jacobian : ``jacobian(q) -> (3|6, n)``; None -> ``robot.jacobian``.
    return_calibration : also return the :class:`hsmmgmr.emg.calibration.Calibration` built
        from the recordings (None when self-calibrated), to store with the skill
        (``Skill.fit(..., calibration=...)``).
    robot : :class:`hsmmgmr.robots.model.RobotModel`; None (and no ``jacobian``) -> the
        built-in Panda (:func:`hsmmgmr.robots.model.panda_model`).

    Returns
    -------
    M arrays (T_m, n) of clamped joint stiffness [Nm/rad] on each demo's joint timestamps
    (and the calibration, if ``return_calibration``).
    """
    if len(demos) == 0:
        raise ValueError("no demonstrations given")
    if (calibration_rest is None) != (calibration_mvc is None):
        raise ValueError("give both calibration_rest and calibration_mvc, or neither")
    limits = stiffness_limits(preset)
    n = int(demos[0].q.shape[1])
    where0 = getattr(demos[0], "path", None) or "demo 0"
    if limits.k_min.size != n:
        raise ValueError(
            f"{where0}: the demonstrations have {n} joints but the stiffness limits have "
            f"{limits.k_min.size} values (the presets are for the 7-joint Panda); give --k-min "
            f"and --k-max with {n} values each (stiffness_limits(k_min=, k_max=) in Python)"
        )
    if jacobian is None:
        if robot is None:
            if n != 7:
                raise ValueError(
                    f"{where0}: the demonstrations have {n} joints and the built-in robot model "
                    "is the 7-joint Panda; give your arm's model with --urdf FILE --ee-frame NAME "
                    "(RobotModel.from_urdf in Python)"
                )
            from hsmmgmr.robots.model import panda_model

            robot = panda_model()
        if robot.n_joints != n:
            raise ValueError(
                f"{where0}: the demonstrations have {n} joints, the robot model "
                f"({robot.source}) has {robot.n_joints}"
            )
        jacobian = robot.jacobian
    mapper = StiffnessMapper(preset=limits, gamma=gamma)
    calib = None  # self-calibration of each demo
    if calibration_rest is not None:
        from hsmmgmr.data import check_calibration, read_calibration

        rest = read_calibration(calibration_rest, kind="rest")
        mvc = read_calibration(calibration_mvc, kind="mvc")
        check_calibration(rest, mvc)  # names the file and the channel (swapped files, ...)
        fs = (rest.time.size - 1) / (rest.time[-1] - rest.time[0])
        try:
            calib = Calibration.from_recordings(
                _pair(rest.emg, rest.emg_columns, str(rest.path)),
                _pair(mvc.emg, mvc.emg_columns, str(mvc.path)),
                fs,
                kind=mapper.envelope_kind,
                channel_names=_pair_names(rest.emg_columns),
            )
        except ValueError as exc:
            raise ValueError(f"{rest.path} / {mvc.path}: {exc}") from None
    out = []
    for m, d in enumerate(demos):
        where = d.path or f"demo {m}"
        if d.q.shape[1] != n:
            raise ValueError(f"{where}: {d.q.shape[1]} joints, the first demonstration has {n}")
        if d.emg is None:
            raise ValueError(f"{where}: no EMG columns; --stiffness-from-emg needs emg_* columns")
        if d.emg_kind != "raw":
            raise ValueError(f"{where}: EMG columns are envelopes (env_*); raw emg_* are needed")
        pair = _pair(d.emg, d.emg_columns, where)
        try:
            k = mapper.from_emg(pair, d.emg_time, d.q, d.time, jacobian, calibration=calib)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        out.append(np.asarray(k, dtype=np.float64))
    return (out, calib) if return_calibration else out


def add_stiffness_columns(demos: Sequence, stiffness: Sequence[np.ndarray], out_dir: str | Path):
    """Write each demonstration to ``out_dir/<its file name>`` with ``k1..kn`` set.

    Parameters
    ----------
    demos : M :class:`hsmmgmr.data.Demonstration` read from files (``path`` set).
    stiffness : M arrays (T_m, n) [Nm/rad] on each demo's joint timestamps.
    out_dir : folder (created); a file there with the same name is overwritten, a source file
        is never (ValueError if ``out_dir`` is the demonstrations' own folder).

    Returns
    -------
    list of the written paths.
    """
    from hsmmgmr.data import write_demo

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for d, k in zip(demos, stiffness, strict=True):
        src = Path(d.path) if d.path else None
        name = src.name if src is not None else f"demo_{len(paths):02d}.csv"
        dst = out / name
        if src is not None and dst.resolve() == src.resolve():
            raise ValueError(
                f"{dst}: --out would overwrite the demonstration itself; choose another folder"
            )
        write_demo(dst, replace(d, k=np.asarray(k, dtype=np.float64)))
        paths.append(dst)
    return paths
