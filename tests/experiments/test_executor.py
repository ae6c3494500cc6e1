"""The executor seam (experiments.executor), the warm start and the sweep (experiments.sweep).

The engines are real: a spawned process pool, and a Ray cluster of 2 worker processes started
by a helper process that the study joins with ``--address`` (the cluster extra; skipped
without Ray). The studies' numbers must not depend on the executor: results.json and the trial
table of a --quick button study on Ray equal those of ``--executor process --jobs 1``.
"""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiments import executor as engines

ROOT = Path(__file__).resolve().parents[2]
ENV = {
    **os.environ,
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MPLBACKEND": "Agg",
    # the workers (spawned, Ray's) import this checkout's experiments package
    "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]),
}
RUN_ONLY = {"timings", "figures"}
HOW_IT_RAN = {"jobs", "executor"}


def _square_plus(x: int, shared: dict) -> tuple[int, int]:
    return x * x + shared["offset"], os.getpid()


def _fail(x: int) -> int:
    raise ValueError(f"task {x} failed")


@pytest.mark.parametrize("jobs", [1, 2])
def test_process_executor_keeps_order_and_ships_shared_state(jobs):
    ex = engines.make_executor("process", jobs)
    try:
        shared = ex.share({"offset": 10})
        tasks = [ex.submit(_square_plus, i, shared=shared) for i in range(12)]
        got = [t.result() for t in tasks]
    finally:
        ex.close()
    assert [v for v, _ in got] == [i * i + 10 for i in range(12)]
    pids = {p for _, p in got}
    assert (pids == {os.getpid()}) if jobs == 1 else (os.getpid() not in pids)
    assert ex.n_workers == jobs


def test_a_failed_task_raises_its_own_exception():
    ex = engines.make_executor("process", 1)
    t = ex.submit(_fail, 3)
    with pytest.raises(ValueError, match="task 3 failed"):
        t.result()


def test_unknown_engine_and_address_without_ray_are_refused():
    with pytest.raises(ValueError, match="--executor must be one of"):
        engines.make_executor("dask")
    with pytest.raises(ValueError, match="--address is for --executor ray"):
        engines.make_executor("process", 2, address="localhost:6379")


