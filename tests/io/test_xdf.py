"""hsmmgmr import on XDF files written to the format's specification (tests/io/xdf_writer.py):
streams on different clocks meet on the recorder's through the file's ClockOffset chunks."""

from __future__ import annotations

import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

pyxdf = pytest.importorskip("pyxdf")

from hsmmgmr.cli import main  # noqa: E402
from hsmmgmr.data import read_demo  # noqa: E402
from hsmmgmr.exceptions import DataWarning  # noqa: E402
from tests.io.recordings import (  # noqa: E402
    TR0,
    XDF_EMG_OFFSET,
    XDF_JOINT_OFFSET,
    force_true,
    write_session_xdf,
)
from tests.io.xdf_writer import XDFStream, write_xdf  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "tests" / "data" / "robots" / "planar_2link.urdf"
STREAMS = ["--joint-stream", "ArmJoints", "--emg-stream", "Amplifier"]
RENAME = ["--emg-channels", "EMG1=biceps,EMG2=triceps"]


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    path = tmp_path_factory.mktemp("xdf") / "session.xdf"
    return path, write_session_xdf(path, markers=((2.255, "next"),))


def test_the_writer_follows_the_specification(session):
    path, X = session
    raw = path.read_bytes()
    assert raw[:4] == b"XDF:"
    # first chunk: [NumLengthBytes=1][Length][Tag=1 FileHeader][XML]
    assert raw[4] == 1 and struct.unpack("<H", raw[6:8])[0] == 1
    assert raw[8 : 8 + raw[5] - 2].startswith(b"<?xml")
    # the samples on their own clocks, as written (no synchronisation, no de-jittering)
    streams, header = pyxdf.load_xdf(str(path), synchronize_clocks=False, dejitter_timestamps=False)
    assert header["info"]["version"] == ["1.0"]
    by = {s["info"]["name"][0]: s for s in streams}
    np.testing.assert_array_equal(by["ArmJoints"]["time_stamps"], X.joint_t - XDF_JOINT_OFFSET)
    np.testing.assert_array_equal(by["ArmJoints"]["time_series"], X.q)
    # the amplifier's stamps were left out (TimeStampBytes 0) and deduced from the rate
    np.testing.assert_array_equal(by["Amplifier"]["time_stamps"], X.emg_t - XDF_EMG_OFFSET)
    np.testing.assert_array_equal(by["Amplifier"]["time_series"], X.emg)
    assert by["Markers"]["time_series"] == [["next"]]
    assert by["Amplifier"]["clock_values"][0] == XDF_EMG_OFFSET
    assert by["Amplifier"]["footer"]["info"]["sample_count"] == [str(X.emg.shape[0])]


