"""What the study prints and writes: legends, paper columns, the pointer to the documented
disagreements, numbers as numbers, figures, Ctrl-C, default output folders."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from experiments import report
from experiments.common import mcnemar_exact
from experiments.report import aggregate_condition, format_tables, write_results

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}


def _trial(success: bool, i: int, seed: int = 0, x: float = 0.010000000000000009) -> dict:
    return {
        "success": success,
        "trial": i,
        "seed": [seed, 7919, i],
        "scc": 0.5,
        "scc_paper_joint": 0.5 + 0.01 * i,
        "scc_per_joint": [0.5, np.nan],
        **{k: x for k in report.TRIAL_KEYS if k not in ("scc", "scc_paper_joint")},
    }


def _results(task: str, rates: dict[str, int], n: int = 4, scc: dict | None = None) -> dict:
    """results of ``n`` trials per condition, ``rates[c]`` of them successful."""
    conds = {}
    for c, s in rates.items():
        trials = [_trial(i < s, i) for i in range(n)]
        if scc and c in scc:
            for t in trials:
                t["scc_paper_joint"] = scc[c]
        conds[c] = aggregate_condition(trials, c)
    return {
        "task": task,
        "settings": {"stiffness_joint": 2, "task_axis": "z", "quick": False},
        "conditions": conds,
    }


def _section(text: str, title: str) -> str:
    return text.split(title)[1].split("\n\n")[0]


# --------------------------------------------------------------------------- printed tables


def test_every_table_has_a_legend_of_the_codes_present():
    res = _results("button", {"1": 0, "2a": 1, "3": 4, "4": 4, "1x3-low": 0, "3-hold": 3})
    text = format_tables(res)
    for title in ("success over randomised trials", "Table I", "Table II"):
        sec = _section(text, title)
        legend = " ".join(sec.split("conditions:")[1].split())
        for code in ("1 =", "2a =", "3 =", "4 =", "1xN =", "-low =", "-hold ="):
            assert code in legend, (title, code, legend)
        assert "2b =" not in legend and "high =" not in legend  # not in this study
        assert "proposed" in legend and "button 5 mm lower" in legend


def test_box_legend_names_its_own_perturbation():
    text = format_tables(_results("box", {"3": 4, "4": 4}))
    assert "4 = 3, box 2 cm closer" in " ".join(text.split())


def test_table_ii_paper_column_only_where_the_paper_gives_values():
    button = _section(format_tables(_results("button", {"2a": 1, "3": 4})), "Table II")
    rows = [ln for ln in button.splitlines() if re.match(r"^\s+(2a|3|dtw)\s", ln)]
    assert len(rows) == 4 and not any("|" in ln for ln in rows)  # no empty paper columns
    assert "(ours | paper)" not in button
    assert "the paper gives no table II values" in button
    box = _section(format_tables(_results("box", {"2a": 1, "3": 4})), "Table II")
    assert "(ours | paper)" in box
    row3 = next(ln for ln in box.splitlines() if re.match(r"^\s+3\s", ln))
    assert re.search(r"\|\s+0\.0156 .*\|\s+3\.230 .*\|\s+2\.425$", row3), row3
    # Table I: the box's paper joint (E1 -> Panda joint 4) has the text's value
    box1 = _section(format_tables(_results("box", {"3": 4})), "Table I")
    assert re.search(r"^\s+3\s+\S+\s+\S+\s+0\.8500$", box1, re.M)


def test_disagreements_point_to_the_documented_section():
    # the paper: 2a fails, 3 succeeds; here 2a succeeds in 3/4 and 3 in 1/4
    res = _results("button", {"1": 0, "2a": 3, "2b": 0, "3": 1}, scc={"2a": 0.9, "3": 0.8})
    diff = report.disagreements(res)
    assert len(diff) == 3, diff
    assert any("condition 2a" in d and "failure, here 3/4" in d for d in diff)
    assert any("condition 3" in d and "success, here 1/4" in d for d in diff)
    assert any("table I" in d and "2a" in d for d in diff)
    text = format_tables(res)
    assert "Differs from the paper (3)" in text and report.DISAGREEMENT_DOC in text
    # agreement: nothing printed
    ok = _results("button", {"1": 0, "2a": 0, "2b": 1, "3": 4, "4": 3}, scc={"2a": 0.8, "3": 0.9})
    assert report.disagreements(ok) == [] and "Differs" not in format_tables(ok)


def test_the_pointed_section_exists_in_the_docs():
    doc = (ROOT / "docs" / "experiments.md").read_text()
    for name in re.findall(r"'([^']+)'", report.DISAGREEMENT_DOC):
        assert name in doc, name


# --------------------------------------------------------------------------- files


def test_csv_seed_and_trial_are_integer_columns_and_json_floats_rounded(tmp_path):
    res = _results("button", {"3": 2, "1": 0})
    res["conditions"]["3"]["per_trial"][1]["seed"] = [1, 7919, 1]
    res["settings"]["dt_s"] = 0.010000000000000009
    res["settings"]["trials"] = 20
    paths = write_results(tmp_path, res)
    rows = list(csv.DictReader(open(paths["trials_csv"])))
    assert [(r["condition"], r["seed"], r["trial"]) for r in rows[:2]] == [
        ("3", "0", "0"),
        ("3", "1", "1"),
    ]
    text = paths["json"].read_text()
    assert "0.010000000000000009" not in text and "7919" in text
    back = json.loads(text)
    assert back["settings"]["dt_s"] == 0.01 and back["settings"]["trials"] == 20
    assert isinstance(back["settings"]["trials"], int)
    assert back["conditions"]["3"]["rmse_position_m"] == 0.01
    assert "0.010000000000000009" not in paths["trials_csv"].read_text()
    assert "0.010000000000000009" not in paths["summary_csv"].read_text()


def test_round_floats_six_significant_digits():
    got = report.round_floats({"a": [1 / 3, 123456789.0, -2.5e-12], "b": 7, "c": True, "d": None})
    assert got == {"a": [0.333333, 123457000.0, -2.5e-12], "b": 7, "c": True, "d": None}


def test_paired_tests_pair_trials_by_index_when_some_are_missing():
    from experiments.conditions import paired_tests

    rng = np.random.default_rng(3)
    a = [{"trial": i, "success": bool(rng.random() < 0.8)} for i in range(12)]
    b = [{"trial": i, "success": bool(rng.random() < 0.4)} for i in range(12)]
    # the interrupted seed finished trials 0-7 of 'a' and 0-5 of 'b'
    seeds = [
        {"seed": 0, "per_cond": {"a": a, "b": b}},
        {"seed": 1, "per_cond": {"a": a[:8], "b": b[:6]}},
    ]
    (t,) = paired_tests(seeds, [("a", "b")])
    xa = [x["success"] for x in a + a[:6]]
    xb = [x["success"] for x in b + b[:6]]
    assert (t["a_only"], t["b_only"], t["p"]) == mcnemar_exact(xa, xb)
    assert t["per_seed"][1]["rate_a"] == pytest.approx(np.mean(xa[12:]))


# --------------------------------------------------------------------------- figures


def _fake(n_joints: int):
    t = np.linspace(0.0, 3.0, 120)

    def traj(off):
        return np.column_stack([np.sin(t + off + j) for j in range(n_joints)])

    refs = SimpleNamespace(
        time=[t, t],
        q=[traj(0.0), traj(0.1)],
        k=[10 + 5 * traj(0.0), 10 + 5 * traj(0.2)],
        ee_pos=[np.column_stack([t, t, np.cos(t)])] * 2,
        force=[np.zeros((t.size, 3))] * 2,
    )
    examples = {
        c: SimpleNamespace(
            time=t + 1.0,
            q_cmd=traj(0.05),
            q=traj(0.06),
            k=10 + 5 * traj(0.1),
            ee_pos=np.column_stack([t, t, np.cos(t)]),
            contact_force=np.zeros((t.size, 3)),
            force_norm=np.zeros(t.size),
        )
        for c in ("1", "const", "2a", "2b", "3", "4", "high", "1x3-low", "3-hold")
    }
    return refs, examples


def _check_figure(fig) -> None:
    """Every visible panel with two or more labelled lines has a legend, its own or a figure
    legend that names each of its lines (figs. 6, 7 and 9: one legend below the panels); the
    suptitle and the legends lie inside the figure."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    fig_labels = {t.get_text() for leg in fig.legends for t in leg.get_texts()}
    for leg in fig.legends:
        e = leg.get_window_extent(renderer)
        assert box.x0 - 1 <= e.x0 and box.y0 - 1 <= e.y0 and e.x1 <= box.x1 + 1
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        labelled = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
        if len(labelled) >= 2 or ax.patches:
            leg = ax.get_legend()
            if leg is None:
                names = {ln.get_label() for ln in labelled}
                assert names and names <= fig_labels, (ax.get_title(), names, fig_labels)
                continue
            e = leg.get_window_extent(renderer)
            assert e.x1 <= box.x1 + 1 and e.y1 <= box.y1 + 1
    # and no legend over the data of any panel (tests/experiments/test_figures.py's measure)
    from tests.experiments.test_figures import measure

    for leg in measure(fig)["legends"]:
        assert not leg["overlaps"] and leg["inside"], leg
    title = fig._suptitle
    e = title.get_window_extent(renderer)
    assert box.x0 - 1 <= e.x0 and e.x1 <= box.x1 + 1 and e.y1 <= box.y1 + 1, (e, box)


