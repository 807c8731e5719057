"""Executor parity: serial = threads = processes = dask on the same graph and cache."""

from __future__ import annotations

import itertools
from pathlib import Path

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


def test_executors_come_from_the_entry_point_group() -> None:
    from importlib.metadata import entry_points

    from curveflow.graph.executors import BUILTIN, ENTRY_POINT_GROUP, executor_names

    assert executor_names()[:4] == ["serial", "threads", "processes", "dask"]
    installed = {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}
    # the fallback table for source checkouts says what pyproject declares
    assert {n: installed[n] for n in BUILTIN if n in installed} == \
        {n: v for n, v in BUILTIN.items() if n in installed}


def test_a_plugin_executor_is_registered_and_offered(tmp_path, monkeypatch) -> None:
    import sys
    import textwrap

    from curveflow.graph import executors

    (tmp_path / "cf_exec_plugin.py").write_text(textwrap.dedent('''
        from curveflow.graph.executors import SerialExecutor

        class CountingExecutor(SerialExecutor):
            name = "counting"
            submitted = 0

            def submit(self, fn, *args):
                CountingExecutor.submitted += 1
                return super().submit(fn, *args)
    '''))
    dist = tmp_path / "cf_exec_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: cf-exec-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(
        "[curveflow.executors]\ncounting = cf_exec_plugin:CountingExecutor\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    executors._entry_points.cache_clear()
    try:
        assert "counting" in executors.executor_names()
        g = graph(tmp_path)
        r = g.run(use_cache=False, executor="counting")
        assert set(r.executed) == set(g.nodes)
        assert sys.modules["cf_exec_plugin"].CountingExecutor.submitted >= len(g.nodes)
        import argparse

        from curveflow.cli.run import add_arguments

        parser = argparse.ArgumentParser()
        add_arguments(parser)
        assert parser.parse_args(["g.json", "--executor", "counting"]).executor == "counting"
    finally:
        executors._entry_points.cache_clear()
        sys.modules.pop("cf_exec_plugin", None)


def test_dask_sends_keys_not_values(tmp_path, recwarn) -> None:
    """A 600,000-point cloud (14 MB) used to travel inside the task graph ("Sending large
    graph"); now the worker reads it from the shared disk cache."""
    import logging

    g = Graph("big", base_dir=tmp_path)
    cloud = g.add("synth.cloud", id="cloud", kind="open", dim=3, n=600_000)
    sc = g.add("transform.scale", id="scale", points=cloud.points, factor=2.0)
    g.add("transform.translate", id="move", points=sc.points, offset=[1, 0, 0])
    records: list[logging.LogRecord] = []
    handler = logging.Handler()
    handler.emit = records.append  # type: ignore[method-assign]
    logging.getLogger("distributed").addHandler(handler)
    try:
        r = g.run(cache_dir=tmp_path / "c", executor="dask", workers=2)
    finally:
        logging.getLogger("distributed").removeHandler(handler)
    assert set(r.executed) == {"cloud", "scale", "move"}
    texts = [str(w.message) for w in recwarn] + [rec.getMessage() for rec in records]
    assert not [t for t in texts if "large graph" in t], texts
    xyz = r["cloud.points"].xyz
    np.testing.assert_allclose(r["move.points"].xyz, 2 * xyz + [1, 0, 0])


def test_no_cache_with_process_workers_passes_values_through_a_temporary_folder(
        tmp_path) -> None:
    g = graph(tmp_path)
    r = g.run(use_cache=False, executor="processes", workers=2)
    assert set(r.executed) == set(g.nodes)
    np.testing.assert_array_equal(outputs(r)[0], outputs(g.run(use_cache=False))[0])


def _worker_state() -> tuple[bool, bool, str | None, str | None]:
    import os
    import sys

    return ("curveflow.nodes" in sys.modules, "curveflow.graph.worker" in sys.modules,
            os.environ.get("MALLOC_TRIM_THRESHOLD_"), os.environ.get("OMP_NUM_THREADS"))


