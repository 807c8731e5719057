"""Running one task: the node body, the user-error-or-bug verdict, and storing what it
returned.

Two ways in:

- :func:`execute_task` runs a node body in this process on input values (the ``serial``
  and ``threads`` executors); the scheduler stores the outputs with :func:`store_outputs`.
- :func:`run_remote` runs a :class:`RemoteTask` in a worker process (``processes``,
  ``dask``). Only keys travel: the task names its inputs by their cache entries, the
  worker loads them from the shared disk cache, runs the body, stores the outputs there
  itself and sends back the manifest. A worker whose code differs from the scheduler's
  (its code fingerprint for the node type is not the one the key was made with) refuses
  the task, so a key always describes the code that computed its value.
"""

from __future__ import annotations

import os
import time
import traceback
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from curveflow.graph.errors import UserError, is_user_error
from curveflow.graph.expansion import body_outputs, stored_outputs
from curveflow.graph.keys import FileFingerprints, value_key
from curveflow.graph.ports import summarize
from curveflow.graph.progress import Reporter, reporting
from curveflow.graph.spec import NodeSpec, Output
from curveflow.graph.store import Cache, CorruptEntry, DiskStore, Entry, Manifest, MemoryStore

__all__ = ["BadOutput", "RemoteTask", "TaskOutcome", "execute_task", "run_remote",
           "store_outputs"]

#: array bytes a worker process keeps in memory (values it loaded or computed)
WORKER_MEMORY = 1 << 30


@dataclass(frozen=True)
class TaskOutcome:
    """What a task came to.

    outputs : the values (in-process runs); ``manifest`` instead for remote runs.
    error, user_error, traceback : why it failed (the traceback for internal errors).
    exception : the exception itself (in-process runs only, to chain it).
    corrupt : remote runs: the key of an input whose cache entry could not be read.
    """

    outputs: dict[str, Any] | None
    seconds: float
    error: str | None = None
    user_error: bool = True
    traceback: str = ""
    exception: BaseException | None = None
    manifest: dict[str, Any] | None = None
    corrupt: str | None = None


class BadOutput(Exception):
    """A node returned outputs that do not match its declaration (a bug in the node)."""


def execute_task(spec: NodeSpec, params: dict[str, Any], inputs: dict[str, Any],
                 reporter: Reporter | None = None) -> TaskOutcome:
    """Run one node body on input values; ``reporter`` receives its
    :func:`~curveflow.graph.progress.report_progress` calls."""
    t0 = time.perf_counter()
    try:
        model = spec.params.model_validate(params)
        with reporting(reporter):
            outputs = body_outputs(spec, model, inputs)
        return TaskOutcome(outputs, time.perf_counter() - t0)
    except Exception as exc:
        return failed(exc, time.perf_counter() - t0)


def failed(exc: BaseException, seconds: float) -> TaskOutcome:
    """The outcome of a task that raised ``exc`` (inside an ``except`` block)."""
    user = is_user_error(exc)
    reason = str(exc) or type(exc).__name__
    if not user:
        reason = f"{type(exc).__name__}: {reason}"
    return TaskOutcome(None, seconds, reason, user, "" if user else traceback.format_exc(),
                       exc)


def _check_output(port: str, out: Output, value: Any) -> list[Any]:
    items: Iterable[Any]
    if out.many:
        if not isinstance(value, (list, tuple)):
            raise BadOutput(f"output {port!r} must be a list, got {type(value).__name__}")
        items = value
    else:
        items = [value]
    items = list(items)
    for v in items:
        if not isinstance(v, out.type):
            raise BadOutput(f"output {port!r} must be {out.type.__name__}, "
                            f"got {type(v).__name__}")
    return items


