"""The station's event stream: verdicts and run state, pushed to pages and programs.

:class:`EventHub` is published to from any thread (the run loop's worker) and
read by any number of subscribers on the server's event loop, as server-sent
events (``text/event-stream``)::

    id: 17
    event: verdict
    data: {"id": 42, "part_id": "P-0042", "verdict": "FAIL", ..., "published": 1769847302.12}

Each event carries ``published`` (Unix time when it was published), so a page
can measure how long it took to show it. The last :data:`HISTORY` events are
kept: a subscriber that reconnects with ``Last-Event-ID`` gets the ones it
missed. A subscriber that cannot keep up loses its oldest queued events, never
the server's memory.
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from collections import deque
from collections.abc import AsyncGenerator
from dataclasses import dataclass
from typing import Any

__all__ = ["HISTORY", "Event", "EventHub"]

#: Events kept for subscribers that reconnect.
HISTORY = 200

_QUEUE = 256


@dataclass(frozen=True)
class Event:
    """One event: its number, kind and JSON data."""

    id: int
    kind: str
    data: dict[str, Any]

    def sse(self) -> bytes:
        """The event as a server-sent-events record."""
        text = json.dumps(self.data, separators=(",", ":"), allow_nan=False)
        return f"id: {self.id}\nevent: {self.kind}\ndata: {text}\n\n".encode()


class EventHub:
    """Publish from threads, subscribe on the event loop (see the module documentation)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._next = 1
        self._history: deque[Event] = deque(maxlen=HISTORY)
        self._subscribers: set[tuple[asyncio.AbstractEventLoop, asyncio.Queue[Event]]] = set()

    def publish(self, kind: str, data: dict[str, Any], /) -> Event:
        """Send an event to every subscriber (thread-safe); returns it."""
        with self._lock:
            event = Event(self._next, str(kind), {**data, "published": time.time()})
            self._next += 1
            self._history.append(event)
            subscribers = list(self._subscribers)
        for loop, queue in subscribers:
            try:
                loop.call_soon_threadsafe(self._offer, queue, event)
            except RuntimeError:  # that loop is closed
                pass
        return event

    @staticmethod
    def _offer(queue: asyncio.Queue[Event], event: Event) -> None:
        if queue.full():
            queue.get_nowait()  # drop the oldest for a slow reader
        queue.put_nowait(event)

    def recent(self, after: int = 0) -> list[Event]:
        """Kept events with an id above `after`."""
        with self._lock:
            return [e for e in self._history if e.id > after]

    async def subscribe(self, *, after: int | None = None) -> AsyncGenerator[Event, None]:
        """Events as they come (first the kept ones after `after`, if given)."""
        queue: asyncio.Queue[Event] = asyncio.Queue(_QUEUE)
        key = (asyncio.get_running_loop(), queue)
        with self._lock:
            self._subscribers.add(key)
            backlog = [e for e in self._history if after is not None and e.id > after]
        try:
            for event in backlog:
                yield event
            last = backlog[-1].id if backlog else 0
            while True:
                event = await queue.get()
                if event.id > last:
                    yield event
        finally:
            with self._lock:
                self._subscribers.discard(key)

    @property
    def subscribers(self) -> int:
        """How many readers are connected."""
        with self._lock:
            return len(self._subscribers)
