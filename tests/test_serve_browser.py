"""The canvas of ``curveflow serve`` in a real headless Chromium (Debian's
/usr/bin/chromium driven by Playwright).

One server and one browser serve every test (starting either costs seconds); each test
opens its graph afresh through the API, as a script would, and loads the page.

- The HBIM vault demo, graphs/hbim/vault_synthetic.json, with smaller numbers so a solve
  takes seconds, not minutes (as ``--set`` would give them): ``scan.n=250000`` (still
  more than the 200,000 points a preview sends), ``sections.count=3``,
  ``sections.spacing=4``, ``sections.thickness=0.15``; everything else, node ids and
  wiring included, is the shipped file.
- ``graphs/small.json`` (:data:`SMALL`): a 400-point synthetic cloud through Trend and
  a B-spline into metrics, a table and a report, plus a node whose file does not parse
  (it fails) and a reader of ``data/arc.csv`` for the file picker; it solves in a
  second or two.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from browser import CHROMIUM, Api, chromium, serve, wait_until

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "graphs" / "hbim" / "vault_synthetic.json"
VAULT = f"graphs/hbim/{DEMO.name}"
SMALLER = {"scan": {"n": 250_000}, "sections": {"count": 3, "spacing": 4, "thickness": 0.15}}
SOLVED = ("executed", "cached")
SMALL = {"curveflow": 1, "name": "canvas-test", "nodes": {
    "cloud": {"type": "synth.cloud", "params": {"kind": "open", "dim": 2, "n": 400,
                                                "noise": 0.01, "ordered": False, "seed": 3}},
    "trend": {"type": "method.trend", "inputs": {"points": "cloud.points"}},
    "curves": {"type": "fit.bspline", "inputs": {"points": "trend.skeleton"}},
    "dev": {"type": "eval.deviation", "params": {"method": "trend"},
            "inputs": {"result": "curves.skeleton", "reference": "cloud.reference",
                       "input": "cloud.points"}},
    "table": {"type": "eval.table", "inputs": {"metrics": ["dev.metrics"]}},
    "info": {"type": "analyze.cloud", "inputs": {"points": "cloud.points"}},
    "crop": {"type": "preprocess.crop", "params": {"min": [-10, -10], "max": [10, 10]},
             "inputs": {"points": "cloud.points"}},
    "bad": {"type": "io.read_points", "params": {"path": "../data/bad.csv"}},
    "load": {"type": "io.read_points", "params": {"path": "../data/arc.csv"}},
}}
OTHER = {"curveflow": 1, "name": "other", "nodes": {
    "number": {"type": "value.number", "params": {"value": 2}},
    "add": {"type": "value.add", "params": {"amount": 1}, "inputs": {"value": "number.value"}},
}}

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


class Served:
    """The running server: its URL, --root, API and the pristine graph files."""

    def __init__(self, url: str, root: Path, files: dict[str, dict[str, Any]]) -> None:
        self.url, self.root, self.files = url, root, files
        self.api = Api(url)

    def graph(self) -> dict[str, Any]:
        return self.api("GET", "graph")["graph"]

    def state(self) -> dict[str, Any]:
        return self.api("GET", "state")["nodes"]

    def reset(self, rel: str) -> None:
        """Write ``rel`` as it was and open it."""
        (self.root / rel).write_text(json.dumps(self.files[rel], indent=2) + "\n")
        self.api("POST", "open", {"path": rel})


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    """``curveflow serve`` on the smaller vault demo inside a fresh --root, which also
    holds graphs/small.json, graphs/other.json, a file that is not JSON and data/."""
    root = tmp_path_factory.mktemp("root")
    vault = json.loads(DEMO.read_text())
    for node, params in SMALLER.items():
        vault["nodes"][node]["params"].update(params)
    files = {VAULT: vault, "graphs/small.json": SMALL, "graphs/other.json": OTHER}
    (root / "graphs" / "hbim").mkdir(parents=True)
    for rel, doc in files.items():
        (root / rel).write_text(json.dumps(doc, indent=2) + "\n")
    (root / "graphs" / "broken.json").write_text('{"curveflow": 1,\n  "nodes": {,}}\n')
    (root / "data").mkdir()
    rng = np.random.default_rng(1)
    for name, (a, b) in {"arc.csv": (1, 1), "ellipse.csv": (2, 1)}.items():
        t = np.linspace(0, np.pi, 300)
        xy = np.c_[a * np.cos(t), b * np.sin(t)] + rng.normal(0, 0.01, (300, 2))
        np.savetxt(root / "data" / name, xy, delimiter=",", header="x,y", comments="")
    (root / "data" / "bad.csv").write_text("x,y\n1,2\nfoo,bar\n")
    with serve(root / VAULT, root, tmp_path_factory.mktemp("cache")) as url:
        yield Served(url, root, files)


@pytest.fixture(scope="module")
def browser() -> Iterator[dict[str, Any]]:
    """One Chromium page for the whole module, with the page errors it saw."""
    with chromium() as p:
        errors: list[str] = []
        p.on("pageerror", lambda e: errors.append(str(e)))
        yield {"page": p, "errors": errors}


def load(served: Served, browser: dict[str, Any], rel: str, first: str) -> Any:
    """Open ``rel`` afresh on the server and show it in the page."""
    page = browser["page"]
    page.goto("about:blank")  # the last test's page sends nothing more
    browser["errors"].clear()
    served.reset(rel)
    page.goto(served.url)
    page.wait_for_selector(f".react-flow__node[data-id='{first}']")
    return page


@pytest.fixture
def page(served: Served, browser: dict[str, Any]) -> Iterator[Any]:
    """The page showing the vault demo."""
    yield load(served, browser, VAULT, "figure")
    assert not browser["errors"], browser["errors"]


@pytest.fixture
def small(served: Served, browser: dict[str, Any]) -> Iterator[Any]:
    """The page showing graphs/small.json, solved (its ``bad`` node failed)."""
    p = load(served, browser, "graphs/small.json", "load")
    wait_until(lambda: small_solved(p), 120)
    yield p
    assert not browser["errors"], browser["errors"]


# -- reading the page --------------------------------------------------------------------

def statuses(page: Any) -> dict[str, str]:
    return page.eval_on_selector_all(
        ".react-flow__node .node", "els => Object.fromEntries(els.map(e => "
                                   "[e.dataset.node, e.dataset.status]))")


def settled(page: Any) -> dict[str, str] | None:
    s = statuses(page)
    return s if s and all(v in SOLVED for v in s.values()) else None


def small_solved(page: Any) -> dict[str, str] | None:
    s = statuses(page)
    ok = s and s.get("bad") == "failed" and all(
        v in SOLVED for k, v in s.items() if k != "bad")
    return s if ok else None


def node(page: Any, node_id: str) -> Any:
    return page.locator(f".react-flow__node[data-id='{node_id}']")


def select(page: Any, node_id: str, **kw: Any) -> None:
    node(page, node_id).locator(".node-head").click(**kw)
    if not kw:
        page.wait_for_selector(f".params[data-node='{node_id}']")


def field(page: Any, name: str) -> Any:
    return page.locator(f".params [data-param='{name}']")


def handle(page: Any, node_id: str, port: str, side: str) -> Any:
    return node(page, node_id).locator(f".port-{side}[data-port='{port}'] .react-flow__handle")


def drag(page: Any, start: Any, end: Any) -> None:
    a, b = start.bounding_box(), end.bounding_box()
    page.mouse.move(a["x"] + a["width"] / 2, a["y"] + a["height"] / 2)
    page.mouse.down()
    page.mouse.move((a["x"] + b["x"]) / 2, (a["y"] + b["y"]) / 2, steps=5)
    page.mouse.move(b["x"] + b["width"] / 2, b["y"] + b["height"] / 2, steps=5)
    page.mouse.up()


def pane_key(page: Any, keys: str) -> None:
    """Press ``keys`` with the focus on the canvas (not in a field)."""
    page.click(".react-flow__pane", position={"x": 15, "y": 15})
    page.keyboard.press(keys)


def zoom(page: Any) -> float:
    transform = page.get_attribute(".react-flow__viewport", "style") or ""
    return float(re.search(r"scale\(([\d.]+)\)", transform).group(1))


def drawn(page: Any, timeout: float = 60) -> bytes:
    """The preview's picture once it is complete (no chunk still being drawn)."""
    def still() -> str | None:
        a = page.get_attribute(".viewport", "data-drawn")
        time.sleep(0.4)
        b = page.get_attribute(".viewport", "data-drawn")
        return a if a and a == b else None
    wait_until(still, timeout)
    return page.locator(".viewport canvas").screenshot()


