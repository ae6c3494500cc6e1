"""The CLI on a non-Panda arm (a 2-joint planar URDF), the docs' worked example, and the
warnings / small conventions of the command line (issue: the toolkit as a user meets it)."""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hsmmgmr.cli import main
from hsmmgmr.data import read_demo, read_demos

ROOT = Path(__file__).resolve().parents[1]
PLANAR = ROOT / "tests" / "data" / "planar"
URDF = ROOT / "tests" / "data" / "robots" / "planar_2link.urdf"
CAL = [
    "--calibration-rest",
    str(PLANAR / "calibration_rest.csv"),
    "--calibration-mvc",
    str(PLANAR / "calibration_mvc.csv"),
]
ROBOT = ["--urdf", str(URDF), "--ee-frame", "hand", "--k-min", "5,3", "--k-max", "60,40"]


def _run(args, cwd=None, timeout=300):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "hsmmgmr", *args],
        capture_output=True,
        text=True,
        cwd=cwd or ROOT,
        env=env,
        timeout=timeout,
    )


def test_stiffness_command_on_a_two_joint_urdf_matches_the_library(tmp_path):
    from hsmmgmr.demo_stiffness import stiffness_from_emg, stiffness_limits
    from hsmmgmr.robots.model import RobotModel

    out = tmp_path / "k"
    r = _run(["stiffness", str(PLANAR / "demos"), *CAL, *ROBOT, "--out", str(out)])
    assert r.returncode == 0, r.stderr
    src = sorted((PLANAR / "demos").glob("*.csv"))
    written = sorted(out.glob("*.csv"))
    assert [p.name for p in written] == [p.name for p in src]
    demos = read_demos([str(p) for p in src])
    ks = stiffness_from_emg(
        demos,
        preset=stiffness_limits("button", [5, 3], [60, 40]),
        calibration_rest=PLANAR / "calibration_rest.csv",
        calibration_mvc=PLANAR / "calibration_mvc.csv",
        robot=RobotModel.from_urdf(URDF, "hand"),
    )
    for p, d, k in zip(written, demos, ks, strict=True):
        w = read_demo(p)
        np.testing.assert_array_equal(w.q, d.q)  # the demo itself is unchanged
        np.testing.assert_allclose(w.k, k, rtol=0, atol=0)
        assert w.k.shape == (d.n_samples, 2)
        assert np.all(w.k >= [5, 3]) and np.all(w.k <= [60, 40])
        # the arm stiffens towards the end of the reach, as the sEMG's co-contraction does
        assert np.all(w.k[-20:].mean(0) > 1.5 * w.k[:20].mean(0))


def test_two_joint_demos_without_a_robot_model_name_the_fix(tmp_path):
    r = _run(["stiffness", str(PLANAR / "demos"), *CAL, "--out", str(tmp_path / "k")])
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "--k-min" in r.stderr and "2 values" in r.stderr, r.stderr
    r = _run(
        ["stiffness", str(PLANAR / "demos"), *CAL, "--k-min", "5,3", "--k-max", "60,40"]
        + ["--out", str(tmp_path / "k")]
    )
    assert r.returncode == 1 and "--urdf FILE --ee-frame NAME" in r.stderr, r.stderr
    r = _run(
        ["stiffness", str(PLANAR / "demos"), *CAL, "--urdf", str(URDF), "--ee-frame", "nope"]
        + ["--k-min", "5,3", "--k-max", "60,40", "--out", str(tmp_path / "k")]
    )
    assert r.returncode == 1 and "no frame named 'nope'" in r.stderr and "hand" in r.stderr
    # fit on 2-joint files without k columns names the file's own joint count
    r = _run(["fit", str(PLANAR / "demos"), "--states", "4", "--out", str(tmp_path / "m.npz")])
    assert r.returncode == 1 and "k1..k2" in r.stderr and "k1..k7" not in r.stderr, r.stderr


