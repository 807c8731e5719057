"""Shared set-up of the ``curveflow serve`` tests: a small graph in a served folder and
an ASGI test client that sends the token, addressed as a browser would address the
server."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("httpx2")

from starlette.testclient import TestClient

from curveflow.serve.app import create_app

TOKEN = "test-token"
BASE = "http://127.0.0.1:8765"


def section_graph(n: int = 400) -> dict[str, Any]:
    """read a section file → Trend → B-spline (the benchmark's chain, small)."""
    return {"curveflow": 1, "name": "section", "nodes": {
        "load": {"type": "io.read_points", "params": {"path": "data/section.xyz"},
                 "ui": {"x": 10, "y": 20, "collapsed": False}},
        "trend": {"type": "method.trend", "params": {"radius": 0.08},
                  "inputs": {"points": "load.points"}},
        "spline": {"type": "fit.bspline", "inputs": {"points": "trend.skeleton"}}}}


def write_section(folder: Path, n: int = 400, seed: int = 0) -> Path:
    """A noisy open arc of ``n`` points (radius 1 m, σ = 1 cm), as an .xyz file."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.2, np.pi - 0.2, n))
    xy = np.column_stack([np.cos(t), np.sin(t)]) + rng.normal(0, 0.01, (n, 2))
    path = folder / "data" / "section.xyz"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, xy)
    return path


def make_served(tmp_path: Path) -> Path:
    """A served folder holding data/section.xyz and graphs/section.json."""
    root = tmp_path / "root"
    write_section(root)
    (root / "graphs").mkdir()
    doc = section_graph()
    doc["nodes"]["load"]["params"]["path"] = "../data/section.xyz"
    (root / "graphs" / "section.json").write_text(json.dumps(doc, indent=2))
    return root


def client(root: Path, graph: str | None = "graphs/section.json", *,
           raise_server_exceptions: bool = True, **kw: Any) -> TestClient:
    """A test client of an app serving ``root`` (``graph`` inside it), sending the token."""
    app = create_app(root=root, graph=root / graph if graph else None, token=TOKEN,
                     cache_dir=root.parent / "cache", debounce=kw.pop("debounce", 0.02), **kw)
    return TestClient(app, base_url=BASE, headers={"Authorization": f"Bearer {TOKEN}"},
                      raise_server_exceptions=raise_server_exceptions)
