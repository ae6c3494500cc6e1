"""experiments.teleimpedance_button: metrics against hand-computed references, bad input, and a
``--quick`` run in which constant low stiffness fails and the FSM succeeds (Wilson intervals
apart)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from experiments import teleimpedance_button as tb

MYO = tb.MYO_DIR


def test_schmitt_and_spurious_changes_count_by_hand() -> None:
    t = np.arange(0, 10, 0.01)
    u = np.zeros_like(t)
    u[(t > 1.0) & (t < 1.2)] = 1.0  # a burst: spurious
    u[(t > 4.0) & (t < 6.0)] = 1.0  # the intended stiffening
    u[(t > 5.0) & (t < 5.05)] = 0.45  # dip inside the hysteresis band: not a new change
    u[(t > 5.5) & (t < 5.6)] = 0.1  # full drop and rise inside the hold: spurious
    k = tb.K_LOW + (tb.K_HIGH - tb.K_LOW) * u
    rises = tb.schmitt_rises(u)
    np.testing.assert_allclose(t[rises], [1.01, 4.01, 5.6], atol=1e-9)
    assert tb.spurious_changes(t, k, t_on=4.0, t_off=6.0) == 2
    assert tb.reaction_delay(t, k, 3.9) == pytest.approx(0.11)
    assert tb.reaction_delay(t, np.full_like(t, tb.K_LOW), 3.9) is None


def test_joint_stiffness_is_eq23_with_rotation_and_clamp() -> None:
    J = np.random.default_rng(0).normal(size=(6, 7)) * 0.3
    k = tb.joint_stiffness(J, 1000.0)
    K = np.diag([tb.K_LOW, tb.K_LOW, 1000.0])
    brute = np.array([J[:3, i] @ K @ J[:3, i] + tb.K_ROT * J[3:, i] @ J[3:, i] for i in range(7)])
    np.testing.assert_allclose(k, np.clip(brute, tb.LIMITS.k_min, tb.LIMITS.k_max))


def test_bad_input_names_it(tmp_path: Path) -> None:
    x = np.zeros((400, 8))
    with pytest.raises(ValueError, match="sampling rate fs = 30.0 Hz is below"):
        tb.amplitude(x, 30.0)
    with pytest.raises(ValueError, match=r"shape \(T, 8\)"):
        tb.amplitude(np.zeros((400, 7)), 200.0)
    (tmp_path / "s").mkdir()
    for name in ("0.txt", "7.txt"):
        (tmp_path / "s" / name).write_text("1,2,3,4,5,6,7,0\n" * 5)
    with pytest.raises(ValueError, match="7.txt: row 1 has 8 columns, expected 9"):
        tb.MyoOperator(tmp_path, ("s",))


def test_stiff_button_and_path() -> None:
    task = tb.estop_task()
    assert task.trigger_force == 40.0 and task.spring_preload == 10.5
    # the constant-low press cannot reach the preload, the high one commands 1.5x the trigger
    assert tb.K_LOW * tb.press_depth() < task.spring_preload
    assert tb.K_HIGH * tb.press_depth() == pytest.approx(1.5 * task.trigger_force)
    tk, Q, t_c = tb._path()
    assert t_c == pytest.approx(tb.HEIGHT / tb.SPEED)


@pytest.mark.skipif(not MYO.is_dir(), reason="real Myo data not found")
def test_quick_run_low_fails_fsm_succeeds(tmp_path: Path) -> None:
    res = tb.run_study(tb.Config(trials=4, jobs=2, quick=True, out=tmp_path))
    c = res["conditions"]
    for src in tb.SOURCES:
        assert c[f"fsm/{src}"]["success_ci95"][0] > c["low"]["success_ci95"][1]
        assert c[f"fsm/{src}"]["trials"] == 4
    assert c["high"]["success_rate"] == 1.0
    for name in ("results.json", "table_conditions.csv", "table_trials.csv", "metrics.png"):
        assert (tmp_path / name).is_file()
    data = json.loads((tmp_path / "results.json").read_text())
    assert {t["scenario"] for t in data["per_trial"]} == set(tb.SCENARIOS)
    rows = (tmp_path / "table_trials.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 * (2 + 2 * len(tb.SOURCES))
