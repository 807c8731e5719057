"""Strict JSON for graph files and ``--set`` values.

Python's :func:`json.loads` accepts things that silently change what a graph means, or
that crash later with no node or field named. Here each becomes a
:class:`~curveflow.graph.errors.Problem` at its dotted path:

- a key repeated in one object (JSON would keep only the last one);
- an integer of more than :data:`MAX_INT_DIGITS` digits (Python refuses to convert
  4,300 digits or more, and nothing a node takes needs a hundred);
- ``NaN``, ``Infinity`` or a float that overflows to infinity (not JSON, and no param
  means anything with them);
- nesting deeper than :data:`MAX_DEPTH` levels (deeper documents overflow recursive
  code, the parser's included).
"""

from __future__ import annotations

import json
import math
from typing import Any

from curveflow.graph.errors import Problem

__all__ = ["MAX_DEPTH", "MAX_INT_DIGITS", "parse_strict"]

MAX_DEPTH = 64
MAX_INT_DIGITS = 100


class _Object(dict):  # type: ignore[type-arg]
    """A parsed object that remembers the keys it saw twice."""

    def __init__(self, pairs: list[tuple[str, Any]]) -> None:
        super().__init__()
        self.repeated: list[str] = []
        for k, v in pairs:
            if k in self and k not in self.repeated:
                self.repeated.append(k)
            self[k] = v


class _Refused:
    """A number that cannot stand in a graph, kept as written for the message."""

    def __init__(self, text: str, why: str) -> None:
        self.text, self.why = text, why


def _int(text: str) -> int | _Refused:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        return _Refused(text, f"an integer of {digits} digits is out of range "
                              f"(at most {MAX_INT_DIGITS} digits)")
    return int(text)


def _float(text: str) -> float | _Refused:
    value = float(text)
    if not math.isfinite(value):
        return _Refused(text, f"{text[:20]}{'…' if len(text) > 20 else ''} overflows to "
                              "infinity: must be a finite number")
    return value


def _constant(name: str) -> _Refused:
    return _Refused(name, f"{name} is not JSON: must be a finite number")


def _join(where: str, key: object) -> str:
    return f"{where}.{key}" if where else str(key)


def parse_strict(text: str, where: str = "") -> tuple[Any, list[Problem]]:
    """Parse ``text``; returns the document (plain dicts and lists) and its problems
    (``where`` prefixes their paths). Malformed JSON raises ``json.JSONDecodeError``."""
    try:
        doc = json.loads(text, object_pairs_hook=_Object, parse_int=_int,
                         parse_float=_float, parse_constant=_constant)
    except RecursionError:
        return None, [Problem(where or "graph",
                              f"nested too deeply (at most {MAX_DEPTH} levels)")]
    return _clean(doc, where)


def _clean(doc: Any, where: str) -> tuple[Any, list[Problem]]:
    """Plain containers again, and the problems found on the way (iteratively: no
    recursion, whatever the depth)."""
    problems: list[Problem] = []
    root: list[Any] = [None]
    stack: list[tuple[Any, str, Any, Any, int]] = [(doc, where, root, 0, 1)]
    while stack:
        value, path, parent, slot, depth = stack.pop()
        if depth > MAX_DEPTH:
            problems.append(Problem(path or "graph",
                                    f"nested more than {MAX_DEPTH} levels deep"))
            parent[slot] = None
            continue
        if isinstance(value, _Refused):
            problems.append(Problem(path or "graph", value.why))
            parent[slot] = None
        elif isinstance(value, dict):
            problems += [Problem(_join(path, k), f"duplicate key {k!r} (JSON would keep only "
                                                 "the last one: remove the others)")
                         for k in getattr(value, "repeated", [])]
            out: dict[str, Any] = dict.fromkeys(value)  # keeps the key order
            parent[slot] = out
            stack += [(v, _join(path, k), out, k, depth + 1) for k, v in value.items()]
        elif isinstance(value, list):
            items: list[Any] = [None] * len(value)
            parent[slot] = items
            stack += [(v, _join(path, i), items, i, depth + 1) for i, v in enumerate(value)]
        else:
            parent[slot] = value
    return root[0], sorted(problems, key=lambda p: p.where)
