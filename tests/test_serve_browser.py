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
- ``graphs/shapes.json`` (:data:`SHAPES`): what the preview marks: a branching
  skeleton (junctions, ends) over its greyed input, a bridged gap (dashed), a circle
  (equal axes).

The server also loads a node plugin (:data:`PLUGIN`, through the ``curveflow.nodes``
entry-point group, as an installed package would), so the palette must list it.

With ``CURVEFLOW_SHOTS=DIR`` each test keeps screenshots of what it checked in DIR,
to look at.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import urllib.error
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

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
SHAPES = {"curveflow": 1, "name": "shapes", "nodes": {
    "tree": {"type": "synth.cloud", "params": {"kind": "branching", "dim": 2, "n": 600,
                                               "noise": 0.01, "seed": 2}},
    "skel": {"type": "method.trend", "inputs": {"points": "tree.points"}},
    "gap": {"type": "io.read_points", "params": {"path": "../data/gap.csv"}},
    "bridged": {"type": "method.trend", "params": {"bridge": 0.8},
                "inputs": {"points": "gap.points"}},
    "ring": {"type": "io.read_points", "params": {"path": "../data/circle.csv"}},
}}
PLUGIN = '''
from curveflow.graph import Output, Params, node

@node("demo.answer", version="1", outputs={"value": Output(float, "42")})
def answer(params: Params) -> dict:
    """The answer to everything, from a plugin package."""
    return {"value": 42.0}
'''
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

    def solved(self, path: str, timeout: float = 30.0) -> dict[str, Any]:
        """``GET value/<path>`` once the server holds the value for its current revision:
        an edit the page sends after a node shows "executed" (its position, say) starts a
        new revision, and until that re-solve ends the API answers 409 "not_solved"."""
        def attempt() -> dict[str, Any] | None:
            try:
                return self.api("GET", f"value/{path}")
            except urllib.error.HTTPError as exc:
                if exc.code != 409:
                    raise
                return None

        return wait_until(attempt, timeout)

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
    files = {VAULT: vault, "graphs/small.json": SMALL, "graphs/other.json": OTHER,
             "graphs/shapes.json": SHAPES}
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
    t = np.linspace(0, np.pi, 400)
    t = t[(t < 1.3) | (t > 1.85)]  # a gap of 0.55 rad (0.55 units) in the arc
    np.savetxt(root / "data" / "gap.csv", np.c_[np.cos(t), np.sin(t)] +
               rng.normal(0, 0.01, (len(t), 2)), delimiter=",", header="x,y", comments="")
    t = np.linspace(0, 2 * np.pi, 500, endpoint=False)
    np.savetxt(root / "data" / "circle.csv", np.c_[np.cos(t), np.sin(t)], delimiter=",",
               header="x,y", comments="")
    (root / "data" / "bad.csv").write_text("x,y\n1,2\nfoo,bar\n")
    plugins = tmp_path_factory.mktemp("plugins")
    (plugins / "cf_canvas_plugin.py").write_text(PLUGIN)
    (plugins / "cf_canvas_plugin-1.0.dist-info").mkdir()
    (plugins / "cf_canvas_plugin-1.0.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: cf-canvas-plugin\nVersion: 1.0\n")
    (plugins / "cf_canvas_plugin-1.0.dist-info" / "entry_points.txt").write_text(
        "[curveflow.nodes]\ndemo = cf_canvas_plugin\n")
    path = os.pathsep.join([str(plugins), *filter(None, [os.environ.get("PYTHONPATH")])])
    with serve(root / VAULT, root, tmp_path_factory.mktemp("cache"),
               env={"PYTHONPATH": path}) as url:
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
    wait_until(lambda: p.locator(".react-flow__edge").count() == wire_count(SMALL), 10)
    yield p
    assert not browser["errors"], browser["errors"]


# -- reading the page --------------------------------------------------------------------

SHOTS = os.environ.get("CURVEFLOW_SHOTS")


