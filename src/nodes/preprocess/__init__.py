from . import nodes  # noqa: F401
from . import scan_nodes  # noqa: F401
