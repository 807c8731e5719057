"""Node expansion (curveflow.graph.expansion): a node that becomes a graph fragment at
run time, run and cached step by step, with keys that follow structure."""

from __future__ import annotations

import pytest
from pydantic import Field

from curveflow.graph import Graph, Input, Output, Params, Registry, RunError, node
from curveflow.graph.errors import InputError
from curveflow.graph.expansion import Expansion, FragmentError
from curveflow.graph.model import _MEMORY

CALLS: list[str] = []


@pytest.fixture(autouse=True)
def fresh():
    _MEMORY.clear()
    CALLS.clear()
    yield
    _MEMORY.clear()


class Factor(Params):
    factor: float = Field(2.0, description="multiplier")


class Choice(Params):
    bug: bool = Field(False, description="return an invalid fragment")
    nested: bool = Field(False, description="expand into another expanding node")


def toy_registry() -> Registry:
    reg = Registry()

    @node("toy.source", version="1", outputs={"value": Output(float)}, params=Factor,
          registry=reg)
    def source(params: Factor) -> dict:
        CALLS.append("source")
        return {"value": params.factor}

    @node("toy.scale", version="1", inputs={"value": Input(float)},
          outputs={"value": Output(float)}, registry=reg)
    def scale(params: Factor, value: float) -> dict:
        CALLS.append("scale")
        if value == 13.0:
            raise InputError("value: 13 is unlucky (must be ≠ 13)")
        if value == 17.0:
            raise ZeroDivisionError("a deliberate bug")
        return {"value": value * params.factor}

    @node("toy.negate", version="1", inputs={"value": Input(float)},
          outputs={"value": Output(float)}, registry=reg)
    def negate(params: Params, value: float) -> dict:
        CALLS.append("negate")
        return {"value": -value}

    @node("toy.choose", version="1", expands=True, inputs={"value": Input(float)},
          outputs={"value": Output(float), "why": Output(str)}, registry=reg)
    def choose(params: Choice, value: float) -> Expansion:
        """Positive values are scaled by 10 then negated, others only negated."""
        CALLS.append("choose")
        if params.bug:
            return Expansion({"a": {"type": "toy.nope", "inputs": {"value": "@value"}}},
                             {"value": "a.value"})
        if params.nested:
            return Expansion({"inner": {"type": "toy.choose", "inputs": {"value": "@value"}},
                              "neg": {"type": "toy.negate",
                                      "inputs": {"value": "inner.value"}}},
                             {"value": "neg.value"}, {"why": "nested"})
        if value > 0:
            nodes = {"scale": {"type": "toy.scale", "params": {"factor": 10.0},
                               "inputs": {"value": "@value"}},
                     "negate": {"type": "toy.negate", "inputs": {"value": "scale.value"}}}
            return Expansion(nodes, {"value": "negate.value"}, {"why": "positive"})
        return Expansion({"negate": {"type": "toy.negate", "inputs": {"value": "@value"}}},
                         {"value": "negate.value"}, {"why": "not positive"})

    return reg


def graph(reg: Registry, factor: float = 2.0, **choice) -> Graph:
    g = Graph("expanding", registry=reg)
    src = g.add("toy.source", id="src", factor=factor)
    ch = g.add("toy.choose", id="choose", value=src.value, **choice)
    g.add("toy.scale", id="after", value=ch.value, factor=3.0)
    return g


def test_expansion_runs_as_nodes_of_the_run(tmp_path) -> None:
    reg = toy_registry()
    r = graph(reg).run(cache_dir=tmp_path / "c", executor="serial")
    assert r["after.value"] == -60.0 and r["choose.why"] == "positive"
    assert {n: rec.status for n, rec in r.records.items()} == {
        "src": "executed", "choose": "executed", "choose/scale": "executed",
        "choose/negate": "executed", "after": "executed"}
    assert r.records["choose/scale"].type == "toy.scale"


def test_warm_run_executes_nothing_and_keeps_the_choice(tmp_path) -> None:
    reg = toy_registry()
    graph(reg).run(cache_dir=tmp_path / "c")
    _MEMORY.clear()
    CALLS.clear()
    r = graph(reg).run(cache_dir=tmp_path / "c")
    assert r.executed == [] and CALLS == []
    assert r["after.value"] == -60.0 and r["choose.why"] == "positive"
    assert set(r.cached) == {"src", "choose", "choose/scale", "choose/negate", "after"}


