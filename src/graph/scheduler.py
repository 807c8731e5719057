"""The scheduler: runs a :class:`Plan` in dependency order with caching.

For each node whose upstream nodes are resolved it

1. expands the node into tasks — one, or one per list item when a single-item port
   receives a list (matched *longest list*: shorter lists repeat their last item, as
   Grasshopper does; an empty list yields no tasks and empty outputs);
2. computes each task's Merkle key from keys alone (no data is touched);
3. looks the key up; a task is a hit when its manifest exists and every file it wrote
   still has the content it wrote;
4. submits the misses to the executor: in-process executors get the input values,
   out-of-process ones (:class:`~curveflow.graph.worker.RemoteTask`) only the inputs'
   cache entries, which their workers load from the shared disk cache.

A fully cached run therefore reads manifests only; values are loaded when a task needs
them or when the caller reads a result. A value whose stored blob turns out corrupt or
missing is reported and recomputed from its producing task.

A node record's ``seconds`` is the time this run spent on the node (for a cached node,
its lookup); ``computed_seconds`` is how long computing it took, when it was computed.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from curveflow.graph.errors import InputError, NodeFailure, RunError, UserError
from curveflow.graph.executors import Executor
from curveflow.graph.expansion import Expansion, FragmentError, splice, stored_outputs
from curveflow.graph.fingerprint import spec_fingerprint
from curveflow.graph.keys import FileFingerprints, task_key
from curveflow.graph.paths import node_paths
from curveflow.graph.registry import REGISTRY, Registry
from curveflow.graph.store import Cache, CorruptEntry, Entry, Manifest
from curveflow.graph.validate import Plan, PlannedNode
from curveflow.graph.worker import (
    BadOutput,
    RemoteTask,
    TaskOutcome,
    execute_task,
    run_remote,
    store_outputs,
)

__all__ = ["Handle", "NodeRecord", "ProgressEvent", "Scheduler"]

_log = logging.getLogger("curveflow.cache")
_UNSET: Any = object()


@dataclass
class Handle:
    """A value known by key: loaded lazily from its cache ``entry``."""

    key: str
    entry: Entry | None = None
    value: Any = _UNSET


@dataclass
class Task:
    node: PlannedNode
    key: str
    code: str
    params: dict[str, Any]
    inputs: dict[str, Handle | list[Handle] | None]
    write_paths: list[str]
    retried: bool = False


@dataclass
class NodeRecord:
    """How one node fared in a run.

    seconds : time this run spent on the node (a cached node: its cache lookup).
    computed_seconds : how long computing its tasks took (in this run when executed, in
        the run that stored them when cached).
    traceback : for an internal error, the full traceback.
    """

    id: str
    type: str
    status: str = "pending"  # executed | cached | failed | skipped
    seconds: float = 0.0
    computed_seconds: float = 0.0
    tasks: int = 0
    executed: int = 0
    summary: str = ""
    error: str = ""
    internal: bool = False  # failed through a bug, not through its input or params
    traceback: str = ""
    keys: list[str] = field(default_factory=list)  # its tasks' cache keys

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "type": self.type, "status": self.status, "seconds": round(self.seconds, 6),
            "computed_seconds": round(self.computed_seconds, 6), "tasks": self.tasks,
            "executed_tasks": self.executed, "summary": self.summary, "keys": self.keys}
        if self.error:
            d["error"] = self.error
            d["internal"] = self.internal
        if self.traceback:
            d["traceback"] = self.traceback
        return d


@dataclass(frozen=True)
class ProgressEvent:
    """A node started or finished, finished a task, or a running task reported how far
    it is.

    ``task_fraction`` (in [0, 1]) and ``message`` come from the node body's
    :func:`~curveflow.graph.progress.report_progress`; they are ``None`` and ``""`` for
    the other events and for tasks run in other processes. ``status`` is the node's
    record status when the event was sent (``executed`` while its tasks run) and
    ``finished`` says that status is final.
    """

    node_id: str
    nodes_done: int
    nodes_total: int
    tasks_done: int
    tasks_total: int
    task_fraction: float | None = None
    message: str = ""
    status: str = ""
    finished: bool = False


@dataclass
class _Pending:
    tasks: list[Task]
    handles: dict[str, list[list[Handle]]]  # port → per-task handle lists
    futures: dict[Future[Any], int] = field(default_factory=dict)
    t0: float = 0.0


class Scheduler:
    """Runs one plan. Create one per run.

    verify_inputs : hash every file read and every file recorded as written, instead of
        trusting the stat fast path of earlier runs.
    """

    def __init__(self, plan: Plan, cache: Cache, executor: Executor, base_dir: Path,
                 progress: Callable[[ProgressEvent], None] | None = None,
                 registry: Registry = REGISTRY, *, verify_inputs: bool = False) -> None:
        self.plan = plan
        self.registry = registry  # where the node types of expansions are looked up
        self.cache = cache
        self.executor = executor
        self.base_dir = base_dir
        self.progress = progress
        self.fingerprints = FileFingerprints(cache.disk.files_dir if cache.disk else None,
                                             verify=verify_inputs)
        self.outputs: dict[str, dict[str, list[Handle]]] = {}
        self.records = {n: NodeRecord(n, p.spec.type_name) for n, p in plan.nodes.items()}
        self._producers: dict[str, Task] = {}
        self.expansions: dict[str, dict[int, Expansion]] = {}  # node id → task index → fragment
        self._tasks_done = 0
        self._tasks_total = 0
        self._first_exception: BaseException | None = None

    # -- keys -------------------------------------------------------------------------

    def _file_digests(self, node: PlannedNode, reads: dict[str, str]) -> dict[str, str]:
        out = {}
        for name, path in reads.items():
            where = f"nodes.{node.id}.params.{name}"
            try:
                out[path] = self.fingerprints(path)
            except (FileNotFoundError, NotADirectoryError):
                raise UserError(f"{where}: file not found: {path}") from None
            except InputError as exc:
                raise UserError(f"{where}: {exc}") from None
            except OSError as exc:
                raise UserError(f"{where}: cannot read {path}: {exc.strerror or exc}") from exc
        return out

    def _expand(self, node: PlannedNode) -> list[Task]:
        paths = node_paths(node, self.base_dir)
        files = self._file_digests(node, paths.reads)
        code = spec_fingerprint(node.spec)
        per_port: dict[str, list[Handle]] = {
            port: [h for w in wires for h in self.outputs[w.node][w.port]]
            for port, wires in node.inputs.items()}
        mapped = [p for p in per_port if not node.spec.inputs[p].many and node.list_inputs[p]]
        lengths = [len(per_port[p]) for p in mapped]
        count = 0 if 0 in lengths else max(lengths, default=1)  # longest list
        tasks = []
        for i in range(count):
            inputs: dict[str, Handle | list[Handle] | None] = {}
            for port in node.spec.inputs:
                hs = per_port.get(port)
                if hs is None:
                    inputs[port] = None
                elif node.spec.inputs[port].many:
                    inputs[port] = hs
                else:
                    inputs[port] = hs[min(i, len(hs) - 1)]
            key_inputs = {p: (None if v is None else [h.key for h in v] if isinstance(v, list)
                              else v.key) for p, v in inputs.items()}
            key = task_key(node.spec.type_name, node.spec.version, code, paths.params,
                           key_inputs, files)
            tasks.append(Task(node, key, code, paths.params, inputs, list(paths.writes.values())))
        return tasks

    # -- cache ------------------------------------------------------------------------

    def _lookup(self, task: Task) -> dict[str, list[Handle]] | None:
        m = self.cache.manifest(task.key)
        if m is None or set(m.outputs) != set(stored_outputs(task.node.spec)):
            return None
        for path, dig in m.files.items():
            if not self.fingerprints.unchanged(path, dig):
                return None
        return self._handles(task, m)

    def _handles(self, task: Task, m: Manifest,
                 values: dict[str, list[Any]] | None = None) -> dict[str, list[Handle]]:
        handles = {}
        for port, entries in m.outputs.items():
            vs = values[port] if values is not None else [_UNSET] * len(entries)
            handles[port] = [Handle(e.key, e, v) for e, v in zip(entries, vs)]
            for h in handles[port]:
                self._producers[h.key] = task
        return handles

    def _store(self, task: Task, outcome: TaskOutcome) -> dict[str, list[Handle]]:
        if outcome.manifest is not None:  # stored by a remote worker
            m = Manifest.from_json(outcome.manifest)
            self.cache.memory.put_manifest(m)
            return self._handles(task, m)
        outputs = outcome.outputs or {}
        m = store_outputs(self.cache, task.node.spec, task.key, task.code, outputs,
                          task.write_paths, self.fingerprints, outcome.seconds)
        declared = stored_outputs(task.node.spec)
        values = {p: list(outputs[p]) if declared[p].many else [outputs[p]] for p in m.outputs}
        return self._handles(task, m, values)

    def value(self, h: Handle) -> Any:
        """Load a value; a corrupt entry is reported and recomputed from its task."""
        if h.value is not _UNSET:
            return h.value
        if h.entry is None:
            raise KeyError(h.key)
        try:
            h.value = self.cache.load(h.entry)
        except CorruptEntry as exc:
            _log.warning("%s; recomputing nodes.%s", exc, self._producer(h).node.id)
            self._recompute(h)
        return h.value

    def _producer(self, h: Handle) -> Task:
        task = self._producers.get(h.key)
        if task is None:
            raise KeyError(f"no task in this run produced value {h.key}")
        return task

    def _recompute(self, h: Handle) -> None:
        """Recompute the task that produced ``h`` in this process and refresh ``h``."""
        task = self._producer(h)
        self.cache.drop(task.key)
        outcome = execute_task(task.node.spec, task.params, self._load_inputs(task))
        if outcome.error:
            failure = NodeFailure(task.node.id, task.node.spec.type_name, outcome.error,
                                  outcome.user_error, outcome.traceback)
            raise RunError([failure]) from outcome.exception
        fresh = self._store(task, outcome)
        for hs in fresh.values():
            for f in hs:
                if f.key == h.key:
                    h.value, h.entry = f.value, f.entry

    def _load_inputs(self, task: Task) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for port, v in task.inputs.items():
            if v is None:
                out[port] = None
            elif isinstance(v, list):
                out[port] = [self.value(h) for h in v]
            else:
                out[port] = self.value(v)
        return out

    # -- the run loop -----------------------------------------------------------------

    def run(self) -> None:
        for node in self.plan.nodes.values():  # once per process: not a node's lookup time
            spec_fingerprint(node.spec)
        dag = self.plan.dag
        waiting = {n: set(dag.predecessors(n)) for n in self.plan.order}
        ready = [n for n in self.plan.order if not waiting[n]]
        running: dict[str, _Pending] = {}
        futures: dict[Future[Any], str] = {}
        failures: list[NodeFailure] = []

        def finish(node_id: str) -> None:
            for succ in sorted(dag.successors(node_id)):
                waiting[succ].discard(node_id)
                if not waiting[succ] and self.records[succ].status == "pending":
                    ready.append(succ)
            self._emit(node_id)

        while ready or futures:
            while ready:
                node_id = ready.pop(0)
                if any(self.records[p].status in ("failed", "skipped")
                       for p in dag.predecessors(node_id)):
                    self.records[node_id].status = "skipped"
                    finish(node_id)
                    continue
                try:
                    pending = self._start(node_id)
                except UserError as exc:
                    failures.append(self._fail(node_id, str(exc), True))
                    finish(node_id)
                    continue
                except FragmentError as exc:  # a malformed expansion: a bug in the node
                    failures.append(self._fail(node_id, str(exc), False, _format(exc), exc))
                    finish(node_id)
                    continue
                except RunError as exc:  # an input to recompute or its expansion failed
                    tb = "\n".join(f.traceback for f in exc.failures if f.traceback)
                    failures.append(self._fail(node_id, str(exc), exc.user_error, tb,
                                               exc.__cause__))
                    finish(node_id)
                    continue
                if pending is None:
                    finish(node_id)
                else:
                    running[node_id] = pending
                    futures.update(dict.fromkeys(pending.futures, node_id))
            if not futures:
                break
            done, _ = wait(list(futures), return_when=FIRST_COMPLETED)
            for fut in done:
                node_id = futures.pop(fut, None)
                if node_id not in running:
                    continue  # a sibling of a task that failed: its node is settled
                pending = running[node_id]
                failure = self._collect(node_id, pending, fut)
                if failure is not None:
                    failures.append(failure)
                    for other in [f for f, n in futures.items() if n == node_id]:
                        other.cancel()
                        futures.pop(other)
                else:  # a retry may have submitted a task again
                    futures.update(dict.fromkeys(
                        (f for f in pending.futures if f not in futures), node_id))
                if self.records[node_id].status == "failed" or not pending.futures:
                    del running[node_id]
                    if self.records[node_id].status != "failed":
                        self._finalize(node_id, pending)
                    finish(node_id)
        if failures:
            raise RunError(failures) from self._first_exception

    def _submit(self, node_id: str, task: Task) -> Future[Any]:
        if self.executor.in_process:
            return self.executor.submit(execute_task, task.node.spec, task.params,
                                        self._load_inputs(task), self._reporter(node_id))
        if self.cache.disk is None:
            raise UserError(f"the {self.executor.name} executor needs a disk cache to pass "
                            "values between processes")
        inputs = {p: None if v is None else [self._entry(h) for h in v]
                  if isinstance(v, list) else self._entry(v) for p, v in task.inputs.items()}
        remote = RemoteTask(task.node.spec.type_name, task.code, task.key, task.params, inputs,
                            tuple(task.write_paths), str(self.cache.disk.root))
        return self.executor.submit(run_remote, remote)

    def _entry(self, h: Handle) -> Entry:
        """The cache entry of ``h`` for a worker to load (stored now for a value that an
        expanding node computed itself, which has none yet)."""
        if h.entry is None:
            if h.value is _UNSET:
                raise KeyError(h.key)
            h.entry = self.cache.put_entry(h.key, h.value)
        return h.entry

    def _start(self, node_id: str) -> _Pending | None:
        """Resolve a node from the cache, or submit its missing tasks."""
        node = self.plan.nodes[node_id]
        rec = self.records[node_id]
        t0 = time.perf_counter()
        tasks = self._expand(node)
        rec.tasks, rec.keys = len(tasks), [t.key for t in tasks]
        self._tasks_total += len(tasks)
        handles: dict[str, list[list[Handle]]] = {p: [[] for _ in tasks] for p in node.spec.outputs}
        pending = _Pending(tasks, handles, t0=t0)
        for i, task in enumerate(tasks):
            hit = self._lookup(task)
            if hit is not None:
                hit = splice(self, task, i, hit)
                self._tasks_done += 1
                for port, hs in hit.items():
                    handles[port][i] = hs
                continue
            pending.futures[self._submit(node_id, task)] = i
        if pending.futures:
            rec.status = "executed"
            self._emit(node_id)
            return pending
        rec.status = "cached"
        self._finalize(node_id, pending)
        return None

    def _collect(self, node_id: str, pending: _Pending, fut: Future[Any]) -> NodeFailure | None:
        i = pending.futures.pop(fut)
        task = pending.tasks[i]
        try:
            outcome: TaskOutcome = fut.result()
        except Exception as exc:  # the executor itself failed (worker died, ...)
            return self._fail(node_id, f"{type(exc).__name__}: {exc}", False,
                              _format(exc), exc)
        if outcome.corrupt is not None and not task.retried:
            return self._retry(node_id, pending, i, outcome)
        self._tasks_done += 1
        self.records[node_id].executed += 1
        if outcome.error:
            reason = outcome.error
            if self.plan.nodes[node_id].mapped:
                reason = f"list item {i} of {len(pending.tasks)}: {reason}"
            return self._fail(node_id, reason, outcome.user_error, outcome.traceback,
                              outcome.exception)
        try:
            stored = splice(self, task, i, self._store(task, outcome))
        except BadOutput as exc:
            return self._fail(node_id, str(exc), False, _format(exc), exc)
        except FragmentError as exc:  # its expansion is malformed: a bug in the node
            return self._fail(node_id, str(exc), False, _format(exc), exc)
        except RunError as exc:  # a node of its expansion failed
            tb = "\n".join(f.traceback for f in exc.failures if f.traceback)
            return self._fail(node_id, str(exc), exc.user_error, tb, exc.__cause__)
        except OSError as exc:  # the cache cannot be written
            return self._fail(node_id, f"cannot store the result in the cache: {exc}",
                              True)
        for port, hs in stored.items():
            pending.handles[port][i] = hs
        self._emit(node_id)
        return None

    def _retry(self, node_id: str, pending: _Pending, i: int,
               outcome: TaskOutcome) -> NodeFailure | None:
        """A worker found an input's cache entry corrupt: recompute it here, then resubmit."""
        task = pending.tasks[i]
        task.retried = True
        bad = next(h for v in task.inputs.values() if v is not None
                   for h in (v if isinstance(v, list) else [v]) if h.key == outcome.corrupt)
        _log.warning("%s; recomputing nodes.%s", outcome.error, self._producer(bad).node.id)
        try:
            self._recompute(bad)
        except RunError as exc:
            f = exc.failures[0]
            return self._fail(node_id, f"recomputing input {bad.key} failed: {f.reason}",
                              f.user_error, f.traceback, exc.__cause__)
        pending.futures[self._submit(node_id, task)] = i
        return None

    def _finalize(self, node_id: str, pending: _Pending) -> None:
        node = self.plan.nodes[node_id]
        rec = self.records[node_id]
        self.outputs[node_id] = {p: [h for hs in per_task for h in hs]
                                 for p, per_task in pending.handles.items()}
        manifests = [m for t in pending.tasks if (m := self.cache.manifest(t.key)) is not None]
        rec.computed_seconds = sum(m.seconds for m in manifests)
        rec.summary = self._summary(node, pending, manifests)
        rec.seconds = time.perf_counter() - pending.t0

    def _summary(self, node: PlannedNode, pending: _Pending, manifests: list[Manifest]) -> str:
        if node.mapped:
            return f"{len(pending.tasks)} items"
        if not manifests:
            return ""
        # a summary that already starts with its port's name ("table: …") is not prefixed
        return "; ".join(s if s.startswith(f"{p}:") else f"{p}: {s}"
                         for p, s in manifests[0].summary.items())

    def _fail(self, node_id: str, reason: str, user: bool, tb: str = "",
              exc: BaseException | None = None) -> NodeFailure:
        rec = self.records[node_id]
        rec.status, rec.error, rec.internal = "failed", reason, not user
        rec.traceback = "" if user else tb
        if not user and exc is not None and self._first_exception is None:
            self._first_exception = exc
        return NodeFailure(node_id, rec.type, reason, user, rec.traceback)

    def _reporter(self, node_id: str) -> Callable[[float, str], None] | None:
        if self.progress is None:
            return None
        return lambda fraction, message: self._emit(node_id, fraction, message)

    def _emit(self, node_id: str, fraction: float | None = None, message: str = "") -> None:
        if self.progress is not None:
            done = sum((r.status not in ("pending",) and r.id in self.outputs) or
                       r.status in ("failed", "skipped") for r in self.records.values())
            status = self.records[node_id].status
            finished = node_id in self.outputs or status in ("failed", "skipped")
            self.progress(ProgressEvent(node_id, done, len(self.records), self._tasks_done,
                                        max(self._tasks_total, self._tasks_done),
                                        fraction, message, status, finished))


def _format(exc: BaseException) -> str:
    import traceback

    return "".join(traceback.format_exception(exc))
