"""Imported last by the forkserver, after the modules it preloads (see
:data:`curveflow.graph.executors.PRELOAD`): collect the garbage the imports left, then
freeze (``gc.freeze``) every object that remains.

Frozen objects sit in a permanent generation that no collection traverses. Every worker
forked from the forkserver inherits them so: its collections walk only the objects its
tasks make (not the ~90,000 of the node library, ~120,000 with ``distributed``), its
pages of those objects stay shared with the forkserver (a collection writes to every
object it visits), and the forkserver's own exit, at the end of a run, skips the final
traversal that otherwise held ``curveflow run`` up by 0.5-1 s (measured, 2 workers).
This is the pattern the ``gc.freeze`` documentation gives for forking servers.
"""

import gc

gc.collect()
gc.freeze()