def test_explicit_graph_has_the_same_keys(tmp_path) -> None:
    reg = toy_registry()
    first = graph(reg).run(cache_dir=tmp_path / "c")
    doc = first.explicit_graph()
    assert doc["nodes"] == {
        "src": {"type": "toy.source", "params": {"factor": 2.0}},
        "scale": {"type": "toy.scale", "params": {"factor": 10.0},
                  "inputs": {"value": "src.value"}},
        "negate": {"type": "toy.negate", "inputs": {"value": "scale.value"}},
        "after": {"type": "toy.scale", "params": {"factor": 3.0},
                  "inputs": {"value": "negate.value"}}}
    _MEMORY.clear()
    again = Graph.from_json(doc, registry=reg).run(cache_dir=tmp_path / "c")
    assert again.executed == [] and again["after.value"] == -60.0
    # and the other way round: the explicit graph run first warms the expanding one
    _MEMORY.clear()
    Graph.from_json(doc, registry=reg).run(cache_dir=tmp_path / "d")
    _MEMORY.clear()
    assert graph(reg).run(cache_dir=tmp_path / "d").executed == ["choose"]


def test_the_choice_follows_the_data(tmp_path) -> None:
    reg = toy_registry()
    r = graph(reg, factor=-1.0).run(cache_dir=tmp_path / "c")
    assert r["after.value"] == 3.0 and r["choose.why"] == "not positive"
    assert "choose/scale" not in r.records and r.records["choose/negate"].status == "executed"
    ids = graph(reg).run(cache_dir=tmp_path / "c").explicit_graph()["nodes"]
    assert "scale" in ids  # a new input value, a new expansion


def test_inner_ids_that_clash_are_prefixed(tmp_path) -> None:
    reg = toy_registry()
    g = Graph("clash", registry=reg)
    src = g.add("toy.source", id="src")
    ch = g.add("toy.choose", id="choose", value=src.value)
    g.add("toy.scale", id="scale", value=ch.value)
    doc = g.run(cache_dir=tmp_path / "c").explicit_graph()
    assert list(doc["nodes"]) == ["src", "choose_scale", "negate", "scale"]
    assert doc["nodes"]["negate"]["inputs"] == {"value": "choose_scale.value"}
    assert Graph.from_json(doc, registry=reg).run(cache_dir=tmp_path / "c").executed == []


def test_direct_call_runs_the_fragment_in_memory() -> None:
    spec = toy_registry().get("toy.choose")
    assert spec.run(spec.params(), value=2.0) == {"value": -20.0, "why": "positive"}
    assert spec.run(spec.params(nested=True), value=2.0)["value"] == 20.0


def test_nested_expansion(tmp_path) -> None:
    reg = toy_registry()
    r = graph(reg, nested=True).run(cache_dir=tmp_path / "c")
    assert r["after.value"] == 60.0
    assert r.records["choose/inner/scale"].status == "executed"
    doc = r.explicit_graph()
    assert [d["type"] for d in doc["nodes"].values()] == [
        "toy.source", "toy.scale", "toy.negate", "toy.negate", "toy.scale"]
    _MEMORY.clear()
    assert Graph.from_json(doc, registry=reg).run(cache_dir=tmp_path / "c").executed == []


def test_inner_user_error_names_the_inner_node(tmp_path) -> None:
    reg = toy_registry()
    with pytest.raises(RunError) as info:
        graph(reg, factor=13.0).run(cache_dir=tmp_path / "c")
    err = info.value
    assert err.user_error
    assert "choose/scale" in str(err) and "unlucky" in str(err)
    recs = err.result.records
    assert recs["choose/scale"].status == "failed" and not recs["choose/scale"].internal
    assert recs["after"].status == "skipped"


def test_inner_bug_is_internal(tmp_path) -> None:
    reg = toy_registry()
    with pytest.raises(RunError) as info:
        graph(reg, factor=17.0).run(cache_dir=tmp_path / "c")
    assert not info.value.user_error
    assert info.value.result.records["choose/scale"].internal


def test_invalid_fragment_is_an_internal_error(tmp_path) -> None:
    reg = toy_registry()
    with pytest.raises(RunError) as info:
        graph(reg, bug=True).run(cache_dir=tmp_path / "c")
    assert not info.value.user_error and "unknown node type 'toy.nope'" in str(info.value)
    with pytest.raises(FragmentError):
        reg.get("toy.choose").run(Choice(bug=True), value=1.0)


def test_mapped_expansion_expands_each_item(tmp_path) -> None:
    reg = toy_registry()
    g = Graph("mapped", registry=reg)
    a = g.add("toy.source", id="a", factor=2.0)
    b = g.add("toy.source", id="b", factor=-1.0)
    ch = g.add("toy.choose", id="choose", value=[a.value, b.value])
    r = g.run(cache_dir=tmp_path / "c")
    assert r[ch.value] == [-20.0, 1.0] and r[ch.why] == ["positive", "not positive"]
    assert {"choose[0]/scale", "choose[0]/negate", "choose[1]/negate"} <= set(r.records)
    with pytest.raises(FragmentError, match="once per list item"):
        r.explicit_graph()
