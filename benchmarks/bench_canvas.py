"""Page-side speed of the canvas of ``curveflow serve`` (issue 2/5, item 4).

On the HBIM vault demo as it ships (graphs/hbim/vault_synthetic.json: a
1,000,000-point scan, 39 sections), served from localhost and opened in headless
Chromium (Debian's /usr/bin/chromium driven by Playwright, software WebGL):

- **page load**: navigation start → load event, and → the graph's boxes drawn (every
  node of the demo on the canvas), over ``--loads`` fresh loads; target < 1 s;
- **a 1,000,000-point preview**: select the ``scan`` node (the server sends at most
  200,000 of its points), wait until the preview is drawn, then orbit the 3D view;
  the browser's long-task log (PerformanceObserver ``longtask``: tasks of the page's
  main thread over 50 ms) must hold no task over 100 ms.

Run: python benchmarks/bench_canvas.py [--loads 5] [--screenshot docs/canvas.png]
(``--url URL`` measures a ``curveflow serve`` already serving the demo instead.)
The first solve of the demo takes a minute or two; it is cached (--cache-dir) for the
next run. Timings on a busy machine are noisy; this is a measurement, not a test.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from browser import chromium, serve, wait_until  # noqa: E402

DEMO = REPO / "graphs" / "hbim" / "vault_synthetic.json"
LONG_TASKS = """
window.__longtasks = [];
new PerformanceObserver((list) => {
  for (const e of list.getEntries()) window.__longtasks.push({start: e.startTime, ms: e.duration});
}).observe({type: "longtask", buffered: true});
"""
DRAWN = "document.querySelectorAll('.react-flow__node .node').length"


def statuses(page) -> dict[str, str]:
    return page.eval_on_selector_all(
        ".react-flow__node .node",
        "els => Object.fromEntries(els.map(e => [e.dataset.node, e.dataset.status]))")


def page_load(page, url: str, nodes: int) -> tuple[float, float]:
    """(ms to the load event, ms until every box is drawn) of one fresh load."""
    page.goto(url, wait_until="load")
    page.wait_for_function(f"{DRAWN} >= {nodes}", polling="raf", timeout=30000)
    drawn = page.evaluate("performance.now()")
    load = page.evaluate("performance.getEntriesByType('navigation')[0].loadEventEnd")
    return load, drawn


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loads", type=int, default=5)
    ap.add_argument("--cache-dir", default=str(Path(tempfile.gettempdir()) /
                                               "curveflow-bench-canvas"))
    ap.add_argument("--screenshot", help="also save a screenshot of the canvas here")
    ap.add_argument("--url", help="a running curveflow serve of the demo (with its token)")
    args = ap.parse_args()
    with contextlib.ExitStack() as stack:
        if args.url:
            url = args.url
        else:
            root = Path(stack.enter_context(tempfile.TemporaryDirectory()))
            graph = root / "graphs" / "hbim" / DEMO.name
            graph.parent.mkdir(parents=True)
            shutil.copy(DEMO, graph)
            url = stack.enter_context(serve(graph, root, Path(args.cache_dir)))
        measure(url, stack.enter_context(chromium()), args)


def measure(url: str, page, args: argparse.Namespace) -> None:
    doc = json.loads(DEMO.read_text())
    page.add_init_script(LONG_TASKS)
    page.goto(url)
    page.wait_for_selector(".react-flow__node[data-id='scan']")
    t0 = time.perf_counter()
    wait_until(lambda: (s := statuses(page)) and all(
        v in ("executed", "cached") for v in s.values()), 1800, 1.0)
    print(f"demo solved (or read from the cache) in {time.perf_counter() - t0:.1f} s")
    plain = url.split("?")[0]  # the token is in the cookie now
    loads = [page_load(page, plain, len(doc["nodes"])) for _ in range(args.loads)]
    load_ms = [a for a, _ in loads]
    drawn_ms = [b for _, b in loads]
    during = page.evaluate("window.__longtasks")
    print(f"page load over {args.loads} loads: load event median "
          f"{statistics.median(load_ms):.0f} ms (max {max(load_ms):.0f}), "
          f"graph drawn median {statistics.median(drawn_ms):.0f} ms "
          f"(max {max(drawn_ms):.0f}); long tasks of the last load: {len(during)}, "
          f"longest {max((t['ms'] for t in during), default=0):.0f} ms")
    wait_until(lambda: all(v in ("executed", "cached")
                           for v in statuses(page).values()), 120)
    page.evaluate("window.__longtasks = []")
    t1 = time.perf_counter()
    clicked = page.evaluate("performance.now()")
    page.click(".react-flow__node[data-id='scan'] .node-head")
    wait_until(lambda: page.get_attribute(".preview", "data-stamp"), 120, 0.05)
    shown = time.perf_counter() - t1
    drawn = page.evaluate("performance.now()") - clicked
    info = page.inner_text(".preview-info")
    view = page.locator(".viewport").bounding_box()
    cx, cy = view["x"] + view["width"] / 2, view["y"] + view["height"] / 2
    orbit = page.evaluate("performance.now()") - clicked
    page.mouse.move(cx, cy)
    page.mouse.down()
    for i in range(30):  # orbit the 3D view
        page.mouse.move(cx + 4 * i, cy + 2 * i)
    page.mouse.up()
    page.mouse.wheel(0, -300)
    time.sleep(1.0)
    tasks = page.evaluate("window.__longtasks")
    worst = max((t["ms"] for t in tasks), default=0.0)
    print(f"1,000,000-point preview: {info}; shown {shown * 1000:.0f} ms after the "
          f"click; long tasks (> 50 ms) during select + orbit + zoom: {len(tasks)}, "
          f"longest {worst:.0f} ms (target: none over 100 ms)")
    print(f"  long tasks, ms after the click (preview drawn at {drawn:.0f}, orbit from "
          f"{orbit:.0f}): " + ", ".join(f"{t['start'] - clicked:.0f}+{t['ms']:.0f}"
                                        for t in tasks))
    if args.screenshot:
        page.click(".react-flow__node[data-id='trend'] .node-head")
        wait_until(lambda: page.get_attribute(".preview", "data-stamp"), 120)
        page.select_option("select[aria-label='list item']", "12")
        time.sleep(2.0)
        clear_of_minimap(page)
        page.screenshot(path=args.screenshot)
        print(f"screenshot: {args.screenshot}")


def clear_of_minimap(page) -> None:
    """Pan the canvas up (a drag on empty pane) until no box lies under the minimap in
    the pane's lower right corner, as far as the room above the top box allows: the
    fitted view of a tall last column puts its bottom box there, unreadable."""
    pane = page.locator(".react-flow__pane").bounding_box()
    mini = page.locator(".react-flow__minimap").bounding_box()
    boxes = [b for b in (page.locator(".react-flow__node").nth(i).bounding_box()
                         for i in range(page.locator(".react-flow__node").count())) if b]
    under = [b["y"] + b["height"] for b in boxes if b["x"] + b["width"] > mini["x"]]
    need = max(under, default=0.0) + 12 - mini["y"]
    room = min(b["y"] for b in boxes) - pane["y"] - 12
    shift = min(max(need, 0.0), max(room, 0.0))
    if shift <= 0:
        return
    x, y = pane["x"] + 0.5 * pane["width"], pane["y"] + 20  # above the top row of boxes
    page.mouse.move(x, y + shift)
    page.mouse.down()
    page.mouse.move(x, y + shift / 2, steps=5)
    page.mouse.move(x, y, steps=5)
    page.mouse.up()
    time.sleep(0.5)


if __name__ == "__main__":
    main()
