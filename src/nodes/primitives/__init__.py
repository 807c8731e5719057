"""Exact primitives — lines, circular arcs, elliptical arcs — fitted to point sequences
(the paper's Table 3: output forms other than B-splines).

- :mod:`.pieces` — the primitives' geometry (points, tangents, clamped distances, JSON).
- :mod:`.nurbs` — the exact rational B-spline (NURBS) of a chain of primitives.
- :mod:`.models` — one primitive fitted robustly to one stretch of points.
- :mod:`.segment` — the first partition of a sequence into lines and arcs.
- :mod:`.chain` — a connected chain of primitives fitted as one (exact joints).
- :mod:`.select` — the number and kind of pieces, and the joints, chosen by BIC.
- :mod:`.nodes` — the ``fit.primitives`` node.
"""

from . import nodes  # noqa: F401
