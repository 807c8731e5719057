// One node on the canvas: a box with its id and type, named typed inputs on the left,
// outputs on the right, its run state and seconds, and its problems or error.
import { Handle, Position } from "@xyflow/react";
import { memo } from "react";
import { STATE_COLOURS, typeColour } from "./colours.js";

function Port({ side, name, types, many, optional }) {
  const colour = typeColour(types[0]);
  const label = types.join(" | ");
  return (
    <div className={`port port-${side}`} title={`${name}: ${label}${many ? " (list)" : ""}${optional ? " (optional)" : ""}`}>
      <Handle
        type={side === "in" ? "target" : "source"}
        position={side === "in" ? Position.Left : Position.Right}
        id={name}
        className={many ? "handle handle-many" : "handle"}
        style={{ background: colour, borderColor: colour }}
      />
      <span className="port-name">{name}</span>
      <span className="port-type" style={{ color: colour }}>{label}{many ? "[]" : ""}</span>
    </div>
  );
}

function NodeBox({ id, data, selected }) {
  const { spec, state, problems } = data;
  const status = state?.status || "";
  const badge = STATE_COLOURS[status];
  const inputs = spec ? Object.entries(spec.inputs) : [];
  const outputs = spec ? Object.entries(spec.outputs) : [];
  const rows = Math.max(inputs.length, outputs.length);
  const message = state?.error || (problems.length ? problems[0].message : "");
  const cls = ["node", selected ? "selected" : "", problems.length || status === "failed" ? "has-error" : ""];
  return (
    <div className={cls.join(" ")} data-node={id} data-status={status}>
      <div className="node-head" style={{ borderTopColor: badge || "#888" }}>
        <span className="node-id">{id}</span>
        <span className="node-type">{data.type}</span>
      </div>
      <div className="node-ports">
        {Array.from({ length: rows }, (_, i) => (
          <div className="port-row" key={i}>
            {inputs[i] ? <Port side="in" name={inputs[i][0]} types={inputs[i][1].types} many={inputs[i][1].many} optional={inputs[i][1].optional} /> : <span />}
            {outputs[i] ? <Port side="out" name={outputs[i][0]} types={[outputs[i][1].type]} many={outputs[i][1].many} /> : <span />}
          </div>
        ))}
      </div>
      <div className="node-foot">
        {status ? <span className="state" style={{ background: badge }}>{status}{state?.progress != null && status === "running" ? ` ${Math.round(state.progress * 100)}%` : ""}</span> : <span className="state state-none">not run</span>}
        {state?.seconds != null ? <span className="seconds">{formatSeconds(state.seconds)}</span> : null}
        {state?.items != null ? <span className="items">×{state.items}</span> : null}
      </div>
      {message ? <div className="node-error" title={message}>{message}</div> : null}
    </div>
  );
}

export function formatSeconds(s) {
  if (s < 0.001) return "<1 ms";
  if (s < 1) return `${Math.round(s * 1000)} ms`;
  return `${s.toFixed(s < 10 ? 2 : 1)} s`;
}

export default memo(NodeBox);
