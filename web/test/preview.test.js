// Unit tests of the preview worker's geometry (node's own test runner).
import assert from "node:assert/strict";
import { test } from "node:test";
import { layersOf, pointsToSegments, splitFlagged, tableOf } from "../src/preview-worker.js";

const O = [0, 0, 0];

test("per-point flags dash the segments between two inferred points", () => {
  assert.deepEqual(pointsToSegments([false, true, true, false], false), [false, true, false]);
  assert.deepEqual(pointsToSegments([true, false, false, true], true), [false, false, false, true]);
});

test("a skeleton's flagged segments are dashed, junctions and ends marked", () => {
  const v = {
    kind: "skeleton", type: "Skeleton", dim: 2,
    branches: [[[0, 0], [1, 0], [2, 0], [3, 0]]],
    inferred: [[false, true, false]],
    junctions: [], ends: [[0, 0], [3, 0]],
  };
  const layers = layersOf(v, null, O);
  const dashed = layers.filter((l) => l.dashed);
  assert.equal(dashed.length, 1);
  assert.deepEqual([...dashed[0].xyz], [1, 0, 0, 2, 0, 0]);
  assert.equal(layers.find((l) => l.kind === "segments" && !l.dashed).xyz.length, 12);
  assert.equal(layers.filter((l) => l.kind === "markers").length, 1, "ends only: no junction");
});

test("without flags, a stretch far from the input cloud is dashed", () => {
  const cloud = [];
  for (let x = 0; x <= 10; x += 0.05) if (x < 4 || x > 6) cloud.push([x, 0.01]);
  const under = new Float32Array(cloud.flatMap(([x, y]) => [x, y, 0]));
  const curve = { kind: "curve", type: "Curve", dim: 2, points: Array.from({ length: 101 }, (_, i) => [i / 10, 0]) };
  const dashed = layersOf(curve, under, O).find((l) => l.dashed);
  const xs = [];
  for (let i = 0; i < dashed.xyz.length; i += 3) xs.push(dashed.xyz[i]);
  assert.ok(Math.min(...xs) > 4 && Math.max(...xs) < 6, `dashed only inside the gap: ${Math.min(...xs)}…${Math.max(...xs)}`);
});

test("packed rows are offset back to coordinates relative to the origin", () => {
  const rows = new Float32Array([-1, 0.5, 1, -0.5]);
  const b64 = Buffer.from(rows.buffer).toString("base64");
  const v = { kind: "points", type: "Points", dim: 2, xyz: { dtype: "float32", shape: [2, 2], offset: [100, 200], base64: b64 } };
  global.atob = (s) => Buffer.from(s, "base64").toString("binary");
  const [layer] = layersOf(v, null, [100, 200, 0]);
  assert.deepEqual([...layer.xyz], [-1, 0.5, 0, 1, -0.5, 0]);
});

test("metrics and reports become tables", () => {
  const t = tableOf({ kind: "metrics", values: { d_percent: 41.5 }, label: "trend", tags: { case: "open" } });
  assert.deepEqual(t.rows, [["d_percent", 41.5], ["case", "open"]]);
  assert.equal(tableOf({ kind: "report", data: { a: 1 }, text: "hi" }).text, "hi");
  // nested report data opened into dotted keys, lists' numbers shortened
  assert.deepEqual(tableOf({ kind: "report", data: { n: 3, s: { a: { len: 1.23456789 }, b: [0.123456789, 2] } } }).rows,
    [["n", 3], ["s.a.len", 1.23456789], ["s.b", "[0.123457,2]"]]);
  // a one-row table is read down the panel
  assert.deepEqual(tableOf({ kind: "table", columns: ["a", "b", "c", "d"], rows: [[1, 2, 3, 4]] }).rows,
    [["a", 1], ["b", 2], ["c", 3], ["d", 4]]);
  const two = tableOf({ kind: "table", columns: ["a", "b", "c", "d"], rows: [[1, 2, 3, 4], [5, 6, 7, 8]] });
  assert.deepEqual(two.columns, ["column", "row 1", "row 2"]);
  assert.deepEqual(two.rows, [["a", 1, 5], ["b", 2, 6], ["c", 3, 7], ["d", 4, 8]]);
  assert.deepEqual(tableOf({ kind: "table", columns: ["a", "b"], rows: [[1, 2], [3, 4]] }).rows, [[1, 2], [3, 4]]);
  assert.equal(splitFlagged([new Float32Array([0, 0, 0, 1, 0, 0])], false, [[true]]).dashed.length, 6);
});
