"""Cache keys: stable hashes over canonical JSON (never Python's ``hash()``).

A task key is a Merkle hash of the node type, its version, the fingerprint of the code
that computes it (:mod:`curveflow.graph.fingerprint`), its canonical params, the keys of
the upstream values and the content digests of the files the node reads. Keys follow the
graph's structure, so computing them never touches array data.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import stat
from pathlib import Path
from typing import Any

from curveflow.graph.atomic import atomic_write_bytes
from curveflow.graph.errors import InputError

__all__ = ["FileFingerprints", "canonical_json", "digest", "file_digest", "task_key",
           "value_key"]

_CHUNK = 1 << 22
_log = logging.getLogger("curveflow.cache")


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


def task_key(type_name: str, version: str, code: str, params: dict[str, Any],
             inputs: dict[str, Any], files: dict[str, str]) -> str:
    """Key of one execution of a node: same key ⇔ same result. ``code`` is the node's
    code fingerprint."""
    doc = {"type": type_name, "version": version, "code": code, "params": params,
           "inputs": inputs, "files": files}
    return digest("task", canonical_json(doc))


def value_key(task: str, port: str, index: int | None = None) -> str:
    """Key of one output value (``index`` for the items of a list output)."""
    return digest("value", task, port, "" if index is None else str(index))


def file_digest(path: str | os.PathLike[str]) -> str:
    """blake2b of a regular file's content, read in chunks."""
    h = hashlib.blake2b(digest_size=20)
    with open(path, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            raise InputError(f"{os.fspath(path)} is not a regular file")
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def regular_file_stat(path: str) -> os.stat_result:
    """``os.stat`` of a path that must be a regular file: a directory, a FIFO or a
    device (``/dev/zero``) is refused before anything opens it (reading one would hang
    or never end)."""
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        kind = ("a directory" if stat.S_ISDIR(st.st_mode) else
                "a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode) else
                "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else
                "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise InputError(f"{path} is {kind}; curveflow reads regular files only")
    return st


class FileFingerprints:
    """Content digests of files, with a fast path.

    A file whose (size, mtime, ctime, inode, device) is unchanged since it was last
    hashed is not re-read; any change of one of them re-hashes the content. The inode
    change time ``st_ctime_ns`` and the inode number cannot be set back by ``touch -d``,
    ``cp -p``, tar or rsync, which restore only the size and the mtime. ``verify=True``
    ignores the memo of earlier runs: every file is hashed once per run
    (``--verify-inputs``).

    ``memo_dir`` keeps the memo across processes (one small JSON file per path, written
    atomically); a memo that cannot be read is ignored and rewritten, one that cannot be
    written only costs the next process a re-hash.
    """

    def __init__(self, memo_dir: Path | None = None, *, verify: bool = False) -> None:
        self._memo: dict[str, tuple[tuple[int, ...], str]] = {}
        self._dir = memo_dir
        self.verify = verify

    def _memo_file(self, path: str) -> Path | None:
        return self._dir / f"{digest('path', path)}.json" if self._dir else None

    def _read_memo(self, memo_file: Path) -> tuple[tuple[int, ...], str] | None:
        try:
            doc = json.loads(memo_file.read_bytes())
            stamp, dig = doc["stamp"], doc["digest"]
            if not (isinstance(stamp, list) and all(type(v) is int for v in stamp)
                    and isinstance(dig, str)):
                raise ValueError("malformed")
            return tuple(stamp), dig
        except FileNotFoundError:
            return None
        except (OSError, ValueError, TypeError, KeyError) as exc:
            _log.warning("file memo %s is corrupt (%s); re-hashing", memo_file, exc)
            return None

    def __call__(self, path: str) -> str:
        st = regular_file_stat(path)
        stamp = (st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino, st.st_dev)
        memo_file = self._memo_file(path)
        hit = self._memo.get(path)
        if hit is None and memo_file is not None and not self.verify:
            hit = self._read_memo(memo_file)
        if hit is not None and hit[0] == stamp:  # with verify: hashed in this run
            self._memo[path] = hit
            return hit[1]
        dig = file_digest(path)
        self._memo[path] = (stamp, dig)
        if memo_file is not None:
            try:
                atomic_write_bytes(memo_file, json.dumps({"stamp": stamp, "digest": dig})
                                   .encode())
            except OSError as exc:
                _log.warning("cannot write the file memo %s (%s)", memo_file, exc)
        return dig

    def unchanged(self, path: str, recorded: str) -> bool:
        """Does ``path`` still exist, as a regular file, with the digest ``recorded``?"""
        try:
            return self(path) == recorded
        except (OSError, InputError):
            return False
