"""Tests of the demonstration CSV format (hsmmgmr/data.py)."""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsmmgmr.data import (
    CSVFormatError,
    Demonstration,
    EMGRecording,
    read_demo,
    read_demos,
    read_emg_recording,
    write_demo,
    write_emg_recording,
)
from hsmmgmr.exceptions import DataWarning

FIXTURES = Path(__file__).resolve().parent / "data"


def make_demo(seed: int = 0, n: int = 7, with_all: bool = True) -> Demonstration:
    """A demo with joints at 100 Hz and EMG at 200 Hz over 0.5 s, random values."""
    rng = np.random.default_rng(seed)
    t = np.arange(50) * 0.01
    te = np.arange(100) * 0.005  # every other EMG sample shares a timestamp with a joint one?
    T = t.size
    kw = {}
    if with_all:
        kw = dict(
            dq=rng.normal(size=(T, n)),
            k=rng.uniform(1, 80, size=(T, n)),
            force=rng.normal(size=(T, 3)) * 5,
            emg=rng.normal(size=(te.size, 2)) * 0.1,
            emg_time=te,
            emg_columns=("biceps", "triceps"),
            extra={"button_depth": rng.uniform(0, 0.01, size=T)},
            metadata={"fs_emg": "200", "fs_joint": "100", "task": "button"},
        )
    return Demonstration(time=t, q=rng.normal(size=(T, n)), **kw)


def assert_same(a: Demonstration, b: Demonstration) -> None:
    for name in ("time", "q", "dq", "k", "force", "emg", "emg_time"):
        x, y = getattr(a, name), getattr(b, name)
        if x is None:
            assert y is None, name
        else:
            assert y is not None and x.shape == y.shape, name
            # Exact equality: the writer must round-trip float64 bit for bit.
            assert np.array_equal(x, y), name
    assert a.emg_columns == b.emg_columns
    assert a.emg_kind == b.emg_kind
    assert a.extra.keys() == b.extra.keys()
    for key in a.extra:
        assert np.array_equal(a.extra[key], b.extra[key])
    assert a.metadata == b.metadata


# --------------------------------------------------------------------------- round trips


def test_round_trip_full(tmp_path):
    demo = make_demo()
    path = tmp_path / "demo_00.csv"
    write_demo(path, demo)
    back = read_demo(path)
    assert_same(demo, back)
    assert back.path == str(path)
    assert back.n_joints == 7 and back.n_samples == 50
    np.testing.assert_array_equal(back.emg_channel("triceps"), demo.emg[:, 1])
    np.testing.assert_array_equal(back.emg_channel("emg_biceps"), demo.emg[:, 0])


def test_file_layout_is_union_of_timestamps(tmp_path):
    """Read the written file with the csv module, independently of the loader."""
    demo = make_demo()
    path = tmp_path / "d.csv"
    write_demo(path, demo)
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    rows = list(csv.reader(lines))
    header, body = rows[0], rows[1:]
    assert header[:8] == ["time", "q1", "q2", "q3", "q4", "q5", "q6", "q7"]
    assert header[-2:] == ["emg_biceps", "emg_triceps"]
    times = np.array([float(r[0]) for r in body])
    expected = np.union1d(demo.time, demo.emg_time)
    np.testing.assert_array_equal(times, expected)
    iq1, iemg = header.index("q1"), header.index("emg_biceps")
    n_joint_rows = sum(1 for r in body if r[iq1] != "")
    n_emg_rows = sum(1 for r in body if r[iemg] != "")
    assert n_joint_rows == demo.n_samples
    assert n_emg_rows == demo.emg_time.size


def test_round_trip_minimal_and_other_joint_counts(tmp_path):
    for n in (1, 3, 7):
        demo = make_demo(seed=n, n=n, with_all=False)
        path = tmp_path / f"m{n}.csv"
        write_demo(path, demo)
        back = read_demo(path)
        assert_same(demo, back)
        assert back.dq is None and back.emg is None and back.emg_columns == ()


