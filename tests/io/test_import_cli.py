"""hsmmgmr import without the optional extra, its usage errors, and the alignment rules of
hsmmgmr.io._align on hand-made streams."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from hsmmgmr.cli import main
from hsmmgmr.exceptions import DataWarning
from hsmmgmr.io import RecordingError
from hsmmgmr.io._align import Events, Stream, assemble

ROOT = Path(__file__).resolve().parents[2]


def _block(monkeypatch, top: str) -> None:
    """Make ``import top`` (and its submodules) fail, as without the extra."""
    for name in [m for m in sys.modules if m == top or m.startswith(top + ".")]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, top, None)


@pytest.mark.parametrize(
    ("top", "source", "opts"),
    [
        ("rosbags", "rec.bag", ["--joints", "/joint_states"]),
        ("pyxdf", "rec.xdf", ["--joint-stream", "J"]),
    ],
)
def test_without_the_extra_import_names_it(monkeypatch, tmp_path, capsys, top, source, opts):
    _block(monkeypatch, top)
    (tmp_path / source).write_bytes(b"")
    out = tmp_path / "out"
    rc = main(["import", str(tmp_path / source), *opts, "--out", str(out)])
    assert rc == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert f"'{top}' package" in err and "pip install -e '.[import]'" in err, err
    assert not out.exists()


def test_hsmmgmr_and_hsmmgmr_io_import_without_the_extra():
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('rosbags', 'pyxdf'):\n"
        "            raise ImportError(f'blocked {name}')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import hsmmgmr, hsmmgmr.io, hsmmgmr.cli\n"
        "from hsmmgmr.io import read_bag, read_xdf\n"
        "assert 'rosbags' not in sys.modules and 'pyxdf' not in sys.modules\n"
        "print('ok')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["rec.bag"], "--joints TOPIC"),
        (["rec.xdf"], "--joint-stream NAME"),
        (["rec.txt"], "not a ROS bag"),
        (["rec.xdf", "--joint-stream", "J", "--segment", "/marker"], "--marker-stream NAME"),
        (["a/rec.bag", "b/rec.bag", "--joints", "/j"], "would both write rec.csv"),
    ],
)
def test_usage_errors(tmp_path, capsys, args, needle):
    for a in args:
        if "." in a and not a.startswith("-"):
            (tmp_path / a).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / a).write_bytes(b"")
    args = [str(tmp_path / a) if "." in a and not a.startswith("-") else a for a in args]
    assert main(["import", *args, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err


def test_missing_source_is_one_line(tmp_path, capsys):
    assert main(["import", str(tmp_path / "nope.bag"), "--joints", "/j", "--out", "o"]) == 1
    err = capsys.readouterr().err.strip()
    assert "no such file" in err and len(err.splitlines()) == 1


# ------------------------------------------------------------------------- alignment rules


def _joints(t) -> Stream:
    t = np.asarray(t, dtype=np.float64)
    return Stream("topic '/j'", t, np.column_stack([t, -t]), ["a", "b"])


def test_other_streams_trim_the_joints_and_say_so():
    j = _joints(0.01 * np.arange(200))
    e = Stream("topic '/e'", 0.5 + 0.001 * np.arange(1000), np.ones((1000, 1)), ["m"])
    with pytest.warns(DataWarning, match=r"topic '/e'.*50 joint samples at the start and 50"):
        (d,) = assemble("f.bag", j, emg=e)
    assert d.n_samples == 100 and d.q[0, 0] == 0.5
    assert d.emg_time[0] == 0.0 and d.emg_time[-1] == pytest.approx(0.99)
    # a sample or less is not worth a warning (streams never start on the same tick)
    e = Stream("topic '/e'", 0.005 + 0.001 * np.arange(1990), np.ones((1990, 1)), ["m"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (d,) = assemble("f.bag", j, emg=e)
    assert d.n_samples == 199


def test_bool_levels_repeated_and_a_start_without_stop():
    j = _joints(0.01 * np.arange(500))
    # published at a rate: True True False False True (no stop after the last start)
    ev = Events(
        "topic '/m'",
        np.array([0.5, 0.6, 1.5, 1.6, 3.0]),
        ["start", "start", "stop", "stop", "start"],
    )
    with pytest.warns(DataWarning, match="a start marker without a stop"):
        demos = assemble("f.bag", j, events=ev)
    assert [round(float(d.q[0, 0]), 6) for d in demos] == [0.5, 3.0]
    assert round(float(demos[0].q[-1, 0]), 6) == 1.5 and round(float(demos[1].q[-1, 0]), 6) == 4.99


def test_a_gap_in_the_force_inside_a_demo_is_an_error_outside_it_is_not():
    j = _joints(0.01 * np.arange(300))
    tf = 0.002 * np.arange(1500)
    tf = tf[(tf < 1.0) | (tf > 1.1)]
    f = Stream("topic '/w'", tf, np.zeros((tf.size, 3)), ["fx", "fy", "fz"])
    with pytest.raises(RecordingError, match=r"f.bag, topic '/w', time 0.998 s: gap of 0.104 s"):
        assemble("f.bag", j, force=f)
    demos = assemble("f.bag", j, force=f, times=[(0.0, 0.9), (1.2, 2.9)])
    assert len(demos) == 2 and demos[1].force.shape == (demos[1].n_samples, 3)


def test_the_command_line_default_gap_is_the_library_s():
    from hsmmgmr.cli import build_parser
    from hsmmgmr.io import DEFAULT_MAX_GAP

    args = build_parser().parse_args(["import", "x.bag", "--out", "o"])
    assert args.max_gap == DEFAULT_MAX_GAP and args.stamps == "header" and args.emg_offset == 0