@pytest.mark.parametrize("n_joints", [2, 7])
def test_figures_have_legends_and_unclipped_titles(n_joints):
    import matplotlib.pyplot as plt

    from experiments import figures

    refs, ex = _fake(n_joints)
    figs = [
        figures.joint_angle_figure("button", n_joints, refs, ex["3"]),
        figures.stiffness_figure("button", refs, ex, [1, 0]),
        figures.position_force_figure("button", refs, ex, 2),
    ]
    for fig in figs:
        _check_figure(fig)
        # trial numbering as the console's (0-based)
        assert "trial 0" in fig._suptitle.get_text()
    # fig. 8: one row per condition group, the row's legend on its force panel; condition 4
    # drawn over 3 with another line style and colour, so that 3 stays visible beneath it;
    # the hold conditions in a row of their own
    lines = {ln.get_label(): ln for ln in figs[2].axes[1].get_lines()}
    assert lines["4"].get_linestyle() != lines["3"].get_linestyle()
    conds = [c for c in lines if c != "demonstrations"]
    assert len({lines[c].get_color() for c in conds}) == len(conds)
    assert "3-hold" not in lines
    rows = [ax.get_title(loc="left") for ax in figs[2].axes[::2]]
    assert rows[:3] == ["the paper's conditions", "condition 1's gain sweep", "under the hold"]
    for fig in figs:
        plt.close(fig)


