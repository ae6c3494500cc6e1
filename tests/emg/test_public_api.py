"""The public names of hsmmgmr.emg stay importable from where they were before the split.

The lists below are the names importable before ``filters.py`` and ``stiffness.py`` were split
into modules (their ``__all__`` and the other public module-level names callers use); each must
still resolve from the old place and be the very object its new module defines.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import hsmmgmr.emg as emg

OLD_FILTERS = [
    "KINDS",
    "SEED003_FS",
    "SEED003_MOVMAX",
    "SEED003_SAVGOL",
    "ActivationFilterParams",
    "CausalFIR",
    "CausalLTI",
    "Envelope",
    "activation_filter",
    "activation_filter_coeffs",
    "butter_sos",
    "default_activation_params",
    "envelope",
    "fit_activation_filter",
    "fit_normalisation",
    "savgol_causal_coeffs",
    "savgol_taps",
    "seed003_window",
]
OLD_STIFFNESS = [
    "BOX_GAMMA1",
    "BOX_HAND_SCALE",
    "BUTTON_GAMMA1",
    "BUTTON_HAND_SCALE",
    "DEFAULT_GAMMA",
    "DEFAULT_GAMMA1",
    "DEFAULT_GAMMA2",
    "HAND_SHAPES",
    "PRESETS",
    "RULE_REST_RATIO",
    "RULE_TASK_RATIO",
    "CocontractionStream",
    "HumanArm",
    "StiffnessLimits",
    "StiffnessMapper",
    "StiffnessStream",
    "cartesian_stiffness",
    "clamp_stiffness",
    "cocontraction_index",
    "human_arm_jacobian",
    "human_joint_stiffness",
    "robot_joint_stiffness",
    "stiffness_factor",
]
#: hsmmgmr.emg's exports before the split (its own list plus those of stiffness, states and
#: estimators, which it used to copy in a loop).
OLD_PACKAGE = [
    *(n for n in OLD_FILTERS if not n.startswith("SEED003") and n not in ("butter_sos",)),
    "Calibration",
    "SignalReport",
    "check_signal",
    "detect_saturation",
    "synthesize_emg",
    *(n for n in OLD_STIFFNESS if not n.startswith(("BOX_", "BUTTON_", "RULE_"))),
    "DECREASING",
    "FSM_DECREASING",
    "FSM_HIGH",
    "FSM_INCREASING",
    "FSM_LOW",
    "FSM_STATE_NAMES",
    "INCREASING",
    "STABLE",
    "CausalStateEstimator",
    "TeleImpedanceFSM",
    "activation_states",
    "minmax_normalise",
    "static_state",
    "temporal_state",
    "window_slope",
    "TappedDelayEstimator",
    "adjusted_r2",
    "lagged_matrix",
    "r2_score",
]
_NOT_IN_PACKAGE_BEFORE = {
    "default_activation_params",
    "savgol_causal_coeffs",
    "savgol_taps",
    "seed003_window",
}


@pytest.mark.parametrize(
    ("module", "names"), [("filters", OLD_FILTERS), ("stiffness", OLD_STIFFNESS)]
)
def test_old_submodule_imports_still_work(module: str, names: list[str]) -> None:
    mod = importlib.import_module(f"hsmmgmr.emg.{module}")
    missing = [n for n in names if not hasattr(mod, n)]
    assert not missing, f"hsmmgmr.emg.{module} lost {missing}"
    for n in names:
        obj = getattr(mod, n)
        home = getattr(obj, "__module__", None)
        if home and home.startswith("hsmmgmr.emg.") and not isinstance(obj, (str, tuple, dict)):
            # a re-export, not a second definition
            assert getattr(importlib.import_module(home), n) is obj


def test_package_exports_are_explicit_and_complete() -> None:
    old = [n for n in OLD_PACKAGE if n not in _NOT_IN_PACKAGE_BEFORE]
    assert not sorted(set(old) - set(emg.__all__))
    assert len(emg.__all__) == len(set(emg.__all__))
    assert all(hasattr(emg, n) for n in emg.__all__)
    # written out, not built at import time: the module body has no loop and no globals() call
    tree = ast.parse(Path(emg.__file__).read_text())
    assert not any(isinstance(node, (ast.For, ast.While)) for node in tree.body)
    assert "globals()" not in Path(emg.__file__).read_text()
    assert emg.StiffnessMapper is importlib.import_module("hsmmgmr.emg.mapper").StiffnessMapper
    assert emg.Envelope is importlib.import_module("hsmmgmr.emg.envelopes").Envelope