def preview_ready(page: Any, node_id: str, old: str | None = None) -> str:
    """Wait for the preview of ``node_id`` to show a value (another than ``old``)."""
    def stamp() -> str | None:
        if page.get_attribute(".preview", "data-preview") != node_id:
            return None
        s = page.get_attribute(".preview", "data-stamp")
        return s if s and s != old else None
    return wait_until(stamp, 60)


def descendants(doc: dict[str, Any], node_id: str) -> set[str]:
    """``node_id`` and every node wired (transitively) from it."""
    out, grew = {node_id}, True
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


def overlap(p: dict[str, float], q: dict[str, float]) -> bool:
    return not (p["x"] + p["width"] <= q["x"] or q["x"] + q["width"] <= p["x"] or
                p["y"] + p["height"] <= q["y"] or q["y"] + q["height"] <= p["y"])


# -- the vault demo ------------------------------------------------------------------------

def test_the_vault_demo_is_drawn_laid_out_and_solved(page: Any, served: Served) -> None:
    doc = served.files[VAULT]
    ids = page.eval_on_selector_all(".react-flow__node", "els => els.map(e => e.dataset.id)")
    assert sorted(ids) == sorted(doc["nodes"])
    for node_id, decl in doc["nodes"].items():
        assert node(page, node_id).locator(".node-type").inner_text() == decl["type"]
    wires = sum(len(v if isinstance(v, list) else [v]) for d in doc["nodes"].values()
                for v in (d.get("inputs") or {}).values())
    assert page.locator(".react-flow__edge").count() == wires
    # laid out left to right: no two boxes overlap, every wire runs rightwards, and each
    # box has the size of the server's layout (the picture `curveflow graph` draws)
    boxes = {i: node(page, i).bounding_box() for i in ids}
    for a in ids:
        for b in ids:
            assert a >= b or not overlap(boxes[a], boxes[b]), (a, b)
    for node_id, decl in doc["nodes"].items():
        for ref in (decl.get("inputs") or {}).values():
            for r in ref if isinstance(ref, list) else [ref]:
                src = r.split(".")[0]
                assert boxes[src]["x"] + boxes[src]["width"] < boxes[node_id]["x"], (src, node_id)
    layout, z = served.api("GET", "layout")["nodes"], zoom(page)
    for i in ids:
        assert boxes[i]["height"] == pytest.approx(layout[i]["height"] * z, abs=0.5), i
    assert wait_until(lambda: settled(page), 240)
    assert node(page, "trend").locator(".seconds").inner_text()
    assert page.title() == f"{VAULT} · curveflow", "a graph opens clean (not ● modified)"


