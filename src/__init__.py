"""curveflow: a node-based dataflow framework that turns noisy 2D/3D scanned point
clouds into clean curves for heritage building modelling (HBIM)."""

from curveflow.graph import Graph, GraphError, RunError
from curveflow.nodes.types import Curve, Frame, Metrics, Points, Report, Skeleton, Table

__version__ = "0.1.0"
__all__ = ["Curve", "Frame", "Graph", "GraphError", "Metrics", "Points", "Report", "RunError",
           "Skeleton", "Table", "__version__"]
