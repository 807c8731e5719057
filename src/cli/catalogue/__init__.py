"""Commands that describe what is registered: ``nodes`` and ``schema``."""

from curveflow.cli.catalogue import nodes, schema

__all__ = ["nodes", "schema"]