def test_a_slider_re_solves_only_downstream_and_the_preview_follows(page: Any,
                                                                   served: Served) -> None:
    wait_until(lambda: settled(page), 240)
    select(page, "trend")
    page.select_option("select[aria-label='output port']", "points")
    stamp = preview_ready(page, "trend")
    before = drawn(page)
    radius = field(page, "radius").locator(".number-box")
    old = float(radius.input_value())
    field(page, "radius").locator("input[type=range]").focus()
    for _ in range(25):  # 25 steps of the slider's keyboard step
        page.keyboard.press("ArrowRight")
    assert float(radius.input_value()) > old
    wait_until(lambda: statuses(page)["trend"] not in SOLVED, 10)
    after = wait_until(lambda: settled(page), 240)
    downstream = descendants(served.files[VAULT], "trend")
    assert {n for n, s in after.items() if s == "executed"} == downstream, after
    assert {n for n, s in after.items() if s == "cached"} == set(after) - downstream
    preview_ready(page, "trend", stamp)
    assert drawn(page) != before
    # the 25 steps are one undo step, even with the focus still on the slider; the cache
    # answers at once
    page.keyboard.press("Control+z")
    wait_until(lambda: served.graph()["nodes"]["trend"]["params"]["radius"] == old, 10)
    wait_until(lambda: statuses(page)["trend"] == "cached" and settled(page), 120)


def test_an_incompatible_wire_is_refused_with_the_engines_words(page: Any,
                                                                served: Served) -> None:
    edges = page.locator(".react-flow__edge").count()
    drag(page, handle(page, "sections", "labels", "out"), handle(page, "trend", "points", "in"))
    toast = page.wait_for_selector(".toast-refused", timeout=15000)
    assert toast.inner_text() == ("nodes.trend.inputs.points: type mismatch: expects Points, "
                                  "got Text from sections.labels")
    assert page.locator(".react-flow__edge").count() == edges
    assert served.graph()["nodes"]["trend"]["inputs"] == {"points": "sections.sections"}


def test_save_and_reload_give_the_same_graph_file(page: Any, served: Served) -> None:
    path = served.root / VAULT
    original = json.loads(path.read_text())
    head = node(page, "figure").locator(".node-head").bounding_box()
    page.mouse.move(head["x"] + 30, head["y"] + 10)
    page.mouse.down()
    page.mouse.move(head["x"] + 70, head["y"] + 80, steps=6)
    page.mouse.up()
    assert page.title().startswith("● ")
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


