"""The cache never serves a stale or corrupted result, and never crashes on a damaged
entry; outputs are written atomically with the user's umask (issue 9, items 5 and 7)."""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from curveflow.graph import (
    Graph,
    GraphError,
    Output,
    OutputRef,
    Params,
    Registry,
    UserError,
    node,
    port_type,
)
from curveflow.graph import keys as keys_mod
from curveflow.graph.atomic import atomic_output, atomic_write_bytes, remove_stale_temps
from curveflow.graph.model import _MEMORY
from curveflow.graph.store import DiskStore, UnstorableValue


@pytest.fixture(autouse=True)
def fresh_memory():
    _MEMORY.clear()
    yield
    _MEMORY.clear()


def chain(tmp_path: Path) -> Graph:
    np.savetxt(tmp_path / "cloud.xyz", np.random.default_rng(0).random((200, 3)))
    g = Graph("chain", base_dir=tmp_path)
    load = g.add("io.read_points", id="load", path="cloud.xyz")
    sc = g.add("transform.scale", id="scale", points=load.points, factor=2.0)
    g.add("io.write_points", id="save", points=sc.points, path="out/result.xyz")
    return g


def flip_byte(path: Path, at: int | None = None) -> None:
    data = bytearray(path.read_bytes())
    i = len(data) // 2 if at is None else at
    data[i] ^= 0x01
    path.write_bytes(bytes(data))


def manifests(cache: Path) -> list[Path]:
    return sorted(p for p in cache.rglob("tasks/*/*.json") if not p.name.startswith("."))


def scale_manifest(cache: Path) -> Path:
    return next(p for p in manifests(cache)
                if b"transform.scale" in p.read_bytes())


# -- damaged entries ------------------------------------------------------------------------

def test_a_flipped_byte_in_a_blob_is_recomputed(tmp_path, caplog) -> None:
    g = chain(tmp_path)
    expected = g.run(cache_dir=tmp_path / "c")["scale.points"].xyz.copy()
    _MEMORY.clear()
    for blob in (tmp_path / "c").rglob("*.npz"):
        flip_byte(blob)
    with caplog.at_level(logging.WARNING, logger="curveflow.cache"):
        got = g.run(cache_dir=tmp_path / "c")["scale.points"].xyz
    np.testing.assert_array_equal(got, expected)
    assert "truncated or corrupt" in caplog.text


@pytest.mark.parametrize("damage", ["flip", "truncate", "null", "list", "empty object",
                                    "no checksum", "bad utf-8", "wrong shape"])
def test_a_damaged_manifest_is_a_miss_never_a_crash(tmp_path, caplog, damage) -> None:
    g = chain(tmp_path)
    expected = g.run(cache_dir=tmp_path / "c")["scale.points"].xyz.copy()
    _MEMORY.clear()
    target = scale_manifest(tmp_path / "c")
    doc = json.loads(target.read_text())
    text = {"null": b"null", "list": b"[]", "empty object": b"{}",
            "no checksum": json.dumps({k: v for k, v in doc.items() if k != "checksum"})
            .encode(),
            "bad utf-8": b"\xff\xfe{",
            "wrong shape": json.dumps({**doc, "outputs": [1, 2]}).encode()}.get(damage)
    if damage == "flip":
        flip_byte(target, target.read_bytes().index(b'"seconds"') + 12)
    elif damage == "truncate":
        target.write_bytes(target.read_bytes()[:-20])
    else:
        target.write_bytes(text)
    with caplog.at_level(logging.WARNING, logger="curveflow.cache"):
        r = g.run(cache_dir=tmp_path / "c")
    assert r.records["scale"].status == "executed"
    assert r.records["load"].status == "cached"
    np.testing.assert_array_equal(r["scale.points"].xyz, expected)
    assert "is corrupt" in caplog.text


