from . import (
    nodes,  # noqa: F401
    scan_nodes,  # noqa: F401
)