def test_a_list_output_is_previewed_item_by_item(page: Any, served: Served) -> None:
    wait_until(lambda: settled(page), 240)
    select(page, "sections")
    chooser = page.locator("select[aria-label='list item']")
    items = SMALLER["sections"]["count"]
    counts = [served.api("GET", f"value/sections/sections?item={i}&max_points=1")["value"]
              ["count"] for i in range(items)]
    pictures = []
    stamp = None
    for i in range(items):
        if i:
            page.click("button[aria-label='next item']")
        stamp = preview_ready(page, "sections", stamp)
        assert chooser.input_value() == str(i)
        assert chooser.locator("option:checked").inner_text() == f"item {i + 1} / {items}"
        assert page.locator(".preview-info").inner_text() == f"{counts[i]:,} points"
        pictures.append(drawn(page))
    assert len(set(pictures)) == items, "each section looks different"
    assert page.locator("button[aria-label='next item']").is_disabled()
    chooser.select_option("0")
    preview_ready(page, "sections", stamp)
    assert page.locator("button[aria-label='previous item']").is_disabled()
    assert drawn(page) == pictures[0]


def test_a_large_cloud_is_decimated_with_its_true_count_and_orbits_pans_zooms_in_3d(
        page: Any, served: Served) -> None:
    wait_until(lambda: settled(page), 240)
    select(page, "scan")
    preview_ready(page, "scan")
    count = served.api("GET", "value/scan/points?max_points=1")["value"]["count"]
    assert count == SMALLER["scan"]["n"] > 200_000
    assert page.locator(".preview-info").inner_text() == f"{count:,} points (200,000 shown)"
    assert "orbit" in page.locator(".viewer-scale").inner_text()
    view = page.locator(".viewport").bounding_box()
    cx, cy = view["x"] + view["width"] / 2, view["y"] + view["height"] / 2
    first = picture = drawn(page)
    for button in ("left", "right"):  # orbit, then pan
        page.mouse.move(cx, cy)
        page.mouse.down(button=button)
        page.mouse.move(cx + 60, cy + 25, steps=4)
        page.mouse.up(button=button)
        moved = drawn(page)
        assert moved != picture, button
        picture = moved
    page.mouse.move(cx, cy)
    page.mouse.wheel(0, -400)  # zoom in
    wait_until(lambda: drawn(page) != picture, 20)
    page.click("button.fit")
    wait_until(lambda: drawn(page) == first, 20)


def test_the_progress_bar_follows_the_engines_progress_events(page: Any,
                                                              served: Served) -> None:
    wait_until(lambda: settled(page), 240)
    # every state the bar takes, recorded in the page as it happens
    page.evaluate("""() => {
      const bar = document.querySelector('.progress');
      window.seen = [];
      new MutationObserver(() => window.seen.push([+bar.getAttribute('aria-valuenow'),
                                                   bar.textContent]))
        .observe(bar, {attributes: true, childList: true, subtree: true, characterData: true});
    }""")
    select(page, "sections")
    box = field(page, "thickness").locator(".number-box")
    box.fill("0.16")
    box.press("Enter")
    wait_until(lambda: statuses(page)["sections"] not in SOLVED, 10)
    wait_until(lambda: settled(page), 240)
    seen = page.evaluate("window.seen")
    total = len(served.files[VAULT]["nodes"])  # the plan: every node, cached ones too
    mid = [(v, t) for v, t in seen if 0 < v < 100]
    assert mid, seen
    assert [v for v, _ in mid] == sorted(v for v, _ in mid), f"the bar went back: {mid}"
    counted = [(v, int(m.group(1))) for v, t in mid
               if (m := re.search(rf"\b(\d+)/{total} nodes", t))]
    assert counted and len(counted) == len(mid), mid
    assert any(0 < k < total for _, k in counted), counted
    for v, k in counted:  # the percentage agrees with the engine's count of nodes done
        assert k / total - 0.01 <= v / 100 <= (k + 1) / total + 0.01, (v, k)
    assert page.locator(".progress > span").inner_text() == "", "cleared after the run"
    pane_key(page, "Control+z")
    wait_until(lambda: served.graph()["nodes"]["sections"]["params"]["thickness"] == 0.15, 10)


# -- the small graph -------------------------------------------------------------------------

