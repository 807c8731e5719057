"""Benchmark: read an N-point LAZ file and voxel-downsample it, through io.read_points vs
laspy + Open3D called directly. Our reader must stay within 3× of the direct path.

    python benchmarks/bench_io.py [--points 10000000] [--voxel 0.05]

The file (a synthetic 100 m × 60 m × 20 m survey-grid scan with RGB and intensity) is
generated in a temporary folder and deleted afterwards.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def _make_file(path: Path, n: int) -> None:
    import laspy

    rng = np.random.default_rng(0)
    header = laspy.LasHeader(point_format=7, version="1.4")
    header.scales = np.full(3, 1e-4)
    header.offsets = np.array([500_000.0, 5_000_000.0, 0.0])
    las = laspy.LasData(header)
    xyz = header.offsets + rng.random((n, 3)) * [100.0, 60.0, 20.0]
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.intensity = rng.integers(0, 65535, n, dtype=np.uint16)
    rgb = rng.integers(0, 65535, (n, 3), dtype=np.uint16)
    las.red, las.green, las.blue = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    las.write(str(path))


def _direct(path: Path, voxel: float) -> tuple[int, float]:
    import laspy
    import open3d as o3d

    t0 = time.perf_counter()
    las = laspy.read(str(path))
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(las.xyz))
    down = pc.voxel_down_sample(voxel)
    return len(down.points), time.perf_counter() - t0


def _ours(path: Path, voxel: float) -> tuple[int, float]:
    import open3d as o3d

    from curveflow.nodes.io import nodes as io_nodes

    t0 = time.perf_counter()
    spec = io_nodes.read_points
    pts = spec.run(spec.params(path=str(path)))["points"]
    # Points arrays are read-only; Open3D wants a writeable buffer: one copy
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(pts.xyz)))
    down = pc.voxel_down_sample(voxel)
    return len(down.points), time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10_000_000)
    ap.add_argument("--voxel", type=float, default=0.25)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.laz"
        t0 = time.perf_counter()
        _make_file(path, args.points)
        print(f"generated {args.points:,} points, {path.stat().st_size / 1e6:.1f} MB LAZ "
              f"in {time.perf_counter() - t0:.1f} s")
        n_direct, t_direct = _direct(path, args.voxel)
        n_ours, t_ours = _ours(path, args.voxel)
        assert n_direct == n_ours, (n_direct, n_ours)
        ratio = t_ours / t_direct
        print(f"points {args.points:,} → {n_ours:,} after voxel {args.voxel} m")
        print(f"laspy + open3d direct : {t_direct:7.2f} s")
        print(f"io.read_points + open3d: {t_ours:7.2f} s")
        print(f"ratio {ratio:.2f}× ({'OK' if ratio <= 3 else 'TOO SLOW'}: limit 3×)")


if __name__ == "__main__":
    main()