def _doc_example_lines() -> list[str]:
    text = (ROOT / "docs" / "own_data.md").read_text()
    m = re.search(r"<!-- planar-example[^>]*-->\s*```bash\n(.*?)```", text, re.S)
    assert m, "docs/own_data.md lost its planar-example block"
    return [ln for ln in m.group(1).splitlines() if ln.strip()]


@pytest.mark.slow
def test_docs_planar_example_runs_as_written(tmp_path):
    """docs/own_data.md section 7, line by line, from a copy of the repository's data."""
    import shutil

    for sub in ("tests/data/planar", "tests/data/robots"):
        shutil.copytree(ROOT / sub, tmp_path / sub)
    lines = _doc_example_lines()
    assert len(lines) >= 5 and all(ln.startswith("hsmmgmr ") for ln in lines)
    outs = []
    for ln in lines:
        r = _run(shlex.split(ln)[1:], cwd=tmp_path)
        assert r.returncode == 0, f"{ln}\n{r.stdout}\n{r.stderr}"
        outs.append(r.stdout)
    assert "2 joints" in outs[0] and "(100 Hz)" in outs[0] and "biceps, triceps" in outs[0]
    traj = read_demo(tmp_path / "planar_out" / "traj.csv")
    # the reproduction goes where the demonstrations went (reach_*: q1 0 -> 0.6, q2 0.4 -> 0.9)
    assert abs(traj.q[-1, 0] - 0.6) < 0.08 and abs(traj.q[-1, 1] - 0.9) < 0.08
    # ... and stiffens at the end as the demonstrations' sEMG did
    assert traj.k[-1, 0] > 1.5 * traj.k[0, 0]
    for f in ("joint_angles.png", "stiffness_vs_angle.png", "stiffness_vs_time.png"):
        assert (tmp_path / "planar_out" / "figs" / f).stat().st_size > 10_000


@pytest.fixture(scope="module")
def planar_model(tmp_path_factory):
    d = tmp_path_factory.mktemp("planar")
    path = d / "m.npz"
    args = ["fit", str(PLANAR / "demos"), "--states", "5", "--stiffness-from-emg", *CAL, *ROBOT]
    assert main([*args, "--out", str(path)]) == 0
    return path


