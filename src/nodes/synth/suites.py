"""The fixed-seed suites of labelled synthetic clouds behind curveflow's published
figures.

Every accuracy figure in ``docs/results.md`` and ``docs/analysis.md`` (the classifier's
confusion matrices, the automatic choice against every fixed chain, sketch against
accurate) is measured on these suites, so anyone can reproduce them — and a plugin
author can score a new method on the very same clouds::

    from curveflow.nodes.synth.suites import hard_suite
    for c in hard_suite():
        c.label, c.kind, c.points, c.reference   # 'open/2D/σ=0.003/n=400/out=0.0', ...

Each suite is a deterministic generator over :func:`~curveflow.nodes.synth.clouds.
synth_cloud`: the six distribution types of the paper's Table 2, in 2D and 3D, over a
grid of noise levels and sizes, cloud *i* of a suite drawn with seed ``seed0 + i``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from curveflow.nodes.synth.clouds import KINDS, synth_cloud
from curveflow.nodes.types import Points, Skeleton

__all__ = ["SuiteCloud", "classification_suite", "comparison_suite", "hard_suite"]


@dataclass(frozen=True)
class SuiteCloud:
    """One cloud of a suite: how it was drawn, the points and their true curve(s)."""

    kind: str
    dim: int
    noise: float
    n: int
    outliers: float
    seed: int
    points: Points
    reference: Skeleton
    shape_seed: int | None = None  # synth_cloud's: None for the type's published shape

    @property
    def label(self) -> str:
        return f"{self.kind}/{self.dim}D/σ={self.noise}/n={self.n}/out={self.outliers}"


def _clouds(noises: tuple[float, ...], sizes: tuple[tuple[int, float], ...],
            seed0: int, shapes: bool) -> Iterator[SuiteCloud]:
    """Every kind × 2D/3D × noise × (n, outliers), seeds from ``seed0``; ``shapes``:
    each cloud around a shape of its own (``shape_seed`` = its seed)."""
    i = 0
    for kind in KINDS:
        for dim in (2, 3):
            for noise in noises:
                for n, out in sizes:
                    seed = seed0 + i
                    shape = seed if shapes else None
                    pts, ref = synth_cloud(kind, dim=dim, n=n, noise=noise, outliers=out,
                                           seed=seed, shape_seed=shape)
                    yield SuiteCloud(kind, dim, noise, n, out, seed, pts, ref, shape)
                    i += 1


def classification_suite(seed0: int = 0, shapes: bool = False) -> Iterator[SuiteCloud]:
    """72 clouds: 6 kinds × 2D/3D × σ ∈ {0.005, 0.01, 0.02} × (n = 800 clean,
    n = 2500 with 2 % outliers); seeds 0–71. The classifier's thresholds were set on it.
    ``seed0``, ``shapes``: as :func:`hard_suite`'s."""
    return _clouds((0.005, 0.01, 0.02), ((800, 0.0), (2500, 0.02)), seed0, shapes)


def hard_suite(seed0: int = 1000, shapes: bool = False) -> Iterator[SuiteCloud]:
    """108 clouds: σ ∈ {0.003, 0.01, 0.03} × (400 clean, 1500 with 5 % outliers,
    5000 with 1 %); seeds 1000–1107 (held out: not used to set any threshold).
    ``seed0``: the same grid drawn from seeds seed0 … seed0 + 107 (fresh clouds, to
    check that a figure measured on the published seeds holds on others); ``shapes``:
    each cloud around a shape of its own type's family (``synth_cloud``'s
    ``shape_seed`` = the cloud's seed) instead of the type's published shape."""
    return _clouds((0.003, 0.01, 0.03), ((400, 0.0), (1500, 0.05), (5000, 0.01)), seed0,
                   shapes)


def comparison_suite(n: int = 800, seed0: int = 500, shapes: bool = False
                     ) -> Iterator[SuiteCloud]:
    """24 clouds for the method comparison: 6 kinds × 2D/3D × σ ∈ {0.005, 0.02}, n points
    each, no outliers; seeds 500–523 (``seed0``, ``shapes``: as :func:`hard_suite`'s)."""
    return _clouds((0.005, 0.02), ((n, 0.0),), seed0, shapes)
