"""A synthetic terrestrial-laser scan of a vaulted corridor, with exact reference arches.

The paper (Ivanova, Sect. 4) validates on synthetic clouds generated around known
target curves; this module builds the 3D counterpart for the section workflow
(scan → plane section → 2D fit → back to 3D): a barrel-vaulted corridor with transverse
arches (ribs) whose intrados is known exactly.

Geometry (metres, corridor along +x from x = 0 to ``length``)::

    floor      z = 0, |y| ≤ width/2
    walls      y = ±width/2, 0 ≤ z ≤ height          (height = springing line)
    vault      barrel vault over the walls: semicircle (radius width/2, centre
               (y, z) = (0, height)) or pointed (two arcs of radius ρ = ratio·width,
               centres (±(ρ − width/2), height), meeting at y = 0)
    ribs       transverse arches of width ``rib_width`` (along x) and depth
               ``rib_depth`` below the vault, centred at regular ``rib_spacing``:
               intrados = the vault profile offset inwards by rib_depth (same centres,
               radius − depth), carried down to the floor by pilasters
               (faces y = ±(width/2 − depth)); their side faces are sampled too.

Scanner model (choices the paper leaves open): each scanner at position s sees a
surface point p with normal n̂ at density ∝ max(0, cos θ)·min(1, (d_ref/|p − s|)²),
θ the incidence angle; densities of several scanners add. Noise is range noise along
the line of sight of the dominant scanner, N(0, σ²). Occlusions are random discs of
surface removed. Intensity ∝ material albedo + incidence term − range term + noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.types import Frame

__all__ = ["VaultScan", "arch_profile", "vault_scan"]

_ALBEDO = {"floor": 0.30, "wall": 0.45, "vault": 0.50, "rib": 0.62}


@dataclass(frozen=True)
class VaultScan:
    """Result of :func:`vault_scan`.

    xyz : (n, 3) float64 noisy scan points.
    intensity : (n,) float32 in [0, 1].
    rib_x : (m,) float64 x of each rib's centre plane.
    arches : list of (k, 2) float64 exact rib intrados per rib, in the plane coordinates
        (u, v) = (y, z) of ``frames[i]`` (origin (rib_x[i], 0, 0), u = +ŷ, v = +ẑ, the
        frame preprocess.section builds for normal +x̂), ordered springer to springer.
    frames : list of Frame, one per rib.
    """

    xyz: np.ndarray
    intensity: np.ndarray
    rib_x: np.ndarray
    arches: list[np.ndarray]
    frames: list[Frame]


@dataclass(frozen=True)
class _Geom:
    length: float
    width: float
    height: float
    rho: float  # vault arc radius
    ecc: float  # |y| of each arc's centre (0 for a semicircle)
    rib_x: np.ndarray
    rib_width: float
    rib_depth: float

    def alpha(self, r: float | np.ndarray) -> float | np.ndarray:
        """Angle from the springer to the crown of an arc of radius r (centre ecc)."""
        return np.arccos(np.clip(self.ecc / r, -1.0, 1.0))

    def in_band(self, x: np.ndarray) -> np.ndarray:
        if len(self.rib_x) == 0:
            return np.zeros(len(x), dtype=bool)
        k = np.clip(np.searchsorted(self.rib_x, x), 1, len(self.rib_x)) - 1
        near = np.minimum(np.abs(x - self.rib_x[k]),
                          np.abs(x - self.rib_x[np.minimum(k + 1, len(self.rib_x) - 1)]))
        return near < self.rib_width / 2


def arch_profile(width: float, height: float, rho: float, depth: float = 0.0,
                 n: int = 1001) -> np.ndarray:
    """(n, 2) float64 points (y, z) of an arch intrados, springer (−y) to springer (+y).

    The arch is two arcs of radius ρ − depth centred at (∓(ρ − width/2), height)
    (ρ = width/2: a semicircle), sampled evenly in angle on each half, crown included.
    """
    ecc = rho - width / 2
    r = rho - depth
    if r <= ecc or r <= 0:
        raise InputError(f"rib depth {depth} leaves no arch for span {width} (radius {rho})")
    a = np.arccos(ecc / r)
    half = (n + 1) // 2
    phi = np.linspace(0.0, a, half)
    left = np.column_stack([ecc - r * np.cos(phi), height + r * np.sin(phi)])
    right = np.column_stack([-(ecc - r * np.cos(phi[::-1])), height + r * np.sin(phi[::-1])])
    return np.vstack([left, right[1:] if n % 2 else right])


def _arc(g: _Geom, rng: np.random.Generator, m: int, r: float, x: np.ndarray):
    """m points on the arched surface of radius r (centres ±ecc) at abscissae x."""
    side = rng.choice(np.array([-1.0, 1.0]), m)
    phi = rng.uniform(0.0, g.alpha(r), m)
    c, s = np.cos(phi), np.sin(phi)
    xyz = np.column_stack([x, side * (r * c - g.ecc), g.height + r * s])
    nrm = np.column_stack([np.zeros(m), -side * c, -s])
    return xyz, nrm


def _surfaces(g: _Geom):
    """(name, material, sampling-domain area, sampler) per surface type."""
    L, w, h, d, bw = g.length, g.width, g.height, g.rib_depth, g.rib_width
    nr = len(g.rib_x)
    rr = g.rho - d

    def floor(rng, m):
        xyz = np.column_stack([rng.uniform(0, L, m), rng.uniform(-w / 2, w / 2, m),
                               np.zeros(m)])
        keep = ~(g.in_band(xyz[:, 0]) & (np.abs(xyz[:, 1]) > w / 2 - d))
        return xyz, np.tile([0.0, 0.0, 1.0], (m, 1)), keep

    def walls(rng, m):
        side = rng.choice(np.array([-1.0, 1.0]), m)
        xyz = np.column_stack([rng.uniform(0, L, m), side * w / 2, rng.uniform(0, h, m)])
        nrm = np.column_stack([np.zeros(m), -side, np.zeros(m)])
        return xyz, nrm, ~g.in_band(xyz[:, 0])

    def vault(rng, m):
        x = rng.uniform(0, L, m)
        xyz, nrm = _arc(g, rng, m, g.rho, x)
        return xyz, nrm, ~g.in_band(x)

    def _band_x(rng, m):
        k = rng.integers(0, nr, m)
        return g.rib_x[k] + rng.uniform(-bw / 2, bw / 2, m)

    def rib_intrados(rng, m):
        xyz, nrm = _arc(g, rng, m, rr, _band_x(rng, m))
        return xyz, nrm, np.ones(m, dtype=bool)

    def pilasters(rng, m):
        side = rng.choice(np.array([-1.0, 1.0]), m)
        xyz = np.column_stack([_band_x(rng, m), side * (w / 2 - d), rng.uniform(0, h, m)])
        nrm = np.column_stack([np.zeros(m), -side, np.zeros(m)])
        return xyz, nrm, np.ones(m, dtype=bool)

    def rib_sides(rng, m):
        # faces x = rib_x ± bw/2 between the rib intrados (rr) and the vault (rho),
        # plus the pilaster sides below the springing line
        k = rng.integers(0, nr, m)
        face = rng.choice(np.array([-1.0, 1.0]), m)
        side = rng.choice(np.array([-1.0, 1.0]), m)
        a_arch = g.alpha(g.rho) * (g.rho**2 - rr**2) / 2
        a_pil = d * h
        arch = rng.uniform(0, a_arch + a_pil, m) < a_arch
        r = np.sqrt(rng.uniform(rr**2, g.rho**2, m))
        phi = rng.uniform(0.0, g.alpha(g.rho), m)
        y = np.where(arch, side * (r * np.cos(phi) - g.ecc),
                     side * (w / 2 - rng.uniform(0, d, m)))
        z = np.where(arch, h + r * np.sin(phi), rng.uniform(0, h, m))
        xyz = np.column_stack([g.rib_x[k] + face * bw / 2, y, z])
        nrm = np.column_stack([face, np.zeros(m), np.zeros(m)])
        return xyz, nrm, side * y >= 0  # arch half-annulus may cross the crown: drop

    a_arc = 2 * g.alpha(g.rho) * g.rho
    surf = [("floor", "floor", L * w, floor), ("walls", "wall", 2 * L * h, walls),
            ("vault", "vault", L * a_arc, vault)]
    if nr:
        a_rib = 2 * g.alpha(rr) * rr
        a_side = 2 * nr * 2 * (g.alpha(g.rho) * (g.rho**2 - rr**2) / 2 + d * h)
        surf += [("ribs", "rib", nr * bw * a_rib, rib_intrados),
                 ("pilasters", "rib", nr * bw * 2 * h, pilasters),
                 ("rib_sides", "rib", a_side, rib_sides)]
    return surf


def _candidates(g: _Geom, surf, rng: np.random.Generator, m: int):
    areas = np.array([s[2] for s in surf])
    counts = rng.multinomial(m, areas / areas.sum())
    xyz, nrm, keep, alb = [], [], [], []
    for (_, mat, _, sampler), c in zip(surf, counts):
        p, q, k = sampler(rng, int(c))
        xyz.append(p)
        nrm.append(q)
        keep.append(k)
        alb.append(np.full(int(c), _ALBEDO[mat]))
    return np.vstack(xyz), np.vstack(nrm), np.concatenate(keep), np.concatenate(alb)


def _visibility(xyz: np.ndarray, nrm: np.ndarray, scanners: np.ndarray, d_ref: float):
    """Density weight Σ_s max(0, cos θ_s)·min(1, (d_ref/d_s)²), and the dominant scanner."""
    w_best = np.full(len(xyz), -1.0)
    best = np.zeros(len(xyz), dtype=np.int64)
    total = np.zeros(len(xyz))
    for i, s in enumerate(scanners):  # a handful of scanners: loop over them, not points
        ray = s - xyz
        dist = np.sqrt(np.einsum("ij,ij->i", ray, ray))
        cos = np.einsum("ij,ij->i", ray, nrm) / np.maximum(dist, 1e-12)
        wi = np.maximum(cos, 0.0) * np.minimum(1.0, (d_ref / np.maximum(dist, 1e-12)) ** 2)
        total += wi
        better = wi > w_best
        best[better] = i
        w_best[better] = wi[better]
    return total, best


def vault_scan(
    n: int = 1_000_000,
    length: float = 20.0,
    width: float = 4.0,
    height: float = 3.0,
    vault: str = "semicircular",
    pointed_ratio: float = 1.0,
    rib_spacing: float = 4.0,
    rib_width: float = 0.4,
    rib_depth: float = 0.15,
    sigma: float = 0.003,
    scanners: np.ndarray | None = None,
    falloff: float = 4.0,
    gaps: int = 20,
    gap_radius: float = 0.3,
    seed: int = 0,
) -> VaultScan:
    """Sample a noisy scan of a vaulted corridor with ribs (see the module docstring).

    Parameters
    ----------
    n : int
        Number of points returned (exactly).
    length, width, height : float
        Corridor length (along x), clear span (y) and springing height (z), metres.
    vault : {"semicircular", "pointed"}
    pointed_ratio : float
        Pointed vault: arc radius / span (≥ 0.5; 1 = equilateral arch).
    rib_spacing, rib_width, rib_depth : float
        Ribs every ``rib_spacing`` (centred in the corridor, at least half a spacing
        from the ends; none when longer than the corridor), their width along x and
        their depth below the vault.
    sigma : float
        Range-noise standard deviation (m); 0.003 = 3 mm, typical of a TLS.
    scanners : (s, 3) float64, optional
        Scanner positions; default two tripods at x = length/4 and 3·length/4,
        y = 0, z = 1.5.
    falloff : float
        d_ref (m): density is constant up to this range and falls as 1/d² beyond.
    gaps, gap_radius : int, float
        Number of occlusion holes and their mean radius (m; each in [0.5, 1.5]×).
    seed : int

    Returns
    -------
    VaultScan

    Notes
    -----
    Candidates are drawn uniformly by area on every surface (in batches), thinned by
    the scanner density weight (rejection, normalised by the first batch's maximum)
    and by the occlusion holes, then n of the accepted are kept at random. Vectorised:
    1M points take about a second.
    """
    if int(n) < 1:
        raise InputError(f"n must be ≥ 1 (got {n!r})")
    if not (length > 0 and width > 0 and height > 0):
        raise InputError(f"length, width, height must be > 0 (got {length}, {width}, {height})")
    if vault not in ("semicircular", "pointed"):
        raise InputError(f"vault must be 'semicircular' or 'pointed' (got {vault!r})")
    if vault == "pointed" and pointed_ratio < 0.5:
        raise InputError(f"pointed_ratio must be ≥ 0.5 (got {pointed_ratio!r})")
    if not 0 < rib_depth < width / 2 or not rib_width > 0 or not rib_spacing > rib_width:
        raise InputError(
            f"need 0 < rib_depth < width/2 and rib_spacing > rib_width > 0 (got depth "
            f"{rib_depth}, width {rib_width}, spacing {rib_spacing})")
    if sigma < 0 or falloff <= 0 or gaps < 0 or gap_radius <= 0:
        raise InputError(f"need sigma ≥ 0, falloff > 0, gaps ≥ 0 and gap_radius > 0 (got sigma "
                         f"{sigma!r}, falloff {falloff!r}, gaps {gaps!r}, gap_radius "
                         f"{gap_radius!r})")
    rng = np.random.default_rng(seed)
    rho = width / 2 if vault == "semicircular" else pointed_ratio * width
    nr = int(np.floor(length / rib_spacing + 1e-9))
    rib_x = (length - (nr - 1) * rib_spacing) / 2 + rib_spacing * np.arange(nr)
    g = _Geom(float(length), float(width), float(height), float(rho), float(rho - width / 2),
              rib_x.astype(np.float64), float(rib_width), float(rib_depth))
    if scanners is None:
        scanners = np.array([[length / 4, 0.0, 1.5], [3 * length / 4, 0.0, 1.5]])
    scanners = np.asarray(scanners, dtype=np.float64).reshape(-1, 3)
    surf = _surfaces(g)

    holes = _candidates(g, surf, rng, max(int(gaps), 1))[0][: int(gaps)]
    hole_r = gap_radius * rng.uniform(0.5, 1.5, len(holes))

    kept_xyz, kept_nrm, kept_alb, kept_sc, kept_w = [], [], [], [], []
    have, w_max, rate = 0, None, 0.5
    while have < n:
        m = int(min(max((n - have) / rate * 1.1, 20_000), 4_000_000))
        xyz, nrm, keep, alb = _candidates(g, surf, rng, m)
        w, sc = _visibility(xyz, nrm, scanners, falloff)
        if w_max is None:
            w_max = float(w.max()) or 1.0
        keep &= rng.random(m) * w_max < w
        for c, r in zip(holes, hole_r):  # a few holes: per hole, the points in its x band
            idx = np.flatnonzero(keep & (np.abs(xyz[:, 0] - c[0]) <= r))
            q = xyz[idx] - c
            keep[idx[np.einsum("ij,ij->i", q, q) <= r * r]] = False
        if not keep.any() and have == 0 and m >= 4_000_000:
            raise InputError("no surface point is visible from the scanner positions")
        rate = max(keep.mean(), 1e-3)
        kept_xyz.append(xyz[keep])
        kept_nrm.append(nrm[keep])
        kept_alb.append(alb[keep])
        kept_sc.append(sc[keep])
        kept_w.append(w[keep])
        have += int(keep.sum())
    xyz, nrm, alb = np.vstack(kept_xyz), np.vstack(kept_nrm), np.concatenate(kept_alb)
    sc = np.concatenate(kept_sc)
    pick = rng.permutation(len(xyz))[:n]
    xyz, nrm, alb, sc = xyz[pick], nrm[pick], alb[pick], sc[pick]

    ray = xyz - scanners[sc]
    dist = np.sqrt(np.einsum("ij,ij->i", ray, ray))
    los = ray / np.maximum(dist, 1e-12)[:, None]
    cos = np.abs(np.einsum("ij,ij->i", los, nrm))
    xyz = xyz + rng.normal(0.0, sigma, n)[:, None] * los  # range noise
    inten = alb + 0.3 * cos - 0.01 * dist + rng.normal(0.0, 0.02, n)
    inten = np.clip(inten, 0.0, 1.0).astype(np.float32)

    arch = arch_profile(width, height, rho, rib_depth)
    frames = [Frame(np.array([x, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]),
                    np.array([0.0, 0.0, 1.0])) for x in rib_x]
    return VaultScan(xyz, inten, g.rib_x, [arch.copy() for _ in rib_x], frames)
