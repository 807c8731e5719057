"""Server-sent events: a hub that fans events out to every open ``/api/events`` stream.

Events are published from any thread (the run threads publish most of them); each
subscriber owns an asyncio queue on its own event loop and receives the events through
``call_soon_threadsafe``. A subscriber that falls more than ``backlog`` events behind is
sent one ``resync`` event instead of the ones it missed, and should fetch
``/api/state`` again.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from typing import Any

__all__ = ["EventHub", "format_sse"]

KEEPALIVE_SECONDS = 15.0


def format_sse(event: str, data: dict[str, Any]) -> str:
    """One event in the ``text/event-stream`` format."""
    return f"event: {event}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n"


@dataclass(eq=False)
class _Subscriber:
    loop: asyncio.AbstractEventLoop
    queue: asyncio.Queue[tuple[str, dict[str, Any]]]
    backlog: int
    lagging: bool = False

    def offer(self, item: tuple[str, dict[str, Any]]) -> None:
        if self.lagging:
            return
        if self.queue.qsize() >= self.backlog:
            self.lagging = True
            item = ("resync", {"revision": item[1].get("revision")})
        self.queue.put_nowait(item)


@dataclass
class EventHub:
    """Publish ``(event name, JSON data)`` pairs to every subscriber."""

    backlog: int = 1000
    _subs: set[_Subscriber] = field(default_factory=set)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def publish(self, event: str, data: dict[str, Any]) -> None:
        with self._lock:
            subs = list(self._subs)
        for sub in subs:
            with contextlib.suppress(RuntimeError):  # its loop has closed
                sub.loop.call_soon_threadsafe(sub.offer, (event, data))

    @property
    def subscribers(self) -> int:
        with self._lock:
            return len(self._subs)

    async def stream(self, first: list[tuple[str, dict[str, Any]]],
                     max_events: int | None = None,
                     until: str | None = None) -> AsyncIterator[str]:
        """The SSE text of ``first`` and then of every published event. Ends after
        ``max_events`` events, or after the first event named ``until``."""
        sub = _Subscriber(asyncio.get_running_loop(), asyncio.Queue(), self.backlog)
        with self._lock:
            self._subs.add(sub)
        sent = 0
        try:
            pending = list(first)
            while max_events is None or sent < max_events:
                if pending:
                    event, data = pending.pop(0)
                else:
                    try:
                        event, data = await asyncio.wait_for(sub.queue.get(), KEEPALIVE_SECONDS)
                    except TimeoutError:
                        yield ": keep-alive\n\n"
                        continue
                    if event == "resync":
                        sub.lagging = False
                yield format_sse(event, data)
                sent += 1
                if until is not None and event == until:
                    break
        finally:
            with self._lock:
                self._subs.discard(sub)
