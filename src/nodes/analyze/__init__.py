from curveflow.nodes.analyze import nodes  # noqa: F401
