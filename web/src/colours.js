// Port and status colours come from the server (/api/style, the same table that
// `curveflow graph --format png` draws with); until it answers, a neutral grey.
let style = { ports: {}, status: {} };

export function setStyle(s) {
  style = { ports: s.ports || {}, status: s.status || {} };
}

export function typeColour(name) {
  return style.ports[name] || "#888";
}

export function statusColour(status) {
  return style.status[status || ""] || style.status[""] || "#f1f3f5";
}

/** The preview's marks of a skeleton: junction squares and end dots. */
export const JUNCTION = "#d62828";
export const END = "#2a9d8f";
