"""The scheduler: runs a :class:`Plan` in dependency order with caching.

For each node whose upstream nodes are resolved it

1. expands the node into tasks — one, or one per list item when a single-item port
   receives a list (matched *longest list*: shorter lists repeat their last item, as
   Grasshopper does; an empty list yields no tasks and empty outputs);
2. computes each task's Merkle key from keys alone (no data is touched);
3. looks the key up; a task is a hit when its manifest exists and every file it wrote
   still has the content it wrote;
4. submits the misses to the executor, loading only their inputs.

A fully cached run therefore reads manifests only; values are loaded when a task needs
them or when the caller reads a result. A value whose stored blob turns out corrupt is
reported and recomputed from its producing task.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from curveflow.graph.errors import NodeFailure, RunError, UserError
from curveflow.graph.executors import Executor, TaskOutcome, execute_task
from curveflow.graph.expansion import Expansion, FragmentError, splice, stored_outputs
from curveflow.graph.keys import FileFingerprints, task_key, value_key
from curveflow.graph.ports import summarize
from curveflow.graph.registry import REGISTRY, Registry
from curveflow.graph.spec import Output
from curveflow.graph.store import Cache, CorruptEntry, Entry
from curveflow.graph.validate import Plan, PlannedNode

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
    params: dict[str, Any]
    inputs: dict[str, Handle | list[Handle] | None]
    write_paths: list[str]


@dataclass
class NodeRecord:
    """How one node fared in a run."""

    id: str
    type: str
    status: str = "pending"  # executed | cached | failed | skipped
    seconds: float = 0.0
    tasks: int = 0
    executed: int = 0
    summary: str = ""
    error: str = ""
    internal: bool = False  # failed through a bug, not through its input or params

    def to_json(self) -> dict[str, Any]:
        d = {"type": self.type, "status": self.status, "seconds": round(self.seconds, 6),
             "tasks": self.tasks, "executed_tasks": self.executed, "summary": self.summary}
        if self.error:
            d["error"] = self.error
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


def resolve_path(value: str, base_dir: Path) -> str:
    p = Path(os.path.expanduser(value))
    return str(p if p.is_absolute() else (base_dir / p).resolve())


class Scheduler:
    """Runs one plan. Create one per run."""

    def __init__(self, plan: Plan, cache: Cache, executor: Executor, base_dir: Path,
                 progress: Callable[[ProgressEvent], None] | None = None,
                 registry: Registry = REGISTRY) -> None:
        self.plan = plan
        self.registry = registry  # where the node types of expansions are looked up
        self.cache = cache
        self.executor = executor
        self.base_dir = base_dir
        self.progress = progress
        self.fingerprints = FileFingerprints(cache.disk.files_dir if cache.disk else None)
        self.outputs: dict[str, dict[str, list[Handle]]] = {}
        self.records = {n: NodeRecord(n, p.spec.type_name) for n, p in plan.nodes.items()}
        self._producers: dict[str, Task] = {}
        self.expansions: dict[str, dict[int, Expansion]] = {}  # node id → task index → fragment
        self._finished: set[str] = set()
        self._tasks_done = 0
        self._tasks_total = 0

    # -- keys -------------------------------------------------------------------------

    def _resolved_params(self, node: PlannedNode) -> tuple[dict[str, Any], list[str], list[str]]:
        params = node.params.model_dump(mode="json")
        reads = node.spec.path_params("read")
        writes = node.spec.path_params("write")
        for name in (*reads, *writes):
            if isinstance(params.get(name), str) and params[name]:
                params[name] = resolve_path(params[name], self.base_dir)
        read_paths = [params[n] for n in reads if isinstance(params.get(n), str) and params[n]]
        write_paths = [params[n] for n in writes if isinstance(params.get(n), str) and params[n]]
        return params, read_paths, write_paths

    def _file_digests(self, node: PlannedNode, paths: list[str]) -> dict[str, str]:
        out = {}
        for path in paths:
            try:
                out[path] = self.fingerprints(path)
            except FileNotFoundError:
                raise UserError(f"nodes.{node.id}.params: file not found: {path}") from None
            except OSError as exc:
                raise UserError(f"nodes.{node.id}.params: cannot read {path}: {exc}") from None
        return out

    def _expand(self, node: PlannedNode) -> list[Task]:
        params, reads, writes = self._resolved_params(node)
        files = self._file_digests(node, reads)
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
            key = task_key(node.spec.type_name, node.spec.version, params, key_inputs, files)
            tasks.append(Task(node, key, params, inputs, writes))
        return tasks

    # -- cache ------------------------------------------------------------------------

    def _lookup(self, task: Task) -> dict[str, list[Handle]] | None:
        m = self.cache.manifest(task.key)
        if m is None or set(m.outputs) != set(stored_outputs(task.node.spec)):
            return None
        for path, dig in m.files.items():
            if not self.fingerprints.unchanged(path, dig):
                return None
        return {port: [Handle(e.key, e) for e in entries] for port, entries in m.outputs.items()}

    def _store(self, task: Task, outcome: TaskOutcome) -> dict[str, list[Handle]]:
        spec = task.node.spec
        outputs = outcome.outputs or {}
        values: dict[str, list[Any]] = {}
        for port, out in stored_outputs(spec).items():
            if port not in outputs:
                raise _BadOutput(f"returned no value for output {port!r}")
            values[port] = _check_output(port, out, outputs[port])
        extra = set(outputs) - set(stored_outputs(spec))
        if extra:
            raise _BadOutput(f"returned unknown outputs {sorted(extra)}")
        keys = {p: [value_key(task.key, p, i if stored_outputs(spec)[p].many else None)
                    for i in range(len(vs))] for p, vs in values.items()}
        files = {}
        for path in task.write_paths:
            if os.path.exists(path):
                files[path] = self.fingerprints(path)
        summary = {p: summarize(vs[0]) if len(vs) == 1 else f"{len(vs)} items"
                   for p, vs in values.items()}
        m = self.cache.put(task.key, spec.type_name, values, keys, files, outcome.seconds,
                           summary)
        handles = {}
        for port, entries in m.outputs.items():
            handles[port] = [Handle(e.key, e, v) for e, v in zip(entries, values[port])]
            for h in handles[port]:
                self._producers[h.key] = task
        return handles

    def value(self, h: Handle) -> Any:
        """Load a value; a corrupt entry is reported and recomputed from its task."""
        if h.value is not _UNSET:
            return h.value
        if h.entry is None:
            raise KeyError(h.key)
        try:
            h.value = self.cache.load(h.entry)
        except CorruptEntry as exc:
            task = self._producers.get(h.key)
            if task is None:
                raise
            _log.warning("%s; recomputing nodes.%s", exc, task.node.id)
            self.cache.drop(task.key)
            outcome = execute_task(task.node.spec, task.params, self._load_inputs(task))
            if outcome.error:
                raise UserError(f"nodes.{task.node.id}: {outcome.error}") from None
            fresh = self._store(task, outcome)
            for hs in fresh.values():
                for f in hs:
                    if f.key == h.key:
                        h.value, h.entry = f.value, f.entry
        return h.value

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
                except (UserError, RunError, FragmentError) as exc:
                    failures.append(self._fail(node_id, str(exc),
                                               getattr(exc, "user_error", True)))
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
                node_id = futures.pop(fut)
                pending = running[node_id]
                failure = self._collect(node_id, pending, fut)
                if failure is not None:
                    failures.append(failure)
                    for other in [f for f, n in futures.items() if n == node_id]:
                        other.cancel()
                        futures.pop(other)
                if self.records[node_id].status == "failed" or not pending.futures:
                    del running[node_id]
                    if self.records[node_id].status != "failed":
                        self._finalize(node_id, pending)
                    finish(node_id)
        if failures:
            raise RunError(failures)

    def _start(self, node_id: str) -> _Pending | None:
        """Resolve a node from the cache, or submit its missing tasks."""
        node = self.plan.nodes[node_id]
        rec = self.records[node_id]
        tasks = self._expand(node)
        rec.tasks = len(tasks)
        self._tasks_total += len(tasks)
        handles: dict[str, list[list[Handle]]] = {p: [[] for _ in tasks] for p in node.spec.outputs}
        pending = _Pending(tasks, handles, t0=time.perf_counter())
        for i, task in enumerate(tasks):
            hit = self._lookup(task)
            if hit is not None:
                hit = splice(self, task, i, hit)
                self._tasks_done += 1
                for port, hs in hit.items():
                    handles[port][i] = hs
                    for h in hs:
                        self._producers.setdefault(h.key, task)
                continue
            if self.executor.in_process:
                fut = self.executor.submit(execute_task, node.spec, task.params,
                                           self._load_inputs(task), self._reporter(node_id))
            else:
                fut = self.executor.submit(execute_task, node.spec.type_name, task.params,
                                           self._load_inputs(task))
            pending.futures[fut] = i
        if pending.futures:
            rec.status = "executed"
            self._emit(node_id)
            return pending
        rec.status = "cached"
        self._finalize(node_id, pending)
        return None

    def _collect(self, node_id: str, pending: _Pending, fut: Future[Any]) -> NodeFailure | None:
        i = pending.futures.pop(fut)
        try:
            outcome: TaskOutcome = fut.result()
        except Exception as exc:  # the executor itself failed (worker died, ...)
            return self._fail(node_id, f"{type(exc).__name__}: {exc}", False)
        self._tasks_done += 1
        self.records[node_id].executed += 1
        if outcome.error:
            reason = outcome.error + (f"\n{outcome.traceback}" if outcome.traceback else "")
            if self.plan.nodes[node_id].mapped:
                reason = f"list item {i} of {len(pending.tasks)}: {reason}"
            return self._fail(node_id, reason, outcome.user_error)
        try:
            stored = splice(self, pending.tasks[i], i, self._store(pending.tasks[i], outcome))
        except _BadOutput as exc:
            return self._fail(node_id, str(exc), False)
        except (RunError, FragmentError) as exc:  # its expansion failed
            return self._fail(node_id, str(exc), exc.user_error)
        for port, hs in stored.items():
            pending.handles[port][i] = hs
        self._emit(node_id)
        return None

    def _finalize(self, node_id: str, pending: _Pending) -> None:
        node = self.plan.nodes[node_id]
        rec = self.records[node_id]
        self.outputs[node_id] = {p: [h for hs in per_task for h in hs]
                                 for p, per_task in pending.handles.items()}
        if rec.status == "executed":
            rec.seconds = time.perf_counter() - pending.t0
        else:
            rec.seconds = sum(m.seconds for t in pending.tasks
                              if (m := self.cache.manifest(t.key)) is not None)
        rec.summary = self._summary(node, pending)

    def _summary(self, node: PlannedNode, pending: _Pending) -> str:
        if node.mapped:
            return f"{len(pending.tasks)} items"
        m = self.cache.manifest(pending.tasks[0].key) if pending.tasks else None
        if m is None:
            return ""
        return "; ".join(f"{p}: {s}" for p, s in m.summary.items())

    def _fail(self, node_id: str, reason: str, user: bool) -> NodeFailure:
        rec = self.records[node_id]
        rec.status, rec.error, rec.internal = "failed", reason, not user
        return NodeFailure(node_id, rec.type, reason, user)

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


class _BadOutput(Exception):
    pass


def _check_output(port: str, out: Output, value: Any) -> list[Any]:
    items: Iterable[Any]
    if out.many:
        if not isinstance(value, (list, tuple)):
            raise _BadOutput(f"output {port!r} must be a list, got {type(value).__name__}")
        items = value
    else:
        items = [value]
    items = list(items)
    for v in items:
        if not isinstance(v, out.type):
            raise _BadOutput(f"output {port!r} must be {out.type.__name__}, "
                             f"got {type(v).__name__}")
    return items