def test_the_palette_finds_types_and_adds_them_by_double_click_and_by_drag(
        small: Any, served: Served) -> None:
    page = small
    catalogue = {s["type"]: s for s in served.api("GET", "nodes")}
    assert page.locator(".palette-item").count() == len(catalogue)
    search = page.locator(".palette-search")
    for words in ("downsample", "number slider", "rhino"):
        search.fill(words)
        shown = page.eval_on_selector_all(".palette-item", "els => els.map(e => e.dataset.type)")
        assert shown and len(shown) < len(catalogue), words
        assert all(all(w in f"{t} {catalogue[t]['doc']}".lower() for w in words.split())
                   for t in shown), (words, shown)
    assert shown == ["export.3dm"]
    search.fill("zzz no such node")
    assert page.locator(".palette-item").count() == 0
    assert page.locator(".palette-list").inner_text().startswith("No node type matches")
    # double-click adds a node with a fresh id; it is sent and solved
    search.fill("number slider")
    page.dblclick(".palette-item[data-type='value.number']")
    wait_until(lambda: served.graph()["nodes"].get("number", {}).get("type") == "value.number", 10)
    wait_until(lambda: statuses(page).get("number") == "executed", 30)
    # drag from the palette onto the canvas: the box lands where it was dropped
    search.fill("series")
    pane = page.locator(".react-flow__pane").bounding_box()
    page.drag_and_drop(".palette-item[data-type='value.series']", ".react-flow__pane",
                       target_position={"x": 120, "y": pane["height"] - 120})
    box = wait_until(lambda: node(page, "series").count() and node(page, "series").bounding_box())
    assert box["x"] == pytest.approx(pane["x"] + 120, abs=2)
    assert box["y"] == pytest.approx(pane["y"] + pane["height"] - 120, abs=2)
    wait_until(lambda: "series" in served.graph()["nodes"], 10)


def test_select_copy_paste_delete_undo_and_redo(small: Any, served: Served) -> None:
    page = small
    original = served.graph()
    edges = page.locator(".react-flow__edge").count()
    # multi-select with Ctrl+click, copy, paste: copies with the wire between them
    select(page, "trend")
    select(page, "curves", modifiers=["Control"])
    picked = page.eval_on_selector_all(".node.selected", "els => els.map(e => e.dataset.node)")
    assert sorted(picked) == ["curves", "trend"]
    page.keyboard.press("Control+c")
    page.keyboard.press("Control+v")
    nodes = wait_until(lambda: "curves_2" in (g := served.graph()["nodes"]) and g, 10)
    assert nodes["curves_2"]["inputs"] == {"points": "trend_2.skeleton"}
    assert "inputs" not in nodes["trend_2"], "the wire from outside the copy is not copied"
    for i in ("trend", "curves"):
        assert nodes[f"{i}_2"]["ui"] == {"x": nodes[i]["ui"]["x"] + 40,
                                         "y": nodes[i]["ui"]["y"] + 40}
    assert sorted(page.eval_on_selector_all(".node.selected", "els => els.map(e => "
                                            "e.dataset.node)")) == ["curves_2", "trend_2"]
    assert page.locator(".react-flow__edge").count() == edges + 1
    # Delete removes what is selected; undo and redo walk the history both ways
    page.keyboard.press("Delete")
    wait_until(lambda: "trend_2" not in served.graph()["nodes"], 10)
    assert page.locator(".react-flow__node").count() == len(original["nodes"])
    for keys, present in (("Control+z", True), ("Control+Shift+z", False),
                          ("Control+z", True), ("Control+y", False)):
        page.keyboard.press(keys)
        wait_until(lambda p=present: ("trend_2" in served.graph()["nodes"]) == p, 10)
        assert (node(page, "trend_2").count() == 1) == present, keys
    # a deleted node takes its wires with it; undo gives the very same graph back
    select(page, "dev")
    page.keyboard.press("Delete")
    nodes = wait_until(lambda: "dev" not in (g := served.graph()["nodes"]) and g, 10)
    assert "inputs" not in nodes["table"]
    assert page.locator(".react-flow__edge").count() == edges - 4
    # a wire alone: click it, Delete
    wire = page.locator(".react-flow__edge[data-id^='cloud.points->info.points']")
    mid = wire.evaluate("""g => { const p = g.querySelector('path'); const m =
        p.getPointAtLength(p.getTotalLength() / 2).matrixTransform(p.getScreenCTM());
        return [m.x, m.y]; }""")
    page.mouse.click(*mid)
    page.keyboard.press("Delete")
    wait_until(lambda: "inputs" not in served.graph()["nodes"]["info"], 10)
    page.keyboard.press("Control+z")
    page.keyboard.press("Control+z")
    wait_until(lambda: without_ui(served.graph()) == without_ui(original), 10)
    # box selection: Shift-drag around dev and table
    pane_key(page, "Escape")
    a, b = node(page, "dev").bounding_box(), node(page, "table").bounding_box()
    page.keyboard.down("Shift")
    page.mouse.move(a["x"] - 12, min(a["y"], b["y"]) - 12)
    page.mouse.down()
    page.mouse.move(b["x"] + b["width"] + 12, max(a["y"] + a["height"], b["y"] + b["height"]) + 12,
                    steps=8)
    page.mouse.up()
    page.keyboard.up("Shift")
    picked = page.eval_on_selector_all(".node.selected", "els => els.map(e => e.dataset.node)")
    assert sorted(picked) == ["dev", "table"]


