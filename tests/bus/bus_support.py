"""Helpers the bus tests share: a free loopback port, bounded condition waits, a thread-safe collector, and a
route check that proves a subscription has reached the publisher before a test relies on it."""

from __future__ import annotations

import socket
import threading
import time
import uuid
from collections.abc import Callable

from peers.bus import Bus


def free_endpoint() -> str:
    """`tcp/127.0.0.1:PORT` with a port the kernel just handed out (bind to port 0)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"tcp/127.0.0.1:{port}"


def wait_for(pred: Callable[[], bool], timeout: float = 5.0, every: float = 0.002) -> bool:
    """Poll `pred` until it holds or `timeout` passes; returns its last value (bounded, never a fixed sleep)."""
    deadline = time.monotonic() + timeout
    while True:
        if pred():
            return True
        if time.monotonic() >= deadline:
            return bool(pred())
        time.sleep(every)


class Collector:
    """A callback that only records (as the project's callbacks only enqueue)."""

    def __init__(self) -> None:
        self.items: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()

    def __call__(self, key: str, payload: bytes) -> None:
        with self._lock:
            self.items.append((key, payload))

    def snapshot(self) -> list[tuple[str, bytes]]:
        with self._lock:
            return list(self.items)

    def __len__(self) -> int:
        with self._lock:
            return len(self.items)


def sync_routes(publisher: Bus, subscriber: Bus, timeout: float = 5.0) -> None:
    """Block until subscriptions `subscriber` declared so far are routed at `publisher`.

    Declarations travel in order on the link, so once a probe subscription declared *after* them receives a
    publication, the earlier ones are in place too. On the memory bus this returns at once."""
    key = f"sync/{uuid.uuid4().hex}"
    seen = Collector()
    handle = subscriber.subscribe(key, seen)
    try:
        deadline = time.monotonic() + timeout
        while not len(seen):
            assert time.monotonic() < deadline, "subscription never reached the publisher"
            publisher.publish(key, b"probe")
            wait_for(lambda: len(seen) > 0, timeout=0.02)
    finally:
        handle.close()
