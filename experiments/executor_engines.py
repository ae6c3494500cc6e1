"""The engines behind :mod:`experiments.executor`'s seam: every task in this process
(:class:`InlineExecutor`), this machine's process pool (:class:`ProcessExecutor`) and a Ray
cluster (:class:`RayExecutor`), with the worker side they share (the setup run once per
worker, the cache of shared values, the call of one task). Moved out of
:mod:`experiments.executor` unchanged; the studies choose an engine there, by name.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import itertools
import os
import pickle
import signal
import tempfile
import threading
import time
import uuid
from collections import OrderedDict, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: What to install for the cluster engine (the one line printed when it is missing).
CLUSTER_HINT = "pip install -e '.[cluster]'"
#: Worker-side cache of shared states: a sweep interleaves a few cells' rollouts on a worker.
_SHARED_CACHE_SIZE = 4


class EngineMissing(RuntimeError):
    """The chosen engine is not installed (the message names the extra to install)."""


@dataclass(frozen=True)
class Shared:
    """A value that many tasks of a worker need (a seed's policies and references): shipped
    once per worker, not once per task, and loaded there as an unpickled copy.

    ``payload``: the pickled bytes (in this process), a file path (process pool) or a
    one-element list holding a Ray object reference (nested, so that Ray hands the task the
    reference and the worker fetches the bytes once).
    """

    key: str
    payload: Any


# ------------------------------------------------------------------------- the worker side
_SETUP_DONE: set = set()
_SHARED: OrderedDict = OrderedDict()


def _setup(setup: Callable[[], None] | None) -> None:
    """Run ``setup`` (the JAX compilation cache of the entry point) once per worker process."""
    if setup is None:
        return
    key = repr(setup)
    if key not in _SETUP_DONE:
        setup()
        _SETUP_DONE.add(key)


def _load(shared: Shared) -> Any:
    obj = _SHARED.get(shared.key)
    if obj is not None:
        _SHARED.move_to_end(shared.key)
        return obj
    p = shared.payload
    if isinstance(p, bytes | bytearray):
        blob = p
    elif isinstance(p, str):
        blob = Path(p).read_bytes()
    else:  # [ray.ObjectRef]
        import ray

        blob = ray.get(p[0])
    obj = pickle.loads(blob)
    _SHARED[shared.key] = obj
    while len(_SHARED) > _SHARED_CACHE_SIZE:
        _SHARED.popitem(last=False)
    return obj


def _call(fn: Callable, args: tuple, shared: Shared | None, setup: Callable | None) -> Any:
    """What a worker runs for one task."""
    _setup(setup)
    if shared is None:
        return fn(*args)
    return fn(*args, _load(shared))


def _pool_init(setup: Callable | None) -> None:
    """A pool process leaves Ctrl-C to the parent: a terminal sends SIGINT to the whole
    process group, and a worker interrupted while it waits for work dies with a traceback of
    its own (one per worker) and breaks the pool."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _setup(setup)


def _sigint_ignored():
    """Context: SIGINT ignored while worker processes are spawned (a spawned child that gets
    SIGINT before its initializer ran dies with a traceback; a signal ignored at exec stays
    ignored in the new interpreter), the parent's handler restored at once."""

    class _Ctx:
        def __enter__(self):
            self.old = None
            if threading.current_thread() is threading.main_thread():
                self.old = signal.signal(signal.SIGINT, signal.SIG_IGN)

        def __exit__(self, *exc):
            if self.old is not None:
                signal.signal(signal.SIGINT, self.old)

    return _Ctx()


def _cpu_count() -> int:
    return max(1, os.cpu_count() or 1)


# ---------------------------------------------------------------------------- in this process
class _LazyTask:
    """A task of :class:`InlineExecutor`: run when waited for, in submission order."""

    def __init__(self, seq: int, fn: Callable, args: tuple):
        self.seq, self._fn, self._args = seq, fn, args
        self._state = "pending"  # pending | done | failed | cancelled
        self._value: Any = None

    def run(self) -> None:
        if self._state != "pending":
            return
        try:
            self._value = self._fn(*self._args)
            self._state = "done"
        except KeyboardInterrupt:
            self._state = "cancelled"
            raise
        except BaseException as exc:  # noqa: BLE001 - re-raised by result()
            self._value, self._state = exc, "failed"

    def done(self) -> bool:
        return self._state in ("done", "failed", "cancelled")

    def cancelled(self) -> bool:
        return self._state == "cancelled"

    def result(self) -> Any:
        self.run()
        if self._state == "failed":
            raise self._value
        if self._state == "cancelled":
            raise cf.CancelledError()
        return self._value

    def exception(self):
        return self._value if self._state == "failed" else None

    def cancel(self) -> bool:
        if self._state == "pending":
            self._state = "cancelled"
            return True
        return False


class InlineExecutor:
    """``--executor process --jobs 1``: every task in this process, in submission order, when
    the caller waits for it (so progress lines come as the tasks finish). A shared value is
    still an unpickled copy, as on a worker: the caller's objects are never run."""

    name = "process"
    n_workers = 1

    def __init__(self, setup: Callable | None = None):
        self._setup = setup
        self._seq = itertools.count()
        self._pending: list[_LazyTask] = []

    def share(self, obj: Any) -> Shared:
        # a key unique in this process: the cache of shared values outlives the executor
        return Shared(f"inline-{uuid.uuid4().hex}", pickle.dumps(obj))

    def release(self, shared: Shared) -> None:
        _SHARED.pop(shared.key, None)

    def submit(self, fn: Callable, *args: Any, shared: Shared | None = None) -> _LazyTask:
        t = _LazyTask(next(self._seq), _call, (fn, args, shared, self._setup))
        self._pending.append(t)
        return t

    def wait(self, tasks: Sequence[_LazyTask], timeout: float | None = None) -> list:
        done = [t for t in tasks if t.done()]
        if done:
            return done
        first = min((t for t in tasks if not t.done()), key=lambda t: t.seq, default=None)
        if first is not None:
            first.run()
            return [first]
        return []

    def stop(self, wait: bool = True) -> None:
        for t in self._pending:
            t.cancel()
        self._pending.clear()

    def close(self) -> None:
        self.stop()


# ------------------------------------------------------------------------ the process pool
class ProcessExecutor:
    """``--executor process --jobs N`` (N >= 2): N spawned worker processes on this machine
    (JAX is multithreaded: never fork it), started with SIGINT ignored and kept for the whole
    study or sweep, so that a seed's training and the rollouts share them."""

    name = "process"

    def __init__(self, n_workers: int, setup: Callable | None = None):
        import multiprocessing as mp

        self.n_workers = int(n_workers)
        self._setup = setup
        self._ex = cf.ProcessPoolExecutor(
            self.n_workers,
            mp_context=mp.get_context("spawn"),
            initializer=_pool_init,
            initargs=(setup,),
        )
        self._dir = tempfile.TemporaryDirectory(prefix="hsmmgmr-shared-")
        self._futures: list[cf.Future] = []

    def share(self, obj: Any) -> Shared:
        # one file per shared value: a pool cannot address a given worker, so each worker
        # reads it once on its first task that needs it (the same bytes as the other engines)
        path = Path(self._dir.name) / f"shared-{uuid.uuid4().hex}.pkl"
        path.write_bytes(pickle.dumps(obj))
        return Shared(path.name, str(path))

    def release(self, shared: Shared) -> None:
        # a sweep shares one state per cell: do not keep them all on disk
        Path(shared.payload).unlink(missing_ok=True)

    def submit(self, fn: Callable, *args: Any, shared: Shared | None = None) -> cf.Future:
        # The pool spawns its processes on demand, inside submit: SIGINT is ignored there
        # until all of them run. Not after: an ignored SIGINT is dropped, and a sweep or study
        # that submits a cell's rollouts in a burst spends much of its time inside submit, so
        # a Ctrl-C at that moment was lost and the run went on to the end (measured: the
        # sweep's Ctrl-C test, 1 of 2 full CI runs on a fast host). Once n_workers processes
        # run, submit spawns none (a dead worker breaks the pool instead of being replaced).
        procs = getattr(self._ex, "_processes", None)
        spawning = procs is None or len(procs) < self.n_workers
        with _sigint_ignored() if spawning else contextlib.nullcontext():
            f = self._ex.submit(_call, fn, args, shared, self._setup)
        self._futures.append(f)
        return f

    def wait(self, tasks: Sequence[cf.Future], timeout: float | None = None) -> list:
        done, _ = cf.wait(tasks, timeout=timeout, return_when=cf.FIRST_COMPLETED)
        return list(done)

    def stop(self, wait: bool = True) -> None:
        # the pending futures are cancelled here, one by one, and the pool is then shut down
        # without cancel_futures: on CPython 3.11 shutdown(wait=True, cancel_futures=True)
        # right after a Ctrl-C hung in one of two full CI runs of the Ctrl-C test ("waiting for
        # the running rollouts", never returning; not reproduced in 10 runs alone): a suspected
        # race inside the pool's manager thread, not proven
        for f in self._futures:
            f.cancel()
        if wait:
            self._ex.shutdown(wait=True)
        else:
            self._terminate()

    def _terminate(self) -> None:
        # the running tasks are not waited for (a second Ctrl-C, a failed task): end the
        # worker processes, which ignore SIGINT, instead of joining them at exit
        procs = list(getattr(self._ex, "_processes", {}).values())
        self._ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)

    def close(self) -> None:
        for f in self._futures:
            f.cancel()
        self._ex.shutdown(wait=True)
        self._dir.cleanup()


