// Paths as the server names them: relative to --root, "/"-separated. A file param in a
// graph is relative to the graph file's folder (as on the command line), so the file
// picker (which lists --root) converts between the two.

/** The folder of a root-relative file path ("" for a file at the root or none). */
export function folderOf(path) {
  return path && path.includes("/") ? path.slice(0, path.lastIndexOf("/")) : "";
}

/** `rel` (relative to the root-relative folder `base`) as a root-relative path, or
 * null when it is absolute or climbs above the root. */
export function resolve(base, rel) {
  if (!rel || rel.startsWith("/") || /^[A-Za-z]:[\\/]/.test(rel) || rel.startsWith("~")) return null;
  const out = base ? base.split("/") : [];
  for (const part of rel.replace(/\\/g, "/").split("/")) {
    if (part === "" || part === ".") continue;
    if (part === "..") {
      if (!out.length) return null;
      out.pop();
    } else out.push(part);
  }
  return out.join("/");
}

/** The root-relative `path` as seen from the root-relative folder `base`
 * (relative("graphs/hbim", "data/a.ply") == "../../data/a.ply"). */
export function relative(base, path) {
  const from = base ? base.split("/") : [];
  const to = path.split("/");
  let i = 0;
  while (i < from.length && i < to.length - 1 && from[i] === to[i]) i++;
  return [...from.slice(i).map(() => ".."), ...to.slice(i)].join("/");
}

/** `text` with every absolute file path in it cut to its file name (a badge has room
 * for "bad.csv: cannot parse…", not for the folders above it). */
export function baseNames(text) {
  return text.replace(/(?<=^|[\s("'])(?:\/|[A-Za-z]:[\\/])(?:[^\s:/\\]+[/\\])+([^\s:/\\]+)/g, "$1");
}
