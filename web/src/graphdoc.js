// Pure edits of a graph document (the curveflow JSON file format). Every function returns
// a new document and never mutates its argument, so a document can be kept as an undo
// snapshot. Positions live in each node's `ui` field ({x, y}); nothing else is ever added.

/** The sources wired into `port` of node `decl`, always as a list of "node.port" strings. */
export function sources(decl, port) {
  const ref = (decl.inputs || {})[port];
  if (ref === undefined) return [];
  return Array.isArray(ref) ? ref : [ref];
}

function withNodes(doc, nodes) {
  return { ...doc, nodes };
}

function setInputs(decl, inputs) {
  const out = { ...decl };
  if (Object.keys(inputs).length) out.inputs = inputs;
  else delete out.inputs;
  return out;
}

/** A node id not used yet, from the last part of the type name: "trend", "trend_2", ... */
export function freshId(doc, typeName) {
  const base = typeName.split(".").pop().replace(/[^A-Za-z0-9_-]/g, "_");
  const stem = /^[A-Za-z_]/.test(base) ? base : `n_${base}`;
  if (!(stem in doc.nodes)) return stem;
  for (let i = 2; ; i++) if (!(`${stem}_${i}` in doc.nodes)) return `${stem}_${i}`;
}

export function addNode(doc, typeName, position) {
  const id = freshId(doc, typeName);
  const decl = { type: typeName, ui: roundPos(position) };
  return { doc: withNodes(doc, { ...doc.nodes, [id]: decl }), id };
}

/** Where to put a new box of `size` ({width, height}) wanted at `at` ({x, y}, its
 * top-left corner) so that it overlaps none of `boxes` ({x, y, width, height}) with
 * `gap` to spare: `at` itself when free, else the nearest free place straight below or
 * above it, in steps of `gap`. */
export function freeSpot(boxes, at, size, gap = 28) {
  const clear = (y) => boxes.every((b) => at.x + size.width + gap <= b.x || b.x + b.width + gap <= at.x ||
    y + size.height + gap <= b.y || b.y + b.height + gap <= y);
  for (let k = 0; k <= 400; k++) {
    for (const y of k ? [at.y + k * gap, at.y - k * gap] : [at.y]) if (clear(y)) return { x: at.x, y };
  }
  return at;
}

function roundPos(p) {
  return { x: Math.round(p.x), y: Math.round(p.y) };
}

/** Remove nodes and every wire that came from them. */
export function removeNodes(doc, ids) {
  const gone = new Set(ids);
  const nodes = {};
  for (const [id, decl] of Object.entries(doc.nodes)) {
    if (gone.has(id)) continue;
    const inputs = {};
    for (const port of Object.keys(decl.inputs || {})) {
      const kept = sources(decl, port).filter((r) => !gone.has(r.split(".")[0]));
      if (kept.length) inputs[port] = packRef(decl, port, kept);
    }
    nodes[id] = decl.inputs ? setInputs(decl, inputs) : decl;
  }
  return withNodes(doc, nodes);
}

// Keep the file's own spelling: one source stays a string unless it was a list.
function packRef(decl, port, refs) {
  const was = (decl.inputs || {})[port];
  return refs.length === 1 && !Array.isArray(was) ? refs[0] : refs;
}

/** Replace the inputs of node `id` (as the server's /api/connect answers them). */
export function setNodeInputs(doc, id, inputs) {
  return withNodes(doc, { ...doc.nodes, [id]: setInputs(doc.nodes[id], inputs) });
}

/** Remove the wire from `source` into `target.port`. */
export function disconnect(doc, source, target, port) {
  const decl = doc.nodes[target];
  if (!decl) return doc;
  const refs = sources(decl, port).filter((r) => r !== source);
  const inputs = { ...(decl.inputs || {}) };
  if (refs.length) inputs[port] = packRef(decl, port, refs);
  else delete inputs[port];
  return withNodes(doc, { ...doc.nodes, [target]: setInputs(decl, inputs) });
}

/** Set one param; `undefined` removes it (back to the node type's default). */
export function setParam(doc, id, name, value) {
  const decl = doc.nodes[id];
  const params = { ...(decl.params || {}) };
  if (value === undefined) delete params[name];
  else params[name] = value;
  const out = { ...decl, params };
  if (!Object.keys(params).length) delete out.params;
  return withNodes(doc, { ...doc.nodes, [id]: out });
}

