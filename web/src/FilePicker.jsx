// A file dialog over the folder the server may touch (--root): browse folders, pick a
// file to open, or type a name to save to. Paths are relative to --root.
import { useEffect, useState } from "react";
import { api } from "./api.js";
import { folderOf } from "./paths.js";

export default function FilePicker({ mode, start = "", filter, done, onClose }) {
  const [dir, setDir] = useState(folderOf(start));
  const [name, setName] = useState(start.split("/").pop());
  const [listing, setListing] = useState(null);
  const [error, setError] = useState("");
  useEffect(() => {
    api.files(dir, filter).then((l) => { setListing(l); setError(""); }, (err) => {
      // a folder not made yet (a writer's out/): start in the nearest one that exists
      if (err.status === 404 && dir) setDir(folderOf(dir));
      else setError(err.message);
    });
  }, [dir, filter]);
  const entries = (listing?.entries || []).map((e) => ({ ...e, dir: e.kind === "folder" }));
  const choose = (path) => {
    onClose();
    done(path);
  };
  const join = (n) => (dir ? `${dir}/${n}` : n);
  return (
    <div className="modal" role="dialog" aria-label={mode === "save" ? "save as" : "open"} onClick={onClose}>
      <div className="modal-box" onClick={(e) => e.stopPropagation()}>
        <h3>{mode === "save" ? "Save as" : "Open"} <small className="muted">inside {listing?.root || "the served folder"}</small></h3>
        <div className="crumbs">
          <button type="button" onClick={() => setDir("")}>root</button>
          {dir.split("/").filter(Boolean).map((part, i, all) => (
            <button type="button" key={i} onClick={() => setDir(all.slice(0, i + 1).join("/"))}>/ {part}</button>
          ))}
        </div>
        {error ? <div className="field-error">{error}</div> : null}
        <ul className="files">
          {dir ? <li><button type="button" onClick={() => setDir(dir.split("/").slice(0, -1).join("/"))}>⬑ ..</button></li> : null}
          {entries.map((e) => (
            <li key={e.name}>
              <button type="button" className={e.dir ? "dir" : "file"} onClick={() => (e.dir ? setDir(e.path) : mode === "save" ? setName(e.name) : choose(e.path))}>
                {e.dir ? "📁 " : ""}{e.name}
              </button>
            </li>
          ))}
        </ul>
        <div className="modal-actions">
          {mode === "save" ? <input type="text" aria-label="file name" value={name} onChange={(e) => setName(e.target.value)} onKeyDown={(e) => e.key === "Enter" && name && choose(join(name))} /> : null}
          {mode === "save" ? <button type="button" disabled={!name} onClick={() => choose(join(name))}>Save</button> : null}
          <button type="button" onClick={onClose}>Cancel</button>
        </div>
      </div>
    </div>
  );
}