def test_ctrl_z_in_a_text_field_is_the_browsers_and_a_commit_is_one_graph_step(
        small: Any, served: Served) -> None:
    page = small
    select(page, "cloud")
    field(page, "ordered").locator("input[type=checkbox]").click()
    wait_until(lambda: served.graph()["nodes"]["cloud"]["params"]["ordered"] is True, 10)
    select(page, "dev")
    box = field(page, "method").locator("input[type=text]")
    box.click()
    box.press("End")
    page.keyboard.type("_x")
    assert box.input_value() == "trend_x"
    page.keyboard.press("Control+z")  # the browser's undo of the typing, not the graph's
    assert box.input_value() == "trend"
    page.keyboard.press("Backspace")  # deletes a character, never the node
    assert box.input_value() == "tren"
    time.sleep(0.5)
    doc = served.graph()["nodes"]
    assert doc["cloud"]["params"]["ordered"] is True and doc["dev"]["params"]["method"] == "trend"
    assert node(page, "dev").count() == 1
    page.keyboard.type("d_y")
    box.press("Enter")
    wait_until(lambda: served.graph()["nodes"]["dev"]["params"]["method"] == "trend_y", 10)
    # once committed, the field edit is one step of the graph's undo
    pane_key(page, "Control+z")
    wait_until(lambda: served.graph()["nodes"]["dev"]["params"]["method"] == "trend", 10)
    assert served.graph()["nodes"]["cloud"]["params"]["ordered"] is True
    page.keyboard.press("Control+z")
    wait_until(lambda: served.graph()["nodes"]["cloud"]["params"]["ordered"] is False, 10)


def test_drop_downs_and_toggles_set_typed_params(small: Any, served: Served) -> None:
    page = small
    select(page, "cloud")
    kind = field(page, "kind").locator("select")
    assert kind.input_value() == '"open"'
    options = kind.locator("option").all_inner_texts()
    assert options == ["open", "closed", "smooth_joints", "branching", "angular",
                       "variable_density"]
    kind.select_option(label="closed")
    field(page, "dim").locator("select").select_option(label="3")
    toggle = field(page, "ordered")
    assert toggle.locator(".toggle").inner_text() == "off"
    toggle.locator("input[type=checkbox]").click()
    assert toggle.locator(".toggle").inner_text() == "on"
    wait_until(lambda: served.graph()["nodes"]["cloud"]["params"] == {
        "kind": "closed", "dim": 3, "n": 400, "noise": 0.01, "ordered": True, "seed": 3}, 10)
    # a nullable flag: "auto" (null) until unticked, then a real false, then true
    select(page, "curves")
    closed = field(page, "closed")
    assert closed.locator(".auto input").is_checked()
    closed.locator(".auto input").click()
    wait_until(lambda: served.graph()["nodes"]["curves"].get("params") == {"closed": False}, 10)
    closed.locator(".toggle input").click()
    wait_until(lambda: served.graph()["nodes"]["curves"].get("params") == {"closed": True}, 10)
    assert served.api("GET", "graph")["problems"] == []
    # and the engine took them: a closed 3D cloud
    wait_until(lambda: not (st := served.api("GET", "state"))["running"] and
               st["nodes"]["cloud"]["status"] in SOLVED, 60)
    cloud = served.api("GET", "value/cloud/reference")["value"]
    assert cloud["dim"] == 3 and not cloud["ends"], "closed: a loop has no free ends"


def curveflow_validate(served: Served, doc: dict[str, Any]) -> set[str]:
    """The problem lines ``curveflow validate`` prints for ``doc`` (saved beside the
    graph, so its relative paths mean the same)."""
    path = served.root / "graphs" / "validate-me.json"
    path.write_text(json.dumps(doc))
    out = subprocess.run([sys.executable, "-m", "curveflow.cli", "validate", str(path)],
                         capture_output=True, text=True)
    path.unlink()
    assert out.returncode == 2, out
    return {line.strip() for line in (out.stdout + out.stderr).splitlines()
            if line.strip().startswith("nodes.")}


