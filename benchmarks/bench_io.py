"""Benchmark: reading and writing point files through curveflow vs the libraries directly.

    python benchmarks/bench_io.py [--points 10000000] [--voxel 0.25]
    python benchmarks/bench_io.py --formats ply,pcd,xyz,e57 --points 2000000

``laz`` (the default): read an N-point LAZ file and voxel-downsample it, through
io.read_points vs laspy + Open3D called directly; our reader must stay within 3× of the
direct path. Every other format: write and read N points (with colours and normals)
through ``write_points``/``io.read_points`` and read the same file with the format's
own libraries (Open3D and plyfile for PLY, Open3D for PCD, ``np.loadtxt`` for xyz,
pye57 for E57), printed side by side. Files are generated in a temporary folder and
deleted afterwards. Timings on a busy machine are noisy: compare within one run.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np


def _make_laz(path: Path, n: int) -> None:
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


def _timed(fn: Callable[[], object]) -> tuple[object, float]:
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def _read_node(path: Path) -> object:
    from curveflow.nodes.io import nodes as io_nodes

    spec = io_nodes.read_points
    return spec.run(spec.params(path=str(path)))["points"]


def _laz(d: Path, n: int, voxel: float) -> None:
    import laspy
    import open3d as o3d

    path = d / "bench.laz"
    _, t = _timed(lambda: _make_laz(path, n))
    print(f"generated {n:,} points, {path.stat().st_size / 1e6:.1f} MB LAZ in {t:.1f} s")

    def direct() -> int:
        las = laspy.read(str(path))
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(las.xyz))
        return len(pc.voxel_down_sample(voxel).points)

    def ours() -> int:
        pts = _read_node(path)
        # Points arrays are read-only; Open3D wants a writeable buffer: one copy
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(pts.xyz)))
        return len(pc.voxel_down_sample(voxel).points)

    n_direct, t_direct = _timed(direct)
    n_ours, t_ours = _timed(ours)
    assert n_direct == n_ours, (n_direct, n_ours)
    ratio = t_ours / t_direct
    print(f"points {n:,} → {n_ours:,} after voxel {voxel} m")
    print(f"laspy + open3d direct : {t_direct:7.2f} s")
    print(f"io.read_points + open3d: {t_ours:7.2f} s")
    print(f"ratio {ratio:.2f}× ({'OK' if ratio <= 3 else 'TOO SLOW'}: limit 3×)")


def _peers(fmt: str) -> dict[str, Callable[[Path], np.ndarray]]:
    """The libraries' own readers of ``fmt``: name → path → (n, 3) coordinates."""
    def open3d(p: Path) -> np.ndarray:
        import open3d as o3d

        return o3d.t.io.read_point_cloud(str(p)).point.positions.numpy()

    def plyfile(p: Path) -> np.ndarray:
        import plyfile as pf

        v = pf.PlyData.read(str(p))["vertex"].data
        return np.column_stack([v["x"], v["y"], v["z"]])

    def loadtxt(p: Path) -> np.ndarray:
        return np.loadtxt(p)

    def pye57(p: Path) -> np.ndarray:
        import pye57 as e

        s = e.E57(str(p)).read_scan(0, ignore_missing_fields=True)
        return np.column_stack([s["cartesianX"], s["cartesianY"], s["cartesianZ"]])

    return {"ply": {"open3d": open3d, "plyfile": plyfile}, "pcd": {"open3d": open3d},
            "xyz": {"np.loadtxt": loadtxt}, "e57": {"pye57": pye57}}.get(fmt, {})


def _format(d: Path, fmt: str, n: int) -> None:
    from curveflow.nodes.io.points_io import write_points
    from curveflow.nodes.types import Points

    rng = np.random.default_rng(1)
    xyz = np.array([5e5, 5.4e6, 0.0]) + rng.random((n, 3)) * [100.0, 60.0, 20.0]
    attrs = {} if fmt == "xyz" else {"rgb": rng.random((n, 3)),
                                     "normals": rng.normal(size=(n, 3))}
    pts = Points(xyz, attributes=attrs)
    path, t_write = _timed(lambda: Path(write_points(pts, d / f"bench.{fmt}")))
    got, t_read = _timed(lambda: _read_node(path))
    err = float(np.abs(got.xyz - xyz).max())
    print(f"{fmt:4} {n:>11,} pts {path.stat().st_size / 1e6:8.1f} MB   write {t_write:6.2f} s"
          f"   io.read_points {t_read:6.2f} s   max |Δxyz| {err:.1e}")
    for name, read in _peers(fmt).items():
        peer, t = _timed(lambda r=read: r(path))
        same = np.array_equal(np.asarray(peer, float), got.xyz)
        print(f"{'':33}{name:>22} {t:6.2f} s   ({t_read / t:.2f}× ours/peer, "
              f"{'same points' if same else 'DIFFERENT points'})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10_000_000)
    ap.add_argument("--voxel", type=float, default=0.25)
    ap.add_argument("--formats", default="laz", help="comma-separated: laz, ply, pcd, xyz, "
                                                     "e57, las, npy, csv")
    args = ap.parse_args()
    import laspy  # noqa: F401  (imports out of the timings: Open3D's takes seconds)
    import open3d  # noqa: F401
    import plyfile  # noqa: F401
    import pye57  # noqa: F401

    with tempfile.TemporaryDirectory() as tmp:
        for fmt in args.formats.split(","):
            if fmt == "laz":
                _laz(Path(tmp), args.points, args.voxel)
            else:
                _format(Path(tmp), fmt, args.points)


if __name__ == "__main__":
    main()
