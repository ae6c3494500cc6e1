"""End to end: the --quick studies, run as a user runs them (``python -m ...`` in a subprocess).

Each check is one the study could get wrong: the printed tables, results.json and the CSV tables
must tell the same story; the aggregates must be the statistics of the per-trial values; the
stiffness a condition commands must be the one the study says it runs; the mechanisms the
paper's claims rest on (condition 3 places its stiffness by posture, the hold changes the
timing, position control does not generalise to the lowered button) must show; and
``--jobs 2`` must give the results of ``--jobs 1``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from experiments.common import mcnemar_exact, wilson_interval

ROOT = Path(__file__).resolve().parents[2]
CONDITIONS = ("1", "const", "2a", "2b", "3", "4", "high", "3-hold")
# settings and timings that may differ between two runs of the same study
RUN_ONLY = {"timings", "figures"}
# results.json holds 6 significant digits (experiments.report.SIGNIFICANT_DIGITS)
REL = 1e-5


def run_study(module: str, out: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-m", module, "--quick", "--out", str(out), *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


@pytest.fixture(scope="module")
def button_runs(tmp_path_factory):
    """The button --quick study with two worker processes and with one (same seed)."""
    base = tmp_path_factory.mktemp("button")
    runs = {}
    for jobs in ("2", "1"):
        out = base / f"jobs{jobs}"
        extra = () if jobs == "2" else ("--no-figures",)
        proc = run_study("experiments.button_press", out, "--jobs", jobs, *extra)
        runs[jobs] = (out, proc.stdout, json.loads((out / "results.json").read_text()))
    return runs


def _success_table(stdout: str) -> dict[str, tuple[int, float, float, float]]:
    """{condition: (n, rate, lo, hi)} parsed from the printed success table."""
    block = stdout.split("success over randomised trials")[1].split("conditions:")[0]
    rows = {}
    for line in block.splitlines():
        m = re.match(r"^\s*(\S+)\s+(\d+)\s+([\d.]+)\s+\[([\d.]+), ([\d.]+)\]", line)
        if m:
            rows[m.group(1)] = (int(m.group(2)), *(float(m.group(i)) for i in (3, 4, 5)))
    return rows


def check_consistency(out: Path, stdout: str) -> dict:
    """results.json, table_conditions.csv, table_trials.csv and the printed table agree."""
    res = json.loads((out / "results.json").read_text())
    assert res["partial"] is False
    conds = res["conditions"]
    assert set(CONDITIONS) <= set(conds)
    printed = _success_table(stdout)
    assert list(printed) == list(conds)
    summary = {r["condition"]: r for r in csv.DictReader(open(out / "table_conditions.csv"))}
    assert list(summary) == list(conds)
    trials = list(csv.DictReader(open(out / "table_trials.csv")))
    for name, c in conds.items():
        per = c["per_trial"]
        n, s = len(per), sum(bool(t["success"]) for t in per)
        assert c["trials"] == n == res["settings"]["trials"] * len(res["settings"]["seeds"])
        assert c["successes"] == s and c["success_rate"] == pytest.approx(s / n, rel=REL)
        assert c["success_ci95"] == pytest.approx(list(wilson_interval(s, n)), rel=REL)
        # the printed row is this condition's, to the printed precision
        pn, rate, lo, hi = printed[name]
        assert pn == n and abs(rate - s / n) <= 0.005
        assert abs(lo - c["success_ci95"][0]) <= 0.005 and abs(hi - c["success_ci95"][1]) <= 0.005
        row = summary[name]
        assert int(row["trials"]) == n
        assert float(row["success_rate"]) == pytest.approx(s / n, rel=REL)
        # aggregates are the statistics of the per-trial values
        for key in ("rmse_position_m", "rmse_force_n", "peak_force_n", "max_excursion_m"):
            assert c[key] == pytest.approx(np.mean([t[key] for t in per]), rel=REL), key
        assert c["peak_force_max_n"] == pytest.approx(max(t["peak_force_n"] for t in per), rel=REL)
        assert float(row["rmse_position_m"]) == pytest.approx(c["rmse_position_m"], rel=1e-12)
        # one CSV row per trial, with integer seed and trial columns
        rows = [r for r in trials if r["condition"] == name]
        assert [(int(r["seed"]), int(r["trial"])) for r in rows] == [
            (t["seed"][0], t["trial"]) for t in per
        ]
        assert [r["success"] == "True" for r in rows] == [t["success"] for t in per]
    for t in res["paired_tests"]:
        a = [x[t["key"]] for x in conds[t["a"]]["per_trial"]]
        b = [x[t["key"]] for x in conds[t["b"]]["per_trial"]]
        n01, n10, p = mcnemar_exact(a, b)
        assert (t["a_only"], t["b_only"]) == (n01, n10) and t["p"] == pytest.approx(p, rel=REL)
    return res


def check_commanded_stiffness(res: dict) -> None:
    """Constant-stiffness conditions run the stiffness the settings say (measured in rollouts)."""
    conds, st = res["conditions"], res["settings"]
    k_franka = float(np.mean(st["libfranka_k"]))
    for name, gain in (("1", 1), ("1x3", 3), ("1x10", 10), ("1-low", 1)):
        if name in conds:
            assert conds[name]["mean_free_motion_stiffness"] == pytest.approx(
                gain * k_franka, rel=REL
            )
    assert conds["high"]["mean_free_motion_stiffness"] == pytest.approx(
        float(np.mean(st["high_stiffness"])), rel=REL
    )
    for name in ("1", "const", "high"):
        assert conds[name]["scc"] is None  # constant stiffness: no rank correlation
    # the stiff reference is stiffer in free motion than the proposed method
    assert conds["high"]["mean_free_motion_stiffness"] > conds["3"]["mean_free_motion_stiffness"]


def test_button_quick(button_runs):
    out, stdout, res = button_runs["2"]
    res = check_consistency(out, stdout)
    assert res["settings"]["quick"] is True and res["settings"]["jobs"] == 2
    check_commanded_stiffness(res)
    conds = res["conditions"]
    # table I's claim, which the study reproduces: stiffness placed by posture (3) follows
    # the paper's joint more closely than stiffness placed by time (2a DMP, 2b GMM)
    scc = {c: conds[c]["scc_paper_joint"] for c in ("2a", "2b", "3")}
    assert scc["3"] > max(scc["2a"], scc["2b"]), scc
    # the hold really holds the end-effector: the reproduction's timing departs from the demos
    assert conds["3-hold"]["rmse_position_m"] > conds["3"]["rmse_position_m"]
    assert all(0.5 <= t["hold_s"][1] <= 1.5 for t in conds["3-hold"]["per_trial"])
    # condition 1's sweep: stiffer position control presses the nominal button harder, and the
    # replayed path never reaches the button 5 mm lower, at any gain
    peak = {c: conds[c]["peak_force_n"] for c in ("1", "1x3", "1x10", "1-low", "1x3-low")}
    assert peak["1"] < peak["1x3"] < peak["1x10"], peak
    assert peak["1-low"] == 0.0 and peak["1x3-low"] == 0.0
    assert conds["1x10-low"]["successes"] == 0
    # the study's safety nets are off and never reported as acting
    for c in ("2a", "2b", "3", "4"):
        for t in conds[c]["per_trial"]:
            assert t["speed_clipped_steps"] == 0 and t["joint_bounded_calls"] == 0
    for f in res["figures"]:
        assert (out / f).stat().st_size > 1000
    assert (out / "skill.npz").exists() and (out / "demos" / "calibration_mvc.csv").exists()
    # the paper's table I values are printed in the SCC table next to the matching rows
    table1 = stdout.split("Table I")[1].split("conditions:")[0]
    assert re.search(r"^\s+3\s+\S+\s+\S+\s+0\.9609$", table1, re.M)
    assert re.search(r"^\s+2a\s+\S+\s+\S+\s+0\.9102$", table1, re.M)


def _comparable(res: dict) -> dict:
    out = {k: v for k, v in res.items() if k not in RUN_ONLY}
    out["settings"] = {k: v for k, v in res["settings"].items() if k != "jobs"}
    return out


def test_jobs_2_gives_the_results_of_jobs_1(button_runs):
    (out2, _, r2), (out1, _, r1) = button_runs["2"], button_runs["1"]
    assert (r2["settings"]["jobs"], r1["settings"]["jobs"]) == (2, 1)
    a, b = _comparable(r2), _comparable(r1)
    for name in a["conditions"]:
        assert a["conditions"][name] == b["conditions"][name], name
    assert a == b
    assert (out2 / "table_trials.csv").read_text() == (out1 / "table_trials.csv").read_text()


@pytest.mark.slow
def _check_table_writer(button_json: Path, box_json: Path, tmp: Path) -> None:
    """docs/make_experiment_tables.py on two studies' results.json: it rewrites exactly the
    four BEGIN/END TABLES blocks of a copy of docs/experiments.md (run line with the commit,
    the paper's rows without the tracker's, the tracking rows with their paired tests), leaves
    the rest of the page as it was, and refuses swapped files (exit 2)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("mt", ROOT / "docs" / "make_experiment_tables.py")
    mt = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mt)
    doc = tmp / "experiments.md"
    text = (ROOT / "docs" / "experiments.md").read_text()
    doc.write_text(text)
    args = [str(button_json), str(box_json), "--doc", str(doc), "--commit", "abc1234"]
    assert mt.main([*args, "--machine", "test VM"]) == 0
    new = doc.read_text()
    pat = re.compile(r"<!-- BEGIN TABLES (\S+) -->\n(.*?)\n<!-- END TABLES \1 -->", re.S)
    blocks = dict(pat.findall(new))
    assert sorted(blocks) == ["box-paper", "box-tracking", "button-paper", "button-tracking"]
    for tag, body in blocks.items():
        assert "Run: commit abc1234, test VM." in body, tag
        rows = [ln.split("|")[1].strip() for ln in body.splitlines() if ln.startswith("| ")]
        if tag.endswith("paper"):
            assert "3" in rows and not any("lqt" in r for r in rows), (tag, rows)
        else:
            assert "3-lqt" in rows and "3" in rows, (tag, rows)
    assert pat.sub("", new) == pat.sub("", text)  # nothing outside the blocks changed
    assert mt.main([*args, "--machine", "test VM", "--check"]) == 0
    assert mt.main([str(box_json), str(button_json), "--doc", str(doc)]) == 2


