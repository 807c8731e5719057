"""Plugins add node types through the ``curveflow.nodes`` entry-point group; a node
whose optional library is missing fails validation with the install hint."""

from __future__ import annotations

import sys
import textwrap

import pytest

from curveflow.graph import Graph, GraphError, Output, Params, Registry, node


def test_entry_point_plugin_registers_nodes(tmp_path, monkeypatch) -> None:
    pkg = tmp_path / "cf_plugin_demo"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(textwrap.dedent('''
        from curveflow.graph import Output, Params, node

        @node("demo.answer", version="1", outputs={"value": Output(float, "42")})
        def answer(params: Params) -> dict:
            """The answer."""
            return {"value": 42.0}
    '''))
    dist = tmp_path / "cf_plugin_demo-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: cf-plugin-demo\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[curveflow.nodes]\ndemo = cf_plugin_demo\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    from curveflow.graph.registry import REGISTRY

    monkeypatch.setattr(REGISTRY, "_plugins_loaded", False)
    try:
        g = Graph("plugin")
        a = g.add("demo.answer")
        assert g.run(use_cache=False)[a.value] == 42.0
    finally:
        REGISTRY._specs.pop("demo.answer", None)
        sys.modules.pop("cf_plugin_demo", None)


def test_missing_optional_library_names_the_extra() -> None:
    reg = Registry()

    @node("demo.needs_lib", version="1", outputs={"value": Output(float)},
          requires={"surely_not_installed_lib": "ifc"}, registry=reg)
    def needs(params: Params) -> dict:
        """Needs a library that is not installed."""
        return {"value": 1.0}

    with pytest.raises(GraphError) as info:
        Graph("x", registry=reg).add("demo.needs_lib", id="n")
    assert 'nodes.n.type: demo.needs_lib needs the Python package ' \
           "'surely_not_installed_lib': pip install \"curveflow[ifc]\"" in str(info.value)


def test_duplicate_registration_is_rejected() -> None:
    reg = Registry()

    @node("demo.once", version="1", outputs={"value": Output(float)}, registry=reg)
    def first(params: Params) -> dict:
        """First."""
        return {"value": 1.0}

    with pytest.raises(ValueError, match="already registered"):
        @node("demo.once", version="1", outputs={"value": Output(float)}, registry=reg)
        def second(params: Params) -> dict:
            """Second."""
            return {"value": 2.0}
