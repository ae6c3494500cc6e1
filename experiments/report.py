"""Results of the study: aggregation over trials, results.json, CSV tables, printed tables.

``results.json`` schema (one file per task)::

    {"task": "button" | "box",
     "settings": {...},                       # seeds, trials, K, preset, versions
     "paper": {...},                          # the paper's values for this task
     "demonstrations": {"scc": ..., ...},     # the same statistics on the demonstrations
     "conditions": {
        "<name>": {"trials": int, "successes": int, "success_rate": float,
                   "success_ci95": [lo, hi],                 # Wilson score interval
                   "scc": float | null,                      # null: stiffness constant
                   "scc_per_joint": [7 floats | null],
                   "rmse_position_m": float, "rmse_position_3d_m": float,
                   "rmse_stiffness_nm_per_rad": float,       # paper's joint (elbow)
                   "rmse_stiffness_all_joints_nm_per_rad": float,
                   "rmse_force_n": float, "peak_force_n": float, "peak_force_max_n": float,
                   "mean_free_motion_stiffness": float,      # Nm/rad, mean over joints
                   "description": str, "per_trial": [...]}}}

Every per-condition number is the mean over trials of the per-trial value (the peak force
also as the maximum over trials), NaN-free: a statistic that is undefined (SCC of a constant
stiffness) is written as ``null``.
"""

from __future__ import annotations

import csv
import json
import math
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from experiments.common import wilson_interval
from hsmmgmr._atomic import atomic_write

#: The paper's values (main paper, section III; tables I and II).
PAPER = {
    "button": {
        "success": {"1": False, "2a": False, "2b": False, "3": True, "4": True},
        "scc": {"2a": 0.9102, "2b": 0.9380, "3": 0.9609},
    },
    "box": {
        "success": {"3": True},
        # Table II: RMSE of the proposed reproduction against the demonstrations
        "rmse_position_m": {"3": 0.0156},
        "rmse_stiffness_nm_per_rad": {"3": 3.230},
        "rmse_force_n": {"3": 2.425},
        # Text: SCC between position and stiffness of joint E1 in the box task
        "scc_elbow": {"3": 0.85},
    },
}

#: Where the printed summary sends a reader when a result contradicts the paper.
DISAGREEMENT_DOC = (
    "docs/experiments.md, section 'Reading the results', 'What it does not reproduce'"
)

#: Short descriptions of the condition codes for the legends under the tables and in the
#: figures (the full ones are the "description" of each condition in results.json).
SHORT = {
    "1": "replay under position control",
    "const": "constant mean stiffness",
    "2a": "DMP stiffness in time",
    "2b": "GMM stiffness in time",
    "3": "HSMM stiffness from posture (proposed)",
    "4": "3 on the perturbed scene",
    "high": "constant K_max",
}
#: What condition 4's perturbed scene is, per task.
PERTURBATION = {"button": "button 5 mm lower", "box": "box 2 cm closer"}
#: The variants' codes and descriptions, in the order of the legends.
VARIANTS = {
    "1xN": "1 at N x the gains",
    "-low": "button 5 mm lower",
    "-lqt": "the tracking reproduction (predicted states + receding-horizon LQT) for eq. 20",
    "-hold": "end-effector held 0.5-1.5 s",
}
#: Significant digits of the floats written to results.json and the CSV tables (a measured
#: statistic of 20-40 trials has far fewer meaningful digits; integers stay exact).
SIGNIFICANT_DIGITS = 6


def short_description(name: str, task: str = "button") -> str:
    """A few words on a condition code (``"3"``, ``"1x3-low"``, ``"2a-hold"``, ...)."""
    base, _, suffix = name.partition("-")
    if base.startswith("1x"):
        text = f"1 at {base[2:]}x the gains"
    elif base == "4":
        text = f"3, {PERTURBATION.get(task, 'scene perturbed')}"
    else:
        text = SHORT.get(base, base)
    for part in suffix.split("-") if suffix else ():
        if "-" + part in VARIANTS:
            text += ", " + VARIANTS["-" + part]
    return text