def test_import_puts_the_streams_on_one_clock(session, tmp_path, capsys):
    path, X = session
    out = tmp_path / "out"
    args = ["import", str(path), *STREAMS, *RENAME, "--force-stream", "ForceSensor"]
    assert main([*args, "--marker-stream", "Markers", "--out", str(out)]) == 0
    files = sorted(out.glob("*.csv"))
    assert [f.name for f in files] == ["session_00.csv", "session_01.csv"]
    cut = TR0 + 2.255
    for f, mask in zip(files, (X.joint_t < cut, X.joint_t >= cut), strict=True):
        d = read_demo(f)
        tj = X.joint_t[mask]
        # joints: their values at their stamps, moved onto the recorder's clock (+3 s)
        np.testing.assert_array_equal(d.q, X.q[mask])
        np.testing.assert_allclose(d.time, tj - tj[0], rtol=0, atol=1e-9)
        assert abs(float(d.metadata["source_time0"]) - tj[0]) < 1e-9
        # sEMG from the amplifier's clock (12.5 s ahead) on the same clock, at its own rate
        keep = (X.emg_t >= tj[0] - 1e-9) & (X.emg_t <= tj[-1] + 1e-9)
        np.testing.assert_allclose(d.emg_time, X.emg_t[keep] - tj[0], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(d.emg, X.emg[keep])
        assert d.emg_columns == ("biceps", "triceps")
        assert d.metadata["emg_stream_clock_offset_s"] == f"{XDF_EMG_OFFSET:.9g}"
        assert d.metadata["joint_stream_clock_offset_s"] == f"{XDF_JOINT_OFFSET:.9g}"
        # force (float32 in the file) low-passed onto the joint stamps
        np.testing.assert_allclose(d.force, force_true(tj - TR0), rtol=0, atol=5e-3)
    capsys.readouterr()
    assert main(["check", str(out)]) == 0
    assert "sEMG: biceps, triceps (raw, 1000 Hz)" in capsys.readouterr().out


def test_start_stop_markers_and_other_markers(tmp_path):
    from hsmmgmr.io import read_xdf

    path = tmp_path / "s.xdf"
    marks = ((0.505, "Start"), (1.0, "cue"), (2.005, "stop"), (2.505, "start"), (4.005, "stop"))
    X = write_session_xdf(path, markers=marks)
    with pytest.warns(DataWarning, match="1 markers other than start/stop are ignored"):
        demos = read_xdf(path, "ArmJoints", marker_stream="Markers")
    assert len(demos) == 2
    for d, (lo, hi) in zip(demos, ((0.505, 2.005), (2.505, 4.005)), strict=True):
        inside = (X.joint_t >= TR0 + lo) & (X.joint_t <= TR0 + hi)
        np.testing.assert_array_equal(d.q, X.q[inside])
    # segment times, in seconds from the file's earliest stamp (the force's and sEMG's, TR0)
    by_time = read_xdf(path, "ArmJoints", segment=[(0.505, 2.005), (2.505, 4.005)])
    for a, b in zip(demos, by_time, strict=True):
        np.testing.assert_array_equal(a.q, b.q)


def _error(capsys, *needles) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
    return err


def test_bad_sessions_name_file_stream_and_time(session, tmp_path, capsys):
    path, _ = session
    out = tmp_path / "out"
    o = ["--out", str(out)]
    assert main(["import", str(path), "--joint-stream", "Joints", *o]) == 1
    _error(capsys, str(path), "stream 'Joints'", "not in the file", "'ArmJoints' (Mocap, 2")
    assert main(["import", str(path), "--joint-stream", "Markers", *o]) == 1
    _error(capsys, "stream 'Markers'", "time 2.255 s", "holds string samples")
    assert main(["import", str(path), *STREAMS, "--emg-channels", "EMG3", *o]) == 1
    _error(capsys, "stream 'Amplifier'", "time 0 s", "no sEMG channel 'EMG3'", "EMG1, EMG2")
    args = ["import", str(path), "--joint-stream", "ArmJoints", "--urdf", str(URDF)]
    assert main([*args, "--joint-names", "shoulder,wrist", *o]) == 1
    _error(capsys, "stream 'ArmJoints'", "time 0.2 s", "'wrist' is not a joint of")
    assert main(["import", str(path), "--joint-stream", "ArmJoints", "--segment", "1:2,5:9", *o])
    _error(capsys, "stream 'ArmJoints'", "empty segment", "segment 2 of 2")
    # unlabelled channels need names; out-of-order stamps are reported at their time
    bad = tmp_path / "bad.xdf"
    write_session_xdf(bad, labels=False, joint_fault=("swap", 50))
    assert main(["import", str(bad), "--joint-stream", "ArmJoints", *o]) == 1
    _error(capsys, str(bad), "stream 'ArmJoints'", "--joint-names")
    assert main(["import", str(bad), "--joint-stream", "ArmJoints", "--joint-names", "a,b", *o])
    _error(capsys, "time 0.7 s", "out of order", "follows a sample at 0.71 s")
    assert not out.exists()
    # a file that is not XDF
    junk = tmp_path / "junk.xdf"
    junk.write_bytes(b"not an xdf file")
    assert main(["import", str(junk), "--joint-stream", "ArmJoints", *o]) == 1
    _error(capsys, str(junk), "not an XDF file")


def test_a_gap_in_the_emg_is_an_error(tmp_path, capsys):
    t = 100.0 + 0.01 * np.arange(300)
    te = 100.0 + 0.001 * np.arange(3000)
    te = te[(te < 101.0) | (te > 101.05)]  # 50 ms of sEMG lost
    path = write_xdf(
        tmp_path / "gap.xdf",
        [
            XDFStream("J", "Mocap", "double64", 100.0, t, np.zeros((300, 1)), labels=["j1"]),
            XDFStream("E", "EMG", "float32", 1000.0, te, np.ones((te.size, 1)), labels=["m"]),
        ],
    )
    out = tmp_path / "out"
    assert main(
        ["import", str(path), "--joint-stream", "J", "--emg-stream", "E", "--out", str(out)]
    )
    _error(capsys, "stream 'E'", "time 0.999 s", "gap of 0.052 s")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rc = main(
            ["import", str(path), "--joint-stream", "J", "--emg-stream", "E", "--max-gap", "60"]
            + ["--out", str(out)]
        )
    assert rc == 0 and read_demo(out / "gap.csv").emg_time.size == np.sum(te <= t[-1])