def store_outputs(cache: Cache, spec: NodeSpec, key: str, code: str,
                  outputs: Mapping[str, Any], write_paths: Iterable[str],
                  fingerprints: FileFingerprints, seconds: float) -> Manifest:
    """Check a task's outputs against its node's declaration and store them under
    ``key``; raises :class:`BadOutput` when they do not match (or cannot be stored)."""
    declared = stored_outputs(spec)  # an expanding node stores its Expansion
    values: dict[str, list[Any]] = {}
    for port, out in declared.items():
        if port not in outputs:
            raise BadOutput(f"returned no value for output {port!r}")
        values[port] = _check_output(port, out, outputs[port])
    extra = set(outputs) - set(declared)
    if extra:
        raise BadOutput(f"returned unknown outputs {sorted(extra)}")
    keys = {p: [value_key(key, p, i if declared[p].many else None)
                for i in range(len(vs))] for p, vs in values.items()}
    files = {path: fingerprints(path) for path in write_paths if os.path.exists(path)}
    summary = {p: summarize(vs[0]) if len(vs) == 1 else f"{len(vs)} items"
               for p, vs in values.items()}
    try:
        return cache.put(key, spec.type_name, code, values, keys, files, seconds, summary)
    except TypeError as exc:  # a port type whose encoding the store refuses
        raise BadOutput(str(exc)) from exc


@dataclass(frozen=True)
class RemoteTask:
    """A task as it travels to a worker: names and keys, no values."""

    type_name: str
    code: str
    key: str
    params: dict[str, Any]
    inputs: dict[str, Entry | list[Entry] | None]
    write_paths: tuple[str, ...]
    store_root: str


@cache
def _worker_cache(root: str) -> Cache:
    return Cache(MemoryStore(WORKER_MEMORY), DiskStore(Path(root)))


def run_remote(task: RemoteTask) -> TaskOutcome:
    """Run ``task`` in this worker against the disk cache at ``task.store_root``."""
    from curveflow.graph.fingerprint import spec_fingerprint
    from curveflow.graph.registry import REGISTRY

    t0 = time.perf_counter()
    try:
        spec = REGISTRY.get(task.type_name)
        if spec is None:
            raise UserError(f"node type {task.type_name!r} is not registered in this worker")
        if spec_fingerprint(spec) != task.code:
            raise UserError(f"this worker runs other code for {task.type_name} than the "
                            "process that planned the run: install the same curveflow, "
                            "plugins and libraries on every worker")
    except Exception as exc:
        return _remote(failed(exc, time.perf_counter() - t0))
    cache = _worker_cache(task.store_root)
    inputs: dict[str, Any] = {}
    for port, ref in task.inputs.items():
        entries = ref if isinstance(ref, list) else [] if ref is None else [ref]
        try:
            loaded = [cache.load(e) for e in entries]
        except CorruptEntry as exc:
            bad = next(e.key for e in entries if not _loads(cache, e))
            return TaskOutcome(None, time.perf_counter() - t0, str(exc), True, corrupt=bad)
        inputs[port] = loaded if isinstance(ref, list) else loaded[0] if loaded else None
    outcome = execute_task(spec, task.params, inputs)
    if outcome.error:
        return _remote(outcome)
    try:
        fingerprints = FileFingerprints(cache.disk.files_dir if cache.disk else None)
        m = store_outputs(cache, spec, task.key, task.code, outcome.outputs or {},
                          task.write_paths, fingerprints, outcome.seconds)
    except Exception as exc:
        return _remote(failed(exc, outcome.seconds))
    return TaskOutcome(None, outcome.seconds, manifest=m.to_json())


def _loads(cache: Cache, entry: Entry) -> bool:
    try:
        cache.load(entry)
    except CorruptEntry:
        return False
    return True


def _remote(outcome: TaskOutcome) -> TaskOutcome:
    """The outcome without the exception object (not every exception pickles)."""
    return TaskOutcome(outcome.outputs, outcome.seconds, outcome.error, outcome.user_error,
                       outcome.traceback, None, outcome.manifest, outcome.corrupt)
