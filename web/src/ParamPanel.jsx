// The parameter panel of one node, generated from its pydantic JSON schema:
// numbers as a slider plus a typed box (Grasshopper's number slider), enums as
// drop-downs, booleans as toggles, paths as a text box with a file picker inside
// --root, anything else (lists, dicts, tuples) as a JSON field. Each field shows the
// engine's validation message for it, the same text as `curveflow validate`.
import { useEffect, useState } from "react";

/** The field's schema with `anyOf [X, null]` unwrapped and $refs resolved. */
export function fieldSchema(schema, root) {
  let s = schema;
  let nullable = false;
  const resolve = (x) => (x && x.$ref ? root.$defs?.[x.$ref.split("/").pop()] || x : x);
  s = resolve(s);
  if (s.anyOf) {
    const rest = s.anyOf.map(resolve).filter((x) => x.type !== "null");
    nullable = rest.length < s.anyOf.length;
    if (rest.length === 1) s = { ...s, ...rest[0], anyOf: undefined };
  }
  return { s, nullable };
}

export function widgetFor(s) {
  if (s.enum) return "enum";
  if (s.const !== undefined) return "json";
  if (s.type === "number" || s.type === "integer") return "number";
  if (s.type === "boolean") return "bool";
  if (s.type === "string") return "text";
  return "json";
}

function niceStep(span, integer) {
  if (integer) return 1;
  const raw = span / 500;
  const p = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((m) => m * p).find((v) => v >= raw);
}

/** Slider window: the schema's bounds when both exist and are not absurdly wide for
 * the value, else a window around the value clipped to whichever bound exists. */
export function sliderRange(s, value) {
  const integer = s.type === "integer";
  const lo = s.minimum ?? s.exclusiveMinimum;
  const hi = s.maximum ?? s.exclusiveMaximum;
  const ref = Math.abs(Number(value ?? s.default ?? 0)) || (integer ? 10 : 1);
  let a = lo ?? -3 * ref;
  let b = hi ?? Math.max(3 * ref, (lo ?? 0) + ref);
  if (lo != null && hi != null && hi - lo > 1000 * ref) b = Math.min(hi, Math.max(3 * ref, lo + ref));
  if (lo == null && hi != null) a = Math.min(hi - ref, -3 * ref);
  const step = niceStep(b - a, integer);
  if (s.exclusiveMinimum != null && a <= s.exclusiveMinimum) a = s.exclusiveMinimum + step;
  if (s.exclusiveMaximum != null && b >= s.exclusiveMaximum) b = s.exclusiveMaximum - step;
  return { min: a, max: b, step };
}

function NumberField({ name, s, value, onChange }) {
  const [text, setText] = useState(value == null ? "" : String(value));
  const [range, setRange] = useState(() => sliderRange(s, value));
  const [bad, setBad] = useState("");
  useEffect(() => setText(value == null ? "" : String(value)), [value]);
  const commitText = () => {
    if (text.trim() === "") return;
    const v = Number(text);
    if (!Number.isFinite(v) || (s.type === "integer" && !Number.isInteger(v))) {
      setBad(`not ${s.type === "integer" ? "an integer" : "a number"}: ${text}`);
      return;
    }
    setBad("");
    if (v !== value) onChange(v);
    if (v < range.min || v > range.max) setRange(sliderRange(s, v));
  };
  const disabled = value == null;
  return (
    <div className="number-field">
      <input
        type="range"
        aria-label={`${name} slider`}
        data-field={name}
        min={range.min}
        max={range.max}
        step={range.step}
        value={disabled ? range.min : Math.min(Math.max(value, range.min), range.max)}
        disabled={disabled}
        onChange={(e) => onChange(Number(e.target.value), { merge: true })}
        onPointerUp={(e) => {
          const v = Number(e.target.value);
          if (v >= range.max - range.step || v <= range.min + range.step) setRange(sliderRange(s, v));
        }}
      />
      <input
        type="text"
        inputMode="decimal"
        className="number-box"
        aria-label={`${name} value`}
        value={text}
        disabled={disabled}
        onChange={(e) => setText(e.target.value)}
        onBlur={commitText}
        onKeyDown={(e) => e.key === "Enter" && commitText()}
      />
      {bad ? <div className="field-error">{bad}</div> : null}
    </div>
  );
}

function JsonField({ name, value, onChange }) {
  const shown = value === undefined ? "" : JSON.stringify(value);
  const [text, setText] = useState(shown);
  const [bad, setBad] = useState("");
  useEffect(() => setText(shown), [shown]);
  const commit = () => {
    if (text === shown) return;
    try {
      onChange(text.trim() === "" ? undefined : JSON.parse(text));
      setBad("");
    } catch (err) {
      setBad(`not valid JSON: ${err.message}`);
    }
  };
  return (
    <>
      <textarea
        className="json-field"
        aria-label={`${name} JSON`}
        rows={Math.min(6, Math.max(1, Math.ceil(text.length / 34)))}
        value={text}
        spellCheck={false}
        onChange={(e) => setText(e.target.value)}
        onBlur={commit}
        onKeyDown={(e) => e.key === "Enter" && !e.shiftKey && (e.preventDefault(), commit())}
      />
      {bad ? <div className="field-error">{bad}</div> : null}
    </>
  );
}

