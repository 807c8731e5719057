"""The traced skeleton as a graph: branches between nodes of degree ≠ 2, clean-up of
tracing artefacts (spurs, duplicate and junction loops), and the skeleton as pieces
between ends, junctions and corners (:class:`Net`) for the refinement.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from curveflow.nodes.geometry import length

__all__ = ["Net", "branch_paths", "clean"]


def branch_paths(nv: int, edges: list[tuple[int, int]]) -> list[list[int]]:
    """Split the vertex graph into branches: vertex paths between nodes of degree ≠ 2;
    components where every vertex has degree 2 come out as loops [v, …, v]."""
    adj: list[list[tuple[int, int]]] = [[] for _ in range(nv)]
    for k, (a, b) in enumerate(edges):
        adj[a].append((b, k))
        adj[b].append((a, k))
    deg = [len(a) for a in adj]
    used = [False] * len(edges)
    paths = []

    def walk(start: int, first: tuple[int, int]) -> list[int]:
        path, (cur, k) = [start], first
        used[k] = True
        while deg[cur] == 2 and cur != start:
            path.append(cur)
            nxt = [(x, e) for x, e in adj[cur] if not used[e]]
            if not nxt:
                break
            cur, k = nxt[0]
            used[k] = True
        path.append(cur)
        return path

    for v in range(nv):
        if deg[v] not in (0, 2):
            for nb in adj[v]:
                if not used[nb[1]]:
                    paths.append(walk(v, nb))
    for k, (a, _) in enumerate(edges):
        if not used[k]:
            nb = next(x for x in adj[a] if x[1] == k)
            paths.append(walk(a, nb))
    return paths


def _defects(V: np.ndarray, paths: list[list[int]], deg: np.ndarray, r: float,
             prune: float) -> list[tuple[float, str, list[int]]]:
    """Branches that are tracing artefacts, as (length, action, path)."""
    bad = []
    pair_len: dict[tuple[int, int], tuple[float, list[int]]] = {}
    for path in paths:
        a, b = path[0], path[-1]
        ln = length(V[path])
        key = (min(a, b), max(a, b))
        if a == b:
            if deg[a] > 2 and ln < 4 * r:  # small loop hanging on a junction
                bad.append((ln, "dup", path))
        elif key in pair_len:  # parallel branches between the same nodes
            ln0, path0 = pair_len[key]
            if max(ln, ln0) < 4 * r:
                bad.append((max(ln, ln0), "dup", path if ln >= ln0 else path0))
            if ln < ln0:
                pair_len[key] = (ln, path)
        else:
            pair_len[key] = (ln, path)
            if deg[a] >= 3 and deg[b] >= 3 and ln < r:  # one junction seen twice
                bad.append((ln, "contract", path))
            elif min(deg[a], deg[b]) == 1 and max(deg[a], deg[b]) >= 3 and ln < prune:
                bad.append((ln, "drop", path))  # noise spur
    return bad


def clean(V: np.ndarray, edges: list[tuple[int, int]], r: float,
           prune: float) -> list[tuple[int, int]]:
    """Contract junction–junction branches shorter than r, prune end spurs shorter than
    ``prune``, drop junction loops and parallel duplicate branches shorter than 4·r; one
    change at a time, shortest first, until nothing changes. Edits ``V`` (a private
    copy) in place when contracting."""
    edges = sorted({(min(a, b), max(a, b)) for a, b in edges if a != b})
    for _ in range(len(edges) + 1):
        if not edges:
            break
        paths = branch_paths(len(V), edges)
        deg = np.bincount(np.asarray(edges, dtype=np.int64).reshape(-1), minlength=len(V))
        bad = _defects(V, paths, deg, r, prune)
        if not bad:
            break
        # loops and duplicates first (they make spurs look like ends), then the shortest
        _, what, path = min(bad, key=lambda x: (x[1] != "dup", x[0]))
        pe = {(min(a, b), max(a, b)) for a, b in itertools.pairwise(path)}
        edges = [e for e in edges if e not in pe]
        if what == "contract":
            keep = path[0]
            V[keep] = 0.5 * (V[path[0]] + V[path[-1]])
            remap = dict.fromkeys(path[1:], keep)
            ed = {tuple(sorted((remap.get(a, a), remap.get(b, b)))) for a, b in edges}
            edges = sorted(e for e in ed if e[0] != e[1])
    return edges


@dataclass
class Net:
    """The skeleton as pieces between nodes, for the refinement on the cloud.

    nodes : (k, d) float64 positions of free ends, junctions and corners.
    pieces : (m_i, d) float64 polylines whose first/last rows sit at their nodes; a
        cyclic piece (a loop without any node) repeats its first row at the end.
    ends : (a, b) node ids of each piece, (-1, -1) for a cyclic piece.
    corners : ids of corner nodes (degree 2, kept sharp; the pieces end there).
    """

    nodes: np.ndarray
    pieces: list[np.ndarray]
    ends: list[tuple[int, int]]
    corners: set[int]

    def degrees(self) -> np.ndarray:
        e = np.asarray([ab for ab in self.ends if ab[0] >= 0], dtype=np.int64).reshape(-1)
        return np.bincount(e, minlength=len(self.nodes))

    @classmethod
    def from_paths(cls, V: np.ndarray, paths: list[list[int]], apex: set[int]) -> Net:
        """Split vertex paths at corner apexes (``apex``: vertex ids) into pieces."""
        deg: dict[int, int] = {}
        for p in paths:
            for v in (p[0], p[-1]):
                deg[v] = deg.get(v, 0) + 1
        ids: dict[int, int] = {}
        pieces, ends = [], []
        for path in paths:
            if len(path) < 2:
                continue
            cuts = [i for i in range(1, len(path) - 1) if path[i] in apex]
            if path[0] == path[-1] and deg[path[0]] == 2:  # a loop with no node on it
                if not cuts:
                    pieces.append(V[path])
                    ends.append((-1, -1))
                    continue
                ring = path[:-1]
                ring = ring[cuts[0]:] + ring[:cuts[0]]
                path = [*ring, ring[0]]
                cuts = [i for i in range(1, len(path) - 1) if path[i] in apex]
            bounds = [0, *cuts, len(path) - 1]
            for i0, i1 in itertools.pairwise(bounds):
                a = ids.setdefault(path[i0], len(ids))
                b = ids.setdefault(path[i1], len(ids))
                pieces.append(V[path[i0:i1 + 1]])
                ends.append((a, b))
        nodes = np.empty((len(ids), V.shape[1]))
        for v, k in ids.items():
            nodes[k] = V[v]
        return cls(nodes, pieces, ends, {ids[v] for v in apex if v in ids})

    def to_paths(self) -> tuple[np.ndarray, list[list[int]]]:
        """(V, branch vertex paths between nodes of degree ≠ 2); corners stay inside."""
        verts = [self.nodes]
        n = len(self.nodes)
        edges: list[tuple[int, int]] = []
        for P, (a, b) in zip(self.pieces, self.ends):
            inner = P[:-1] if a < 0 else P[1:-1]
            ids = list(range(n, n + len(inner)))
            verts.append(inner)
            n += len(inner)
            chain = [*ids, ids[0]] if a < 0 else [a, *ids, b]
            edges.extend(itertools.pairwise(chain))
        V = np.vstack(verts)
        # the corner nodes have degree 2: branch_paths walks through them
        return V, branch_paths(len(V), edges)
