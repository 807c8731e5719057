"""Exceptions of the engine. User errors carry a readable message and never need a
traceback: the CLI prints them and exits 2."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["GraphError", "InputError", "NodeFailure", "Problem", "RunError", "UserError"]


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
    """A node whose body raised: its id, type and the reason."""

    node_id: str
    type_name: str
    reason: str
    user_error: bool

    def __str__(self) -> str:
        return f"nodes.{self.node_id} ({self.type_name}) failed: {self.reason}"


class RunError(Exception):
    """One or more nodes failed; the outputs of nodes that succeeded stay cached."""

    def __init__(self, failures: list[NodeFailure], result: object = None) -> None:
        self.failures = failures
        self.result = result
        super().__init__("\n".join(str(f) for f in failures))

    @property
    def user_error(self) -> bool:
        return all(f.user_error for f in self.failures)
