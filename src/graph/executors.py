"""Executors: where node tasks run. All share one small interface, ``submit(fn, *args)
-> concurrent.futures.Future`` plus ``close()``, so the scheduler never knows which
one it drives. Tasks cross process boundaries as (type name, JSON params, input
values); the worker looks the node type up in its own registry, so nothing but
registered node types can run.
"""

from __future__ import annotations

import multiprocessing
import os
import time
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

from curveflow.graph.errors import UserError
from curveflow.graph.expansion import body_outputs
from curveflow.graph.progress import Reporter, reporting
from curveflow.graph.spec import NodeSpec

__all__ = ["EXECUTORS", "Executor", "TaskOutcome", "execute_task", "make_executor"]

EXECUTORS = ("serial", "threads", "processes", "dask")
USER_ERRORS = (ValueError, OSError, UserError)


@dataclass(frozen=True)
class TaskOutcome:
    """What a task returned: its outputs, or why it failed."""

    outputs: dict[str, Any] | None
    seconds: float
    error: str | None = None
    user_error: bool = True
    traceback: str = ""


def execute_task(node_type: NodeSpec | str, params: dict[str, Any],
                 inputs: dict[str, Any], reporter: Reporter | None = None) -> TaskOutcome:
    """Run one node body. In-process executors pass the spec itself and may pass a
    ``reporter`` for the body's :func:`~curveflow.graph.progress.report_progress` calls;
    process and Dask workers get the type name and look it up in their own registry."""
    from curveflow.graph.registry import REGISTRY

    t0 = time.perf_counter()
    try:
        spec = REGISTRY.get(node_type) if isinstance(node_type, str) else node_type
        if spec is None:
            raise UserError(f"node type {node_type!r} is not registered in this worker")
        model = spec.params.model_validate(params)
        with reporting(reporter):
            outputs = body_outputs(spec, model, inputs)
        return TaskOutcome(outputs, time.perf_counter() - t0)
    except Exception as exc:
        user = isinstance(exc, USER_ERRORS)
        reason = str(exc) or type(exc).__name__
        if not user:
            reason = f"{type(exc).__name__}: {reason}"
        return TaskOutcome(None, time.perf_counter() - t0, reason, user,
                           "" if user else traceback.format_exc())


class Executor(ABC):
    name: str = ""
    in_process = True  # tasks share this process's memory (and its registry)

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


class PoolExecutor(Executor):
    """A thread or process pool from ``concurrent.futures``."""

    def __init__(self, name: str, pool: ThreadPoolExecutor | ProcessPoolExecutor) -> None:
        self.name = name
        self._pool = pool
        self.in_process = isinstance(pool, ThreadPoolExecutor)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        return self._pool.submit(fn, *args)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor(Executor):
    """dask.distributed: connect to ``address`` or start a LocalCluster."""

    name = "dask"
    in_process = False

    def __init__(self, address: str | None, workers: int | None) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:
            raise UserError('the dask executor needs dask.distributed: '
                            'pip install "curveflow[dask]"') from exc
        self._cluster = None
        if address:
            self._client = Client(address, timeout="10s")
        else:
            self._cluster = LocalCluster(n_workers=workers or min(2, os.cpu_count() or 1),
                                         threads_per_worker=1, processes=True,
                                         dashboard_address=None, silence_logs=40)
            self._client = Client(self._cluster)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        bridge: Future[Any] = Future()
        dfut = self._client.submit(fn, *args, pure=False)

        def done(f: Any) -> None:
            try:
                bridge.set_result(f.result())
            except BaseException as exc:
                bridge.set_exception(exc)

        dfut.add_done_callback(done)
        return bridge

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(name: str = "threads", workers: int | None = None,
                  dask_address: str | None = None) -> Executor:
    """An executor by name: ``serial``, ``threads`` (default), ``processes`` or ``dask``."""
    if name == "serial":
        return SerialExecutor()
    if name == "threads":
        return PoolExecutor("threads", ThreadPoolExecutor(max_workers=workers or os.cpu_count()))
    if name == "processes":
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["curveflow.nodes"])
        return PoolExecutor("processes", ProcessPoolExecutor(
            max_workers=workers or os.cpu_count(), mp_context=ctx))
    if name == "dask":
        return DaskExecutor(dask_address, workers)
    raise UserError(f"unknown executor {name!r} (choose from {', '.join(EXECUTORS)})")
