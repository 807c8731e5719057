"""analyze.arch on section points: each arch type's own constrained model fitted by
orthogonal distance and the type chosen by BIC against σ̂ (nodes/arch/models.py,
nodes/arch/report.py). Sections are rotated, shifted and scaled (span 2.7), with fresh
seeds and shape parameters that the benchmark does not draw."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from curveflow.graph import REGISTRY, InputError
from curveflow.nodes.arch.models import fit_arch, placed
from curveflow.nodes.arch.shapes import ARCH_TYPES, arch_pieces, with_jambs
from curveflow.nodes.arch.synth import arch_sample, sample_chain
from curveflow.nodes.primitives.pieces import Arc, EllipseArc, Line
from curveflow.nodes.types import Frame, Points

SPAN, THETA, SHIFT = 2.7, 0.4, np.array([5.0, -2.0])
SHAPES = {  # × span for lengths; inside the types' usual ranges, not the benchmark's draws
    "semicircular": {}, "segmental": {"rise": 0.27}, "horseshoe": {"rise": 0.66},
    "pointed_equilateral": {}, "pointed_lancet": {"ratio": 1.35},
    "pointed_drop": {"ratio": 0.78}, "three_centred": {"rise": 0.36, "r1": 0.18},
    "four_centred": {"rise": 0.29, "r1": 0.16, "phi": 57.0}, "elliptical": {"rise": 0.31},
    "ogee": {"phi": 58.0, "psi": 22.0},
}
FAST = ("semicircular", "pointed_lancet", "three_centred")


def _section(kind: str, seed: int, ordered: bool = True, n: int = 800, sigma: float = 0.005,
             outliers: float = 0.03):
    shape = {k: v * SPAN if k in ("rise", "r1") else v for k, v in SHAPES[kind].items()}
    s = arch_sample(kind, n=n, sigma=sigma * SPAN, outliers=outliers, jamb=0.5,
                    ordered=ordered, seed=seed, span=SPAN, **shape)
    rot = np.array([[np.cos(THETA), -np.sin(THETA)], [np.sin(THETA), np.cos(THETA)]])
    return s.xyz @ rot.T + SHIFT, [placed(p, SHIFT, THETA) for p in s.arch]


def _report(xy: np.ndarray, ordered: bool, frame: Frame | None = None):
    spec = REGISTRY.get("analyze.arch")
    return spec.run(spec.params(), section=Points(xy, ordered=ordered, frame=frame)
                    )["report"]


def _check_numbers(r, truth) -> None:
    got = r["arch_pieces"]
    assert len(got) == len(truth)
    if got[0]["start"][0] * np.cos(THETA) > got[-1]["end"][0] * np.cos(THETA):
        got = got[::-1]
    for g, t in zip(got, truth):
        if isinstance(t, Arc):
            err = abs(g["radius"] - t.radius)
            assert err <= 0.01 * t.radius, (g["radius"], t.radius)
            assert err <= 4 * g["stderr"]["radius"] + 1e-12, "the stderr must be honest"
        elif isinstance(t, EllipseArc):
            assert np.allclose(sorted(g["axes"]), sorted([t.a, t.b]), rtol=0.01)
        assert np.linalg.norm(np.asarray(g["centre"]) - t.centre) <= 0.01 * SPAN


@functools.cache
def _case(kind: str):
    """One section of each type, ordered or not by turns (n = 800)."""
    ordered = ARCH_TYPES.index(kind) % 2 == 0
    xy, truth = _section(kind, 7100 + ARCH_TYPES.index(kind), ordered)
    return _report(xy, ordered), truth


KINDS = [pytest.param(k, marks=[] if k in FAST else [pytest.mark.slow]) for k in ARCH_TYPES]
# kind: the measured failure of the 1 % targets (800 points), and that of the true model
# fitted from the true parameters to the same points (bench_arch.oracle_fit, measured
# 2026-12-17 on the section unrotated): where that misses too, a data limit
NUMBERS_MEASURED = {
    "three_centred": "measured: haunch radius 27 % off (3.4 of its standard errors: a "
                     "haunch arc turning through ~40° at σ = 0.5 % fixes its radius poorly), "
                     "centre 5.1 % of the span; the true model from the true parameters: "
                     "14.5 % and 2.8 %, at a BIC 0.3 above this fit's (a flat valley of "
                     "springing height against haunch radius)",
    "four_centred": "measured: haunch radius 1.8 % off (0.5 of its standard errors); the "
                    "true model from the true parameters: the same",
    "elliptical": "measured: semi-axis 1.4 % off; the true model from the true "
                  "parameters: the same",
    "ogee": "measured: radius 1.3 % off (2.3 of its standard errors); the true model "
            "from the true parameters: the same",
}


@pytest.mark.parametrize("kind", KINDS)
def test_type_of_noisy_sections(kind) -> None:
    """σ = 0.5 % of the span, 3 % outliers, jambs: the type is right, the jambs are
    found, the fit is as close as the noise."""
    r, truth = _case(kind)
    assert r["type"] == kind, r.text
    roles = [p["role"] for p in r["pieces"]]
    assert roles.count("jamb") == 2 and roles.count("arch") == len(truth)
    assert "floor" not in roles
    assert r["residual_rms"] == pytest.approx(0.005 * SPAN, rel=0.2)


@pytest.mark.parametrize("kind", [
    pytest.param(k, marks=([pytest.mark.xfail(strict=True, reason=NUMBERS_MEASURED[k])]
                           if k in NUMBERS_MEASURED else [])
                 + ([] if k in FAST else [pytest.mark.slow])) for k in ARCH_TYPES])
def test_radii_and_centres_of_noisy_sections(kind) -> None:
    """Every radius within 1 % (and within 4 of its own standard errors), every centre
    within 1 % of the span."""
    r, truth = _case(kind)
    _check_numbers(r, truth)


def test_bic_prefers_the_simpler_model_within_the_noise() -> None:
    """A half circle is also a circle (rise = half-span) and an ellipse (b = a): the
    model with fewer parameters wins, and the report lists every model's ΔBIC."""
    xy, _ = _section("semicircular", 7201, n=1000, outliers=0.0)
    r = _report(xy, True)
    assert r["type"] == "semicircular", r.text
    table = {m["model"]: m for m in r["models"]}
    assert len(table) == 7 and r["models"][0]["model"] == "semicircular"
    assert 0 < table["circle"]["delta_bic"] < 3 * np.log(1000)  # nested: same fit, +1 k
    assert table["pointed"]["delta_bic"] > 0 and table["elliptical"]["delta_bic"] > 0
    assert r["span"] == pytest.approx(SPAN, rel=0.005)
    assert abs(r["span"] - SPAN) <= 4 * r["stderr"]["span"]


