from . import nodes  # noqa: F401  (registers export.* nodes)
