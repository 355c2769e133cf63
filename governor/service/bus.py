"""The bus protocol: what the governor service and the peer runner need from a transport, defined once here so
the governor can name it without importing peers; `peers.bus` re-exports it next to its implementations
(in-memory there, Zenoh in `peers.bus.zenoh`). Callbacks only enqueue: they run on the transport's thread and must
never block or touch mission state.

Semantics every implementation keeps: publications on one key from one participant arrive in order and are never
dropped (Zenoh: RELIABLE + BLOCK); a subscription's key expression may use `*` for exactly one chunk and `**` for
any number; a query returns the replies of every matching queryable, or an empty list on timeout; liveliness
callbacks report (key, alive) for tokens that exist when the watch starts and for every later change.

Connection callbacks report whether this participant reaches the bus at all: a session that connects to a router
is connected while its link to one is open; one that others connect to (a listening governor, the router) is the
bus's hub and always connected. When the link goes, every token behind it vanishes from this participant's view at
once, which is not the death of their owners: the connection state is how a watcher tells the two apart."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol


class Closeable(Protocol):
    def close(self) -> None: ...


class Bus(Protocol):
    """What the governor service and the peer runner need from a transport."""

    def publish(self, key: str, payload: bytes) -> None:
        """Send `payload` on `key` (reliable, ordered per publisher)."""
        ...

    def subscribe(self, key_expr: str, callback: Callable[[str, bytes], None]) -> Closeable:
        """Call `callback(key, payload)` for every publication matching `key_expr`."""
        ...

    def serve(self, key: str, handler: Callable[[bytes], bytes]) -> Closeable:
        """Answer queries on `key` with `handler(request) -> reply`."""
        ...

    def query(self, key: str, payload: bytes, timeout: float) -> list[bytes]:
        """Ask every queryable on `key`; their replies (empty on timeout)."""
        ...

    def declare_alive(self, key: str) -> Closeable:
        """Announce a liveliness token on `key` until closed (or the process dies)."""
        ...

    def watch_alive(self, key_expr: str, callback: Callable[[str, bool], None]) -> Closeable:
        """Report (key, alive) for matching tokens: those alive now, then every change."""
        ...

    def watch_connected(self, callback: Callable[[bool], None]) -> Closeable:
        """Report whether this participant reaches the bus: once now, then every change."""
        ...

    def close(self) -> None:
        """Leave the bus; tokens vanish, subscriptions end."""
        ...
