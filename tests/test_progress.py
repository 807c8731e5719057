"""Progress inside one long task: readers report the share read; the run forwards it."""

from __future__ import annotations

import laspy
import numpy as np
import pytest

from curveflow.graph import Graph, report_progress
from curveflow.graph import progress as progress_mod
from curveflow.nodes.io.formats import e57, las, text
from curveflow.nodes.io.points_io import read_points, write_points
from curveflow.nodes.types import Points


@pytest.fixture
def unthrottled(monkeypatch):
    monkeypatch.setattr(progress_mod, "_MIN_INTERVAL", 0.0)


def _increasing_to_one(fractions: list[float]) -> None:
    assert fractions, "no progress was reported"
    assert all(0.0 <= f <= 1.0 for f in fractions)
    assert fractions == sorted(fractions)
    assert fractions[-1] == 1.0


@pytest.mark.parametrize("executor", ["serial", "threads"])
def test_a_long_read_reports_its_progress_to_the_run(tmp_path, monkeypatch, unthrottled,
                                                     executor) -> None:
    monkeypatch.setattr(text, "_TEXT_BLOCK", 1000)
    xyz = np.random.default_rng(0).random((5500, 3))
    np.savetxt(tmp_path / "scan.xyz", xyz)
    g = Graph("progress", base_dir=tmp_path)
    g.add("io.read_points", id="load", path="scan.xyz")
    events = []
    r = g.run(use_cache=False, executor=executor, progress=events.append)
    inside = [e for e in events if e.task_fraction is not None]
    assert {e.node_id for e in inside} == {"load"}
    assert {e.message for e in inside} == {"reading"}
    fractions = [e.task_fraction for e in inside]
    _increasing_to_one(fractions)
    assert len(fractions) == 6  # five full blocks of 1000 rows, then the last 500
    np.testing.assert_array_equal(r["load.points"].xyz, xyz)


def test_text_blocks_join_exactly_with_header_and_comments(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(text, "_TEXT_BLOCK", 7)
    xyz = np.random.default_rng(1).random((30, 3))
    body = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in xyz)
    (tmp_path / "c.txt").write_text(f"# a comment\nx y z\n{body}\n")
    seen: list[float] = []
    pts = read_points(tmp_path / "c.txt", progress=seen.append)
    np.testing.assert_array_equal(pts.xyz, xyz)
    _increasing_to_one(seen)


def test_las_is_read_in_chunks_with_progress(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(las, "_LAS_CHUNK", 1000)
    rng = np.random.default_rng(2)
    xyz = 500_000 + rng.random((4500, 3)) * 10
    pts = Points(xyz, attributes={"intensity": rng.integers(0, 9000, 4500).astype(float)})
    path = write_points(pts, tmp_path / "scan.laz")
    seen: list[float] = []
    got = read_points(path, progress=seen.append)
    assert seen == pytest.approx([1000 / 4500, 2000 / 4500, 3000 / 4500, 4000 / 4500, 1.0])
    direct = laspy.read(path)
    np.testing.assert_array_equal(got.xyz, np.column_stack([direct.x, direct.y, direct.z]))
    np.testing.assert_array_equal(got.attributes["intensity"], np.asarray(direct.intensity))


def test_e57_is_read_in_blocks_with_progress(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(e57, "_E57_CHUNK", 1000)
    rng = np.random.default_rng(4)
    pts = Points(690_000 + rng.random((4500, 3)) * 10,
                 attributes={"intensity": rng.random(4500)})
    path = write_points(pts, tmp_path / "scan.e57")
    seen: list[float] = []
    got = read_points(path, progress=seen.append)
    _increasing_to_one(seen)
    assert seen[:5] == pytest.approx([1000 / 4500, 2000 / 4500, 3000 / 4500, 4000 / 4500, 1.0])
    np.testing.assert_allclose(got.xyz, pts.xyz, atol=1e-3)  # float32 relative to offset
    np.testing.assert_array_equal(got.attributes["intensity"], pts.attributes["intensity"])


def test_ply_reports_its_end(tmp_path) -> None:
    seen: list[float] = []
    read_points(write_points(Points(np.random.default_rng(3).random((200, 3))),
                             tmp_path / "c.ply"), progress=seen.append)
    assert seen == [1.0]


def test_report_progress_outside_a_run_does_nothing() -> None:
    report_progress(0.5, "idle")  # no reporter installed: a no-op, not an error


def test_reports_are_throttled_but_the_end_always_arrives() -> None:
    got: list[float] = []
    with progress_mod.reporting(lambda f, m: got.append(f)):
        for i in range(1, 1001):
            report_progress(i / 1000)
    assert got[-1] == 1.0
    assert len(got) < 100
