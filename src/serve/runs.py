"""Re-solving the served graph: debounced runs, superseded runs dropped, node states.

Every accepted edit calls :meth:`Runner.edited`. Nodes whose signature changed (see
:mod:`curveflow.serve.checking`) become ``stale`` and a run is scheduled ``debounce``
seconds after the last edit, so dragging a slider starts one run, not fifty. An edit
that changes what a running run computes supersedes it: the old run is told to stop at
its next progress event (its finished nodes stay in the disk cache, its report is
dropped) and a new run starts. An edit of positions only (``ui``) changes no signature
and neither stops nor starts anything.

Runs go through :meth:`curveflow.graph.Graph.run` with the disk cache the CLI uses, so
nodes that did not change come back ``cached`` in milliseconds and only the edited
node and its descendants execute.

Node states: ``stale`` (not solved for the current parameters), ``running``,
``executed``, ``cached``, ``failed``, ``skipped`` (an upstream node failed or is
invalid) and ``invalid`` (its own validation problem; never run).
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from curveflow.graph.model import Graph, RunResult
from curveflow.graph.registry import REGISTRY, Registry
from curveflow.graph.scheduler import ProgressEvent
from curveflow.serve.events import EventHub
from curveflow.serve.session import Snapshot

__all__ = ["NodeState", "Runner", "Superseded"]

_log = logging.getLogger("curveflow.serve")
SOLVED = ("executed", "cached")


class Superseded(Exception):
    """Raised inside a run that a newer edit made pointless."""


@dataclass(frozen=True)
class NodeState:
    status: str
    seconds: float = 0.0  # this run's time on the node (a cached node: its lookup)
    summary: str = ""
    error: str = ""
    tasks: int = 0
    executed_tasks: int = 0
    signature: str = ""  # of the parameters this state belongs to
    computed_seconds: float = 0.0  # how long computing it took (when it was computed)

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"status": self.status, "seconds": round(self.seconds, 6),
                             "computed_seconds": round(self.computed_seconds, 6),
                             "summary": self.summary, "tasks": self.tasks,
                             "executed_tasks": self.executed_tasks}
        if self.error:
            d["error"] = self.error
        return d


@dataclass(eq=False)
class _Run:
    id: int
    snap: Snapshot
    done: threading.Event = field(default_factory=threading.Event)
    cancelled: bool = False
    result: RunResult | None = None
    error: str = ""
    finished: bool = False  # and not superseded
    t0: float = field(default_factory=time.perf_counter)
    seconds: float = 0.0


class Runner:
    """Solves the session's graph in background threads and keeps node states."""

    def __init__(self, hub: EventHub, cache_dir: Path, *, debounce: float = 0.25,
                 executor: str = "threads", registry: Registry = REGISTRY) -> None:
        self.hub = hub
        self.registry = registry
        self.cache_dir = cache_dir
        self.debounce = debounce
        self.executor = executor
        self._lock = threading.RLock()
        self._ids = itertools.count(1)
        self._snap: Snapshot | None = None
        self._states: dict[str, NodeState] = {}
        self._results: dict[str, tuple[str, RunResult]] = {}  # node → (signature, result)
        self._active: _Run | None = None
        self._timer: threading.Timer | None = None
        self._closed = False

    # -- edits ----------------------------------------------------------------------

    def edited(self, snap: Snapshot, *, solve: bool = True) -> None:
        """``snap`` is the current graph now: restate the nodes, supersede a run that
        computes something else, schedule a debounced run when anything is stale."""
        with self._lock:
            self._snap = snap
            self._states = self._restate(snap)
            active = self._active
            if active is not None and active.snap.checked.signatures != snap.checked.signatures:
                self._cancel(active)
            stale = any(s.status == "stale" for s in self._states.values())
            if solve and stale and (active is None or active.cancelled):
                self._arm(self.debounce)
        self.hub.publish("state", self.state())

    def _restate(self, snap: Snapshot) -> dict[str, NodeState]:
        checked = snap.checked
        states = {}
        for node_id in snap.doc.get("nodes") or {}:
            if node_id in checked.blocked:
                status, reason = checked.blocked[node_id]
                states[node_id] = NodeState(status, error=reason)
                continue
            sig = checked.signatures.get(node_id, "")
            old = self._states.get(node_id)
            keep = old is not None and old.signature == sig and old.status != "invalid"
            states[node_id] = old if keep else NodeState("stale", signature=sig)
        return states

    def _cancel(self, run: _Run) -> None:
        """Supersede ``run`` (the lock is held): it stops at its next progress event and
        its results are dropped."""
        if not run.cancelled:
            run.cancelled = True
            # what it reported finished (or running) has no value to show: stale again
            for node_id, st in self._states.items():
                held = self._results.get(node_id)
                if st.status in (*SOLVED, "running") and (held is None or
                                                          held[0] != st.signature):
                    self._states[node_id] = NodeState("stale", signature=st.signature)
            self.hub.publish("run-cancelled", {"revision": run.snap.revision, "run": run.id,
                                               "seconds": round(time.perf_counter() - run.t0,
                                                                6)})

    def _arm(self, delay: float) -> None:
        if self._timer is not None:
            self._timer.cancel()
        self._timer = threading.Timer(delay, self._start)
        self._timer.daemon = True
        self._timer.start()

    # -- runs -----------------------------------------------------------------------

    def _start(self) -> _Run | None:
        with self._lock:
            if self._closed or self._snap is None:
                return None
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
            if self._active is not None:
                self._cancel(self._active)
            run = _Run(next(self._ids), self._snap)
            self._active = run
        threading.Thread(target=self._execute, args=(run,), name=f"curveflow-run-{run.id}",
                         daemon=True).start()
        return run

    def solve(self, timeout: float | None = None) -> dict[str, Any]:
        """Run now (a run already solving the current graph is joined) and return its
        report; an edit arriving meanwhile is waited for too."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            with self._lock:
                active = self._active
                current = self._snap
                if (active is None or active.cancelled or current is None or
                        active.snap.checked.signatures != current.checked.signatures):
                    active = self._start()
            if active is None:
                raise RuntimeError("the server is shutting down")
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not active.done.wait(left):
                raise TimeoutError(f"run {active.id} did not finish in {timeout} s")
            with self._lock:
                current = self._snap
                if active.finished and current is not None and \
                        active.snap.checked.signatures == current.checked.signatures:
                    return self._report(active)

    def _execute(self, run: _Run) -> None:
        snap = run.snap
        base = {"revision": snap.revision, "run": run.id}
        self.hub.publish("run-start", {**base,
                                 "nodes": sorted(snap.checked.runnable)})
        graph = Graph.from_json({**snap.doc, "nodes": snap.checked.runnable},
                                base_dir=snap.base_dir, registry=self.registry) \
            if snap.checked.runnable else None
        result: RunResult | None = None
        error = ""
        try:
            if graph is not None:
                result = graph.run(cache_dir=self.cache_dir, executor=self.executor,
                                   progress=lambda ev: self._progress(run, ev),
                                   raise_on_error=False)
        except Superseded:
            pass
        except Exception as exc:  # an engine bug: keep serving, say what happened
            _log.exception("run %s of revision %s failed", run.id, snap.revision)
            error = f"internal error: {type(exc).__name__}: {exc}"
        self._finish(run, result, error)

    def _progress(self, run: _Run, ev: ProgressEvent) -> None:
        if run.cancelled or self._closed:
            raise Superseded(f"run {run.id} was superseded")
        if ev.status:
            self._set(run, ev.node_id, ev.status if ev.finished else "running")
        self.hub.publish("progress", {
            "revision": run.snap.revision, "run": run.id, "node": ev.node_id,
            "nodes_done": ev.nodes_done, "nodes_total": ev.nodes_total,
            "tasks_done": ev.tasks_done, "tasks_total": ev.tasks_total,
            "task_fraction": ev.task_fraction, "message": ev.message})

    def _set(self, run: _Run, node_id: str, status: str) -> None:
        with self._lock:
            old = self._states.get(node_id)
            if run is not self._active or run.cancelled or old is None or \
                    old.signature != run.snap.checked.signatures.get(node_id) or \
                    old.status == status:
                return
            self._states[node_id] = replace(old, status=status)
            view = self._states[node_id].to_json()
        self.hub.publish("node", {"revision": self._revision(), "run": run.id,
                                  "node": node_id, **view})

    def _finish(self, run: _Run, result: RunResult | None, error: str) -> None:
        snap = run.snap
        with self._lock:
            current = run is self._active and not run.cancelled
            if current:
                self._active = None
                sigs = snap.checked.signatures
                for node_id, rec in (result.records.items() if result else ()):
                    old = self._states.get(node_id)
                    if old is None or old.signature != sigs[node_id]:
                        continue
                    self._states[node_id] = NodeState(
                        rec.status, rec.seconds, rec.summary, rec.error, rec.tasks,
                        rec.executed, sigs[node_id], rec.computed_seconds)
                    if rec.status in SOLVED:
                        self._results[node_id] = (sigs[node_id], result)  # type: ignore
                    else:
                        self._results.pop(node_id, None)
                if error:
                    for node_id in snap.checked.runnable:
                        if self._states[node_id].status in ("stale", "running"):
                            self._states[node_id] = replace(self._states[node_id],
                                                            status="failed", error=error)
                run.result, run.error, run.finished = result, error, True
                run.seconds = time.perf_counter() - run.t0
                report = self._report(run)
        seconds = time.perf_counter() - run.t0
        if current:
            self.hub.publish("run-end", {"revision": report["revision"], "run": run.id,
                                         "seconds": round(seconds, 6),
                                         "error": error, "report": report})
            self.hub.publish("state", self.state())
        run.done.set()

    def _report(self, run: _Run) -> dict[str, Any]:
        """The run report as ``curveflow run --report`` writes it, plus ``revision``,
        ``problems`` and the nodes that could not run, for the current revision (whose
        runnable nodes are the run's: the caller holds the lock and checked that)."""
        snap = self._snap or run.snap
        result, error = run.result, run.error
        nodes = dict(result.report()["nodes"]) if result else {}
        for node_id, decl in (snap.doc.get("nodes") or {}).items():
            if node_id not in nodes and node_id in snap.checked.blocked:
                status, reason = snap.checked.blocked[node_id]
                nodes[node_id] = {"type": decl.get("type") if isinstance(decl, dict) else None,
                                  "status": status, "seconds": 0.0, "tasks": 0,
                                  "executed_tasks": 0, "summary": "", "error": reason}
        report = {"graph": snap.doc.get("name", "graph"), "nodes": nodes,
                  "seconds": round(run.seconds, 6), "revision": snap.revision,
                  "run": run.id,
                  "problems": [{"where": p.where, "message": p.message}
                               for p in snap.checked.problems]}
        if error:
            report["error"] = error
        return report

    # -- reading --------------------------------------------------------------------

    def _revision(self) -> int:
        return self._snap.revision if self._snap is not None else 0

    def state(self) -> dict[str, Any]:
        """Every node's state for the current revision, and whether a run is on."""
        with self._lock:
            active = self._active
            return {"revision": self._revision(),
                    "running": active is not None and not active.cancelled,
                    "run": active.id if active is not None else None,
                    "nodes": {n: s.to_json() for n, s in self._states.items()}}

    def node_state(self, node_id: str) -> NodeState | None:
        with self._lock:
            return self._states.get(node_id)

    def result_for(self, node_id: str) -> RunResult | None:
        """The result holding ``node_id``'s values for the current revision, if solved."""
        with self._lock:
            state = self._states.get(node_id)
            held = self._results.get(node_id)
            if state is None or held is None or state.status not in SOLVED or \
                    held[0] != state.signature:
                return None
            return held[1]

    def close(self) -> None:
        with self._lock:
            self._closed = True
            if self._timer is not None:
                self._timer.cancel()
            if self._active is not None:
                self._cancel(self._active)
