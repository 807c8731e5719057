"""Cache keys: stable hashes over canonical JSON (never Python's ``hash()``).

A task key is a Merkle hash of the node type, its version, its canonical params, the
keys of the upstream values and the content fingerprints of the files the node reads.
Keys follow the graph's structure, so computing them never touches array data.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

__all__ = ["canonical_json", "digest", "file_digest", "task_key", "value_key"]

_CHUNK = 1 << 22


def canonical_json(obj: Any) -> str:
    """Sorted keys, no whitespace, non-finite floats spelled out: one text per value."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                      default=_default)


def _default(obj: Any) -> Any:
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot fingerprint {type(obj).__name__}")


def digest(*parts: str | bytes) -> str:
    """blake2b-160 hex digest of the parts (length-prefixed, so parts cannot run together)."""
    h = hashlib.blake2b(digest_size=20)
    for part in parts:
        data = part.encode() if isinstance(part, str) else part
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def task_key(type_name: str, version: str, params: dict[str, Any],
             inputs: dict[str, Any], files: dict[str, str]) -> str:
    """Key of one execution of a node: same key ⇔ same result."""
    doc = {"type": type_name, "version": version, "params": params, "inputs": inputs,
           "files": files}
    return digest("task", canonical_json(doc))


def value_key(task: str, port: str, index: int | None = None) -> str:
    """Key of one output value (``index`` for the items of a list output)."""
    return digest("value", task, port, "" if index is None else str(index))


def file_digest(path: str | os.PathLike[str]) -> str:
    """blake2b of a file's content, read in chunks."""
    h = hashlib.blake2b(digest_size=20)
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


class FileFingerprints:
    """Content digests of files with a size + mtime fast path.

    A file whose (size, mtime_ns) is unchanged since it was last hashed is not re-read;
    any change of either re-hashes the content. ``memo_dir`` keeps the memo across
    processes (one small JSON file per path, written atomically).
    """

    def __init__(self, memo_dir: Path | None = None) -> None:
        self._memo: dict[str, tuple[int, int, str]] = {}
        self._dir = memo_dir

    def _memo_file(self, path: str) -> Path | None:
        return self._dir / f"{digest('path', path)}.json" if self._dir else None

    def __call__(self, path: str) -> str:
        st = os.stat(path)
        stamp = (st.st_size, st.st_mtime_ns)
        hit = self._memo.get(path)
        memo_file = self._memo_file(path)
        if hit is None and memo_file is not None and memo_file.exists():
            try:
                size, mtime, dig = json.loads(memo_file.read_text())
                hit = (int(size), int(mtime), str(dig))
            except (ValueError, OSError):
                hit = None
        if hit is not None and hit[:2] == stamp:
            self._memo[path] = hit
            return hit[2]
        dig = file_digest(path)
        self._memo[path] = (*stamp, dig)
        if memo_file is not None:
            from curveflow.graph.store import atomic_write_bytes

            atomic_write_bytes(memo_file, json.dumps([*stamp, dig]).encode())
        return dig

    def unchanged(self, path: str, recorded: str) -> bool:
        """Does ``path`` still exist with the content digest ``recorded``?"""
        try:
            return self(path) == recorded
        except OSError:
            return False