def test_a_deleted_blob_whose_manifest_remains_is_recomputed(tmp_path, caplog) -> None:
    g = chain(tmp_path)
    expected = g.run(cache_dir=tmp_path / "c")["scale.points"].xyz.copy()
    _MEMORY.clear()
    for blob in (tmp_path / "c").rglob("*.npz"):
        blob.unlink()
    with caplog.at_level(logging.WARNING, logger="curveflow.cache"):
        r = g.run(cache_dir=tmp_path / "c")
        got = r["scale.points"].xyz
    np.testing.assert_array_equal(got, expected)
    assert "is missing" in caplog.text


def test_a_corrupt_input_blob_is_recomputed_for_a_process_worker(tmp_path, caplog) -> None:
    g = chain(tmp_path)
    g.run(cache_dir=tmp_path / "c", executor="serial")
    expected = np.loadtxt(tmp_path / "out" / "result.xyz")
    _MEMORY.clear()
    for blob in (tmp_path / "c").rglob("*.npz"):
        flip_byte(blob)
    (tmp_path / "out" / "result.xyz").unlink()  # the writer must run, in a worker
    with caplog.at_level(logging.WARNING, logger="curveflow.cache"):
        r = g.run(cache_dir=tmp_path / "c", executor="processes", workers=1)
    assert r.records["save"].status == "executed"
    np.testing.assert_allclose(np.loadtxt(tmp_path / "out" / "result.xyz"), expected)
    assert "recomputing nodes.scale" in caplog.text


@pytest.mark.parametrize("memo", [b"", b"[1, 2, 3]", b'{"stamp": "x", "digest": 1}',
                                  b"\x00\x01garbage"])
def test_a_corrupt_file_memo_is_rehashed(tmp_path, caplog, memo) -> None:
    g = chain(tmp_path)
    g.run(cache_dir=tmp_path / "c")
    _MEMORY.clear()
    for f in (tmp_path / "c").rglob("files/*.json"):
        f.write_bytes(memo)
    with caplog.at_level(logging.WARNING, logger="curveflow.cache"):
        r = g.run(cache_dir=tmp_path / "c")
    assert r.executed == []
    assert "file memo" in caplog.text


def test_a_corrupt_last_run_record_does_not_break_drawing(tmp_path, capsys) -> None:
    from curveflow.cli import main

    g = chain(tmp_path)
    g.save(tmp_path / "g.json")
    assert main(["run", str(tmp_path / "g.json"), "--cache-dir", str(tmp_path / "c"),
                 "--quiet"]) == 0
    for record in (tmp_path / "c" / "runs").glob("*.json"):
        record.write_text('{"nodes": [1]}')
    assert main(["graph", str(tmp_path / "g.json"), "--cache-dir", str(tmp_path / "c")]) == 0
    assert "flowchart" in capsys.readouterr().out


def test_four_processes_on_one_cache_folder(tmp_path) -> None:
    g = chain(tmp_path)
    g.save(tmp_path / "g.json")
    cmd = [sys.executable, "-m", "curveflow", "run", str(tmp_path / "g.json"),
           "--cache-dir", str(tmp_path / "shared"), "--quiet", "--executor", "serial"]
    procs = [subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True) for _ in range(4)]
    for p in procs:
        _, err = p.communicate(timeout=240)
        assert p.returncode == 0, err
        assert "corrupt" not in err and "Traceback" not in err
    r = g.run(cache_dir=tmp_path / "shared")
    assert r.executed == []
    load = r["load.points"].xyz
    np.testing.assert_allclose(r["scale.points"].xyz, 2 * load)
    assert list((tmp_path / "shared").rglob(".*.tmp-*")) == []


def test_the_disk_store_refuses_object_arrays(tmp_path) -> None:
    store = DiskStore(tmp_path)
    with pytest.raises(UnstorableValue, match="dtype object"):
        store.put_arrays({"a": np.array([{"x": 1}, None], dtype=object)})
    with pytest.raises(UnstorableValue):
        store.put_arrays({"s": np.zeros(2, dtype=[("a", "f8"), ("b", "O")])})
    assert not list(tmp_path.rglob("*.npz"))


