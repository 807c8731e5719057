// Unit tests of the pure document edits behind the canvas (node's own test runner).
import assert from "node:assert/strict";
import { test } from "node:test";
import * as G from "../src/graphdoc.js";

const doc = () => ({
  curveflow: 1,
  name: "t",
  nodes: {
    scan: { type: "synth.scan", params: { n: 1000 } },
    trend: { type: "method.trend", inputs: { points: "scan.points" }, ui: { x: 300, y: 0 } },
    table: { type: "eval.table", inputs: { metrics: ["trend.stats"] } },
  },
});

test("edits never mutate their argument", () => {
  const d = doc();
  const frozen = JSON.stringify(d);
  G.setParam(d, "scan", "n", 5);
  G.setNodeInputs(d, "trend", { points: "scan.reference" });
  G.removeNodes(d, ["scan"]);
  G.setPositions(d, { scan: { x: 1, y: 2 } });
  G.pasteNodes(d, G.copyNodes(d, ["scan", "trend"]), { x: 10, y: 10 });
  assert.equal(JSON.stringify(d), frozen);
});

test("a list of wires stays a list when one is removed", () => {
  let d = G.setNodeInputs(doc(), "table", { metrics: ["trend.stats", "scan.reference"] });
  d = G.disconnect(d, "trend.stats", "table", "metrics");
  assert.deepEqual(d.nodes.table.inputs.metrics, ["scan.reference"]);
  d = G.disconnect(d, "scan.points", "trend", "points");
  assert.equal(d.nodes.trend.inputs, undefined);
});

test("removing a node removes its wires and nothing else", () => {
  const d = G.removeNodes(doc(), ["scan"]);
  assert.deepEqual(Object.keys(d.nodes), ["trend", "table"]);
  assert.equal(d.nodes.trend.inputs, undefined);
  assert.deepEqual(d.nodes.table.inputs, { metrics: ["trend.stats"] });
});

test("params set and reset; positions only touch ui", () => {
  let d = G.setParam(doc(), "trend", "radius", 0.3);
  assert.deepEqual(d.nodes.trend.params, { radius: 0.3 });
  d = G.setParam(d, "trend", "radius", undefined);
  assert.equal(d.nodes.trend.params, undefined);
  const moved = G.setPositions(doc(), { trend: { x: 10.4, y: 20.6 } });
  assert.deepEqual(moved.nodes.trend.ui, { x: 10, y: 21 });
  assert.deepEqual(G.changedNodes(doc(), moved), [], "a move is no engine edit");
  assert.equal(G.engineView(moved), G.engineView(doc()));
});

test("copy and paste renames and rewires inside the selection only", () => {
  const clip = G.copyNodes(doc(), ["trend", "table"]);
  assert.equal(clip.nodes.trend.inputs, undefined, "the wire from outside is dropped");
  const { doc: d, ids } = G.pasteNodes(doc(), clip, { x: 40, y: 40 });
  assert.deepEqual(ids, ["trend_2", "table_2"]);
  assert.deepEqual(d.nodes.table_2.inputs, { metrics: ["trend_2.stats"] });
  assert.deepEqual(d.nodes.trend_2.ui, { x: 340, y: 40 });
});

test("downstream and fresh ids", () => {
  assert.deepEqual([...G.downstream(doc(), ["trend"])].sort(), ["table", "trend"]);
  assert.deepEqual([...G.downstream(doc(), ["scan"])].sort(), ["scan", "table", "trend"]);
  assert.equal(G.freshId(doc(), "method.trend"), "trend_2");
  assert.equal(G.freshId(doc(), "fit.bspline"), "bspline");
});

test("a new box goes where it overlaps no other", () => {
  const boxes = [{ x: 0, y: 0, width: 200, height: 100 }, { x: 0, y: 128, width: 200, height: 60 }];
  const size = { width: 190, height: 68 };
  assert.deepEqual(G.freeSpot(boxes, { x: 500, y: 0 }, size), { x: 500, y: 0 }, "free: kept");
  // wanted on the first box: the nearest free place is below the second (or above the first)
  const at = G.freeSpot(boxes, { x: 50, y: 20 }, size);
  assert.equal(at.x, 50);
  assert.ok(at.y >= 188 + 28 || at.y + 68 + 28 <= 0, JSON.stringify(at));
  assert.ok(Math.abs(at.y - 20) <= 28 * 8);
  for (const b of boxes) {
    assert.ok(at.y + size.height <= b.y || b.y + b.height <= at.y);
  }
});

test("the cloud under a result is the nearest Points output upstream", () => {
  const specs = new Map([
    ["synth.cloud", { inputs: {}, outputs: { points: { type: "Points" }, reference: { type: "Skeleton" } } }],
    ["method.trend", { inputs: { points: {} }, outputs: { skeleton: { type: "Skeleton" }, points: { type: "Points" } } }],
    ["fit.bspline", { inputs: { points: {} }, outputs: { curves: { type: "Curve" } } }],
    ["eval.deviation", { inputs: { result: {}, reference: {}, input: {} }, outputs: { metrics: { type: "Metrics" } } }],
  ]);
  const d = { curveflow: 1, nodes: {
    cloud: { type: "synth.cloud" },
    trend: { type: "method.trend", inputs: { points: "cloud.points" } },
    curves: { type: "fit.bspline", inputs: { points: "trend.skeleton" } },
    again: { type: "fit.bspline", inputs: { points: "trend.points" } },
    dev: { type: "eval.deviation", inputs: { result: "curves.curves", reference: "cloud.reference", input: "cloud.points" } },
  } };
  assert.deepEqual(G.cloudUpstream(d, specs, "trend"), { node: "cloud", port: "points" });
  assert.deepEqual(G.cloudUpstream(d, specs, "curves"), { node: "cloud", port: "points" }, "through Trend");
  assert.deepEqual(G.cloudUpstream(d, specs, "again"), { node: "trend", port: "points" }, "the nearest");
  assert.deepEqual(G.cloudUpstream(d, specs, "dev"), { node: "cloud", port: "points" }, "a later input first if it is a cloud");
  assert.equal(G.cloudUpstream(d, specs, "cloud"), null);
});
