"""Executor parity: serial = threads = processes = dask on the same graph and cache."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.graph import Graph, UserError
from curveflow.graph.executors import make_executor
from curveflow.graph.model import _MEMORY


def graph(tmp_path) -> Graph:
    rng = np.random.default_rng(1)
    np.savetxt(tmp_path / "cloud.xyz", rng.random((300, 3)))
    g = Graph("parity", base_dir=tmp_path)
    load = g.add("io.read_points", id="load", path="cloud.xyz")
    offs = g.add("value.series", id="offs", start=0.0, step=0.5, count=4)
    sc = g.add("transform.scale", id="scale", points=load.points, factor=1.5)
    plus = g.add("value.add", id="plus", value=offs.values, amount=2.0)
    g.add("value.total", id="total", values=plus.value)
    g.add("transform.translate", id="move", points=sc.points, offset=[1.0, 2.0, 3.0])
    return g


def outputs(r) -> tuple:
    return (r["move.points"].xyz, r["plus.value"], r["total.value"])


@pytest.mark.parametrize("executor", ["serial", "threads", "processes", "dask"])
def test_executors_agree(tmp_path, executor) -> None:
    g = graph(tmp_path)
    reference = outputs(g.run(use_cache=False, executor="serial"))
    _MEMORY.clear()
    r = g.run(cache_dir=tmp_path / "c", executor=executor, workers=2)
    assert set(r.executed) == set(g.nodes)
    got = outputs(r)
    np.testing.assert_array_equal(got[0], reference[0])
    assert got[1:] == reference[1:]
    # the disk cache written by this executor serves the others
    _MEMORY.clear()
    other = "serial" if executor != "serial" else "threads"
    again = g.run(cache_dir=tmp_path / "c", executor=other)
    assert again.executed == []
    np.testing.assert_array_equal(outputs(again)[0], reference[0])


def test_processes_report_node_failures(tmp_path) -> None:
    (tmp_path / "bad.xyz").write_text("1 2 3\n4 5\n")
    g = Graph("bad", base_dir=tmp_path)
    g.add("io.read_points", id="load", path="bad.xyz")
    r = g.run(use_cache=False, executor="processes", raise_on_error=False, workers=1)
    assert r.records["load"].status == "failed"
    assert "bad.xyz" in r.records["load"].error


def test_unknown_executor_is_a_user_error() -> None:
    with pytest.raises(UserError, match="unknown executor 'gpu'"):
        make_executor("gpu")