def test_up_from_the_section_frame() -> None:
    """Points in a vertical section frame: up is world +Z (the frame's v), and the
    fitted tilt stays within the noise of it."""
    xy, _ = _section("segmental", 7301)
    c, s = np.cos(THETA), np.sin(THETA)  # world +Z is (−sin θ, cos θ) in the plane
    frame = Frame(np.zeros(3), np.array([c, 0.0, -s]), np.array([s, 0.0, c]))
    r = _report(xy, True, frame)
    assert r["type"] == "segmental" and r["up_from"].startswith("world +Z")
    assert abs(r["tilt"]) < 1.0


def test_a_rampant_arch_is_unknown_with_the_reason() -> None:
    """Springings at different heights with plumb jambs: no symmetric arch model
    explains the points within the noise."""
    arc = Arc([0.0, 0.0], 0.5, np.pi, -np.radians(150.0))
    chain = [Line(arc.start - [0.0, 0.5], arc.start), arc, Line(arc.end, arc.end - [0.0, 0.7])]
    xy = sample_chain(chain, 900, 0.003, np.random.default_rng(7401))
    r = _report(xy, True)
    assert r["type"] == "unknown" and "no arch model explains" in r["reason"], r.text


def test_too_few_points_is_an_input_error() -> None:
    with pytest.raises(InputError, match="at least 20 points"):
        fit_arch(np.random.default_rng(0).normal(size=(10, 2)), 0.01)


def test_with_jambs_and_without() -> None:
    """An arch without jambs is fitted too (its springings are the section's ends)."""
    s = arch_sample("pointed_drop", n=700, sigma=0.004, jamb=0.0, seed=7501, ratio=0.7)
    r = _report(s.xyz, True)
    assert r["type"] == "pointed_drop", r.text
    assert [p["role"] for p in r["pieces"]].count("jamb") == 0
    assert r["span"] == pytest.approx(1.0, abs=0.01)