def legend_entries(names: Sequence[str], task: str = "button") -> list[tuple[str, str]]:
    """``(code, description)`` for the codes in ``names``: every base condition once, then one
    entry per kind of variant (gain sweep ``1xN``, ``-low``, ``-hold``) instead of one per
    variant."""
    out: list[tuple[str, str]] = []
    kinds: set[str] = set()
    for n in names:
        base, _, suffix = n.partition("-")
        if base.startswith("1x"):
            kinds.add("1xN")
        elif base not in {code for code, _ in out}:
            out.append((base, short_description(base, task)))
        for part in suffix.split("-") if suffix else ():
            kinds.add("-" + part)
    return out + [(k, v) for k, v in VARIANTS.items() if k in kinds]


def legend_text(names: Sequence[str], task: str = "button", width: int = 110) -> str:
    """One legend line (wrapped at ``width``) explaining the condition codes in ``names``."""
    body = "; ".join(f"{code} = {text}" for code, text in legend_entries(names, task))
    return textwrap.fill(
        "conditions: " + body, width=width, initial_indent="   ", subsequent_indent="     "
    )


def disagreements(results: Mapping) -> list[str]:
    """Results that contradict the paper, one sentence each (empty when none does).

    Checked: the paper's success/failure of a condition against a majority of our trials
    (a rate of exactly 0.5 contradicts either), and table I's ordering (the proposed
    condition 3 has the highest SCC of 2a, 2b and 3 on the paper's joint).
    """
    task = results["task"]
    paper = PAPER.get(task, {})
    conds = results["conditions"]
    out = []
    for name, ok in paper.get("success", {}).items():
        c = conds.get(name)
        if c is None:
            continue
        rate = c["success_rate"]
        if (ok and rate <= 0.5) or (not ok and rate >= 0.5):
            out.append(
                f"condition {name} ({short_description(name, task)}): the paper reports "
                f"{'success' if ok else 'failure'}, here {c['successes']}/{c['trials']} "
                "trials succeed"
            )
    scc = {
        n: conds[n].get("scc_paper_joint")
        for n in paper.get("scc", {})
        if n in conds and conds[n].get("scc_paper_joint") is not None
    }
    if "3" in scc and len(scc) > 1:
        best = max(scc, key=lambda n: scc[n])
        if best != "3":
            out.append(
                f"table I: condition {best}'s SCC on the paper's joint ({scc[best]:.4f}) is "
                f"above condition 3's ({scc['3']:.4f}); in the paper 3 has the highest"
            )
    return out


TRIAL_KEYS = (
    "scc",
    "scc_paper_joint",
    "rmse_position_m",
    "rmse_position_3d_m",
    "rmse_stiffness_nm_per_rad",
    "rmse_stiffness_all_joints_nm_per_rad",
    "rmse_force_n",
    "rmse_position_dtw_m",
    "rmse_stiffness_dtw_nm_per_rad",
    "rmse_force_dtw_n",
    "peak_force_n",
    "mean_free_motion_stiffness",
    "mean_contact_stiffness",
    "max_excursion_m",
    "phase_lag_s",
    "motion_window_s",
    "scc_paper_joint_motion",
)


def _finite_or_none(x) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _nanmean_or_none(values: Sequence) -> float | None:
    v = np.array([np.nan if x is None else float(x) for x in values], dtype=np.float64)
    if v.size == 0 or not np.any(np.isfinite(v)):
        return None
    return float(np.nanmean(v))