def test_start_outside_the_demonstrations_warns_and_says_so(planar_model, tmp_path, capsys):
    from hsmmgmr.skill import Skill

    sk = Skill.load(planar_model)
    # every demonstrated start is inside the bound (the warning does not cry wolf)
    for p in sorted((PLANAR / "demos").glob("*.csv")):
        assert sk.start_distance(read_demo(p).q[0]) < sk.start_distance_limit()
    capsys.readouterr()
    out = tmp_path / "r.csv"
    assert main(["reproduce", str(planar_model), "--start", "0.02,0.4", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "outside the demonstrated range" not in cap.err
    assert "bounds that acted (ticks): none" in cap.out
    assert main(["reproduce", str(planar_model), "--start", "5,5", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "outside the demonstrated range: Mahalanobis distance" in cap.err
    assert "EXTRAPOLATES" in cap.out
    d = float(re.search(r"Mahalanobis distance ([0-9.e+]+)", cap.err).group(1))
    assert d == pytest.approx(sk.start_distance(np.array([5.0, 5.0])), rel=1e-3)


def test_start_distance_is_the_mahalanobis_distance_to_the_nearest_state(planar_model):
    from hsmmgmr.skill import Skill

    sk = Skill.load(planar_model)
    p = sk.motion_model_.params_
    q0 = np.array([0.3, 0.1])
    ref = min(
        float(np.sqrt((q0 - m[:2]) @ np.linalg.inv(S[:2, :2]) @ (q0 - m[:2])))
        for m, S in zip(np.asarray(p.means), np.asarray(p.covs), strict=True)
    )
    assert sk.start_distance(q0) == pytest.approx(ref, rel=1e-10)


def test_version_debug_after_subcommand_and_check(tmp_path):
    r = _run(["--version"])
    assert r.returncode == 0 and re.fullmatch(r"hsmmgmr \d+\.\d+\.\d+\S*\n", r.stdout), r.stdout
    bad = tmp_path / "bad.csv"
    bad.write_text("time,q1\n0,0\n0.01,x\n")
    r = _run(["check", str(bad), "--debug"])
    assert r.returncode == 1 and "Traceback" in r.stderr  # --debug accepted after the command
    r = _run(["check", str(bad)])
    assert r.returncode == 1 and "Traceback" not in r.stderr and "bad.csv" in r.stderr
    r = _run(["check", str(PLANAR / "demos")])
    assert r.returncode == 0
    assert r.stdout.count("2 joints") == 3 and "sEMG: biceps, triceps (raw, 200 Hz)" in r.stdout
    empty = tmp_path / "empty"
    empty.mkdir()
    r = _run(["fit", str(empty), "--states", "3", "--out", str(tmp_path / "m.npz")])
    assert r.returncode == 1 and f"no CSV files in {empty}" in r.stderr, r.stderr


def test_video_needs_simulate(planar_model, tmp_path):
    r = _run(
        ["reproduce", str(planar_model), "--start", "0,0.4", "--video", "x.gif"]
        + ["--out", str(tmp_path / "r.csv")]
    )
    assert r.returncode == 2 and "--video needs --simulate" in r.stderr


def test_one_default_for_em_iterations_in_the_cli_the_skill_and_the_study():
    from experiments.conditions import StudyConfig, paper_config
    from hsmmgmr import cli
    from hsmmgmr.skill import DEFAULT_N_ITER, Skill

    fit = cli.build_parser().parse_args(["fit", "x.csv", "--states", "3", "--out", "m.npz"])
    assert fit.iter == DEFAULT_N_ITER == Skill().n_iter == StudyConfig().n_iter
    assert paper_config("button").n_iter == paper_config("box").n_iter == DEFAULT_N_ITER


def test_convergence_warning_is_one_line_on_the_cli(tmp_path):
    r = _run(
        ["fit", str(PLANAR / "demos"), "--states", "4", "--iter", "2", "--stiffness-from-emg"]
        + CAL
        + ROBOT
        + ["--out", str(tmp_path / "m.npz")]
    )
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "ConvergenceWarning" in ln]
    assert len(lines) == 2 and all(ln.startswith("hsmmgmr: warning: HSMM") for ln in lines)
    assert "Traceback" not in r.stderr and "skill.py" not in r.stderr
    assert r.stdout.count("NOT converged (iteration limit)") == 2


def test_states_auto_picks_the_bic_minimum_and_saves_a_working_skill(tmp_path, capsys):
    """`fit --states auto`: each model's K is the BIC minimum over the candidates (the table
    printed is HSMM.select's), and the skill trained with it reproduces."""
    from hsmmgmr.skill import Skill

    path = tmp_path / "auto.npz"
    args = ["fit", str(PLANAR / "demos"), "--states", "auto", "--stiffness-from-emg", *CAL]
    assert main([*args, *ROBOT, "--iter", "30", "--out", str(path)]) == 0
    out = capsys.readouterr().out
    rows = re.findall(r"bic by K \((.*?)\) -> K=(\d+)", out)
    assert len(rows) == 2
    sk = Skill.load(path)
    for (scores, chosen), model in zip(rows, (sk.motion_model_, sk.stiffness_model_), strict=True):
        pairs = [(int(k), float(v)) for k, v in re.findall(r"K=(\d+): ([-0-9.e+]+)", scores)]
        best = min(pairs, key=lambda kv: kv[1])[0]
        assert int(chosen) == best == model.n_states
        assert [k for k, _ in pairs] == [4, 6, 8, 10, 12, 15, 20]
    r = main(["reproduce", str(path), "--start", "0.02,0.4", "--out", str(tmp_path / "r.csv")])
    assert r == 0 and abs(read_demo(tmp_path / "r.csv").q[-1, 0] - 0.6) < 0.1
