"""Atomic file output: write to a temporary file in the target folder, then rename.

A reader of ``path`` sees either the old file, or the complete new one; never a
half-written file, also when the writer raises or the process is killed (the temporary
``.<name>.tmp-*`` file is removed on error).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator

__all__ = ["atomic_output"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[str]:
    """Yield a temporary path next to ``path``; on success move it onto ``path``.

    The temporary name keeps the extension of ``path`` (libraries such as Open3D and
    laspy choose the format from it). Missing parent folders are created. On any
    exception the temporary file is deleted and ``path`` is left untouched.

    Returns (via ``with ... as tmp``) the temporary path, as a ``str``, to write to.
    """
    final = os.path.abspath(os.fspath(path))
    folder, name = os.path.split(final)
    os.makedirs(folder, exist_ok=True)
    ext = os.path.splitext(name)[1]
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.tmp-", suffix=ext, dir=folder)
    os.close(fd)
    try:
        yield tmp
        if not os.path.exists(tmp):
            raise OSError(f"{final}: the writer produced no output")
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