def test_success_figure_explains_every_code():
    import matplotlib.pyplot as plt

    from experiments import figures

    res = _results("button", {"1": 0, "const": 1, "2a": 1, "3": 4, "4": 4, "1x3-low": 0})
    fig = figures.success_figure("button", res)
    _check_figure(fig)
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    for code in ("1:", "const:", "2a:", "3:", "4:", "1xN:", "-low:"):
        assert any(t.startswith(code) for t in texts), (code, texts)
    plt.close(fig)


# --------------------------------------------------------------------------- command line


def test_default_output_folders_are_the_readmes():
    readme = (ROOT / "README.md").read_text()
    for module, folder in (
        ("experiments.button_press", "results/button_press"),
        ("experiments.box_push", "results/box_push"),
    ):
        proc = subprocess.run(
            [sys.executable, "-m", module, "--help"],
            cwd=ROOT,
            env=ENV,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == 0
        assert f"(default: {folder})" in " ".join(proc.stdout.split())
    assert "results/button_press" in readme


def test_interrupt_in_process_keeps_the_finished_rollouts(monkeypatch):
    from experiments import conditions

    calls = []

    def fake_job(job, states=None):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(job)
        return {
            "condition": job["condition"],
            "tag": "t",
            "stats": {"trial": 0, "success": True, "peak_force_n": 0.0},
            "log": None,
        }

    monkeypatch.setattr("experiments.paper.trials._run_job", fake_job)  # _run_jobs' module
    jobs = [{"condition": c} for c in ("1", "2a", "3", "4")]
    with pytest.raises(conditions.StudyInterrupted) as info:
        conditions._run_jobs(jobs, {}, 1, time.perf_counter())
    assert [r["condition"] for r in info.value.done] == ["1", "2a"]


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
def test_ctrl_c_writes_partial_results_and_exits_130(tmp_path):
    out = tmp_path / "study"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "experiments.button_press",
            "--quick",
            "--no-figures",
            "--no-sweep",
            "--jobs",
            "2",
            "--out",
            str(out),
        ],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job
        # A shell without job control starts background jobs with SIGINT ignored, and Python
        # keeps an inherited SIG_IGN (a CI runner may start pytest that way): give the study
        # the disposition of a terminal's foreground job.
        preexec_fn=_default_sigint,
    )
    printed = []
    try:
        for line in proc.stdout:
            printed.append(line)
            if re.search(r"\] trial\s+\d+ ", line):
                # Ctrl-C: SIGINT to the whole group, the workers included
                os.killpg(proc.pid, signal.SIGINT)
                break
        rest, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    printed += rest.splitlines(keepends=True)
    assert proc.returncode == 130, "".join(printed)[-2000:] + err[-2000:]
    assert "Traceback" not in err, err[-3000:]
    res = json.loads((out / "results.json").read_text())
    assert res["partial"] is True
    done = sum(c["trials"] for c in res["conditions"].values())
    reported = sum(1 for ln in printed if re.search(r"\] trial\s+\d+ ", ln))
    total = 2 * 8  # 2 trials x (7 conditions + 3-hold) without the sweep
    assert 1 <= reported <= done < total, (reported, done)
    assert '"partial": true' in "".join(printed)
    rows = list(csv.DictReader(open(out / "table_trials.csv")))
    assert len(rows) == done


