"""A running mission, live in the Foxglove app (`run --foxglove [PORT]`): the same messages `forestboard view`
plays from a file (forestboard/view/foxglove.py builds them; this module never imports foxglove), sent while the
mission is written.

`feed()` runs on the governor's thread at the end of each epoch: it reads the envelopes appended since the last
call from the ledger being written and hands them over. A streaming thread folds what it was handed into a
`MissionView` again (throttled: it waits at least twice as long as the last rebuild took, so a large mission
costs the governor a bounded share of the machine) and sends each message it has not sent yet, up to the tick
the view has reached: a scene message carries the whole of its topic's state at its tick, so an earlier tick's
message never changes when later events arrive. The messages at the last tick follow on the next rebuild, and
everything when the mission ends. The stream also waits for the robots: a pose between two reports is only
known once the second report is in (forestboard/view/fleet.py never places a robot past its last report), so
the stream runs up to the robots' latest report, under one epoch behind the mission, and every robot moves
smoothly in it too. A client that subscribes late gets the latest message of each topic it
subscribes to at once."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from forestboard.view.fleet import poses_known_until
from replay.views import MissionView, build_view

MIN_INTERVAL_S = 0.25  # at most four rebuilds a second


class LiveStream:
    """Streams the ledger being written by `store` to ws://host:port (port 0: a free one; see `.port`)."""

    def __init__(self, store: Any, port: int, *, host: str = "127.0.0.1") -> None:
        from forestboard.view import foxglove as foxglove_out

        self.store, self.seen = store, 0
        self.envelopes: list[Any] = []
        self.lock = threading.Condition()
        self.closing = False
        self.sent_ns = -1  # every message at or before this log time has been sent
        self.latest: dict[str, tuple[int, Any]] = {}  # topic -> its last sent (log time, message)
        self.backfill: set[str] = set()
        self.sent = 0
        self.error: str | None = None
        self.feed()
        declared = build_view(self.envelopes)  # the declaration's view names the map and the robots
        self.server, self.log = foxglove_out.live_server(declared, port, host=host, listener=_Subscriptions(self))
        self.port: int = self.server.port
        self._build: Callable[[MissionView], list[tuple[int, str, Any]]] = foxglove_out.build_stream
        self.thread = threading.Thread(target=self._loop, name="foxglove-live", daemon=True)
        self.thread.start()

    def feed(self) -> None:
        """Take the envelopes appended since the last call (on the thread that writes the ledger)."""
        head = self.store.head().count
        if head <= self.seen:
            return
        fresh = list(self.store.read(self.seen, head))
        with self.lock:
            self.envelopes += fresh
            self.seen = head
            self.lock.notify()

    def close(self) -> None:
        """Send the rest of the mission, then stop the server."""
        self.feed()
        with self.lock:
            self.closing = True
            self.lock.notify()
        self.thread.join(timeout=120)
        self.server.stop()

    def _loop(self) -> None:
        done = 0
        while True:
            with self.lock:
                while len(self.envelopes) == done and not self.closing and not self.backfill:
                    self.lock.wait(timeout=1.0)
                envs, final, done = list(self.envelopes), self.closing, len(self.envelopes)
            t0 = time.monotonic()
            try:
                self._send(build_view(envs), final)
            except Exception as err:  # a view that cannot be built ends the stream, never the mission
                self.error = f"{type(err).__name__}: {err}"
                return
            if final:
                return
            time.sleep(max(MIN_INTERVAL_S, 2 * (time.monotonic() - t0)))

    def _send(self, view: MissionView, final: bool) -> None:
        stream = self._build(view)
        upto = (max((t for t, _, _ in stream), default=-1) if final
                else min(_ns(view, view.end_tick) - 1, poses_known_until(view)))
        for t, topic, msg in stream:
            if self.sent_ns < t <= upto:
                self.log(t, topic, msg)
                self.latest[topic] = (t, msg)
                self.sent += 1
        self.sent_ns = max(self.sent_ns, upto)
        with self.lock:
            again, self.backfill = self.backfill, set()
        for topic in sorted(again & set(self.latest) - {"/log"}):
            t, msg = self.latest[topic]
            self.log(t, topic, msg)
        if upto >= 0:
            self.server.broadcast_time(upto)


def _ns(view: MissionView, tick: int) -> int:
    return int(round(tick * view.tick_s * 1e9))


class _Subscriptions:
    """The server's listener: a new subscriber is sent the latest state of the topic it subscribed to."""

    def __init__(self, live: LiveStream) -> None:
        self.live = live

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self.live.lock:
            self.live.backfill.add(channel.topic)
            self.live.lock.notify()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        return None  # nothing to undo: the stream sends every channel to whoever subscribed
