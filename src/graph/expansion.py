"""Node expansion: a node that becomes a graph fragment at run time.

Some choices can only be made once the data is seen: ``auto.fit`` picks its method chain
from the analysis of the cloud it receives. Such a node is declared with
``@node(..., expands=True)``; its body returns an :class:`Expansion` instead of output
values::

    Expansion(nodes={"smooth": {"type": "method.trend", "inputs": {"points": "@points"}},
                     "fit": {"type": "fit.bspline", "inputs": {"points": "smooth.skeleton"}}},
              outputs={"curves": "fit.curves"},
              values={"report": report})

``nodes`` are graph-document node declarations (type, params, inputs); an input names
another fragment node's output (``"smooth.skeleton"``) or an input port of the
expanding node (``"@points"``). ``outputs`` says which fragment output feeds each output
port of the expanding node; ``values`` holds the outputs it computed itself.

The scheduler stores the expansion under the expanding task's key (so a warm run does not
repeat the decision), then runs the fragment's nodes as ordinary nodes of the same run,
cached step by step and listed in the run report as ``<node id>/<inner id>``. Keys
follow structure, as in ComfyUI's node expansion: an inner node's key is made like any
other from (type, version, params, upstream keys), where ``"@points"`` contributes the
key of the value that arrived at the expanding node. The expanding node's outputs *are*
the fragment's output values (same keys), so its downstream nodes get the keys they would
get in the explicit graph. :func:`inline` writes that explicit graph — each expanded node
replaced by the nodes it ran — and running it afterwards executes nothing.

Called directly (``spec.run(params, **inputs)``), an expanding node runs its fragment in
memory (:func:`run_direct`), so the Python API and tests see plain outputs.
"""

from __future__ import annotations

import graphlib
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from curveflow.graph.keys import value_key
from curveflow.graph.ports import decode_value, encode_value, port_type
from curveflow.graph.spec import NodeSpec, Output, Params
from curveflow.graph.validate import Plan, PlannedNode, Wire, param_problems

if TYPE_CHECKING:
    from curveflow.graph.scheduler import Handle, Scheduler, Task

__all__ = ["EXPANSION_PORT", "Expansion", "FragmentError", "body_outputs", "inline",
           "plan_fragment", "run_direct", "run_fragment", "splice", "stored_outputs"]

EXPANSION_PORT = "expansion"  # the one port under which an expanding task is cached
EXTERNAL = "@"  # prefix of a fragment input that names an input port of the expanding node


class FragmentError(Exception):
    """A fragment that cannot run: a bug in the node that produced it, not a user error."""

    user_error = False


