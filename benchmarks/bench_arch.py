"""Arch reports on synthetic arches of every type: is the type right, and are every
radius within 1 % and every centre within 1 % of the span?

Grid: every type of :data:`~curveflow.nodes.arch.shapes.ARCH_TYPES` × ordered and
unordered × σ = 0.5 % and 1 % of the span × 0 and 3 % outliers × seeds, jambs of half
the span on both sides. Each seed draws the shape parameters too (rise, radius ratio,
haunch radius and angles, from the ranges in ``SHAPES``), so the suite is not the
defaults only. Each case runs the path a user's points take: ``analyze.arch`` on
Points (outliers dropped, unordered points ordered, σ̂ measured, fit_primitives,
classification).

With ``--free`` the same cleaned, ordered points also go through the in-house peer
route (a free chain of fit_primitives read by analyze_arch's rules), side by side.

"truth beats other types %": the share of cases where the true model at the true
parameters has a lower BIC than every fitted model of another type. Low together with
"type right" (the three-centred arch), it shows the points cannot separate the types at
that noise and point count. It stays below 100 for pointed arches even where the choice
is right: the ogee and four-centred models contain the pointed one, and their fits
beat the exact truth by what their extra parameters fit of the noise.

Pieces are matched to the truth one to one in order along the arch (left to right);
a case whose arch has a different number of pieces than the truth fails the radius and
centre criteria. Ellipses: both semi-axes within 1 %.

    python benchmarks/bench_arch.py --seeds 3 --first-seed 3 --jobs 2
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from curveflow.graph import REGISTRY
from curveflow.nodes.arch.classify import analyze_arch
from curveflow.nodes.arch.measure import Section, section_of_points
from curveflow.nodes.arch.models import ARCH_MODELS, TRUNCATE, _refined, _scored, residuals
from curveflow.nodes.arch.report import _jambs, _with_stderr
from curveflow.nodes.arch.shapes import ARCH_TYPES
from curveflow.nodes.arch.synth import arch_sample
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.primitives.pieces import Arc, EllipseArc, piece_from_json
from curveflow.nodes.primitives.select import fit_primitives
from curveflow.nodes.types import Points

SHAPES = {  # uniform ranges of the shape parameters (lengths × span; angles in degrees)
    "semicircular": {},
    "segmental": {"rise": (0.2, 0.4)},
    "horseshoe": {"rise": (0.62, 0.75)},
    "pointed_equilateral": {},
    "pointed_lancet": {"ratio": (1.2, 1.8)},
    "pointed_drop": {"ratio": (0.6, 0.85)},
    "three_centred": {"rise": (0.3, 0.4), "r1": (0.14, 0.2)},
    "four_centred": {"rise": (0.25, 0.33), "r1": (0.12, 0.18), "phi": (50.0, 65.0)},
    "elliptical": {"rise": (0.25, 0.42)},
    "ogee": {"phi": (50.0, 65.0), "psi": (10.0, 25.0)},
}


def shape_of(kind: str, rng: np.random.Generator) -> dict[str, float]:
    return {k: float(rng.uniform(*r)) for k, r in SHAPES[kind].items()}


def _left_to_right(pieces: list) -> list:
    if pieces and pieces[0].start[0] > pieces[-1].end[0]:
        return [p.reversed() for p in reversed(pieces)]
    return pieces


def errors(truth: list, got: list) -> tuple[float, float]:
    """(largest relative radius or axis error, largest centre error) over the pieces
    matched in order; (inf, inf) when the counts or kinds differ."""
    rad, cen, _, _ = errors_and_stderr(truth, got)
    return rad, cen


def errors_and_stderr(truth: list, got: list) -> tuple[float, float, float, float]:
    """:func:`errors` and the reported standard errors of the same two numbers: the
    largest relative se of a radius or axis, the largest se of a centre (its two
    components' root sum of squares); NaN where a piece carries none, inf when the
    counts or kinds differ."""
    truth, got = _left_to_right(list(truth)), _left_to_right(list(got))
    if len(truth) != len(got) or any(t.kind != g.kind for t, g in zip(truth, got)):
        return (float("inf"),) * 4
    rad, cen, se_rad, se_cen = 0.0, 0.0, 0.0, 0.0
    for t, g in zip(truth, got):
        se = g.stderr or {}
        if isinstance(t, Arc):
            rad = max(rad, abs(g.radius / t.radius - 1))
            se_rad = max(se_rad, float(se.get("radius", np.nan)) / t.radius)
        elif isinstance(t, EllipseArc):
            ta, tb = sorted([t.a, t.b])
            ga, gb = sorted([g.a, g.b])
            rad = max(rad, abs(ga / ta - 1), abs(gb / tb - 1))
            axes = np.asarray(se.get("axes", [np.nan, np.nan]), dtype=np.float64)
            se_rad = max(se_rad, float(np.max(axes / np.array([g.a, g.b]))))
        cen = max(cen, float(np.linalg.norm(g.centre - t.centre)))
        se_cen = max(se_cen, float(np.linalg.norm(se.get("centre", [np.nan, np.nan]))))
    return rad, cen, se_rad, se_cen


def free_chain(xyz: np.ndarray, ordered: bool, seed: int) -> tuple[str, list]:
    """The peer in-house route: the same cleaned, ordered points fitted with a free
    chain of primitives (fit_primitives, BIC over lines/arcs/ellipses) and read by the
    rules of analyze_arch — (type, arch pieces)."""
    sec = section_of_points(xyz, ordered, seed)
    fit = fit_primitives(sec.xy, sec.sigma, seed=seed)
    a = analyze_arch(fit.pieces, fit.sigma, None, fit.rms)
    return a.data["type"], [piece_from_json(p) for p in a.data.get("arch_pieces", [])]


def truth_parameters(kind: str, shape: dict, span: float) -> tuple[str, np.ndarray]:
    """The true arch as (model name, parameters) of nodes/arch/models.py (the samples'
    frame: springing-line midpoint at the origin, no tilt)."""
    w = span / 2
    pose = [0.0, 0.0, 0.0, w]
    if kind == "semicircular":
        return kind, np.array(pose)
    if kind in ("segmental", "horseshoe"):
        return "circle", np.r_[pose, shape["rise"] / w]
    if kind.startswith("pointed_"):
        ratio = {"pointed_equilateral": 1.0}.get(kind, shape.get("ratio"))
        return "pointed", np.r_[pose, ratio]
    if kind == "three_centred":
        return kind, np.r_[pose, shape["rise"] / w, shape["r1"] / shape["rise"]]
    if kind == "four_centred":
        return kind, np.r_[pose, shape["rise"] / w, shape["r1"] / w, np.radians(shape["phi"])]
    if kind == "elliptical":
        return kind, np.r_[pose, shape["rise"] / w]
    return "ogee", np.r_[pose, np.radians(shape["phi"]), shape["psi"] / shape["phi"]]


def oracle_right(kind: str, shape: dict, span: float, sec: Section,
                 models: list[dict]) -> bool:
    """Would the true model *at the true parameters* beat every model of another type
    that was fitted (BIC as in nodes/arch/models.py, on the same cleaned points)? When
    not, the points cannot tell the types apart at this noise: no fit of the true
    model can do better than its truth by more than its k."""
    name, p = truth_parameters(kind, shape, span)
    model = next(m for m in ARCH_MODELS if m.name == name)
    r = residuals(p, model, sec.xy, 10.0 * span)
    bic = float(np.minimum(r * r, (TRUNCATE * sec.sigma) ** 2).sum() / sec.sigma**2
                + model.k * np.log(len(r)))
    return bic < min(m["bic"] for m in models if m["model"] != name)


def oracle_fit(kind: str, shape: dict, span: float, sec: Section) -> list:
    """The true model fitted to the same cleaned points *from the true parameters*
    (the refinement of nodes/arch/models.py: least squares on the points within 4σ̂):
    the estimate the data give when the type and the start are right. Its errors are
    the estimator's own, what no choice of type or start can improve — (drawn jambs
    and arch pieces with their stderr, the arch pieces)."""
    name, p = truth_parameters(kind, shape, span)
    model = next(m for m in ARCH_MODELS if m.name == name)
    fit = _refined(_scored(model, sec.xy, sec.sigma, p), sec.xy, sec.sigma, float(p[2]),
                   float(p[3]))
    arch = _with_stderr(fit)
    jambs = [j for j in _jambs(fit, sec.xy, sec.sigma) if j is not None]
    return [*jambs, *arch], arch


def _deviation(pieces: list, s) -> dict:
    """evaluate.deviation of drawn pieces (400 samples each) against the true chain."""
    drawn = [p.point(np.linspace(0.0, 1.0, 400)) for p in pieces]
    return deviation(np.vstack(drawn), [s.reference], s.xyz, drawn)


def run_case(kind: str, ordered: bool, sigma: float, outliers: float, seed: int, n: int,
             span: float = 1.0, free: bool = False) -> dict:
    """One section: σ as a fraction of the span; errors as fractions (centres of the
    span). ``free``: also the free chain + rules (:func:`free_chain`)."""
    rng = np.random.default_rng([seed, ARCH_TYPES.index(kind)])
    shape = {k: v * span if k in ("rise", "r1") else v for k, v in shape_of(kind, rng).items()}
    s = arch_sample(kind, n=n, sigma=sigma * span, outliers=outliers, jamb=0.5,
                    ordered=ordered, seed=seed, span=span, **shape)
    spec = REGISTRY.get("analyze.arch")
    t0 = time.perf_counter()
    r = spec.run(spec.params(seed=seed), section=Points(s.xyz, ordered=ordered))["report"]
    dt = time.perf_counter() - t0
    got = [piece_from_json(p) for p in r.data.get("arch_pieces", [])]
    rad, cen, se_rad, se_cen = errors_and_stderr(s.arch, got)
    cen /= span
    dev = _deviation([piece_from_json(p) for p in r["pieces"]], s)
    sec = section_of_points(s.xyz, ordered, seed)
    o_drawn, o_arch = oracle_fit(kind, shape, span, sec)
    o_rad, o_cen, o_se_rad, o_se_cen = errors_and_stderr(s.arch, o_arch)
    o_dev = _deviation(o_drawn, s)
    row = {"kind": kind, "ordered": ordered, "sigma": sigma, "outliers": outliers,
           "seed": seed, "shape": shape, "type": r["type"], "type_ok": r["type"] == kind,
           "radius_err": rad, "centre_err": cen, "d": dev["d_percent"],
           "coverage": dev["coverage_percent"], "seconds": dt,
           "radius_se": se_rad, "centre_se": se_cen / span,
           "oracle_ok": oracle_right(kind, shape, span, sec, r["models"]),
           "oracle_radius_err": o_rad, "oracle_centre_err": o_cen / span,
           "oracle_radius_se": o_se_rad, "oracle_centre_se": o_se_cen / span,
           "oracle_d": o_dev["d_percent"], "oracle_coverage": o_dev["coverage_percent"],
           "n": len(sec.xy)}
    if free:
        t0 = time.perf_counter()
        kind_free, pieces = free_chain(s.xyz, ordered, seed)
        rad_f, cen_f = errors(s.arch, pieces)
        row.update(free_type_ok=kind_free == kind, free_radius_err=rad_f,
                   free_centre_err=cen_f / span, free_seconds=time.perf_counter() - t0)
    return row


def table(rows: list[dict]) -> str:
    free = all("free_type_ok" in r for r in rows)
    head = ("| type | cases | type right % | radii within 1 % | centres within 1 % of span | "
            "median radius err % | median centre err % span | median d% | median coverage % "
            "| d% ≥ 95 and coverage ≥ 95 % | truth beats other types % | median s |"
            + (" free chain: type right % / radii / centres within 1 % / median s |"
               if free else "") + "\n|---|---|---|---|---|---|---|---|---|---|---|"
            + "---|" + ("---|" if free else "") + "\n")
    lines = []
    for kind in [*ARCH_TYPES, "all"]:
        sel = [r for r in rows if kind in ("all", r["kind"])]
        if not sel:
            continue
        def pct(f, sel=sel) -> float:
            return 100.0 * float(np.mean([f(r) for r in sel]))

        rad = [r["radius_err"] for r in sel]
        cen = [r["centre_err"] for r in sel]
        lines.append(f"| {kind} | {len(sel)} | {pct(lambda r: r['type_ok']):.1f} | "
                     f"{pct(lambda r: r['radius_err'] <= 0.01):.1f} | "
                     f"{pct(lambda r: r['centre_err'] <= 0.01):.1f} | "
                     f"{100 * np.median(rad):.2f} | {100 * np.median(cen):.2f} | "
                     f"{np.median([r['d'] for r in sel]):.1f} | "
                     f"{np.median([r['coverage'] for r in sel]):.1f} | "
                     f"{pct(lambda r: r['d'] >= 95 and r['coverage'] >= 95):.1f} | "
                     f"{pct(lambda r: r['oracle_ok']):.1f} | "
                     f"{np.median([r['seconds'] for r in sel]):.1f} |"
                     + (f" {pct(lambda r: r['free_type_ok']):.1f} / "
                        f"{pct(lambda r: r['free_radius_err'] <= 0.01):.1f} / "
                        f"{pct(lambda r: r['free_centre_err'] <= 0.01):.1f} / "
                        f"{np.median([r['free_seconds'] for r in sel]):.1f} |" if free else ""))
    return head + "\n".join(lines) + "\n"


def separability(kind: str, seed: int, sigma: float, n: int) -> dict:
    """How far the truth is from every other type, at noise σ (fraction of the span)
    with n points: every model fitted (fit_arch) to n *noise-free* points of the true
    chain (jambs included, the shape drawn as in :func:`run_case`). For a model m of
    another type, λ_m = Σ min(r², (4σ)²)/σ² + its gap term is the non-centrality: the
    mean χ² excess it would show over the truth on noisy points, so the expected ΔBIC
    of m against the truth is λ_m + (k_m − k_true) ln n, with a standard deviation of
    about 2√λ_m. P(right) ≈ Φ(ΔBIC / 2√λ) against the closest competitor: where the
    expected ΔBIC is a few units, no criterion on these points separates the types
    (the likelihood ratio is the most powerful test)."""
    from scipy.stats import chi2, norm

    from curveflow.nodes.arch.models import fit_arch
    from curveflow.nodes.arch.shapes import arch_pieces, with_jambs
    from curveflow.nodes.arch.synth import sample_chain

    rng = np.random.default_rng([seed, ARCH_TYPES.index(kind)])
    shape = shape_of(kind, rng)
    chain = with_jambs(arch_pieces(kind, 1.0, **shape), 0.5)
    x = sample_chain(chain, n, 0.0, np.random.default_rng(seed))
    fits = fit_arch(x, sigma)
    name = truth_parameters(kind, shape, 1.0)[0]
    k_true = next(m.k for m in ARCH_MODELS if m.name == name)
    rivals = [(f.model.name, f.bic - f.model.k * np.log(n), f.model.k - k_true)
              for f in fits if f.model.name != name]
    lam = {m: float(v) for m, v, _ in rivals}
    gain = {m: float(v + dk * np.log(n)) for m, v, dk in rivals}
    # nested rivals (λ ≈ 0: the truth is one of theirs) lose by Δk ln n − χ²_Δk
    p_each = {m: float(norm.cdf(g / (2 * np.sqrt(lam[m]))) if lam[m] > 1e-6
                       else chi2.cdf(max(g, 0.0), max(g / np.log(n), 1.0)))
              for m, g in gain.items()}
    closest = min(p_each, key=p_each.get)
    return {"kind": kind, "seed": seed, "sigma": sigma, "shape": shape, "closest": closest,
            "lambda": lam[closest], "delta_bic": gain[closest],
            "p_right": p_each[closest]}


def _pct(sel: list[dict], f) -> float:
    return 100.0 * float(np.mean([bool(f(r)) for r in sel]))


def limits_table(rows: list[dict]) -> str:
    """Per type: the report's own standard errors, and the oracle (the true model
    fitted from the truth, :func:`oracle_fit`) on the same targets — where the oracle
    misses a target too, the points do not determine the number that well."""
    head = ("| type | cases | median radius se % | median centre se % span | radius err ≤ 3 se % "
            "| oracle: radii within 1 % | centres within 1 % | median radius err % | "
            "median radius se % | median d% | median coverage % | d% ≥ 95 and coverage "
            "≥ 95 % | median points |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for kind in [*ARCH_TYPES, "all"]:
        sel = [r for r in rows if kind in ("all", r["kind"])]
        if not sel:
            continue
        med = lambda key, sel=sel: float(np.median([r[key] for r in sel]))  # noqa: E731
        lines.append(
            f"| {kind} | {len(sel)} | {100 * med('radius_se'):.2f} | "
            f"{100 * med('centre_se'):.2f} | "
            f"{_pct(sel, lambda r: r['radius_err'] <= 3 * r['radius_se']):.1f} | "
            f"{_pct(sel, lambda r: r['oracle_radius_err'] <= 0.01):.1f} | "
            f"{_pct(sel, lambda r: r['oracle_centre_err'] <= 0.01):.1f} | "
            f"{100 * med('oracle_radius_err'):.2f} | {100 * med('oracle_radius_se'):.2f} | "
            f"{med('oracle_d'):.1f} | {med('oracle_coverage'):.1f} | "
            f"{_pct(sel, lambda r: r['oracle_d'] >= 95 and r['oracle_coverage'] >= 95):.1f}"
            f" | {med('n'):.0f} |")
    return head + "\n".join(lines) + "\n"


def breakdown(rows: list[dict]) -> str:
    """The targets by condition: σ, outliers, ordered."""
    head = ("| condition | cases | type right % | radii within 1 % | centres within 1 % | "
            "d% ≥ 95 and coverage ≥ 95 % | median d% | median coverage % | oracle radii / "
            "centres within 1 % |\n|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for key in ("sigma", "outliers", "ordered"):
        for value in sorted({r[key] for r in rows}):
            sel = [r for r in rows if r[key] == value]
            lines.append(
                f"| {key} = {value} | {len(sel)} | {_pct(sel, lambda r: r['type_ok']):.1f} | "
                f"{_pct(sel, lambda r: r['radius_err'] <= 0.01):.1f} | "
                f"{_pct(sel, lambda r: r['centre_err'] <= 0.01):.1f} | "
                f"{_pct(sel, lambda r: r['d'] >= 95 and r['coverage'] >= 95):.1f} | "
                f"{np.median([r['d'] for r in sel]):.1f} | "
                f"{np.median([r['coverage'] for r in sel]):.1f} | "
                f"{_pct(sel, lambda r: r['oracle_radius_err'] <= 0.01):.1f} / "
                f"{_pct(sel, lambda r: r['oracle_centre_err'] <= 0.01):.1f} |")
    return head + "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--n", type=int, default=1500, help="points per section")
    ap.add_argument("--span", type=float, default=1.0, help="opening width (units)")
    ap.add_argument("--jobs", type=int, default=1, help="processes")
    ap.add_argument("--free", action="store_true", help="also the free chain of "
                    "fit_primitives read by the rules, side by side")
    ap.add_argument("--types", nargs="*", default=list(ARCH_TYPES))
    ap.add_argument("--out", help="also write the tables (Markdown) here")
    ap.add_argument("--rows", help="also write every case's row (JSON) here")
    ap.add_argument("--separability", action="store_true", help="instead: how far each "
                    "type's truth is from the closest other type (see separability())")
    a = ap.parse_args()
    if a.separability:
        grid = [(kind, seed, sigma, a.n) for kind in a.types
                for seed in range(a.first_seed, a.first_seed + a.seeds)
                for sigma in (0.005, 0.01)]
        with ProcessPoolExecutor(a.jobs) as pool:
            rows = list(pool.map(separability, *zip(*grid)))
        print("| type | σ % span | cases | closest other type | median λ | median expected "
              "ΔBIC | median P(right) | min P(right) |\n|---|---|---|---|---|---|---|---|")
        for kind in a.types:
            for sigma in (0.005, 0.01):
                sel = [r for r in rows if r["kind"] == kind and r["sigma"] == sigma]
                names = sorted({r["closest"] for r in sel})
                print(f"| {kind} | {100 * sigma:g} | {len(sel)} | {', '.join(names)} | "
                      f"{np.median([r['lambda'] for r in sel]):.1f} | "
                      f"{np.median([r['delta_bic'] for r in sel]):.1f} | "
                      f"{np.median([r['p_right'] for r in sel]):.2f} | "
                      f"{min(r['p_right'] for r in sel):.2f} |")
        return
    rows = []
    # seeds outermost: a run cut short still covers every type and condition
    grid = [(kind, ordered, sigma, out, seed, a.n, a.span, a.free)
            for seed, sigma, out, ordered, kind in itertools.product(
                range(a.first_seed, a.first_seed + a.seeds), (0.005, 0.01), (0.0, 0.03),
                (True, False), a.types)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.jobs) as pool:
        results = pool.map(run_case, *zip(*grid))
        for r in results:
            rows.append(r)
            kind, ordered, sigma, out, seed = (r[k] for k in ("kind", "ordered", "sigma",
                                                               "outliers", "seed"))
            print(f"{kind:20s} ordered={ordered!s:5s} σ={sigma:.3f} out={out:.2f} seed={seed} "
                  f"→ {r['type']:20s} radius {100 * r['radius_err']:.2f} % centre "
                  f"{100 * r['centre_err']:.2f} % d% {r['d']:.1f} cov {r['coverage']:.1f} "
                  f"{r['seconds']:.1f}s", flush=True)
    text = (table(rows) + "\nThe data's own limits (reported standard errors; the true "
            "model fitted from the truth):\n\n" + limits_table(rows)
            + "\nBy condition:\n\n" + breakdown(rows))
    print(text)
    if a.rows:
        with open(a.rows, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, default=float)
    print(f"{len(rows)} cases in {time.perf_counter() - t0:.0f} s wall ({a.jobs} processes)")
    if a.out:
        with open(a.out, "w", encoding="utf-8") as fh:
            fh.write(text)


if __name__ == "__main__":
    main()