@pytest.mark.slow
def test_seeds_prepared_in_parallel_give_the_numbers_of_one_seed_after_the_other(tmp_path):
    """With --jobs >= 2 and two seeds the recording and training of the seeds run in worker
    processes and all rollouts share one pool; every per-trial number equals the sequential
    path's (a tiny configuration: one trial of conditions 3 and 2a, no sweep, no hold)."""
    from experiments import conditions

    cfg = conditions.paper_config("button", quick=True, seeds=(0, 1))
    cfg.trials, cfg.conditions, cfg.hold, cfg.sweep = 1, ("2a", "3"), (), False
    cfg.jobs = 2
    par = conditions.run_seeds_parallel(cfg, tmp_path / "par", time.perf_counter())
    cfg.jobs = 1
    seq = [conditions.run_seed(cfg, s, tmp_path / "seq", time.perf_counter()) for s in (0, 1)]
    for a, b in zip(par, seq, strict=True):
        assert a["seed"] == b["seed"] and not a["interrupted"]
        assert sorted(a["per_cond"]) == ["2a", "3"]
        for c in a["per_cond"]:
            for ta, tb in zip(a["per_cond"][c], b["per_cond"][c], strict=True):
                assert ta.keys() == tb.keys()
                for k in ta:
                    np.testing.assert_array_equal(np.asarray(ta[k]), np.asarray(tb[k]), err_msg=k)