@port_type("Expansion")
@dataclass(frozen=True)
class Expansion:
    """A graph fragment returned by an expanding node's body.

    nodes : inner id → node declaration ``{"type", "params", "inputs"}`` (JSON-able);
        an input ``"@port"`` is bound to the expanding node's input ``port``.
    outputs : output port of the expanding node → ``"inner_id.port"``.
    values : output port → value the expanding node computed itself (a list for a
        list output).
    """

    nodes: Mapping[str, Mapping[str, Any]]
    outputs: Mapping[str, str]
    values: Mapping[str, Any] = field(default_factory=dict)

    def encode(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        meta: dict[str, Any] = {"nodes": json.loads(json.dumps(self.nodes)),
                                "outputs": dict(self.outputs), "values": {}}
        arrays: dict[str, np.ndarray] = {}
        for port, value in self.values.items():
            items = value if isinstance(value, list) else [value]
            encoded = []
            for i, item in enumerate(items):
                name, m, arr = encode_value(item)
                encoded.append({"type": name, "meta": m, "arrays": sorted(arr)})
                arrays.update({f"{port}/{i}/{k}": a for k, a in arr.items()})
            meta["values"][port] = {"list": isinstance(value, list), "items": encoded}
        return meta, arrays

    @classmethod
    def decode(cls, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Expansion:
        values: dict[str, Any] = {}
        for port, v in meta["values"].items():
            items = [decode_value(e["type"], e["meta"],
                                  {k: arrays[f"{port}/{i}/{k}"] for k in e["arrays"]})
                     for i, e in enumerate(v["items"])]
            values[port] = items if v["list"] else items[0]
        return cls(meta["nodes"], meta["outputs"], values)

    def summary(self) -> str:
        return "expanded into " + ", ".join(self.nodes)


# -- the engine's view of an expanding node ----------------------------------------------


def stored_outputs(spec: NodeSpec) -> Mapping[str, Output]:
    """The ports a task of ``spec`` stores in the cache: its outputs, or for an expanding
    node the one :data:`EXPANSION_PORT`."""
    return {EXPANSION_PORT: Output(Expansion)} if spec.expander else spec.outputs


def body_outputs(spec: NodeSpec, params: Params, inputs: Mapping[str, Any]) -> dict[str, Any]:
    """Call the node body as the scheduler does: an expanding node returns its
    :class:`Expansion` under :data:`EXPANSION_PORT`."""
    if spec.expander is None:
        return dict(spec.run(params, **inputs))
    exp = spec.expander(params, **inputs)
    if not isinstance(exp, Expansion):
        raise FragmentError(f"{spec.type_name} declares expands=True but returned "
                            f"{type(exp).__name__}, not an Expansion")
    return {EXPANSION_PORT: exp}


# -- planning a fragment -------------------------------------------------------------------


def _wire(ref: Any, prefix: str, where: str) -> Wire:
    if not isinstance(ref, str) or (not ref.startswith(EXTERNAL) and "." not in ref):
        raise FragmentError(f'{where}: must be "inner_id.port" or "@port" (got {ref!r})')
    if ref.startswith(EXTERNAL):
        return Wire(prefix + EXTERNAL, ref[len(EXTERNAL):])
    node, port = ref.split(".", 1)
    return Wire(prefix + node, port)


def plan_fragment(exp: Expansion, host: NodeSpec | None, bound: Mapping[str, bool],
                  prefix: str, registry: Any = None) -> Plan:
    """Validate ``exp`` and plan it as nodes ``prefix + inner_id``.

    host : the expanding node's spec (types of the ``@port`` inputs, output ports); None
        for a free-standing fragment (those checks are skipped).
    bound : input port of the host → does a list arrive there; unconnected optional
        ports are absent (fragment inputs bound to them are left unconnected).
    Raises :class:`FragmentError` listing every problem.
    """
    from curveflow.graph.registry import REGISTRY

    registry = registry or REGISTRY
    problems: list[str] = []
    specs: dict[str, NodeSpec] = {}
    params: dict[str, Params] = {}
    wiring: dict[str, dict[str, Wire]] = {}
    for inner, decl in exp.nodes.items():
        nid = prefix + inner
        spec = registry.get(decl.get("type", ""))
        if spec is None:
            problems.append(f"{nid}: unknown node type {decl.get('type')!r}")
            continue
        errs, model = param_problems(nid, spec, decl.get("params", {}))
        problems += [str(e) for e in errs]
        wires: dict[str, Wire] = {}
        for port, ref in (decl.get("inputs") or {}).items():
            where = f"{nid}.inputs.{port}"
            try:
                w = _wire(ref, prefix, where)
            except FragmentError as exc:
                problems.append(str(exc))
                continue
            if port not in spec.inputs:
                problems.append(f"{where}: {spec.type_name} has no input {port!r}")
            elif w.node != prefix + EXTERNAL or w.port in bound:
                wires[port] = w
        problems += [f"{nid}.inputs.{p}: required input is not connected"
                     for p, i in spec.inputs.items() if not i.optional and p not in wires]
        specs[nid], params[nid], wiring[nid] = spec, model, wires
    for nid, wires in wiring.items():
        for port, w in wires.items():
            if w.node == prefix + EXTERNAL:
                src = host.inputs.get(w.port) if host else None
                classes = src.classes if src else () if host else (object,)
            else:
                out = specs[w.node].outputs.get(w.port) if w.node in specs else None
                classes = (out.type,) if out else ()
            if not classes:
                problems.append(f"{nid}.inputs.{port}: no such source {w}")
            elif classes != (object,) and not all(
                    issubclass(c, specs[nid].inputs[port].classes) for c in classes):
                problems.append(f"{nid}.inputs.{port}: type mismatch with {w}")
    for port, ref in exp.outputs.items():
        node, _, p = ref.partition(".")
        if (host and port not in host.outputs) or prefix + node not in specs \
                or p not in specs[prefix + node].outputs:
            problems.append(f"outputs.{port}: {ref!r} is no fragment output of a host port")
    if problems:
        who = host.type_name if host else "a fragment"
        raise FragmentError(f"{who}: invalid fragment:\n  " + "\n  ".join(problems))
    return _plan(specs, params, wiring, bound, prefix)


def _plan(specs: Mapping[str, NodeSpec], params: Mapping[str, Params],
          wiring: Mapping[str, Mapping[str, Wire]], bound: Mapping[str, bool],
          prefix: str) -> Plan:
    import networkx as nx

    deps = {nid: {w.node for w in ws.values() if w.node in specs} for nid, ws in wiring.items()}
    try:
        order = tuple(graphlib.TopologicalSorter(deps).static_order())
    except graphlib.CycleError as exc:
        raise FragmentError(f"the fragment has a cycle: {exc.args[1]}") from exc
    planned: dict[str, PlannedNode] = {}
    for nid in order:
        spec, wires = specs[nid], wiring[nid]
        list_in = {p: bound[w.port] if w.node == prefix + EXTERNAL
                   else planned[w.node].list_outputs[w.port] for p, w in wires.items()}
        mapped = any(v for p, v in list_in.items() if not spec.inputs[p].many)
        planned[nid] = PlannedNode(nid, spec, params[nid], {p: (w,) for p, w in wires.items()},
                                   list_in, mapped,
                                   {p: o.many or mapped for p, o in spec.outputs.items()})
    dag = nx.DiGraph()
    dag.add_nodes_from(order)
    dag.add_edges_from((src, nid) for nid, ds in deps.items() for src in ds)
    return Plan(planned, order, dag)


# -- running a fragment -------------------------------------------------------------------


def splice(sched: Scheduler, task: Task, index: int,
           handles: dict[str, list[Handle]]) -> dict[str, list[Handle]]:
    """The outputs of ``task`` once its expansion (in ``handles``) has run.

    Identity for an ordinary node. For an expanding node the fragment runs now, in a
    child scheduler that shares the run's cache, executor, records and outputs; raises
    :class:`~curveflow.graph.errors.RunError` when an inner node fails (its record, named
    ``<node id>/<inner id>``, says why).
    """
    node = task.node
    if node.spec.expander is None:
        return handles
    from curveflow.graph.scheduler import Handle

    exp: Expansion = sched.value(handles[EXPANSION_PORT][0])
    prefix = f"{node.id}[{index}]/" if node.mapped else f"{node.id}/"
    arrived = {p: v for p, v in task.inputs.items() if v is not None}
    plan = plan_fragment(exp, node.spec, {p: isinstance(v, list) for p, v in arrived.items()},
                         prefix, sched.registry)
    child = type(sched)(plan, sched.cache, sched.executor, sched.base_dir,
                        registry=sched.registry)
    child.progress = sched.progress and (
        lambda ev: sched._emit(ev.node_id, ev.task_fraction, ev.message))
    child.fingerprints, child.outputs = sched.fingerprints, sched.outputs
    child._producers, child.expansions = sched._producers, sched.expansions
    sched.records.update(child.records)
    child.records = sched.records
    sched.outputs[prefix + EXTERNAL] = {p: v if isinstance(v, list) else [v]
                                        for p, v in arrived.items()}
    sched.expansions.setdefault(node.id, {})[index] = exp
    child.run()
    out = {}
    for port, ref in exp.outputs.items():
        inner, _, p = ref.partition(".")
        out[port] = sched.outputs[prefix + inner][p]
    for port, value in exp.values.items():
        items = value if isinstance(value, list) else [value]
        many = node.spec.outputs[port].many
        out[port] = [Handle(value_key(task.key, port, i if many else None), None, v)
                     for i, v in enumerate(items)]
    missing = set(node.spec.outputs) - set(out)
    if missing:
        raise FragmentError(f"{node.spec.type_name}: the expansion gives no value for "
                            f"output(s) {sorted(missing)}")
    return out


def run_direct(host: NodeSpec, registry: Any = None) -> Callable[..., dict[str, Any]]:
    """The ``run`` of an expanding node called directly: expand, then
    :func:`run_fragment` in memory."""
    expander = host.expander
    assert expander is not None

    def run(params: Params, **inputs: Any) -> dict[str, Any]:
        return run_fragment(expander(params, **inputs), inputs, host, registry)

    run.__doc__ = expander.__doc__
    return run


def run_fragment(exp: Expansion, inputs: Mapping[str, Any], host: NodeSpec | None = None,
                 registry: Any = None) -> dict[str, Any]:
    """Run a fragment in memory, in dependency order, without cache; ``inputs`` are the
    values of its ``@port`` inputs. Returns the values of ``exp.outputs`` and
    ``exp.values``. A fragment that maps a node over a list runs only in the scheduler
    (:class:`FragmentError` here)."""
    arrived = {p: v for p, v in inputs.items() if v is not None}
    plan = plan_fragment(exp, host, {p: isinstance(v, list) for p, v in arrived.items()},
                         "", registry)
    values: dict[str, dict[str, Any]] = {EXTERNAL: arrived}
    for nid in plan.order:
        pn = plan.nodes[nid]
        if pn.mapped:
            raise FragmentError(f"{nid}: a fragment that maps over a list runs only in "
                                "the scheduler")
        ins = {p: values[w.node][w.port] for p, (w,) in pn.inputs.items()}
        values[nid] = dict(pn.spec.run(pn.params, **ins))
    out = {}
    for port, ref in exp.outputs.items():
        node, p = ref.split(".", 1)
        out[port] = values[node][p]
    return {**out, **exp.values}


# -- the explicit graph --------------------------------------------------------------------


def inline(doc: Mapping[str, Any], expansions: Mapping[str, Mapping[int, Expansion]]
           ) -> dict[str, Any]:
    """The graph document ``doc`` with every expanded node replaced by its fragment.

    expansions : recorded id (``node`` or ``node/inner`` when nested) → task index →
        the expansion that ran (``Scheduler.expansions``).

    Inner nodes keep their ids where these are free (else ``<node id>_<inner id>``);
    ``@port`` inputs take the expanded node's own sources; readers of its outputs read
    the fragment outputs instead. Keys are unchanged, so running the result after the
    run that made ``expansions`` executes nothing. Raises :class:`FragmentError` for a
    node mapped over a list (one fragment per item) or for a reader of an output the
    node computed itself (no explicit node makes it).
    """
    out = json.loads(json.dumps(doc))
    nodes = out["nodes"]
    out["nodes"] = _inline_nodes(nodes, {n: n for n in nodes}, expansions, set(nodes))
    return out


def _inline_nodes(nodes: dict[str, Any], recorded: Mapping[str, str],
                  expansions: Mapping[str, Mapping[int, Expansion]], taken: set[str]
                  ) -> dict[str, Any]:
    renames: dict[str, str | None] = {}  # "expanded.port" → its new source (None: none)
    blocks: dict[str, dict[str, Any]] = {}
    for nid, decl in nodes.items():
        exps = expansions.get(recorded[nid])
        if not exps:
            continue
        if set(exps) != {0}:
            raise FragmentError(f"nodes.{nid} expanded once per list item; no single "
                                "explicit graph reproduces it")
        exp = exps[0]
        ids: dict[str, str] = {}
        for inner in exp.nodes:
            new = inner if inner not in taken else f"{nid}_{inner}"
            while new in taken:
                new += "_"
            taken.add(new)
            ids[inner] = new
        inner_nodes = {ids[inner]: _rewire(d, ids, decl) for inner, d in exp.nodes.items()}
        blocks[nid] = _inline_nodes(inner_nodes, {ids[i]: f"{recorded[nid]}/{i}" for i in ids},
                                    expansions, taken)
        for port, ref in exp.outputs.items():
            node, p = ref.split(".", 1)
            renames[f"{nid}.{port}"] = f"{ids[node]}.{p}"
        renames.update(dict.fromkeys((f"{nid}.{port}" for port in exp.values), None))
    if not blocks:
        return nodes
    result: dict[str, Any] = {}
    for nid, decl in nodes.items():
        result.update(blocks.get(nid, {nid: decl}))
    for nid, decl in result.items():  # readers of expanded nodes, inner ones too
        for port, ref in (decl.get("inputs") or {}).items():
            refs = [_renamed(r, renames, nid) for r in (ref if isinstance(ref, list) else [ref])]
            decl["inputs"][port] = refs if isinstance(ref, list) else refs[0]
    return result


def _rewire(decl: Mapping[str, Any], ids: Mapping[str, str], host: Mapping[str, Any]
            ) -> dict[str, Any]:
    """An inner declaration with its sources renamed and ``@port`` bound to the host's."""
    d = json.loads(json.dumps(decl))
    for port, ref in list((d.get("inputs") or {}).items()):
        if ref.startswith(EXTERNAL):
            src = (host.get("inputs") or {}).get(ref[len(EXTERNAL):])
            if src is None:
                del d["inputs"][port]
            else:
                d["inputs"][port] = src
        else:
            node, p = ref.split(".", 1)
            d["inputs"][port] = f"{ids[node]}.{p}"
    return d


def _renamed(ref: str, renames: Mapping[str, str | None], reader: str) -> str:
    if ref not in renames:
        return ref
    new = renames[ref]
    if new is None:
        raise FragmentError(f"nodes.{reader} reads {ref}, which the expanded node computed "
                            "itself; no explicit node produces it")
    return new
