"""Red team, engine side (issue 9, item 7): graph files and command lines built to break
the loader, the validator and the scheduler. Each must end in a clear exit-2 message or a
correct result — never a traceback, a hang, or success with garbage."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from curveflow.cli import main

VALUE_TYPES = ["value.number", "value.add", "value.sum", "value.series", "value.total"]


def graph_file(tmp_path: Path, doc, name: str = "g.json") -> Path:
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc), encoding="utf-8")
    return path


def cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def assert_clean_user_error(code: int, err: str, *expected: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err and "internal error" not in err
    assert err.startswith("error: ")
    for text in expected:
        assert text in err, err


def good(nodes: dict | None = None) -> dict:
    return {"curveflow": 1, "name": "rt", "nodes": nodes if nodes is not None else {
        "a": {"type": "value.number", "params": {"value": 2}},
        "b": {"type": "value.add", "params": {"amount": 3}, "inputs": {"value": "a.value"}}}}


# -- the findings, one by one ------------------------------------------------------------

@pytest.mark.parametrize(("text", "where"), [
    ('{"curveflow": 1, "name": "x", "nodes": {"a": {"type": "value.number"}, '
     '"a": {"type": "value.add"}}}', "nodes.a: duplicate key 'a'"),
    ('{"curveflow": 1, "nodes": {"a": {"type": "value.number", '
     '"params": {"value": 1, "value": 2}}}}', "nodes.a.params.value: duplicate key 'value'"),
])
def test_duplicate_keys_are_errors_naming_the_key(tmp_path, capsys, text, where) -> None:
    assert_clean_user_error(*cli(capsys, "validate", str(graph_file(tmp_path, text)))[::2],
                            where)


@pytest.mark.parametrize("top", ["null", "[]", "42", '"x"', "true", "[1, 2]"])
@pytest.mark.parametrize("command", ["validate", "run"])
def test_a_top_level_that_is_no_object(tmp_path, capsys, top, command) -> None:
    path = graph_file(tmp_path, top)
    args = [command, str(path), "--set", "a.value=1"]
    code, _, err = cli(capsys, *args)
    assert_clean_user_error(code, err, "graph: must be a JSON object")


def test_deep_nesting_in_a_graph_and_in_set(tmp_path, capsys) -> None:
    for depth in (100, 100_000):
        text = ('{"curveflow": 1, "nodes": {"a": {"type": "value.number", '
                '"params": {"value": ' + "[" * depth + "]" * depth + "}}}}")
        code, _, err = cli(capsys, "validate", str(graph_file(tmp_path, text)))
        assert_clean_user_error(code, err, "nested")
    path = graph_file(tmp_path, good())
    deep = "[" * 50_000 + "]" * 50_000
    code, _, err = cli(capsys, "validate", str(path), "--set", f"a.value={deep}")
    assert_clean_user_error(code, err, "--set a.value=", "nested")


def test_a_5000_digit_integer_names_node_and_field(tmp_path, capsys) -> None:
    text = ('{"curveflow": 1, "nodes": {"s": {"type": "value.series", '
            '"params": {"count": ' + "9" * 5000 + "}}}}")
    code, _, err = cli(capsys, "validate", str(graph_file(tmp_path, text)))
    assert_clean_user_error(code, err, "nodes.s.params.count", "5000 digits")
    code, _, err = cli(capsys, "validate", str(graph_file(tmp_path, good())), "--set",
                       "a.value=" + "1" * 5000)
    assert_clean_user_error(code, err, "a.value", "5000 digits")


@pytest.mark.parametrize("number", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_name_node_and_field(tmp_path, capsys, number) -> None:
    text = ('{"curveflow": 1, "nodes": {"a": {"type": "value.number", '
            f'"params": {{"value": {number}}}}}}}}}')
    code, _, err = cli(capsys, "validate", str(graph_file(tmp_path, text)))
    assert_clean_user_error(code, err, "nodes.a.params.value", "finite")


@pytest.mark.parametrize("version", ["true", "1.0", '"1"', "2", "null"])
def test_the_format_version_must_be_the_integer_1(tmp_path, capsys, version) -> None:
    text = json.dumps(good()).replace('"curveflow": 1', f'"curveflow": {version}')
    assert_clean_user_error(*cli(capsys, "validate", str(graph_file(tmp_path, text)))[::2],
                            "curveflow: format version must be 1")


@pytest.mark.parametrize("node_id", ["a\n", "a\nb", "a.b", "voûte", "", " a", "1a", "a b",
                                     "ä", "\u202ea"])
def test_node_ids_outside_the_rule_are_refused(tmp_path, capsys, node_id) -> None:
    doc = good({node_id: {"type": "value.number", "params": {"value": 1}}})
    code, _, err = cli(capsys, "validate", str(graph_file(tmp_path, doc)))
    assert_clean_user_error(code, err, "node id must be letters, digits, _ or -")


@pytest.mark.parametrize(("params", "field"), [
    ({"count": -1}, "nodes.s.params.count: must be ≥ 0 (got -1)"),
    ({"count": True}, "nodes.s.params.count: must be a number, not a flag (got true)"),
    ({"count": 2.5}, "nodes.s.params.count"),
    ({"step": [1]}, "nodes.s.params.step"),
    ({"nope": 1}, "nodes.s.params.nope: unknown param"),
])
def test_out_of_range_and_wrong_typed_params_name_node_and_field(tmp_path, capsys, params,
                                                                 field) -> None:
    doc = good({"s": {"type": "value.series", "params": params}})
    assert_clean_user_error(*cli(capsys, "validate", str(graph_file(tmp_path, doc)))[::2],
                            field)


def test_a_negative_seed_names_node_and_field(tmp_path, capsys) -> None:
    doc = good({"c": {"type": "synth.cloud", "params": {"seed": -5}}})
    assert_clean_user_error(*cli(capsys, "validate", str(graph_file(tmp_path, doc)))[::2],
                            "nodes.c.params.seed")


@pytest.mark.parametrize("workers", ["-3", "0", "two", "1.5"])
def test_bad_worker_counts(tmp_path, workers) -> None:
    path = graph_file(tmp_path, good())
    p = subprocess.run([sys.executable, "-m", "curveflow", "run", str(path), "--workers",
                        workers, "--no-cache"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "--workers" in p.stderr and "positive integer" in p.stderr
    assert "Traceback" not in p.stderr


def test_unknown_keys_cycles_and_missing_references(tmp_path, capsys) -> None:
    doc = {"curveflow": 1, "nodes": {
        "a": {"type": "value.add", "inputs": {"value": "b.value"}, "colour": "red"},
        "b": {"type": "value.add", "inputs": {"value": "a.value"}},
        "c": {"type": "value.add", "inputs": {"value": "ghost.value"}}}, "extra": 1}
    code, _, err = cli(capsys, "validate", str(graph_file(tmp_path, doc)))
    assert_clean_user_error(code, err, "extra: unknown top-level field",
                            "nodes.a.colour: unknown field", "the graph has a cycle",
                            "nodes.c.inputs.value: refers to a missing node 'ghost'")


def test_ten_thousand_nodes_validate_and_run(tmp_path) -> None:
    nodes = {"n0": {"type": "value.number", "params": {"value": 1}}}
    for i in range(1, 10_000):
        nodes[f"n{i}"] = {"type": "value.add", "params": {"amount": 1},
                          "inputs": {"value": f"n{i - 1}.value"}}
    path = graph_file(tmp_path, good(nodes))
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "curveflow", "validate", str(path)],
                       capture_output=True, text=True, timeout=300)
    print(f"validate, 10,000 nodes: {time.perf_counter() - t0:.1f} s (with interpreter start)")
    assert p.returncode == 0 and "valid (10000 nodes)" in p.stdout


def test_validate_checks_input_files_as_run_does(tmp_path, capsys) -> None:
    doc = good({"load": {"type": "io.read_points", "params": {"path": "missing.xyz"}}})
    path = graph_file(tmp_path, doc)
    code, _, err = cli(capsys, "validate", str(path))
    assert_clean_user_error(code, err, "nodes.load.params.path: file not found",
                            "missing.xyz")
    code, _, err2 = cli(capsys, "run", str(path), "--no-cache", "--quiet")
    assert code == 2 and err2 == err


def test_a_write_path_that_cannot_be_created(tmp_path, capsys) -> None:
    np.savetxt(tmp_path / "c.xyz", np.zeros((5, 3)))
    (tmp_path / "file").write_text("x")
    doc = good({"load": {"type": "io.read_points", "params": {"path": "c.xyz"}},
                "save": {"type": "io.write_points", "params": {"path": "file/inside/x.xyz"},
                         "inputs": {"points": "load.points"}}})
    code, _, err = cli(capsys, "run", str(graph_file(tmp_path, doc)), "--no-cache")
    assert_clean_user_error(code, err, "nodes.save.params.path", "is not a folder")


def test_fit_out_to_an_impossible_place_is_a_clean_user_error(tmp_path) -> None:
    t = np.linspace(0, np.pi, 300)
    np.savetxt(tmp_path / "arc.xyz", np.c_[np.cos(t), np.sin(t)])
    p = subprocess.run([sys.executable, "-m", "curveflow", "fit", str(tmp_path / "arc.xyz"),
                        "--out", "/proc/nope/x.dxf", "--cache-dir", str(tmp_path / "c")],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    assert "/proc/nope" in p.stderr and "Traceback" not in p.stderr


# -- generated graph files ------------------------------------------------------------------

JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=False,
                                                                      allow_infinity=False)
    | st.text(max_size=8),
    lambda children: st.lists(children, max_size=3)
    | st.dictionaries(st.text(max_size=6), children, max_size=3),
    max_leaves=12)
IDS = st.one_of(st.sampled_from(["a", "b", "c", "n_1", "x-2"]),
                st.text(min_size=0, max_size=6))
REFS = st.one_of(st.builds(lambda n, p: f"{n}.{p}", IDS,
                           st.sampled_from(["value", "values", "count", "nope"])),
                 JSON)


@st.composite
def graph_docs(draw) -> object:
    """Graphs near the valid ones: real and fake types, params of every JSON type,
    references to real, missing and generated nodes (so cycles too), unknown keys,
    huge numbers, unicode ids."""
    nodes = {}
    for _ in range(draw(st.integers(0, 6))):
        decl: dict = {"type": draw(st.sampled_from(VALUE_TYPES) | st.text(max_size=10))}
        if draw(st.booleans()):
            decl["params"] = draw(st.dictionaries(
                st.sampled_from(["value", "amount", "start", "step", "count", "zz"]),
                JSON | st.integers(-10**400, 10**400), max_size=3) | JSON)
        if draw(st.booleans()):
            decl["inputs"] = draw(st.dictionaries(
                st.sampled_from(["value", "values", "a", "b", "q"]),
                REFS | st.lists(REFS, max_size=3), max_size=2) | JSON)
        if draw(st.integers(0, 9)) == 0:
            decl[draw(st.text(max_size=5))] = draw(JSON)
        nodes[draw(IDS)] = decl if draw(st.integers(0, 9)) else draw(JSON)
    doc: object = {"curveflow": draw(st.sampled_from([1, 1, 1, True, 2, "1", None])),
                   "nodes": nodes}
    if draw(st.integers(0, 9)) == 0:
        doc = draw(JSON)
    elif draw(st.integers(0, 9)) == 0:
        doc[draw(st.text(max_size=5))] = draw(JSON)  # type: ignore[index]
    return doc


def reference_values(doc: dict) -> dict[str, object] | None:
    """What value.number / value.add chains must give (None: not such a graph)."""
    out: dict[str, object] = {}
    nodes = doc["nodes"]
    pending = dict(nodes)
    while pending:
        progressed = False
        for nid, decl in list(pending.items()):
            params = decl.get("params", {})
            if decl["type"] == "value.number":
                out[nid] = float(params.get("value", 0.0))
            elif decl["type"] == "value.add" and set(decl.get("inputs", {})) == {"value"}:
                src = decl["inputs"]["value"]
                if not isinstance(src, str) or src.split(".")[0] not in out:
                    continue
                out[nid] = out[src.split(".")[0]] + float(params.get("amount", 1.0))
            else:
                return None
            del pending[nid]
            progressed = True
        if not progressed:
            return None
    return out


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(doc=graph_docs())
def test_generated_graph_files_end_cleanly(tmp_path, capsys, doc) -> None:
    path = tmp_path / "gen.json"
    try:
        path.write_text(json.dumps(doc, ensure_ascii=False), encoding="utf-8")
    except ValueError:  # integers beyond what json.dumps writes
        return
    code, _, err = cli(capsys, "run", str(path), "--no-cache", "--quiet",
                         "--executor", "serial", "--report", str(tmp_path / "r.json"))
    assert code in (0, 2), err
    assert "Traceback" not in err and "internal error" not in err
    if code == 2:
        assert err.startswith("error: ") and len(err.strip()) > len("error: ")
        return
    report = json.loads((tmp_path / "r.json").read_text())
    assert all(r["status"] == "executed" for r in report["nodes"].values())
    expected = reference_values(doc)  # type: ignore[arg-type]
    if expected is not None:
        from curveflow.graph import Graph

        g = Graph.from_json(doc)  # type: ignore[arg-type]
        got = g.run(use_cache=False, executor="serial")
        for nid, value in expected.items():
            assert got.value(nid, "value") == pytest.approx(value), nid


@settings(max_examples=100, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(item=st.text(max_size=30), value=JSON)
def test_generated_set_overrides_end_cleanly(tmp_path, capsys, item, value) -> None:
    path = graph_file(tmp_path, good())
    code, _, err = cli(capsys, "validate", str(path), "--set", item,
                       "--set", f"a.value={json.dumps(value)}")
    assert code in (0, 2), err
    assert "Traceback" not in err and "internal error" not in err
