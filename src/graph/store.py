"""The two-layer result cache: per-process memory and a pickle-free disk store.

The cache is split, as in Hamilton, into *manifests* (task key → what the task
produced: value keys, port types, JSON metadata, blob references, files written) and
*blobs* (content-addressed ``.npz`` files of the values' arrays). A fully cached run reads
only manifests; blobs are read when a value is actually needed.

Disk layout under ``cache_dir``::

    v1/tasks/ab/<task key>.json   manifest, with a checksum of its own content
    v1/blobs/cd/<blake2b>.npz     arrays of one value, named by their content digest
    v1/files/<path digest>.json   size + mtime → content digest memo of input files

Every file is written to a temporary name in the same folder and renamed into place
(atomic on POSIX), so a reader never sees half a file and two processes sharing a cache
directory can only race to write identical content. A manifest that fails to parse or
whose checksum is wrong, and a blob whose size or digest is wrong, is reported with a
warning and treated as a miss, so the value is recomputed.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import shutil
import tempfile
import threading
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from curveflow.graph.keys import canonical_json, digest
from curveflow.graph.ports import decode_value, encode_value

__all__ = ["Cache", "CorruptEntry", "DiskStore", "MemoryStore", "atomic_write_bytes",
           "default_cache_dir"]

FORMAT = 1
_log = logging.getLogger("curveflow.cache")


def default_cache_dir() -> Path:
    """``$CURVEFLOW_CACHE_DIR``, else ``$XDG_CACHE_HOME/curveflow``, else
    ``~/.cache/curveflow``."""
    env = os.environ.get("CURVEFLOW_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "curveflow"


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder + rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


class CorruptEntry(Exception):
    """A cache entry that exists but cannot be trusted."""


@dataclass(frozen=True)
class Entry:
    """One stored output value."""

    key: str
    type: str
    meta: dict[str, Any]
    blob: dict[str, Any] | None  # {"digest", "size"} of the .npz, None if no arrays


@dataclass(frozen=True)
class Manifest:
    """What one task produced. ``outputs[port]`` lists its values (one unless the port
    is a list output); ``files`` maps written paths to content digests."""

    task: str
    node_type: str
    outputs: dict[str, list[Entry]]
    files: dict[str, str]
    seconds: float
    summary: dict[str, str]

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "task": self.task,
            "node_type": self.node_type,
            "outputs": {p: [e.__dict__ for e in es] for p, es in self.outputs.items()},
            "files": self.files,
            "seconds": self.seconds,
            "summary": self.summary,
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Manifest:
        outputs = {p: [Entry(**e) for e in es] for p, es in d["outputs"].items()}
        return cls(d["task"], d["node_type"], outputs, dict(d["files"]), float(d["seconds"]),
                   dict(d["summary"]))


class MemoryStore:
    """Per-process layer: manifests and live values, evicted least-recently-used past
    ``max_bytes`` of array data."""

    def __init__(self, max_bytes: int = 2 << 30) -> None:
        self.max_bytes = max_bytes
        self._manifests: dict[str, Manifest] = {}
        self._values: OrderedDict[str, tuple[Any, int]] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def manifest(self, task: str) -> Manifest | None:
        return self._manifests.get(task)

    def put_manifest(self, m: Manifest) -> None:
        self._manifests[m.task] = m

    def value(self, key: str) -> Any:
        with self._lock:
            hit = self._values.get(key)
            if hit is None:
                raise KeyError(key)
            self._values.move_to_end(key)
            return hit[0]

    def put_value(self, key: str, value: Any, nbytes: int) -> None:
        with self._lock:
            if key in self._values:
                return
            self._values[key] = (value, nbytes)
            self._bytes += nbytes
            while self._bytes > self.max_bytes and len(self._values) > 1:
                _, (_, n) = self._values.popitem(last=False)
                self._bytes -= n

    def drop(self, task: str) -> None:
        self._manifests.pop(task, None)

    def clear(self) -> None:
        with self._lock:
            self._manifests.clear()
            self._values.clear()
            self._bytes = 0


class DiskStore:
    """Pickle-free on-disk layer (see the module docstring for the layout)."""

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)
        self.base = self.root / f"v{FORMAT}"

    def _task_path(self, task: str) -> Path:
        return self.base / "tasks" / task[:2] / f"{task}.json"

    def _blob_path(self, dig: str) -> Path:
        return self.base / "blobs" / dig[:2] / f"{dig}.npz"

    @property
    def files_dir(self) -> Path:
        return self.base / "files"

    def manifest(self, task: str) -> Manifest | None:
        path = self._task_path(task)
        try:
            text = path.read_bytes()
        except FileNotFoundError:
            return None
        try:
            doc = json.loads(text)
            check = doc.pop("checksum")
            if digest(canonical_json(doc)) != check or doc.get("format") != FORMAT:
                raise ValueError("checksum mismatch")
            return Manifest.from_json(doc)
        except (ValueError, KeyError, TypeError) as exc:
            _log.warning("cache entry %s is corrupt (%s); recomputing", path, exc)
            self.drop(task)
            return None

    def put_manifest(self, m: Manifest) -> None:
        doc = m.to_json()
        doc["checksum"] = digest(canonical_json(doc))
        atomic_write_bytes(self._task_path(m.task), json.dumps(doc).encode())

    def put_arrays(self, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        data = buf.getvalue()
        dig = digest(data)
        path = self._blob_path(dig)
        if not (path.exists() and path.stat().st_size == len(data)):
            atomic_write_bytes(path, data)
        return {"digest": dig, "size": len(data)}

    def arrays(self, blob: dict[str, Any]) -> dict[str, np.ndarray]:
        path = self._blob_path(blob["digest"])
        try:
            data = path.read_bytes()
        except FileNotFoundError as exc:
            raise CorruptEntry(f"blob {path} is missing") from exc
        if len(data) != blob["size"] or digest(data) != blob["digest"]:
            raise CorruptEntry(f"blob {path} is truncated or corrupt")
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                return {k: npz[k] for k in npz.files}
        except (ValueError, OSError) as exc:
            raise CorruptEntry(f"blob {path} cannot be read: {exc}") from exc

    def drop(self, task: str) -> None:
        with contextlib.suppress(OSError):
            self._task_path(task).unlink()

    def info(self) -> dict[str, Any]:
        def walk(sub: str) -> Iterator[Path]:
            d = self.base / sub
            return (p for p in d.rglob("*") if p.is_file()) if d.exists() else iter(())

        tasks = list(walk("tasks"))
        blobs = list(walk("blobs"))
        size = sum(p.stat().st_size for p in [*tasks, *blobs])
        return {"path": str(self.root), "tasks": len(tasks), "blobs": len(blobs), "bytes": size}

    def clear(self) -> None:
        if self.base.exists():
            shutil.rmtree(self.base)


def _nbytes(arrays: dict[str, np.ndarray]) -> int:
    return sum(int(a.nbytes) for a in arrays.values())


class Cache:
    """Memory in front of an optional disk store."""

    def __init__(self, memory: MemoryStore, disk: DiskStore | None) -> None:
        self.memory = memory
        self.disk = disk

    def manifest(self, task: str) -> Manifest | None:
        m = self.memory.manifest(task)
        if m is None and self.disk is not None:
            m = self.disk.manifest(task)
            if m is not None:
                self.memory.put_manifest(m)
        return m

    def put(self, task: str, node_type: str, outputs: dict[str, list[Any]],
            value_keys: dict[str, list[str]], files: dict[str, str], seconds: float,
            summary: dict[str, str]) -> Manifest:
        entries: dict[str, list[Entry]] = {}
        for port, values in outputs.items():
            entries[port] = []
            for value, key in zip(values, value_keys[port], strict=True):
                name, meta, arrays = encode_value(value)
                blob = None
                if self.disk is not None and arrays:
                    blob = self.disk.put_arrays(arrays)
                entries[port].append(Entry(key, name, meta, blob))
                self.memory.put_value(key, value, _nbytes(arrays))
        m = Manifest(task, node_type, entries, files, seconds, summary)
        if self.disk is not None:
            self.disk.put_manifest(m)
        self.memory.put_manifest(m)
        return m

    def load(self, entry: Entry) -> Any:
        """The value of ``entry``; raises :class:`CorruptEntry` when it cannot be read."""
        try:
            return self.memory.value(entry.key)
        except KeyError:
            pass
        if entry.blob is None:
            arrays: dict[str, np.ndarray] = {}
        elif self.disk is None:
            raise CorruptEntry(f"value {entry.key} is not in memory and there is no disk cache")
        else:
            arrays = self.disk.arrays(entry.blob)
        try:
            value = decode_value(entry.type, entry.meta, arrays)
        except (KeyError, ValueError, TypeError) as exc:
            raise CorruptEntry(f"value {entry.key} cannot be decoded: {exc}") from exc
        self.memory.put_value(entry.key, value, _nbytes(arrays))
        return value

    def drop(self, task: str) -> None:
        self.memory.drop(task)
        if self.disk is not None:
            self.disk.drop(task)
