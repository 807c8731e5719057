"""Atomic file output: the one writer every file curveflow creates goes through.

A reader of ``path`` sees either the old file or the complete new one, never a half-written
file, also when the writer raises or the process is killed:

1. the content goes to a temporary file ``.<name>.tmp-<host>-<pid>-<random><ext>`` in the
   target's folder (same file system, so the rename is atomic; the extension is kept
   because libraries such as Open3D and laspy choose the format from it);
2. the temporary file is renamed onto ``path``.

The temporary file is created with mode ``0o666`` filtered by the user's umask, as
``open()`` would create the target, so outputs and a cache shared between users are
readable as the umask allows (``mkstemp`` would give ``0o600``).

A run killed between 1 and 2 leaves its temporary file behind. The next write to the same
target removes the temporary files of that name whose writer process is gone (same host,
pid no longer alive); ``curveflow cache prune`` does the same for the whole cache.

A target that is a symbolic link is refused (:class:`~curveflow.graph.errors.InputError`):
writing through it would clobber whatever file it points to, and renaming over it would
silently turn the link into a file. Symbolic links in the *folders* above the target are
followed as usual.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import socket
from collections.abc import Iterator
from hashlib import blake2b
from pathlib import Path

from curveflow.graph.errors import InputError

__all__ = ["atomic_output", "atomic_write_bytes", "check_writable_target",
           "remove_stale_temps"]

_HOST = blake2b(socket.gethostname().encode(), digest_size=3).hexdigest()
_TEMP = re.compile(r"^\.(?P<name>.+)\.tmp-(?P<host>[0-9a-f]{6})-(?P<pid>\d+)-[0-9a-f]+")


def check_writable_target(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` cannot be the target of a write, or None when it can.

    Refused: a symbolic link (see the module docstring), a directory, and a path whose
    first existing ancestor is not a folder.
    """
    final = os.path.abspath(os.fspath(path))
    if os.path.islink(final):
        return (f"{final} is a symbolic link (to {os.readlink(final)}); curveflow does not "
                "write through links: remove the link or give the real file's path")
    if os.path.isdir(final):
        return f"{final} is a directory, not a file"
    parent = os.path.dirname(final)
    while not os.path.lexists(parent) and os.path.dirname(parent) != parent:
        parent = os.path.dirname(parent)  # up to the first ancestor that exists
    if not os.path.isdir(parent):
        return f"cannot create {final}: {parent} is not a folder"
    return None


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_temps(folder: str | os.PathLike[str], name: str | None = None) -> int:
    """Delete the temporary files left in ``folder`` by killed writers of this host (of
    target ``name`` only, when given); returns how many were removed."""
    removed = 0
    try:
        entries = os.scandir(folder)
    except OSError:
        return 0
    with entries:
        for entry in entries:
            m = _TEMP.match(entry.name)
            if m is None or (name is not None and m["name"] != name):
                continue
            if m["host"] == _HOST and not _alive(int(m["pid"])):
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)
                    removed += 1
    return removed


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[str]:
    """Yield a temporary path next to ``path``; on success move it onto ``path``.

    Missing parent folders are created. On any exception the temporary file is deleted
    and ``path`` is left untouched. Raises :class:`InputError` when ``path`` is a
    symbolic link or a directory.

    Returns (via ``with ... as tmp``) the temporary path, as a ``str``, to write to.
    """
    final = os.path.abspath(os.fspath(path))
    problem = check_writable_target(final)
    if problem:
        raise InputError(problem)
    folder, name = os.path.split(final)
    tmp = os.path.join(folder, f".{name}.tmp-{_HOST}-{os.getpid()}-{secrets.token_hex(4)}"
                               f"{os.path.splitext(name)[1]}")
    try:
        os.makedirs(folder, exist_ok=True)
        remove_stale_temps(folder, name)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies
    except OSError as exc:  # name the file the user asked for, not our temporary one
        if exc.errno is None:
            raise
        raise type(exc)(exc.errno, f"cannot write {final}: {exc.strerror}") from exc
    mode = os.fstat(fd).st_mode & 0o777
    os.close(fd)
    try:
        yield tmp
        if not os.path.exists(tmp):
            raise RuntimeError(f"{final}: the writer produced no output")
        os.chmod(tmp, mode)  # a library may have replaced the file with its own mode
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_output`)."""
    with atomic_output(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
