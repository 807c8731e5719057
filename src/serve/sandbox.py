"""The served folder: every file the app reads or writes lies inside ``--root``.

A path given by a client is taken relative to the root, written with ``/``; it may not
be absolute, contain ``..`` or reach outside the root through a symbolic link (the
check compares real paths, so a link inside the root that points outside is refused
too). File params of the nodes of a graph are checked the same way once they are
resolved against the graph's folder (see :meth:`Root.contains`).
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

__all__ = ["OutsideRoot", "Root"]


class OutsideRoot(Exception):
    """A client path that is malformed or leads outside the served folder."""


@dataclass(frozen=True)
class Root:
    """The served folder (a real, absolute path)."""

    path: Path

    @classmethod
    def at(cls, folder: str | os.PathLike[str]) -> Root:
        p = Path(os.path.realpath(folder))
        if not p.is_dir():
            raise NotADirectoryError(f"--root {folder}: not a folder")
        return cls(p)

    def contains(self, path: str | os.PathLike[str]) -> bool:
        """Is ``path`` (absolute, or relative to the working directory) inside the root
        once every symbolic link is followed?"""
        real = Path(os.path.realpath(path))
        return real == self.path or self.path in real.parents

    def resolve(self, rel: Any, *, must_exist: bool = False) -> Path:
        """The absolute path of the client path ``rel`` ("" or "." is the root itself)."""
        if not isinstance(rel, str):
            raise OutsideRoot(f"a path must be a string (got {type(rel).__name__})")
        if "\x00" in rel or "\\" in rel:
            raise OutsideRoot(f"{rel!r}: a path may not contain NUL or backslashes")
        pure = PurePosixPath(rel)
        if pure.is_absolute() or rel.startswith("~"):
            raise OutsideRoot(f"{rel!r}: give a path relative to the served folder")
        if ".." in pure.parts:
            raise OutsideRoot(f"{rel!r}: '..' is not allowed in a path")
        full = self.path.joinpath(*pure.parts)
        if not self.contains(full):
            raise OutsideRoot(f"{rel!r}: leads outside the served folder (a symbolic link?)")
        if must_exist and not full.exists():
            raise FileNotFoundError(f"{rel}: no such file or folder in the served folder")
        return full

    def relative(self, path: str | os.PathLike[str]) -> str:
        """``path`` as a client path (``/``-separated, relative to the root)."""
        rel = Path(os.path.realpath(path)).relative_to(self.path)
        return rel.as_posix() if rel.parts else ""

    def listing(self, rel: str, extensions: frozenset[str] = frozenset()) -> list[dict[str, Any]]:
        """Folders, then files (only those ending in one of ``extensions`` when given), by
        name; hidden entries and links leading outside the root are left out."""
        folder = self.resolve(rel, must_exist=True)
        if not folder.is_dir():
            raise NotADirectoryError(f"{rel}: not a folder")
        entries = []
        for child in folder.iterdir():
            if child.name.startswith(".") or not self.contains(child):
                continue
            try:
                st = child.stat()
            except OSError:
                continue
            is_dir = stat.S_ISDIR(st.st_mode)
            if not is_dir and (not stat.S_ISREG(st.st_mode) or (extensions and
                               child.suffix.lower().lstrip(".") not in extensions)):
                continue
            entries.append({"name": child.name,
                            "path": (PurePosixPath(rel) / child.name).as_posix(),
                            "kind": "folder" if is_dir else "file",
                            "size": None if is_dir else st.st_size,
                            "modified": st.st_mtime})
        entries.sort(key=lambda e: (e["kind"] != "folder", e["name"].lower()))
        return entries
