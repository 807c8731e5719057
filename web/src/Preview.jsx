// Preview of the selected node's output: points, curves and skeletons in the viewer
// (2D with equal axes or 3D), the node's input cloud greyed underneath, Metrics,
// Reports and Tables as tables; list outputs item by item with a chooser.
import { useEffect, useRef, useState } from "react";
import { api } from "./api.js";
import { cloudUpstream } from "./graphdoc.js";
import { END, JUNCTION } from "./colours.js";
import { Viewer } from "./viewer.js";

export const MAX_POINTS = 200000;
const GEOMETRY = new Set(["Points", "Curve", "Skeleton"]);

let worker = null;
let jobs = 0;
const waiting = new Map();

function fetchPreview(main, under) {
  if (!worker) {
    worker = new Worker(new URL("preview-worker.js", document.baseURI), { type: "module" });
    worker.onerror = (e) => {
      for (const [j, done] of waiting) done({ job: j, error: `preview: ${e.message}` });
      waiting.clear();
    };
    worker.onmessage = (e) => {
      const done = waiting.get(e.data.job);
      waiting.delete(e.data.job);
      done?.(e.data);
    };
  }
  const job = ++jobs;
  for (const [j, done] of waiting) if (j < job) { done({ job: j, superseded: true }); waiting.delete(j); }
  return new Promise((resolve) => {
    waiting.set(job, resolve);
    worker.postMessage({ job, main, under });
  });
}

function Table({ table }) {
  return (
    <div className="preview-table">
      {table.title ? <h4>{table.title}</h4> : null}
      {table.text ? <pre className="report-text">{table.text}</pre> : null}
      <table>
        <thead><tr>{table.columns.map((c) => <th key={c}>{c}</th>)}</tr></thead>
        <tbody>
          {table.rows.map((r, i) => (
            <tr key={i}>{r.map((x, j) => <td key={j}>{typeof x === "number" ? +x.toPrecision(6) : String(x)}</td>)}</tr>
          ))}
        </tbody>
      </table>
    </div>
  );
}

