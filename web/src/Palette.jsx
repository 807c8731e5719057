// The palette: every registered node type (plugins included, as /api/nodes lists them),
// searchable by name and doc; drag one onto the canvas or double-click it to add it.
import { memo, useMemo, useState } from "react";
import { typeColour } from "./colours.js";
import { reflow } from "./ParamPanel.jsx";

export const DRAG_TYPE = "application/x-curveflow-node";

function matches(spec, words) {
  const hay = `${spec.type} ${spec.doc}`.toLowerCase();
  return words.every((w) => hay.includes(w));
}

function Palette({ catalogue, onAdd }) {
  const [query, setQuery] = useState("");
  const [open, setOpen] = useState(null);
  const groups = useMemo(() => {
    const words = query.toLowerCase().split(/\s+/).filter(Boolean);
    const out = new Map();
    for (const spec of catalogue) {
      if (!matches(spec, words)) continue;
      const group = spec.type.includes(".") ? spec.type.split(".")[0] : "other";
      if (!out.has(group)) out.set(group, []);
      out.get(group).push(spec);
    }
    return [...out.entries()].sort(([a], [b]) => a.localeCompare(b));
  }, [catalogue, query]);
  return (
    <aside className="palette" aria-label="node palette">
      <input
        className="palette-search"
        type="search"
        placeholder={`Search ${catalogue.length} node types…`}
        value={query}
        onChange={(e) => setQuery(e.target.value)}
      />
      <div className="palette-list">
        {groups.map(([group, specs]) => (
          <section key={group}>
            <h3>{group}</h3>
            {specs.map((spec) => (
              <div
                key={spec.type}
                className={`palette-item${open === spec.type ? " open" : ""}`}
                data-type={spec.type}
                draggable
                onDragStart={(e) => {
                  e.dataTransfer.setData(DRAG_TYPE, spec.type);
                  e.dataTransfer.effectAllowed = "copy";
                }}
                onDoubleClick={() => onAdd(spec.type)}
                onClick={() => setOpen(open === spec.type ? null : spec.type)}
                title="Drag onto the canvas or double-click to add"
              >
                <div className="palette-name">
                  {spec.type}
                  <span className="palette-ports">
                    {Object.values(spec.outputs).map((o, i) => (
                      <i key={i} style={{ background: typeColour(o.type) }} />
                    ))}
                  </span>
                </div>
                <div className="palette-doc">{open === spec.type ? reflow(spec.doc) : reflow(spec.doc.split("\n\n")[0])}</div>
              </div>
            ))}
          </section>
        ))}
        {groups.length === 0 ? <p className="muted">No node type matches “{query}”.</p> : null}
      </div>
    </aside>
  );
}

export default memo(Palette);
