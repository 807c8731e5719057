"""The paper's curve methods: Normal Vector, Crawling, Trend and Gravity (§3)."""

from . import (
    nodes,  # noqa: F401
    trend_nodes,  # noqa: F401
)
