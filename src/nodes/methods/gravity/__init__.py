"""The Gravity method (paper §3.2.1): every output point is the weighted centroid of its
neighbours, c₀ = Σ cᵢ kᵢ / Σ kᵢ, repeated for a few iterations.

One module per way of choosing "its neighbours" (the paper's three cases):

- :func:`gravity_ordered` (:mod:`.ordered`) — an ordered sequence: the window i−h … i+h.
- :func:`gravity_guided` (:mod:`.guided`) — a guide polyline (e.g. the Trend skeleton)
  orders the cloud: a guide vertex moves across the guide to the centroid of the points
  whose foot lies in its window.
- :func:`gravity_stochastic` (:mod:`.stochastic`) — fully unordered: well-spaced random
  seeds move to the centroid (or local quadratic fit) of the points within a radius.

Weights kᵢ: ``"uniform"``, ``"distance"`` (a Gaussian of the distance or offset) or a
per-point array (:mod:`.common`). ``radius=0`` / ``half_window=0`` size the
neighbourhoods automatically: ``preset="paper"`` from the density (5 × resolution;
h = 2), ``preset="auto"`` from the width of the band (≈ 3.5 σ). The derivations, the
measurements behind each choice and the speed figures are in ``docs/methods.md``
(Gravity).
"""

from typing import Literal

from curveflow.nodes.methods.gravity.guided import gravity_guided
from curveflow.nodes.methods.gravity.ordered import gravity_ordered
from curveflow.nodes.methods.gravity.stochastic import gravity_stochastic

__all__ = ["Mode", "gravity_guided", "gravity_ordered", "gravity_stochastic"]

Mode = Literal["ordered", "guided", "stochastic"]