def test_round_trip_envelope(tmp_path):
    d = make_demo()
    env = Demonstration(
        time=d.time,
        q=d.q,
        emg=np.abs(d.emg),
        emg_time=d.emg_time,
        emg_columns=("env_biceps", "triceps"),  # a prefix given is stripped
        emg_kind="envelope",
    )
    assert env.emg_columns == ("biceps", "triceps")
    path = tmp_path / "e.csv"
    write_demo(path, env)
    assert "env_biceps" in path.read_text().splitlines()[0]
    assert_same(env, read_demo(path))


# arbitrary floats are implausible angles and times on purpose: only the round trip is tested
@pytest.mark.filterwarnings("ignore::hsmmgmr.exceptions.DataWarning")
@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.floats(allow_nan=False, allow_infinity=False, width=64),
        min_size=6,
        max_size=6,
    ),
    st.floats(min_value=-1e6, max_value=1e6, allow_nan=False),
)
def test_round_trip_exact_for_arbitrary_floats(tmp_path_factory, values, t0):
    """Any finite float64 (subnormals, huge, negative zero) comes back bit for bit."""
    path = tmp_path_factory.mktemp("h") / "d.csv"
    q = np.array(values).reshape(3, 2)
    t = t0 + np.array([0.0, 0.25, 0.5])
    if not np.all(np.diff(t) > 0):
        return
    demo = Demonstration(time=t, q=q)
    write_demo(path, demo)
    back = read_demo(path)
    assert back.q.tobytes() == demo.q.tobytes()
    assert back.time.tobytes() == demo.time.tobytes()


def test_emg_recording_round_trip_and_read_demo_refuses(tmp_path):
    rng = np.random.default_rng(3)
    rec = EMGRecording(
        time=np.arange(400) / 200.0,
        emg=rng.normal(size=(400, 2)),
        emg_columns=("biceps", "triceps"),
        metadata={"kind": "mvc", "fs_emg": "200"},
    )
    path = tmp_path / "calibration_mvc.csv"
    write_emg_recording(path, rec)
    back = read_emg_recording(path)
    np.testing.assert_array_equal(back.time, rec.time)
    np.testing.assert_array_equal(back.emg, rec.emg)
    assert back.emg_columns == rec.emg_columns and back.metadata == rec.metadata
    with pytest.raises(CSVFormatError, match=r"calibration_mvc\.csv.*row 3.*'q1'.*read_emg"):
        read_demo(path)


def test_read_emg_recording_from_demo(tmp_path):
    demo = make_demo()
    path = tmp_path / "d.csv"
    write_demo(path, demo)
    rec = read_emg_recording(path)
    np.testing.assert_array_equal(rec.emg, demo.emg)
    np.testing.assert_array_equal(rec.time, demo.emg_time)


def test_hand_written_file_with_comments_and_whitespace():
    demo = read_demo(FIXTURES / "good_hand_written.csv")
    assert demo.metadata == {"fs_emg": "200", "robot": "panda"}
    np.testing.assert_array_equal(demo.time, [0.0, 0.01, 0.02])
    np.testing.assert_array_equal(demo.q[:, 0], [0.1, 0.11, 0.12])
    np.testing.assert_array_equal(demo.emg_time, [0.0, 0.005, 0.01, 0.015, 0.02])
    np.testing.assert_array_equal(demo.emg[:, 1], [-0.02, 0.01, 0.0, 0.03, -0.01])
    assert demo.emg_columns == ("biceps", "triceps")


def test_arrays_are_read_only_copies():
    q = np.zeros((3, 2))
    d = Demonstration(time=[0.0, 1.0, 2.0], q=q)
    q[0, 0] = 5.0
    assert d.q[0, 0] == 0.0
    with pytest.raises(ValueError):
        d.q[0, 0] = 1.0


# --------------------------------------------------------------------------- broken files