def aggregate_condition(trials: Sequence[Mapping], description: str = "") -> dict:
    """Aggregate per-trial statistics of one condition.

    Parameters
    ----------
    trials : one mapping per trial with ``success`` (bool), the :data:`TRIAL_KEYS` (float or
        None/NaN) and ``scc_per_joint`` ((J,) floats, NaN allowed).
    description : what the condition is (written into results.json).

    Returns
    -------
    dict of the results.json condition entry.
    """
    if len(trials) == 0:
        raise ValueError("a condition needs at least one trial")
    n = len(trials)
    s = int(sum(bool(t["success"]) for t in trials))
    lo, hi = wilson_interval(s, n)
    out: dict = {
        "description": description,
        "trials": n,
        "successes": s,
        "success_rate": s / n,
        "success_ci95": [lo, hi],
    }
    for key in TRIAL_KEYS:
        out[key] = _nanmean_or_none([t.get(key) for t in trials])
    out["peak_force_max_n"] = _finite_or_none(max((t.get("peak_force_n") or 0.0) for t in trials))
    out["max_excursion_max_m"] = _finite_or_none(
        max((t.get("max_excursion_m") or 0.0) for t in trials)
    )
    out["trials_beyond_5cm"] = int(sum((t.get("max_excursion_m") or 0.0) > 0.05 for t in trials))
    rho = np.array(
        [[np.nan if r is None else r for r in t["scc_per_joint"]] for t in trials], dtype=float
    )
    with np.errstate(all="ignore"):
        mean_rho = [
            _finite_or_none(np.nanmean(col)) if np.any(np.isfinite(col)) else None for col in rho.T
        ]
    out["scc_per_joint"] = mean_rho
    out["per_trial"] = [_clean(dict(t)) for t in trials]
    return out


