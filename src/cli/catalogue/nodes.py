"""``curveflow nodes [TYPE]``: list the registered node types, or describe one."""

from __future__ import annotations

import argparse
import json
from typing import Any

from curveflow.graph.errors import UserError
from curveflow.graph.ports import type_name
from curveflow.graph.registry import REGISTRY
from curveflow.graph.spec import NodeSpec, plain_text

NAME = "nodes"
HELP = "list node types, or describe one (curveflow nodes TYPE)"


def add_arguments(n: argparse.ArgumentParser) -> None:
    n.add_argument("type", nargs="?", help="describe this node type in full")
    n.add_argument("--json", action="store_true", help="full descriptions as JSON")


def _param_line(name: str, field: dict[str, Any], required: bool) -> str:
    kind = field.get("type") or " | ".join(
        str(a.get("type", a.get("const", "?"))) for a in field.get("anyOf", []))
    if "enum" in field:
        kind = " | ".join(json.dumps(v) for v in field["enum"])
    bounds = [f"{sym} {field[k]}" for k, sym in (("minimum", "≥"), ("exclusiveMinimum", ">"),
                                                 ("maximum", "≤"), ("exclusiveMaximum", "<"))
              if k in field]
    default = "required" if required else f"default {json.dumps(field.get('default'))}"
    text = f"  {name}: {kind}{' ' + ', '.join(bounds) if bounds else ''} ({default})"
    return text + (f" — {field['description']}" if field.get("description") else "")


def describe(spec: NodeSpec) -> str:
    """A node type in full, as plain text."""
    lines = [f"{spec.type_name} (version {spec.version})", "", plain_text(spec.doc), ""]
    lines.append("inputs:" if spec.inputs else "inputs: none")
    for name, p in spec.inputs.items():
        kinds = " or ".join(type_name(c) for c in p.classes)
        flags = ", ".join(f for f, on in (("optional", p.optional), ("a whole list", p.many))
                          if on)
        lines.append(f"  {name}: {kinds}{f' ({flags})' if flags else ''}"
                     f"{' — ' + p.doc if p.doc else ''}")
    lines.append("outputs:")
    for name, o in spec.outputs.items():
        lines.append(f"  {name}: {type_name(o.type)}{' (a list)' if o.many else ''}"
                     f"{' — ' + o.doc if o.doc else ''}")
    schema = spec.params.model_json_schema()
    props = schema.get("properties", {})
    lines.append("params:" if props else "params: none")
    required = set(schema.get("required", []))
    lines += [_param_line(n, f, n in required) for n, f in props.items()]
    if spec.requires:
        lines.append("needs: " + ", ".join(f"{m} (pip install \"curveflow[{e}]\")"
                                           for m, e in spec.requires.items()))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.type:
        spec = REGISTRY.get(args.type)
        if spec is None:
            hint = REGISTRY.suggest(args.type)
            raise UserError(f"unknown node type {args.type!r}"
                            + (f" (did you mean {', '.join(hint)}?)" if hint else ""))
        print(json.dumps(spec.describe(), indent=2, default=str) if args.json
              else describe(spec))
        return 0
    specs = list(REGISTRY)
    if args.json:
        print(json.dumps([s.describe() for s in specs], indent=2, default=str))
        return 0
    for s in specs:
        ins = ", ".join(s.inputs) or "-"
        outs = ", ".join(s.outputs)
        print(f"{s.type_name:<22} v{s.version:<3} ({ins}) -> ({outs})  {s.summary}")
    return 0
