// The HTTP API of `curveflow serve` (docs/serve-api.md), as the page uses it. The
// access token arrives in the page's URL once; the server moves it into a cookie, so
// every request below is authenticated by that cookie (same origin only).

export class ApiError extends Error {
  constructor(status, body) {
    super(body?.message || `HTTP ${status}`);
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
  style: () => call("GET", "api/style"),
  session: () => call("GET", "api/session"),
  graph: () => call("GET", "api/graph"),
  /** Send the edited document; drafts with problems are accepted (and listed). */
  putGraph: (doc) => call("PUT", "api/graph?draft=1", doc),
  state: () => call("GET", "api/state"),
  connect: (from, to, mode, graph) => call("POST", "api/connect", { from, to, mode, graph }),
  run: () => call("POST", "api/run"),
  layout: (doc) => call("POST", "api/layout", doc),
  files: (dir, ext) => call("GET", `api/files?dir=${encodeURIComponent(dir || "")}${ext ? `&ext=${encodeURIComponent(ext)}` : ""}`),
  open: (path) => call("POST", "api/open", { path }),
  save: (path, overwrite = false) => call("POST", "api/save", path ? { path, overwrite } : {}),
  valueUrl: (node, port, item, maxPoints) => {
    const q = new URLSearchParams({ encoding: "base64" });
    if (item != null) q.set("item", item);
    if (maxPoints) q.set("max_points", maxPoints);
    return new URL(`api/value/${encodeURIComponent(node)}/${encodeURIComponent(port)}?${q}`, document.baseURI).href;
  },
  events: () => new EventSource("api/events", { withCredentials: true }),
};

/** The engine's problems as [{where, message}] from an answer or an error. */
export function problemsOf(x) {
  const list = x?.problems ?? x?.body?.problems;
  return Array.isArray(list) ? list : x instanceof Error ? [{ where: "", message: x.message }] : [];
}