/** Store positions ({id: {x, y}}) in the nodes' `ui` fields. */
export function setPositions(doc, positions) {
  const nodes = { ...doc.nodes };
  for (const [id, p] of Object.entries(positions)) {
    if (nodes[id]) nodes[id] = { ...nodes[id], ui: { ...(nodes[id].ui || {}), ...roundPos(p) } };
  }
  return withNodes(doc, nodes);
}

/** The selected nodes with the wires among them, for the clipboard. */
export function copyNodes(doc, ids) {
  const keep = new Set(ids);
  const nodes = {};
  for (const id of ids) {
    const decl = doc.nodes[id];
    if (!decl) continue;
    const inputs = {};
    for (const port of Object.keys(decl.inputs || {})) {
      const refs = sources(decl, port).filter((r) => keep.has(r.split(".")[0]));
      if (refs.length) inputs[port] = packRef(decl, port, refs);
    }
    nodes[id] = setInputs(structuredClone(decl), inputs);
  }
  return { curveflow: 1, nodes };
}

/** Paste clipboard nodes under fresh ids, shifted by `offset`; returns the new ids. */
export function pasteNodes(doc, clip, offset) {
  const rename = {};
  let nodes = { ...doc.nodes };
  for (const [id, decl] of Object.entries(clip.nodes)) {
    rename[id] = freshId({ nodes }, id.replace(/_\d+$/, "") || decl.type);
    nodes[rename[id]] = {};
  }
  for (const [id, decl] of Object.entries(clip.nodes)) {
    const inputs = {};
    for (const port of Object.keys(decl.inputs || {})) {
      const refs = sources(decl, port).map((r) => {
        const [n, p] = [r.split(".")[0], r.slice(r.indexOf(".") + 1)];
        return `${rename[n]}.${p}`;
      });
      inputs[port] = packRef(decl, port, refs);
    }
    const ui = decl.ui ? { ...decl.ui } : { x: 0, y: 0 };
    nodes[rename[id]] = setInputs({ ...structuredClone(decl), ui: roundPos({ x: ui.x + offset.x, y: ui.y + offset.y }) }, inputs);
  }
  return { doc: withNodes(doc, nodes), ids: Object.values(rename) };
}

/** Ids of `ids` and every node downstream of them. */
export function downstream(doc, ids) {
  const out = new Set(ids);
  let grew = true;
  while (grew) {
    grew = false;
    for (const [id, decl] of Object.entries(doc.nodes)) {
      if (out.has(id)) continue;
      for (const port of Object.keys(decl.inputs || {})) {
        if (sources(decl, port).some((r) => out.has(r.split(".")[0]))) {
          out.add(id);
          grew = true;
          break;
        }
      }
    }
  }
  return out;
}

/** Nodes whose declaration (type, params or inputs, not `ui`) differs between a and b. */
export function changedNodes(a, b) {
  const strip = (d) => (d ? JSON.stringify({ ...d, ui: undefined, comment: undefined }) : "");
  const ids = new Set([...Object.keys(a.nodes), ...Object.keys(b.nodes)]);
  return [...ids].filter((id) => strip(a.nodes[id]) !== strip(b.nodes[id]));
}

/** The document without `ui` fields: what the engine sees. */
export function engineView(doc) {
  const nodes = {};
  for (const [id, decl] of Object.entries(doc.nodes)) {
    const { ui, ...rest } = decl;
    nodes[id] = rest;
  }
  return JSON.stringify({ ...doc, nodes });
}

/** The cloud to grey under node `id`'s result in the preview: the nearest Points
 * output upstream ({node, port}, or null), its own input when that is a cloud, else
 * through the nodes before it (a B-spline's skeleton comes from Trend, whose input is
 * the cloud); inputs in their spec order, a list input by its first wire.
 * `catalogue` maps type names to node specs (GET /api/nodes). */
export function cloudUpstream(doc, catalogue, id) {
  const seen = new Set([id]);
  let layer = [id];
  for (let depth = 0; depth < 8 && layer.length; depth++) {
    const next = [];
    for (const n of layer) {
      const decl = doc.nodes[n];
      for (const port of Object.keys(catalogue.get(decl?.type)?.inputs || {})) {
        const ref = (decl.inputs || {})[port];
        const first = Array.isArray(ref) ? ref[0] : ref;
        if (!first) continue;
        const [src, out] = [first.split(".")[0], first.slice(first.indexOf(".") + 1)];
        if (catalogue.get(doc.nodes[src]?.type)?.outputs?.[out]?.type === "Points") return { node: src, port: out };
        if (!seen.has(src)) { seen.add(src); next.push(src); }
      }
    }
    layer = next;
  }
  return null;
}