export default function Preview({ id, doc, catalogue, spec, state }) {
  const box = useRef(null);
  const viewer = useRef(null);
  const shownKey = useRef("");
  const liveKey = useRef("");
  const [port, setPort] = useState(null);
  const [item, setItem] = useState(0);
  const [shown, setShown] = useState(null);
  const [busy, setBusy] = useState(false);
  const outputs = Object.entries(spec?.outputs || {});
  // by default the first output that is not just the files a writer wrote
  const current = outputs.find(([n]) => n === port) ? port :
    (outputs.find(([, o]) => o.type !== "Files") || outputs[0])?.[0];
  const ready = !!state && (state.status === "executed" || state.status === "cached");
  // a new result of this node (or a new state) is a new key; equal keys mean equal values
  const stateKey = ready ? `${state.status}|${state.seconds}|${state.summary}|${state.executed_tasks}` : "";
  liveKey.current = `${id}|${stateKey}`;

  useEffect(() => {
    viewer.current = new Viewer(box.current);
    return () => viewer.current.dispose();
  }, []);
  useEffect(() => setItem(0), [id]);

  useEffect(() => {
    if (!id || !current || !ready) {
      setShown(null);
      shownKey.current = "";
      viewer.current.show([], 2);
      return undefined;
    }
    let live = true;
    const asked = `${id}|${stateKey}`;
    const key = `${id}.${current}`;
    const main = api.valueUrl(id, current, item, MAX_POINTS);
    const src = GEOMETRY.has(spec.outputs[current].type) ? cloudUpstream(doc, catalogue, id) : null;
    const under = src ? api.valueUrl(src.node, src.port, item, MAX_POINTS) : null;
    setBusy(true);
    fetchPreview(main, under).then((res) => {
      if (!live || res.superseded) return;
      setBusy(false);
      if (res.pending) {
        setShown({ key, pending: true });
        viewer.current.show([], 2);
        return;
      }
      if (res.error) {
        setShown({ key, error: res.error });
        viewer.current.show([], 2);
        return;
      }
      // the node was edited (or re-solved) meanwhile: this value belongs to parameters
      // no longer on screen, and the effect asks again for the new ones
      if (liveKey.current !== asked) return;
      viewer.current.show(res.layers, res.dim, { keepCamera: shownKey.current === key });
      shownKey.current = key;
      setShown({ key, info: res.info, table: res.table, stamp: `${key}|${res.info.revision}|${stateKey}|${item}` });
    });
    return () => { live = false; };
  }, [id, current, item, stateKey]); // eslint-disable-line react-hooks/exhaustive-deps

  // what is shown until the asked value arrives belongs to another node or port: keep it
  // off the panel (the viewer keeps its picture under "loading…" rather than flash empty)
  const own = shown?.key === `${id}.${current}` ? shown : null;
  const info = own?.info;
  const count = info?.list ? info.items : null;
  const geometric = spec && current && GEOMETRY.has(spec.outputs[current].type);
  return (
    <div className="preview" data-preview={id || ""} data-stamp={own?.stamp ?? ""}>
      <div className="preview-bar">
        <strong>{id || "Preview"}</strong>
        {outputs.length > 1 ? (
          <select aria-label="output port" value={current || ""} onChange={(e) => setPort(e.target.value)}>
            {outputs.map(([n, o]) => <option key={n} value={n}>{n} · {o.type}{o.many ? "[]" : ""}</option>)}
          </select>
        ) : current ? <span className="muted">{current}</span> : null}
        {count ? (
          <span className="item-chooser">
            <button type="button" onClick={() => setItem(Math.max(0, item - 1))} disabled={item <= 0} aria-label="previous item">‹</button>
            <select aria-label="list item" value={item} onChange={(e) => setItem(Number(e.target.value))}>
              {Array.from({ length: count }, (_, i) => <option key={i} value={i}>item {i + 1} / {count}</option>)}
            </select>
            <button type="button" onClick={() => setItem(Math.min(count - 1, item + 1))} disabled={item >= count - 1} aria-label="next item">›</button>
          </span>
        ) : null}
        {busy ? <span className="muted">loading…</span> : null}
        <button type="button" className="fit" onClick={() => viewer.current.fit()} title="Zoom to fit">⤢</button>
      </div>
      <div className="preview-info">
        {!id ? "Select a node to preview its output." : !ready || own?.pending ? (state?.status === "failed" ? "The node failed: see its error above." : `No result for the current parameters yet${own?.pending ? " (solving)" : state?.status ? ` (${state.status})` : ""}.`) : own?.error ? <span className="field-error">{own.error}</span> : info ? describe(info) : null}
      </div>
      <div className={`viewport${geometric && ready ? "" : " hidden"}`} ref={box} />
      {ready && own?.table ? <Table table={own.table} /> : null}
    </div>
  );
}

function describe(info) {
  const parts = [];
  if (info.count != null && info.kind === "points") parts.push(info.shown != null && info.shown < info.count ? `${info.count.toLocaleString()} points (${info.shown.toLocaleString()} shown)` : `${info.count.toLocaleString()} points`);
  if (info.kind === "curve") parts.push(`${info.closed ? "closed" : "open"} B-spline, degree ${info.degree}, length ${+info.length.toPrecision(4)}`);
  if (info.kind === "skeleton") parts.push(<>skeleton: {info.count?.toLocaleString()} vertices; <b style={{ color: JUNCTION }}>■</b> junctions, <b style={{ color: END }}>●</b> ends</>);
  if (info.under) parts.push(`input cloud greyed: ${info.under.count?.toLocaleString() ?? "?"} points${info.under.shown != null && info.under.shown < info.under.count ? ` (${info.under.shown.toLocaleString()} shown)` : ""}`);
  if (info.bridged) parts.push(info.flagged ? `dashed: ${info.bridged} inferred segments (bridged, not measured)` : `dashed: ${info.bridged} segments with no input point within 5× its spacing`);
  return parts.flatMap((p, i) => (i ? [" · ", p] : [p])).map((p, i) => <span key={i}>{p}</span>);
}
