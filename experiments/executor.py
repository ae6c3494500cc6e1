"""Where the studies' tasks run: one seam, two engines, chosen by name.

Every study submits its work (a seed's teacher run and training, then its rollouts) through an
:class:`Executor`:

- ``process`` (the default): this machine's process pool, ``--jobs N`` worker processes
  (``1``: everything in this process, ``0``: one per CPU core);
- ``ray``: a Ray cluster (``pip install -e '.[cluster]'``); ``--address ADDR`` joins a running
  one (``ray start --head`` on a lab machine or a SLURM allocation, docs/performance.md),
  without it a local one with ``--jobs`` CPUs is started and stopped with the study.

Why Ray rather than Dask: a study's tasks are coarse Python calls (a 15 s training, a 0.1-1 s
rollout) with a large worker state (the trained policies) shared by hundreds of them, which is
Ray's task-plus-object-store model; Ray's ``ray start`` joins nodes the same way on a lab
cluster and inside a SLURM allocation, and it is what the robot-learning community already
runs (RLlib, Ray Tune). Dask's distributed scheduler with dask-jobqueue would fit behind the
same seam: a class with this protocol's five methods, registered in :data:`ENGINES`.

The numbers do not depend on the engine or on the worker count: a task is a pure function of
its arguments (the studies seed every trial from its index), results are put back in
submission order by the caller, and the shared worker state is the same pickled bytes for
every engine (tested trial by trial).

The ``ray`` import happens only in :class:`RayExecutor`: without the extra, choosing it raises
:class:`EngineMissing`, which the entry points turn into one line and a non-zero exit. The
engines and their worker side live in :mod:`experiments.executor_engines`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any, Protocol

from experiments.executor_engines import (
    CLUSTER_HINT,
    EngineMissing,
    InlineExecutor,
    ProcessExecutor,
    RayExecutor,
    Shared,
    _cpu_count,
)

#: The engine names of ``--executor``.
ENGINES = ("process", "ray")


class Task(Protocol):
    """A submitted call: :class:`concurrent.futures.Future`'s ``done``/``result``/``cancel``."""

    def done(self) -> bool: ...

    def result(self) -> Any: ...

    def cancel(self) -> bool: ...


class Executor(Protocol):
    """The seam between a study and the engine that runs its tasks.

    ``submit(fn, *args, shared=s)`` calls ``fn(*args, value)`` on a worker, ``value`` being the
    object :meth:`share` was given (unpickled once per worker; :meth:`release` frees it once
    no task needs it any more); ``fn`` must be a module-level function. :meth:`wait` returns
    as soon as one of the given tasks is done. :meth:`stop` cancels what has not started and
    (``wait=True``) lets the running tasks finish.
    """

    name: str
    n_workers: int

    def share(self, obj: Any) -> Shared: ...

    def release(self, shared: Shared) -> None: ...

    def submit(self, fn: Callable, *args: Any, shared: Shared | None = None) -> Task: ...

    def wait(self, tasks: Sequence[Task], timeout: float | None = None) -> list[Task]: ...

    def stop(self, wait: bool = True) -> None: ...

    def close(self) -> None: ...


# ---------------------------------------------------------------------- choosing an engine
def make_executor(
    name: str = "process",
    jobs: int = 1,
    address: str | None = None,
    setup: Callable | None = None,
) -> Executor:
    """The executor ``name`` (:data:`ENGINES`) with ``jobs`` workers (0: one per CPU core of
    this machine, or of the joined cluster).

    Raises
    ------
    EngineMissing
        ``name="ray"`` without Ray installed.
    ValueError
        An unknown name, or ``address`` with the process pool.
    """
    if name == "process":
        if address:
            raise ValueError("--address is for --executor ray (the process pool is local)")
        n = int(jobs) if jobs and jobs > 0 else _cpu_count()
        return InlineExecutor(setup) if n <= 1 else ProcessExecutor(n, setup)
    if name == "ray":
        return RayExecutor(jobs, address, setup)
    raise ValueError(f"--executor must be one of {ENGINES}, got {name!r}")


def add_jobs_argument(ap, what: str = "workers") -> None:
    """Every study's ``--jobs`` (read by :func:`default_jobs`)."""
    ap.add_argument(
        "--jobs",
        type=int,
        default=None,
        help=f"{what} (0: one per CPU core, or every CPU of the Ray cluster; default 1 for the "
        "process pool, 0 for Ray); the results are the same for every value",
    )


def add_arguments(ap) -> None:
    """The executor's and the warm start's options of every study's command line."""
    g = ap.add_argument_group("where the work runs")
    g.add_argument(
        "--executor",
        choices=ENGINES,
        default="process",
        help="process: this machine's process pool (default); ray: a Ray cluster "
        f"({CLUSTER_HINT}). The results are the same for every executor and --jobs",
    )
    g.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="--executor ray: join the running cluster at ADDR (host:port, or 'auto' for the "
        "one `ray start` began on this node); without it a local cluster of --jobs CPUs",
    )
    g.add_argument(
        "--no-compile-cache",
        action="store_true",
        help="do not use JAX's persistent compilation cache (default: on, in "
        "$XDG_CACHE_HOME/hsmmgmr/jax, i.e. ~/.cache/hsmmgmr/jax; HSMMGMR_COMPILE_CACHE=0 turns "
        "it off, HSMMGMR_COMPILE_CACHE=DIR moves it)",
    )


def default_jobs(args) -> int:
    """``--jobs`` as given, else 1 for the process pool (one process, as before the seam) and
    0 (every CPU) for Ray."""
    if args.jobs is not None:
        return int(args.jobs)
    return 1 if args.executor == "process" else 0


def from_args(args, ap=None) -> Executor:
    """The executor of a parsed command line (:func:`add_arguments` and ``--jobs``); applies
    the warm start (:mod:`hsmmgmr._compile_cache`) here and on every worker. A missing engine
    exits with status 2 and one line (via ``ap.exit``) when ``ap`` is given, else raises."""
    from hsmmgmr import _compile_cache

    setup = None
    if not getattr(args, "no_compile_cache", False):
        folder = _compile_cache.enable()
        if folder is not None:
            setup = _compile_cache.Enable(str(folder))
    try:
        return make_executor(args.executor, default_jobs(args), args.address, setup)
    except (EngineMissing, ValueError) as exc:
        if ap is None:
            raise
        ap.exit(2, f"{ap.prog}: error: {exc}\n")


def run_ordered(
    executor: Executor,
    fn: Callable,
    items: Iterable,
    shared: Shared | None = None,
) -> list:
    """``[fn(item[, shared]) for item in items]`` on ``executor``, in order (no interrupt
    handling: for short helper maps; the studies keep their own loops)."""
    tasks = [executor.submit(fn, it, shared=shared) for it in items]
    return [t.result() for t in tasks]
