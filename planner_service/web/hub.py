"""The live map's side of the cycle: a ``Service`` observer and the connected pages' queues.

Cost to the daemon, by design:
- no page connected: each cycle keeps a reference to its snapshot and three margins (for the
  trails and the chart a page opened later will show) and compares a few tuples (for events);
  nothing is built or serialised;
- pages connected: the cycle's message is built and serialised once, on the next turn of the event
  loop (the observer itself returns at once), and the same bytes are queued for every page;
- a slow page never holds the loop or memory: each page has a queue of ``CLIENT_QUEUE`` messages,
  and since every message is the whole state the oldest is dropped when it is full (the page
  skips to the latest state). Its writes are awaited by its own handler only (``server``).
"""

from __future__ import annotations

import asyncio
import json
import time
from collections import deque
from dataclasses import dataclass, field

from planner_service.service import CycleRecord, Service
from planner_service.web.view import TRAIL_POINTS, Event, HistoryEntry, Margins, cycle_view

CLIENT_QUEUE = 2
"""Messages queued per page: one being written, the latest waiting; older ones are dropped."""
MAX_EVENTS = 200


@dataclass(eq=False)  # hashed by identity: kept in a set
class Client:
    """One connected page: what is waiting to be written to it (``None``: close)."""

    queue: asyncio.Queue[bytes | None] = field(
        default_factory=lambda: asyncio.Queue(maxsize=CLIENT_QUEUE)
    )
    dropped: int = 0  # messages replaced by a newer one before it read them

    def offer(self, message: bytes | None) -> None:
        """Queue ``message`` without waiting: the oldest waiting one goes if the queue is full."""
        if self.queue.full():
            self.queue.get_nowait()
            self.dropped += 1
        self.queue.put_nowait(message)


class LiveHub:
    """Keeps what the map needs of past cycles and hands each cycle's state to every page."""

    def __init__(self, service: Service) -> None:
        self.service = service
        self.clients: set[Client] = set()
        self.history: deque[HistoryEntry] = deque(maxlen=TRAIL_POINTS)
        self.events: deque[Event] = deque(maxlen=MAX_EVENTS)
        self.latest: CycleRecord | None = None
        self.built = 0  # messages serialised (once per cycle while a page is connected)
        self.build_ms_total = 0.0  # the event loop's time spent building them
        self.build_ms_max = 0.0
        self._message: bytes | None = None  # the latest cycle's, once built
        self._publish_scheduled = False
        self._sets: dict[str, tuple[str, ...]] = {}

    # --- the observer (on the event loop, once per cycle: must return at once) --------------

    def observe(self, record: CycleRecord) -> None:
        m = record.metrics
        self.latest = record
        self._message = None
        margins = Margins.of(record.plan.breakdown, self.service.config)
        self.history.append(HistoryEntry(m.cycle, m.t_s, record.snapshot, margins))
        self._note_events(record)
        if self.clients and not self._publish_scheduled:
            self._publish_scheduled = True
            asyncio.get_running_loop().call_soon(self._publish)

    def _note_events(self, record: CycleRecord) -> None:
        """An event when an aircraft enters one of the cycle's sets (or leaves a passing one)."""
        m = record.metrics
        sets = {
            "strike": m.done,
            "enemy-lost": m.lost,
            "enemy-coasting": m.coasting,
            "uav-silent": m.silent,
            "operator": m.operator,
        }
        for kind, now in sets.items():
            before = self._sets.get(kind, ())
            if now == before:  # the usual case: nothing changed
                continue
            for ident in sorted(set(now) - set(before)):
                t = self.service.strikes_seen.get(ident, m.t_s) if kind == "strike" else m.t_s
                self.events.append(Event(t, kind, ident))
            if kind not in ("strike", "enemy-lost"):  # those two are for good
                for ident in sorted(set(before) - set(now)):
                    self.events.append(Event(m.t_s, f"{kind}-ended", ident))
            self._sets[kind] = now

    # --- pages ------------------------------------------------------------------------------

    def connect(self) -> Client:
        """A new page: it gets the current state at once, then every cycle's."""
        client = Client()
        self.clients.add(client)
        message = self.current_message()
        if message is not None:
            client.offer(message)
        return client

    def disconnect(self, client: Client) -> None:
        self.clients.discard(client)

    def close(self) -> None:
        """Ask every page's handler to finish (the server is stopping)."""
        for client in self.clients:
            client.offer(None)

    def current_message(self) -> bytes | None:
        """The latest cycle's SSE message (built now if no page was connected when it ran)."""
        if self._message is None and self.latest is not None:
            self._message = self._build(self.latest)
        return self._message

    def current_json(self) -> bytes | None:
        """The latest state as a JSON document (``GET /state``): the message's data line."""
        message = self.current_message()
        return None if message is None else message.split(b"\ndata: ", 1)[1].rstrip(b"\n")

    def _publish(self) -> None:
        self._publish_scheduled = False
        if not self.clients:
            return
        message = self.current_message()
        if message is None:
            return
        for client in self.clients:
            client.offer(message)

    def _build(self, record: CycleRecord) -> bytes:
        started = time.perf_counter()
        ups = self.service.uploaders
        held = {uid: up.held for uid, up in ups.items()}
        busy = {uid for uid, up in ups.items() if up.busy}
        view = cycle_view(record, self.service.config, held, busy, self.history, self.events)
        data = json.dumps(view, separators=(",", ":"), allow_nan=False)
        message = f"id: {record.metrics.cycle}\nevent: cycle\ndata: {data}\n\n".encode()
        took_ms = (time.perf_counter() - started) * 1000.0
        self.built += 1
        self.build_ms_total += took_ms
        self.build_ms_max = max(self.build_ms_max, took_ms)
        return message