def shot(page: Any, name: str) -> None:
    """Keep a screenshot of the page in ``$CURVEFLOW_SHOTS`` (when set), to look at."""
    if SHOTS:
        Path(SHOTS).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(SHOTS) / f"{name}.png"))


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


def wire_count(doc: dict[str, Any]) -> int:
    return sum(len(v if isinstance(v, list) else [v]) for d in doc["nodes"].values()
               for v in (d.get("inputs") or {}).values())


def seconds_text(s: float) -> str:
    """Seconds as a box shows them (NodeBox.formatSeconds)."""
    if s < 0.001:
        return "<1 ms"
    if s < 1:
        return f"{round(s * 1000)} ms"
    return f"{s:.{2 if s < 10 else 1}f} s"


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
    assert page.locator(".react-flow__edge").count() == wire_count(doc)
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
    shot(page, "vault-solved")
    assert page.title() == f"{VAULT} · curveflow", "a graph opens clean (not ● modified)"


def test_a_slider_re_solves_only_downstream_and_the_preview_follows(page: Any,
                                                                   served: Served) -> None:
    wait_until(lambda: settled(page), 240)
    select(page, "trend")
    page.select_option("select[aria-label='output port']", "points")
    stamp = preview_ready(page, "trend")
    before = drawn(page)
    # sliders span the schema's bounds: step_factor is 0 < f ≤ 1, min_cluster an integer ≥ 1
    step = field(page, "step_factor").locator("input[type=range]")
    assert step.get_attribute("max") == "1" and 0 < float(step.get_attribute("min")) < 0.01
    count = field(page, "min_cluster").locator("input[type=range]")
    assert count.get_attribute("min") == "1" and count.get_attribute("step") == "1"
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
    shot(page, "slider-moved")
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
    shot(page, "wire-refused")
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
    shot(page, "saved-reloaded")
    page.click("button:has-text('Save')")
    page.wait_for_selector(".toast:has-text('saved')", timeout=15000)
    assert path.read_text() == text


