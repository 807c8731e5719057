"""Engine overhead benchmarks (targets from issue 1/4).

- a 500-node chain of trivial nodes: < 1 s uncached, < 0.3 s fully cached;
- a 3-node graph over a 1,000,000-point cloud: the fully cached re-run takes < 10 % of
  the uncached run.

Run: python benchmarks/bench_engine.py
Each "cached" figure is a fresh Graph run in a fresh memory cache against the disk cache,
as a second CLI invocation would see it.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from curveflow.graph import Graph
from curveflow.graph.model import _MEMORY


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def chain(n: int) -> Graph:
    g = Graph("chain")
    prev = g.add("value.number", value=0.0)
    for _ in range(n - 1):
        prev = g.add("value.add", value=prev.value)
    return g


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        g = chain(500)
        unc = timed(lambda: g.run(cache_dir=tmp_path / "c1"))
        _MEMORY.clear()
        cac = timed(lambda: g.run(cache_dir=tmp_path / "c1"))
        print(f"500-node chain   uncached {unc:.3f} s (target < 1 s)   "
              f"cached {cac:.3f} s (target < 0.3 s)")

        rng = np.random.default_rng(0)
        np.save(tmp_path / "cloud.npy", rng.random((1_000_000, 3)))
        np.savetxt(tmp_path / "cloud.xyz", rng.random((1_000_000, 3)), fmt="%.6f")
        for name in ("cloud.npy", "cloud.xyz"):
            g = Graph("big", base_dir=tmp_path)
            load = g.add("io.read_points", path=name)
            mv = g.add("transform.translate", points=load.points, offset=[1, 2, 3])
            g.add("transform.scale", points=mv.points, factor=2.0)
            cache = tmp_path / f"cache-{name}"
            unc = timed(lambda g=g, cache=cache: g.run(cache_dir=cache))
            _MEMORY.clear()
            cac = timed(lambda g=g, cache=cache: g.run(cache_dir=cache))
            print(f"3 nodes, 1M points ({name})   uncached {unc:.3f} s   cached {cac:.3f} s"
                  f"   ratio {100 * cac / unc:.1f} % (target < 10 %)")


if __name__ == "__main__":
    main()