def _clean(obj):
    """Make an object JSON-safe: numpy -> python, NaN/inf -> None."""
    if isinstance(obj, Mapping):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_clean(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _finite_or_none(obj)
    return obj


def round_floats(obj, digits: int = SIGNIFICANT_DIGITS):
    """A copy of a JSON-like object with every float rounded to ``digits`` significant digits
    (``0.010000000000000009`` -> ``0.01``); ints, bools, strings and None unchanged."""
    if isinstance(obj, Mapping):
        return {k: round_floats(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [round_floats(v, digits) for v in obj]
    if isinstance(obj, float) and math.isfinite(obj):
        return float(f"{obj:.{digits}g}")
    return obj


def _trial_row(name: str, index: int, trial: Mapping) -> dict:
    """A table_trials.csv row: the study seed and the trial index as integer columns (a trial's
    scene is drawn from ``numpy.random.default_rng([seed, 7919, trial])``)."""
    row = {**trial, "condition": name}
    seed = trial.get("seed")
    if isinstance(seed, (list, tuple)):
        row["seed"] = seed[0]
    row["trial"] = trial.get("trial", index)
    return row


def write_results(out_dir: str | Path, results: Mapping) -> dict[str, Path]:
    """Write ``results.json`` and the CSV tables into ``out_dir``; returns the paths.

    Floats are rounded to :data:`SIGNIFICANT_DIGITS` significant digits in both (the
    statistics themselves are not changed: rounding happens on writing only).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    clean = round_floats(_clean(results))
    paths = {"json": out_dir / "results.json"}
    # each file replaced atomically: an interrupted write keeps the previous results
    with atomic_write(paths["json"], "w") as fh:
        json.dump(clean, fh, indent=1, allow_nan=False)
    paths["summary_csv"] = out_dir / "table_conditions.csv"
    rows = summary_rows(clean)
    with atomic_write(paths["summary_csv"], "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    paths["trials_csv"] = out_dir / "table_trials.csv"
    with atomic_write(paths["trials_csv"], "w", newline="") as fh:
        keys = ["condition", "seed", "trial", "success", *TRIAL_KEYS]
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for name, c in clean["conditions"].items():
            for i, t in enumerate(c["per_trial"]):
                w.writerow(_trial_row(name, i, t))
    return paths


SUMMARY_COLUMNS = [
    "condition",
    "trials",
    "success_rate",
    "ci95_lo",
    "ci95_hi",
    "paper_success",
    "scc",
    "scc_paper_joint",
    "paper_scc",
    "rmse_position_m",
    "paper_rmse_position_m",
    "rmse_stiffness_nm_per_rad",
    "paper_rmse_stiffness_nm_per_rad",
    "rmse_force_n",
    "paper_rmse_force_n",
    "rmse_position_dtw_m",
    "rmse_stiffness_dtw_nm_per_rad",
    "rmse_force_dtw_n",
    "peak_force_n",
    "mean_free_motion_stiffness",
    "mean_contact_stiffness",
]


def summary_rows(results: Mapping) -> list[dict]:
    """One row per condition: our values beside the paper's (empty where it has none)."""
    task = results["task"]
    paper = PAPER.get(task, {})
    rows = []
    for name, c in results["conditions"].items():
        ps = paper.get("success", {}).get(name)
        rows.append(
            {
                "condition": name,
                "trials": c["trials"],
                "success_rate": c["success_rate"],
                "ci95_lo": c["success_ci95"][0],
                "ci95_hi": c["success_ci95"][1],
                "paper_success": "" if ps is None else ("yes" if ps else "no"),
                "scc": c["scc"],
                "scc_paper_joint": c.get("scc_paper_joint"),
                # table I's values (button) or the text's elbow value (box): both are the
                # SCC of the paper's joint, the "jN" column
                "paper_scc": paper.get("scc", paper.get("scc_elbow", {})).get(name, ""),
                "rmse_position_m": c["rmse_position_m"],
                "paper_rmse_position_m": paper.get("rmse_position_m", {}).get(name, ""),
                "rmse_stiffness_nm_per_rad": c["rmse_stiffness_nm_per_rad"],
                "paper_rmse_stiffness_nm_per_rad": paper.get("rmse_stiffness_nm_per_rad", {}).get(
                    name, ""
                ),
                "rmse_force_n": c["rmse_force_n"],
                "paper_rmse_force_n": paper.get("rmse_force_n", {}).get(name, ""),
                "rmse_position_dtw_m": c.get("rmse_position_dtw_m"),
                "rmse_stiffness_dtw_nm_per_rad": c.get("rmse_stiffness_dtw_nm_per_rad"),
                "rmse_force_dtw_n": c.get("rmse_force_dtw_n"),
                "peak_force_n": c["peak_force_n"],
                "mean_free_motion_stiffness": c["mean_free_motion_stiffness"],
                "mean_contact_stiffness": c.get("mean_contact_stiffness"),
            }
        )
    return rows


def _fmt(x, spec: str = ".3f") -> str:
    if x is None or x == "":
        return "-"
    if isinstance(x, str):
        return x
    return format(float(x), spec)


def _has_paper(rows: Sequence[Mapping], key: str) -> bool:
    return any(r[key] not in ("", None) for r in rows)


def format_tables(results: Mapping) -> str:
    """Plain-text tables (success, table I SCC, table II RMSE) with the paper's values.

    A "paper" column is printed only where the paper gives a value for this task; a legend of
    the condition codes follows each table, and a closing note lists the results that
    contradict the paper (:func:`disagreements`) with a pointer to :data:`DISAGREEMENT_DOC`.
    """
    task = results["task"]
    rows = summary_rows(results)
    names = [r["condition"] for r in rows]
    legend = legend_text(names, task)
    paper_ok = _has_paper(rows, "paper_success")
    lines = [f"== {task}: success over randomised trials (95 % Wilson interval) =="]
    lines.append(
        f"{'cond':>8} {'n':>3} {'success':>8} {'95% CI':>15}"
        + (f" {'paper':>6}" if paper_ok else "")
        + f" {'peak F [N]':>10} {'free k':>7} {'contact k':>9}"
    )
    for r in rows:
        ci = f"[{_fmt(r['ci95_lo'], '.2f')}, {_fmt(r['ci95_hi'], '.2f')}]"
        lines.append(
            f"{r['condition']:>8} {r['trials']:>3} {_fmt(r['success_rate'], '.2f'):>8} {ci:>15}"
            + (f" {r['paper_success'] or '-':>6}" if paper_ok else "")
            + f" {_fmt(r['peak_force_n'], '.1f'):>10}"
            f" {_fmt(r['mean_free_motion_stiffness'], '.1f'):>7}"
            f" {_fmt(r['mean_contact_stiffness'], '.1f'):>9}"
        )
    lines += [legend, "   (free k / contact k: mean stiffness [Nm/rad] in free motion / contact)"]
    lines.append("")
    j = results.get("settings", {}).get("stiffness_joint", "?")
    paper_scc = _has_paper(rows, "paper_scc")
    lines.append("== Table I: Spearman correlation (SCC) between joint angles and stiffness ==")
    lines.append("   (all: mean |rho_j| over the joints that move; jN: |rho| of the paper's joint)")
    lines.append(
        f"{'cond':>8} {'all':>8} {'j' + str(j):>8}" + (f" {'paper':>8}" if paper_scc else "")
    )
    demo = results.get("demonstrations", {})
    if demo.get("scc") is not None:
        lines.append(
            f"{'demos':>8} {_fmt(demo['scc'], '.4f'):>8} "
            f"{_fmt(demo.get('scc_paper_joint'), '.4f'):>8}" + (f" {'-':>8}" if paper_scc else "")
        )
    for r in rows:
        lines.append(
            f"{r['condition']:>8} {_fmt(r['scc'], '.4f'):>8} {_fmt(r['scc_paper_joint'], '.4f'):>8}"
            + (f" {_fmt(r['paper_scc'], '.4f'):>8}" if paper_scc else "")
        )
    lines += [legend, "   ('-': constant stiffness, no rank correlation)", ""]
    ax = results.get("settings", {}).get("task_axis", "?")
    paper_rmse = any(
        _has_paper(rows, k)
        for k in ("paper_rmse_position_m", "paper_rmse_stiffness_nm_per_rad", "paper_rmse_force_n")
    )
    lines.append(
        f"== Table II: RMSE against the demonstrations{' (ours | paper)' if paper_rmse else ''}; "
        f"position and force on {ax}, stiffness of joint {j} =="
    )
    lines.append("   absolute time | after DTW alignment on the joint angles")
    if paper_rmse:
        lines.append(
            f"{'cond':>8} {'position [m]':>19} {'stiffness [Nm/rad]':>19} {'force [N]':>17}"
        )
    else:
        lines.append(
            f"{'cond':>8} {'position [m]':>13} {'stiffness [Nm/rad]':>19} {'force [N]':>10}"
        )
    for r in rows:
        if paper_rmse:
            lines.append(
                f"{r['condition']:>8} {_fmt(r['rmse_position_m'], '.4f'):>9} | "
                f"{_fmt(r['paper_rmse_position_m'], '.4f'):>7} "
                f"{_fmt(r['rmse_stiffness_nm_per_rad'], '.3f'):>9} | "
                f"{_fmt(r['paper_rmse_stiffness_nm_per_rad'], '.3f'):>7} "
                f"{_fmt(r['rmse_force_n'], '.3f'):>7} | {_fmt(r['paper_rmse_force_n'], '.3f'):>7}"
            )
            lines.append(
                f"{'dtw':>8} {_fmt(r['rmse_position_dtw_m'], '.4f'):>9}           "
                f"{_fmt(r['rmse_stiffness_dtw_nm_per_rad'], '.3f'):>9}           "
                f"{_fmt(r['rmse_force_dtw_n'], '.3f'):>7}"
            )
        else:
            lines.append(
                f"{r['condition']:>8} {_fmt(r['rmse_position_m'], '.4f'):>13} "
                f"{_fmt(r['rmse_stiffness_nm_per_rad'], '.3f'):>19} "
                f"{_fmt(r['rmse_force_n'], '.3f'):>10}"
            )
            lines.append(
                f"{'dtw':>8} {_fmt(r['rmse_position_dtw_m'], '.4f'):>13} "
                f"{_fmt(r['rmse_stiffness_dtw_nm_per_rad'], '.3f'):>19} "
                f"{_fmt(r['rmse_force_dtw_n'], '.3f'):>10}"
            )
    lines.append(legend)
    if not paper_rmse:
        lines.append("   (the paper gives no table II values for this task)")
    diff = disagreements(results)
    if diff:
        lines.append("")
        quick = results.get("settings", {}).get("quick")
        lines.append(
            f"== Differs from the paper ({len(diff)})"
            + (" - a --quick smoke run, too small to compare ==" if quick else " ==")
        )
        lines += [f" - {d}" for d in diff]
        lines.append(f"   Why, measured: {DISAGREEMENT_DOC}.")
    if results.get("partial"):
        lines.append("")
        lines.append(
            "   PARTIAL RESULTS: the study was interrupted; the tables hold the trials done."
        )
    return "\n".join(lines)


def markdown_summary(results: Mapping) -> str:
    """Markdown tables of one results.json (docs/experiments.md is written from these):
    per condition success (Wilson CI), fragile success, SCC (all / paper joint), stiffness
    placement with 95 % t-intervals, position RMSE, peak force, excursion; then the paired
    exact tests."""
    j = results.get("settings", {}).get("stiffness_joint", "?")
    lines = [
        f"| condition | n | success [95 % CI] | fragile | SCC all | SCC j{j} | contact ticks "
        f"stiff | free ticks stiff | contact k j{j} [Nm/rad] | pos RMSE [m] | peak F [N] | "
        f"max excursion [m] | largest / > 5 cm | phase lag [s] | SCC j{j} motion |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def ci(p):
        if p is None or p.get("mean") is None:
            return "-"
        return f"{p['mean']:.2f} [{p['ci95'][0]:.2f}, {p['ci95'][1]:.2f}]"

    for name, c in results["conditions"].items():
        pl = c.get("placement", {})
        lo, hi = c["success_ci95"]
        fr = c.get("fragile_success_rate")
        lines.append(
            f"| {name} | {c['trials']} | {c['success_rate']:.2f} [{lo:.2f}, {hi:.2f}] | "
            f"{_fmt(fr, '.2f')} | {_fmt(c['scc'], '.2f')} | {_fmt(c.get('scc_paper_joint'), '.2f')}"
            f" | {ci(pl.get('contact_stiff_share'))} | {ci(pl.get('free_stiff_share'))} | "
            f"{ci(pl.get('mean_contact_stiffness_paper_joint'))} | "
            f"{_fmt(c['rmse_position_m'], '.4f')} | {_fmt(c['peak_force_n'], '.1f')} | "
            f"{_fmt(c.get('max_excursion_m'), '.3f')} | "
            f"{_fmt(c.get('max_excursion_max_m'), '.3f')} / {c.get('trials_beyond_5cm', '-')} | "
            f"{_fmt(c.get('phase_lag_s'), '.2f')} | "
            f"{_fmt(c.get('scc_paper_joint_motion'), '.2f')} |"
        )
    tests = results.get("paired_tests") or []
    if tests:
        lines += [
            "",
            "| paired test | outcome | rate a | rate b | a only | b only | exact p | per seed "
            "(a vs b) | replicates |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for t in tests:
            seeds = "; ".join(
                f"s{s['seed']}: {s['rate_a']:.2f} vs {s['rate_b']:.2f}" for s in t["per_seed"]
            )
            lines.append(
                f"| {t['a']} vs {t['b']} | {t['key']} | {t['rate_a']:.2f} | {t['rate_b']:.2f} | "
                f"{t['a_only']} | {t['b_only']} | {t['p']:.3g} | {seeds} | "
                f"{'yes' if t['replicates'] else 'no'} |"
            )
    return "\n".join(lines)
