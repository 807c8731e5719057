"""The Trend method (paper §3.1.3): trace the skeleton of an unordered cloud along local
trend directions found by central projection of neighbourhoods onto a sphere.

For a trace position the neighbours within a radius ``r`` (set from the cloud's
resolution, the mean nearest-neighbour distance) are projected centrally onto a unit
sphere around their arithmetic mean. Clusters of at least ``N`` projected points are
*trends*: two opposite clusters on an interior curve point, one at a free end, three or
more at a junction. Stepping along the trend directions traces every branch; the traced
branches meet at junctions and close into loops for closed distributions. The traced
skeleton is then refined on the full cloud.

One module per step, in the order :func:`trend_skeleton` runs them:

- :mod:`.directions` — trend directions of one neighbourhood (sphere clusters);
- :mod:`.tracer` — the tracer (seeds, steps, junction spawns, end extension);
- :mod:`.network` — the traced graph: branches, clean-up, pieces between nodes;
- :mod:`.junctions` — junctions and corners placed where the branches' lines meet;
- :mod:`.refinement` — the refinement on the cloud (local fits, ends, joins);
- :mod:`.regression` — batched weighted local regressions (the refinement's fits, the
  rank test of the tracer's lateral fit);
- :mod:`.bridges` — optional gap bridging (inferred stretches);
- :mod:`.skeleton` — the entry point and its result;
- :mod:`.tolerances` — every tolerance, relative to r or the step s.

The choices the paper leaves open are written down in ``docs/methods.md`` (Trend). The
node declaration lives in ``methods/trend_nodes.py``.
"""

from curveflow.nodes.methods.trend.directions import sphere_clusters, trend_directions
from curveflow.nodes.methods.trend.skeleton import TrendResult, trend_skeleton

__all__ = ["TrendResult", "sphere_clusters", "trend_directions", "trend_skeleton"]
