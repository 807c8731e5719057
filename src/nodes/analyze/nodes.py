"""Node declarations of the analyze job: ``analyze.cloud`` and ``auto.fit``."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from curveflow.graph.expansion import Expansion
from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.analyze.chains import CHAINS, chain_expansion
from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.analyze.select import choose_chain
from curveflow.nodes.types import Curve, Points, Report, Skeleton

Chain = Literal["auto", "normal_vector", "crawling", "gravity", "trend", "trend_gravity",
                "spline"]
assert set(CHAINS) | {"auto"} == set(Chain.__args__), "Chain lists every entry of CHAINS"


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


class AutoFitParams(Params):
    goal: Literal["sketch", "accurate", "topology"] = Field(
        "accurate", description="'sketch': fastest interactive result; 'accurate': best "
        "fidelity; 'topology': skeleton and branches first.")
    chain: Chain = Field("auto", description="'auto' chooses from the analysis; a chain "
                         "name fixes it (what `curveflow fit --graph` writes).")
    seed: int = Field(0, description="Seed of the analysis and the stochastic methods.")


@node("auto.fit", version="5", expands=True,
      inputs={"points": Input(Points, "the cloud to fit")},
      outputs={"curves": Output(Curve, "fitted B-splines, one per branch", many=True),
               "points": Output(Points, "the refined point result of the chosen method"),
               "skeleton": Output(Skeleton, "the curves densely sampled, as one skeleton"),
               "report": Output(Report, "analysis, chain chosen and why")})
def auto_fit_node(params: AutoFitParams, points: Points) -> Expansion:
    """Targeted method selection (paper §4, Conclusions): analyse the cloud, choose the
    method chain for the goal (Normal Vector, Crawling, Trend, Trend → Gravity, or the
    spline alone), run it and finish with a smoothing B-spline. The chain's nodes run as
    nodes of the graph (each step cached; `curveflow fit --graph` writes them). Refuses a
    cloud that is no curve."""
    analysis = analyze_cloud(points.xyz, stored_ordered=points.ordered, seed=params.seed)
    chain, why = choose_chain(analysis, params.goal)  # refuses non-curves
    if params.chain != "auto":
        chain, why = params.chain, [f"chain {params.chain!r} fixed by the graph"]
    data = {**analysis.data, "goal": params.goal, "chain": chain, "reasons": why}
    text = (f"Chain: {chain} (goal {params.goal}).\n" + "\n".join(f"- {w}" for w in why)
            + "\n" + analysis.text)
    return chain_expansion(chain, seed=params.seed,
                           clean=bool(analysis.outlier_fraction),
                           values={"report": Report(data, text)})