@port_type("TestObjectBox")
class ObjectBox:
    """A port type whose encoding (wrongly) holds an object array."""

    def encode(self) -> tuple[dict, dict]:
        return {}, {"a": np.array([None, 1], dtype=object)}

    @classmethod
    def decode(cls, meta, arrays) -> ObjectBox:
        return cls()


def test_a_node_returning_an_unstorable_value_is_an_internal_error(tmp_path) -> None:
    reg = Registry()

    @node("t.objects", version="1", outputs={"value": Output(ObjectBox)}, registry=reg)
    def objects(params: Params) -> dict:
        """Returns a value the disk cache cannot store without pickle."""
        return {"value": ObjectBox()}

    g = Graph("obj", registry=reg)
    g.add("t.objects", id="o")
    r = g.run(cache_dir=tmp_path / "c", executor="serial", raise_on_error=False)
    rec = r.records["o"]
    assert rec.status == "failed" and rec.internal and "without pickle" in rec.error
    assert not list((tmp_path / "c").rglob("*.npz"))


# -- the fast path of file fingerprints ---------------------------------------------------

def touch_back(path: Path, st: os.stat_result) -> None:
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def test_an_input_edited_and_given_back_its_size_and_mtime_is_detected(tmp_path) -> None:
    g = chain(tmp_path)
    first = g.run(cache_dir=tmp_path / "c")["load.points"].xyz.copy()
    _MEMORY.clear()
    path = tmp_path / "cloud.xyz"
    st = path.stat()
    text = path.read_text()
    path.write_text(text.replace("1", "2", 1))  # same size, other content
    touch_back(path, st)  # touch -d @<old mtime>
    assert path.stat().st_size == st.st_size and path.stat().st_mtime_ns == st.st_mtime_ns
    r = g.run(cache_dir=tmp_path / "c")
    assert r.records["load"].status == "executed"
    assert not np.array_equal(r["load.points"].xyz, first)


def test_cp_p_over_an_input_is_detected(tmp_path) -> None:
    g = chain(tmp_path)
    g.run(cache_dir=tmp_path / "c")
    _MEMORY.clear()
    other = tmp_path / "other.xyz"
    text = (tmp_path / "cloud.xyz").read_text()
    other.write_text(text.replace("1", "3", 1))
    os.utime(other, ns=(0, (tmp_path / "cloud.xyz").stat().st_mtime_ns))
    subprocess.run(["cp", "-p", str(other), str(tmp_path / "cloud.xyz")], check=True)
    r = g.run(cache_dir=tmp_path / "c")
    assert r.records["load"].status == "executed"


def test_an_output_edited_and_given_back_its_size_and_mtime_is_rewritten(tmp_path) -> None:
    g = chain(tmp_path)
    g.run(cache_dir=tmp_path / "c")
    _MEMORY.clear()
    out = tmp_path / "out" / "result.xyz"
    good = out.read_bytes()
    st = out.stat()
    out.write_bytes(good.replace(b"1", b"9", 1))
    touch_back(out, st)
    r = g.run(cache_dir=tmp_path / "c")
    assert r.records["save"].status == "executed"
    assert out.read_bytes() == good


def test_verify_inputs_hashes_every_input(tmp_path, monkeypatch) -> None:
    g = chain(tmp_path)
    g.run(cache_dir=tmp_path / "c")
    _MEMORY.clear()
    hashed: list[str] = []
    real = keys_mod.file_digest

    def spy(path):
        hashed.append(os.fspath(path))
        return real(path)

    monkeypatch.setattr(keys_mod, "file_digest", spy)
    assert g.run(cache_dir=tmp_path / "c").executed == []
    assert hashed == []  # the fast path: nothing re-read
    _MEMORY.clear()
    r = g.run(cache_dir=tmp_path / "c", verify_inputs=True)
    assert r.executed == []
    assert sorted(Path(p).name for p in hashed) == ["cloud.xyz", "result.xyz"]


