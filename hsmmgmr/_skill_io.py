"""The ``.npz`` file of a saved :class:`hsmmgmr.skill.Skill` (format ``hsmmgmr.skill``).

Version 2 (written): each HSMM is stored as the bytes of its own file (:meth:`HSMM.save`, so
the model's settings travel with it), the skill's settings as JSON under ``settings_json``, and
the learned arrays under their attribute names without the trailing underscore. Version 1 (the
positional ``settings`` array and ``<model>_<field>`` parameter arrays) is still read.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from hsmmgmr._atomic import atomic_write
from hsmmgmr.emg.calibration import Calibration
from hsmmgmr.models import HSMM, HSMMParams

__all__ = ["FORMAT", "VERSION", "write_skill", "read_skill"]

FORMAT = "hsmmgmr.skill"
VERSION = 2
_SETTINGS = (
    "n_states_motion",
    "n_states_stiffness",
    "max_duration",
    "n_iter",
    "tol",
    "dt",
    "seed",
    "reg_covar",
    "trim_rest",
    "contracting",
    "state_candidates",
    "selection",
    "reproduction",
)
#: learned arrays: attribute (without the trailing "_") -> required in version 2
_ARRAYS = (
    "dt",
    "n_joints",
    "k_min",
    "k_max",
    "q_start",
    "durations",
    "final_state",
    "dq_max",
    "q_lo",
    "q_hi",
    "offset_max",
    "lead_range_per_state",
    "lead_mean_per_state",
    "evidence_weight",
    "windows",
    "reference",
)
#: arrays added to version 2 later: a file without them is read with a derived value
_OPTIONAL = ("lead_mean_per_state", "evidence_weight")
_V1_FIELDS = ("init", "trans", "dur_mean", "dur_var", "means", "covs")


def _model_bytes(model: HSMM) -> np.ndarray:
    buf = io.BytesIO()
    model.save(buf)
    return np.frombuffer(buf.getvalue(), dtype=np.uint8)


def write_skill(skill: Any, path: str | Path) -> Path:
    """Write a fitted skill to ``path`` (folders created); returns the path.

    The file is replaced atomically (:func:`hsmmgmr._atomic.atomic_write`): if writing fails
    part-way, a :class:`hsmmgmr._atomic.WriteError` is raised and the previous file is intact.
    """
    path = Path(path)
    settings = {k: getattr(skill, k) for k in _SETTINGS}
    data: dict[str, np.ndarray] = {
        "format": np.asarray(FORMAT),
        "version": np.asarray(VERSION),
        "settings_json": np.asarray(json.dumps(settings)),
        "motion_hsmm": _model_bytes(skill.motion_model_),
        "stiffness_hsmm": _model_bytes(skill.stiffness_model_),
        "log_likelihood": np.asarray(
            [skill.log_likelihood_motion_, skill.log_likelihood_stiffness_]
        ),
    }
    for name in _ARRAYS:
        data[name] = np.asarray(getattr(skill, name + "_"))
    for key in ("motion", "stiffness"):
        fl = getattr(skill, f"var_floor_{key}_")
        if fl is not None:
            data[f"var_floor_{key}"] = np.asarray(fl)
    if skill.calibration_ is not None:
        data["calibration_json"] = np.asarray(json.dumps(skill.calibration_.to_dict()))
    # atomic: a save that fails part-way (disk full) leaves the previous model loadable
    with atomic_write(path, "wb", make_parents=True) as fh:
        np.savez(fh, **data)
    return path


def _v1_models(z, path: Path) -> tuple[list[HSMM], dict[str, Any]]:
    missing = [
        f"{p}_{f}"
        for p in ("motion", "stiffness")
        for f in (*_V1_FIELDS, "max_duration")
        if f"{p}_{f}" not in z.files
    ]
    if missing:
        raise ValueError(f"{path}: corrupt skill file, missing {missing}")
    s = z["settings"].astype(int)
    settings = {
        "n_states_motion": int(s[0]),
        "n_states_stiffness": int(s[1]),
        "n_iter": int(s[2]),
        "seed": int(s[3]),
        "dt": float(z["dt"]),
        "reg_covar": float(z["reg_covar"]) if "reg_covar" in z.files else 1e-2,
        "contracting": bool(z["contracting"]) if "contracting" in z.files else False,
    }
    if "trim_rest" in z.files:
        tr = float(z["trim_rest"])
        settings["trim_rest"] = None if np.isnan(tr) else tr
    models = []
    for p in ("motion", "stiffness"):
        params = HSMMParams(*(np.array(z[f"{p}_{f}"]) for f in _V1_FIELDS))
        models.append(HSMM.from_params(params, int(z[f"{p}_max_duration"])))
    return models, settings


def _damaged(path: Path) -> str | None:
    """Why a file that starts as a zip archive (an ``.npz``) is truncated or damaged, or None.

    A skill stores its HSMMs as whole ``.npz`` files, uncompressed: a skill file cut in the
    middle (an interrupted copy, a save before saves were atomic) still ends with the inner
    archive's directory, and numpy would read the *inner* HSMM file as if it were the skill
    ("not a saved hsmmgmr skill"). An intact archive starts at byte 0 of the file; a cut one
    is found only after the bytes before it, or not at all.
    """
    with open(path, "rb") as fh:
        if fh.read(4) != b"PK\x03\x04":
            return None  # not a zip archive at all: the caller's messages apply
    hint = (
        "truncated or damaged (an interrupted save or copy?): copy it again, or re-train it "
        "with `hsmmgmr fit`"
    )
    try:
        with zipfile.ZipFile(path) as zf:
            first = min((i.header_offset for i in zf.infolist()), default=0)
            bad = zf.testzip()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError):
        return f"{path}: the skill file is {hint}"
    if first != 0:
        return f"{path}: the skill file is {hint} (its archive starts at byte {first}, not 0)"
    if bad is not None:
        return f"{path}: the skill file is {hint} (entry {bad!r} fails its checksum)"
    return None


def read_skill(cls: type, path: str | Path) -> Any:
    """A :class:`Skill` (``cls``) from a file written by :func:`write_skill` (or version 1)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    damaged = _damaged(path)
    if damaged:
        raise ValueError(damaged)
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is a user error here
        raise ValueError(f"{path}: not a readable .npz file ({exc.__class__.__name__})") from None
    with z:
        if "format" not in z.files or str(z["format"]) != FORMAT:
            raise ValueError(f"{path}: not a saved hsmmgmr skill (made by `hsmmgmr fit`)")
        version = int(z["version"])
        if version == 1:
            models, settings = _v1_models(z, path)
        elif version == VERSION:
            missing = [k for k in ("settings_json", "motion_hsmm", "stiffness_hsmm", *_ARRAYS)]
            missing = [k for k in missing if k not in z.files and k not in _OPTIONAL]
            if missing:
                raise ValueError(f"{path}: corrupt skill file, missing {missing}")
            settings = json.loads(str(z["settings_json"]))
            models = [
                HSMM.load(io.BytesIO(z[f"{p}_hsmm"].tobytes())) for p in ("motion", "stiffness")
            ]
        else:
            raise ValueError(
                f"{path}: skill file version {version}, this hsmmgmr reads versions 1 and "
                f"{VERSION}; re-train with `hsmmgmr fit` or update hsmmgmr"
            )
        sk = cls(**settings)
        sk.motion_model_, sk.stiffness_model_ = models
        nj = int(z["n_joints"])
        for name in _ARRAYS:
            if name in z.files:
                setattr(sk, name + "_", np.array(z[name]))
        # version-1 files may lack the later arrays
        sk.dt_ = float(z["dt"])
        sk.n_joints_ = nj
        sk.reference_ = str(z["reference"]) if "reference" in z.files else "measured"
        sk.final_state_ = int(z["final_state"]) if "final_state" in z.files else None
        for name in ("dq_max", "q_lo", "q_hi", "windows"):
            if name not in z.files:
                setattr(sk, name + "_", None)
        if "offset_max" not in z.files:
            sk.offset_max_ = np.zeros(nj)
        if "lead_range_per_state" not in z.files:
            sk.lead_range_per_state_ = (
                np.stack([-1.0, 1.0])[:, None, None]
                * np.tile(sk.offset_max_, (sk.motion_model_.n_states, 1))[None]
            )
        if "lead_mean_per_state" not in z.files:  # older files: the midpoint of the range
            sk.lead_mean_per_state_ = 0.5 * sk.lead_range_per_state_.sum(axis=0)
        # older files: the plain filter, as their "lqt" reproduction ran (the training
        # sequences the rule needs are not in the file)
        ew = z["evidence_weight"] if "evidence_weight" in z.files else 1.0
        sk.evidence_weight_ = float(ew)
        for key in ("motion", "stiffness"):
            f = f"var_floor_{key}"
            setattr(sk, f + "_", np.array(z[f]) if f in z.files else None)
        sk.var_floor = {"motion": sk.var_floor_motion_, "stiffness": sk.var_floor_stiffness_}
        sk.duration_ = float(sk.durations_.mean())
        sk.calibration_ = None
        if "calibration_json" in z.files:
            try:
                sk.calibration_ = Calibration.from_dict(json.loads(str(z["calibration_json"])))
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"{path}: corrupt sEMG calibration in the skill: {exc}") from None
        sk.log_likelihood_motion_, sk.log_likelihood_stiffness_ = (
            float(v) for v in z["log_likelihood"]
        )
    return sk
