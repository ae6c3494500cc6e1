"""The study's conditions: from the operator's sEMG to a z-stiffness command (N/m at 200 Hz).

Two observations of the operator's activation states feed the state-based conditions:

- **EMG states** (``threshold``, ``fsm``, ``fsm_stable``): static/temporal states computed
  causally from the operator's EMG at 200 Hz (what a Myo in the loop would give);
- **vision states** (``threshold_vision``, ``fsm_vision``, ``fsm_vision_stable``): the seed's
  estimator, which this study cannot rebuild, as the observation model
  :class:`hsmmgmr.emg.state_observer.VisionStateModel` of the true states (the seed's labels:
  zero-phase amplitude, centred slope window): 10 predictions per second, each describing the
  state 0.2 s earlier, wrong with the per-class rates of the seed's Tables 1-2.

``*_stable`` conditions force the temporal state to "stable" (everything else unchanged): they
measure what the temporal state does. ``raw`` maps the EMG amplitude itself; ``low``/``high``
use no EMG.
"""

from __future__ import annotations

import numpy as np

from experiments.teleimpedance.operator import (
    DELTA_ACT,
    EMG_FS,
    SLOPE_HALF_WINDOW,
    SOURCES,
    MyoOperator,
    OperatorCalibration,
    SynthOperator,
    amplitude,
    amplitude_offline,
    operator_plan,
)
from experiments.teleimpedance.robot import K_HIGH, K_LOW, TaskParams, task_params
from hsmmgmr.emg.state_observer import VisionStateModel
from hsmmgmr.emg.states import STABLE, TeleImpedanceFSM, activation_states

CONDITIONS = (
    "low",
    "high",
    "raw",
    "threshold",
    "fsm",
    "fsm_stable",
    "threshold_vision",
    "fsm_vision",
    "fsm_vision_stable",
)
#: Conditions that use no EMG (one rollout per trial, shared by both sources).
CONSTANT = ("low", "high")
DESCRIPTIONS = {
    "low": "constant low Cartesian stiffness (150 N/m), no EMG",
    "high": "constant high z stiffness (3000 N/m), no EMG",
    "raw": "normalised EMG amplitude -> z stiffness proportionally, no FSM",
    "threshold": "EMG static state: 3000 N/m while activated (n > 0.3), else 150; no FSM",
    "fsm": "EMG static/temporal states -> TeleImpedanceFSM -> z stiffness (seed 000)",
    "fsm_stable": "as fsm with the temporal state forced to 'stable'",
    "threshold_vision": "vision-estimator static state: 3000 N/m while predicted activated",
    "fsm_vision": "vision-estimator states (10 Hz, 0.2 s old, seed's confusion) -> FSM",
    "fsm_vision_stable": "as fsm_vision with the temporal state forced to 'stable'",
}
#: FSM on the 200 Hz EMG states: ramp and confirmation of docs/stiffness.md's real-Myo check;
#: the seed's "activated + increasing" rule confirms in half the time (two states must agree).
FSM_RAMP_S = 0.3
FSM_CONFIRM = 20
FSM_CONFIRM_INCREASING = 10
#: The seed's estimator (defaults of VisionStateModel: 10 Hz, 4-frame clips, 0.2 s latency,
#: confusion from Tables 1-2, independent errors).
VISION = VisionStateModel()
#: FSM on the vision predictions: a level trigger needs two predictions in a row (rejects an
#: isolated wrong prediction, the filtering the seed asks of its FSM); "activated +
#: increasing" acts on one (both states wrong at once: 0.114 x 0.030 = 0.3 % of rest
#: predictions under the seed's confusion, against 11 % for "activated" alone).
VISION_CONFIRM_PREDICTIONS = 2
VISION_CONFIRM_INCREASING_PREDICTIONS = 1


def _fsm(n_confirm: int, n_inc: int) -> TeleImpedanceFSM:
    return TeleImpedanceFSM(
        fs=EMG_FS,
        k_low=K_LOW,
        k_high=K_HIGH,
        ramp_time=FSM_RAMP_S,
        n_confirm=n_confirm,
        n_confirm_increasing=n_inc,
    )


def _threshold(activated: np.ndarray) -> np.ndarray:
    return np.where(np.asarray(activated, bool), K_HIGH, K_LOW)


