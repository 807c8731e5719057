// One node on the canvas: a box with its id and type, named inputs on the left and
// outputs on the right (coloured by port type; the type is in the tooltip and the
// legend), its run state and seconds, and its problems or error. Its size follows the
// rules of the server's layout (curveflow.graph.layout: a 40 px header, 20 px per port
// row), so the canvas and `curveflow graph --format png` draw the same picture; an
// error never changes that size: it is a one-line badge hung in the gap below the box
// (the layout leaves 28 px between boxes), its full text in the tooltip and in the
// parameter panel.
import { Handle, Position } from "@xyflow/react";
import { memo } from "react";
import { statusColour, typeColour } from "./colours.js";
import { baseNames } from "./paths.js";

function Port({ side, name, types, many, optional }) {
  const colour = typeColour(types[0]);
  const label = types.join(" | ");
  const tip = `${name}: ${label}${many ? " (takes a list: several wires)" : ""}${optional ? " (optional)" : ""}`;
  return (
    <div className={`port port-${side}${optional ? " optional" : ""}`} title={tip} data-port={name} data-types={label}>
      <Handle
        type={side === "in" ? "target" : "source"}
        position={side === "in" ? Position.Left : Position.Right}
        id={name}
        className={many ? "handle handle-many" : "handle"}
        style={{ background: colour, borderColor: colour }}
      />
      <span className="port-name">{name}</span>
    </div>
  );
}

export function formatSeconds(s) {
  if (s < 0.001) return "<1 ms";
  if (s < 1) return `${Math.round(s * 1000)} ms`;
  return `${s.toFixed(s < 10 ? 2 : 1)} s`;
}

/** The badge's words: the first line of the error, without the node's own
 * "nodes.<id>." in front of a problem and with file names for absolute paths (the
 * tooltip has all of it). */
export function badgeText(id, text) {
  const own = `nodes.${id}.`;
  return baseNames(text.split("\n")[0].split("; ").map((p) => (p.startsWith(own) ? p.slice(own.length) : p)).join("; "));
}

function NodeBox({ id, data, selected }) {
  const { spec, state, problems } = data;
  const status = state?.status || "";
  const inputs = spec ? Object.entries(spec.inputs) : [];
  const outputs = spec ? Object.entries(spec.outputs) : [];
  const rows = Math.max(inputs.length, outputs.length);
  const message = state?.error || (problems.length ? problems.map((p) => p.message).join("; ") : "");
  const running = status === "running" && state?.progress != null ? ` ${Math.round(state.progress * 100)}%` : "";
  // seconds arrive with the end of a run; a node finished mid-run has none yet
  const timed = (status === "executed" || status === "cached" || status === "failed") && state?.seconds > 0;
  const cls = ["node", selected ? "selected" : "", problems.length || status === "failed" || status === "invalid" ? "has-error" : ""];
  return (
    <div className={cls.join(" ")} data-node={id} data-status={status}>
      <div className="node-head" style={{ background: statusColour(status) }}>
        <div className="node-line">
          <span className="node-id">{id}</span>
          {timed ? (
            // a cached node reports what computing it cost: the time the cache saved
            <span className="seconds" title={status === "cached" ? `read from the cache in ${formatSeconds(state.seconds)}; computing it took ${formatSeconds(state.computed_seconds ?? state.seconds)}` : "seconds to compute"}>
              {status === "cached" ? `${formatSeconds(state.computed_seconds ?? state.seconds)} saved` : formatSeconds(state.seconds)}
            </span>
          ) : null}
        </div>
        <div className="node-line">
          <span className="node-type">{data.type}</span>
          <span className="state">{status ? `${status}${running}` : "not run"}{state?.tasks > 1 ? ` ×${state.tasks}` : ""}</span>
        </div>
      </div>
      <div className="node-ports">
        {Array.from({ length: rows }, (_, i) => (
          <div className="port-row" key={i}>
            {inputs[i] ? <Port side="in" name={inputs[i][0]} types={inputs[i][1].types} many={inputs[i][1].many} optional={inputs[i][1].optional} /> : <span />}
            {outputs[i] ? <Port side="out" name={outputs[i][0]} types={[outputs[i][1].type]} many={outputs[i][1].many} /> : <span />}
          </div>
        ))}
      </div>
      {message ? <div className="node-error" role="alert" title={message}>⚠ {badgeText(id, message)}</div> : null}
    </div>
  );
}

export default memo(NodeBox);
