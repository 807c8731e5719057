"""Atomic file output for node bodies: the engine's one implementation,
:func:`curveflow.graph.atomic.atomic_output`, under the name node code has always used.

A reader of the target sees either the old file or the complete new one; the temporary
file keeps the target's extension (libraries choose the format from it), is created with
the user's umask, and a target that is a symbolic link is refused.
"""

from curveflow.graph.atomic import atomic_output

__all__ = ["atomic_output"]