def test_dask_workers_start_like_process_workers() -> None:
    """Local Dask workers are forked from the forkserver with the node library already
    imported (their first task pays no imports) and run in this process's environment:
    not the nanny's pre-spawn one, whose MALLOC_TRIM_THRESHOLD_=65536 cost the Trend
    method 37 % more CPU (measured: 3.45 s against 2.5 s on 20 HBIM sections)."""
    import os

    before = dict(os.environ)
    with make_executor("dask", workers=2) as ex:
        states = ex.client.run(_worker_state)  # type: ignore[attr-defined]
    assert len(states) == 2
    expected = (True, True, before.get("MALLOC_TRIM_THRESHOLD_"), before.get("OMP_NUM_THREADS"))
    assert all(s == expected for s in states.values()), states
    # and this process's environment is left as it was
    for name in ("MALLOC_TRIM_THRESHOLD_", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        assert os.environ.get(name) == before.get(name), name


def test_the_local_dask_cluster_starts_while_the_run_is_planned(monkeypatch) -> None:
    """Making the executor does not wait for the cluster: the first submit does (and
    raises what stopped it), so the scheduler fingerprints and plans meanwhile."""
    import threading

    from curveflow.graph import executors

    release = threading.Event()
    started: list[int] = []

    def slow_cluster(workers: int) -> object:
        started.append(workers)
        release.wait(30)
        raise RuntimeError("no cluster today")

    monkeypatch.setattr(executors, "_local_cluster", slow_cluster)
    made = threading.Event()
    holder: list[executors.Executor] = []
    maker = threading.Thread(target=lambda: (holder.append(make_executor("dask", 2)),
                                             made.set()), daemon=True)
    maker.start()
    returned = made.wait(10)
    release.set()
    assert returned, "make_executor waited for the cluster"
    ex = holder[0]
    with pytest.raises(RuntimeError, match="no cluster today"):
        ex.submit(sum, [1, 2])
    ex.close()  # nothing to close, and no hang
    assert started == [2]


def _nap(i: int) -> int:
    import time

    time.sleep(0.3)
    if i == 3:
        raise ValueError("task 3 fails")
    return i


def test_dask_holds_one_task_per_worker_thread_and_the_rest_wait_in_order() -> None:
    """Dask would place root-ish tasks two per one-thread worker ahead of time (a node's
    last task could then wait behind another while a worker idles): the executor gives
    it one task per thread, and the next as soon as one ends, failures included."""
    with make_executor("dask", workers=2) as ex:
        client = ex.client  # type: ignore[attr-defined]
        futures = [ex.submit(_nap, i) for i in range(8)]
        held = []
        while not all(f.done() for f in futures):
            held.append(client.run_on_scheduler(
                lambda dask_scheduler: sum(len(w.processing) for w in
                                           dask_scheduler.workers.values())
                + len(dask_scheduler.queued)))
        assert max(held) <= 2 and len(held) > 3, held
        assert [f.result() for i, f in enumerate(futures) if i != 3] == [0, 1, 2, 4, 5, 6, 7]
        with pytest.raises(ValueError, match="task 3 fails"):
            futures[3].result()


def test_dask_sends_the_next_task_before_fetching_the_last_ones_result(monkeypatch) -> None:
    """When a task ends its worker thread is free: the next waiting task goes out before
    the ended one's result is fetched (a round trip that would leave the thread idle)."""
    import distributed

    events: list[str] = []
    fetch = distributed.Future.result

    def result(self, *a, **k):
        events.append(f"fetch {self.key}")
        return fetch(self, *a, **k)

    monkeypatch.setattr(distributed.Future, "result", result)
    with make_executor("dask", workers=1) as ex:
        client = ex.client  # type: ignore[attr-defined]
        send = client.submit

        def submit(*a, **k):
            f = send(*a, **k)
            events.append(f"send {f.key}")
            return f

        monkeypatch.setattr(client, "submit", submit)
        futures = [ex.submit(_nap, i) for i in (0, 1, 2)]
        assert [f.result() for f in futures] == [0, 1, 2]
    sends = [e.split()[1] for e in events if e.startswith("send")]
    assert len(sends) == 3, events
    for first, then in itertools.pairwise(sends):
        assert events.index(f"send {then}") < events.index(f"fetch {first}"), events


def _frozen() -> int:
    import gc

    return gc.get_freeze_count()


@pytest.mark.parametrize("executor", ["processes", "dask"])
def test_worker_processes_start_with_the_preloaded_objects_frozen(executor) -> None:
    """The forkserver freezes what its preload imported (curveflow.graph.preloaded), so
    the workers' collections never walk the node library's objects."""
    with make_executor(executor, workers=1) as ex:
        assert ex.submit(_frozen).result() > 50_000


def _wakeups(dask_worker) -> dict[str, float]:
    return {name: pc.callback_time for name, pc in dask_worker.periodic_callbacks.items()}


def test_local_dask_workers_do_not_sample_their_tasks_stacks() -> None:
    """Dask's statistical profiler samples every thread's stack each 10 ms, and the
    event loop ticks each 20 ms: in a task's thread that cost analyze.arch 14 % more
    compute on the HBIM demo (168 s against 147.8 s without them; process-pool workers:
    146.5 s). Local workers run without the profiler and wake up at most each second."""
    with make_executor("dask", workers=2) as ex:
        wakeups = ex.client.run(_wakeups)  # type: ignore[attr-defined]
    for callbacks in wakeups.values():
        assert "profile" not in callbacks, callbacks
        assert min(callbacks.values()) >= 1000, callbacks  # milliseconds


def _listening_ports(pid: int) -> set[int]:
    """TCP ports process ``pid`` listens on, from /proc (Linux)."""
    import os

    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        target = os.readlink(f"/proc/{pid}/fd/{fd}") if os.path.islink(
            f"/proc/{pid}/fd/{fd}") else ""
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as fh:
            for line in fh.readlines()[1:]:
                f = line.split()
                if f[3] == "0A" and f[9] in inodes:  # 0A: LISTEN
                    ports.add(int(f[1].rsplit(":", 1)[1], 16))
    return ports


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads Linux's /proc")
def test_the_local_dask_cluster_binds_no_fixed_port() -> None:
    """The local cluster's scheduler serves no dashboard and leaves 8787 free (Dask's
    default, which ``dashboard_address=None`` alone still took)."""
    import os

    with make_executor("dask", workers=1) as ex:
        link = ex.client.dashboard_link  # type: ignore[attr-defined]  (waits for the cluster)
        ports = _listening_ports(os.getpid())
    assert ports and 8787 not in ports, ports
    assert ":8787" not in link, link