# (fixture file, expected row, expected column, a word of the problem)
BROKEN = [
    ("bad_missing_time.csv", 2, "time", "missing"),
    ("bad_missing_q.csv", 1, "q2", "missing"),
    ("bad_non_numeric.csv", 4, "q2", "non-numeric"),
    ("bad_nan.csv", 3, "q1", "non-finite"),
    ("bad_inf.csv", 4, "emg_biceps", "non-finite"),
    ("bad_time_not_monotone.csv", 5, "time", "sorted"),
    ("bad_time_duplicate.csv", 4, "time", "sorted"),
    ("bad_ragged_short.csv", 3, "emg_triceps", "cells"),
    ("bad_ragged_long.csv", 4, "column 5", "cells"),
    ("bad_empty.csv", 1, "time", "empty"),
    ("bad_only_comments.csv", 2, "time", "empty"),
    ("bad_duplicate_column.csv", 2, "q1", "duplicated"),
    ("bad_partial_joint_row.csv", 4, "q2", "all empty"),
    ("bad_dq_count.csv", 1, "dq2", "dq1..dq2"),
    ("bad_force_pair.csv", 1, "fz", "triple"),
    ("bad_mixed_emg_kinds.csv", 1, "env_triceps", "either raw"),
    ("bad_empty_time_cell.csv", 3, "time", "empty time"),
    ("bad_blank_line.csv", 3, "time", "blank"),
    ("bad_no_samples_row.csv", 3, "q1", "no samples"),
]


