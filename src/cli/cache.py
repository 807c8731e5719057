"""``curveflow cache info|clear``: inspect or clear the disk cache."""

from __future__ import annotations

import argparse

from curveflow.cli.common import add_cache_dir, cache_dir
from curveflow.graph.store import DiskStore

NAME = "cache"
HELP = "inspect or clear the disk cache"


def add_arguments(c: argparse.ArgumentParser) -> None:
    c.add_argument("action", choices=["info", "clear"])
    add_cache_dir(c)


def run(args: argparse.Namespace) -> int:
    store = DiskStore(cache_dir(args))
    if args.action == "info":
        info = store.info()
        print(f"cache {info['path']}: {info['tasks']} task entries, {info['blobs']} blobs, "
              f"{info['bytes'] / 1e6:.1f} MB")
    else:
        store.clear()
        print(f"cleared {store.root}")
    return 0
