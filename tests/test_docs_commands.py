"""Every shell command of README.md, docs/quickstart.md and docs/own_data.md runs as written.

The commands are the fenced ``bash`` / ``sh`` / ``console`` blocks of the three files
(:func:`shell_blocks`; a ``console`` block's commands are its ``$ `` lines). Each block is
accounted for in :data:`BLOCKS` (a block added to a doc without an entry there fails
:func:`test_every_shell_block_of_the_docs_is_accounted_for`), and run one of four ways:

* **Install and test-suite lines** (the README's and the quickstart's ``python3.11 -m venv
  .venv``, ``pip install -e ...``, ``.venv/bin/python -m pytest -q``) cannot run inside the
  test suite: they would download the dependencies (no network here, minutes of it in CI)
  and run this suite from within itself. They are checked against ``.ci/run`` instead, which
  CI runs on a fresh clone and which runs them (venv from python3.11, ``pip install -e
  '.[test]'``, the same pytest line): textually, part by part.
* **Study commands** (the README's main job and the quickstart's two studies) are full
  studies (1.5-3 min each on 2 cores); neither doc gives them ``--quick``, so they run as
  written, in ``slow`` tests.
* **Commands on a study's output** (quickstart section 3 and its Python example of
  section 4) run after the quickstart's studies, in the same folder, as a reader would.
* **Commands on the reader's own files** (own_data.md sections 2-4: ``d1.csv``, ``d2.csv``,
  ``rest.csv``, ``mvc.csv``) run as written on stand-ins put under those names: the
  demonstrations and calibration recordings of a box ``--quick`` study (7-joint Panda files
  with ``k``, force and raw sEMG columns, what those commands expect).

own_data.md's two worked examples (sections 7 and 8) are run line by line, with checks of
their output, by tests/test_cli_robot.py and tests/io/test_docs.py; here it is only checked
that each of them still carries the marker those tests find it by.

How a block runs: its text, unchanged, as a ``bash -e -o pipefail -x`` script in a fresh
temporary folder that stands for the root of a clean checkout (nothing of an earlier run is
there; the blocks run here read no repository data). ``hsmmgmr``, ``python`` and
``.venv/bin/python`` are small shims calling this test's interpreter, which imports this
checkout's code (``PYTHONPATH``), so the commands test the code they sit beside.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shlex
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ("README.md", "docs/quickstart.md", "docs/own_data.md")
_FENCE = re.compile(r"^```(bash|sh|console)[ \t]*\n(.*?)^```[ \t]*$", re.M | re.S)

#: (doc, the block's first command) -> how it is exercised (module docstring)
BLOCKS = {
    ("README.md", "python3.11 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/python"
     " -m experiments.button_press --out results/button_press --jobs 0"): "install+study",
    ("docs/quickstart.md", "python3.11 -m venv .venv && .venv/bin/pip install -e ."): "install",
    ("docs/quickstart.md", ".venv/bin/python -m experiments.button_press --out "
     "results/button_press"): "quickstart",
    ("docs/quickstart.md", "D=results/button_press/seed_0/demos"): "quickstart",
    ("docs/own_data.md", "hsmmgmr check d1.csv d2.csv"): "own files",
    ("docs/own_data.md", "hsmmgmr fit d*.csv --states 15 --states-stiffness 20 --out "
     "skill.npz"): "own files",
    ("docs/own_data.md", "hsmmgmr reproduce skill.npz --start-from d1.csv --out "
     "traj.csv"): "own files",
    ("docs/own_data.md", "hsmmgmr check tests/data/planar/demos"): "tests/test_cli_robot.py",
    ("docs/own_data.md", "python -m tests.io.example_recordings recordings"):
        "tests/io/test_docs.py",
}  # fmt: skip


def _uncomment(line: str) -> str:
    """``line`` without its shell comment (a ``#`` at the start of a word, outside quotes)."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i].rstrip()
    return line.rstrip()


def commands(block: str, console: bool = False) -> list[str]:
    """The commands of a block as written: continuation lines joined (runs of blanks made
    one), comments and blank lines dropped (``console``: the ``$ `` lines, prompt removed)."""
    out, cur = [], ""
    for raw in block.splitlines():
        line = raw
        if console:
            if not line.startswith("$ "):
                continue
            line = line[2:]
        line = _uncomment(line).strip()
        if cur:
            line = cur + " " + line
        if line.endswith("\\"):
            cur = line[:-1].rstrip()
            continue
        cur = ""
        if line:
            out.append(re.sub(r"\s+", " ", line))
    return out


def shell_blocks(doc: str) -> list[tuple[str, str]]:
    """[(language, text)] of the fenced shell blocks of ``doc``."""
    text = (ROOT / doc).read_text(encoding="utf-8")
    return [(m.group(1), m.group(2)) for m in _FENCE.finditer(text)]


def block(doc: str, first: str) -> str:
    """The text of ``doc``'s shell block whose first command is ``first``."""
    for lang, text in shell_blocks(doc):
        cmds = commands(text, lang == "console")
        if cmds and cmds[0] == first:
            return text
    raise AssertionError(f"{doc}: no shell block starting with {first!r}")


def test_every_shell_block_of_the_docs_is_accounted_for():
    """The blocks of the three docs are exactly those of BLOCKS (a new or changed command
    needs its entry, i.e. a decision how it is tested), and the two worked examples carry
    the markers by which their tests find them."""
    found = []
    for doc in DOCS:
        for lang, text in shell_blocks(doc):
            cmds = commands(text, lang == "console")
            assert cmds, f"{doc}: a {lang} block without a command"
            found.append((doc, cmds[0]))
    assert sorted(found) == sorted(BLOCKS), (
        "the docs' shell blocks changed; add each new block to BLOCKS with how it is run:\n"
        + "\n".join(repr(b) for b in sorted(set(found) ^ set(BLOCKS)))
    )
    own = (ROOT / "docs" / "own_data.md").read_text(encoding="utf-8")
    for marker, test in (
        ("planar-example", "tests/test_cli_robot.py"),
        ("import-example", "tests/io/test_docs.py"),
    ):
        first = next(k[1] for k, v in BLOCKS.items() if v == test)
        m = re.search(rf"<!-- {marker}: {re.escape(test)} [^>]*-->\s*```bash\n(.*?)```", own, re.S)
        assert m and commands(m.group(1))[0] == first, marker
        assert f"<!-- {marker}" in (ROOT / test).read_text(encoding="utf-8"), test


def test_commands_parse_like_the_shell():
    """commands(): continuations joined, comments dropped, console prompts stripped."""
    text = "# a comment\nA=1   # set\nhsmmgmr fit x \\\n    --out y   # trailing\n\n"
    assert commands(text) == ["A=1", "hsmmgmr fit x --out y"]
    assert commands("$ ls -l\nfile.txt\n$ echo 'a # b'\n", console=True) == [
        "ls -l",
        "echo 'a # b'",
    ]


# ---------------------------------------------------------------------------------------
# install and test-suite lines: what .ci/run does on a fresh clone


def _ci_run() -> str:
    return (ROOT / ".ci" / "run").read_text(encoding="utf-8")


def _install_parts() -> list[str]:
    """Every '&&'-part of the docs' install blocks that sets up the venv or runs the suite."""
    parts = []
    for doc, first in BLOCKS:
        if BLOCKS[(doc, first)] not in ("install", "install+study"):
            continue
        for cmd in commands(block(doc, first)):
            parts += [p.strip() for p in cmd.split("&&")]
    return [p for p in parts if "experiments." not in p]


def test_install_and_test_commands_are_what_ci_runs():
    """The venv, install and pytest parts of README.md and quickstart.md, part by part,
    against .ci/run: the same interpreter (python3.11), the same venv folder, an editable
    install whose extras .ci/run's '.[test]' covers, and the same pytest line."""
    ci = _ci_run()
    parts = _install_parts()
    assert len(parts) >= 6, parts
    assert re.search(r"^PY=\$\{PYTHON:-python3\.11\}$", ci, re.M)
    assert '"$PY" -m venv .venv' in ci
    assert ".venv/bin/python -m pip install -q -e '.[test]'" in ci
    for p in parts:
        if p == "python3.11 -m venv .venv":
            continue
        m = re.fullmatch(r"\.venv/bin/pip install -e (\.|'\.\[(\w+)\]')", p)
        if m:
            assert m.group(2) in (None, "test"), p  # '.' and '.[test]': '.[test]' covers both
            continue
        assert p == "OPENBLAS_NUM_THREADS=1 .venv/bin/python -m pytest -q", p
        assert p in ci, p


# ---------------------------------------------------------------------------------------
# running blocks


def _shims(folder: Path) -> dict:
    """Shims for hsmmgmr, python and .venv/bin/python in ``folder``; the environment."""
    bindir = folder / ".shims"
    venv = folder / ".venv" / "bin"
    for d in (bindir, venv):
        d.mkdir(parents=True, exist_ok=True)
    py = shlex.quote(sys.executable)
    for path, body in (
        (bindir / "hsmmgmr", f'exec {py} -m hsmmgmr "$@"'),
        (bindir / "python", f'exec {py} "$@"'),
        (venv / "python", f'exec {py} "$@"'),
    ):
        path.write_text(f"#!/bin/sh\n{body}\n")
        path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return dict(
        os.environ,
        PATH=f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}",
        PYTHONPATH=str(ROOT),
        OPENBLAS_NUM_THREADS="1",
        OMP_NUM_THREADS="1",
        MPLBACKEND="Agg",
    )


