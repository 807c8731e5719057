"""User errors and bugs kept apart (issue 9, item 2): a user error exits 2 with one
message naming the node and the field; anything else escaping a node is an internal error
— exit 1, said to be a bug, the traceback kept on the record, in --report and in a file
whose path is printed, and the original exception chained."""

from __future__ import annotations

import errno
import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from curveflow.graph import Graph, Input, InputError, Output, Params, Registry, RunError, node
from curveflow.graph.errors import is_user_error

PLUGIN = '''
import numpy as np
from pydantic import Field

from curveflow.graph import InputError, Output, Params, node


class SizeParams(Params):
    size: int = Field(3, ge=1, le=100, description="How many numbers.")


@node("bugdemo.broadcast", version="1", outputs={"value": Output(float)})
def broadcast(params: SizeParams) -> dict:
    """A deliberate bug: adds arrays whose shapes cannot broadcast."""
    return {"value": float((np.ones(params.size) + np.ones(params.size + 1)).sum())}


@node("bugdemo.index", version="1", outputs={"value": Output(float)})
def index(params: SizeParams) -> dict:
    """A deliberate bug that is no ValueError."""
    return {"value": float([1.0, 2.0][params.size])}


@node("bugdemo.refuse", version="1", outputs={"value": Output(float)})
def refuse(params: SizeParams) -> dict:
    """Refuses its input the right way."""
    raise InputError(f"size: {params.size} points are too few for a curve (need ≥ 10)")
'''


@pytest.fixture(scope="module")
def plugin_site(tmp_path_factory) -> Path:
    site = tmp_path_factory.mktemp("site")
    (site / "cf_bug_plugin.py").write_text(textwrap.dedent(PLUGIN))
    dist = site / "cf_bug_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: cf-bug-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[curveflow.nodes]\nbug = cf_bug_plugin\n")
    return site


def run_cli(site: Path, tmp_path: Path, node_type: str, params: dict, *extra: str):
    graph = tmp_path / "g.json"
    graph.write_text(json.dumps({"curveflow": 1, "name": "bugs", "nodes": {
        "n": {"type": node_type, "params": params}}}))
    env = {"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path),
           "TMPDIR": str(tmp_path)}
    return subprocess.run([sys.executable, "-m", "curveflow", "run", str(graph), "--quiet",
                           "--cache-dir", str(tmp_path / "c"), *extra],
                          capture_output=True, text=True, timeout=180, env=env)


def assert_internal(p: subprocess.CompletedProcess, tmp_path: Path, exc_name: str) -> None:
    assert p.returncode == 1, p.stderr
    assert "internal error (a bug" in p.stderr and "nodes.n (bugdemo." in p.stderr
    assert "Traceback" not in p.stderr  # the traceback goes to a file, not the terminal
    where = p.stderr.split("the traceback is in ", 1)[1].split(" ", 1)[0]
    text = Path(where).read_text()
    assert text.startswith("Traceback") and exc_name in text and "cf_bug_plugin.py" in text
    report = json.loads((tmp_path / "r.json").read_text())["nodes"]["n"]
    assert report["internal"] is True and exc_name in report["traceback"]


def test_a_bug_that_is_no_value_error_exits_1_and_says_it_is_internal(plugin_site,
                                                                        tmp_path) -> None:
    p = run_cli(plugin_site, tmp_path, "bugdemo.index", {"size": 5},
                "--report", str(tmp_path / "r.json"))
    assert_internal(p, tmp_path, "IndexError")


@pytest.mark.parametrize("executor", ["threads", "processes"])
def test_a_numpy_broadcast_bug_exits_1_and_says_it_is_internal(plugin_site, tmp_path,
                                                               executor) -> None:
    """A bare ValueError is a bug, also when it is raised in a worker process."""
    p = run_cli(plugin_site, tmp_path, "bugdemo.broadcast", {"size": 3},
                "--report", str(tmp_path / "r.json"), "--executor", executor,
                "--workers", "1")
    assert_internal(p, tmp_path, "could not be broadcast")


def test_a_bad_param_still_exits_2_naming_the_field(plugin_site, tmp_path) -> None:
    p = run_cli(plugin_site, tmp_path, "bugdemo.broadcast", {"size": 0})
    assert p.returncode == 2, p.stderr
    assert "nodes.n.params.size: must be ≥ 1 (got 0)" in p.stderr
    assert "Traceback" not in p.stderr and "internal" not in p.stderr


