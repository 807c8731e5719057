"""The wheel ships every package, the example graphs, py.typed and the licence."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
SETUP = PYPROJECT["tool"]["setuptools"]
# Every graph in the repository (what a run leaves in a graph's out/ folder excluded).
GRAPHS = sorted(p for p in (ROOT / "graphs").rglob("*.json")
                if "out" not in p.relative_to(ROOT / "graphs").parts)


def test_every_package_folder_is_listed() -> None:
    """A new subpackage must be added to [tool.setuptools] packages, or the wheel lacks
    it (the explicit list is not discovered)."""
    found = {"curveflow." + ".".join(p.parent.relative_to(ROOT / "src").parts)
             for p in (ROOT / "src").rglob("__init__.py")}
    found = {n.rstrip(".") for n in found}
    assert found <= set(SETUP["packages"]), sorted(found - set(SETUP["packages"]))


def test_graphs_py_typed_and_license_ship() -> None:
    assert SETUP["package-dir"]["curveflow.examples"] == "graphs"
    pattern = SETUP["package-data"]["curveflow.examples"]
    shipped = {p for g in pattern for p in (ROOT / "graphs").glob(g)}
    assert shipped == set(GRAPHS)
    assert "py.typed" in SETUP["package-data"]["curveflow"] and (ROOT / "src/py.typed").exists()
    assert PYPROJECT["project"]["license"] == "MIT"
    assert PYPROJECT["project"]["license-files"] == ["LICENSE"]
    assert "MIT License" in (ROOT / "LICENSE").read_text()


def test_shipped_graph_paths_stay_in_their_folder() -> None:
    """A copied example never writes outside the folder it was copied to."""
    import json

    def strings(v):
        if isinstance(v, str):
            yield v
        elif isinstance(v, dict):
            for x in v.values():
                yield from strings(x)
        elif isinstance(v, list):
            for x in v:
                yield from strings(x)

    for path in GRAPHS:
        for node in json.loads(path.read_text())["nodes"].values():
            for s in strings(node.get("params", {})):
                assert not s.startswith(("/", "~")) and ".." not in Path(s).parts, (path, s)


def test_examples_command_copies_runnable_graphs(tmp_path, capsys) -> None:
    from curveflow.cli import main
    from curveflow.graph import Graph

    assert main(["examples", str(tmp_path / "ex")]) == 0
    copied = sorted(p.relative_to(tmp_path / "ex") for p in (tmp_path / "ex").rglob("*.json"))
    assert copied == sorted(p.relative_to(ROOT / "graphs") for p in GRAPHS)
    for p in copied:
        Graph.load(tmp_path / "ex" / p)  # validates
    assert main(["examples", str(tmp_path / "ex")]) == 2  # never overwrites silently
    assert "exists" in capsys.readouterr().err
