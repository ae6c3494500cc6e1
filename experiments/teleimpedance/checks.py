"""The tele-impedance study's two checks beside its conditions: the simulated vision
estimator's scores against the true states (:func:`estimator_check`) and the friction creep
of a late grip on the nominal task (:func:`creep_check`). Moved out of
:mod:`experiments.teleimpedance.study` unchanged (that module re-exports the names).
"""

from __future__ import annotations

import numpy as np

from experiments.teleimpedance import commands as C
from experiments.teleimpedance import operator as O
from experiments.teleimpedance import robot as R
from hsmmgmr.emg.state_observer import (
    SEED000_STATIC_SCORES,
    SEED000_TEMPORAL_SCORES,
    empirical_scores,
)


def estimator_check(results: list[dict]) -> dict:
    """Scores of the simulated vision predictions against the true states they describe,
    pooled over the study's trials, per source (beside the seed's tables: recall should match
    up to sampling; precision and F1 depend on how often each class occurs, which differs)."""
    out = {}
    for src in O.SOURCES:
        vs = [r["vision"] for r in results if r["source"] == src]
        if not vs:
            continue
        cat = {k: np.concatenate([v[k] for v in vs]) for k in vs[0]}
        out[src] = {
            "static": empirical_scores(cat["true_activated"], cat["activated"], (False, True)),
            "temporal": empirical_scores(cat["true_temporal"], cat["temporal"], (-1, 0, 1)),
        }
    out["seed"] = {"static": SEED000_STATIC_SCORES, "temporal": SEED000_TEMPORAL_SCORES}
    return out


#: The creep check's command: low stiffness until this long after the nominal contact, then
#: the FSM's 0.3 s ramp to K_HIGH, held until CREEP_HOLD_S after the contact (a 'late' grip).
CREEP_STIFFEN_AFTER_S = 0.75
CREEP_HOLD_S = 3.0


def creep_check() -> dict:
    """The nominal task (40 N e-stop, 2 cm, 5 cm/s) pressed by a late grip (the probe stalls on
    the cap at low stiffness, then the stiffness ramps up while it touches), with the first
    version's press (``joint``) and the study's (``cartesian``), each with MuJoCo's soft
    friction (the first version's physics) and with noslip: normal and lateral contact force
    and the probe's x every 0.25 s from the ramp's end."""
    params = R.nominal_task_params()
    t_c = params.contact_time
    dur = t_c + CREEP_HOLD_S + 0.5
    t = np.arange(int(round(dur * O.EMG_FS))) / O.EMG_FS
    u = np.clip((t - (t_c + CREEP_STIFFEN_AFTER_S)) / C.FSM_RAMP_S, 0.0, 1.0)
    k_z = R.K_LOW + (R.K_HIGH - R.K_LOW) * u * u * (3 - 2 * u)  # the FSM's smoothstep ramp
    k_z[t >= t_c + CREEP_HOLD_S] = R.K_LOW
    t_high = t_c + CREEP_STIFFEN_AFTER_S + C.FSM_RAMP_S
    grid = np.arange(t_high, t_c + CREEP_HOLD_S - 1e-9, 0.25)
    out = {"k_high_from_s": t_high, "k_low_from_s": t_c + CREEP_HOLD_S}
    variants = [
        (f"{press}_press/{fr}", press, fr == "noslip")
        for press in ("joint", "cartesian")
        for fr in ("soft_friction", "noslip")
    ]
    for name, press, noslip in variants:
        log, _ = R.run_rollout(params, k_z, O.EMG_FS, dur, noslip=noslip, press=press)
        idx = np.searchsorted(log.time, grid)
        f = log.contact_force[idx]
        normal, lateral = -f[:, 2], np.linalg.norm(f[:, :2], axis=1)
        x = 1e3 * log.ee_pos[idx, 0]
        out[name] = {
            "success": bool(log.success),
            "trigger_time_s": log.events.get("trigger_time"),
            "t_s": grid,
            "normal_n": normal,
            "lateral_n": lateral,
            "probe_x_mm": x,
            "lateral_over_normal_at_high": float(lateral[0] / normal[0]),
            "normal_rise_n": float(normal[-1] - normal[0]),
            "probe_slide_mm": float(abs(x[-1] - x[0])),
        }
    out["friction_coefficient"] = 0.5  # the cap's (MuJoCo takes the larger of cap 0.5, tip 0.2)
    return out
