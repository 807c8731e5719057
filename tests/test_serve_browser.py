"""The canvas of ``curveflow serve`` in a real headless Chromium (Debian's
/usr/bin/chromium driven by Playwright).

The graph is the HBIM vault demo, graphs/hbim/vault_synthetic.json, with smaller
numbers so a solve takes seconds, not minutes (as ``--set`` would give them):
``scan.n=250000``, ``sections.count=3``, ``sections.spacing=4``,
``sections.thickness=0.15``; everything else, node ids and wiring included, is the
shipped file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from browser import CHROMIUM, chromium, serve, wait_until

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "graphs" / "hbim" / "vault_synthetic.json"
SMALLER = {"scan": {"n": 250_000}, "sections": {"count": 3, "spacing": 4, "thickness": 0.15}}
SOLVED = ("executed", "cached")

try:
    import playwright.sync_api  # noqa: F401
    missing = None if Path(CHROMIUM).exists() else f"no Chromium at {CHROMIUM}"
except ImportError:
    missing = "the playwright package is not installed"
if missing:
    if os.environ.get("CI"):
        raise RuntimeError(f"browser tests cannot run in CI: {missing} (see .ci/run)")
    pytest.skip(missing, allow_module_level=True)

from curveflow.serve.static import StaticBundle  # noqa: E402

if not StaticBundle.present():
    if os.environ.get("CI"):
        raise RuntimeError("the canvas bundle is not built (src/serve/static)")
    pytest.skip("the canvas bundle is not built (npm ci && npm run build in web/)",
                allow_module_level=True)


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """``curveflow serve`` on the smaller vault demo inside a fresh --root."""
    root = tmp_path_factory.mktemp("root")
    graph = root / "graphs" / "hbim" / DEMO.name
    graph.parent.mkdir(parents=True)
    doc = json.loads(DEMO.read_text())
    for node, params in SMALLER.items():
        doc["nodes"][node]["params"].update(params)
    graph.write_text(json.dumps(doc, indent=2) + "\n")
    with serve(graph, root, tmp_path_factory.mktemp("cache")) as url:
        yield {"url": url, "graph": graph, "doc": doc, "root": root}


@pytest.fixture
def page(served: dict[str, Any]) -> Iterator[Any]:
    with chromium() as p:
        errors: list[str] = []
        p.on("pageerror", lambda e: errors.append(str(e)))
        p.goto(served["url"])
        p.wait_for_selector(".react-flow__node[data-id='figure']")
        yield p
        assert not errors, errors


def statuses(page: Any) -> dict[str, str]:
    return page.eval_on_selector_all(
        ".react-flow__node .node", "els => Object.fromEntries(els.map(e => "
                                   "[e.dataset.node, e.dataset.status]))")


def settled(page: Any) -> dict[str, str] | None:
    s = statuses(page)
    return s if s and all(v in SOLVED for v in s.values()) else None


def handle(page: Any, node: str, port: str, side: str) -> Any:
    return page.locator(f".react-flow__node[data-id='{node}'] .port-{side}[data-port='{port}'] "
                        ".react-flow__handle")


def drag(page: Any, start: Any, end: Any) -> None:
    a, b = start.bounding_box(), end.bounding_box()
    page.mouse.move(a["x"] + a["width"] / 2, a["y"] + a["height"] / 2)
    page.mouse.down()
    page.mouse.move((a["x"] + b["x"]) / 2, (a["y"] + b["y"]) / 2, steps=5)
    page.mouse.move(b["x"] + b["width"] / 2, b["y"] + b["height"] / 2, steps=5)
    page.mouse.up()


def descendants(doc: dict[str, Any], node: str) -> set[str]:
    """``node`` and every node wired (transitively) from it."""
    out, grew = {node}, True
    while grew:
        grew = False
        for n, d in doc["nodes"].items():
            refs = [r for v in (d.get("inputs") or {}).values()
                    for r in (v if isinstance(v, list) else [v])]
            if n not in out and any(r.split(".")[0] in out for r in refs):
                out.add(n)
                grew = True
    return out


def without_ui(doc: dict[str, Any]) -> dict[str, Any]:
    return {**doc, "nodes": {k: {f: v for f, v in d.items() if f != "ui"}
                             for k, d in doc["nodes"].items()}}


def test_the_vault_demo_is_drawn_laid_out_and_solved(page: Any, served: dict[str, Any]
                                                    ) -> None:
    doc = served["doc"]
    ids = page.eval_on_selector_all(".react-flow__node", "els => els.map(e => e.dataset.id)")
    assert sorted(ids) == sorted(doc["nodes"])
    for node_id, decl in doc["nodes"].items():
        box = page.locator(f".react-flow__node[data-id='{node_id}']")
        assert box.locator(".node-type").inner_text() == decl["type"]
    wires = sum(len(v if isinstance(v, list) else [v]) for d in doc["nodes"].values()
                for v in (d.get("inputs") or {}).values())
    assert page.locator(".react-flow__edge").count() == wires
    # laid out left to right: no two boxes overlap, every wire runs rightwards
    boxes = {i: page.locator(f".react-flow__node[data-id='{i}']").bounding_box() for i in ids}
    for a in ids:
        for b in ids:
            if a < b:
                p, q = boxes[a], boxes[b]
                assert (p["x"] + p["width"] <= q["x"] or q["x"] + q["width"] <= p["x"] or
                        p["y"] + p["height"] <= q["y"] or q["y"] + q["height"] <= p["y"]), (a, b)
    for node_id, decl in doc["nodes"].items():
        for ref in (decl.get("inputs") or {}).values():
            for r in ref if isinstance(ref, list) else [ref]:
                src = r.split(".")[0]
                assert boxes[src]["x"] + boxes[src]["width"] < boxes[node_id]["x"], (src, node_id)
    assert wait_until(lambda: settled(page), 240)
    assert page.locator(".react-flow__node[data-id='trend'] .seconds").inner_text()


def test_a_slider_re_solves_only_downstream_and_the_preview_follows(page: Any,
                                                                   served: dict[str, Any]
                                                                   ) -> None:
    wait_until(lambda: settled(page), 240)
    page.click(".react-flow__node[data-id='trend'] .node-head")
    page.select_option("select[aria-label='output port']", "points")
    stamp = wait_until(lambda: page.get_attribute(".preview", "data-stamp"), 60)
    before = page.locator(".viewport canvas").screenshot()
    radius = page.locator("[data-param='radius'] .number-box")
    old = float(radius.input_value())
    page.locator("[data-param='radius'] input[type=range]").focus()
    for _ in range(25):  # 25 steps of the slider's keyboard step
        page.keyboard.press("ArrowRight")
    assert float(radius.input_value()) > old
    wait_until(lambda: statuses(page)["trend"] not in SOLVED, 10)
    after = wait_until(lambda: settled(page), 240)
    downstream = descendants(served["doc"], "trend")
    assert {n for n, s in after.items() if s == "executed"} == downstream, after
    assert {n for n, s in after.items() if s == "cached"} == set(after) - downstream
    wait_until(lambda: page.get_attribute(".preview", "data-stamp") not in ("", stamp), 60)
    assert page.locator(".viewport canvas").screenshot() != before
    # undo puts the radius back (and the cache answers at once)
    page.click(".react-flow__pane", position={"x": 20, "y": 20})
    page.keyboard.press("Control+z")
    wait_until(lambda: statuses(page)["trend"] == "cached" and settled(page), 120)


def test_an_incompatible_wire_is_refused_with_the_engines_words(page: Any,
                                                                served: dict[str, Any]
                                                                ) -> None:
    edges = page.locator(".react-flow__edge").count()
    drag(page, handle(page, "sections", "labels", "out"), handle(page, "trend", "points", "in"))
    toast = page.wait_for_selector(".toast-refused", timeout=15000)
    assert toast.inner_text() == ("nodes.trend.inputs.points: type mismatch: expects Points, "
                                  "got Text from sections.labels")
    assert page.locator(".react-flow__edge").count() == edges
    assert json.loads(served["graph"].read_text())["nodes"]["trend"]["inputs"] == \
        {"points": "sections.sections"}


def test_save_and_reload_give_the_same_graph_file(page: Any, served: dict[str, Any]) -> None:
    path = served["graph"]
    original = json.loads(path.read_text())
    head = page.locator(".react-flow__node[data-id='figure'] .node-head").bounding_box()
    page.mouse.move(head["x"] + 30, head["y"] + 10)
    page.mouse.down()
    page.mouse.move(head["x"] + 70, head["y"] + 80, steps=6)
    page.mouse.up()
    page.click("button:has-text('Save')")
    page.wait_for_selector(".toast:has-text('saved')", timeout=15000)
    saved = json.loads(path.read_text())
    assert without_ui(saved) == without_ui(original), "nothing but ui changes"
    assert all({"x", "y"} <= set(d["ui"]) for d in saved["nodes"].values())
    text = path.read_text()
    page.reload()
    page.wait_for_selector(".react-flow__node[data-id='figure']")
    page.click("button:has-text('Save')")
    page.wait_for_selector(".toast:has-text('saved')", timeout=15000)
    assert path.read_text() == text
