// Fetches preview values off the main thread and turns them into typed arrays ready for
// three.js, so a 200,000-point cloud never blocks the page (JSON parsing and array
// building happen here; the main thread only uploads the buffers).
//
// A message {job, main: url, under: url|null} answers {job, dim, layers, info, table}
// or {job, error}. `layers` are {kind: "points"|"segments"|"markers", xyz: Float32Array,
// colour, size, shape, dashed, dash, grey}; `info` says what is shown (true count,
// points sent, list length).

import { CHUNK } from "./chunk.js";
import { END, JUNCTION } from "./colours.js";

const RESULT = { Points: "#1f5fd1", Curve: "#d1145a", Skeleton: "#7b2cbf" };

/** Rows of coordinates as xyz triples relative to `origin` (float64 arithmetic, then
 * float32, so survey coordinates keep their millimetres). `rows` is the server's
 * nested [[x, y(, z)], ...] or its packed {dtype: "float32", shape, offset, base64}. */
function flat(rows, origin) {
  if (rows && rows.base64 !== undefined) {
    const [n, d] = rows.shape;
    const bin = atob(rows.base64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    const packed = new Float32Array(bytes.buffer);
    const out = new Float32Array(n * 3);
    const shift = [0, 1, 2].map((a) => (a < d ? rows.offset[a] : 0) - origin[a]);
    for (let i = 0; i < n; i++) {
      for (let a = 0; a < 3; a++) out[3 * i + a] = a < d ? packed[d * i + a] + shift[a] : 0;
    }
    return out;
  }
  const n = rows.length;
  const out = new Float32Array(n * 3);
  for (let i = 0; i < n; i++) {
    const r = rows[i];
    out[3 * i] = r[0] - origin[0];
    out[3 * i + 1] = r[1] - origin[1];
    out[3 * i + 2] = r.length > 2 ? r[2] - origin[2] : 0;
  }
  return out;
}

/** Each polyline as segment pairs, for one LineSegments draw call. */
function segments(polylines, closed) {
  let count = 0;
  for (const p of polylines) count += Math.max(0, p.length / 3 - 1) + (closed && p.length > 6 ? 1 : 0);
  const out = new Float32Array(count * 6);
  let k = 0;
  for (const p of polylines) {
    const n = p.length / 3;
    const last = closed && n > 2 ? n : n - 1;
    for (let i = 0; i < last; i++) {
      const j = (i + 1) % n;
      out.set(p.subarray(3 * i, 3 * i + 3), k);
      out.set(p.subarray(3 * j, 3 * j + 3), k + 3);
      k += 6;
    }
  }
  return out;
}

// A uniform grid over the cloud for nearest-point queries (the cloud is at most the
// 200,000 points the server sends).
class Grid {
  constructor(xyz, cell) {
    this.xyz = xyz;
    this.cell = cell;
    this.map = new Map();
    for (let i = 0; i < xyz.length / 3; i++) {
      const key = this.key(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
      let list = this.map.get(key);
      if (!list) this.map.set(key, (list = []));
      list.push(i);
    }
  }
  key(x, y, z) {
    const c = this.cell;
    return `${Math.floor(x / c)},${Math.floor(y / c)},${Math.floor(z / c)}`;
  }
  /** Is a point within `cell` of (x, y, z)? */
  near(x, y, z) {
    const c = this.cell;
    const [i, j, k] = [Math.floor(x / c), Math.floor(y / c), Math.floor(z / c)];
    for (let a = i - 1; a <= i + 1; a++)
      for (let b = j - 1; b <= j + 1; b++)
        for (let d = k - 1; d <= k + 1; d++) {
          const list = this.map.get(`${a},${b},${d}`);
          if (!list) continue;
          for (const q of list) {
            const dx = this.xyz[3 * q] - x, dy = this.xyz[3 * q + 1] - y, dz = this.xyz[3 * q + 2] - z;
            if (dx * dx + dy * dy + dz * dz <= c * c) return true;
          }
        }
    return false;
  }
}

/** Mean nearest-neighbour spacing of a cloud, estimated on up to 400 sample points. */
function spacing(xyz) {
  const n = xyz.length / 3;
  if (n < 2) return 0;
  let lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < n; i++) for (let a = 0; a < 3; a++) {
    lo[a] = Math.min(lo[a], xyz[3 * i + a]);
    hi[a] = Math.max(hi[a], xyz[3 * i + a]);
  }
  const ext = Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) || 1;
  let cell = ext / Math.sqrt(n);
  const grid = new Grid(xyz, cell);
  const step = Math.max(1, Math.floor(n / 400));
  let total = 0, m = 0;
  for (let s = 0; s < n; s += step) {
    let best = Infinity;
    const [x, y, z] = [xyz[3 * s], xyz[3 * s + 1], xyz[3 * s + 2]];
    const [i, j, k] = [Math.floor(x / cell), Math.floor(y / cell), Math.floor(z / cell)];
    for (let a = i - 1; a <= i + 1; a++) for (let b = j - 1; b <= j + 1; b++) for (let d = k - 1; d <= k + 1; d++) {
      for (const q of grid.map.get(`${a},${b},${d}`) || []) {
        if (q === s) continue;
        const dd = (xyz[3 * q] - x) ** 2 + (xyz[3 * q + 1] - y) ** 2 + (xyz[3 * q + 2] - z) ** 2;
        if (dd < best) best = dd;
      }
    }
    if (best < Infinity) { total += Math.sqrt(best); m++; }
  }
  return m ? total / m : cell;
}

