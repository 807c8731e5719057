"""synth.scan: a synthetic vaulted-corridor scan with exact rib intrados."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.preprocess import scan as pre
from curveflow.nodes.synth import scan
from curveflow.nodes.synth.scan_nodes import synth_scan


def _to_polyline(p, line):
    """(n,) distance of points p (n, 2) to the polyline line (m, 2)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("nmk,mk->nm", p[:, None] - a, ab) / np.einsum("mk,mk->m", ab, ab),
                0, 1)
    return np.min(np.linalg.norm(p[:, None] - (a + t[..., None] * ab), axis=2), axis=1)


def _circle_fit(xy):
    a = np.column_stack([2 * xy, np.ones(len(xy))])
    c = np.linalg.lstsq(a, (xy**2).sum(1), rcond=None)[0]
    return c[:2], np.sqrt(c[2] + c[:2] @ c[:2])


def test_million_points_with_intensity():
    out = synth_scan.run(synth_scan.params())
    pts = out["points"]
    assert len(pts) == 1_000_000 and pts.dim == 3
    inten = pts.attributes["intensity"]
    assert inten.dtype == np.float32 and inten.min() >= 0 and inten.max() <= 1
    lo, hi = pts.xyz.min(0), pts.xyz.max(0)
    np.testing.assert_allclose(lo, [0, -2, 0], atol=0.02)
    np.testing.assert_allclose(hi, [20, 2, 5], atol=0.02)
    assert out["rib_x"] == [2.0, 6.0, 10.0, 14.0, 18.0] and len(out["reference"]) == 5


def test_density_falls_off_and_gaps_exist():
    s = scan.vault_scan(n=200_000, gaps=0, seed=1)
    wall = s.xyz[np.abs(s.xyz[:, 1] + 2) < 0.01]  # left wall
    near = np.sum(np.abs(wall[:, 0] - 5) < 1)  # beside the scanner at x = 5
    far = np.sum(np.abs(wall[:, 0] - 10) < 1) + 1  # between the scanners, farther away
    assert near > 1.3 * far
    g = scan.vault_scan(n=200_000, gaps=30, gap_radius=0.5, seed=1)

    def empty_bins(xyz):  # 0.25 m bins on the left wall
        w = xyz[np.abs(xyz[:, 1] + 2) < 0.01]
        h = np.histogram2d(w[:, 0], w[:, 2], bins=[80, 12], range=[[0, 20], [0, 3]])[0]
        return int((h == 0).sum())

    assert empty_bins(s.xyz) == 0 and empty_bins(g.xyz) >= 4


@pytest.mark.parametrize("vault", ["semicircular", "pointed"])
def test_section_at_rib_recovers_reference(vault):
    s = scan.vault_scan(n=300_000, vault=vault, gaps=0, seed=2)
    ref = synth_scan.run(synth_scan.params(n=10, vault=vault))["reference"]
    for x, arch, fr in zip(s.rib_x[1:4], s.arches[1:4], s.frames[1:4]):
        sl = pre.section_slabs(s.xyz, [x, 0, 0], [1, 0, 0], thickness=0.05)[0]
        np.testing.assert_allclose(sl.frame.origin, fr.origin)
        np.testing.assert_allclose([sl.frame.u, sl.frame.v], [fr.u, fr.v], atol=1e-15)
        xy = sl.xy[sl.xy[:, 1] > 3.02]  # the arch above the springing line
        d = _to_polyline(xy, arch)
        assert len(xy) > 100 and np.median(d) < 0.004 and np.percentile(d, 99) < 0.015
    if vault == "semicircular":
        centre, r = _circle_fit(xy)
        np.testing.assert_allclose(centre, [0, 3], atol=3e-3)
        assert abs(r - (2.0 - 0.15)) < 3e-3
        np.testing.assert_allclose(np.hypot(arch[:, 0], arch[:, 1] - 3), 1.85, atol=1e-12)
    else:
        assert arch[:, 1].max() == pytest.approx(3 + np.sqrt(3.85**2 - 2**2))
    assert ref[0].ordered and ref[0].frame is not None and ref[0].dim == 2


def test_seeded_and_validated():
    a = scan.vault_scan(n=5000, seed=7)
    b = scan.vault_scan(n=5000, seed=7)
    np.testing.assert_array_equal(a.xyz, b.xyz)
    with pytest.raises(ValueError, match="rib_depth"):
        scan.vault_scan(n=10, rib_depth=3.0)
