"""One shared suite run over every registered node type (as scikit-learn runs its
estimator checks): each declaration is complete, its params model is strict, frozen
and JSON round-trips, and its description is JSON-able."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

import curveflow  # noqa: F401  (registers the built-in nodes)
from curveflow.graph import REGISTRY, Graph, GraphError
from curveflow.graph.ports import type_name
from curveflow.graph.validate import NODE_ID

SPECS = list(REGISTRY)
IDS = [s.type_name for s in SPECS]


def default_params(spec) -> dict | None:
    """The params with every field at its default, or None when some are required."""
    try:
        return spec.params().model_dump(mode="json")
    except ValidationError:
        return None


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_declaration_is_complete(spec) -> None:
    group, _, name = spec.type_name.partition(".")
    assert group and name
    assert NODE_ID.match(Graph()._fresh_id(spec.type_name))
    assert spec.version and spec.doc, "a node needs a version and a docstring"
    assert spec.outputs, "a node needs at least one output"
    for port in [*spec.inputs.values(), *spec.outputs.values()]:
        classes = port.classes if hasattr(port, "classes") else (port.type,)
        for cls in classes:
            assert type_name(cls) != cls.__name__ or cls.__name__ in {
                "Points", "Curve", "Skeleton", "Metrics", "Table", "Report", "Files"}, cls
    json.dumps(spec.describe(), default=str)


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_params_are_strict_frozen_and_round_trip(spec) -> None:
    model = spec.params
    assert model.model_config.get("extra") == "forbid"
    assert model.model_config.get("frozen") is True
    for name, field in model.model_fields.items():
        assert field.description, f"{spec.type_name}.{name} has no description"
    with pytest.raises(ValidationError):
        model.model_validate({"definitely_not_a_param": 1})
    dumped = default_params(spec)
    if dumped is not None:
        again = model.model_validate(json.loads(json.dumps(dumped)))
        assert again.model_dump(mode="json") == dumped


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_unknown_param_rejected_with_node_id(spec) -> None:
    g = Graph("contract")
    with pytest.raises(GraphError) as info:
        g.add(spec.type_name, id="n", colour_of_the_sky=1)
    assert "nodes.n.params.colour_of_the_sky: unknown param" in str(info.value)


def test_description_names_path_params() -> None:
    """The catalogue says which params are files (the canvas shows a file picker)."""
    read = REGISTRY.get("io.read_points").describe()["paths"]
    write = REGISTRY.get("io.write_points").describe()["paths"]
    assert read == {"read": ["path"], "write": []}
    assert write == {"read": [], "write": ["path"]}
