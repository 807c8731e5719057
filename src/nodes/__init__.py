"""The built-in node library. Importing this package registers every built-in node
type; each subpackage holds plain functions plus the node declarations over them."""

from curveflow.nodes import (  # noqa: F401
    analyze,
    arch,
    curve,
    evaluate,
    export,
    fit,
    io,
    methods,
    plot,
    preprocess,
    primitives,
    synth,
    transform,
)
