"""hsmmgmr._atomic: a failed write leaves the previous file; outputs are checked against inputs."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from hsmmgmr._atomic import WriteError, atomic_write, check_output, same_file, save_figure
from hsmmgmr.data import Demonstration, read_demo, write_demo


def test_a_failed_write_keeps_the_previous_file_and_leaves_no_temp(tmp_path):
    p = tmp_path / "f.txt"
    p.write_text("old")
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_write(p, "w") as fh:
            fh.write("new, half")
            raise RuntimeError("boom")
    assert p.read_text() == "old" and os.listdir(tmp_path) == ["f.txt"]
    with atomic_write(p, "w") as fh:
        fh.write("new")
    assert p.read_text() == "new" and os.listdir(tmp_path) == ["f.txt"]


def test_an_os_error_becomes_a_write_error_naming_the_file(tmp_path):
    p = tmp_path / "f.bin"
    p.write_bytes(b"old")
    with pytest.raises(WriteError) as info:
        with atomic_write(p) as fh:
            fh.write(b"x")
            raise OSError(28, "No space left on device")
    msg = str(info.value)
    assert msg.startswith(f"could not write {p}: No space left on device; free some disk space")
    assert "the previous file, if any, is unchanged" in msg and "[Errno" not in msg
    assert info.value.errno == 28 and isinstance(info.value, OSError)
    assert p.read_bytes() == b"old"
    with pytest.raises(WriteError, match="could not write .*create the folder first"):
        with atomic_write(tmp_path / "no" / "f.bin") as fh:
            pass


def test_mode_of_a_new_file_and_of_a_replaced_one(tmp_path):
    p = tmp_path / "new.txt"
    with atomic_write(p, "w") as fh:
        fh.write("x")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask  # as open() makes it, not 0600
    os.chmod(p, 0o640)
    with atomic_write(p, "w") as fh:
        fh.write("y")
    assert stat.S_IMODE(p.stat().st_mode) == 0o640


def test_a_link_is_followed_and_make_parents(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    with atomic_write(link, "w") as fh:
        fh.write("new")
    assert link.is_symlink() and real.read_text() == "new"
    with atomic_write(tmp_path / "a" / "b" / "c.txt", "w", make_parents=True) as fh:
        fh.write("z")
    assert (tmp_path / "a" / "b" / "c.txt").read_text() == "z"


def test_csv_writer_is_atomic(tmp_path, monkeypatch):
    """The CSV writer (write_demo) goes through atomic_write: a failure keeps the old file."""
    import hsmmgmr.data as data

    p = tmp_path / "d.csv"
    t = np.arange(5) * 0.01
    write_demo(p, Demonstration(time=t, q=np.zeros((5, 1))))
    before = p.read_bytes()

    class Full:
        def __init__(self, fh):
            self.fh = fh

        def write(self, text):
            self.fh.write(text[: len(text) // 2])
            raise OSError(28, "No space left on device")

    real = data.atomic_write

    def failing(path, mode="wb", **kw):
        from contextlib import contextmanager

        @contextmanager
        def cm():
            with real(path, mode, **kw) as fh:
                yield Full(fh)

        return cm()

    monkeypatch.setattr(data, "atomic_write", failing)
    with pytest.raises(WriteError, match="could not write"):
        write_demo(p, Demonstration(time=t, q=np.ones((5, 1))))
    assert p.read_bytes() == before
    assert read_demo(p).q.shape == (5, 1)


def test_save_figure_infers_the_format(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure()
    for name, magic in (("f.png", b"\x89PNG"), ("f.pdf", b"%PDF"), ("f", b"\x89PNG")):
        save_figure(fig, tmp_path / name, dpi=20)
        assert (tmp_path / name).read_bytes()[:4] == magic
    plt.close(fig)


def test_check_output_refuses_inputs_links_and_impossible_places(tmp_path):
    demo = tmp_path / "d.csv"
    demo.write_text("x")
    hard = tmp_path / "hard.csv"
    os.link(demo, hard)
    link = tmp_path / "soft.csv"
    link.symlink_to(demo)
    for out in (demo, hard, link, tmp_path / "." / "d.csv"):
        with pytest.raises(ValueError, match=r"--out .* is the input file .*d\.csv"):
            check_output(out, "--out", [None, demo])
    assert same_file(hard, demo) and not same_file(tmp_path / "other.csv", demo)
    with pytest.raises(ValueError, match=r"--out .* \(its file d\.csv\) is the input file"):
        check_output(tmp_path, "--out", [demo], kind="dir", files=["d.csv"])
    with pytest.raises(ValueError, match="is a folder; give a file name"):
        check_output(tmp_path, "--out", [])
    with pytest.raises(ValueError, match="is a file, not a folder"):
        check_output(demo, "--out", [], kind="dir")
    with pytest.raises(ValueError, match="is a file, so no folder can be made there"):
        check_output(demo / "sub" / "m.npz", "--out", [])
    # fine: a new file in a new folder, an existing output that is no input
    assert check_output(tmp_path / "new" / "m.npz", "--out", [demo]) == tmp_path / "new" / "m.npz"
    (tmp_path / "old.npz").write_bytes(b"")
    check_output(tmp_path / "old.npz", "--out", [demo])
