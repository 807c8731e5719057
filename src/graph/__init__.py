"""The curveflow engine: node specs, registry, graph model, validation, scheduler,
cache and executors. It knows nothing about geometry."""

from curveflow.graph.atomic import atomic_output
from curveflow.graph.errors import (
    GraphError,
    InputError,
    NodeFailure,
    Problem,
    RunError,
    UserError,
    is_user_error,
)
from curveflow.graph.model import Graph, NodeHandle, OutputRef, RunResult
from curveflow.graph.ports import Files, port_type
from curveflow.graph.progress import report_progress
from curveflow.graph.registry import REGISTRY, Registry
from curveflow.graph.spec import Input, InputPath, NodeSpec, Output, OutputPath, Params, node

__all__ = ["REGISTRY", "Files", "Graph", "GraphError", "Input", "InputError", "InputPath",
           "NodeFailure", "NodeHandle", "NodeSpec", "Output", "OutputPath", "OutputRef",
           "Params", "Problem", "Registry", "RunError", "RunResult", "UserError",
           "atomic_output", "is_user_error", "node", "port_type", "report_progress"]