/** Split polylines into stretches near the cloud (measured) and far from it
 * (inferred: bridged across a gap). A vertex is unsupported when no cloud point lies
 * within 5 × the cloud's point spacing; a segment is inferred when both ends are. */
function splitSupported(polylines, cloud, closed) {
  const gap = 5 * spacing(cloud);
  if (!gap) return { solid: segments(polylines, closed), dashed: new Float32Array(0) };
  const grid = new Grid(cloud, gap);
  const solid = [], dashed = [];
  for (const seg of [segments(polylines, closed)]) {
    for (let s = 0; s < seg.length; s += 6) {
      const a = grid.near(seg[s], seg[s + 1], seg[s + 2]);
      const b = grid.near(seg[s + 3], seg[s + 4], seg[s + 5]);
      const mid = grid.near((seg[s] + seg[s + 3]) / 2, (seg[s + 1] + seg[s + 4]) / 2, (seg[s + 2] + seg[s + 5]) / 2);
      (a || b || mid ? solid : dashed).push(...seg.subarray(s, s + 6));
    }
  }
  return { solid: new Float32Array(solid), dashed: new Float32Array(dashed), gap };
}

function extent(xyz) {
  let lo = Infinity, hi = -Infinity;
  for (let i = 0; i < xyz.length; i++) {
    if (xyz[i] < lo) lo = xyz[i];
    if (xyz[i] > hi) hi = xyz[i];
  }
  return hi > lo ? hi - lo : 1;
}

/** Per-point colours of a 3D cloud by height (z): dark blue low, orange high, as a depth
 * cue where a dense cloud would otherwise be one flat blot. */
function heightRamp(xyz) {
  let lo = Infinity, hi = -Infinity;
  for (let i = 2; i < xyz.length; i += 3) {
    if (xyz[i] < lo) lo = xyz[i];
    if (xyz[i] > hi) hi = xyz[i];
  }
  const span = hi - lo || 1;
  const stops = [[0.1, 0.2, 0.5], [0.2, 0.55, 0.85], [0.95, 0.6, 0.2]];
  const out = new Float32Array(xyz.length);
  for (let i = 0; i < xyz.length; i += 3) {
    const t = ((xyz[i + 2] - lo) / span) * 2;
    const k = Math.min(1, Math.floor(t));
    const f = t - k;
    for (let a = 0; a < 3; a++) out[i + a] = stops[k][a] * (1 - f) + stops[k + 1][a] * f;
  }
  return out;
}

/** Shuffle the points of a large layer (and their colours) in place, so that any run of
 * consecutive points is an even subsample: the viewer draws big clouds in chunks. */
