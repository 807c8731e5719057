// The HTTP API of `curveflow serve` (docs/serve-api.md), as the page uses it. The
// access token arrives in the page's URL once; the server moves it into a cookie, so
// every request below is authenticated by that cookie (same origin only).

export class ApiError extends Error {
  constructor(status, body) {
    super(body?.message || body?.detail || `HTTP ${status}`);
    this.status = status;
    this.body = body;
  }
}

async function call(method, path, body) {
  const init = { method, credentials: "same-origin", headers: {} };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const r = await fetch(path, init);
  const text = await r.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    data = { message: text };
  }
  if (!r.ok) throw new ApiError(r.status, data);
  return data;
}

export const api = {
  nodes: () => call("GET", "api/nodes"),
  graph: () => call("GET", "api/graph"),
  putGraph: (doc) => call("PUT", "api/graph", doc),
  validate: (doc) => call("POST", "api/validate", doc),
  run: () => call("POST", "api/run"),
  layout: (doc) => call("POST", "api/layout", doc),
  files: (dir) => call("GET", `api/files?dir=${encodeURIComponent(dir || "")}`),
  open: (path) => call("POST", "api/open", { path }),
  save: (path) => call("POST", "api/save", path ? { path } : {}),
  valueUrl: (node, port, item, maxPoints) => {
    const q = new URLSearchParams();
    if (item != null) q.set("item", item);
    if (maxPoints) q.set("max_points", maxPoints);
    q.set("encoding", "base64");
    return new URL(`api/value/${encodeURIComponent(node)}/${encodeURIComponent(port)}?${q}`, document.baseURI).href;
  },
  events: () => new EventSource("api/events", { withCredentials: true }),
};

/** The engine's problems from a 422 answer, as [{where, message}]. */
export function problemsOf(err) {
  const b = err?.body || {};
  const list = b.problems || b.errors || b.detail;
  if (Array.isArray(list)) return list.map((p) => (typeof p === "string" ? splitProblem(p) : { where: p.where ?? p.path ?? "", message: p.message ?? p.msg ?? String(p) }));
  return [{ where: "", message: err.message }];
}

function splitProblem(text) {
  const i = text.indexOf(": ");
  return i > 0 ? { where: text.slice(0, i), message: text.slice(i + 2) } : { where: "", message: text };
}
