from . import nodes  # noqa: F401  (registers io.* nodes)