def test_an_input_error_in_a_body_exits_2_naming_node_and_field(plugin_site,
                                                                tmp_path) -> None:
    p = run_cli(plugin_site, tmp_path, "bugdemo.refuse", {"size": 4})
    assert p.returncode == 2, p.stderr
    assert "nodes.n (bugdemo.refuse) failed: size: 4 points are too few" in p.stderr
    assert "Traceback" not in p.stderr and "internal" not in p.stderr


def test_the_original_exception_stays_chained_in_the_api() -> None:
    reg = Registry()

    @node("t.bug", version="1", outputs={"value": Output(float)}, registry=reg)
    def bug(params: Params) -> dict:
        """Divides by zero."""
        return {"value": 1 / 0}

    g = Graph("chain", registry=reg)
    g.add("t.bug", id="b")
    with pytest.raises(RunError) as info:
        g.run(use_cache=False, executor="serial")
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    failure = info.value.failures[0]
    assert not failure.user_error and "ZeroDivisionError" in failure.traceback
    assert "internal error" in str(failure) and "nodes.b (t.bug)" in str(failure)
    assert info.value.result.records["b"].internal


@pytest.mark.parametrize(("exc", "user"), [
    (InputError("bad"), True),
    (FileNotFoundError(errno.ENOENT, "no such file", "x.xyz"), True),
    (PermissionError(errno.EACCES, "denied", "x.xyz"), True),
    (IsADirectoryError(errno.EISDIR, "is a directory", "x"), True),
    (NotADirectoryError(errno.ENOTDIR, "not a directory", "x/y"), True),
    (OSError(errno.ENOSPC, "No space left on device"), True),
    (OSError("Not a gzipped file"), False),  # a library's format complaint: no errno
    (OSError(errno.EBADF, "Bad file descriptor"), False),  # a bug
    (ZeroDivisionError(), False),
    (ValueError("operands could not be broadcast together"), False),  # numpy: a bug
    (np.linalg.LinAlgError("Singular matrix"), False),
    (TypeError("bad"), False),
    (KeyError("k"), False),
])
def test_the_one_rule(exc: BaseException, user: bool) -> None:
    assert is_user_error(exc) is user


def test_the_cli_applies_the_same_rule_at_top_level(tmp_path, capsys, monkeypatch) -> None:
    from curveflow.cli import main
    from curveflow.cli.catalogue import schema

    def broken(args):
        raise KeyError("a bug in a command")

    monkeypatch.setattr(schema, "run", broken)
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    assert main(["schema"]) == 1
    err = capsys.readouterr().err
    assert "internal error (a bug" in err and "KeyError" in err
    where = err.split("the traceback is in ", 1)[1].split(";", 1)[0]
    assert "a bug in a command" in Path(where).read_text()



def test_a_failing_list_item_fails_its_node_while_its_siblings_still_run(tmp_path) -> None:
    """One item of a mapped node fails while its siblings are running or queued: the
    node fails with that item's message and the run reports it; the siblings are
    cancelled or ignored when they end (the scheduler once crashed with a KeyError)."""
    reg = Registry()

    @node("t.items", version="1", outputs={"values": Output(float, many=True)}, registry=reg)
    def items(params: Params) -> dict:
        """Six numbers, 0 first."""
        return {"values": [float(i) for i in range(6)]}

    @node("t.fail_first", version="1", inputs={"value": Input(float)},
          outputs={"value": Output(float)}, registry=reg)
    def fail_first(params: Params, value: float) -> dict:
        """Refuses item 0 at once; the others take a while."""
        if value == 0:
            raise InputError(f"value: item refused (got {value})")
        time.sleep(0.2)
        return {"value": value}

    g = Graph("siblings", registry=reg)
    s = g.add("t.items", id="s")
    g.add("t.fail_first", id="f", value=s.values)
    r = g.run(cache_dir=tmp_path / "c", executor="threads", workers=2, raise_on_error=False)
    assert r.records["f"].status == "failed"
    assert "list item 0 of 6" in r.records["f"].error, r.records["f"].error
    assert "item refused" in r.records["f"].error
