"""Executors: where node tasks run, found in the ``curveflow.executors`` entry-point group.

All share one small interface, ``submit(fn, *args) -> concurrent.futures.Future`` plus
``close()``, so the scheduler never knows which one it drives. In-process executors
(``serial``, ``threads``) run :func:`~curveflow.graph.worker.execute_task` on values;
the others run :func:`~curveflow.graph.worker.run_remote` on a task that names its inputs
by cache entry, so values travel through the shared disk cache, never inside the task.
Workers look node types up in their own registry, so nothing but registered node types
can run.

An executor is a class ``cls(workers: int | None, address: str | None)`` registered
under a name; a package adds one in its own pyproject::

    [project.entry-points."curveflow.executors"]
    slurm = "mypackage.executors:SlurmExecutor"

The built-ins are declared the same way in curveflow's pyproject; :data:`BUILTIN` lists
them again only so that a source checkout that was never installed finds them too.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.forkserver
import os
import threading
import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from functools import cache
from importlib.metadata import EntryPoint, entry_points
from importlib.util import find_spec
from typing import Any

from curveflow.graph.errors import UserError

__all__ = ["BUILTIN", "ENTRY_POINT_GROUP", "Executor", "executor_names", "make_executor"]

ENTRY_POINT_GROUP = "curveflow.executors"
BUILTIN = {
    "serial": "curveflow.graph.executors:SerialExecutor",
    "threads": "curveflow.graph.executors:ThreadExecutor",
    "processes": "curveflow.graph.executors:ProcessExecutor",
    "dask": "curveflow.graph.executors:DaskExecutor",
}


class Executor(ABC):
    """Runs tasks. ``in_process``: tasks share this process's memory (and registry).
    ``local``: the workers see this machine's files (a remote cluster does not)."""

    name: str = ""
    in_process = True
    local = True

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        self.workers = workers

    @abstractmethod
    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]: ...

    def close(self) -> None:
        return None

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialExecutor(Executor):
    """Runs each task at once in the calling thread."""

    name = "serial"

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        fut: Future[Any] = Future()
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:
            fut.set_exception(exc)
        return fut


class _PoolExecutor(Executor):
    """A pool from ``concurrent.futures``."""

    _pool: ThreadPoolExecutor | ProcessPoolExecutor

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        return self._pool.submit(fn, *args)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class ThreadExecutor(_PoolExecutor):
    """A thread pool (the default: numpy, SciPy and Open3D release the GIL)."""

    name = "threads"

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        super().__init__(workers)
        self._pool = ThreadPoolExecutor(max_workers=workers or os.cpu_count())


#: what a worker process imports before its first task (the forkserver imports it once)
PRELOAD = ["curveflow.nodes", "curveflow.graph.worker"]


def _preload(*extra: str) -> list[str]:
    """The forkserver's preload: :data:`PRELOAD`, ``extra``, and last
    :mod:`curveflow.graph.preloaded`, which freezes what the imports made."""
    return [*PRELOAD, *extra, "curveflow.graph.preloaded"]


class ProcessExecutor(_PoolExecutor):
    """A process pool (forkserver, node library preloaded)."""

    name = "processes"
    in_process = False

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        super().__init__(workers)
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(_preload())
        self._pool = ProcessPoolExecutor(max_workers=workers or os.cpu_count(), mp_context=ctx)


