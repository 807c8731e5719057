// The canvas page: palette | node editor | parameters and preview. The graph document
// (the JSON file format) is the single state; every edit makes a new document, kept
// for undo, and re-solves after a short pause. A result is shown only when it belongs
// to the latest edit.
import {
  Background, Controls, MiniMap, ReactFlow, ReactFlowProvider, applyNodeChanges, useReactFlow,
  useUpdateNodeInternals,
} from "@xyflow/react";
import { useCallback, useEffect, useLayoutEffect, useMemo, useRef, useState } from "react";
import { api, problemsOf } from "./api.js";
import { setStyle, statusColour, typeColour } from "./colours.js";
import * as G from "./graphdoc.js";
import FilePicker from "./FilePicker.jsx";
import NodeBox from "./NodeBox.jsx";
import Palette, { DRAG_TYPE } from "./Palette.jsx";
import { folderOf, relative, resolve } from "./paths.js";
import ParamPanel from "./ParamPanel.jsx";
import Preview from "./Preview.jsx";

const SEND_DELAY = 120; // ms after the last engine edit (the server debounces runs too)
const UI_DELAY = 800; // ms after the last move: positions are only saved, never solved
const HISTORY = 200;
const nodeTypes = { curveflow: NodeBox };
const EMPTY = { curveflow: 1, name: "untitled", nodes: {} };

/** How far a run is, from the engine's progress events: finished nodes out of the
 * plan's, plus the share of the tasks done since the last node finished, of those
 * known by now (a node's tasks are only counted once it starts, so the engine's own
 * tasks_done/tasks_total can fall when a mapped node starts). Never goes back. */
