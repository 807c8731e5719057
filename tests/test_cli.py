"""The command line: exit codes, messages, reports, overrides, drawings."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from curveflow.cli import main


def write_graph(tmp_path: Path, nodes: dict) -> Path:
    path = tmp_path / "g.json"
    path.write_text(json.dumps({"curveflow": 1, "name": "cli", "nodes": nodes}))
    return path


@pytest.fixture
def simple(tmp_path) -> Path:
    np.savetxt(tmp_path / "cloud.xyz", np.random.default_rng(0).random((50, 3)))
    return write_graph(tmp_path, {
        "load": {"type": "io.read_points", "params": {"path": "cloud.xyz"}},
        "scale": {"type": "transform.scale", "params": {"factor": 2},
                  "inputs": {"points": "load.points"}},
        "save": {"type": "io.write_points", "params": {"path": "out/scaled.xyz"},
                 "inputs": {"points": "scale.points"}}})


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "curveflow.cli", *args], capture_output=True,
                          text=True, timeout=120)


def test_run_writes_report_and_second_run_is_cached(simple, tmp_path, capsys) -> None:
    cache = str(tmp_path / "c")
    assert main(["run", str(simple), "--cache-dir", cache, "--report",
                 str(tmp_path / "r1.json")]) == 0
    out = capsys.readouterr().out
    assert "executed" in out and "scale" in out
    r1 = json.loads((tmp_path / "r1.json").read_text())
    assert {n["status"] for n in r1["nodes"].values()} == {"executed"}
    assert r1["nodes"]["scale"]["type"] == "transform.scale"
    assert (tmp_path / "out" / "scaled.xyz").exists()
    assert main(["run", str(simple), "--cache-dir", cache, "--report",
                 str(tmp_path / "r2.json"), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    r2 = json.loads((tmp_path / "r2.json").read_text())
    assert {n["status"] for n in r2["nodes"].values()} == {"cached"}


def test_set_overrides_param_and_reexecutes_descendants(simple, tmp_path) -> None:
    cache = str(tmp_path / "c")
    assert main(["run", str(simple), "--cache-dir", cache, "--quiet"]) == 0
    assert main(["run", str(simple), "--cache-dir", cache, "--quiet", "--set",
                 "scale.factor=3", "--report", str(tmp_path / "r.json")]) == 0
    nodes = json.loads((tmp_path / "r.json").read_text())["nodes"]
    assert {n: v["status"] for n, v in nodes.items()} == {
        "load": "cached", "scale": "executed", "save": "executed"}
    data = np.loadtxt(tmp_path / "out" / "scaled.xyz")
    np.testing.assert_allclose(data, 3 * np.loadtxt(tmp_path / "cloud.xyz"), rtol=1e-9)


def test_invalid_graph_exits_2_with_all_problems_and_no_traceback(tmp_path) -> None:
    path = write_graph(tmp_path, {
        "a": {"type": "value.series", "params": {"count": -3}},
        "b": {"type": "nope.node"},
        "c": {"type": "value.total", "inputs": {"values": "ghost.values"}}})
    p = run_cli("run", str(path), "--no-cache")
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert "nodes.a.params.count: must be ≥ 0 (got -3)" in p.stderr
    assert "nodes.b.type: unknown node type" in p.stderr
    assert "nodes.c.inputs.values: refers to a missing node 'ghost'" in p.stderr


def test_failing_node_exits_2_naming_node_type_and_reason(tmp_path) -> None:
    (tmp_path / "bad.csv").write_text("1,2\n3\n")
    path = write_graph(tmp_path, {"load": {"type": "io.read_points",
                                           "params": {"path": "bad.csv"}}})
    p = run_cli("run", str(path), "--no-cache", "--quiet")
    assert p.returncode == 2
    assert "nodes.load (io.read_points) failed:" in p.stderr
    assert "Traceback" not in p.stderr


def test_missing_input_file_is_a_user_error(tmp_path) -> None:
    path = write_graph(tmp_path, {"load": {"type": "io.read_points",
                                           "params": {"path": "missing.xyz"}}})
    p = run_cli("run", str(path), "--no-cache", "--quiet")
    assert p.returncode == 2 and "file not found" in p.stderr and "missing.xyz" in p.stderr
    assert "Traceback" not in p.stderr


def test_malformed_json_and_bad_set(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{nope")
    assert main(["validate", str(bad)]) == 2
    assert "invalid JSON" in capsys.readouterr().err
    good = write_graph(tmp_path, {"n": {"type": "value.number"}})
    assert main(["validate", str(good), "--set", "zz.value=1"]) == 2
    assert "there is no node 'zz'" in capsys.readouterr().err
    assert main(["validate", str(good), "--set", "n.value=\"x\""]) == 2
    assert "nodes.n.params.value" in capsys.readouterr().err
    assert main(["validate", str(good)]) == 0


def test_nodes_schema_graph_cache_commands(simple, tmp_path, capsys) -> None:
    assert main(["nodes"]) == 0
    assert "io.read_points" in capsys.readouterr().out
    assert main(["nodes", "--json"]) == 0
    described = {d["type"]: d for d in json.loads(capsys.readouterr().out)}
    assert described["transform.scale"]["params"]["properties"]["factor"]["default"] == 1.0
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["properties"]["curveflow"] == {"const": 1}
    cache = str(tmp_path / "c")
    assert main(["run", str(simple), "--cache-dir", cache, "--quiet"]) == 0
    assert main(["graph", str(simple), "--format", "mermaid", "--cache-dir", cache]) == 0
    mermaid = capsys.readouterr().out
    assert "flowchart LR" in mermaid and "load -->" in mermaid and "class scale executed" in mermaid
    assert main(["graph", str(simple), "--format", "dot"]) == 0
    assert "digraph" in capsys.readouterr().out
    png = tmp_path / "g.png"
    assert main(["graph", str(simple), "--format", "png", "--out", str(png),
                 "--cache-dir", cache]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["cache", "info", "--cache-dir", cache]) == 0
    assert "3 task entries" in capsys.readouterr().out
    assert main(["cache", "clear", "--cache-dir", cache]) == 0
    capsys.readouterr()
    assert main(["cache", "info", "--cache-dir", cache]) == 0
    assert "0 task entries" in capsys.readouterr().out




# -- CLI conventions (issue 9, item 5) ------------------------------------------------------

def test_version_and_python_m_curveflow() -> None:
    from curveflow import __version__

    for cmd in ([sys.executable, "-m", "curveflow", "--version"],
                [sys.executable, "-m", "curveflow.cli", "--version"]):
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert p.returncode == 0 and p.stdout.strip() == f"curveflow {__version__}"
    p = subprocess.run([sys.executable, "-m", "curveflow", "nodes"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0 and "io.read_points" in p.stdout


@pytest.mark.parametrize("command", ["schema", "nodes", "nodes --json"])
def test_a_closed_pipe_ends_quietly(tmp_path, command) -> None:
    err = tmp_path / "err.txt"
    p = subprocess.run(f"{sys.executable} -m curveflow {command} 2>{err} | head -1",
                       shell=True, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip()
    assert err.read_text() == ""


def test_nodes_shows_whole_first_sentences_without_markup(capsys) -> None:
    from curveflow.graph import REGISTRY

    assert main(["nodes"]) == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line for line in out.splitlines()}
    for spec in REGISTRY:
        line = lines[spec.type_name]
        assert line.endswith(spec.summary)
        assert spec.summary.endswith((".", "!", "?")) or "." not in spec.summary
    for markup in (":func:`", ":class:`", ":mod:`", "``", ":meth:`"):
        assert markup not in out
    read = lines["io.read_points"]
    assert "Read a point cloud file" in read and read.rstrip().endswith(".")


def test_nodes_type_describes_one_node_in_full(capsys) -> None:
    assert main(["nodes", "transform.scale"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("transform.scale (version")
    assert "params:" in out and "factor" in out and "inputs:" in out and "outputs:" in out
    assert main(["nodes", "transform.scale", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["type"] == "transform.scale" and doc["summary"] and doc["doc"]
    assert main(["nodes", "transform.scael"]) == 2
    assert "did you mean transform.scale" in capsys.readouterr().err


def test_first_sentence_and_plain_text() -> None:
    from curveflow.graph.spec import first_sentence, plain_text

    assert first_sentence("Scale it (e.g. mm → m). More here.") == "Scale it (e.g. mm → m)."
    assert first_sentence("Drop what :func:`~a.b.find` finds\nacross lines. Then more.") == \
        "Drop what find finds across lines."
    assert first_sentence("No full stop here") == "No full stop here"
    assert first_sentence("Uses 0.5 m steps. Next.") == "Uses 0.5 m steps."
    assert plain_text("``x`` and :class:`Points <curveflow.Points>` and *y*") == \
        "x and Points and y"


def test_summaries_have_no_doubled_labels_and_plain_numbers(tmp_path) -> None:
    from curveflow.graph import Graph
    from curveflow.nodes.types import Metrics

    assert "e+" not in Metrics({"n_in": 3000.0, "seconds": 86.192}).summary()
    assert Metrics({"n_in": 3000.0, "seconds": 86.192}).summary() == "n_in=3000, seconds=86.19"
    g = Graph("sum", base_dir=tmp_path)
    s = g.add("synth.cloud", id="c", kind="open", n=200)
    t = g.add("method.trend", id="t", points=s.points)
    m = g.add("eval.deviation", id="m", result=t.points, reference=s.reference, input=s.points,
              stats=t.stats)
    g.add("eval.table", id="table", metrics=m.metrics)
    r = g.run(use_cache=False)
    for rec in r.records.values():
        for label in ("table", "skeleton", "points", "metrics", "stats"):
            assert f"{label}: {label}:" not in rec.summary, rec.summary
        assert "e+0" not in rec.summary, rec.summary
    assert r.records["table"].summary.startswith("table: 1 rows")


def test_a_cached_rerun_shows_its_lookup_and_the_computed_time(simple, tmp_path,
                                                                capsys) -> None:
    """Issue 9, item 3: the table of a fully cached re-run shows this run's seconds (the
    lookup) and, in its own column, how long computing each node took."""
    cache = str(tmp_path / "c")
    assert main(["run", str(simple), "--cache-dir", cache, "--report",
                 str(tmp_path / "r1.json")]) == 0
    capsys.readouterr()
    assert main(["run", str(simple), "--cache-dir", cache, "--report",
                 str(tmp_path / "r2.json")]) == 0
    out = capsys.readouterr().out
    assert "computed in" in out and "0 executed, 3 cached" in out
    first = json.loads((tmp_path / "r1.json").read_text())["nodes"]
    again = json.loads((tmp_path / "r2.json").read_text())["nodes"]
    row = next(line for line in out.splitlines() if " scale " in line)
    cells = row.replace("│", " ").split()
    assert cells[:3] == ["scale", "transform.scale", "cached"]
    assert float(cells[3]) == pytest.approx(again["scale"]["seconds"], abs=1e-3)
    assert float(cells[4]) == pytest.approx(first["scale"]["computed_seconds"], abs=1e-3)
    for node_id, rec in again.items():
        assert rec["computed_seconds"] == pytest.approx(first[node_id]["computed_seconds"],
                                                        abs=1e-6), node_id


def test_verify_inputs_from_the_command_line(simple, tmp_path, monkeypatch) -> None:
    """``--verify-inputs`` re-hashes every file read and written, where a plain re-run
    trusts the fast path (nothing re-read)."""
    from curveflow.graph import keys as keys_mod
    from curveflow.graph.model import _MEMORY

    cache = str(tmp_path / "c")
    assert main(["run", str(simple), "--cache-dir", cache, "--quiet"]) == 0
    hashed: list[str] = []
    real = keys_mod.file_digest

    def spy(path):
        hashed.append(Path(path).name)
        return real(path)

    monkeypatch.setattr(keys_mod, "file_digest", spy)
    _MEMORY.clear()
    assert main(["run", str(simple), "--cache-dir", cache, "--quiet", "--report",
                 str(tmp_path / "plain.json")]) == 0
    assert hashed == []
    _MEMORY.clear()
    assert main(["run", str(simple), "--cache-dir", cache, "--quiet", "--verify-inputs",
                 "--report", str(tmp_path / "verified.json")]) == 0
    assert sorted(hashed) == ["cloud.xyz", "scaled.xyz"]
    report = json.loads((tmp_path / "verified.json").read_text())
    assert {n["status"] for n in report["nodes"].values()} == {"cached"}


def test_the_program_freezes_what_the_run_left_before_the_interpreter_exits(
        simple, tmp_path, monkeypatch) -> None:
    """`curveflow` (console script, python -m) is entry(): main on sys.argv, then
    gc.freeze, so that the interpreter's last collections skip the run's objects."""
    import gc

    from curveflow.cli import entry

    calls: list[str] = []
    monkeypatch.setattr(gc, "freeze", lambda: calls.append("freeze"))
    monkeypatch.setattr(sys, "argv", ["curveflow", "run", str(simple), "--quiet",
                                      "--cache-dir", str(tmp_path / "c")])
    assert entry() == 0 and calls == ["freeze"]
    assert (tmp_path / "out" / "scaled.xyz").is_file()
    main_of = {p.name: p.read_text() for p in Path(__file__).parents[1].glob("src/**/__main__.py")}
    assert all("sys.exit(entry())" in text for text in main_of.values()), main_of
    assert 'curveflow = "curveflow.cli:entry"' in (Path(__file__).parents[1]
                                                   / "pyproject.toml").read_text()