function shuffle(layer) {
  const n = layer.xyz.length / 3;
  if (n <= CHUNK) return layer;
  let seed = 12345;
  const rand = () => ((seed = (seed * 1103515245 + 12345) >>> 0) / 4294967296);
  const arrays = [layer.xyz, layer.colours].filter(Boolean);
  for (let i = n - 1; i > 0; i--) {
    const j = Math.floor(rand() * (i + 1));
    for (const a of arrays) {
      for (let k = 0; k < 3; k++) {
        const t = a[3 * i + k];
        a[3 * i + k] = a[3 * j + k];
        a[3 * j + k] = t;
      }
    }
  }
  return layer;
}

/** The layers of one decoded preview value. Stretches the value itself flags as
 * inferred (`inferred`: per segment of a curve or of each skeleton branch, per point of
 * points) are dashed; a value without flags is dashed where it runs far from its input
 * cloud (splitSupported). */
export function layersOf(v, cloud, origin) {
  const colour = RESULT[v.type] || "#333";
  if (v.kind === "points") {
    const xyz = flat(v.xyz, origin);
    const big = xyz.length / 3 > 20000;
    const out = [{ kind: "points", xyz, colour, size: big ? 1.5 : 3, colours: big && v.dim === 3 ? heightRamp(xyz) : null }];
    if (v.ordered) out.push(...lines([xyz], v.closed, cloud, colour, v.inferred ? [pointsToSegments(v.inferred, v.closed)] : null));
    return out;
  }
  if (v.kind === "curve") return lines([flat(v.points, origin)], false, cloud, colour, v.inferred ? [v.inferred] : null);
  if (v.kind === "skeleton") {
    const out = lines(v.branches.map((b) => flat(b, origin)), false, cloud, colour, v.inferred || null);
    const j = flat(v.junctions, origin), e = flat(v.ends, origin);
    if (j.length) out.push({ kind: "markers", xyz: j, colour: JUNCTION, size: 11, shape: "square" });
    if (e.length) out.push({ kind: "markers", xyz: e, colour: END, size: 10, shape: "circle" });
    return out;
  }
  return [];
}

/** Per-point flags → per-segment flags: a segment is inferred when both its ends are. */
export function pointsToSegments(flags, closed) {
  const n = flags.length;
  const out = [];
  for (let i = 0; i < (closed && n > 2 ? n : n - 1); i++) out.push(!!(flags[i] && flags[(i + 1) % n]));
  return out;
}

function lines(polylines, closed, cloud, colour, flags) {
  const all = segments(polylines, closed);
  let split;
  if (flags) split = splitFlagged(polylines, closed, flags);
  else if (cloud && cloud.length) split = splitSupported(polylines, cloud, closed);
  else return [{ kind: "segments", xyz: all, colour }];
  const out = [{ kind: "segments", xyz: split.solid, colour }];
  if (split.dashed.length) {
    out.push({ kind: "segments", xyz: split.dashed, colour, dashed: true, dash: extent(all) / 120, bridged: split.dashed.length / 6, flagged: !!flags });
  }
  return out;
}

/** The segments of each polyline split by its per-segment flags (true: inferred). */
export function splitFlagged(polylines, closed, flags) {
  const solid = [], dashed = [];
  polylines.forEach((p, k) => {
    const seg = segments([p], closed);
    const f = flags[k] || [];
    for (let s = 0, i = 0; s < seg.length; s += 6, i++) (f[i] ? dashed : solid).push(...seg.subarray(s, s + 6));
  });
  return { solid: new Float32Array(solid), dashed: new Float32Array(dashed) };
}

async function get(url, signal) {
  const r = await fetch(url, { credentials: "same-origin", signal });
  const body = await r.json().catch(() => ({}));
  if (!r.ok) throw Object.assign(new Error(body.message || body.detail || `${r.status} ${r.statusText}`), { code: body.error });
  return body;
}

const controllers = new Map();

