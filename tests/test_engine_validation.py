"""Graph validation: every problem reported at once, with node id and field."""

from __future__ import annotations

import json

import pytest

from curveflow.graph import Graph, GraphError
from curveflow.graph.model import load_graph_document


def problems(doc: dict) -> list[str]:
    with pytest.raises(GraphError) as info:
        Graph.from_json(doc)
    return [str(p) for p in info.value.problems]


def doc(**nodes: dict) -> dict:
    return {"curveflow": 1, "name": "t", "nodes": nodes}


def test_param_bound_message_names_node_and_field() -> None:
    out = problems(doc(n={"type": "value.number"},
                       s={"type": "value.series", "params": {"count": -1}}))
    assert out == ["nodes.s.params.count: must be ≥ 0 (got -1)"]


def test_unknown_type_suggests_close_names() -> None:
    (msg,) = problems(doc(a={"type": "value.numbr"}))
    assert msg.startswith("nodes.a.type: unknown node type \"value.numbr\"")
    assert "value.number" in msg


def test_unknown_and_invalid_params() -> None:
    out = problems(doc(a={"type": "value.number", "params": {"value": "x", "colour": 1}}))
    assert any(m.startswith("nodes.a.params.value: ") and "got \"x\"" in m for m in out)
    assert any(m.startswith("nodes.a.params.colour: unknown param") for m in out)


def test_all_wiring_problems_at_once() -> None:
    out = problems(doc(
        num={"type": "value.number"},
        s1={"type": "transform.scale", "inputs": {"points": "num.value"}},  # type mismatch
        s2={"type": "transform.scale", "inputs": {"pts": "num.value"}},  # unknown port
        s3={"type": "transform.scale", "inputs": {"points": "ghost.points"}},  # missing node
        s4={"type": "transform.scale", "inputs": {"points": "num.nothing"}},  # missing port
        s5={"type": "transform.scale", "inputs": {"points": "no-dot"}},  # bad reference
    ))
    text = "\n".join(out)
    assert "nodes.s1.inputs.points: type mismatch: expects Points, got Number from num.value" \
        in text
    assert "nodes.s2.inputs.pts: unknown input port of transform.scale (ports: points)" in text
    assert "nodes.s2.inputs.points: required input is not connected" in text
    assert "nodes.s3.inputs.points: refers to a missing node 'ghost'" in text
    assert "nodes.s4.inputs.points: num has no output 'nothing' (outputs: value)" in text
    assert 'nodes.s5.inputs.points: must name a source as "node_id.port"' in text
    assert len(out) == 6


def test_cycle_is_reported() -> None:
    out = problems(doc(a={"type": "value.add", "inputs": {"value": "b.value"}},
                       b={"type": "value.add", "inputs": {"value": "a.value"}}))
    assert out == ["nodes: the graph has a cycle: a → b → a"]


def test_top_level_problems() -> None:
    out = problems({"curveflow": 2, "nodes": [], "extra": 1})
    assert "extra: unknown top-level field" in out[0]
    assert any(m.startswith("curveflow: format version must be 1 (got 2)") for m in out)
    assert any(m.startswith("nodes: must be an object") for m in out)


def test_node_level_structure() -> None:
    out = problems(doc(**{"a.b": {"type": "value.number"}, "c": {"type": "value.number",
                                                                 "colour": 1}, "d": 5}))
    text = "\n".join(out)
    assert "nodes.a.b: node id must be" in text
    assert "nodes.c.colour: unknown field" in text
    assert "nodes.d: must be an object" in text


def test_malformed_json_names_line_and_column(tmp_path) -> None:
    path = tmp_path / "g.json"
    path.write_text('{"curveflow": 1,\n "nodes": {,}}')
    with pytest.raises(GraphError) as info:
        load_graph_document(path)
    assert f"{path}:2:" in str(info.value) and "invalid JSON" in str(info.value)


def test_missing_graph_file(tmp_path) -> None:
    with pytest.raises(GraphError, match="graph file not found"):
        Graph.load(tmp_path / "nope.json")


def test_api_add_raises_same_messages() -> None:
    g = Graph("api")
    num = g.add("value.number", value=1.0)
    with pytest.raises(GraphError) as info:
        g.add("transform.scale", id="s", points=num.value, factor=0)
    text = str(info.value)
    assert "nodes.s.inputs.points: type mismatch: expects Points, got Number from num" in text
    assert "nodes.s.params.factor: must be > 0.0 (got 0)" in text
    assert "s" not in g.nodes  # a rejected node is not added
    with pytest.raises(AttributeError, match="has no output 'points'"):
        _ = num.points


def test_validation_does_not_mutate_document() -> None:
    d = doc(a={"type": "value.number", "params": {"value": 2}})
    before = json.dumps(d, sort_keys=True)
    Graph.from_json(d)
    assert json.dumps(d, sort_keys=True) == before
