"""The in-memory bus: every participant of one `MemoryNetwork` sees the others' publications, queryables and
tokens, synchronously and in order. Same semantics as the Zenoh bus, for tests and fast in-process runs.

The subscribers a published key reaches are cached per key (in subscription order) and the cache is dropped
whenever a subscription is added or removed, so a publish matches key expressions only after such a change."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

from peers.bus import key_matches

_MAX_ROUTES = 4096


@dataclass
class _Handle:
    close_fn: Callable[[], None]
    closed: bool = False

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.close_fn()


@dataclass
class MemoryNetwork:
    """The shared medium of a set of MemoryBus participants."""

    subs: list[tuple[str, Callable[[str, bytes], None], object]] = field(default_factory=list)
    # every queryable declared, in declaration order: like Zenoh, a query is answered by each one that matches
    queryables: list[tuple[str, Callable[[bytes], bytes], object]] = field(default_factory=list)
    tokens: dict[str, object] = field(default_factory=dict)
    watchers: list[tuple[str, Callable[[str, bool], None]]] = field(default_factory=list)
    lock: threading.RLock = field(default_factory=threading.RLock)
    routes: dict[str, list[Callable[[str, bytes], None]]] = field(default_factory=dict)  # key -> matching callbacks

    def targets(self, key: str) -> list[Callable[[str, bytes], None]]:
        """The callbacks of the subscriptions matching `key`, in subscription order (hold `lock`)."""
        cbs = self.routes.get(key)
        if cbs is None:
            if len(self.routes) >= _MAX_ROUTES:
                self.routes.clear()
            cbs = [cb for expr, cb, _ in self.subs if key_matches(expr, key)]
            self.routes[key] = cbs
        return cbs

    def bus(self) -> MemoryBus:
        return MemoryBus(self)


class MemoryBus:
    """One participant on a MemoryNetwork."""

    def __init__(self, network: MemoryNetwork) -> None:
        self.net = network
        self._handles: list[_Handle] = []

    def publish(self, key: str, payload: bytes) -> None:
        with self.net.lock:
            targets = self.net.targets(key)
        for cb in targets:
            cb(key, payload)

    def subscribe(self, key_expr: str, callback: Callable[[str, bytes], None]) -> _Handle:
        entry = (key_expr, callback, object())
        with self.net.lock:
            self.net.subs.append(entry)
            self.net.routes.clear()
        return self._keep(lambda: self._remove(self.net.subs, entry))

    def serve(self, key: str, handler: Callable[[bytes], bytes]) -> _Handle:
        entry = (key, handler, object())
        with self.net.lock:
            self.net.queryables.append(entry)
        return self._keep(lambda: self._remove(self.net.queryables, entry))

    def query(self, key: str, payload: bytes, timeout: float) -> list[bytes]:
        with self.net.lock:
            handlers = [h for k, h, _ in self.net.queryables if key_matches(key, k)]
        return [h(payload) for h in handlers]

    def declare_alive(self, key: str) -> _Handle:
        token = object()
        with self.net.lock:
            self.net.tokens[key] = token
            watchers = [cb for expr, cb in self.net.watchers if key_matches(expr, key)]
        for cb in watchers:
            cb(key, True)

        def drop() -> None:
            with self.net.lock:
                if self.net.tokens.get(key) is not token:
                    return
                del self.net.tokens[key]
                ws = [cb for expr, cb in self.net.watchers if key_matches(expr, key)]
            for cb in ws:
                cb(key, False)

        return self._keep(drop)

    def watch_alive(self, key_expr: str, callback: Callable[[str, bool], None]) -> _Handle:
        entry = (key_expr, callback)
        with self.net.lock:
            self.net.watchers.append(entry)
            alive = sorted(k for k in self.net.tokens if key_matches(key_expr, k))
        for k in alive:
            callback(k, True)
        return self._keep(lambda: self._remove(self.net.watchers, entry))

    def watch_connected(self, callback: Callable[[bool], None]) -> _Handle:
        callback(True)  # an in-memory network is never cut
        return self._keep(lambda: None)

    def close(self) -> None:
        for h in reversed(self._handles):
            h.close()
        self._handles.clear()

    def _keep(self, fn: Callable[[], None]) -> _Handle:
        h = _Handle(fn)
        self._handles.append(h)
        return h

    def _remove(self, items: list, entry: object) -> None:  # type: ignore[type-arg]
        with self.net.lock:
            if entry in items:
                items.remove(entry)
                self.net.routes.clear()