def test_box_quick(tmp_path, button_runs):
    """The box's --quick run (2 demonstrations, 2 trials, small models; ~10 s) as a user runs
    it: the files, tables and printed rows agree (check_consistency), and the results say
    what the box study claims. Bounds from the task's geometry (BoxTask): the box starts
    0.15 m before a target window 0.10 m wide on y; half that window (5 cm, also the study's
    own "beyond 5 cm" excursion flag) is the tolerance the task grants the box's end."""
    from hsmmgmr.robots.tasks import BoxTask

    proc = run_study("experiments.box_push", tmp_path, "--no-figures")
    res = check_consistency(tmp_path, proc.stdout)
    assert res["task"] == "box"
    check_commanded_stiffness(res)
    st, conds = res["settings"], res["conditions"]
    assert st["quick"] is True and st["n_demos"] == 2 and st["trials"] == 2
    # files: the tables, the skill and its demonstrations; no figure with --no-figures
    for f in ("results.json", "table_conditions.csv", "table_trials.csv", "skill.npz"):
        assert (tmp_path / f).stat().st_size > 100, f
    demos = sorted(p.name for p in (tmp_path / "demos").glob("*.csv"))
    assert demos == ["calibration_mvc.csv", "calibration_rest.csv", "demo_00.csv", "demo_01.csv"]
    assert not list(tmp_path.glob("*.png")) and not res.get("figures")
    # success rates: fractions of the counts, inside their Wilson interval, inside [0, 1]
    for name, c in conds.items():
        lo, hi = c["success_ci95"]
        assert 0.0 <= lo <= c["success_rate"] <= hi <= 1.0, name
        assert c["successes"] == round(c["success_rate"] * c["trials"]), name
    # the paper's box claim: the proposed method (3) pushes the box into the window (at least
    # one of the two trials, so that a rounding flip of one trial on another machine, which
    # the box's sliding contact can produce, does not decide it)
    assert conds["3"]["successes"] >= 1
    assert re.search(r"^\s+3\s+2\s+\S+\s+\[\S+ \S+\]\s+yes\s", proc.stdout, re.M)
    task = BoxTask()
    half_window = 0.5 * (task.target_y[1] - task.target_y[0])
    assert half_window == pytest.approx(0.05)
    demo_peak = res["demonstrations"]["peak_force_max_n"]
    for name, c in conds.items():
        for key in ("rmse_position_m", "rmse_force_n", "rmse_stiffness_nm_per_rad"):
            assert math.isfinite(c[key]) and c[key] > 0, (name, key)
        # the force error is smaller than the demonstrated force itself
        assert c["rmse_force_n"] < demo_peak, name
        # the excursion flag counts the trials beyond 5 cm of every demonstrated position
        beyond = sum(t["max_excursion_m"] > 0.05 for t in c["per_trial"])
        assert c["trials_beyond_5cm"] == beyond, name
        if c["successes"] == c["trials"]:
            # a condition that pushed the box home every time followed the demonstrations
            # along y within the window's tolerance
            assert c["rmse_position_m"] < half_window, name
    # the learned stiffness profiles follow the demonstrated stiffness more closely than the
    # constant mean stiffness does (joint 4, absolute time)
    k_const = conds["const"]["rmse_stiffness_nm_per_rad"]
    for name in ("2a", "2b", "3"):
        assert conds[name]["rmse_stiffness_nm_per_rad"] < k_const, name
    # the paired table: every test names two conditions that ran, its rates are theirs, its
    # per-seed rows are the study's seeds; with 2 paired trials no difference can replicate
    # (the exact McNemar p of at most 2 discordant pairs is >= 0.5)
    tests = res["paired_tests"]
    assert {("3", "2a"), ("3", "2b"), ("3", "const")} <= {(t["a"], t["b"]) for t in tests}
    for t in tests:
        assert t["key"] == "success" and t["a"] in conds and t["b"] in conds
        assert t["rate_a"] == pytest.approx(conds[t["a"]]["success_rate"], rel=REL)
        assert t["rate_b"] == pytest.approx(conds[t["b"]]["success_rate"], rel=REL)
        assert [r["seed"] for r in t["per_seed"]] == st["seeds"]
        assert 0 <= t["a_only"] + t["b_only"] <= st["trials"] * len(st["seeds"])
        assert 0.5 <= t["p"] <= 1.0 and t["replicates"] is False
        if t["a_only"] == t["b_only"] == 0:
            assert t["p"] == 1.0
    # table II: the paper's value printed beside condition 3's own RMSE, and only there
    table2 = proc.stdout.split("Table II")[1]
    row3 = next(ln for ln in table2.splitlines() if re.match(r"^\s+3\s", ln))
    ours = float(row3.split()[1])
    assert ours == pytest.approx(conds["3"]["rmse_position_m"], abs=5e-5)
    assert re.search(r"\|\s+0\.0156 ", row3) and "0.0156" not in table2.replace(row3, "")
    # the docs' table writer on this run and the button's
    _check_table_writer(button_runs["2"][0] / "results.json", tmp_path / "results.json", tmp_path)


def test_cli_arguments(capsys):
    from experiments.button_press import main

    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    with pytest.raises(SystemExit) as e:
        main(["--trials", "0"])
    assert e.value.code == 2