class DaskExecutor(Executor):
    """dask.distributed: connect to ``address`` or start a LocalCluster of ``workers``
    single-threaded worker processes.

    The local cluster starts in a background thread, so that it comes up while the
    scheduler fingerprints the node code and plans the first tasks; the first
    :meth:`submit` waits for it (and raises what stopped it). Its workers start as the
    ``processes`` executor's do: forked from the one forkserver, which has imported the
    node library (:data:`PRELOAD`) and ``distributed`` once, so that neither worker pays
    those imports again, before or in its first task, and both see this process's
    environment (not the nanny's ``pre-spawn-environ`` of one-thread BLAS and OpenMP and
    ``MALLOC_TRIM_THRESHOLD_=65536``, which cost Trend 37 % more CPU, and which the
    nanny would also write into this process's ``os.environ``).

    Dask holds at most one task per worker thread; the rest wait here, in submission
    order, and each goes to whichever worker frees first, as in a process pool's one
    shared queue. Handed all of a node's tasks at once, Dask places them on workers
    ahead (root-ish tasks two per one-thread worker), so at a node's end one worker can
    sit idle while the other still has a task queued behind the one it runs.
    """

    name = "dask"
    in_process = False

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        super().__init__(workers)
        if find_spec("distributed") is None:
            raise UserError(_NO_DASK)
        self._cluster: Any = None
        self._starter: ThreadPoolExecutor | None = None
        self.local = not address
        self._ready: Future[Any] = Future()
        self._lock = threading.Lock()
        self._waiting: deque[tuple[Callable[..., Any], tuple[Any, ...], Future[Any]]] = deque()
        self._in_flight = 0
        self._slots_cached, self._slots_read = 1, -float("inf")
        if address:
            Client = _client_class()
            try:
                self._ready.set_result(Client(address, timeout="10s"))
            except OSError as exc:
                raise UserError(f"cannot reach the Dask scheduler at {address}: {exc}") from exc
        else:  # the forkserver's imports run in their own process from now on
            _start_forkserver()
            self._starter = ThreadPoolExecutor(1, thread_name_prefix="curveflow-dask-start")
            self._ready = self._starter.submit(self._start, workers or min(2, os.cpu_count() or 1))

    def _start(self, workers: int) -> Any:
        Client = _client_class()
        self._cluster = _local_cluster(workers)
        return Client(self._cluster)

    @property
    def client(self) -> Any:
        """The ``distributed.Client`` (waits for a local cluster to be up)."""
        return self._ready.result()

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        client = self.client
        bridge: Future[Any] = Future()
        slots = self._slots(client)
        with self._lock:
            send = self._in_flight < slots
            if send:
                self._in_flight += 1
            else:
                self._waiting.append((fn, args, bridge))
        if send:
            bridge.set_running_or_notify_cancel()
            try:
                self._send(client, fn, args, bridge)
            except BaseException:
                self._next(client)
                raise
        return bridge

    def _slots(self, client: Any) -> int:
        """The cluster's threads (re-read every few seconds: a cluster may scale)."""
        now = time.monotonic()
        if now - self._slots_read > _SLOTS_TTL:
            workers = client.scheduler_info()["workers"].values()
            self._slots_cached = max(1, sum(w["nthreads"] for w in workers))
            self._slots_read = now
        return self._slots_cached

    def _send(self, client: Any, fn: Callable[..., Any], args: tuple[Any, ...],
              bridge: Future[Any]) -> None:
        """Submit to Dask; when the task ends, its worker thread is free: send the next
        waiting task first, then fetch this one's result (a round trip to the worker
        that would otherwise leave the thread idle)."""
        dfut = client.submit(fn, *args, pure=False)

        def done(f: Any) -> None:
            try:
                self._next(client)
            finally:
                try:
                    result = f.result()
                except BaseException as exc:
                    bridge.set_exception(exc)
                else:
                    bridge.set_result(result)

        dfut.add_done_callback(done)

    def _next(self, client: Any) -> None:
        """A slot freed: send the oldest waiting task that is not cancelled (one that
        cannot be sent fails with the reason, and the next is tried)."""
        while True:
            with self._lock:
                if not self._waiting:
                    self._in_flight -= 1
                    return
                fn, args, bridge = self._waiting.popleft()
            if bridge.set_running_or_notify_cancel():
                try:
                    self._send(client, fn, args, bridge)
                    return
                except BaseException as exc:
                    bridge.set_exception(exc)

    def close(self) -> None:
        with self._lock:
            waiting, self._waiting = self._waiting, deque()
        for _, _, bridge in waiting:
            bridge.cancel()
        # a cluster that failed to start raised in submit(); a run that submitted
        # nothing did not need it
        if self._ready.exception() is None:
            self._ready.result().close()
        if self._cluster is not None:
            self._cluster.close()
        if self._starter is not None:
            self._starter.shutdown()


_SLOTS_TTL = 2.0  # seconds between reads of the cluster's thread count
_NO_DASK = 'the dask executor needs dask.distributed: pip install "curveflow[dask]"'


def _client_class() -> Any:
    try:
        from distributed import Client
    except ImportError as exc:
        raise UserError(_NO_DASK) from exc
    return Client


def _start_forkserver() -> None:
    """Start the forkserver with :data:`PRELOAD` and ``distributed`` imported (unless a
    ``processes`` run in this process started it already): now, before distributed
    sets a preload of its own and the nanny edits ``os.environ``."""
    multiprocessing.get_context("forkserver").set_forkserver_preload(_preload("distributed"))
    multiprocessing.forkserver.ensure_running()


#: a local worker's periodic wake-ups — its statistical profiler (a stack sample of
#: every thread each 10 ms), event-loop tick (20 ms), memory monitor (100 ms), system
#: monitor (500 ms) — each take the GIL from the task's thread: off, or rare (measured
#: on the HBIM demo, 2 workers: analyze.arch's tasks took 168 s of compute with the
#: defaults, 147.8 s so, 146.5 s in process-pool workers)
_QUIET = {"distributed.worker.profile.enabled": False,
          "distributed.admin.tick.interval": "1s",
          "distributed.worker.memory.monitor-interval": "5s",
          "distributed.admin.system-monitor.interval": "5s"}


def _local_cluster(workers: int) -> Any:
    """A LocalCluster of ``workers`` single-threaded worker processes forked from the
    forkserver, in this process's environment, waking up rarely (:data:`_QUIET`), with
    no dashboard and its scheduler's HTTP routes on a free loopback port.

    ``dashboard_address=None`` alone still binds 127.0.0.1:8787: the scheduler serves its
    health and metrics routes on the dashboard address with 8787 as the default port, so
    a second run (or the user's own Dask dashboard) would find it taken."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver",
                          "distributed.nanny.pre-spawn-environ": {}, **_QUIET}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=None, silence_logs=40,
                            scheduler_kwargs={"dashboard": False,
                                              "dashboard_address": "127.0.0.1:0"})


@cache
def _entry_points() -> dict[str, EntryPoint]:
    found = {name: EntryPoint(name, value, ENTRY_POINT_GROUP) for name, value in BUILTIN.items()}
    found.update({ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)})
    return found


def executor_names() -> list[str]:
    """The registered executors, built-ins first."""
    names = list(_entry_points())
    return [n for n in BUILTIN if n in names] + sorted(set(names) - set(BUILTIN))


def make_executor(name: str = "threads", workers: int | None = None,
                  dask_address: str | None = None) -> Executor:
    """The executor registered as ``name`` (``serial``, ``threads`` — the default —,
    ``processes``, ``dask``, or one a plugin adds)."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise UserError(f"workers must be a positive integer (got {workers!r})")
    ep = _entry_points().get(name)
    if ep is None:
        raise UserError(f"unknown executor {name!r} (choose from {', '.join(executor_names())})")
    cls = ep.load()
    return cls(workers, dask_address)