@pytest.mark.parametrize("special", ["/dev/zero", "fifo", "directory"])
def test_readers_pointed_at_special_files_are_refused_at_once(tmp_path, special) -> None:
    g = chain(tmp_path)
    path = {"/dev/zero": "/dev/zero", "fifo": str(tmp_path / "fifo"),
            "directory": str(tmp_path)}[special]
    if special == "fifo":
        os.mkfifo(path)
    g.nodes["load"]["params"].update(path=path, format="xyz")
    t0 = time.perf_counter()
    with pytest.raises(GraphError) as info:
        g.run(cache_dir=tmp_path / "c")
    assert time.perf_counter() - t0 < 30
    assert "nodes.load.params.path" in str(info.value)
    assert "regular files only" in str(info.value)


# -- the cache folder -----------------------------------------------------------------------

def test_an_unusable_cache_dir_is_blamed_not_the_input(tmp_path) -> None:
    g = chain(tmp_path)
    (tmp_path / "not-a-folder").write_text("x")
    with pytest.raises(UserError) as info:
        g.run(cache_dir=tmp_path / "not-a-folder")
    msg = str(info.value)
    assert "cache folder" in msg and "not-a-folder" in msg and "cloud.xyz" not in msg


def test_an_unusable_cache_dir_in_the_cli(tmp_path) -> None:
    g = chain(tmp_path)
    g.save(tmp_path / "g.json")
    (tmp_path / "file").write_text("x")
    p = subprocess.run([sys.executable, "-m", "curveflow", "run", str(tmp_path / "g.json"),
                        "--cache-dir", str(tmp_path / "file"), "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "the cache folder" in p.stderr and "Traceback" not in p.stderr
    assert "cloud.xyz" not in p.stderr


# -- atomic writes ----------------------------------------------------------------------------

def test_files_are_created_with_the_umask(tmp_path) -> None:
    from curveflow.cli import main

    old = os.umask(0o022)
    try:
        g = chain(tmp_path)
        g.save(tmp_path / "g.json")
        assert main(["run", str(tmp_path / "g.json"), "--cache-dir", str(tmp_path / "c"),
                     "--report", str(tmp_path / "report.json"), "--quiet"]) == 0
        assert main(["graph", str(tmp_path / "g.json"), "--format", "mermaid", "--out",
                     str(tmp_path / "g.mmd")]) == 0
        files = [tmp_path / "g.json", tmp_path / "report.json", tmp_path / "g.mmd",
                 tmp_path / "out" / "result.xyz",
                 *[p for p in (tmp_path / "c").rglob("*") if p.is_file()]]
        assert len(files) > 6
        for f in files:
            assert stat.S_IMODE(f.stat().st_mode) == 0o644, f
        os.umask(0o077)
        atomic_write_bytes(tmp_path / "private.txt", b"x")
        assert stat.S_IMODE((tmp_path / "private.txt").stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_a_write_through_a_symlink_is_refused_and_the_target_kept(tmp_path) -> None:
    g = chain(tmp_path)
    (tmp_path / "out").mkdir()
    precious = tmp_path / "precious.ply"
    precious.write_text("do not clobber")
    (tmp_path / "out" / "result.xyz").symlink_to(precious)
    with pytest.raises(GraphError) as info:
        g.run(cache_dir=tmp_path / "c")
    assert "nodes.save.params.path" in str(info.value) and "symbolic link" in str(info.value)
    assert precious.read_text() == "do not clobber"
    with pytest.raises(UserError, match="symbolic link"), \
            atomic_output(tmp_path / "out" / "result.xyz"):
        pass
    assert precious.read_text() == "do not clobber"


def test_two_writers_on_one_file_are_a_validation_error(tmp_path) -> None:
    g = chain(tmp_path)
    g.add("io.write_points", id="again", points=OutputRef("load", "points"),
          path="out/result.xyz")
    with pytest.raises(GraphError) as info:
        g.check()
    msg = str(info.value)
    assert "nodes.again.params.path" in msg and "nodes.save.params.path" in msg
    assert "is also written by" in msg and "(1 problem)" in msg


def test_a_killed_writers_temp_file_is_removed_by_the_next_write(tmp_path) -> None:
    target = tmp_path / "x.xyz"
    p = subprocess.Popen([sys.executable, "-c",
                          "import sys, time\n"
                          "from curveflow.graph.atomic import atomic_output\n"
                          f"with atomic_output({str(target)!r}) as tmp:\n"
                          "    open(tmp, 'w').write('half')\n"
                          "    print(tmp, flush=True)\n"
                          "    time.sleep(60)\n"], stdout=subprocess.PIPE, text=True)
    tmp = Path(p.stdout.readline().strip())
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    assert tmp.exists() and not target.exists()
    atomic_write_bytes(target, b"whole\n")
    assert target.read_bytes() == b"whole\n" and not tmp.exists()
    assert remove_stale_temps(tmp_path) == 0


@pytest.mark.slow
def test_sigkill_while_writing_2m_points_leaves_no_partial_file(tmp_path) -> None:
    np.save(tmp_path / "big.npy", np.random.default_rng(0).random((2_000_000, 3)))
    np.savetxt(tmp_path / "small.xyz", np.random.default_rng(1).random((10, 3)))
    graph = tmp_path / "g.json"
    graph.write_text(json.dumps({"curveflow": 1, "name": "big", "nodes": {
        "load": {"type": "io.read_points", "params": {"path": "big.npy"}},
        "save": {"type": "io.write_points", "params": {"path": "out/big.xyz"},
                 "inputs": {"points": "load.points"}}}}))
    cmd = [sys.executable, "-m", "curveflow", "run", str(graph), "--quiet", "--no-cache"]
    p = subprocess.Popen(cmd, stderr=subprocess.PIPE)
    out = tmp_path / "out"
    deadline = time.monotonic() + 120
    temps: list[Path] = []
    while time.monotonic() < deadline and p.poll() is None:
        temps = [t for t in out.glob(".big.xyz.tmp-*") if t.stat().st_size > 1 << 20] \
            if out.exists() else []
        if temps:
            break
        time.sleep(0.05)
    assert temps, "the writer never started writing"
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    assert not (out / "big.xyz").exists()  # nothing partial at the destination
    assert list(out.glob(".big.xyz.tmp-*"))  # the killed writer's temp file is left
    again = subprocess.run([*cmd, "--set", f"load.path={tmp_path / 'small.xyz'}"],
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert np.loadtxt(out / "big.xyz").shape == (10, 3)
    assert list(out.glob(".big.xyz.tmp-*")) == []  # cleaned by the later run
    shutil.rmtree(out)


def test_a_write_that_cannot_be_made_names_the_target_not_a_temp_file(tmp_path) -> None:
    from curveflow.graph.errors import is_user_error

    target = "/proc/curveflow-nope.svg"  # a folder where no file can be created
    with pytest.raises(OSError) as info:
        atomic_write_bytes(target, b"x")
    assert target in str(info.value) and ".tmp-" not in str(info.value)
    assert is_user_error(info.value)
    g = chain(tmp_path)
    g.save(tmp_path / "g.json")
    p = subprocess.run([sys.executable, "-m", "curveflow", "graph", str(tmp_path / "g.json"),
                        "--format", "svg", "--out", "/proc/curveflow-nope.svg"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "/proc/curveflow-nope.svg" in p.stderr and ".tmp-" not in p.stderr


@pytest.mark.parametrize("action", ["info", "prune", "clear"])
def test_cache_commands_refuse_a_file_as_the_cache_folder(tmp_path, capsys, action) -> None:
    from curveflow.cli import main

    victim = tmp_path / "cloud.xyz"
    victim.write_text("1 2 3\n")
    assert main(["cache", action, "--cache-dir", str(victim)]) == 2
    err = capsys.readouterr().err
    assert "is not a folder" in err and str(victim) in err
    assert victim.read_text() == "1 2 3\n"
