import assert from "node:assert/strict";
import { test } from "node:test";
import { baseNames, folderOf, relative, resolve } from "../src/paths.js";

test("folderOf", () => {
  assert.equal(folderOf("graphs/hbim/vault.json"), "graphs/hbim");
  assert.equal(folderOf("a.json"), "");
  assert.equal(folderOf(null), "");
});

test("resolve a graph-relative path against the graph's folder", () => {
  assert.equal(resolve("graphs/hbim", "out/a.dxf"), "graphs/hbim/out/a.dxf");
  assert.equal(resolve("graphs/hbim", "../../data/a.ply"), "data/a.ply");
  assert.equal(resolve("graphs", "./x/../y.csv"), "graphs/y.csv");
  assert.equal(resolve("", "data/a.ply"), "data/a.ply");
  assert.equal(resolve("graphs", "../../a.ply"), null, "above the root");
  assert.equal(resolve("graphs", "/etc/passwd"), null, "absolute");
  assert.equal(resolve("graphs", ""), null);
});

test("relative is the inverse of resolve", () => {
  assert.equal(relative("graphs/hbim", "data/a.ply"), "../../data/a.ply");
  assert.equal(relative("graphs/hbim", "graphs/hbim/out/a.dxf"), "out/a.dxf");
  assert.equal(relative("graphs/hbim", "graphs/b.json"), "../b.json");
  assert.equal(relative("", "data/a.ply"), "data/a.ply");
  assert.equal(relative("graphs", "graphs"), "../graphs");
  for (const [base, p] of [["graphs/hbim", "data/x/y.csv"], ["a", "a/b"], ["", "q"], ["a/b/c", "a/d"]]) {
    assert.equal(resolve(base, relative(base, p)), p);
  }
});

test("baseNames cuts absolute paths to their file names", () => {
  assert.equal(baseNames("/tmp/x/data/bad.csv: cannot parse the numbers: line 3"), "bad.csv: cannot parse the numbers: line 3");
  assert.equal(baseNames("file not found: /a/b.ply (see C:\\scans\\c.e57)"), "file not found: b.ply (see c.e57)");
  assert.equal(baseNames("radius: must be > 0 (got -1)"), "radius: must be > 0 (got -1)");
  assert.equal(baseNames("../data/a.csv: bad"), "../data/a.csv: bad", "relative paths stay");
});
