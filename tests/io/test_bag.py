"""hsmmgmr import on ROS bags written with rosbags' writers (ROS 1, ROS 2 MCAP and sqlite3):
the CSVs hold the source's signals on the source's stamps; bad recordings are one-line errors
naming file, topic and time, and nothing is written for them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from hsmmgmr.cli import main  # noqa: E402
from hsmmgmr.data import read_demo  # noqa: E402
from tests.io.recordings import (  # noqa: E402
    EMG_OFFSET,
    HF_AMP,
    T0_NS,
    force_recorded,
    force_true,
    write_bag,
)

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "tests" / "data" / "robots" / "planar_2link.urdf"
KINDS = {"ros1": "session.bag", "mcap": "session_mcap", "sqlite3": "session_sqlite3"}
# the importer's force: low-passed at 40 Hz and interpolated; against the slow part of the
# recorded force (5 N +- 3 N, 2 N, ...) it is within 5 mN, where the 180 Hz part is 1 N
FORCE_TOL = 5e-3


def _rel(ns) -> np.ndarray:
    return (np.asarray(ns, dtype=np.int64) - T0_NS).astype(np.float64) * 1e-9


def _one_line_error(capsys, *needles) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
    return err


@pytest.fixture(scope="module", params=list(KINDS))
def session(request, tmp_path_factory):
    d = tmp_path_factory.mktemp(request.param)
    path = d / KINDS[request.param]
    return request.param, path, write_bag(path, request.param)


def test_import_reproduces_the_bag_signals_on_its_stamps(session, tmp_path, capsys):
    kind, path, S = session
    out = tmp_path / "out"
    args = ["import", str(path), "--joints", "/joint_states", "--wrench", "/wrench"]
    args += ["--emg", "/emg", "--emg-offset", str(EMG_OFFSET), "--segment", "/demo_marker"]
    assert main([*args, "--out", str(out)]) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    stem = path.stem
    files = sorted(out.glob("*.csv"))
    assert [f.name for f in files] == [f"{stem}_00.csv", f"{stem}_01.csv"]
    assert printed.count(" -> ") == 2 and "2 joints (shoulder,elbow)" in printed
    cut = T0_NS + 2_250_000_000  # the Empty marker
    true_emg = S.emg_ns + int(round(EMG_OFFSET * 1e9))  # the amplifier's stamps on our clock
    for f, mask in zip(files, (S.joint_ns < cut, S.joint_ns >= cut), strict=True):
        d = read_demo(f)
        jns = S.joint_ns[mask]
        assert d.metadata["source_time0"] == f"{jns[0] // 10**9}.{jns[0] % 10**9:09d}"
        # joints: exactly the messages' values on their stamps, time from the first one
        np.testing.assert_allclose(d.time, (jns - jns[0]) * 1e-9, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(d.q, S.q[mask])
        np.testing.assert_array_equal(d.dq, S.dq[mask])
        # force: the slow part of the 500 Hz signal at the joint stamps; the 180 Hz part gone
        t = _rel(jns)
        assert np.max(np.abs(force_recorded(t) - force_true(t))) > 0.5 * HF_AMP
        np.testing.assert_allclose(d.force, force_true(t), rtol=0, atol=FORCE_TOL)
        # sEMG: every sample inside the joints' span, its own value, on its own stamp
        keep = (true_emg >= jns[0]) & (true_emg <= jns[-1])
        np.testing.assert_allclose(d.emg_time, (true_emg[keep] - jns[0]) * 1e-9, atol=1e-12)
        np.testing.assert_array_equal(d.emg, S.emg[keep])
        assert d.emg_columns == ("biceps", "triceps") and d.emg_kind == "raw"
        assert d.metadata["joint_names"] == "shoulder,elbow"
        assert d.metadata["fs_joint"] == "100" and d.metadata["fs_emg"] == "1000"
        assert d.metadata["force_frame"] == "base"
    assert main(["check", str(out)]) == 0
    assert "sEMG: biceps, triceps (raw, 1000 Hz)" in capsys.readouterr().out


def test_read_bag_without_segments_is_one_demonstration(session):
    from hsmmgmr.io import read_bag

    kind, path, S = session
    (d,) = read_bag(path, "/joint_states", joint_names="elbow,shoulder")
    np.testing.assert_array_equal(d.q, S.q[:, ::-1])  # picked and ordered by name
    assert d.force is None and not d.has_emg and d.metadata["segment"] == "1/1"
    assert d.metadata["joint_names"] == "elbow,shoulder"


def test_receive_times_and_multiarray_emg(tmp_path, capsys):
    from hsmmgmr.io import read_bag
    from tests.io.recordings import LATENCY

    path = tmp_path / "multi_mcap"
    S = write_bag(path, "mcap", duration=1.5, marker=None, wrench=False, emg="multiarray")
    (d,) = read_bag(path, "/joint_states", emg="/emg", stamps="log")
    # names from the MultiArray's layout label; times are the bag's receive times
    assert d.emg_columns == ("biceps", "triceps")
    jlog = S.joint_ns + LATENCY["joints"]
    np.testing.assert_allclose(d.time, (jlog - jlog[0]) * 1e-9, atol=1e-12)
    keep = (S.emg_log_ns >= jlog[0]) & (S.emg_log_ns <= jlog[-1])
    np.testing.assert_allclose(d.emg_time, (S.emg_log_ns[keep] - jlog[0]) * 1e-9, atol=1e-12)
    np.testing.assert_array_equal(d.emg, S.emg[keep])
    # without names in the message, --emg-channels names the channels
    path = tmp_path / "unnamed_mcap"
    write_bag(path, "mcap", duration=1.0, marker=None, wrench=False, emg="multiarray", emg_label="")
    out = tmp_path / "out"
    base = ["import", str(path), "--joints", "/joint_states", "--emg", "/emg", "--out", str(out)]
    assert main(base) == 1
    _one_line_error(capsys, str(path), "topic '/emg'", "time ", "--emg-channels")
    assert not out.exists()
    assert main([*base, "--emg-channels", "biceps,triceps"]) == 0
    assert read_demo(out / "unnamed_mcap.csv").emg_columns == ("biceps", "triceps")


def test_bool_markers_and_segment_times_cut_the_same_demonstrations(tmp_path):
    from hsmmgmr.io import read_bag

    path = tmp_path / "bool.bag"
    marks = (0.505, 2.005, 2.505, 4.005)  # between joint samples: no tie to round
    S = write_bag(path, "ros1", marker="bool", marker_times=marks)
    by_marker = read_bag(path, "/joint_states", segment="/demo_marker")
    start = (S.start_ns - T0_NS) * 1e-9  # segment times count from the bag's first message
    spans = [(marks[0] - start, marks[1] - start), (marks[2] - start, marks[3] - start)]
    by_time = read_bag(path, "/joint_states", segment=spans)
    assert len(by_marker) == len(by_time) == 2
    for a, b, (lo, hi) in zip(by_marker, by_time, (marks[:2], marks[2:]), strict=True):
        np.testing.assert_array_equal(a.q, b.q)
        t = _rel(S.joint_ns)
        inside = (t >= lo) & (t <= hi)
        np.testing.assert_array_equal(a.q, S.q[inside])


def test_urdf_joints_are_picked_from_a_larger_joint_state(tmp_path, capsys):
    path = tmp_path / "grip_mcap"
    S = write_bag(path, "mcap", duration=1.0, marker=None, wrench=False, emg=None, extra_joint=True)
    out = tmp_path / "out"
    base = ["import", str(path), "--joints", "/joint_states", "--out", str(out)]
    assert main([*base, "--urdf", str(URDF)]) == 0
    d = read_demo(out / "grip_mcap.csv")
    np.testing.assert_array_equal(d.q, S.q)  # shoulder, elbow: the URDF's; gripper dropped
    assert d.metadata["joint_names"] == "shoulder,elbow"
    # without the URDF every joint of the message is read
    assert main(base) == 0
    assert read_demo(out / "grip_mcap.csv").n_joints == 3


# ------------------------------------------------------------------------- bad recordings


def _bad(tmp_path, capsys, kind="mcap", extra=(), needles=(), **bag_kw):
    name = "bad.bag" if kind == "ros1" else f"bad_{kind}"
    path = tmp_path / name
    write_bag(path, kind, duration=bag_kw.pop("duration", 3.0), **bag_kw)
    out = tmp_path / "out"
    rc = main(["import", str(path), "--joints", "/joint_states", *extra, "--out", str(out)])
    assert rc == 1
    err = _one_line_error(capsys, str(path), *needles)
    assert not out.exists() or not any(out.iterdir()), "nothing is written for a bad recording"
    return err


def test_missing_topic(tmp_path, capsys):
    err = _bad(tmp_path, capsys, extra=["--wrench", "/ft_sensor"], needles=["topic '/ft_sensor'"])
    assert "not in the bag" in err and "/wrench (geometry_msgs/msg/WrenchStamped)" in err


def test_topic_of_the_wrong_type(tmp_path, capsys):
    err = _bad(
        tmp_path,
        capsys,
        kind="ros1",
        extra=["--wrench", "/wrench"],
        wrench_type="std_msgs/msg/String",
        needles=["topic '/wrench'", "time 0.0002 s", "std_msgs/msg/String"],
    )
    assert "needs geometry_msgs/msg/WrenchStamped" in err
    _bad(tmp_path / "j", capsys, extra=["--emg", "/joint_states"], needles=["no numeric 'data'"])


def test_joint_names_that_are_not_in_the_urdf(tmp_path, capsys):
    err = _bad(
        tmp_path,
        capsys,
        extra=["--urdf", str(URDF), "--joint-names", "shoulder,gripper"],
        extra_joint=True,
        needles=["topic '/joint_states'", "time 0.1997 s", "'gripper'", "planar_2link.urdf"],
    )
    assert "shoulder, elbow" in err  # the URDF's joints are listed
    _bad(
        tmp_path / "n",
        capsys,
        extra=["--joint-names", "shoulder,wrist"],
        needles=["topic '/joint_states'", "no joint 'wrist'", "shoulder, elbow"],
    )


@pytest.mark.parametrize(
    ("fault", "needles"),
    [
        (("swap", 100), ["time 1.1997 s", "out of order", "follows a sample at 1.2097 s"]),
        (("dup", 100), ["time 1.1997 s", "duplicate stamp", "sample 102 of"]),
        (("gap", 1.0, 1.5), ["time 0.9997 s", "gap of 0.5 s", "50 sample intervals"]),
    ],
)
def test_stamps_out_of_order_repeated_or_with_a_gap(tmp_path, capsys, fault, needles):
    _bad(
        tmp_path,
        capsys,
        joint_fault=fault,
        marker=None,
        needles=["topic '/joint_states'", *needles],
    )


def test_empty_segment(tmp_path, capsys):
    err = _bad(
        tmp_path,
        capsys,
        extra=["--segment", "/demo_marker"],
        marker_times=(1.0, 1.005),
        needles=["topic '/joint_states'", "empty segment", "segment 2 of 3"],
    )
    assert "time 0.9997 s" in err  # the cut, in seconds from the bag's first message
    _bad(tmp_path / "t", capsys, extra=["--segment", "0:1,5:6"], needles=["segment 2 of 2"])


def test_one_bad_recording_does_not_stop_the_others(tmp_path, capsys):
    good, bad = tmp_path / "good_mcap", tmp_path / "bad_mcap"
    write_bag(good, "mcap", duration=1.0, marker=None)
    write_bag(bad, "mcap", duration=1.0, marker=None, joint_fault=("dup", 10))
    out = tmp_path / "out"
    assert (
        main(["import", str(bad), str(good), "--joints", "/joint_states", "--out", str(out)]) == 1
    )
    _one_line_error(capsys, str(bad), "duplicate stamp")
    assert [p.name for p in out.iterdir()] == ["good_mcap.csv"]