def test_a_jambless_segmental_arch_is_not_a_semicircle_drawn_below_the_data() -> None:
    """Without jambs a segmental arch is also the top of a semicircle on a lower
    springing line; the gap term (the arch drawn where there are no points) rules that
    out: the semicircle's stray length is reported and it loses."""
    s = arch_sample("segmental", n=900, sigma=0.004, jamb=0.0, seed=7601, rise=0.3)
    r = _report(s.xyz, True)
    assert r["type"] == "segmental", r.text
    table = {m["model"]: m for m in r["models"]}
    assert table["semicircular"]["stray_length"] > 0.2
    assert table["circle"]["stray_length"] == 0.0


def _closed_section(kind: str, seed: int, n: int = 1600, sigma: float = 0.005):
    """walls (jambs) + arch + floor, as a closed loop cut through a room, span 2,
    rotated and shifted; the floor 1.5 below the springings."""
    chain = with_jambs(arch_pieces(kind, 2.0, **{k: v * 2.0 if k in ("rise", "r1") else v
                                                 for k, v in SHAPES[kind].items()}), 1.5)
    chain = [*chain, Line(chain[-1].end, chain[0].start)]
    xy = sample_chain(chain, n, sigma * 2.0, np.random.default_rng(seed))
    rot = np.array([[np.cos(THETA), -np.sin(THETA)], [np.sin(THETA), np.cos(THETA)]])
    return np.roll(xy, n // 5, axis=0) @ rot.T + SHIFT, rot


@pytest.mark.parametrize("kind,ordered", [("semicircular", True), ("pointed_lancet", False),
                                          ("elliptical", True)])
def test_a_floor_joining_the_jambs_is_not_part_of_the_arch(kind, ordered) -> None:
    """A closed section (walls, arch, floor; the loop starting in a wall): the floor is
    found, left out of the fit and reported with the role 'floor'; the arch is read as
    without it. Up is world +Z through the section frame."""
    xy, rot = _closed_section(kind, 7701)
    if not ordered:
        xy = xy[np.random.default_rng(1).permutation(len(xy))]
    frame = Frame(np.zeros(3), np.array([rot[0, 0], 0.0, rot[0, 1]]),
                  np.array([rot[1, 0], 0.0, rot[1, 1]]))
    r = _report(xy, ordered, frame)
    assert r["type"] == kind, r.text
    roles = [p["role"] for p in r["pieces"]]
    assert roles.count("floor") == 1 and roles.count("jamb") == 2, roles
    floor = np.array([r.data["floor"]["start"], r.data["floor"]["end"]])
    local = (floor - SHIFT) @ rot  # back to the section's own frame
    assert np.allclose(local[:, 1], -1.5, atol=0.01)
    assert np.allclose(sorted(local[:, 0]), [-1.0, 1.0], atol=0.05)
    assert "floor" in r.text
    assert r["residual_rms"] == pytest.approx(0.01, rel=0.2)


def test_no_floor_where_there_is_none() -> None:
    """An arch on jambs, a jambless arch and a flat segmental arch: no floor."""
    for kind, jamb, shape in (("semicircular", 0.5, {}), ("segmental", 0.0, {"rise": 0.1}),
                              ("four_centred", 0.5, {})):
        s = arch_sample(kind, n=900, sigma=0.005, jamb=jamb, seed=7801, outliers=0.03,
                        **shape)
        r = _report(s.xyz, True)
        assert "floor" not in r.data and all(p["role"] != "floor" for p in r["pieces"])


@pytest.mark.slow
def test_the_demo_scan_sections_with_their_floor() -> None:
    """The HBIM demo's sections uncropped (walls, barrel and floor, with the scan's
    holes, occlusions and density falloff): the floor is found and left out, the barrel
    reads semicircular of radius 2 m within 1 %."""
    from curveflow.nodes.synth.scan import vault_scan

    scan = vault_scan(n=300_000, seed=0)
    cut = REGISTRY.get("preprocess.section")
    out = cut.run(cut.params(origin=[2.5, 0, 0], normal=[1, 0, 0], thickness=0.1,
                             spacing=2.0, count=2, empty="skip"), points=Points(scan.xyz))
    spec = REGISTRY.get("analyze.arch")
    for section, label in zip(out["sections"], out["labels"]):
        r = spec.run(spec.params(), section=section, layer=label)["report"]
        assert r["type"] == "semicircular", (label, r.text)
        assert r["radii"] == [pytest.approx(2.0, rel=0.01)]
        assert [p["role"] for p in r["pieces"]].count("floor") == 1
        assert r.data["floor"]["start"][1] == pytest.approx(0.0, abs=0.01)
