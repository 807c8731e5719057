"""Exceptions of the engine, and the one rule that tells user errors from bugs.

User errors carry a readable message and never need a traceback: the CLI prints them and
exits 2. Anything else escaping a node is an internal error (a bug): the CLI says so,
keeps the traceback and exits 1. :func:`is_user_error` is the rule. A bare ``ValueError``
is not a user error — numpy's broadcast errors and ``LinAlgError`` are ValueErrors — so
every message meant for the user raises :class:`InputError`.
"""

from __future__ import annotations

import errno
from dataclasses import dataclass

__all__ = ["ENVIRONMENT_ERRORS", "GraphError", "InputError", "NodeFailure", "Problem",
           "RunError", "UserError", "is_user_error"]


class UserError(Exception):
    """An error caused by the graph, its params or its input data, not by a bug."""


class InputError(UserError, ValueError):
    """Bad input data or a bad param value met inside a node body.

    Every message a node means for the user raises this (never a bare ``ValueError``):
    the engine reports it as a user error (exit 2, no traceback), while any other
    exception escaping a node is an internal error. It is also a ``ValueError`` so that
    code catching ``ValueError`` around a check keeps working.
    """


@dataclass(frozen=True)
class Problem:
    """One validation problem: ``where`` is a dotted path such as
    ``nodes.gravity.params.iterations``."""

    where: str
    message: str

    def __str__(self) -> str:
        return f"{self.where}: {self.message}"


class GraphError(UserError):
    """A graph that cannot run; lists every problem found, not just the first."""

    def __init__(self, problems: list[Problem]) -> None:
        self.problems = list(problems)
        n = len(self.problems)
        head = f"graph is invalid ({n} problem{'s' if n != 1 else ''}):"
        super().__init__("\n".join([head, *(f"  {p}" for p in self.problems)]))


@dataclass(frozen=True)
class NodeFailure:
    """A node whose body raised: its id, type, the reason and, for an internal error
    (``user_error`` False), the full traceback."""

    node_id: str
    type_name: str
    reason: str
    user_error: bool
    traceback: str = ""

    def __str__(self) -> str:
        if self.user_error:
            return f"nodes.{self.node_id} ({self.type_name}) failed: {self.reason}"
        return (f"internal error (a bug, not a problem with your graph or data) in "
                f"nodes.{self.node_id} ({self.type_name}): {self.reason}")


class RunError(Exception):
    """One or more nodes failed; the outputs of nodes that succeeded stay cached. Raised
    from the first internal error's exception when it ran in this process."""

    def __init__(self, failures: list[NodeFailure], result: object = None) -> None:
        self.failures = failures
        self.result = result
        super().__init__("\n".join(str(f) for f in failures))

    @property
    def user_error(self) -> bool:
        return all(f.user_error for f in self.failures)


#: The file errors that are the user's environment, not a bug: a path that does not exist
#: or is of the wrong kind, or that the user may not access. Other ``OSError`` s count
#: only when their errno says the same (below); an ``OSError`` without an errno, or one
#: a library raises for a malformed file, is not "environmental" — readers turn those into
#: :class:`InputError` naming the file, and any left over are bugs to fix there.
ENVIRONMENT_ERRORS: tuple[type[OSError], ...] = (
    FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError)
#: errnos of plain ``OSError`` s that are the environment: disk full, quota exceeded,
#: read-only file system, a file name too long, too many levels of symbolic links.
ENVIRONMENT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.ENAMETOOLONG,
                                errno.ELOOP})


def is_user_error(exc: BaseException) -> bool:
    """Is ``exc`` the user's doing (bad graph, params, input data or environment)?"""
    if isinstance(exc, (UserError, *ENVIRONMENT_ERRORS)):
        return True
    return isinstance(exc, OSError) and exc.errno in ENVIRONMENT_ERRNOS
