// The canvas page: palette | node editor | parameters and preview. The graph document
// (the JSON file format) is the single state; every edit makes a new document, kept
// for undo, and re-solves after a short pause. A result is shown only when it belongs
// to the latest edit.
import {
  Background, Controls, MiniMap, ReactFlow, ReactFlowProvider, applyNodeChanges, useReactFlow,
} from "@xyflow/react";
import { useCallback, useEffect, useMemo, useRef, useState } from "react";
import { api, problemsOf } from "./api.js";
import { STATE_COLOURS, typeColour } from "./colours.js";
import * as G from "./graphdoc.js";
import FilePicker from "./FilePicker.jsx";
import NodeBox from "./NodeBox.jsx";
import Palette, { DRAG_TYPE } from "./Palette.jsx";
import ParamPanel from "./ParamPanel.jsx";
import Preview from "./Preview.jsx";

const SOLVE_DELAY = 300; // ms after the last edit
const HISTORY = 200;
const nodeTypes = { curveflow: NodeBox };
const EMPTY = { curveflow: 1, name: "untitled", nodes: {} };

function edgesOf(doc, catalogue) {
  const out = [];
  for (const [id, decl] of Object.entries(doc.nodes)) {
    for (const port of Object.keys(decl.inputs || {})) {
      G.sources(decl, port).forEach((ref, i) => {
        const [src, srcPort] = [ref.split(".")[0], ref.slice(ref.indexOf(".") + 1)];
        const t = catalogue.get(doc.nodes[src]?.type)?.outputs?.[srcPort]?.type || "";
        out.push({
          id: `${ref}->${id}.${port}#${i}`,
          source: src, sourceHandle: srcPort, target: id, targetHandle: port,
          data: { ref, port }, style: { stroke: typeColour(t), strokeWidth: 2 },
        });
      });
    }
  }
  return out;
}

