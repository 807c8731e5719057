from . import nodes  # noqa: F401