async function answer(e) {
  const { job, main, under } = e.data;
  for (const [j, c] of controllers) if (j < job) { c.abort(); controllers.delete(j); }
  const ctl = new AbortController();
  controllers.set(job, ctl);
  try {
    const [v, u] = await Promise.all([get(main, ctl.signal), under ? get(under, ctl.signal).catch(() => null) : null]);
    const value = v.value ?? v;
    const base = u ? u.value ?? u : null;
    const b = value.bounds;
    const origin = b ? [0, 1, 2].map((i) => (i < b.min.length ? (b.min[i] + b.max[i]) / 2 : 0)) : [0, 0, 0];
    const dim = value.dim || 3;
    const cloud = base && base.kind === "points" && (base.dim || 3) === dim ? flat(base.xyz, origin) : null;
    const layers = [];
    if (cloud) layers.push({ kind: "points", xyz: cloud, colour: "#a9a9a9", size: cloud.length / 3 > 50000 ? 1.5 : 2.5, grey: true });
    layers.push(...layersOf(value, cloud, origin));
    const info = { type: value.type, kind: value.kind, count: value.count, shown: value.shown, dim, length: value.length, degree: value.degree, closed: value.closed, summary: value.summary, items: v.items, item: v.item, list: v.list, revision: v.revision, origin };
    info.under = cloud ? { count: base.count, shown: base.shown } : null;
    info.bridged = layers.filter((l) => l.bridged).reduce((a, l) => a + l.bridged, 0);
    info.flagged = layers.some((l) => l.flagged);
    for (const l of layers) if (l.kind === "points") shuffle(l);
    const transfer = layers.flatMap((l) => (l.colours ? [l.xyz.buffer, l.colours.buffer] : [l.xyz.buffer]));
    self.postMessage({ job, dim, layers, info, table: tableOf(value) }, transfer);
  } catch (err) {
    // not_solved: the node finished in a run still going (its value comes with the
    // run's end, and so does a new state that asks again)
    if (err.code === "not_solved") self.postMessage({ job, pending: true });
    else if (err.name !== "AbortError") self.postMessage({ job, error: String(err.message || err) });
  } finally {
    controllers.delete(job);
  }
}

// a worker answers messages; imported elsewhere (the unit tests) this file only exports
if (typeof WorkerGlobalScope !== "undefined") self.onmessage = answer;

/** A report's data as [dotted.key, value] rows: nested objects opened (three levels
 * deep), numbers in lists shortened to six significant digits. */
export function flatRows(data, prefix = "", depth = 0) {
  const rows = [];
  for (const [k, x] of Object.entries(data)) {
    const key = prefix ? `${prefix}.${k}` : k;
    if (x && typeof x === "object" && !Array.isArray(x) && depth < 2) rows.push(...flatRows(x, key, depth + 1));
    else rows.push([key, x && typeof x === "object" ? JSON.stringify(x, (_, y) => (typeof y === "number" ? +y.toPrecision(6) : y)) : x]);
  }
  return rows;
}

/** Metrics, Reports and Tables as {columns, rows} (plus a report's text); numbers,
 * text and file lists as one-column tables. */
export function tableOf(v) {
  if (v.kind === "metrics") {
    const rows = Object.entries(v.values || {}).map(([k, x]) => [k, x]);
    for (const [k, x] of Object.entries(v.tags || {})) rows.push([k, x]);
    return { title: v.label, columns: ["name", "value"], rows };
  }
  if (v.kind === "table") {
    // a few rows of many columns read better down the narrow panel: column | value(s)
    if (v.rows.length && v.rows.length <= 4 && v.columns.length > 3) {
      const heads = v.rows.length === 1 ? ["value"] : v.rows.map((_, i) => `row ${i + 1}`);
      return { columns: ["column", ...heads], rows: v.columns.map((c, j) => [c, ...v.rows.map((r) => r[j])]) };
    }
    return { columns: v.columns, rows: v.rows };
  }
  if (v.kind === "report") return { text: v.text, columns: ["field", "value"], rows: flatRows(v.data || {}) };
  if (v.kind === "files") return { columns: ["file"], rows: v.paths.map((p) => [p]) };
  if (["points", "curve", "skeleton"].includes(v.kind)) return null;
  return { columns: [v.type || "value"], rows: [[v.value !== undefined ? (typeof v.value === "object" ? JSON.stringify(v.value) : v.value) : v.summary ?? ""]] };
}
