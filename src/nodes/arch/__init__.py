"""Arches: the classical arch types as chains of primitives, synthetic arch sections,
and (``analyze.arch``) the type and numbers of a fitted arch."""

from curveflow.nodes.arch import nodes  # noqa: F401