def test_a_list_output_is_previewed_item_by_item(page: Any, served: Served) -> None:
    wait_until(lambda: settled(page), 240)
    select(page, "sections")
    chooser = page.locator("select[aria-label='list item']")
    items = SMALLER["sections"]["count"]
    counts = [served.solved(f"sections/sections?item={i}&max_points=1")["value"]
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
        shot(page, f"list-item-{i + 1}")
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
    count = served.solved("scan/points?max_points=1")["value"]["count"]
    assert count == SMALLER["scan"]["n"] > 200_000
    assert page.locator(".preview-info").inner_text() == f"{count:,} points (200,000 shown)"
    assert "orbit" in page.locator(".viewer-scale").inner_text()
    view = page.locator(".viewport").bounding_box()
    cx, cy = view["x"] + view["width"] / 2, view["y"] + view["height"] / 2
    first = picture = drawn(page)
    shot(page, "decimated-3d")
    for button in ("left", "right"):  # orbit, then pan
        page.mouse.move(cx, cy)
        page.mouse.down(button=button)
        page.mouse.move(cx + 60, cy + 25, steps=4)
        page.mouse.up(button=button)
        moved = drawn(page)
        assert moved != picture, button
        shot(page, f"3d-{button}-drag")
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
      // and every state each box shows, in order
      window.states = {};
      for (const el of document.querySelectorAll('.react-flow__node .node')) {
        const id = el.dataset.node, seq = window.states[id] = [el.dataset.status];
        new MutationObserver(() => seq[seq.length - 1] !== el.dataset.status &&
                                   seq.push(el.dataset.status))
          .observe(el, {attributes: true, attributeFilter: ['data-status']});
      }
    }""")
    select(page, "sections")
    box = field(page, "thickness").locator(".number-box")
    box.fill("0.16")
    box.press("Enter")
    wait_until(lambda: statuses(page)["sections"] not in SOLVED, 10)
    wait_until(lambda: statuses(page)["trend"] == "running", 120)
    shot(page, "running")
    wait_until(lambda: settled(page), 240)
    # each box showed its state: the edited node and those below it went stale at once
    # and executed (trend, seconds long, was seen running between); the ones above
    # stayed cached; each shows its seconds
    seqs = page.evaluate("window.states")
    for n in descendants(served.files[VAULT], "sections"):
        assert seqs[n][0] in SOLVED and seqs[n][1] == "stale" and seqs[n][-1] == "executed", \
            (n, seqs[n])
    assert "running" in seqs["trend"], seqs["trend"]
    assert seqs["scan"][0] in SOLVED and set(seqs["scan"][1:]) <= {"cached"}, seqs["scan"]
    def seconds_shown() -> list[tuple[str, str, str]]:
        state = served.state()
        return [(n, node(page, n).locator(".seconds").inner_text(),
                 seconds_text(state[n]["seconds"])) for n in ("sections", "trend", "curves")]

    # polled: the page hears of the engine's last run by its event stream, which may trail
    # a state request under load (seen once: the box '165 ms', the state '<1 ms')
    with suppress(TimeoutError):
        wait_until(lambda: all(shown == engine for _, shown, engine in seconds_shown()), 10)
    for n, shown, engine in seconds_shown():
        assert shown == engine, (n, shown, engine)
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
    shot(page, "palette-search")
    search.fill("zzz no such node")
    assert page.locator(".palette-item").count() == 0
    assert page.locator(".palette-list").inner_text().startswith("No node type matches")
    # double-click adds a node with a fresh id; it is sent and solved
    search.fill("number slider")
    page.dblclick(".palette-item[data-type='value.number']")
    wait_until(lambda: served.graph()["nodes"].get("number", {}).get("type") == "value.number", 10)
    wait_until(lambda: statuses(page).get("number") == "executed", 30)
    added = node(page, "number").bounding_box()
    assert not any(overlap(added, node(page, i).bounding_box()) for i in SMALL["nodes"]), \
        "it lands where it covers no other box"
    # drag from the palette onto the canvas: the box lands where it was dropped
    search.fill("series")
    pane = page.locator(".react-flow__pane").bounding_box()
    page.drag_and_drop(".palette-item[data-type='value.series']", ".react-flow__pane",
                       target_position={"x": 120, "y": pane["height"] - 120})
    box = wait_until(lambda: node(page, "series").count() and node(page, "series").bounding_box())
    assert box["x"] == pytest.approx(pane["x"] + 120, abs=2)
    assert box["y"] == pytest.approx(pane["y"] + pane["height"] - 120, abs=2)
    wait_until(lambda: "series" in served.graph()["nodes"], 10)
    shot(page, "palette-added")
    # a plugin's node type is there like any other, with its doc, and runs
    search.fill("plugin")
    item = page.locator(".palette-item[data-type='demo.answer']")
    assert item.inner_text().splitlines() == ["demo.answer",
                                              "The answer to everything, from a plugin package."]
    item.dblclick()
    wait_until(lambda: statuses(page).get("answer") == "executed", 30)
    assert served.solved("answer/value")["value"]["value"] == 42.0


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
    shot(page, "pasted")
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
    shot(page, "box-selected")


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
    # one insertion, so one browser undo step (keys typed one by one on a loaded machine
    # may fall into two steps, and Ctrl+Z then takes back only the last)
    page.keyboard.insert_text("_x")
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
    shot(page, "enum-and-toggle")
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
    shot(page, "nullable-flag")
    assert served.api("GET", "graph")["problems"] == []
    # and the engine took them: a closed 3D cloud
    wait_until(lambda: not (st := served.api("GET", "state"))["running"] and
               st["nodes"]["cloud"]["status"] in SOLVED, 60)
    cloud = served.solved("cloud/reference")["value"]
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
    shot(page, "json-invalid")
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
    # its first line, the folders of the file's path left to the tooltip
    assert error.startswith(str(served.root / "data" / "bad.csv") + ": ")
    assert badge.inner_text() == "⚠ " + error.splitlines()[0].replace(
        str(served.root / "data") + os.sep, "")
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
    shot(page, "failed-node")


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
    shot(page, "file-picker")
    dialog.locator("button:has-text('data')").click()
    dialog.locator("button.file:has-text('ellipse.csv')").click()
    assert page.locator("[role=dialog]").count() == 0
    assert field(page, "path").locator("input[type=text]").input_value() == "../data/ellipse.csv"
    wait_until(lambda: served.graph()["nodes"]["load"]["params"]["path"] ==
               "../data/ellipse.csv", 10)
    # the engine reads that very file: an ellipse twice as wide as the arc
    wait_until(lambda: statuses(page)["load"] == "executed", 60)
    preview_ready(page, "load")
    value = served.solved("load/points")["value"]
    assert value["count"] == 300 and value["bounds"]["max"][0] > 1.9
    assert "x -2" in page.locator(".viewer-scale").inner_text()
    shot(page, "file-picked")


def test_save_as_download_and_open(small: Any, served: Served, tmp_path: Path) -> None:
    page = small
    page.click("button:has-text('Save as')")
    dialog = page.locator("[role=dialog][aria-label='save as']")
    name = dialog.locator("input[aria-label='file name']")
    assert name.input_value() == "small.json"
    assert dialog.locator(".crumbs").inner_text().split() == ["root", "/", "graphs"]
    shot(page, "save-as")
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
    shot(page, "open-broken")
    page.click("button:has-text('Open')")
    dialog.locator("button:has-text('graphs')").click()
    dialog.locator("button.file:has-text('other.json')").click()
    page.wait_for_selector(".react-flow__node[data-id='add']")
    assert sorted(statuses(page)) == ["add", "number"]
    assert page.locator(".toolbar .file").inner_text() == "graphs/other.json"
    wait_until(lambda: settled(page), 30)
    shot(page, "opened")


def rows(page: Any) -> dict[str, str]:
    return dict(page.eval_on_selector_all(
        ".preview-table tbody tr", "rs => rs.map(r => [...r.cells].map(c => c.innerText))"))


def test_a_curve_preview_says_what_it_is(small: Any, served: Served) -> None:
    page = small
    select(page, "curves")
    page.select_option("select[aria-label='output port']", "curves")
    preview_ready(page, "curves")
    answer = served.solved("curves/curves?item=0")
    curve = answer["value"]
    assert curve["kind"] == "curve"
    length = format(float(f"{curve['length']:.4g}"), "g")
    assert page.locator(".preview-info").inner_text().startswith(
        f"{'closed' if curve['closed'] else 'open'} B-spline, degree {curve['degree']}, "
        f"length {length}")
    if answer.get("list"):
        assert page.locator("select[aria-label='list item'] option:checked").inner_text() == \
            f"item 1 / {answer['items']}"
    # the cloud greyed under it is the one upstream (fit.bspline's own input is Trend's
    # skeleton, whose input is the cloud)
    assert page.locator(".preview-info").inner_text().split(" · ")[1] == \
        f"input cloud greyed: {SMALL['nodes']['cloud']['params']['n']} points"
    png = drawn(page)
    assert pixels(png, "#d1145a").sum() > 200, "the curve is drawn"
    assert pixels(png, "#a9a9a9", 12).sum() > 200, "over the grey cloud"
    shot(page, "curve-preview")


def test_metrics_tables_and_reports_are_tables(small: Any, served: Served) -> None:
    page = small
    select(page, "dev")
    preview_ready(page, "dev")
    metrics = served.solved("dev/metrics")["value"]
    got = rows(page)
    assert set(got) >= set(metrics["values"])
    assert float(got["d_percent"]) == pytest.approx(metrics["values"]["d_percent"], rel=1e-5)
    shot(page, "metrics-table")
    select(page, "table")
    preview_ready(page, "table")
    table = served.solved("table/table")["value"]
    got = rows(page)  # one row: read down the panel, column by column
    assert list(got) == table["columns"]
    assert got["method"] == "trend"
    shot(page, "table-table")
    assert float(got["d_percent"]) == pytest.approx(
        table["rows"][0][table["columns"].index("d_percent")], rel=1e-5)
    select(page, "info")
    preview_ready(page, "info")
    report = served.solved("info/report")["value"]
    assert page.locator(".report-text").inner_text() == report["text"].strip()
    got = rows(page)
    assert got["n_points"] == "400" and got["input_dim"] == "2"
    assert any(k.startswith("scale.") for k in got), "nested data opened into rows"
    shot(page, "report-table")
    # nothing is cut off: every cell fits the panel
    panel = page.locator(".preview").bounding_box()
    for cell in page.locator(".preview-table td").all():
        b = cell.bounding_box()
        assert b["x"] + b["width"] <= panel["x"] + panel["width"] + 0.5


def rgb(hex_colour: str) -> str:
    """``#rrggbb`` as the browser's computed ``rgb(r, g, b)``."""
    r, g, b = (int(hex_colour[i:i + 2], 16) for i in (1, 3, 5))
    return f"rgb({r}, {g}, {b})"


