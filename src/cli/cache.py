"""``curveflow cache info|prune|clear``: inspect, prune or clear the disk cache.

An entry is *stale* when the code that made it no longer exists: its node type's code
fingerprint (its modules' sources and its libraries' versions) is no longer the one it
was made with, or its node type is not installed any more. Stale entries are never
served (their keys can no longer be computed); ``prune`` removes them, the blobs nothing
refers to any more, the temporary files of killed runs and older cache formats.
"""

from __future__ import annotations

import argparse
from functools import cache

from curveflow.cli.common import add_cache_dir, cache_dir
from curveflow.graph.errors import UserError
from curveflow.graph.fingerprint import spec_fingerprint
from curveflow.graph.registry import REGISTRY
from curveflow.graph.store import DiskStore, Manifest

NAME = "cache"
HELP = "inspect, prune or clear the disk cache"


def add_arguments(c: argparse.ArgumentParser) -> None:
    c.add_argument("action", choices=["info", "prune", "clear"],
                   help="info: sizes and stale entries; prune: remove what no current code "
                        "can use; clear: remove everything")
    add_cache_dir(c)


@cache
def _code(node_type: str) -> str | None:
    spec = REGISTRY.get(node_type)
    return None if spec is None else spec_fingerprint(spec)


def current(m: Manifest) -> bool:
    """Was ``m`` made by the code its node type has now?"""
    return _code(m.node_type) == m.code


def run(args: argparse.Namespace) -> int:
    folder = cache_dir(args)
    if folder.exists() and not folder.is_dir():
        raise UserError(f"--cache-dir {folder} is not a folder (a cache folder is a "
                        "directory curveflow made, or none yet)")
    store = DiskStore(folder)
    if args.action == "info":
        info = store.info(current)
        old = (f"; {info['old_format_bytes'] / 1e6:.1f} MB in older cache formats"
               if info["old_format_bytes"] else "")
        print(f"cache {info['path']}: {info['tasks']} task entries, {info['blobs']} blobs, "
              f"{info['bytes'] / 1e6:.1f} MB; {info['stale']} entries made by code that no "
              f"longer exists (curveflow cache prune removes them){old}")
    elif args.action == "prune":
        s = store.prune(current)
        print(f"pruned {store.root}: {s.tasks} stale entries, {s.blobs} unused blobs, "
              f"{s.temps} temporary files, {s.old_formats} older formats "
              f"({s.bytes / 1e6:.1f} MB)")
    else:
        store.clear()
        print(f"cleared {store.root}")
    return 0
