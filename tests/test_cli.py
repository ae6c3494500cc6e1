"""The ``hsmmgmr`` command line on the CSVs the simulated teacher writes, and on broken CSVs."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from hsmmgmr.cli import main


@pytest.fixture(scope="module")
def teacher_dir(tmp_path_factory):
    from hsmmgmr.robots.scenes import ButtonTask
    from hsmmgmr.robots.teacher import record_demonstrations

    out = tmp_path_factory.mktemp("demos")
    record_demonstrations(ButtonTask(), 2, seed=5, out_dir=out, progress=False)
    return out


@pytest.fixture(scope="module")
def model(teacher_dir, tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "skill.npz"
    rc = main(
        [
            "fit",
            str(teacher_dir / "demo_00.csv"),
            str(teacher_dir / "demo_01.csv"),
            "--states",
            "4",
            "--states-stiffness",
            "5",
            "--iter",
            "5",
            "--stiffness-from-emg",
            "--preset",
            "button",
            "--calibration-rest",
            str(teacher_dir / "calibration_rest.csv"),
            "--calibration-mvc",
            str(teacher_dir / "calibration_mvc.csv"),
            "--out",
            str(path),
        ]
    )
    assert rc == 0
    return path


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
    return err


def test_fit_prints_progress_and_log_likelihood(teacher_dir, model, capsys):
    from hsmmgmr.skill import Skill

    sk = Skill.load(model)
    assert sk.n_joints_ == 7 and sk.n_states_motion == 4 and sk.n_states_stiffness == 5
    assert sk.reference_ == "equilibrium"  # the teacher's CSVs have force columns
    # fit again with the k columns of the files: log-likelihood printed at the end
    rc = main(
        ["fit", str(teacher_dir / "demo_00.csv"), str(teacher_dir / "demo_01.csv")]
        + ["--states", "3", "--iter", "3", "--out", str(model.parent / "k.npz")]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "EM iterations" in out and "final log-likelihood" in out


def test_reproduce_kinematic_and_simulated(teacher_dir, model, tmp_path, capsys):
    from hsmmgmr.data import read_demo

    out = tmp_path / "traj.csv"
    rc = main(
        ["reproduce", str(model), "--start-from", str(teacher_dir / "demo_00.csv")]
        + ["--out", str(out), "--duration", "1.0"]
    )
    assert rc == 0
    d = read_demo(out)
    assert d.n_joints == 7 and d.k is not None and d.duration == pytest.approx(1.0, abs=0.011)
    np.testing.assert_allclose(d.q[0], read_demo(teacher_dir / "demo_00.csv").q[0])
    q0 = ",".join(f"{v:.6f}" for v in d.q[0])
    out2 = tmp_path / "sim.csv"
    rc = main(
        ["reproduce", str(model), "--start", q0, "--out", str(out2)]
        + ["--simulate", "button", "--duration", "1.0"]
    )
    assert rc == 0
    assert "simulated button" in capsys.readouterr().out
    assert read_demo(out2).force is not None


def test_plot_writes_figures(teacher_dir, model, tmp_path):
    rc = main(
        ["plot", str(model), str(teacher_dir / "demo_00.csv"), "--out", str(tmp_path)]
        + ["--joints", "2,4"]
    )
    assert rc == 0
    for name in ("joint_angles.png", "stiffness_vs_angle.png", "stiffness_vs_time.png"):
        assert (tmp_path / name).stat().st_size > 1000


def test_compare_tables(tmp_path, capsys):
    res = {
        "task": "button",
        "conditions": {
            "3": {"success_rate": 0.9, "scc": 0.5, "rmse_position_m": 0.01, "trials": 20},
            "1": {"success_rate": 0.2, "scc": None, "trials": 7, "description": "replay"},
        },
    }
    p = tmp_path / "run1" / "results.json"
    p.parent.mkdir()
    p.write_text(json.dumps(res))
    assert main(["compare", str(p), str(p)]) == 0
    out = capsys.readouterr().out
    assert out.count("run1") == 4 and "0.9000" not in out and "0.90" in out
    assert "trials" in out.splitlines()[0]
    assert re.search(r"run1\s+button\s+1\s+7\s+0\.20", out), out  # trials per run shown
    assert "  1: replay" in out  # the condition's description, once
    (tmp_path / "bad.json").write_text("{not json")
    assert main(["compare", str(tmp_path / "bad.json")]) == 1
    _one_line_error(capsys, "bad.json", "not valid JSON")


def _broken_copy(src, dst, row, col_name, value):
    """Copy a demo CSV with one cell replaced (row = 1-based line number)."""
    lines = src.read_text().splitlines()
    header_i = next(i for i, ln in enumerate(lines) if not ln.startswith("#"))
    cols = lines[header_i].split(",")
    j = cols.index(col_name)
    cells = lines[row - 1].split(",")
    cells[j] = value
    lines[row - 1] = ",".join(cells)
    dst.write_text("\n".join(lines) + "\n")
    return header_i + 1  # line number of the header


def test_broken_csvs_give_one_line_errors(teacher_dir, tmp_path, capsys):
    src = teacher_dir / "demo_00.csv"
    header_line = _broken_copy(src, tmp_path / "ok.csv", 1, "time", "# task=button")
    bad_row = header_line + 3  # a joint row (rows alternate joint/EMG at 100/200 Hz)
    _broken_copy(src, tmp_path / "text.csv", bad_row, "q3", "abc")
    _broken_copy(src, tmp_path / "nan.csv", bad_row, "k2", "nan")
    for name, col in (("text.csv", "q3"), ("nan.csv", "k2")):
        rc = main(["fit", str(tmp_path / name), "--states", "3", "--out", str(tmp_path / "m.npz")])
        assert rc == 1
        _one_line_error(capsys, name, f"row {bad_row}", col)
    # no time column
    lines = src.read_text().splitlines()
    lines[header_line - 1] = lines[header_line - 1].replace("time,", "t,", 1)
    (tmp_path / "notime.csv").write_text("\n".join(lines) + "\n")
    assert main(["fit", str(tmp_path / "notime.csv"), "--states", "3", "--out", "x.npz"]) == 1
    _one_line_error(capsys, "notime.csv")
    # missing file, and a model that is not a model
    assert main(["fit", str(tmp_path / "nope.csv"), "--states", "3", "--out", "x.npz"]) == 1
    _one_line_error(capsys, "nope.csv")
    assert main(["reproduce", str(src), "--start", "0,0", "--out", "x.csv"]) == 1
    _one_line_error(capsys, "demo_00.csv")


def test_usage_errors_exit_2(teacher_dir, model, capsys):
    with pytest.raises(SystemExit) as e:
        main(["fit", str(teacher_dir / "demo_00.csv")])  # --states and --out missing
    assert e.value.code == 2
    _one_line_error(capsys, "--states")
    assert main(["reproduce", str(model), "--out", "x.csv"]) == 2
    _one_line_error(capsys, "--start")
    assert main(["reproduce", str(model), "--start", "1,2,x", "--out", "x.csv"]) == 2
    _one_line_error(capsys, "comma-separated")
    assert main(["reproduce", str(model), "--start", "1,2", "--out", "x.csv"]) == 2
    _one_line_error(capsys, "7 joints")
    rc = main(["fit", str(teacher_dir / "demo_00.csv"), "--states", "0", "--out", "x.npz"])
    assert rc == 2
    _one_line_error(capsys, "--states")


@pytest.mark.parametrize("cmd", [[], ["fit"], ["reproduce"], ["compare"], ["plot"]])
def test_help_everywhere(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main([*cmd, "--help"])
    assert e.value.code == 0
    assert "usage:" in capsys.readouterr().out


def test_python_dash_m_entry_point(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "hsmmgmr", "fit", str(tmp_path / "missing.csv"), "--states", "2"]
        + ["--out", str(tmp_path / "m.npz")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1
    assert "Traceback" not in r.stderr and "missing.csv" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_own_two_joint_data_without_force_or_emg(tmp_path, capsys):
    """A user's minimal files (time, q1, q2, k1, k2) go through fit, reproduce and plot."""
    from hsmmgmr.data import Demonstration, read_demo, write_demo

    paths = []
    for m in range(3):
        t = np.arange(0, 2.0 + 0.1 * m, 0.01)
        u = t / t[-1]
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        q = np.column_stack([0.5 * s + 0.01 * m, -0.3 * np.sin(np.pi * s)])
        k = 10 + 40 * np.column_stack([s, np.sin(np.pi * s) ** 2])
        p = tmp_path / f"mine_{m}.csv"
        write_demo(p, Demonstration(time=t, q=q, k=k))
        paths.append(str(p))
    model = tmp_path / "m.npz"
    assert main(["fit", *paths, "--states", "4", "--iter", "5", "--out", str(model)]) == 0
    assert "measured joint angles' velocity" in capsys.readouterr().out
    out = tmp_path / "r.csv"
    assert main(["reproduce", str(model), "--start", "0,0", "--out", str(out)]) == 0
    r = read_demo(out)
    assert r.n_joints == 2 and np.all(np.isfinite(r.k))
    # the reproduction moves the way the demonstrations did (joint 1 from 0 towards 0.5)
    assert r.q[-1, 0] > 0.25
    assert main(["plot", str(model), *paths, "--out", str(tmp_path / "fig")]) == 0
    assert (
        main(["reproduce", str(model), "--start", "0,0", "--out", "x.csv", "--simulate", "box"])
        == 2
    )
    _one_line_error(capsys, "7-joint")
