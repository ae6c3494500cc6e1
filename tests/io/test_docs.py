"""docs/own_data.md section 8 ("From a ROS bag / an XDF session") runs as written."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rosbags")
pytest.importorskip("pyxdf")

ROOT = Path(__file__).resolve().parents[2]


def _doc_lines() -> list[str]:
    text = (ROOT / "docs" / "own_data.md").read_text(encoding="utf-8")
    m = re.search(r"<!-- import-example[^>]*-->\s*```bash\n(.*?)```", text, re.S)
    assert m, "docs/own_data.md lost its import-example block"
    return [ln for ln in m.group(1).splitlines() if ln.strip()]


def test_docs_import_example_runs_as_written(tmp_path):
    """Every line of the block, from a folder holding a copy of the repository's URDFs (the
    repository's own code first on the path: tests.io and hsmmgmr of this checkout)."""
    from hsmmgmr.data import read_demo

    shutil.copytree(ROOT / "tests" / "data" / "robots", tmp_path / "tests" / "data" / "robots")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
    lines = _doc_lines()
    assert lines[0].startswith("python -m tests.io.example_recordings")
    assert all(ln.startswith("hsmmgmr ") for ln in lines[1:]) and len(lines) >= 5
    outs = []
    for ln in lines:
        words = shlex.split(ln)
        cmd = (
            [sys.executable, *words[1:]]
            if words[0] == "python"
            else [sys.executable, "-m", "hsmmgmr", *words[1:]]
        )
        r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"{ln}\n{r.stdout}\n{r.stderr}"
        assert "Traceback" not in r.stderr
        outs.append(r.stdout)
    bag = sorted((tmp_path / "imported" / "bag").glob("*.csv"))
    xdf = sorted((tmp_path / "imported" / "xdf").glob("*.csv"))
    assert [p.name for p in bag] == ["reach_ros2_00.csv", "reach_ros2_01.csv"]
    assert [p.name for p in xdf] == ["reach_00.csv", "reach_01.csv"]
    check = outs[3]
    assert check.count("2 joints, 251 samples over 2.5 s (100 Hz)") == 4, check
    assert check.count("sEMG: biceps, triceps (raw, 1000 Hz)") == 4, check
    assert (tmp_path / "imported" / "skill.npz").is_file()
    # the two recordings of the same reaches give the same joint angles
    for a, b in zip(bag, xdf, strict=True):
        da, db = read_demo(a), read_demo(b)
        assert da.q.shape == db.q.shape
        assert abs(da.q - db.q).max() < 1e-12
