"""Keeping a traced skeleton to the topology the cloud analysis supports.

A tracer (Trend) can leave *spurs*: short end branches hanging on a junction, traced
along a bulge of the noise band, which split one curve into three. A spur is pruned when

- it is shorter than the noise band ``band`` (the analysis uses T = max(6 σ̂, 2 R): the
  distance beyond which a point is an outlier), or every vertex of it lies within
  ``band`` of the rest of the skeleton (it never leaves the band), or
- ``junctions`` is given (the junctions the analysis found) and its junction is farther
  than ``2 band`` from all of them: a junction the analysis did not find is not kept.

A branch shorter than the band between two junctions is one junction traced twice: its
two nodes merge at their midpoint. Pruning and merging repeat until nothing changes;
branches that then meet at a node of degree 2 are joined into one (their
inferred-segment flags with them), so a plain arc comes out as one branch. Lengths in
cloud units.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from curveflow.nodes.geometry import length, polyline_distance
from curveflow.nodes.types import Skeleton

__all__ = ["prune_spurs"]


def _is_spur(i: int, branches: list[np.ndarray], band: float) -> bool:
    line = branches[i]
    if length(line) < band:
        return True
    others = [b for j, b in enumerate(branches) if j != i and len(b) >= 2]
    return bool(others) and bool((polyline_distance(line, others) <= band).all())


def _unsupported(node: np.ndarray, junctions: np.ndarray | None, band: float) -> bool:
    if junctions is None:
        return False
    if not len(junctions):
        return True
    return bool(np.min(np.linalg.norm(junctions - node, axis=1)) > 2.0 * band)


def _spur_to_drop(nodes: np.ndarray, branches: list[np.ndarray], edges: list[tuple[int, int]],
                  band: float, junctions: np.ndarray | None) -> int | None:
    """The shortest end branch on a junction that goes, or None."""
    deg = np.bincount(np.asarray(edges, dtype=np.int64).reshape(-1), minlength=len(nodes))
    order = sorted(range(len(edges)), key=lambda i: length(branches[i]))
    for i in order:
        a, b = edges[i]
        if a == b or not ({deg[a], deg[b]} & {1}) or max(deg[a], deg[b]) < 3:
            continue
        joint = b if deg[a] == 1 else a
        if _is_spur(i, branches, band) or _unsupported(nodes[joint], junctions, band):
            return i
    return None


def _short_bridge(nodes: np.ndarray, branches: list[np.ndarray],
                  edges: list[tuple[int, int]], band: float) -> int | None:
    """The shortest branch between two junctions that is shorter than the band, or None:
    one junction traced as two."""
    deg = np.bincount(np.asarray(edges, dtype=np.int64).reshape(-1), minlength=len(nodes))
    short = [i for i, (a, b) in enumerate(edges)
             if a != b and deg[a] >= 3 and deg[b] >= 3 and length(branches[i]) < band]
    return min(short, key=lambda i: length(branches[i])) if short else None


def _contract(i: int, nodes: np.ndarray, branches: list[np.ndarray],
              edges: list[tuple[int, int]], flags: list[np.ndarray]) -> None:
    """Merge the two end nodes of branch ``i`` into one at their midpoint (``nodes`` and
    the lists are edited in place); the branches ending there end at the midpoint."""
    a, b = edges[i]
    nodes[a] = 0.5 * (nodes[a] + nodes[b])
    for lst in (branches, flags, edges):
        del lst[i]
    for j, (u, v) in enumerate(edges):
        if a not in (u, v) and b not in (u, v):
            continue
        line = branches[j].copy()
        if u in (a, b):
            line[0] = nodes[a]
        if v in (a, b):
            line[-1] = nodes[a]
        branches[j], edges[j] = line, (a if u == b else u, a if v == b else v)


def _join_at(k: int, branches: list[np.ndarray], edges: list[tuple[int, int]],
             flags: list[np.ndarray]) -> bool:
    """Join the two branches meeting at node ``k`` (of degree 2) into one."""
    ends = [i for i, e in enumerate(edges) if k in e]
    if len(ends) != 2:
        return False
    i, j = ends
    bi, fi, (ai, ci) = branches[i], flags[i], edges[i]
    bj, fj, (aj, cj) = branches[j], flags[j], edges[j]
    if ci != k:  # orient i to end at k
        bi, fi, (ai, ci) = bi[::-1], fi[::-1], (ci, ai)
    if aj != k:  # and j to start there
        bj, fj, (aj, cj) = bj[::-1], fj[::-1], (cj, aj)
    branches[i], flags[i], edges[i] = np.vstack([bi, bj[1:]]), np.concatenate([fi, fj]), \
        (ai, cj)
    for lst in (branches, flags, edges):
        del lst[j]
    return True


def prune_spurs(skeleton: Skeleton, band: float,
                junctions: Sequence[Sequence[float]] | None = None) -> Skeleton:
    """``skeleton`` without its spurs (see the module docstring), as a new Skeleton.

    band : noise band width, cloud units (> 0).
    junctions : (j, d) junction positions to keep; None = no such check.
    """
    nodes = np.asarray(skeleton.nodes)
    branches = [np.asarray(b) for b in skeleton.branches]
    edges = [(int(a), int(b)) for a, b in skeleton.edges]
    flags = [np.asarray(f) for f in skeleton.inferred] or \
        [np.zeros(max(len(b) - 1, 0), bool) for b in branches]
    known = None if junctions is None else \
        np.asarray(junctions, dtype=np.float64).reshape(-1, nodes.shape[1])
    nodes = nodes.copy()
    while True:
        if (i := _spur_to_drop(nodes, branches, edges, band, known)) is not None:
            for lst in (branches, flags, edges):
                del lst[i]
        elif (i := _short_bridge(nodes, branches, edges, band)) is not None:
            _contract(i, nodes, branches, edges, flags)
        else:
            break
    deg = np.bincount(np.asarray(edges, dtype=np.int64).reshape(-1), minlength=len(nodes))
    for k in np.flatnonzero(deg == 2):
        _join_at(int(k), branches, edges, flags)
    used = sorted({n for e in edges for n in e})
    index = {n: i for i, n in enumerate(used)}
    return Skeleton(nodes[used], tuple(branches),
                    np.array([(index[a], index[b]) for a, b in edges], np.int64).reshape(-1, 2),
                    skeleton.frame, tuple(flags) if skeleton.inferred else (),
                    skeleton.meta)
