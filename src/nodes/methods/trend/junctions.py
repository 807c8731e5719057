"""Junctions and corners of the traced skeleton: each junction moved to the least-squares
intersection of its branches' tangent lines, each run of corner vertices replaced by
the apex where the straight pieces on either side meet.
"""

from __future__ import annotations

import math

import numpy as np

from curveflow.nodes.geometry import arc_length, fit_line, line_normal_equations, meet_lines

__all__ = ["refine_corners", "refine_junctions"]


def refine_junctions(V: np.ndarray, paths: list[list[int]], r: float) -> list[list[int]]:
    """Move each junction to the least-squares intersection of its branches' tangent
    lines (fitted to the branch vertices 0.75·r–3·r from the junction), then drop the
    branch vertices within 0.75·r of it (they are averaged across branches)."""
    ends: dict[int, list[tuple[int, int]]] = {}
    for i, path in enumerate(paths):
        ends.setdefault(path[0], []).append((i, 0))
        ends.setdefault(path[-1], []).append((i, 1))
    paths = [list(p) for p in paths]
    d = V.shape[1]
    for j, inc in ends.items():
        if len(inc) < 3:
            continue
        lines = []
        for i, side in inc:
            pts = V[paths[i] if side == 0 else paths[i][::-1]]
            arc = arc_length(pts)
            sel = pts[(arc >= 0.75 * r) & (arc <= 3.0 * r)]
            if len(sel) < 2:
                sel = pts[1:4]
            if len(sel) >= 2:
                lines.append(fit_line(sel))
        M, b = line_normal_equations([c for c, _ in lines], [t for _, t in lines], d)
        if np.linalg.cond(M) > 1e6:
            continue
        x = np.linalg.solve(M, b)
        if np.linalg.norm(x - V[j]) < r:
            V[j] = x
        for i, side in inc:
            p = paths[i] if side == 0 else paths[i][::-1]
            far = [k for k in p[1:-1] if np.linalg.norm(V[k] - V[j]) >= 0.75 * r]
            first = next((n for n, k in enumerate(p[1:-1], 1) if k in far), len(p) - 1)
            p = [p[0], *p[first:]]
            paths[i] = p if side == 0 else p[::-1]
    return paths


def refine_corners(V: np.ndarray, paths: list[list[int]], corners: set[int],
                    r: float) -> tuple[np.ndarray, list[list[int]], set[int]]:
    """Replace each run of corner vertices (where the forward and backward trends bend by
    > 30°) by the least-squares intersection of the lines fitted to the branch vertices
    0.25·r–3·r before and after the run; averaging cuts corners, the apex does not. The
    apex is kept only if the lines differ by ≥ 20° and it lies within 1.5·r of the run."""
    extra: list[np.ndarray] = []
    out = []
    for path in paths:
        flags = [k in corners for k in path]
        if not any(flags[1:-1]):
            out.append(path)
            continue
        pts = V[path]
        arc = arc_length(pts)
        new, i = [path[0]], 1
        while i < len(path) - 1:
            if not flags[i]:
                new.append(path[i])
                i += 1
                continue
            j = i
            while j + 1 < len(path) - 1 and flags[j + 1]:
                j += 1
            if arc[j] - arc[i] > 2.5 * r:  # a long bend is a curve, not a corner
                new.extend(path[i:j + 1])
                i = j + 1
                continue
            before = pts[(arc >= arc[i] - 3 * r) & (arc <= arc[i] - 0.25 * r)]
            after = pts[(arc >= arc[j] + 0.25 * r) & (arc <= arc[j] + 3 * r)]
            apex = None
            if len(before) >= 2 and len(after) >= 2:
                (c1, d1), (c2, d2) = fit_line(before), fit_line(after)
                if abs(float(d1 @ d2)) < math.cos(math.radians(20.0)):
                    x = meet_lines([c1, c2], [d1, d2])
                    if np.linalg.norm(x - pts[(i + j) // 2]) < 1.5 * r:
                        apex = x
            if apex is None:
                new.extend(path[i:j + 1])
            else:
                extra.append(apex)
                new.append(len(V) + len(extra) - 1)
            i = j + 1
        new.append(path[-1])
        out.append(new)
    apex = set(range(len(V), len(V) + len(extra)))
    if extra:
        V = np.vstack([V, np.asarray(extra)])
    return V, out, apex