def test_json_fields_are_checked_and_problems_show_on_field_and_node(small: Any,
                                                                     served: Served) -> None:
    page = small
    select(page, "crop")
    box = field(page, "min").locator("textarea")
    box.fill("[-10, ")
    box.press("Enter")
    assert field(page, "min").locator(".field-error").inner_text().startswith("not valid JSON")
    time.sleep(0.4)
    assert served.graph()["nodes"]["crop"]["params"]["min"] == [-10, -10], "never sent"
    box.fill('[-10, "a"]')
    box.press("Enter")
    view = wait_until(lambda: (v := served.api("GET", "graph"))["problems"] and v, 10)
    problems = view["problems"]
    assert [p["where"] for p in problems] == ["nodes.crop.params.min.1"]
    assert {f"{p['where']}: {p['message']}" for p in problems} == \
        curveflow_validate(served, view["graph"])
    message = problems[0]["message"]
    err = wait_until(lambda: field(page, "min").locator("[role=alert]").all_inner_texts(), 10)
    assert err == [message], "the field shows the engine's words"
    box_node = node(page, "crop")
    assert box_node.locator(".node").get_attribute("class").split().count("has-error") == 1
    badge = box_node.locator(".node-error")
    assert badge.get_attribute("title") == f"nodes.crop.params.min.1: {message}"
    assert badge.inner_text() == f"⚠ params.min.1: {message}"
    assert f"nodes.crop.params.min.1: {message}" in page.locator(".problems").inner_text()
    assert statuses(page)["crop"] == "invalid"
    # a dict field: a valid mapping is sent as an object, a bad one is refused on the field
    select(page, "load")
    cols = field(page, "columns").locator("textarea")
    cols.fill('{"x": "x", "y": "y"}')
    cols.press("Enter")
    wait_until(lambda: served.graph()["nodes"]["load"]["params"].get("columns") ==
               {"x": "x", "y": "y"}, 10)
    cols.fill('{"x": 1.5}')
    cols.press("Enter")
    problems = wait_until(lambda: [p for p in served.api("GET", "graph")["problems"]
                                   if p["where"].startswith("nodes.load.")], 10)
    shown = wait_until(lambda: field(page, "columns").locator("[role=alert]").all_inner_texts(),
                       10)
    assert shown == [p["message"] for p in problems]
    # fixing both clears every mark
    cols.fill("")
    cols.press("Enter")
    select(page, "crop")
    field(page, "min").locator("textarea").fill("[-10, -10]")
    field(page, "min").locator("textarea").press("Enter")
    wait_until(lambda: served.api("GET", "graph")["problems"] == [], 10)
    wait_until(lambda: page.locator(".problems").count() == 0 and
               node(page, "crop").locator(".node-error").count() == 0, 10)


def test_a_failed_node_shows_its_error_without_growing_over_its_neighbours(
        small: Any, served: Served) -> None:
    page = small
    error = served.state()["bad"]["error"]
    assert "cannot parse" in error
    badge = node(page, "bad").locator(".node-error")
    assert badge.get_attribute("title") == error
    assert badge.inner_text() == f"⚠ {error.splitlines()[0]}"[:len(badge.inner_text())]
    z = zoom(page)
    lay = served.api("POST", "layout", served.graph())["nodes"]
    boxes = {i: node(page, i).bounding_box() for i in lay}
    for i, b in boxes.items():  # every box, failed or not, has its layout size
        assert b["height"] == pytest.approx(lay[i]["height"] * z, abs=0.5), i
    tag = badge.bounding_box()
    assert tag["height"] == pytest.approx(20 * z, abs=0.5), "one line"
    assert not any(overlap(tag, b) for i, b in boxes.items() if i != "bad")
    # the whole text is in the parameter panel
    select(page, "bad")
    assert page.locator(".params .node-failure").inner_text() == error
    assert page.locator(".preview-info").inner_text() == "The node failed: see its error above."


def test_the_file_picker_chooses_inside_the_root_relative_to_the_graph(
        small: Any, served: Served) -> None:
    page = small
    select(page, "load")
    field(page, "path").locator("button:has-text('Browse')").click()
    dialog = page.locator("[role=dialog]")
    # it opens in the folder of the current file, and climbs no higher than the root
    wait_until(lambda: "ellipse.csv" in dialog.locator(".files").inner_text(), 10)
    assert dialog.locator(".crumbs").inner_text().split() == ["root", "/", "data"]
    dialog.locator(".crumbs button:has-text('root')").click()
    wait_until(lambda: "graphs" in dialog.locator(".files").inner_text(), 10)
    assert dialog.locator(".files button").all_inner_texts() == ["📁 data", "📁 graphs"]
    dialog.locator("button:has-text('data')").click()
    dialog.locator("button.file:has-text('ellipse.csv')").click()
    assert page.locator("[role=dialog]").count() == 0
    assert field(page, "path").locator("input[type=text]").input_value() == "../data/ellipse.csv"
    wait_until(lambda: served.graph()["nodes"]["load"]["params"]["path"] ==
               "../data/ellipse.csv", 10)
    # the engine reads that very file: an ellipse twice as wide as the arc
    wait_until(lambda: statuses(page)["load"] == "executed", 60)
    preview_ready(page, "load")
    value = served.api("GET", "value/load/points")["value"]
    assert value["count"] == 300 and value["bounds"]["max"][0] > 1.9
    assert "x -2" in page.locator(".viewer-scale").inner_text()