# --------------------------------------------------------------------------------- Ray
class _RayTask:
    """A Ray task, submitted when fewer than the executor's limit are in flight."""

    def __init__(self, ex: RayExecutor, seq: int, name: str, args: tuple):
        self.ex, self.seq, self.name, self.args = ex, seq, name, args
        self.ref = None
        self._state = "queued"  # queued | submitted | done | failed | cancelled
        self._value: Any = None

    def done(self) -> bool:
        return self._state in ("done", "failed", "cancelled")

    def cancelled(self) -> bool:
        return self._state == "cancelled"

    def cancel(self) -> bool:
        if self._state == "queued":
            self._state = "cancelled"
            return True
        return False

    def _finish(self) -> None:
        import ray

        try:
            self._value, self._state = ray.get(self.ref), "done"
        except ray.exceptions.TaskCancelledError:
            self._state = "cancelled"
        except ray.exceptions.RayTaskError as exc:
            # the task's own exception, re-raised here as the process pool does
            cause = exc.as_instanceof_cause() if hasattr(exc, "as_instanceof_cause") else exc
            self._value, self._state = cause, "failed"
        except Exception as exc:  # noqa: BLE001 - a lost worker or node
            self._value, self._state = exc, "failed"

    def exception(self):
        return self._value if self._state == "failed" else None

    def result(self) -> Any:
        while not self.done():
            self.ex.wait([self])
        if self._state == "failed":
            raise self._value
        if self._state == "cancelled":
            raise cf.CancelledError()
        return self._value


