"""``curveflow schema``: the JSON Schema of graph files."""

from __future__ import annotations

import argparse
import json
from typing import Any

from curveflow.graph.registry import REGISTRY

NAME = "schema"
HELP = "print the JSON Schema of graph files"


def add_arguments(p: argparse.ArgumentParser) -> None:
    return None


def graph_schema() -> dict[str, Any]:
    """JSON Schema of graph files: one alternative per registered node type."""
    defs: dict[str, Any] = {}
    alternatives = []
    for s in REGISTRY:
        schema = s.params.model_json_schema(ref_template="#/$defs/{model}")
        defs.update(schema.pop("$defs", {}))
        name = s.type_name.replace(".", "_") + "_params"
        defs[name] = schema
        ref = {"type": "string", "pattern": r"^[A-Za-z_][A-Za-z0-9_\-]*\.[A-Za-z_]\w*$"}
        alternatives.append({
            "type": "object", "additionalProperties": False, "required": ["type"],
            "properties": {
                "type": {"const": s.type_name}, "params": {"$ref": f"#/$defs/{name}"},
                "inputs": {"type": "object", "additionalProperties": False,
                           "properties": {p: {"anyOf": [ref, {"type": "array", "items": ref}]}
                                          for p in s.inputs}},
                "comment": {"type": "string"}, "ui": {}}})
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "curveflow graph", "type": "object", "additionalProperties": False,
            "required": ["curveflow", "nodes"],
            "properties": {"curveflow": {"const": 1}, "name": {"type": "string"},
                           "description": {"type": "string"},
                           "nodes": {"type": "object",
                                     "propertyNames": {"pattern": r"^[A-Za-z_][A-Za-z0-9_\-]*$"},
                                     "additionalProperties": {"oneOf": alternatives}}},
            "$defs": defs}


def run(args: argparse.Namespace) -> int:
    print(json.dumps(graph_schema(), indent=2))
    return 0