function TextField({ name, value, onChange, path, onBrowse }) {
  const [text, setText] = useState(value ?? "");
  useEffect(() => setText(value ?? ""), [value]);
  const commit = () => text !== (value ?? "") && onChange(text);
  return (
    <div className="text-field">
      <input type="text" aria-label={`${name} text`} value={text} onChange={(e) => setText(e.target.value)} onBlur={commit} onKeyDown={(e) => e.key === "Enter" && commit()} />
      {path ? <button type="button" onClick={() => onBrowse(path, value, (p) => onChange(p))} title={`Choose a file inside the served folder (${path === "write" ? "to write" : "to read"})`}>Browse…</button> : null}
    </div>
  );
}

/** What unticking "auto" puts in a nullable field without a default: a value of the
 * field's own type (false for a flag, the lower bound for a number). */
export function firstValue(s) {
  if (s.type === "boolean") return false;
  if (s.type === "string") return "";
  if (s.type === "array") return [];
  if (s.type === "object") return {};
  const lo = s.minimum ?? (s.exclusiveMinimum != null ? s.exclusiveMinimum + 1 : 1);
  return s.type === "integer" ? Math.ceil(lo) : lo;
}

function Field({ name, schema, root, value, set, problems, path, onBrowse }) {
  const { s, nullable } = fieldSchema(schema, root);
  const kind = path ? "text" : widgetFor(s);
  const current = value === undefined ? s.default ?? schema.default : value;
  const isAuto = nullable && current == null;
  const mine = problems.filter((p) => p.where === name || p.where.startsWith(`${name}.`));
  let widget;
  if (kind === "number") {
    widget = <NumberField name={name} s={s} value={current} onChange={set} />;
  } else if (kind === "enum") {
    widget = (
      <select aria-label={name} value={current == null ? "" : JSON.stringify(current)} onChange={(e) => set(e.target.value === "" ? null : JSON.parse(e.target.value))}>
        {nullable ? <option value="">auto</option> : null}
        {s.enum.map((v) => <option key={JSON.stringify(v)} value={JSON.stringify(v)}>{String(v)}</option>)}
      </select>
    );
  } else if (kind === "bool") {
    widget = (
      <label className="toggle">
        <input type="checkbox" aria-label={name} checked={!!current} onChange={(e) => set(e.target.checked)} />
        <span>{current ? "on" : "off"}</span>
      </label>
    );
  } else if (kind === "text") {
    widget = <TextField name={name} value={current} onChange={set} path={path} onBrowse={onBrowse} />;
  } else {
    widget = <JsonField name={name} value={current} onChange={set} />;
  }
  const autoDefault = s.default ?? firstValue(s);
  return (
    <div className={`field${mine.length ? " invalid" : ""}${value !== undefined ? " set" : ""}`} data-param={name}>
      <div className="field-head">
        <label title={s.description || schema.description}>{schema.title || s.title || name}</label>
        {nullable && kind !== "enum" ? (
          <label className="auto">
            <input type="checkbox" checked={isAuto} onChange={(e) => set(e.target.checked ? null : autoDefault)} /> auto
          </label>
        ) : null}
        {value !== undefined ? <button type="button" className="reset" title="Back to the default" onClick={() => set(undefined)}>↺</button> : null}
      </div>
      {widget}
      <div className="field-doc">{schema.description || s.description}</div>
      {mine.map((p, i) => <div key={i} className="field-error" role="alert">{p.message}</div>)}
    </div>
  );
}

/** A docstring as running text: paragraphs kept, line breaks inside them and RST
 * markup (``code``, :func:`name`) dropped. */
export function reflow(doc) {
  return (doc || "")
    .replace(/:\w+:`~?([^`]+)`/g, "$1")
    .replace(/``([^`]+)``/g, "$1")
    .replace(/([^\n])\n(?![\n\-*•]|\s*\d+[.)])/g, "$1 ");
}

export default function ParamPanel({ id, decl, spec, state, problems, onParam, onBrowse }) {
  if (!decl) return <div className="panel-empty muted">Select a node to edit its parameters.</div>;
  if (!spec) return <div className="panel-empty field-error">Unknown node type {decl.type}</div>;
  const root = spec.params;
  const prefix = `nodes.${id}.params.`;
  const fieldProblems = problems.filter((p) => p.where.startsWith(prefix)).map((p) => ({ ...p, where: p.where.slice(prefix.length) }));
  const other = problems.filter((p) => !p.where.startsWith(prefix));
  const roles = spec.paths || {};
  const pathRole = (name) => ((roles.read || []).includes(name) ? "read" : (roles.write || []).includes(name) ? "write" : null);
  return (
    <div className="params" data-node={id}>
      <h2>{id} <small>{spec.type} v{spec.version}</small></h2>
      <p className="node-doc">{reflow(spec.doc)}</p>
      {state?.error ? <pre className="node-failure" role="alert">{state.error}</pre> : null}
      {other.map((p, i) => <div key={i} className="field-error" role="alert">{p.where}: {p.message}</div>)}
      {Object.entries(root.properties || {}).map(([name, schema]) => (
        <Field
          key={`${id}.${name}`}
          name={name}
          schema={schema}
          root={root}
          value={(decl.params || {})[name]}
          set={(v, opts) => onParam(id, name, v, opts)}
          problems={fieldProblems}
          path={pathRole(name)}
          onBrowse={onBrowse}
        />
      ))}
    </div>
  );
}