@pytest.mark.parametrize("fname,row,column,word", BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_files_name_file_row_and_column(fname, row, column, word):
    path = FIXTURES / fname
    with pytest.raises(CSVFormatError) as info:
        read_demo(path)
    err = info.value
    msg = str(err)
    assert fname in msg
    assert f"row {row}" in msg, msg
    assert f"column {column!r}" in msg, msg
    assert word in msg, msg
    assert err.row == row and err.column == column and err.file == str(path)
    assert isinstance(err, ValueError)


def test_row_numbers_are_file_line_numbers():
    """Cross-check the reported row with an independent scan of the fixture for 'abc'."""
    path = FIXTURES / "bad_non_numeric.csv"
    lines = path.read_text().splitlines()
    line_no = next(i for i, ln in enumerate(lines, start=1) if "abc" in ln)
    with pytest.raises(CSVFormatError) as info:
        read_demo(path)
    assert info.value.row == line_no


def test_underscored_and_hex_numbers_rejected(tmp_path):
    # float() accepts '1_0' and 'infinity'; a data file should not.
    for bad in ("1_0", "0x10", "1e", "--1", "1.2.3", "infinity"):
        p = tmp_path / "x.csv"
        p.write_text(f"time,q1\n0,0\n1,{bad}\n")
        with pytest.raises(CSVFormatError, match=r"row 3, column 'q1'"):
            read_demo(p)


def test_trailing_blank_lines_and_crlf_allowed(tmp_path):
    p = tmp_path / "x.csv"
    p.write_bytes(b"time,q1\r\n0,1.5\r\n0.01,2.5\r\n\r\n\r\n")
    d = read_demo(p)
    np.testing.assert_array_equal(d.q[:, 0], [1.5, 2.5])


def test_read_demos_consistency(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    write_demo(a, make_demo(0))
    write_demo(b, make_demo(1, with_all=False))
    demos = read_demos([a, a])
    assert len(demos) == 2
    with pytest.raises(CSVFormatError, match=r"b\.csv.*columns differ"):
        read_demos([a, b])
    with pytest.raises(ValueError, match="at least one"):
        read_demos([])
    with pytest.raises(ValueError, match="list of paths"):
        read_demos(str(a))


# --------------------------------------------------------------------------- constructor checks


@pytest.mark.parametrize(
    "kwargs,word",
    [
        (dict(time=[0.0, 1.0], q=[[0.0], [np.nan]]), "q contains a non-finite"),
        (dict(time=[0.0, 0.0], q=[[0.0], [1.0]]), "strictly increasing"),
        (dict(time=[0.0, 1.0], q=[[0.0], [1.0], [2.0]]), "3 rows"),
        (dict(time=[0.0, 1.0], q=[[0.0], [1.0]], dq=[[0.0, 1.0], [1.0, 2.0]]), "dq must"),
        (dict(time=[0.0, 1.0], q=[[0.0], [1.0]], force=[[0.0], [1.0]]), "force must"),
        (dict(time=[0.0, 1.0], q=[[0.0], [1.0]], emg=[[0.0]]), "together"),
        (
            dict(time=[0.0], q=[[0.0]], emg=[[0.0]], emg_time=[0.0], emg_columns=("a", "b")),
            "2 names",
        ),
        (dict(time=[0.0], q=[[0.0]], emg=[[0.0]], emg_time=[0.0], emg_columns=("a b",)), "valid"),
        (
            dict(
                time=[0.0], q=[[0.0]], emg=[[0.0]], emg_time=[0.0], emg_columns=("a",), emg_kind="x"
            ),
            "emg_kind",
        ),
        (dict(time=[0.0], q=[[0.0]], extra={"q2": [0.0]}), "reserved"),
        (dict(time=[0.0], q=[[0.0]], extra={"emg_x": [0.0]}), "reserved"),
        (dict(time=[0.0], q=[[0.0]], extra={"depth": [0.0, 1.0]}), "samples"),
        (dict(time=[], q=np.zeros((0, 1))), "at least one"),
    ],
)
def test_demonstration_validation(kwargs, word):
    with pytest.raises(ValueError, match=word):
        Demonstration(**kwargs)


# --------------------------------------------------------------------------- delimiters, typos


def test_semicolon_and_tab_files_with_decimal_points_read_as_the_comma_file():
    ref = read_demo(FIXTURES / "good_comma_reference.csv")
    for name in ("good_semicolon.csv", "good_tab.csv"):
        d = read_demo(FIXTURES / name)
        assert_same(ref, d)


@pytest.mark.parametrize(
    "fname,sep", [("bad_semicolon_decimal_comma.csv", "';'"), ("bad_tab_decimal_comma.csv", "tab")]
)
def test_decimal_commas_are_refused_with_the_delimiter_named(fname, sep):
    # before: "required column 'time' is missing" (the whole header read as one column)
    with pytest.raises(CSVFormatError) as info:
        read_demo(FIXTURES / fname)
    msg = str(info.value)
    assert f"looks {sep}-separated with decimal commas" in msg, msg
    assert info.value.row == 2 and info.value.column == "time"
    assert "missing" not in msg


def test_space_separated_header_says_so(tmp_path):
    p = tmp_path / "spaces.csv"
    p.write_text("time q1\n0 1\n")
    with pytest.raises(CSVFormatError, match="separated by ' ' instead of ','"):
        read_demo(p)


def test_time_typo_gets_a_suggestion():
    with pytest.raises(CSVFormatError) as info:
        read_demo(FIXTURES / "bad_typo_tme.csv")
    assert "found 'tme': did you mean 'time'?" in str(info.value)
    assert info.value.column == "time"


def test_time_in_other_case_is_named_case_sensitive(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("Time,q1\n0,1\n")
    with pytest.raises(CSVFormatError, match=r"found 'Time': did you mean 'time'\? \(names are"):
        read_demo(p)


def test_reserved_lookalike_is_not_read_as_an_extra_signal():
    # before: 'K2' was read silently as an extra column and k2 was missing
    with pytest.raises(CSVFormatError) as info:
        read_demo(FIXTURES / "bad_typo_K2.csv")
    assert info.value.column == "K2" and info.value.row == 1
    assert "did you mean 'k2'?" in str(info.value)


@pytest.mark.parametrize(
    "name,meant",
    [("Q2", "q2"), ("q_2", "q2"), ("q02", "q2"), ("DQ1", "dq1"), ("FX", "fx"), ("EMG_x", "emg_x")],
)
def test_lookalikes_suggest_the_reserved_name(tmp_path, name, meant):
    p = tmp_path / "x.csv"
    p.write_text(f"time,q1,{name}\n0,1,2\n")
    with pytest.raises(CSVFormatError, match=f"did you mean '{meant}'"):
        read_demo(p)


def test_extra_columns_unlike_reserved_names_still_read(tmp_path):
    p = tmp_path / "x.csv"
    # 'Q1' beside 'q1' is a different signal, 'kp' and 'object_x' are not reserved-like
    p.write_text("time,q1,Q1,kp,object_x\n0,1,2,3,4\n")
    assert set(read_demo(p).extra) == {"Q1", "kp", "object_x"}


# --------------------------------------------------------------------------- unit warnings


def test_time_in_milliseconds_warns_naming_file_and_column():
    from hsmmgmr.exceptions import DataWarning

    with pytest.warns(DataWarning) as rec:
        read_demo(FIXTURES / "warn_time_ms.csv")
    msg = str(rec[0].message)
    assert "warn_time_ms.csv" in msg and "column 'time'" in msg and "time in ms?" in msg


def test_angles_in_degrees_warn_naming_file_and_column():
    from hsmmgmr.exceptions import DataWarning

    with pytest.warns(DataWarning) as rec:
        read_demo(FIXTURES / "warn_degrees.csv")
    assert len(rec) == 1
    msg = str(rec[0].message)
    assert "warn_degrees.csv" in msg and "column 'q1'" in msg and "'q3'" in msg
    assert "degrees?" in msg and "'q2'" not in msg


def test_plausible_files_do_not_warn(tmp_path):
    import warnings

    from hsmmgmr.exceptions import DataWarning

    path = tmp_path / "d.csv"
    d = make_demo()  # 100 Hz, |q| of normal samples < 2 pi
    write_demo(
        path,
        Demonstration(
            time=d.time,
            q=np.clip(d.q, -3, 3),
            emg=d.emg,
            emg_time=d.emg_time,
            emg_columns=d.emg_columns,
        ),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataWarning)
        read_demo(path)
        read_demo(FIXTURES / "good_hand_written.csv")


# --------------------------------------------------------------------------- paths, summary


def test_expand_demo_paths(tmp_path):
    from hsmmgmr.data import expand_demo_paths

    d = tmp_path / "demos"
    d.mkdir()
    for name in ("b.csv", "a.csv", "notes.txt", "C.CSV"):
        (d / name).write_text("time,q1\n0,1\n")
    single = tmp_path / "x.csv"
    single.write_text("time,q1\n0,1\n")
    got = expand_demo_paths([str(single), str(d)])
    assert got == [single, d / "C.CSV", d / "a.csv", d / "b.csv"]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match=f"^no CSV files in {empty}$"):
        expand_demo_paths([empty])
    # what the shell passes for 'empty/*.csv' when nothing matches
    with pytest.raises(ValueError, match=f"^no CSV files in {empty}"):
        expand_demo_paths([f"{empty}/*.csv"])
    with pytest.raises(ValueError, match=f"^no such file: {tmp_path}/nope.csv$"):
        expand_demo_paths([tmp_path / "nope.csv"])
    with pytest.raises(ValueError, match="single path"):
        expand_demo_paths(str(single))
    with pytest.raises(ValueError, match="no demonstration files"):
        expand_demo_paths([])


def test_read_demo_missing_file_and_folder_have_plain_messages(tmp_path):
    with pytest.raises(FileNotFoundError) as info:
        read_demo(tmp_path / "nope.csv")
    assert str(info.value) == f"no such file: {tmp_path / 'nope.csv'}"  # no '[Errno 2]'
    with pytest.raises(CSVFormatError, match="is a folder"):
        read_demo(tmp_path)


def test_describe_demo_against_an_independent_reading(tmp_path):
    from hsmmgmr.data import describe_demo

    demo = make_demo()
    path = tmp_path / "d.csv"
    write_demo(path, demo)
    info = describe_demo(path)
    header = next(ln for ln in path.read_text().splitlines() if not ln.startswith("#"))
    assert info["columns"] == header.split(",")
    assert info["joints"] == 7 and info["samples"] == 50
    assert info["rate_hz"] == pytest.approx(100.0, rel=1e-9)
    assert info["emg_rate_hz"] == pytest.approx(200.0, rel=1e-9)
    assert info["duration_s"] == pytest.approx(0.49)
    assert info["emg_channels"] == ["biceps", "triceps"] and info["emg_kind"] == "raw"
    assert info["emg_samples"] == 100
    assert info["has_dq"] and info["has_k"] and info["has_force"]
    assert info["extra"] == ["button_depth"] and info["delimiter"] == ","
    assert info["metadata"] == demo.metadata and info["warnings"] == []
    assert info["refusals"] == []
    ms = describe_demo(FIXTURES / "warn_time_ms.csv")
    # time in ms is what fit refuses (issue 25): reported as a refusal, not twice
    assert "time in ms?" in ms["refusals"][0]
    assert ms["warnings"] == []
    assert describe_demo(FIXTURES / "good_tab.csv")["delimiter"] == "\t"
    with pytest.raises(CSVFormatError, match="did you mean 'time'"):
        describe_demo(FIXTURES / "bad_typo_tme.csv")


# --------------------------------------------------------------------------- calibration files


def _calibration_pair(tmp_path, fs=200.0, swap=False):
    rng = np.random.default_rng(5)
    t = np.arange(600) / fs
    rest = EMGRecording(
        t, 0.01 * rng.normal(size=(600, 2)), ("biceps", "triceps"), metadata={"kind": "rest"}
    )
    mvc = EMGRecording(
        t, 0.5 * rng.normal(size=(600, 2)), ("biceps", "triceps"), metadata={"kind": "mvc"}
    )
    pr, pm = tmp_path / "cal_rest.csv", tmp_path / "cal_mvc.csv"
    write_emg_recording(pr, rest)
    write_emg_recording(pm, mvc)
    return pr, pm


def test_read_calibration_accepts_emg_only_and_selects_channels(tmp_path):
    from hsmmgmr.data import check_calibration, emg_rms, read_calibration

    pr, pm = _calibration_pair(tmp_path)
    rest = read_calibration(pr, "rest")
    mvc = read_calibration(pm, "mvc", channels=["triceps", "biceps"])
    assert mvc.emg_columns == ("triceps", "biceps")
    np.testing.assert_array_equal(mvc.emg[:, 0], read_emg_recording(pm).channel("triceps"))
    # RMS against numpy's std (population std of the mean-removed signal)
    np.testing.assert_allclose(emg_rms(rest), rest.emg.std(axis=0), rtol=1e-12)
    check_calibration(rest, mvc)  # channels matched by name, not position


def test_read_calibration_refuses_a_demonstration(tmp_path):
    from hsmmgmr.data import read_calibration

    path = tmp_path / "demo_00.csv"
    write_demo(path, make_demo())
    # before: read_emg_recording took the demo's EMG stream silently
    with pytest.raises(CSVFormatError) as info:
        read_calibration(path, "rest")
    msg = str(info.value)
    assert "demo_00.csv" in msg and "a demonstration (joint columns q1..q7)" in msg
    assert "rest calibration" in msg and info.value.column == "q1"


def test_read_calibration_refuses_swapped_kind_envelopes_and_missing_channel(tmp_path):
    from hsmmgmr.data import read_calibration

    pr, pm = _calibration_pair(tmp_path)
    with pytest.raises(CSVFormatError, match=r"cal_mvc\.csv.*kind=mvc.*swapped"):
        read_calibration(pm, "rest")
    with pytest.raises(CSVFormatError, match=r"cal_rest\.csv.*'emg_deltoid'.*no channel"):
        read_calibration(pr, "rest", channels=["biceps", "deltoid"])
    env = tmp_path / "env.csv"
    env.write_text("time,env_biceps\n0,0.1\n0.005,0.2\n")
    with pytest.raises(CSVFormatError, match="raw sEMG"):
        read_calibration(env, "mvc")
    with pytest.raises(ValueError, match="kind must be"):
        read_calibration(pr, "max")


def test_swapped_calibration_names_both_files_and_the_channel(tmp_path):
    from hsmmgmr.data import check_calibration, read_calibration

    pr, pm = _calibration_pair(tmp_path)
    rest, mvc = read_calibration(pr, "rest"), read_calibration(pm, "mvc")
    # the files given the other way round (metadata stripped, as a user's files may be)
    swapped_rest = EMGRecording(mvc.time, mvc.emg, mvc.emg_columns, path=mvc.path)
    swapped_mvc = EMGRecording(rest.time, rest.emg, rest.emg_columns, path=rest.path)
    with pytest.raises(ValueError) as info:
        check_calibration(swapped_rest, swapped_mvc)
    msg = str(info.value)
    assert "channel 'biceps'" in msg and "ch0" not in msg
    assert str(pm) in msg and str(pr) in msg and "swapped" in msg
    # one dead MVC channel: named by its name
    dead = EMGRecording(
        mvc.time,
        np.column_stack([mvc.emg[:, 0], rest.emg[:, 1] * 0.5]),
        mvc.emg_columns,
        path=mvc.path,
    )
    with pytest.raises(ValueError, match="channel 'triceps'"):
        check_calibration(rest, dead)
    slow = EMGRecording(mvc.time * 2, mvc.emg, mvc.emg_columns, path=mvc.path)
    with pytest.raises(ValueError, match="200 Hz.*100 Hz"):
        check_calibration(rest, slow)
    other = EMGRecording(mvc.time, mvc.emg, ("biceps", "deltoid"), path=mvc.path)
    with pytest.raises(ValueError, match="channel 'deltoid' is only in"):
        check_calibration(rest, other)


# --------------------------------------------------------------------------- issue 25: refusals


def _csv(path: Path, header: str, rows) -> Path:
    path.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return path


def test_zero_based_joint_columns_are_refused(tmp_path):
    """Issue 25, case 4: q0,q1,k0,k1 built a 1-joint skill and kept q0 as an extra column."""
    rows = [(0.01 * i, 0.1 * i, 0.2, 10, 10) for i in range(5)]
    p = _csv(tmp_path / "z.csv", "# a comment\ntime,q0,q1,k0,k1", rows)
    with pytest.raises(CSVFormatError) as info:
        read_demo(p)
    assert (info.value.row, info.value.column) == (2, "q0")
    assert "did you mean q1..q2? Rename q0..q1 to q1..q2" in str(info.value)
    p = _csv(tmp_path / "k.csv", "time,q1,q2,k0,k1", rows)
    with pytest.raises(CSVFormatError, match=r"column 'k0'.*did you mean k1\.\.k2"):
        read_demo(p)


def test_stiffness_must_be_positive_with_row_and_column(tmp_path):
    """Issue 25, case 3: negative or zero stiffness columns were accepted."""
    rows = [(0.01 * i, 0.1 * i, 0.2, 10, 10 - 5 * i) for i in range(5)]
    with pytest.raises(CSVFormatError) as info:
        read_demo(_csv(tmp_path / "k.csv", "# c\ntime,q1,q2,k1,k2", rows))
    assert (info.value.row, info.value.column) == (5, "k2")
    assert "stiffness 0.0 Nm/rad is not > 0 (3 such values in k1..k2)" in str(info.value)


def test_fit_problems_without_a_file_name_samples(tmp_path):
    """fit_problems on a Demonstration built in Python names sample indices and times."""
    from hsmmgmr.data import fit_problems

    t = np.arange(200) * 0.01
    t[120:] += 5.0
    q = np.column_stack([np.sin(t), np.cos(t)])
    (gap,) = fit_problems(Demonstration(time=t, q=q))
    assert "demonstration, column 'time': a gap of 5.01 s" in str(gap)
    assert "(sample 119, t=1.19 s)" in str(gap) and gap.row is None
    assert fit_problems(Demonstration(time=t, q=q), allow_gaps=True) == []


def test_read_demos_for_fit_does_not_repeat_its_refusal_as_a_warning(tmp_path):
    from hsmmgmr.data import read_demos_for_fit

    t = np.arange(100) * 10.0  # ms
    p = tmp_path / "ms.csv"
    write_demo(p, Demonstration(time=t, q=np.column_stack([t / 1000, t / 2000])))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(CSVFormatError, match="time in ms"):
            read_demos_for_fit([p])
    assert not [w for w in caught if "time in ms" in str(w.message)]
    with pytest.warns(DataWarning, match="time in ms"):
        read_demo(p)  # the Python reader still only warns
    with pytest.raises(ValueError, match="given 2 times"):
        read_demos_for_fit([p, tmp_path / "." / "ms.csv"])