def test_ports_and_wires_are_coloured_by_their_type(small: Any, served: Served) -> None:
    from curveflow.graph.layout import port_colour

    page = small
    catalogue = {s["type"]: s for s in served.api("GET", "nodes")}
    doc = served.graph()["nodes"]
    ports = page.eval_on_selector_all(".react-flow__node .port", """els => els.map(e => [
        e.closest('.node').dataset.node, e.classList.contains('port-in') ? 'in' : 'out',
        e.dataset.port, getComputedStyle(e.querySelector('.react-flow__handle')).backgroundColor,
        e.querySelector('.port-name').innerText])""")
    expected = [(n, side, p) for n, d in doc.items() for side, group in
                (("in", "inputs"), ("out", "outputs")) for p in catalogue[d["type"]][group]]
    assert sorted((n, side, p) for n, side, p, _, _ in ports) == sorted(expected)
    titles = page.eval_on_selector_all(".react-flow__node .port", "els => els.map(e => e.title)")
    for (n, side, p, colour, name), title in zip(ports, titles):
        spec = catalogue[doc[n]["type"]]
        t = spec["inputs"][p]["types"][0] if side == "in" else spec["outputs"][p]["type"]
        assert colour == rgb(port_colour(t)), (n, p, t)
        assert name == p and title.startswith(f"{p}: {t}"), (name, title)
    assert len({c for *_, c, _ in ports}) >= 4, "several types, several colours"
    # a wire has the colour of its source port's type
    wires = page.eval_on_selector_all(".react-flow__edge", """els => els.map(e => [e.dataset.id,
        getComputedStyle(e.querySelector('.react-flow__edge-path')).stroke])""")
    assert wires
    for wire_id, stroke in wires:
        src, port = wire_id.split("->")[0].split(".", 1)
        assert stroke == rgb(port_colour(catalogue[doc[src]["type"]]["outputs"][port]["type"]))
    shot(page, "port-colours")


