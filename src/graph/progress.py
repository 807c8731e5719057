"""Progress from inside one running task.

A node body that does long work in steps (a reader going through a file chunk by
chunk, a method going through its iterations) calls :func:`report_progress` with the
fraction done; the scheduler turns that into a :class:`~curveflow.graph.scheduler.
ProgressEvent` for the run's progress callback (the CLI's bar). Outside a run, or when
the task runs in another process (the ``processes`` and ``dask`` executors), there is
nobody to tell and the call does nothing, so node code never has to check.

Plain functions stay engine-free: they take a ``progress: Callable[[float], None] |
None`` argument, and the node wrapper passes :func:`report_progress`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar

__all__ = ["Reporter", "report_progress", "reporting"]

#: receives (fraction in [0, 1], message)
Reporter = Callable[[float, str], None]

_CURRENT: ContextVar[Reporter | None] = ContextVar("curveflow_progress", default=None)
_MIN_INTERVAL = 0.05  # seconds between forwarded reports (the end is always forwarded)


def report_progress(fraction: float, message: str = "") -> None:
    """Tell the run how far the current task is: ``fraction`` in [0, 1] (clipped)."""
    reporter = _CURRENT.get()
    if reporter is not None:
        reporter(min(max(float(fraction), 0.0), 1.0), message)


@contextmanager
def reporting(reporter: Reporter | None) -> Iterator[None]:
    """Route :func:`report_progress` calls made in this context to ``reporter``,
    throttled to one every 50 ms (plus the final 1.0)."""
    if reporter is None:
        yield
        return
    last = [0.0]

    def throttled(fraction: float, message: str) -> None:
        now = time.perf_counter()
        if fraction >= 1.0 or now - last[0] >= _MIN_INTERVAL:
            last[0] = now
            reporter(fraction, message)

    token = _CURRENT.set(throttled)
    try:
        yield
    finally:
        _CURRENT.reset(token)
