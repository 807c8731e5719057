// Wire and port colours by port type, so a Points wire always looks like a Points wire.
const FIXED = {
  Points: "#3a86ff",
  Curve: "#e63980",
  Skeleton: "#9b5de5",
  Metrics: "#f4a300",
  Report: "#2a9d8f",
  Table: "#118ab2",
  Number: "#7d8597",
  Integer: "#5c677d",
  Text: "#b08900",
  Flag: "#6a994e",
  Files: "#8d6e63",
};

export function typeColour(name) {
  if (FIXED[name]) return FIXED[name];
  let h = 0;
  for (const ch of name) h = (h * 31 + ch.charCodeAt(0)) % 360;
  return `hsl(${h}, 55%, 48%)`;
}

// Node states as the run report and the event stream name them.
export const STATE_COLOURS = {
  cached: "#8ecae6",
  executed: "#f4a261",
  failed: "#e63946",
  stale: "#d9d9d9",
  running: "#ffd166",
  skipped: "#cccccc",
};