def test_a_list_port_takes_several_wires(small: Any, served: Served) -> None:
    page = small
    edges = page.locator(".react-flow__edge").count()
    assert "list" in handle(page, "table", "metrics", "in").locator("..").get_attribute("title")
    drag(page, handle(page, "trend", "stats", "out"), handle(page, "table", "metrics", "in"))
    wait_until(lambda: served.graph()["nodes"]["table"]["inputs"]["metrics"] ==
               ["dev.metrics", "trend.stats"], 10)
    assert page.locator(".react-flow__edge").count() == edges + 1
    assert page.locator(".react-flow__edge[data-id^='trend.stats->table.metrics']").count() == 1
    # the table re-solves with both wires: two rows, one per metrics record
    wait_until(lambda: statuses(page)["table"] == "executed", 60)
    select(page, "table")
    preview_ready(page, "table")
    table = served.solved("table/table")["value"]
    assert len(table["rows"]) == 2
    # two rows of many columns: read down the narrow panel, a column per row
    assert page.locator(".preview-table th").all_inner_texts() == ["column", "row 1", "row 2"]
    assert page.locator(".preview-table tbody tr").count() == len(table["columns"])
    shot(page, "list-port-two-wires")
    # a single port takes one wire: a second one replaces the first
    drag(page, handle(page, "crop", "points", "out"), handle(page, "trend", "points", "in"))
    wait_until(lambda: served.graph()["nodes"]["trend"]["inputs"] == {"points": "crop.points"},
               10)
    assert page.locator(".react-flow__edge[data-id^='cloud.points->trend.points']").count() == 0