export class RunMeter {
  next(m) {
    if (this.run !== m.run) Object.assign(this, { run: m.run, nodes: -1, base: 0, best: 0 });
    if (m.nodes_done !== this.nodes) Object.assign(this, { nodes: m.nodes_done, base: m.tasks_done });
    const open = m.tasks_total - this.base;
    const inner = open > 0 ? Math.min(1, (m.tasks_done - this.base + (m.task_fraction ?? 0)) / open) : 0;
    const total = Math.max(m.nodes_total, 1);
    const now = Math.min(1, (m.nodes_done + (m.nodes_done < total ? inner : 0)) / total);
    this.best = Math.max(this.best, now);
    return this.best;
  }
}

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
  const [loaded, setLoaded] = useState(false);
  const history = useRef({ past: [], future: [], key: null, at: 0 });
  const docRef = useRef(doc);
  const latest = useRef(0); // the server's revision of the document on screen
  const editSeq = useRef(0); // edits made so far
  const unsent = useRef(false); // edits not yet accepted by the server
  const placed = useRef(false); // positions the layout gave, not on the server yet
  const shiftHeld = useRef(false);
  const dragFrom = useRef(null); // the document when the current drag began
  const timer = useRef(null);
  const clipboard = useRef(null);
  const meter = useRef(new RunMeter());

  docRef.current = doc;
  const say = useCallback((text, kind = "info") => setToast({ text, kind, at: Date.now() }), []);

  // ---- loading ---------------------------------------------------------------------
  /** Show `view` (the server's {revision, path, graph, problems}); nodes without a saved
   * position get the server's layered layout, the one `curveflow graph` draws. */
  const adopt = useCallback(async (view) => {
    let next = view.graph;
    const unplaced = Object.entries(next.nodes || {}).filter(([, d]) => d?.ui?.x == null).map(([id]) => id);
    if (unplaced.length) {
      try {
        const lay = await api.layout(next);
        next = G.setPositions(next, Object.fromEntries(unplaced.map((id) => [id, lay.nodes[id]])));
      } catch (err) {
        say(`layout: ${err.message}`, "error");
      }
    }
    history.current = { past: [], future: [], key: null, at: 0 };
    // they go with the next edit, or a save (so the file gets what is on screen)
    placed.current = next !== view.graph;
    docRef.current = next;
    setDoc(next);
    setFile(view.path ?? null);
    // positions the layout gave are not an edit: the graph opens clean
    setSaved(JSON.stringify(next));
    latest.current = view.revision;
    setProblems(problemsOf(view));
    setLoaded(true);
    requestAnimationFrame(() => flow.fitView({ padding: 0.08 }));
    refreshState(view.revision);
    return next;
  }, [flow, say]); // eslint-disable-line react-hooks/exhaustive-deps

  useEffect(() => {
    (async () => {
      try {
        const [nodes, style, view] = await Promise.all([api.nodes(), api.style(), api.graph()]);
        setStyle(style);
        setCatalogue(new Map(nodes.map((s) => [s.type, s])));
        await adopt(view);
      } catch (err) {
        say(`cannot reach the server: ${err.message}`, "error");
      }
    })();
  }, []); // eslint-disable-line react-hooks/exhaustive-deps

  // ---- node states: the server solves every accepted revision by itself ------------
  /** Take the server's node states when they belong to the revision on screen. */
  const takeState = useCallback((st) => {
    if (st.revision !== latest.current || unsent.current) return;
    setStates(st.nodes || {});
    setRunning(!!st.running);
    if (!st.running) setProgress(null);
  }, []);
  const refreshState = useCallback((rev) => {
    api.state().then((st) => (rev == null || st.revision === rev) && takeState(st), () => {});
  }, [takeState]);

  useEffect(() => {
    const es = api.events();
    const parse = (e) => {
      try { return JSON.parse(e.data); } catch { return null; }
    };
    const mine = (m) => m && m.revision === latest.current && !unsent.current;
    es.addEventListener("hello", (e) => { const m = parse(e); if (m) takeState(m); });
    es.addEventListener("state", (e) => { const m = parse(e); if (m) takeState(m); });
    es.addEventListener("resync", () => refreshState());
    es.addEventListener("node", (e) => {
      const m = parse(e);
      if (!mine(m)) return;
      const { revision, run, node, ...st } = m;
      setStates((s) => ({ ...s, [node]: st }));
    });
    es.addEventListener("progress", (e) => {
      const m = parse(e);
      if (!mine(m)) return;
      const fraction = meter.current.next(m);
      setRunning(true);
      setProgress({ fraction, node: m.node, message: m.message, done: m.nodes_done, total: m.nodes_total });
      if (m.task_fraction != null) setStates((s) => (s[m.node] ? { ...s, [m.node]: { ...s[m.node], status: "running", progress: m.task_fraction } } : s));
    });
    es.addEventListener("run-start", (e) => {
      if (!mine(parse(e))) return;
      setRunning(true);
      setProgress({ fraction: 0, node: "", message: "" });
    });
    // a finished run: its report has the seconds; the state has everything
    es.addEventListener("run-end", (e) => { const m = parse(e); if (mine(m)) refreshState(m.revision); });
    es.addEventListener("run-cancelled", (e) => { const m = parse(e); if (mine(m)) refreshState(m.revision); });
    return () => es.close();
  }, [refreshState, takeState]);

  // ---- sending edits ----------------------------------------------------------------
  /** PUT the document as it is now; the answer's revision is the one shown from then on. */
  const send = useCallback(async () => {
    const seq = editSeq.current;
    placed.current = false;
    try {
      const view = await api.putGraph(docRef.current);
      if (seq !== editSeq.current) return; // a newer edit is on its way
      unsent.current = false;
      latest.current = view.revision;
      setProblems(problemsOf(view));
      refreshState(view.revision);
    } catch (err) {
      if (seq !== editSeq.current) return;
      unsent.current = false;
      if (err.status === 422) setProblems(problemsOf(err));
      say(`could not send the graph: ${err.message}`, "error");
    }
  }, [refreshState, say]);

  const schedule = useCallback((delay = SEND_DELAY) => {
    clearTimeout(timer.current);
    timer.current = setTimeout(send, delay);
  }, [send]);

  /** Send what is pending now (before a save, a run or a download). */
  const flush = useCallback(async () => {
    if (!unsent.current && !placed.current) return;
    clearTimeout(timer.current);
    await send();
  }, [send]);

  // ---- editing ----------------------------------------------------------------------
  /** Show at once what going from `prev` to `next` made stale (the nodes it changed and
   * their descendants: their results belong to parameters no longer on screen); the
   * server's states follow. Returns the changed nodes. */
  const markStale = useCallback((prev, next) => {
    const changed = G.changedNodes(prev, next);
    if (changed.length) {
      const stale = G.downstream(next, changed.filter((id) => next.nodes[id]));
      setStates((s) => {
        const out = {};
        for (const [id, st] of Object.entries(s)) if (next.nodes[id]) out[id] = stale.has(id) ? { status: "stale" } : st;
        for (const id of stale) if (!out[id]) out[id] = { status: "stale" };
        return out;
      });
    }
    return changed;
  }, []);

  /** Make `next` the document; `key` merges a burst of the same edit (a slider drag)
   * into one undo step; engine edits mark what they touch stale and re-solve. */
  const edit = useCallback((next, { key = null, engine = true, from = null } = {}) => {
    const prev = from || docRef.current;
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
    editSeq.current += 1;
    unsent.current = true;
    const changed = engine ? markStale(prev, next) : [];
    schedule(changed.length ? SEND_DELAY : UI_DELAY);
  }, [markStale, schedule]);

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
    editSeq.current += 1;
    unsent.current = true;
    schedule(markStale(prev, next).length ? SEND_DELAY : UI_DELAY);
  }, [markStale, schedule]);

  /** Add a node of `type` where it was dropped, or (double-click in the palette) in
   * the middle of the canvas, moved to where it covers no other box. */
  const addType = useCallback((type, position) => {
    let where = position;
    if (!where) {
      const r = document.querySelector(".canvas").getBoundingClientRect();
      const spec = catalogue.get(type);
      const rows = Math.max(Object.keys(spec?.inputs || {}).length, Object.keys(spec?.outputs || {}).length);
      const size = { width: 190, height: 40 + 20 * rows + 8 };
      const centre = flow.screenToFlowPosition({ x: r.left + r.width / 2, y: r.top + r.height / 2 });
      const boxes = flow.getNodes().map((n) => ({ ...n.position, width: n.measured?.width ?? 190, height: n.measured?.height ?? 80 }));
      where = G.freeSpot(boxes, { x: centre.x - size.width / 2, y: centre.y - size.height / 2 }, size);
    }
    const { doc: next, id } = G.addNode(docRef.current, type, where);
    edit(next);
    setSelected([id]);
  }, [catalogue, edit, flow]);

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
    const many = spec?.inputs?.[c.targetHandle]?.many;
    const mode = many || shiftHeld.current ? "add" : "replace";
    // the engine decides what may be wired: ask it, and show its own words on refusal
    try {
      const r = await api.connect(`${c.source}.${c.sourceHandle}`, `${c.target}.${c.targetHandle}`, mode, docRef.current);
      if (!r.ok) {
        say(r.message || problemsOf(r).map((p) => `${p.where}: ${p.message}`).join("; "), "refused");
        return;
      }
      edit(G.setNodeInputs(docRef.current, c.target, { ...(docRef.current.nodes[c.target].inputs || {}), ...r.inputs }));
    } catch (err) {
      say(err.message, "error");
    }
  }, [catalogue, edit, say]);

  const onNodesChange = useCallback((changes) => {
    setRfNodes((ns) => applyNodeChanges(changes.filter((c) => c.type !== "remove"), ns));
    const at = docRef.current.nodes;
    const moved = changes.filter((c) => c.type === "position" && c.position &&
      (c.position.x !== at[c.id]?.ui?.x || c.position.y !== at[c.id]?.ui?.y));
    const dropped = changes.some((c) => c.type === "position" && c.dragging === false);
    let next = docRef.current;
    if (moved.length) {
      dragFrom.current ??= docRef.current;
      next = G.setPositions(next, Object.fromEntries(moved.map((c) => [c.id, c.position])));
    }
    if (dropped && dragFrom.current) {
      // the whole drag is one undo step, from where the boxes were when it began
      edit(next, { engine: false, from: dragFrom.current });
      dragFrom.current = null;
    } else if (moved.length) {
      docRef.current = next;
      setDoc(next);
    }
  }, [edit]);

  const onSelectionChange = useCallback(({ nodes }) => setSelected(nodes.map((n) => n.id)), []);

  // React Flow's nodes follow the document; their measured sizes and selection stay,
  // and a node whose declaration, state and problems did not change keeps its data
  // object, so its box does not re-render. A layout effect: its update is rendered before
  // the browser does anything else, so a box never shows a state the page has left (an
  // edit's "stale" reaches the boxes with the edit, not a task later).
  useLayoutEffect(() => {
    setRfNodes((prev) => {
      const old = new Map(prev.map((n) => [n.id, n]));
      return Object.entries(doc.nodes).map(([id, decl]) => {
        const o = old.get(id);
        const mine = problems.filter((p) => p.where === `nodes.${id}` || p.where.startsWith(`nodes.${id}.`));
        const spec = catalogue.get(decl.type);
        const same = o && o.data.type === decl.type && o.data.spec === spec && o.data.state === states[id] &&
          JSON.stringify(o.data.problems) === JSON.stringify(mine);
        const position = { x: decl.ui?.x ?? 0, y: decl.ui?.y ?? 0 };
        const moved = !o || o.position.x !== position.x || o.position.y !== position.y;
        if (same && !moved) return o;
        return {
          ...(o || {}),
          id, type: "curveflow",
          position: moved ? position : o.position,
          selected: o ? o.selected : selected.includes(id),
          data: same ? o.data : { type: decl.type, spec, state: states[id], problems: mine },
        };
      });
    });
  }, [doc, catalogue, states, problems]); // eslint-disable-line react-hooks/exhaustive-deps

  // a wire is drawn between measured handles: when boxes come or go (a graph opened,
  // a paste, the catalogue arriving), have React Flow measure them again once drawn,
  // so that no wire is left undrawn for want of its handles
  const updateNodeInternals = useUpdateNodeInternals();
  const boxKey = `${catalogue.size}|${Object.keys(doc.nodes).join(",")}`;
  const edges = useMemo(() => edgesOf(doc, catalogue), [doc, catalogue]);
  // measured on the next frame and once more after the boxes settled (a box's handles
  // can appear after its first paint, when its spec or state arrives)
  useEffect(() => {
    const ids = Object.keys(docRef.current.nodes);
    const frame = requestAnimationFrame(() => updateNodeInternals(ids));
    const settled = setTimeout(() => updateNodeInternals(ids), 300);
    return () => { cancelAnimationFrame(frame); clearTimeout(settled); };
  }, [boxKey, edges, updateNodeInternals]);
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
  const save = useCallback(async (asPath, overwrite = false) => {
    try {
      await flush();
      const view = await api.save(asPath, overwrite);
      setFile(view.saved || view.path);
      setSaved(JSON.stringify(view.graph));
      latest.current = view.revision;
      say(`saved ${view.saved || view.path}`);
    } catch (err) {
      if (err.status === 409 && asPath && window.confirm(`${err.message}\n\nReplace it?`)) return save(asPath, true);
      if (err.status === 400 && !asPath) return setPicker({ mode: "save", start: `${docRef.current.name || "graph"}.json`, filter: "json", done: (p) => save(p) });
      say(`save failed: ${err.message}`, "error");
    }
    return undefined;
  }, [flush, say]);

  const saveAs = useCallback(() => setPicker({ mode: "save", start: file || `${docRef.current.name || "graph"}.json`, filter: "json", done: (p) => save(p) }), [file, save]);
  const openFile = useCallback(() => setPicker({
    mode: "open", filter: "json",
    done: async (p) => {
      try {
        await adopt(await api.open(p));
      } catch (err) {
        const why = err.status === 422 && problemsOf(err).length ? problemsOf(err).map((x) => `${x.where}: ${x.message}`).join("; ") : err.message;
        say(`cannot open ${p}: ${why}`, "error");
      }
    },
  }), [adopt, say]);
  const download = useCallback(async () => {
    await flush();
    const a = document.createElement("a");
    a.href = "api/download";
    a.download = (file || `${docRef.current.name || "graph"}.json`).split("/").pop();
    document.body.appendChild(a);
    a.click();
    a.remove();
  }, [file, flush]);
  const runNow = useCallback(async () => {
    await flush();
    setRunning(true);
    try {
      const report = await api.run();
      if (report.revision === latest.current) refreshState(report.revision);
    } catch (err) {
      say(`run: ${err.message}`, "error");
    }
  }, [flush, refreshState, say]);
  /** The file picker for a path param: it lists --root, the param is relative to the
   * graph file's folder (the root for a graph never saved), as on the command line. */
  const browse = useCallback((role, current, done) => {
    const base = folderOf(file);
    setPicker({
      mode: role === "write" ? "save" : "open",
      start: (current && resolve(base, current)) || (base ? `${base}/` : ""),
      done: (p) => done(relative(base, p)),
    });
  }, [file]);

  // ---- keyboard ---------------------------------------------------------------------
  useEffect(() => {
    const onKey = (e) => {
      shiftHeld.current = e.shiftKey;
      const el = document.activeElement;
      // typing: the browser's own undo, copy, paste and delete work inside the field
      const typing = el?.isContentEditable || el?.tagName === "TEXTAREA" ||
        (el?.tagName === "INPUT" && !/^(checkbox|radio|range|button|submit|reset|color|file)$/.test(el.type));
      // a focused slider, toggle or drop-down: Delete and the clipboard keys are not for the graph
      const control = /^(INPUT|SELECT)$/.test(el?.tagName);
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
      } else if (control) {
        // nothing else for the graph while a form control has the focus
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
    const onUp = (e) => { shiftHeld.current = e.shiftKey; };
    window.addEventListener("keydown", onKey);
    window.addEventListener("keyup", onUp);
    return () => {
      window.removeEventListener("keydown", onKey);
      window.removeEventListener("keyup", onUp);
    };
  }, [edit, removeSelected, rfNodes, save, undoRedo]);

  const onDrop = useCallback((e) => {
    const type = e.dataTransfer.getData(DRAG_TYPE);
    if (!type) return;
    e.preventDefault();
    addType(type, flow.screenToFlowPosition({ x: e.clientX, y: e.clientY }));
  }, [addType, flow]);

  // ---- page -------------------------------------------------------------------------
  const paletteTypes = useMemo(() => [...catalogue.values()], [catalogue]);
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
        <button type="button" onClick={() => save()} title="Ctrl+S">Save</button>
        <button type="button" onClick={saveAs}>Save as…</button>
        <button type="button" onClick={download}>Download</button>
        <span className="sep" />
        <button type="button" onClick={() => undoRedo(true)} disabled={!history.current.past.length} title="Ctrl+Z">Undo</button>
        <button type="button" onClick={() => undoRedo(false)} disabled={!history.current.future.length} title="Ctrl+Shift+Z">Redo</button>
        <span className="sep" />
        <button type="button" className="run" onClick={runNow} disabled={running}>{running ? "Running…" : "Run"}</button>
        <div className="progress" role="progressbar" aria-valuemin={0} aria-valuemax={100} aria-valuenow={progress ? Math.round(progress.fraction * 100) : running ? 0 : 100}>
          <div style={{ width: `${progress ? progress.fraction * 100 : running ? 3 : 0}%` }} />
          <span>{progress ? `${Math.round(progress.fraction * 100)}%${progress.total ? ` · ${progress.done}/${progress.total} nodes` : ""}${progress.node ? ` · ${progress.node}` : ""}${progress.message ? `: ${progress.message}` : ""}` : running ? "solving…" : ""}</span>
        </div>
        <span className="counts">
          {Object.entries(counts).map(([k, n]) => <span key={k} className="count" style={{ background: statusColour(k) }}>{n} {k}</span>)}
          {problems.length ? <span className="count bad">{problems.length} problem{problems.length > 1 ? "s" : ""}</span> : null}
        </span>
      </header>
      <Palette catalogue={paletteTypes} onAdd={addType} />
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
          <MiniMap pannable zoomable nodeColor={(n) => statusColour(n.data.state?.status)} />
          <Controls />
        </ReactFlow>
        <Legend doc={doc} catalogue={catalogue} />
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
          <ParamPanel id={one} decl={decl} spec={spec} state={one ? states[one] : null} problems={one ? problems.filter((p) => p.where.startsWith(`nodes.${one}.`) || p.where === `nodes.${one}`) : []} onParam={(id, name, v, { merge = false } = {}) => edit(G.setParam(docRef.current, id, name, v), { key: merge ? `param:${id}.${name}` : null })} onBrowse={browse} />
        </div>
        <Preview id={one} doc={doc} catalogue={catalogue} spec={spec} state={one ? states[one] : null} />
      </aside>
      {picker ? <FilePicker {...picker} onClose={() => setPicker(null)} /> : null}
    </div>
  );
}

/** The port types wired in this graph, with their colours. */
function Legend({ doc, catalogue }) {
  const types = new Set();
  for (const decl of Object.values(doc.nodes)) {
    const spec = catalogue.get(decl.type);
    for (const o of Object.values(spec?.outputs || {})) types.add(o.type);
  }
  if (!types.size) return null;
  return (
    <div className="legend" aria-label="port types">
      {[...types].sort().map((t) => <span key={t}><i style={{ background: typeColour(t) }} />{t}</span>)}
      <span className="muted">▮ list port</span>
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