class RayExecutor:
    """``--executor ray``: tasks on a Ray cluster.

    ``address``: join that running cluster (``"auto"``: the one started on this node by
    ``ray start``); None: start a local one with ``n_workers`` CPUs (0: one per core), shut
    down by :meth:`close`. On a joined cluster ``n_workers`` caps the tasks in flight (0: no
    cap beyond the cluster's CPUs). Each task asks for one CPU; a task lost with its worker
    or node is run again by Ray (same arguments: same result).
    """

    name = "ray"

    def __init__(
        self, n_workers: int = 0, address: str | None = None, setup: Callable | None = None
    ):
        try:
            import ray
        except ImportError:
            raise EngineMissing(f"--executor ray needs the cluster extra: {CLUSTER_HINT}") from None
        self._ray = ray
        self._setup = setup
        self._own = False
        if not ray.is_initialized():
            if address:
                ray.init(address=address, log_to_driver=True)
            else:
                self._local_env()
                ray.init(
                    # "local": a new cluster of our own, never one that `ray start` or
                    # $RAY_ADDRESS left on this machine (ray.init's default would join it)
                    address="local",
                    num_cpus=int(n_workers) if n_workers and n_workers > 0 else _cpu_count(),
                    include_dashboard=False,
                    log_to_driver=True,
                )
                self._own = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.n_workers = int(n_workers) if n_workers and n_workers > 0 else cpus
        # in flight: a small queue beyond the running tasks keeps the workers fed; on a joined
        # cluster with an explicit count, at most that many run at a time
        explicit = bool(address) and n_workers and n_workers > 0
        self._limit = self.n_workers if explicit else 2 * max(self.n_workers, cpus)
        self._remote = ray.remote(num_cpus=1)(_call)
        self._seq = itertools.count()
        self._queue: deque[_RayTask] = deque()  # submitted here, not yet to Ray
        self._running: dict = {}  # ref -> task

    @staticmethod
    def _local_env() -> None:
        # the local cluster's workers inherit this environment: let them import this checkout's
        # `experiments` (not an installed package) as the driver does
        root = str(Path(__file__).resolve().parents[1])
        parts = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
        if root not in parts:
            os.environ["PYTHONPATH"] = os.pathsep.join([root, *parts])

    def share(self, obj: Any) -> Shared:
        ref = self._ray.put(pickle.dumps(obj))
        return Shared(f"ray-{ref.hex()}", [ref])

    def release(self, shared: Shared) -> None:
        # the object store frees the bytes when the last reference (this one, the tasks')
        # goes; a worker's cached copy leaves its small cache in turn
        shared.payload.clear()

    def submit(self, fn: Callable, *args: Any, shared: Shared | None = None) -> _RayTask:
        t = _RayTask(self, next(self._seq), getattr(fn, "__name__", "task"), (fn, args, shared))
        self._queue.append(t)
        self._pump()
        return t

    def _pump(self) -> None:
        while self._queue and len(self._running) < self._limit:
            t = self._queue.popleft()
            if t.done():  # cancelled while queued
                continue
            fn, args, shared = t.args
            t.ref = self._remote.options(name=t.name).remote(fn, args, shared, self._setup)
            t._state = "submitted"
            self._running[t.ref] = t

    def wait(self, tasks: Sequence[_RayTask], timeout: float | None = None) -> list:
        done = [t for t in tasks if t.done()]
        if done:
            return done
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            self._pump()
            refs = list(self._running)
            if not refs:
                return [t for t in tasks if t.done()]
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            # short slices: Ctrl-C is seen between them
            ready, _ = self._ray.wait(
                refs, num_returns=1, timeout=0.5 if left is None else min(0.5, left)
            )
            if ready:
                ready, _ = self._ray.wait(refs, num_returns=len(refs), timeout=0)
            for r in ready:
                self._running.pop(r)._finish()
            self._pump()
            done = [t for t in tasks if t.done()]
            if done or (deadline is not None and time.monotonic() >= deadline):
                return done

    def stop(self, wait: bool = True) -> None:
        for t in self._queue:
            t.cancel()
        self._queue.clear()
        if wait:
            while self._running:
                ready, _ = self._ray.wait(list(self._running), num_returns=1, timeout=0.5)
                for r in ready:
                    self._running.pop(r)._finish()
        else:
            for r in list(self._running):
                self._ray.cancel(r, force=True)
            self._running.clear()

    def close(self) -> None:
        self.stop(wait=False)
        if self._own and self._ray.is_initialized():
            self._ray.shutdown()