@contextmanager
def edits_held(page: Any) -> Iterator[None]:
    """The page's graph edits (PUT /api/graph) held back until the block ends, so what
    the page shows inside it is what it shows before the server has been told."""
    held: list[Any] = []
    releasing = False

    def hold(route: Any) -> None:
        if route.request.method == "PUT" and not releasing:
            held.append(route)
        else:
            route.continue_()

    def is_graph(url: str) -> bool:
        return urlparse(url).path == "/api/graph"

    page.route(is_graph, hold)
    try:
        yield
    finally:
        # the held requests go on while the handler is still routed (a PUT that comes
        # meanwhile goes straight on), not after the unroute has turned the interception
        # off under them: Playwright once reported such a route "already handled"
        releasing = True
        for route in held:
            route.continue_()
        page.unroute(is_graph, hold)


def press_and_read(target: Any, key: str, ctrl: bool = False, shift: bool = False,
                   ) -> dict[str, Any]:
    """Press ``key`` on ``target`` and read the preview's text and the boxes' states in
    the same task, once the microtasks the key queued have run: what the page shows
    before the browser runs anything else (a frame, a timer, a message). A state that
    reached the boxes only in a later task would be missed here, as a user would see
    it late."""
    return target.evaluate("""async (el, [key, ctrl, shift]) => {
        el.dispatchEvent(new KeyboardEvent("keydown",
            {key, ctrlKey: ctrl, shiftKey: shift, bubbles: true}));
        for (let i = 0; i < 5; i++) await Promise.resolve();
        const statuses = Object.fromEntries([...document.querySelectorAll(
            ".react-flow__node .node")].map((e) => [e.dataset.node, e.dataset.status]));
        return {info: document.querySelector(".preview-info").innerText, statuses};
    }""", [key, ctrl, shift])


def test_the_page_never_shows_a_result_for_parameters_it_no_longer_has(
        small: Any, served: Served) -> None:
    page = small
    select(page, "cloud")
    page.select_option("select[aria-label='output port']", "points")
    preview_ready(page, "cloud")
    info = page.locator(".preview-info")
    assert info.inner_text() == "400 points"
    n = field(page, "n").locator(".number-box")
    with edits_held(page):  # at once, before the server has even been told
        n.fill("500")
        seen = press_and_read(n, "Enter")
        assert seen["info"] == "No result for the current parameters yet (stale)."
        assert seen["statuses"]["cloud"] == "stale" and seen["statuses"]["trend"] == "stale"
    wait_until(lambda: info.inner_text() == "500 points", 60)
    # undo and redo change parameters too (keys pressed on the selected box, so the
    # preview stays)
    for shift, before, after in ((False, "500", "400"), (True, "400", "500")):
        head = node(page, "cloud").locator(".node-head")
        head.click()
        with edits_held(page):
            seen = press_and_read(head, "z", ctrl=True, shift=shift)
            assert seen["info"] != f"{before} points", shift
            assert seen["statuses"]["trend"] == "stale", shift
        wait_until(lambda a=after: info.inner_text() == f"{a} points", 60)
        assert served.graph()["nodes"]["cloud"]["params"]["n"] == int(after)


def test_the_run_button_solves_again_from_the_cache(small: Any, served: Served) -> None:
    page = small
    with page.expect_response(lambda r: r.url.split("?")[0].endswith("/api/run")) as answer:
        page.click("button:has-text('Run')")
    report = answer.value.json()["nodes"]
    assert set(report) == set(SMALL["nodes"])
    assert {n: r["status"] for n, r in report.items()} == {
        n: "failed" if n == "bad" else "cached" for n in SMALL["nodes"]}
    wait_until(lambda: statuses(page) == {n: r["status"] for n, r in report.items()}, 10)
    assert node(page, "trend").locator(".seconds").inner_text().endswith("saved")
    shot(page, "run-button")