def test_save_as_download_and_open(small: Any, served: Served, tmp_path: Path) -> None:
    page = small
    page.click("button:has-text('Save as')")
    dialog = page.locator("[role=dialog][aria-label='save as']")
    name = dialog.locator("input[aria-label='file name']")
    assert name.input_value() == "small.json"
    assert dialog.locator(".crumbs").inner_text().split() == ["root", "/", "graphs"]
    name.fill("copy.json")
    name.press("Enter")
    page.wait_for_selector(".toast:has-text('saved graphs/copy.json')", timeout=15000)
    copy = served.root / "graphs" / "copy.json"
    assert without_ui(json.loads(copy.read_text())) == without_ui(SMALL)
    assert page.locator(".toolbar .file").inner_text() == "graphs/copy.json"
    with page.expect_download() as got:
        page.click("button:has-text('Download')")
    assert got.value.suggested_filename == "copy.json"
    got.value.save_as(tmp_path / "down.json")
    assert (tmp_path / "down.json").read_text() == copy.read_text()
    # saving over another file asks first
    page.once("dialog", lambda d: d.accept())
    page.click("button:has-text('Save as')")
    dialog.locator("button.file:has-text('other.json')").click()
    assert name.input_value() == "other.json"
    dialog.locator("button:has-text('Save')").click()
    page.wait_for_selector(".toast:has-text('saved graphs/other.json')", timeout=15000)
    assert without_ui(json.loads((served.root / "graphs/other.json").read_text())) == \
        without_ui(SMALL)
    served.reset("graphs/other.json")
    # Open: a file that is not JSON says where; a graph opens and is drawn
    page.click("button:has-text('Open')")
    dialog = page.locator("[role=dialog][aria-label='open']")
    dialog.locator("button:has-text('graphs')").click()
    dialog.locator("button.file:has-text('broken.json')").click()
    toast = page.wait_for_selector(".toast-error", timeout=15000).inner_text()
    assert toast.startswith("cannot open graphs/broken.json: ") and "::" not in toast, toast
    assert "broken.json:2:13: invalid JSON" in toast, "line and column"
    page.click("button:has-text('Open')")
    dialog.locator("button:has-text('graphs')").click()
    dialog.locator("button.file:has-text('other.json')").click()
    page.wait_for_selector(".react-flow__node[data-id='add']")
    assert sorted(statuses(page)) == ["add", "number"]
    assert page.locator(".toolbar .file").inner_text() == "graphs/other.json"
    wait_until(lambda: settled(page), 30)


def rows(page: Any) -> dict[str, str]:
    return dict(page.eval_on_selector_all(
        ".preview-table tbody tr", "rs => rs.map(r => [...r.cells].map(c => c.innerText))"))


def test_metrics_tables_and_reports_are_tables(small: Any, served: Served) -> None:
    page = small
    select(page, "dev")
    preview_ready(page, "dev")
    metrics = served.api("GET", "value/dev/metrics")["value"]
    got = rows(page)
    assert set(got) >= set(metrics["values"])
    assert float(got["d_percent"]) == pytest.approx(metrics["values"]["d_percent"], rel=1e-5)
    select(page, "table")
    preview_ready(page, "table")
    table = served.api("GET", "value/table/table")["value"]
    got = rows(page)  # one row: read down the panel, column by column
    assert list(got) == table["columns"]
    assert got["method"] == "trend"
    assert float(got["d_percent"]) == pytest.approx(
        table["rows"][0][table["columns"].index("d_percent")], rel=1e-5)
    select(page, "info")
    preview_ready(page, "info")
    report = served.api("GET", "value/info/report")["value"]
    assert page.locator(".report-text").inner_text() == report["text"].strip()
    got = rows(page)
    assert got["n_points"] == "400" and got["input_dim"] == "2"
    assert any(k.startswith("scale.") for k in got), "nested data opened into rows"
    # nothing is cut off: every cell fits the panel
    panel = page.locator(".preview").bounding_box()
    for cell in page.locator(".preview-table td").all():
        b = cell.bounding_box()
        assert b["x"] + b["width"] <= panel["x"] + panel["width"] + 0.5
