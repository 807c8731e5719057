"""Node declarations of the analyze job: ``analyze.cloud`` and ``auto.fit``."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from curveflow.graph.expansion import Expansion
from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.analyze.chains import CHAINS, PRIMITIVES, chain_expansion, form_expansion
from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.analyze.select import choose_chain, measured_params
from curveflow.nodes.analyze.topology import prune_spurs
from curveflow.nodes.types import Curve, Points, Report, Skeleton

Chain = Literal[("auto", *CHAINS)]  # type: ignore[valid-type]  # every entry of the table


class AnalyzeParams(Params):
    seed: int = Field(0, description="Seed of the random subsamples (equal seeds give "
                                     "equal reports).")
    max_points: int = Field(20_000, ge=100, description="The neighbourhood analysis runs "
                            "on a random subsample of at most this many points.")


@node("analyze.cloud", version="3",
      inputs={"points": Input(Points, "the cloud to classify")},
      outputs={"report": Output(Report, "Table 3 attributes with the numbers behind them")})
def analyze_cloud_node(params: AnalyzeParams, points: Points) -> dict[str, Any]:
    """Classify a cloud as the paper's Table 3 does: organised or not, 2D/3D (with its
    plane), distribution type (open, closed, smooth_joints, branching, angular,
    variable_density), resolution, noise σ̂ and outlier fraction. A cloud that is no
    curve gets ``is_curve: false`` and the reason."""
    a = analyze_cloud(points.xyz, stored_ordered=points.ordered, seed=params.seed,
                      max_points=params.max_points)
    return {"report": Report(a.data, a.text)}


@node("analyze.inliers", version="1",
      inputs={"points": Input(Points, "the cloud to clean")},
      outputs={"points": Output(Points, "the cloud without the outliers analyze.cloud "
                                        "detects (order, attributes and frame kept)")})
def inliers_node(params: AnalyzeParams, points: Points) -> dict[str, Any]:
    """Drop the outliers that :func:`~curveflow.nodes.analyze.cloud.analyze_cloud` finds
    (isolated points, and points farther than max(6 σ̂, 2 R) from the cloud's skeleton):
    the same cleaning auto.fit applies before its chain, as an explicit step."""
    a = analyze_cloud(points.xyz, stored_ordered=points.ordered, seed=params.seed,
                      max_points=params.max_points)
    return {"points": points if a.inliers.all() else points.take(a.inliers)}


class PruneParams(Params):
    band: float = Field(0.0, ge=0, description="Noise band width, cloud units: spurs "
                        "shorter than this, or that never leave it, are removed (auto.fit "
                        "uses the analysis' outlier distance max(6 σ̂, 2 R)); 0 = none.")
    junctions: list[list[float]] | None = Field(None, description="Junction positions the "
                                                "analysis found: spurs on a junction farther "
                                                "than 2 × band from all of them are removed "
                                                "too ([] = it found none); empty = no check.")


@node("analyze.prune", version="1",
      inputs={"skeleton": Input(Skeleton, "a traced skeleton (method.trend)")},
      outputs={"skeleton": Output(Skeleton, "the skeleton without its noise spurs, branches "
                                            "through former junctions joined"),
               "points": Output(Points, "its vertices; ordered (and closed) when it is a "
                                        "single branch (or loop)")})
def prune_node(params: PruneParams, skeleton: Skeleton) -> dict[str, Any]:
    """Remove the spurs of a traced skeleton that the cloud analysis does not support:
    end branches on a junction that are shorter than the noise band or stay inside it,
    or whose junction the analysis did not find; the branches left meeting at a node
    are joined, so a plain arc stays one curve."""
    sk = prune_spurs(skeleton, params.band, params.junctions)
    single = len(sk.branches) == 1
    loop = single and int(sk.edges[0, 0]) == int(sk.edges[0, 1])
    xyz = sk.branches[0][:-1] if loop and len(sk.branches[0]) > 1 else sk.points()
    return {"skeleton": sk, "points": Points(xyz, ordered=single, closed=loop,
                                             frame=sk.frame)}


class AutoFitParams(Params):
    goal: Literal["sketch", "accurate", "topology"] = Field(
        "accurate", description="'sketch': fastest interactive result; 'accurate': best "
        "fidelity; 'topology': skeleton and branches first.")
    chain: Chain = Field("auto", description="'auto' chooses from the analysis; a chain "
                         "name fixes it (what `curveflow fit --graph` writes).")
    form: Literal["auto", "primitives", "free_form"] = Field("auto", description=(
        "'auto': with goal 'accurate', a planar single-branch section gets lines, arcs "
        "and ellipses when they explain it within the noise as well as the best spline "
        "(else the spline); 'primitives': lines, arcs and ellipses only (a CAD "
        "drawing); 'free_form': splines only."))
    seed: int = Field(0, description="Seed of the analysis and the stochastic methods.")


def _primitives_apply(analysis: Any) -> bool:
    """A primitive chain describes one planar branch: a curve to the geometry (not only
    to the stored order: a section it cannot resolve gets the Gravity chain on its
    order), planar (2D, or 3D in a plane within the noise) and not branching."""
    return (analysis.is_curve and analysis.dimension == 2
            and analysis.distribution != "branching")


@node("auto.fit", version="6", expands=True,
      inputs={"points": Input(Points, "the cloud to fit")},
      outputs={"curves": Output(Curve, "fitted curves, one per branch: B-splines, or exact "
                                "NURBS of lines and arcs (Curve.pieces)", many=True),
               "points": Output(Points, "the refined point result of the chosen method"),
               "skeleton": Output(Skeleton, "the curves densely sampled, as one skeleton"),
               "report": Output(Report, "analysis, chain chosen and why")})
def auto_fit_node(params: AutoFitParams, points: Points) -> Expansion:
    """Targeted method selection (paper §4, Conclusions): analyse the cloud, choose the
    method chain for the goal (Normal Vector, Crawling, Trend, Trend → Gravity, or the
    spline alone), run it and finish with a smoothing B-spline. With goal ``accurate``
    (``form`` 'auto') a planar single-branch section is also fitted with lines, arcs and
    ellipses (fit.primitives), and those are kept when they explain it within the noise
    as well as the spline (fit.choose_form says why); ``form`` 'primitives' /
    'free_form' fixes the form. The chain's nodes run as nodes of the graph (each step
    cached; `curveflow fit --graph` writes them). Refuses a cloud that is no curve."""
    analysis = analyze_cloud(points.xyz, stored_ordered=points.ordered, seed=params.seed)
    chain, why = choose_chain(analysis, params.goal)  # refuses non-curves
    compare = False
    if params.chain != "auto":
        chain, why = params.chain, [f"chain {params.chain!r} fixed by the graph"]
    elif params.form == "primitives":
        chain, why = PRIMITIVES, ["form 'primitives': the section as lines, circular and "
                                  "elliptical arcs (a CAD drawing), their number and kind "
                                  "chosen by BIC against the noise"]
    elif params.form == "auto" and params.goal == "accurate" and _primitives_apply(analysis):
        compare = True
        why = [*why, "the section is planar with one branch: it is also fitted with "
               "lines, arcs and ellipses, kept if they explain it within the noise"]
    data = {**analysis.data, "goal": params.goal, "form": params.form, "chain": chain,
            "reasons": why}
    text = (f"Chain: {chain} (goal {params.goal}).\n" + "\n".join(f"- {w}" for w in why)
            + "\n" + analysis.text)
    clean = bool(analysis.outlier_fraction)
    measured = measured_params(analysis, params.goal)
    if analysis.closed or compare:
        # a loop: fit.primitives closes its chain (fit.bspline: Points.closed). In the
        # comparison it is told "open" too (ordered points flagged closed stay closed, as
        # fit.primitives reads them), so as not to run order_points' loop test again on
        # the points the analysis has just classified (6–8 ms of auto.fit on a 400–800-
        # point section). Measured on 1,408 ordered and unordered 2D sections (the
        # free-form and arch benches, fresh clouds of seeds 82300–82399): that test never
        # found a loop where the analysis found none
        measured["fit.primitives"] = {
            "closed": analysis.closed or (points.ordered and points.closed)}
    if compare:
        return form_expansion(chain, Report(data, text), seed=params.seed, clean=clean,
                              params=measured)
    return chain_expansion(chain, seed=params.seed, clean=clean, params=measured,
                           values={"report": Report(data, text)})