function Editor() {
  const flow = useReactFlow();
  const [catalogue, setCatalogue] = useState(new Map());
  const [doc, setDoc] = useState(EMPTY);
  const [file, setFile] = useState(null);
  const [saved, setSaved] = useState("");
  const [states, setStates] = useState({});
  const [problems, setProblems] = useState([]);
  const [selected, setSelected] = useState([]);
  const [rfNodes, setRfNodes] = useState([]);
  const [toast, setToast] = useState(null);
  const [progress, setProgress] = useState(null);
  const [running, setRunning] = useState(false);
  const [picker, setPicker] = useState(null);
  const [stamp, setStamp] = useState(0);
  const [loaded, setLoaded] = useState(false);
  const history = useRef({ past: [], future: [], key: null, at: 0 });
  const docRef = useRef(doc);
  const rev = useRef(0);
  const timer = useRef(null);
  const clipboard = useRef(null);

  docRef.current = doc;
  const say = useCallback((text, kind = "info") => setToast({ text, kind, at: Date.now() }), []);

  // ---- loading ---------------------------------------------------------------------
  const adopt = useCallback(async (graph, path) => {
    let next = graph;
    const unplaced = Object.values(next.nodes).some((d) => !d.ui || d.ui.x == null);
    if (unplaced) {
      try {
        const lay = await api.layout(next);
        next = G.setPositions(next, Object.fromEntries(Object.entries(lay.positions || lay).filter(([id]) => !next.nodes[id]?.ui || next.nodes[id].ui.x == null)));
      } catch (err) {
        say(`layout: ${err.message}`, "error");
      }
    }
    history.current = { past: [], future: [], key: null, at: 0 };
    setDoc(next);
    setFile(path ?? null);
    setSaved(JSON.stringify(graph));
    setStates({});
    setProblems([]);
    setLoaded(true);
    requestAnimationFrame(() => flow.fitView({ padding: 0.12 }));
    return next;
  }, [flow, say]);

  useEffect(() => {
    (async () => {
      try {
        const nodes = await api.nodes();
        setCatalogue(new Map(nodes.map((s) => [s.type, s])));
        const g = await api.graph();
        const graph = g.graph || g;
        const next = await adopt(graph.nodes ? graph : EMPTY, g.path);
        if (Object.keys(next.nodes).length) schedule(0);
      } catch (err) {
        say(`cannot reach the server: ${err.message}`, "error");
      }
    })();
  }, []); // eslint-disable-line react-hooks/exhaustive-deps

  // ---- node states from the event stream --------------------------------------------
  useEffect(() => {
    const es = api.events();
    const handle = (e) => {
      let m;
      try { m = JSON.parse(e.data); } catch { return; }
      if (m.revision != null && m.revision !== rev.current) return;
      if (m.node && m.status) setStates((s) => ({ ...s, [m.node]: { ...s[m.node], status: m.status, seconds: m.seconds ?? s[m.node]?.seconds, error: m.error } }));
      if (m.fraction != null) {
        setProgress({ fraction: m.fraction, message: m.message || "", node: m.node, done: m.done, total: m.total });
        if (m.node) setStates((s) => ({ ...s, [m.node]: { ...s[m.node], status: "running", progress: m.fraction } }));
      }
    };
    es.onmessage = handle;
    for (const kind of ["node", "progress", "state", "run"]) es.addEventListener(kind, handle);
    return () => es.close();
  }, []);

  // ---- solving ----------------------------------------------------------------------
  const solve = useCallback(async () => {
    const my = rev.current;
    const current = docRef.current;
    try {
      await api.putGraph(current);
    } catch (err) {
      if (my !== rev.current) return;
      if (err.status === 422) {
        setProblems(problemsOf(err));
        return;
      }
      say(`could not send the graph: ${err.message}`, "error");
      return;
    }
    if (my !== rev.current) return;
    setProblems([]);
    if (!Object.keys(current.nodes).length) return;
    setRunning(true);
    try {
      const report = await api.run();
      if (my !== rev.current) return; // superseded: a newer edit is on its way
      const nodes = report.nodes || {};
      setStates(Object.fromEntries(Object.entries(nodes).map(([id, r]) => [id, { ...r, status: r.status }])));
      setStamp((s) => s + 1);
    } catch (err) {
      if (my !== rev.current) return;
      if (err.status === 409) return; // the server dropped a run that a newer edit replaced
      if (err.body?.nodes) {
        setStates(err.body.nodes);
        setStamp((s) => s + 1);
      }
      say(`run failed: ${err.message}`, "error");
    } finally {
      if (my === rev.current) {
        setRunning(false);
        setProgress(null);
      }
    }
  }, [say]);

  const schedule = useCallback((delay = SOLVE_DELAY) => {
    clearTimeout(timer.current);
    timer.current = setTimeout(solve, delay);
  }, [solve]);

  // ---- editing ----------------------------------------------------------------------
  /** Make `next` the document; `key` merges a burst of the same edit (a slider drag)
   * into one undo step; engine edits mark what they touch stale and re-solve. */
  const edit = useCallback((next, { key = null, engine = true } = {}) => {
    const prev = docRef.current;
    if (next === prev) return;
    const h = history.current;
    const now = Date.now();
    if (!(key && key === h.key && now - h.at < 1500)) {
      h.past.push(prev);
      if (h.past.length > HISTORY) h.past.shift();
    }
    h.future = [];
    h.key = key;
    h.at = now;
    docRef.current = next;
    setDoc(next);
    const changed = G.changedNodes(prev, next);
    if (engine && changed.length) {
      rev.current += 1;
      const stale = G.downstream(next, changed.filter((id) => next.nodes[id]));
      setStates((s) => {
        const out = {};
        for (const [id, st] of Object.entries(s)) if (next.nodes[id]) out[id] = stale.has(id) ? { ...st, status: "stale", error: null } : st;
        for (const id of stale) if (!out[id]) out[id] = { status: "stale" };
        return out;
      });
      schedule();
    }
  }, [schedule]);

  const undoRedo = useCallback((back) => {
    const h = history.current;
    const [from, to] = back ? [h.past, h.future] : [h.future, h.past];
    if (!from.length) return;
    to.push(docRef.current);
    const next = from.pop();
    h.key = null;
    const prev = docRef.current;
    docRef.current = next;
    setDoc(next);
    if (G.changedNodes(prev, next).length) {
      rev.current += 1;
      schedule();
    }
  }, [schedule]);

  const addType = useCallback((type, position) => {
    const where = position || flow.screenToFlowPosition({ x: window.innerWidth / 2, y: window.innerHeight / 2 });
    const { doc: next, id } = G.addNode(docRef.current, type, where);
    edit(next);
    setSelected([id]);
  }, [edit, flow]);

  const removeSelected = useCallback(() => {
    const ids = rfNodes.filter((n) => n.selected).map((n) => n.id);
    const edges = flow.getEdges().filter((e) => e.selected);
    let next = docRef.current;
    for (const e of edges) next = G.disconnect(next, e.data.ref, e.target, e.data.port);
    if (ids.length) next = G.removeNodes(next, ids);
    edit(next);
  }, [edit, flow, rfNodes]);

  const onConnect = useCallback(async (c) => {
    const spec = catalogue.get(docRef.current.nodes[c.target]?.type);
    const inp = spec?.inputs?.[c.targetHandle];
    const source = `${c.source}.${c.sourceHandle}`;
    const append = inp?.many || window.event?.shiftKey;
    const trial = G.connect(docRef.current, source, c.target, c.targetHandle, append);
    // the engine decides what may be wired: ask it, and show its own words on refusal
    try {
      await api.validate(trial);
    } catch (err) {
      if (err.status !== 422) {
        say(err.message, "error");
        return;
      }
      const where = `nodes.${c.target}.inputs.${c.targetHandle}`;
      const refusal = problemsOf(err).find((p) => p.where === where && !/required input/.test(p.message));
      if (refusal) {
        say(`${refusal.where}: ${refusal.message}`, "refused");
        return;
      }
    }
    edit(trial);
  }, [catalogue, edit, say]);

  const onNodesChange = useCallback((changes) => {
    setRfNodes((ns) => applyNodeChanges(changes.filter((c) => c.type !== "remove"), ns));
    const moved = changes.filter((c) => c.type === "position" && c.position);
    const dropped = changes.some((c) => c.type === "position" && c.dragging === false);
    if (moved.length) {
      const positions = Object.fromEntries(moved.map((c) => [c.id, c.position]));
      const next = G.setPositions(docRef.current, positions);
      if (dropped) edit(next, { key: "move", engine: false });
      else {
        docRef.current = next;
        setDoc(next);
      }
    } else if (dropped) {
      edit({ ...docRef.current }, { key: "move", engine: false });
    }
  }, [edit]);

  const onSelectionChange = useCallback(({ nodes }) => setSelected(nodes.map((n) => n.id)), []);

  // React Flow's nodes follow the document; their measured sizes and selection stay.
  useEffect(() => {
    setRfNodes((prev) => {
      const old = new Map(prev.map((n) => [n.id, n]));
      return Object.entries(doc.nodes).map(([id, decl]) => {
        const o = old.get(id);
        return {
          ...(o || {}),
          id, type: "curveflow",
          position: { x: decl.ui?.x ?? 0, y: decl.ui?.y ?? 0 },
          selected: o ? o.selected : selected.includes(id),
          data: { type: decl.type, spec: catalogue.get(decl.type), state: states[id], problems: problems.filter((p) => p.where === `nodes.${id}` || p.where.startsWith(`nodes.${id}.`)) },
        };
      });
    });
  }, [doc, catalogue, states, problems]); // eslint-disable-line react-hooks/exhaustive-deps

  const edges = useMemo(() => edgesOf(doc, catalogue), [doc, catalogue]);
  const [rfEdges, setRfEdges] = useState([]);
  useEffect(() => setRfEdges((prev) => {
    const sel = new Set(prev.filter((e) => e.selected).map((e) => e.id));
    return edges.map((e) => ({ ...e, selected: sel.has(e.id) }));
  }), [edges]);
  const onEdgesChange = useCallback((changes) => {
    setRfEdges((es) => es.map((e) => {
      const c = changes.find((x) => x.id === e.id && x.type === "select");
      return c ? { ...e, selected: c.selected } : e;
    }));
  }, []);

  // ---- files ------------------------------------------------------------------------
  const save = useCallback(async (asPath) => {
    try {
      await api.putGraph(docRef.current);
      const r = await api.save(asPath || file);
      setFile(r.path || asPath || file);
      setSaved(JSON.stringify(docRef.current));
      say(`saved ${r.path || asPath || file}`);
    } catch (err) {
      if (err.status === 422) setProblems(problemsOf(err));
      say(`save failed: ${err.message}`, "error");
    }
  }, [file, say]);

  const saveAs = useCallback(() => setPicker({ mode: "save", start: file || "graph.json", done: (p) => save(p) }), [file, save]);
  const openFile = useCallback(() => setPicker({
    mode: "open", filter: ".json",
    done: async (p) => {
      try {
        const r = await api.open(p);
        const graph = r.graph || r;
        rev.current += 1;
        await adopt(graph, r.path || p);
        schedule(0);
      } catch (err) {
        say(`cannot open ${p}: ${err.message}`, "error");
      }
    },
  }), [adopt, schedule, say]);
  const download = useCallback(() => {
    const blob = new Blob([JSON.stringify(docRef.current, null, 2) + "\n"], { type: "application/json" });
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = (file || `${docRef.current.name || "graph"}.json`).split("/").pop();
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 1000);
  }, [file]);
  const browse = useCallback((role, done) => setPicker({ mode: role === "write" ? "save" : "open", done }), []);

  // ---- keyboard ---------------------------------------------------------------------
  useEffect(() => {
    const onKey = (e) => {
      const typing = /^(INPUT|TEXTAREA|SELECT)$/.test(document.activeElement?.tagName);
      const mod = e.ctrlKey || e.metaKey;
      if (mod && e.key.toLowerCase() === "s") {
        e.preventDefault();
        save();
        return;
      }
      if (typing) return;
      if (mod && e.key.toLowerCase() === "z") {
        e.preventDefault();
        undoRedo(!e.shiftKey);
      } else if (mod && e.key.toLowerCase() === "y") {
        e.preventDefault();
        undoRedo(false);
      } else if (mod && e.key.toLowerCase() === "c") {
        const ids = rfNodes.filter((n) => n.selected).map((n) => n.id);
        if (ids.length) {
          clipboard.current = G.copyNodes(docRef.current, ids);
          navigator.clipboard?.writeText(JSON.stringify(clipboard.current)).catch(() => {});
        }
      } else if (mod && e.key.toLowerCase() === "v") {
        if (!clipboard.current) return;
        const { doc: next, ids } = G.pasteNodes(docRef.current, clipboard.current, { x: 40, y: 40 });
        edit(next);
        setRfNodes((ns) => ns.map((n) => ({ ...n, selected: false })));
        setSelected(ids);
        clipboard.current = { ...clipboard.current, nodes: Object.fromEntries(ids.map((id) => [id, next.nodes[id]])) };
      } else if (mod && e.key.toLowerCase() === "a") {
        e.preventDefault();
        setRfNodes((ns) => ns.map((n) => ({ ...n, selected: true })));
      } else if (e.key === "Delete" || e.key === "Backspace") {
        removeSelected();
      }
    };
    window.addEventListener("keydown", onKey);
    return () => window.removeEventListener("keydown", onKey);
  }, [edit, removeSelected, rfNodes, save, undoRedo]);

  const onDrop = useCallback((e) => {
    const type = e.dataTransfer.getData(DRAG_TYPE);
    if (!type) return;
    e.preventDefault();
    addType(type, flow.screenToFlowPosition({ x: e.clientX, y: e.clientY }));
  }, [addType, flow]);

  // ---- page -------------------------------------------------------------------------
  const one = selected.length === 1 ? selected[0] : null;
  const decl = one ? doc.nodes[one] : null;
  const spec = decl ? catalogue.get(decl.type) : null;
  const dirty = loaded && JSON.stringify(doc) !== saved;
  const counts = Object.values(states).reduce((a, s) => ({ ...a, [s.status]: (a[s.status] || 0) + 1 }), {});
  useEffect(() => {
    document.title = `${dirty ? "● " : ""}${file || doc.name || "untitled"} · curveflow`;
  }, [dirty, file, doc.name]);
  useEffect(() => {
    if (!toast) return undefined;
    const t = setTimeout(() => setToast(null), toast.kind === "info" ? 3000 : 8000);
    return () => clearTimeout(t);
  }, [toast]);

  return (
    <div className="app">
      <header className="toolbar">
        <span className="brand">curveflow</span>
        <span className="file" title={file || "not saved yet"}>{file || "(unsaved graph)"}{dirty ? " ●" : ""}</span>
        <button type="button" onClick={openFile}>Open…</button>
        <button type="button" onClick={() => save()} disabled={!file} title="Ctrl+S">Save</button>
        <button type="button" onClick={saveAs}>Save as…</button>
        <button type="button" onClick={download}>Download</button>
        <span className="sep" />
        <button type="button" onClick={() => undoRedo(true)} disabled={!history.current.past.length} title="Ctrl+Z">Undo</button>
        <button type="button" onClick={() => undoRedo(false)} disabled={!history.current.future.length} title="Ctrl+Shift+Z">Redo</button>
        <span className="sep" />
        <button type="button" className="run" onClick={() => { rev.current += 1; schedule(0); }} disabled={running}>{running ? "Running…" : "Run"}</button>
        <div className="progress" role="progressbar" aria-valuemin={0} aria-valuemax={100} aria-valuenow={progress ? Math.round(progress.fraction * 100) : running ? 0 : 100}>
          <div style={{ width: `${progress ? progress.fraction * 100 : running ? 3 : 0}%` }} />
          <span>{progress ? `${progress.node || ""} ${progress.message || ""} ${Math.round(progress.fraction * 100)}%` : running ? "solving…" : ""}</span>
        </div>
        <span className="counts">
          {Object.entries(counts).map(([k, n]) => <span key={k} className="count" style={{ background: STATE_COLOURS[k] }}>{n} {k}</span>)}
          {problems.length ? <span className="count bad">{problems.length} problem{problems.length > 1 ? "s" : ""}</span> : null}
        </span>
      </header>
      <Palette catalogue={[...catalogue.values()]} onAdd={(t) => addType(t)} />
      <main className="canvas" onDragOver={(e) => { e.preventDefault(); e.dataTransfer.dropEffect = "copy"; }} onDrop={onDrop}>
        <ReactFlow
          nodes={rfNodes}
          edges={rfEdges}
          nodeTypes={nodeTypes}
          onNodesChange={onNodesChange}
          onEdgesChange={onEdgesChange}
          onConnect={onConnect}
          onSelectionChange={onSelectionChange}
          deleteKeyCode={null}
          selectionKeyCode="Shift"
          multiSelectionKeyCode={["Control", "Meta"]}
          minZoom={0.1}
          fitView
          proOptions={{ hideAttribution: false }}
        >
          <Background gap={24} />
          <MiniMap pannable zoomable nodeColor={(n) => STATE_COLOURS[n.data.state?.status] || "#eee"} />
          <Controls />
        </ReactFlow>
        {problems.length ? (
          <div className="problems" role="alert">
            <strong>curveflow validate:</strong>
            {problems.slice(0, 8).map((p, i) => <div key={i}>{p.where ? `${p.where}: ` : ""}{p.message}</div>)}
            {problems.length > 8 ? <div>… and {problems.length - 8} more</div> : null}
          </div>
        ) : null}
        {toast ? <div className={`toast toast-${toast.kind}`} role="status">{toast.text}</div> : null}
      </main>
      <aside className="side">
        <div className="side-params">
          <ParamPanel id={one} decl={decl} spec={spec} state={one ? states[one] : null} problems={one ? problems.filter((p) => p.where.startsWith(`nodes.${one}.`) || p.where === `nodes.${one}`) : []} onParam={(id, name, v) => edit(G.setParam(docRef.current, id, name, v), { key: `param:${id}.${name}` })} onBrowse={browse} />
        </div>
        <Preview id={one} decl={decl} spec={spec} state={one ? states[one] : null} stamp={stamp} />
      </aside>
      {picker ? <FilePicker {...picker} onClose={() => setPicker(null)} /> : null}
    </div>
  );
}

export default function App() {
  return (
    <ReactFlowProvider>
      <Editor />
    </ReactFlowProvider>
  );
}