def run_block(text: str, cwd: Path, timeout: float = 1800) -> subprocess.CompletedProcess:
    """``text`` as a bash script (-e, pipefail, -x: the failing line is named) in ``cwd``."""
    script = cwd / ".block.sh"
    script.write_text(text)
    proc = subprocess.run(
        ["bash", "-e", "-o", "pipefail", "-x", str(script)],
        cwd=cwd,
        env=_shims(cwd),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, (
        f"this block of the docs did not run as written:\n{text}\n"
        f"--- stdout (end) ---\n{proc.stdout[-3000:]}\n--- stderr (end) ---\n{proc.stderr[-4000:]}"
    )
    assert "Traceback" not in proc.stderr, proc.stderr[-4000:]
    return proc


def test_run_block_runs_the_text_as_written(tmp_path):
    """The runner: the shims stand for the installed commands, a failing line fails it."""
    proc = run_block(
        "D=out   # a variable\nmkdir -p $D && .venv/bin/python -c 'print(1 + 1)' > $D/two\n"
        "hsmmgmr --help > /dev/null\npython -c 'import hsmmgmr; print(hsmmgmr.__file__)'\n",
        tmp_path,
    )
    assert (tmp_path / "out" / "two").read_text() == "2\n"
    assert proc.stdout.splitlines()[-1] == str(ROOT / "hsmmgmr" / "__init__.py")
    with pytest.raises(AssertionError, match="did not run as written"):
        run_block("true\nfalse\ntrue\n", tmp_path)


def _results(path: Path) -> dict:
    res = json.loads(path.read_text())
    assert res["partial"] is False
    return res


def _same_results(a: dict, b: dict) -> None:
    """Equal but for how they ran (timings, figures' list, executor and worker count)."""

    def strip(r):
        r = {k: v for k, v in r.items() if k not in ("timings", "figures")}
        r["settings"] = {k: v for k, v in r["settings"].items() if k not in ("jobs", "executor")}
        return r

    sa, sb = strip(a), strip(b)
    for name in sa["conditions"]:
        assert sa["conditions"][name] == sb["conditions"][name], name
    assert sa == sb


@pytest.fixture(scope="module")
def quickstart(tmp_path_factory):
    """quickstart.md sections 2, 3 and 4 in one clean folder, in the order a reader runs them
    (the studies, then the hsmmgmr commands on their output, then the Python example)."""
    cwd = tmp_path_factory.mktemp("quickstart")
    doc = "docs/quickstart.md"
    studies = run_block(block(doc, ".venv/bin/python -m experiments.button_press --out "
                                   "results/button_press"), cwd)  # fmt: skip
    cli = run_block(block(doc, "D=results/button_press/seed_0/demos"), cwd)
    text = (ROOT / doc).read_text(encoding="utf-8")
    (py,) = re.findall(r"^## 4\. From Python\n.*?```python\n(.*?)^```", text, re.M | re.S)
    (cwd / "example.py").write_text(py)
    example = run_block("python example.py\n", cwd)
    return cwd, studies, cli, example


@pytest.mark.slow
def test_quickstart_runs_as_written(quickstart):
    """Sections 2-4 of quickstart.md: both studies write what the table of section 2 lists
    (2 seeds x 20 trials), the hsmmgmr commands write the skill, the two reproductions, the
    figures and compare both studies, and the Python example prints the rollout's outcome."""
    cwd, studies, cli, example = quickstart
    for task, out, figs in (
        ("button", cwd / "results" / "button_press", ("fig7_stiffness", "fig8_position_force")),
        ("box", cwd / "results" / "box_push", ("fig9_stiffness", "fig10_position_force")),
    ):
        res = _results(out / "results.json")
        assert res["task"] == task and res["settings"]["seeds"] == [0, 1]
        assert res["settings"]["trials"] == 20 and res["settings"]["quick"] is False
        for f in ("table_conditions.csv", "table_trials.csv"):
            assert (out / f).stat().st_size > 1000, f
        for f in ("fig6_joint_angles", *figs, "success_rates"):
            assert (out / f"{f}.png").stat().st_size > 10_000, f
        for seed in (0, 1):
            assert (out / f"seed_{seed}" / "skill.npz").is_file()
            demos = out / f"seed_{seed}" / "demos"
            assert (demos / "calibration_rest.csv").is_file() and (demos / "demo_00.csv").is_file()
    assert (cwd / "model.npz").is_file()
    for f in ("traj.csv", "sim.csv"):
        rows = list(csv.reader(line for line in open(cwd / f) if not line.startswith("#")))
        assert rows[0][0] == "time" and len(rows) > 100, f
    assert len(list((cwd / "figures").glob("*.png"))) >= 3
    # compare: one row per condition of each run (named by its folder), 2 x 20 trials
    for run, task in (("button_press", "button"), ("box_push", "box")):
        assert re.search(rf"^{run}\s+{task}\s+3\s+40\s", cli.stdout, re.M), cli.stdout[-3000:]
    last = example.stdout.strip().splitlines()[-1].split()
    assert last[0] in ("True", "False") and float(last[1]) >= 0.0


@pytest.mark.slow
def test_readme_main_study_runs_as_written(quickstart, tmp_path):
    """The README's main job: its install parts are .ci/run's (test above); its study part
    runs as written and gives the results of the quickstart's same study with the default
    --jobs (the README: "the results are the same for any --jobs")."""
    first = next(k[1] for k in BLOCKS if k[0] == "README.md")
    study = first.split("&&")[-1].strip()
    assert study.startswith(".venv/bin/python -m experiments.button_press ")
    assert "--quick" not in study
    run_block(study + "\n", tmp_path)
    mine = _results(tmp_path / "results" / "button_press" / "results.json")
    ref = _results(quickstart[0] / "results" / "button_press" / "results.json")
    assert mine["settings"]["jobs"] != ref["settings"]["jobs"]
    _same_results(mine, ref)


@pytest.mark.slow
def test_own_data_templates_run_as_written(tmp_path):
    """own_data.md sections 2-4 (check, the two fit lines, reproduce, plot) as written, on
    stand-ins named as the doc names the reader's files (d1.csv, d2.csv, rest.csv, mvc.csv:
    the demonstrations and calibrations of a box --quick study)."""
    src = tmp_path / "src"
    env = _shims(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "experiments.box_push", "--quick", "--no-figures"]
        + ["--out", str(src), "--no-compile-cache"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    cwd = tmp_path / "reader"
    cwd.mkdir()
    for a, b in (
        ("demo_00.csv", "d1.csv"),
        ("demo_01.csv", "d2.csv"),
        ("calibration_rest.csv", "rest.csv"),
        ("calibration_mvc.csv", "mvc.csv"),
    ):
        shutil.copy(src / "demos" / a, cwd / b)
    doc = "docs/own_data.md"
    outs = [run_block(block(doc, first), cwd) for d, first in BLOCKS if d == doc
            and BLOCKS[(d, first)] == "own files"]  # fmt: skip
    assert outs[0].stdout.count("7 joints") == 2, outs[0].stdout  # check: both files
    assert (cwd / "skill.npz").is_file() and (cwd / "traj.csv").is_file()
    assert len(list((cwd / "figs").glob("*.png"))) >= 3