def test_ray_missing_exits_with_one_line_naming_the_extra(tmp_path):
    # a Python that cannot import ray (sys.modules["ray"] = None makes the import fail)
    code = (
        "import sys; sys.modules['ray'] = None\n"
        "from experiments.button_press import main\n"
        f"sys.exit(main(['--quick', '--executor', 'ray', '--out', {str(tmp_path)!r}]))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=ENV, capture_output=True, text=True
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install -e '.[cluster]'" in lines[0], proc.stderr
    assert not (tmp_path / "results.json").exists()


def test_compile_cache_folder_and_switches(tmp_path, monkeypatch):
    from hsmmgmr import _compile_cache as cc

    monkeypatch.delenv(cc.ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    try:
        import platformdirs  # noqa: F401
    except ImportError:
        assert cc.resolve() == tmp_path / "xdg" / "hsmmgmr" / "jax"
    monkeypatch.setenv(cc.ENV, "0")
    assert cc.resolve() is None and cc.enable() is None
    monkeypatch.setenv(cc.ENV, str(tmp_path / "mine"))
    assert cc.resolve() == tmp_path / "mine"


def test_the_library_never_sets_the_compilation_cache():
    """Importing and using hsmmgmr leaves JAX's cache setting alone (only entry points)."""
    code = (
        "import jax, numpy as np\n"
        "from hsmmgmr.models import HSMM\n"
        "x = np.cumsum(np.random.default_rng(0).normal(size=(60, 2)), axis=0)\n"
        "HSMM(n_states=2, n_iter=2).fit([x])\n"
        "print(repr(jax.config.jax_compilation_cache_dir))"
    )
    env = {k: v for k, v in ENV.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().splitlines()[-1] == "None"


@pytest.mark.parametrize("flag", [None, "--no-compile-cache"])
def test_the_cli_sets_the_cache_unless_told_not_to(tmp_path, flag):
    """`hsmmgmr` (an entry point) points JAX's cache at the user cache folder."""
    argv = ["fit", str(tmp_path / "missing.csv"), "--states", "3", "--out", str(tmp_path / "s")]
    code = (
        "import jax\n"
        "from hsmmgmr import cli\n"
        f"rc = cli.main({argv + ([flag] if flag else [])!r})\n"
        "print(rc, repr(jax.config.jax_compilation_cache_dir))"
    )
    env = {
        k: v
        for k, v in ENV.items()
        if k not in ("JAX_COMPILATION_CACHE_DIR", "HSMMGMR_COMPILE_CACHE")
    }
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True
    )
    rc, folder = proc.stdout.strip().splitlines()[-1].split(" ", 1)
    assert rc != "0"  # the demonstration file does not exist: the command fails, cleanly
    try:
        import platformdirs  # noqa: F401
    except ImportError:
        want = repr(str(tmp_path / "xdg" / "hsmmgmr" / "jax")) if flag is None else "None"
        assert folder == want, proc.stderr[-2000:]
    else:
        assert (folder == "None") == (flag is not None)


def _comparable(res: dict) -> dict:
    out = {k: v for k, v in res.items() if k not in RUN_ONLY}
    out["settings"] = {k: v for k, v in res["settings"].items() if k not in HOW_IT_RAN}
    return out


def _study(out: Path, *args: str, module: str = "experiments.button_press") -> dict:
    proc = subprocess.run(
        [sys.executable, "-m", module, "--quick", "--no-figures", "--out", str(out), *args],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads((out / "results.json").read_text())


_HEAD = """
import signal, sys, time
import ray
ctx = ray.init(address="local", num_cpus=2, include_dashboard=False)
print(ctx.address_info["gcs_address"], flush=True)
signal.signal(signal.SIGTERM, lambda *a: sys.exit(0))
while True:
    time.sleep(1)
"""


@pytest.fixture(scope="module")
def ray_cluster():
    """A real local Ray cluster of 2 worker CPUs, started by a helper process (its own
    process group) and shut down with it; yields its address."""
    pytest.importorskip("ray")
    head = subprocess.Popen(
        [sys.executable, "-c", _HEAD],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    )
    try:
        address = head.stdout.readline().strip()
        assert re.fullmatch(r"[\w.\-]+:\d+", address), address
        yield address
    finally:
        head.terminate()  # ray.shutdown() at exit stops the cluster's processes
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)


@pytest.mark.slow
def test_ray_cluster_gives_the_results_of_one_process(tmp_path, ray_cluster):
    ref = _study(tmp_path / "process1", "--executor", "process", "--jobs", "1")
    res = _study(tmp_path / "ray", "--executor", "ray", "--address", ray_cluster)
    assert res["settings"]["executor"] == "ray" and res["settings"]["jobs"] == 2
    a, b = _comparable(res), _comparable(ref)
    assert a["conditions"].keys() == b["conditions"].keys()
    for name in a["conditions"]:
        for ta, tb in zip(
            a["conditions"][name]["per_trial"], b["conditions"][name]["per_trial"], strict=True
        ):
            assert ta == tb, name  # trial by trial
    assert a == b
    trials = (tmp_path / "ray" / "table_trials.csv").read_text()
    assert trials == (tmp_path / "process1" / "table_trials.csv").read_text()


def _without_fit_times(res: dict) -> dict:
    """The reach study's training entry less its fit times (wall clock, run-only)."""
    for fit in res.get("training", {}).get("fit", {}).values():
        fit.pop("fit_s", None)
    return res


@pytest.mark.slow
@pytest.mark.parametrize(
    "module, args",
    [
        ("experiments.teleimpedance_button", ("--trials", "2")),
        ("experiments.emg_reach", ()),
    ],
)
def test_ray_cluster_gives_the_results_of_one_process_other_studies(
    tmp_path, ray_cluster, module, args
):
    ref = _study(tmp_path / "process1", "--jobs", "1", *args, module=module)
    res = _study(
        tmp_path / "ray", "--executor", "ray", "--address", ray_cluster, *args, module=module
    )
    assert res["settings"]["executor"] == "ray" and res["settings"]["jobs"] == 2
    assert _without_fit_times(_comparable(res)) == _without_fit_times(_comparable(ref))
    tables = sorted(p.name for p in (tmp_path / "process1").glob("table_*.csv"))
    assert tables
    for table in tables:
        ray_table = (tmp_path / "ray" / table).read_text()
        assert ray_table == (tmp_path / "process1" / table).read_text(), table


def test_ray_executor_local_cluster_keeps_order():
    pytest.importorskip("ray")
    ex = engines.make_executor("ray", 2)
    try:
        shared = ex.share({"offset": 1})
        tasks = [ex.submit(_square_plus, i, shared=shared) for i in range(10)]
        assert [t.result()[0] for t in tasks] == [i * i + 1 for i in range(10)]
        assert ex.n_workers == 2
        with pytest.raises(ValueError, match="task 4 failed"):
            ex.submit(_fail, 4).result()
    finally:
        ex.close()


# ------------------------------------------------------------------------------- the sweep
SWEEP = [
    "--study",
    "button_press",
    "--seeds",
    "0-1",
    "--set",
    "n_states_motion=4,5",
    "--quick",
    "--trials",
    "1",
    "--no-gain-sweep",
    "--jobs",
    "2",
]


def _sweep(out: Path) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, "-m", "experiments.sweep", *SWEEP, "--out", str(out)],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def _cells(out: Path) -> dict:
    return {
        p.parent.relative_to(out).as_posix(): _comparable(json.loads(p.read_text()))
        for p in sorted(out.glob("*/seed_*/results.json"))
    }


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_sweep_arguments():
    from experiments.sweep import parse_seeds, parse_set

    assert parse_seeds("0-3,7,2") == (0, 1, 2, 3, 7)
    assert parse_set(["n_states_motion=10,15", "var_floor=auto,none,0.01"]) == [
        ("n_states_motion", [10, 15]),
        ("var_floor", ["auto", None, 0.01]),
    ]
    for bad in (["K=3"], ["n_states_motion=0"], ["reproduction=eq20"], ["trials"]):
        with pytest.raises(ValueError):
            parse_set(bad)
    with pytest.raises(ValueError):
        parse_seeds("3-1")


@pytest.mark.slow
def test_sweep_grid_resume_and_interrupt(tmp_path):
    full = tmp_path / "full"
    _sweep(full)
    rows = list(csv.DictReader(open(full / "cells.csv")))
    assert {(r["setting"], r["seed"]) for r in rows} == {
        (f"n_states_motion={k}", s) for k in (4, 5) for s in ("0", "1")
    }
    summary = list(csv.DictReader(open(full / "summary.csv")))
    assert {r["setting"] for r in summary} == {"n_states_motion=4", "n_states_motion=5"}
    assert all(r["n_seeds"] == "2" for r in summary)
    assert (full / "summary.png").stat().st_size > 1000
    ref = _cells(full)
    assert len(ref) == 4
    for cell, res in ref.items():
        assert res["settings"]["states_motion"] == int(cell.split("=")[1][0])
        assert res["settings"]["seeds"] == [int(cell[-1])]

    # a rerun of a finished sweep runs nothing
    stamps = {p: p.stat().st_mtime_ns for p in full.glob("*/seed_*/results.json")}
    again = _sweep(full)
    assert "4 complete, 0 to run" in again.stdout
    assert "rollouts" not in again.stdout and "training" not in again.stdout
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps

    # Ctrl-C (SIGINT to the process group, as a terminal sends it) once a cell is complete
    part = tmp_path / "interrupted"
    proc = subprocess.Popen(
        [sys.executable, "-m", "experiments.sweep", *SWEEP, "--out", str(part)],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_default_sigint,
    )
    try:
        for line in proc.stdout:
            if re.search(r"^\[sweep\] cell .*: complete", line):
                os.killpg(proc.pid, signal.SIGINT)
                break
        rest, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, rest[-2000:] + err[-2000:]
    assert "Traceback" not in err, err[-3000:]
    done = {
        p.parent.relative_to(part).as_posix(): p.stat().st_mtime_ns
        for p in part.glob("*/seed_*/results.json")
        if json.loads(p.read_text())["partial"] is False
    }
    assert 1 <= len(done) < 4, done
    for cell in done:  # a finished cell is complete and has the uninterrupted numbers
        assert _cells(part)[cell] == ref[cell]
    time.sleep(0.01)
    resumed = _sweep(part)
    assert f"{len(done)} complete, {4 - len(done)} to run" in resumed.stdout
    # the finished cells were not run again, and every cell now has the same numbers
    for cell, stamp in done.items():
        assert (part / cell / "results.json").stat().st_mtime_ns == stamp
    assert _cells(part) == ref
    assert (part / "cells.csv").read_text() == (full / "cells.csv").read_text()


@pytest.mark.slow
def test_ray_cluster_gives_the_results_of_one_process_cooperative_holding(tmp_path, ray_cluster):
    """The cooperative-holding study on the seam: a --quick run (2 trials, 4 segments) on the
    real 2-CPU Ray cluster gives the results.json and tables of one process, less how it ran
    (its ``config`` records the executor and the worker count) and the wall times."""
    args = ("--trials", "2", "--segments", "4")
    mod = "experiments.cooperative_holding"
    ref = _study(tmp_path / "process1", "--jobs", "1", *args, module=mod)
    res = _study(
        tmp_path / "ray", "--executor", "ray", "--address", ray_cluster, *args, module=mod
    )
    assert res["config"]["executor"] == "ray" and res["config"]["jobs"] == 2
    assert ref["config"]["executor"] == "process" and ref["config"]["jobs"] == 1

    def same(r):
        out = {k: v for k, v in r.items() if k not in ("timings", "config")}
        out["config"] = {c: v for c, v in r["config"].items() if c not in ("jobs", "executor")}
        for cond in out["conditions"].values():  # a session's wall time is run-only
            for row in cond.get("rows", []):
                row.pop("wall_s", None)
        return out

    assert same(res) == same(ref)
    for table in ("conditions.csv", "learning_curve.csv"):  # trials.csv has the wall times
        ray_table = (tmp_path / "ray" / table).read_text()
        assert ray_table == (tmp_path / "process1" / table).read_text(), table


def test_a_ctrl_c_during_a_submit_is_not_lost():
    """A SIGINT that arrives while the process pool's submit runs, once all its workers run,
    raises KeyboardInterrupt as soon as submit returns: it is not dropped. (SIGINT used to be
    ignored around every submit, for the workers spawned there; a sweep submits a cell's
    rollouts in a burst, and a Ctrl-C in that burst was lost: the run went on to the end.)"""
    from experiments.executor_engines import ProcessExecutor

    ex = ProcessExecutor(2)
    real = ex._ex.submit
    try:
        first = [ex.submit(int, "7") for _ in range(2)]  # spawns both workers
        assert [f.result(timeout=120) for f in first] == [7, 7]

        def submit_interrupted(*a, **k):
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C, inside the pool's submit
            return real(*a, **k)

        ex._ex.submit = submit_interrupted
        with pytest.raises(KeyboardInterrupt):
            ex.submit(int, "8")
            for _ in range(200):  # the handler runs at the next bytecodes
                time.sleep(0.005)
    finally:
        ex._ex.submit = real
        ex.close()
