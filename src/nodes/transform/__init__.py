"""Small transforms of points and numbers."""

from . import nodes  # noqa: F401
