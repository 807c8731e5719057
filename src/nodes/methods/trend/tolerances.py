"""Tolerances of the Trend method, all relative to the radius r or the step s: one place."""

from __future__ import annotations

import math

# Tolerances of the tracer, all relative to the radius r or the step s (one place).
_INNER = 0.35  # projected points closer than _INNER·r to the projection centre are skipped
_CORE = 0.25  # a projected point is core with ≥ _CORE × the densest point's neighbours
_BACK_COS = 0.5  # a cluster within 60° of −heading is the "came from" trend
_EXTRA_SEP_COS = math.cos(math.radians(45.0))  # a junction trend differs ≥ 45° from fwd/bwd
_MERGE = 0.75  # merge into an existing vertex closer than _MERGE·s
_PROBE_TOL = 0.6  # a spawn direction is already traced if a vertex lies within _PROBE_TOL·r
_EXTRA_SIZE = 0.3  # a junction trend has ≥ 0.3 × the forward trend's projected points
_CORNER_COS = math.cos(math.radians(30.0))  # fwd vs −bwd bend marking a corner
_SEED_COUNT = 0.05  # seeds need ≥ _SEED_COUNT × the median neighbour count
_LOCAL_COUNT = 0.5  # groups below _LOCAL_COUNT × the median count grow their radius
_GROW_MAX = 3.0  # …up to _GROW_MAX·r
_SPARSE_LINK = 0.6  # sparse groups: link angle ≤ 0.6 rad, N ≥ 3 (see _Tracer._sparse_n)
_SPARSE_N = 3
_END_GAP = 4.0  # a free end's extension stops at a gap > max(0.25·r, 4 × its spacing)
_MIN_LOOP = 4.0  # a piece closes into a loop only when it is ≥ _MIN_LOOP·r long
_BRIDGE_TRIM = 0.5  # a bridged end drops its last _BRIDGE_TRIM·r (end nodes hook at gaps)
_MAX_CLUSTER = 400  # at most this many projected points are clustered per group
_MIN_POINTS = 10
_PROGRESS = 0.5  # a group mean lagging > (1 − _PROGRESS)·s·(its radius / r) behind the
#                   step target means the cloud ends ahead (the lag scales with the ball)
_AHEAD = 0.35  # …unless the points ahead along the forward trend reach a median ≥ _AHEAD·r
_AHEAD_COUNT = 0.3  # …and number ≥ _AHEAD_COUNT × the points behind (see _Tracer._continues)
_FIT_MIN = 8  # least points of a local fit (refinement)
_SPACING = 0.25  # refined vertices every _SPACING·r along the branches
_FIT_COUNT = 300  # a refinement window widens (≤ _FIT_WIDTH·r) to hold this many points
_FIT_WIDTH = 3.0
_FIT_ANGLE = 0.7  # …and narrows so the curve turns ≤ _FIT_ANGLE rad over a half window
_FOOT_SMOOTH = 1.0  # feet are taken on the piece averaged over ±_FOOT_SMOOTH·r (refinement)
_END_SPAN = 1.5  # junction and corner end lines use ≤ _END_SPAN·r of their branch
_QCOV = 0.4  # quadratic term only when the feet cover u < −_QCOV and u > _QCOV