# -- what the preview marks -------------------------------------------------------------------

@pytest.fixture
def shapes(served: Served, browser: dict[str, Any]) -> Iterator[Any]:
    """The page showing graphs/shapes.json, solved."""
    p = load(served, browser, "graphs/shapes.json", "tree")
    wait_until(lambda: settled(p), 120)
    yield p
    assert not browser["errors"], browser["errors"]


def pixels(png: bytes, colour: str, tol: int = 40) -> np.ndarray:
    """Mask of the picture's pixels within ``tol`` (per channel) of ``colour``."""
    import io

    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    want = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)])
    return np.all(np.abs(img - want) <= tol, axis=2)


def blobs(mask: np.ndarray, least: int = 20) -> int:
    """Connected patches of at least ``least`` pixels."""
    from scipy import ndimage

    labels, _ = ndimage.label(mask)
    return int(np.sum(np.bincount(labels.ravel())[1:] >= least))


def test_a_skeleton_marks_junctions_and_ends_over_its_greyed_input(shapes: Any,
                                                                   served: Served) -> None:
    page = shapes
    select(page, "skel")
    preview_ready(page, "skel")
    value = served.solved("skel/skeleton?max_points=200000")["value"]
    cloud = served.solved("tree/points?max_points=1")["value"]
    assert len(value["junctions"]) == 1 and len(value["ends"]) == 3
    assert page.locator(".preview-info").inner_text() == (
        f"skeleton: {value['count']:,} vertices; ■ junctions, ● ends · input cloud greyed: "
        f"{cloud['count']:,} points")
    png = drawn(page)
    shot(page, "skeleton-marked")
    # as many red squares as junctions, teal dots as ends, the cloud grey under it all
    assert blobs(pixels(png, "#d62828")) == len(value["junctions"])
    assert blobs(pixels(png, "#2a9d8f")) == len(value["ends"])
    assert pixels(png, "#a9a9a9", 12).sum() > 300
    assert pixels(png, "#7b2cbf").sum() > 300, "the skeleton itself"


def test_a_bridged_stretch_is_dashed(shapes: Any, served: Served) -> None:
    page = shapes
    select(page, "bridged")
    preview_ready(page, "bridged")
    value = served.solved("bridged/skeleton?max_points=200000")["value"]
    inferred = sum(sum(f) for f in value["inferred"])
    assert inferred > 0
    assert page.locator(".preview-info").inner_text().endswith(
        f"dashed: {inferred} inferred segments (bridged, not measured)")
    png = drawn(page)
    shot(page, "bridge-dashed")
    # the bridge crosses the gap of the arc (x = cos t for t in 1.3…1.85: about −0.28…0.27)
    # in dashes: along it the line's pixels come and go
    line = pixels(png, "#7b2cbf")
    top = np.argwhere(line)
    rows = top[:, 0].min() + np.arange(6)  # the top of the arc: the bridge
    cols = np.flatnonzero(line[rows].any(axis=0))
    span = np.arange(cols.min(), cols.max() + 1)
    runs = np.flatnonzero(np.diff(np.isin(span, cols).astype(int)) == 1)
    assert len(runs) >= 3, "gaps along the bridge: it is dashed"


def test_2d_previews_have_equal_axes(shapes: Any, served: Served) -> None:
    page = shapes
    select(page, "ring")
    preview_ready(page, "ring")
    view = page.locator(".viewport").bounding_box()
    assert not 0.85 < view["width"] / view["height"] < 1.18, "a square viewport proves nothing"
    png = drawn(page)
    shot(page, "circle-equal-axes")
    ys, xs = np.nonzero(pixels(png, "#1f5fd1"))
    width, height = xs.max() - xs.min(), ys.max() - ys.min()
    assert height > 100
    assert width / height == pytest.approx(1.0, abs=0.03), "a circle stays round"
    assert "equal axes" in page.locator(".viewer-scale").inner_text()