def stiffness_commands(
    a: np.ndarray,
    a_offline: np.ndarray,
    fs: float,
    cal: OperatorCalibration,
    rng: np.random.Generator,
    vision: VisionStateModel = VISION,
) -> dict:
    """z-stiffness commands (T,) N/m of every EMG condition from the operator's amplitude.

    Parameters
    ----------
    a, a_offline : ndarray, shape (T,)
        Causal amplitude (what the loop sees) and zero-phase amplitude (the seed's labels, the
        true states the vision model observes).
    fs : float
        Rate, Hz.
    cal : OperatorCalibration
    rng : numpy Generator
        Draws the vision model's errors.
    vision : VisionStateModel

    Returns
    -------
    dict with one command per EMG condition of :data:`CONDITIONS`, plus ``activated``,
    ``temporal``, ``n`` (EMG states, normalised amplitude), ``true_activated``,
    ``true_temporal`` (the labels), ``vision_obs`` (the predictions), ``vision_activated``,
    ``vision_temporal`` (held at ``fs``), ``fsm_state`` and ``fsm_vision_state``.
    """
    kw = {"d": SLOPE_HALF_WINDOW, "lo": cal.lo, "hi": cal.hi}
    act, temp, n = activation_states(a, fs, DELTA_ACT, cal.delta, -cal.delta, causal=True, **kw)
    t_act, t_temp, _ = activation_states(
        a_offline, fs, DELTA_ACT, cal.delta, -cal.delta, causal=False, **kw
    )
    obs = vision.observe(t_act, t_temp, fs, rng)
    v_act, v_temp = vision.hold(obs, fs, a.size)
    stable = np.full(a.size, STABLE, dtype=np.int8)
    fsm = _fsm(FSM_CONFIRM, FSM_CONFIRM_INCREASING)
    k_fsm, st = fsm.run(act, temp)
    k_fsm_stable, _ = fsm.run(act, stable)
    vfsm = _fsm(
        vision.confirm_samples(VISION_CONFIRM_PREDICTIONS, fs),
        vision.confirm_samples(VISION_CONFIRM_INCREASING_PREDICTIONS, fs),
    )
    k_vfsm, vst = vfsm.run(v_act, v_temp)
    k_vfsm_stable, _ = vfsm.run(v_act, stable)
    return {
        "raw": K_LOW + (K_HIGH - K_LOW) * np.clip(n, 0.0, 1.0),
        "threshold": _threshold(act),
        "fsm": k_fsm,
        "fsm_stable": k_fsm_stable,
        "threshold_vision": _threshold(v_act),
        "fsm_vision": k_vfsm,
        "fsm_vision_stable": k_vfsm_stable,
        "activated": act,
        "temporal": temp,
        "n": n,
        "true_activated": t_act,
        "true_temporal": t_temp,
        "vision_obs": obs,
        "vision_activated": v_act,
        "vision_temporal": v_temp,
        "fsm_state": st,
        "fsm_vision_state": vst,
    }


_OPS: dict = {}


def operators(seed: int) -> dict:
    """The synthetic operator of ``seed`` and the real Myo sessions (built once per process)."""
    if seed not in _OPS:
        _OPS[seed] = {"synth": SynthOperator(seed), "myo": MyoOperator()}
    return _OPS[seed]


def operator_commands(
    source: str,
    trial: int,
    seed: int,
    vision: VisionStateModel = VISION,
    params: TaskParams | None = None,
) -> dict:
    """Operator EMG of one trial and its stiffness commands (see :func:`stiffness_commands`),
    with ``emg``, ``a``, ``a_offline``, ``plan``, ``params``, ``info`` and ``calibration``.

    ``params``: the trial's task (default: :func:`task_params` of the trial).
    """
    ops = operators(seed)
    params = task_params(trial, seed) if params is None else params
    plan = operator_plan(trial, seed, params)
    if source == "synth":
        emg, info = ops["synth"].timeline(plan, trial)
        cal = ops["synth"].calibration
    elif source == "myo":
        emg, info = ops["myo"].timeline(plan, trial, seed)
        cal = ops["myo"].calibration_of(trial)
    else:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    a = amplitude(emg, EMG_FS)
    a_off = amplitude_offline(emg, EMG_FS)
    rng = np.random.default_rng([seed, 4242, trial, SOURCES.index(source)])
    out = stiffness_commands(a, a_off, EMG_FS, cal, rng, vision)
    out.update(emg=emg, a=a, a_offline=a_off, plan=plan, params=params, info=info, calibration=cal)
    return out
