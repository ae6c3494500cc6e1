"""Issue 25 through the command line: outputs that never destroy inputs, atomic saves, refused
bad recordings (``fit`` and ``check`` with the same message), flags that say what they do.

Each test names the case of the issue it covers. The recordings are a user's minimal files
(``time, q1, q2, k1, k2`` at 100 Hz), small enough that a fit takes a second or two.
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hsmmgmr.cli import main

REPO = Path(__file__).resolve().parents[1]
FIT = ["--states", "4", "--iter", "5"]


def _reach(m: int = 0):
    """(t, q, k) of a 2-joint reach over 2 s at 100 Hz (as tests/test_cli.py's own data)."""
    t = np.round(np.arange(0, 2.0 + 0.1 * m, 0.01), 10)
    u = t / t[-1]
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    q = np.column_stack([0.5 * s + 0.01 * m, -0.3 * np.sin(np.pi * s)])
    k = 10 + 40 * np.column_stack([s, np.sin(np.pi * s) ** 2])
    return t, q, k


def _write(path: Path, t, q, k=None, header=None) -> Path:
    cols = [t[:, None], q] + ([] if k is None else [k])
    data = np.hstack(cols)
    n = q.shape[1]
    if header is None:
        header = ["time", *(f"q{j}" for j in range(1, n + 1))]
        header += [] if k is None else [f"k{j}" for j in range(1, n + 1)]
    lines = [",".join(header)] + [",".join(repr(float(v)) for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("demos")
    for m in range(3):
        _write(d / f"reach_{m}.csv", *_reach(m))
    return d


@pytest.fixture(scope="module")
def model(demos, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("model") / "m.npz"
    assert main(["fit", str(demos), *FIT, "--out", str(path)]) == 0
    return path


def _err(capsys, *needles) -> str:
    """The one stderr line of an error (no traceback) holding every needle."""
    cap = capsys.readouterr()
    lines = [ln for ln in cap.err.strip().splitlines() if ": error: " in ln]
    assert "Traceback" not in cap.err
    assert len(lines) == 1, cap.err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------------ 1. data loss


def test_fit_refuses_to_write_its_model_over_a_demonstration(demos, capsys):
    """Case 1: ``fit DEMOS --out DEMOS/reach_0.csv`` replaced a demonstration with the model."""
    target = demos / "reach_0.csv"
    before = target.read_bytes()
    assert main(["fit", str(demos), *FIT, "--out", str(target)]) == 1
    _err(capsys, "--out", "reach_0.csv", "is the input file", "choose another --out")
    assert target.read_bytes() == before
    # a symbolic link to an input is the same file
    link = demos.parent / "link.csv"
    link.symlink_to(target)
    try:
        assert main(["fit", str(demos), *FIT, "--out", str(link)]) == 1
        _err(capsys, "--out", "is the input file")
    finally:
        link.unlink()
    assert target.read_bytes() == before


def test_reproduce_refuses_to_overwrite_the_demo_or_the_model(demos, model, capsys):
    """Case 1: ``reproduce --start-from D.csv --out D.csv`` replaced the demonstration, and
    ``reproduce M.npz --start 0,0.4 --out M.npz`` the model."""
    demo = demos / "reach_1.csv"
    before, m_before = demo.read_bytes(), model.read_bytes()
    rc = main(["reproduce", str(model), "--start-from", str(demo), "--out", str(demo)])
    assert rc == 1
    _err(capsys, "--out", "reach_1.csv", "is the input file")
    assert main(["reproduce", str(model), "--start", "0,0.4", "--out", str(model)]) == 1
    _err(capsys, "--out", "m.npz", "is the input file")
    assert demo.read_bytes() == before and model.read_bytes() == m_before


def test_reproduce_makes_the_folder_of_its_output(model, tmp_path, capsys):
    """Weaker point: ``reproduce`` did not create its folder, as ``fit`` does."""
    out = tmp_path / "new" / "sub" / "traj.csv"
    assert main(["reproduce", str(model), "--start", "0,0", "--out", str(out)]) == 0
    assert out.is_file()


def test_bad_out_paths_are_refused_before_training(demos, tmp_path, capsys):
    """Weaker point: a folder as --out (raw ``[Errno 21]``) or a file where a folder must be (a
    ``FileExistsError`` traceback) were found only after training."""
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    cases = [
        (tmp_path / "adir", "is a folder; give a file name in it"),
        (tmp_path / "afile" / "m.npz", "is a file, so no folder can be made there"),
    ]
    for out, words in cases:
        assert main(["fit", str(demos), *FIT, "--out", str(out)]) == 1
        cap = capsys.readouterr()
        assert "training" not in cap.out and "read 3 demonstrations" not in cap.out
        assert "Traceback" not in cap.err and "[Errno" not in cap.err
        assert "--out" in cap.err and words in cap.err, cap.err
    assert main(["plot", "m.npz", str(demos), "--out", str(tmp_path / "afile")]) == 1
    _err(capsys, "--out", "is a file, not a folder")
    # stiffness into the demonstrations' own folder: refused before any EMG is read
    assert main(["stiffness", str(demos), "--out", str(demos)]) == 1
    _err(capsys, "--out", "(its file reach_0.csv) is the input file")


# ------------------------------------------------------------------------ 2. atomic saves


_UNDER_A_LIMIT = """
import resource, sys
from hsmmgmr.cli import main
# 8 KB: a model is ~17 KB, the trajectory CSV ~20 KB; Python ignores SIGXFSZ, so a write past
# the limit fails with EFBIG instead of killing the process
resource.setrlimit(resource.RLIMIT_FSIZE, (8192, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
rc_fit = main(sys.argv[1].split("|"))
rc_rep = main(sys.argv[2].split("|"))
print("RC", rc_fit, rc_rep)
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="RLIMIT_FSIZE is POSIX")
def test_a_save_cut_by_a_file_size_limit_keeps_the_previous_files(demos, model, tmp_path):
    """Case 2 (fault injection at the OS level, as ``ulimit -f 8``): ``fit --out existing.npz``
    left an 8 KB file that ``reproduce`` rejected; the CSV writer did the same. Now both fail
    with one line and the previous files stay loadable."""
    from hsmmgmr.data import read_demo

    existing = tmp_path / "existing.npz"
    existing.write_bytes(model.read_bytes())
    traj = tmp_path / "traj.csv"
    assert main(["reproduce", str(existing), "--start", "0,0", "--out", str(traj)]) == 0
    before_model, before_traj = existing.read_bytes(), traj.read_bytes()
    fit = ["fit", str(demos), *FIT, "--out", str(existing)]
    rep = ["reproduce", str(existing), "--start", "0.01,0", "--out", str(traj)]
    r = subprocess.run(
        [sys.executable, "-c", _UNDER_A_LIMIT, "|".join(fit), "|".join(rep)],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "RC 1 1" in r.stdout, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    for name in ("existing.npz", "traj.csv"):
        assert f"could not write {tmp_path / name}" in r.stderr, r.stderr
    assert "the previous file, if any, is unchanged" in r.stderr
    assert existing.read_bytes() == before_model and traj.read_bytes() == before_traj
    assert sorted(p.name for p in tmp_path.iterdir()) == ["existing.npz", "traj.csv"]  # no temp
    # the previous model still reproduces
    assert main(["reproduce", str(existing), "--start", "0,0", "--out", str(traj)]) == 0
    assert read_demo(traj).n_joints == 2


def test_a_writer_that_raises_half_way_keeps_the_previous_model(model, tmp_path, monkeypatch):
    """Case 2 (fault injection in the writer): the archive is half written when np.savez
    raises; the previous skill still loads and reproduces."""
    import hsmmgmr._skill_io as skill_io
    from hsmmgmr.skill import Skill

    path = tmp_path / "m.npz"
    path.write_bytes(model.read_bytes())
    sk = Skill.load(path)
    real = np.savez

    def half_then_fail(fh, **data):
        real(fh, **data)
        if isinstance(fh, io.BytesIO):  # an HSMM's bytes inside the skill: not the file
            return
        fh.truncate(fh.tell() // 2)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(skill_io.np, "savez", half_then_fail)
    with pytest.raises(OSError, match=r"could not write .*m\.npz: No space left on device"):
        sk.save(path)
    monkeypatch.undo()
    assert path.read_bytes() == model.read_bytes()
    assert list(tmp_path.iterdir()) == [path]
    assert main(["reproduce", str(path), "--start", "0,0", "--out", str(tmp_path / "r.csv")]) == 0


# ------------------------------------------------------------ 3-6 and the weaker recordings


def _bad_recordings(d: Path) -> dict[str, tuple[Path, list[str]]]:
    """name -> (file, words its refusal must hold): every recording fit refuses."""
    t, q, k = _reach(2)
    out = {}
    kneg = k.copy()
    kneg[:, 0] = -5.0
    out["negative_k"] = (_write(d / "neg_k.csv", t, q, kneg), ["row 2", "'k1'", "not > 0"])
    out["zero_based"] = (
        _write(d / "zero.csv", t, q, k, header=["time", "q0", "q1", "k0", "k1"]),
        ["row 1", "'q0'", "did you mean q1..q2", "Rename q0..q1 to q1..q2"],
    )
    tg = t.copy()
    tg[100:] += 100.0  # a 100 s dropout after row 101
    out["gap"] = (
        _write(d / "gap.csv", tg, q, k),
        ["row 102", "'time'", "gap of 100", "more than the 10 x", "--allow-gaps"],
    )
    out["ms"] = (_write(d / "ms.csv", t * 1000, q, k), ["'time'", "time in ms?", "divide by 1000"])
    out["one_row"] = (_write(d / "one.csv", t[:1], q[:1], k[:1]), ["row 2", "only 1 joint sample"])
    qs = q.copy()
    qs[60, 0] = 3.0
    out["spike"] = (_write(d / "spike.csv", t, qs, k), ["row 62", "'q1'", "one-sample spike"])
    qh = q.copy()
    qh[40, 1] = 1e300
    out["huge"] = (_write(d / "huge.csv", t, qh, k), ["row 42", "'q2'", "beyond +-1e+15"])
    still = np.broadcast_to(q[0], q.shape)
    out["still"] = (_write(d / "still.csv", t, still, k), ["'q1'", "no joint moves"])
    return out


BAD = ["negative_k", "zero_based", "gap", "ms", "one_row", "spike", "huge", "still"]


@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    return _bad_recordings(tmp_path_factory.mktemp("bad"))


@pytest.mark.parametrize("case", BAD)
def test_fit_refuses_the_recording_and_check_says_the_same(case, bad, demos, tmp_path, capsys):
    """Cases 3 (k1 = -5 in one demo among good ones), 4 (q0, q1, k0, k1), 5 (a 100 s
    dropout), 6 (time in ms: an error, not a warning) and the weaker single-row file,
    one-cell spike, 1e300 cell and demo that never moves: ``fit`` refuses the file with its
    row, column and fix before any training, and ``check`` reports the same message."""
    path, words = bad[case]
    good = [str(demos / "reach_0.csv"), str(demos / "reach_1.csv")]
    t0 = time.perf_counter()
    assert main(["fit", *good, str(path), *FIT, "--out", str(tmp_path / "m.npz")]) == 1
    assert time.perf_counter() - t0 < 10.0  # refused, not trained on for minutes
    fit_line = _err(capsys, path.name, *words)
    assert not (tmp_path / "m.npz").exists()
    assert main(["check", *good, str(path)]) == 1
    check_line = _err(capsys, path.name)
    assert check_line.split(": error: ", 1)[1] == fit_line.split(": error: ", 1)[1]


def test_plot_names_a_single_row_file(bad, model, tmp_path, capsys):
    """Weaker point: plot with a single-row file said '(1,) vs (1, 2) mismatch', no file."""
    path, words = bad["one_row"]
    assert main(["plot", str(model), str(path), "--out", str(tmp_path / "figs")]) == 1
    _err(capsys, path.name, *words)


def test_allow_gaps_trains_on_a_recording_with_a_gap(bad, demos, tmp_path, capsys):
    """Case 5: the gap refusal is overridden by an explicit option, and check accepts it."""
    path, _ = bad["gap"]
    good = [str(demos / "reach_0.csv"), str(demos / "reach_1.csv")]
    out = tmp_path / "m.npz"
    assert main(["fit", *good, str(path), *FIT, "--allow-gaps", "--out", str(out)]) == 0
    assert out.is_file()
    assert main(["check", str(path), "--allow-gaps"]) == 0
    assert main(["check", str(path)]) == 1  # and without it, reported


def test_check_goes_on_after_a_bad_file(bad, demos, capsys):
    """``check`` reports every file: the good ones are summarised, each bad one on a line."""
    files = [str(bad["negative_k"][0]), str(demos / "reach_0.csv"), str(bad["gap"][0])]
    assert main(["check", *files]) == 1
    cap = capsys.readouterr()
    errors = [ln for ln in cap.err.splitlines() if ": error: " in ln]
    assert len(errors) == 2 and "neg_k.csv" in errors[0] and "gap.csv" in errors[1]
    assert "reach_0.csv: 2 joints" in cap.out
    assert "2 file(s) would be refused" in cap.err


def test_the_same_file_three_times_is_refused(demos, tmp_path, capsys):
    """Weaker point: the same file given three times counted as three demonstrations."""
    f = str(demos / "reach_0.csv")
    assert main(["fit", f, f, f, *FIT, "--out", str(tmp_path / "m.npz")]) == 1
    _err(capsys, "reach_0.csv", "given 3 times", "give each file once")
    # a folder and a file in it
    assert main(["fit", str(demos), f, *FIT, "--out", str(tmp_path / "m.npz")]) == 1
    _err(capsys, "reach_0.csv", "given 2 times")


def test_a_truncated_model_is_named_as_such(model, tmp_path, capsys):
    """Weaker point: a half-truncated model said 'not a saved hsmmgmr skill'."""
    half = tmp_path / "half.npz"
    b = model.read_bytes()
    half.write_bytes(b[: len(b) // 2])
    assert main(["reproduce", str(half), "--start", "0,0", "--out", str(tmp_path / "r.csv")]) == 1
    _err(capsys, "half.npz", "truncated or damaged", "hsmmgmr fit")


# ------------------------------------------------------------------------------ flags


def test_seed_says_it_has_no_effect(demos, tmp_path, capsys):
    """Weaker point: ``--seed`` has no effect with the deterministic initialisation, but the
    help called it the initialisation seed."""
    with pytest.raises(SystemExit):
        main(["fit", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "initialisation seed" not in help_text
    assert "has no effect on training" in help_text
    assert main(["fit", str(demos), *FIT, "--seed", "3", "--out", str(tmp_path / "m.npz")]) == 0
    err = capsys.readouterr().err
    assert "--seed has no effect" in err and "drop --seed" in err


@pytest.mark.parametrize(
    "flags",
    [["--k-min", "5,5", "--k-max", "50,50"], ["--preset", "box"], ["--gamma", "10"]],
)
def test_emg_flags_without_stiffness_from_emg_are_refused(flags, demos, tmp_path, capsys):
    """Weaker point: ``--k-min/--k-max`` were silently ignored without --stiffness-from-emg."""
    rc = main(["fit", str(demos), *FIT, *flags, "--out", str(tmp_path / "m.npz")])
    assert rc == 2
    _err(capsys, flags[0], "only applies with --stiffness-from-emg", f"drop {flags[0]}")


def test_negative_k_min_is_read_and_refused_by_name(demos, tmp_path, capsys):
    """Weaker point: ``--k-min -5,3`` needed ``=`` (argparse took -5,3 for an option)."""
    rc = main(
        ["fit", str(demos), *FIT, "--stiffness-from-emg", "--k-min", "-5,3", "--k-max", "50,50"]
        + ["--out", str(tmp_path / "m.npz")]
    )
    assert rc == 2
    err = _err(capsys, "--k-min must be > 0 Nm/rad", "-5,3")
    assert "expected one argument" not in err


def test_a_huge_duration_is_refused_at_once(model, tmp_path, capsys):
    """Weaker point / acceptance: ``--duration 1e9`` ended in a MemoryError traceback; it is
    refused within a second, naming the largest valid duration."""
    from hsmmgmr.skill import Skill

    Skill.load(model)  # the first load imports the toolkit (JAX: seconds), which is not timed
    t0 = time.perf_counter()
    rc = main(["reproduce", str(model), "--start", "0,0", "--duration", "1e9"] + ["--out", "x.csv"])
    assert time.perf_counter() - t0 < 1.0
    assert rc == 2
    _err(capsys, "--duration 1e+09 s", "10 times the longest demonstration", "give at most")


def test_a_huge_max_duration_is_refused_before_training(demos, tmp_path, capsys):
    """Acceptance (run time bounded by the valid range): ``--max-duration 100000000`` made the
    HSMM allocate 28 GB and end in a JAX traceback; it is refused before training."""
    import hsmmgmr.skill  # noqa: F401 - the toolkit's import (JAX: seconds) is not timed

    t0 = time.perf_counter()
    out = str(tmp_path / "m.npz")
    rc = main(["fit", str(demos), *FIT, "--max-duration", "100000000", "--out", out])
    assert time.perf_counter() - t0 < 1.0
    assert rc == 2
    _err(capsys, "--max-duration 100000000 samples", "longest demonstration (220", "at most 220")
    assert not (tmp_path / "m.npz").exists()


def test_reference_equilibrium_without_urdf_names_the_flag(demos, tmp_path, capsys):
    """Weaker point: ``--reference equilibrium`` without --urdf gave the Python API's advice
    (``pass robot=``) instead of the flag."""
    rc = main(
        ["fit", str(demos), *FIT, "--reference", "equilibrium", "--out", str(tmp_path / "m.npz")]
    )
    assert rc == 2
    err = _err(capsys, "--reference equilibrium", "--urdf FILE --ee-frame NAME")
    assert "robot=" not in err


def test_regress_stiffness_names_the_expected_shape(model):
    """Weaker point: ``regress_stiffness`` on a (5, 3) input said 'has 6 columns'."""
    from hsmmgmr.skill import Skill

    sk = Skill.load(model)
    with pytest.raises(ValueError, match=r"regress_stiffness: q must be a \(T, 2\).*\(5, 3\)"):
        sk.regress_stiffness(np.zeros((5, 3)))
    with pytest.raises(ValueError, match=r"regress_velocity: q must be a \(T, 2\)"):
        sk.regress_velocity(np.zeros(4))
