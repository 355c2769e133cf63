"""The Zenoh bus: the same `Bus` semantics as `MemoryBus`, over Zenoh sessions. The only module that imports zenoh
(docs/design.md rule 10), so every Zenoh decision is made — and explained — here.

Why each choice (each avoids a Zenoh trap that was reproduced):

- One function, `zenoh_config`, builds every config. Multicast scouting is OFF (on loopback it finds unrelated
  sessions and stalls tests) and endpoints are explicit `tcp/127.0.0.1:PORT`. Gossip scouting is OFF too: a peer
  only talks to the endpoints it was told about, so peers cannot discover each other and bypass the governor's
  (or router's) rules by connecting directly.
- Zenoh silently ignores unknown keys in some sections, so `zenoh_config` reads every value back with
  `get_json` after inserting it and raises if it does not come back as written; the tests read them back again.
- `connect/retry` is `peers.bus.acl.CONNECT_RETRY` (at most 0.5 s between attempts) in every config: Zenoh's
  default backoff (1, 2, 4 s) kept a link cut for a second down past the governor's grace.
- `transport/link/tx/lease` is exposed as `lease_ms`: the default 10 s lease means a frozen (not killed) peer's
  token lingers ≈9.5 s; robots use ≈1000 ms. A SIGKILLed peer's token vanishes at once either way (socket close).
- `publish` uses one declared publisher per key, cached, with `CongestionControl.BLOCK` and `Reliability.RELIABLE`.
  The default is DROP, which silently lost 20–80% of samples to a slow subscriber here; ledger publications must
  never be dropped. BLOCK pushes back on the publisher instead — which is why callbacks must only enqueue (a
  callback blocked for longer than the transport's `wait_before_close` gets the link closed).
- Subscriber, queryable and liveliness callbacks run on Zenoh's threads: they convert to plain `str`/`bytes` and
  hand over to our callback, which in the project only enqueues. No Zenoh object escapes this module.
- `query` targets ALL matching queryables with consolidation NONE (the defaults, BEST_MATCHING + AUTO, would pick
  one queryable and merge replies per key); error replies are left out; no queryable or a timeout gives [].
- `watch_alive` declares a liveliness subscriber with `history=True`, so tokens alive when the watch starts are
  reported, then PUT → alive, DELETE → gone — the same contract as `MemoryBus.watch_alive`.
- `watch_connected` listens to transport events (`history=True`): a session with connect endpoints (not a router)
  is connected while at least one transport is open, so a router paused past its lease, or restarted, is seen as
  this session's own cut (every token behind it vanishes at the same moment) and its return as the reconnection
  Zenoh makes by itself. A session that only listens is the hub: connected from the start, never cut.
- Identity comes from the key a message arrived on (docs/design.md, Key space). `Sample.source_info` can be forged and is
  never read here; nor are zids, which can be spoofed.
- `close` undeclares in reverse order, then closes the session; it is idempotent and swallows errors from
  entities already gone, so shutting down a half-broken bus never raises or hangs on our side.
- Opening a session that cannot connect (client mode, nothing listening yet) or cannot listen (port taken) raises
  `BusUnavailable` with one line naming the endpoints; `wait=` retries the open with backoff for that many seconds,
  so a peer or a test may start before the governor or router it joins is listening.
- Client mode through a Python router (`run_router`) is the multi-host layout; loopback peer-to-peer (governor
  listens, peers connect) needs no server to install.
- With keys (`forestboard keys DIR`), a participant's config is the file `<id>.json5` of its bundle `DIR/<id>/`
  (`keyed_config`): mutual TLS with the site CA and, on the router and the governor, the access-control rules of
  `peers.bus.acl`. The config names its certificate, key and CA relative to its own folder, and the loader makes
  them absolute after `Config.from_file` (Zenoh would read them relative to the working directory), so a bundle
  works wherever it is copied. Each of those files is read first: Zenoh names no file when one is missing (a
  client says only "Unable to connect", a router "Invalid TLS private key file"), so a missing or unreadable one
  is a `ConfigError` naming it, before any connection is tried. Only endpoints, mode and lease may be
  overridden, each read back like above; a file Zenoh refuses is a `ConfigError` in one line.
  Access control is enforced by the session that holds the rules against the sessions connected to
  it: a router's against its clients, and a governor's own (peer mode, listening) against the robots connected
  to it in client mode — measured, tests/bus/test_bus_tls_acl.py. A robot's own session still delivers its own
  forgeries to itself; nobody else receives them.
"""

from __future__ import annotations

import json
import re
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import zenoh

from peers.bus.acl import CONNECT_RETRY
from peers.errors import BusUnavailable, ConfigError

Mode = Literal["peer", "client", "router"]


def _open_error(config: zenoh.Config, err: Exception) -> BusUnavailable:
    ends = {k: json.loads(config.get_json(f"{k}/endpoints")) for k in ("connect", "listen")}
    where = "; ".join(f"{k} {', '.join(v)}" for k, v in ends.items() if v) or "no endpoints"
    reason = re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(err)).strip()  # drop the Rust source location
    return BusUnavailable(f"cannot open a Zenoh session ({where}): {reason}")


def _zenoh_reason(err: Exception) -> str:
    """A Zenoh error in one plain line: the message inside a Rust-formatted error, no source locations."""
    text = str(err)
    inner = re.search(r'msg: "((?:[^"\\]|\\.)*)"', text)
    return re.sub(r"\s+at \S+\.rs:\d+\.?", "", inner.group(1) if inner else text).strip()


def _set(config: zenoh.Config, key: str, value: Any) -> None:
    """Insert `value` at `key` and prove Zenoh kept it: unknown keys can be silently ignored."""
    try:
        config.insert_json5(key, json.dumps(value))
    except zenoh.ZError as err:
        raise ConfigError(f"zenoh config {key}: {_zenoh_reason(err)}") from None
    back = json.loads(config.get_json(key))
    if back != value:
        raise ConfigError(f"zenoh config {key!r}: wrote {value!r}, read back {back!r}")


def zenoh_config(
    *,
    mode: Mode = "peer",
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    lease_ms: int | None = None,
) -> zenoh.Config:
    """The one place a Zenoh config is built: explicit endpoints, no multicast, no gossip, values read back."""
    if mode not in ("peer", "client", "router"):
        raise ConfigError(f"unknown zenoh mode {mode!r}")
    config = zenoh.Config()
    _set(config, "mode", mode)
    _set(config, "scouting/multicast/enabled", False)
    _set(config, "scouting/gossip/enabled", False)
    _set(config, "listen/endpoints", list(listen or []))
    _set(config, "connect/endpoints", list(connect or []))
    _set(config, "connect/retry", dict(CONNECT_RETRY))
    if lease_ms is not None:
        _set(config, "transport/link/tx/lease", int(lease_ms))
    return config


def keyed_config(
    path: str | Path,
    *,
    mode: Mode | None = None,
    connect: list[str] | None = None,
    listen: list[str] | None = None,
    lease_ms: int | None = None,
) -> zenoh.Config:
    """The config file `path` (written by `forestboard keys`), with optional overrides read back."""
    try:
        config = zenoh.Config.from_file(str(path))
    except zenoh.ZError as err:
        reason = re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(err)).strip()
        raise ConfigError(f"{path}: not a usable Zenoh config: {reason}") from None
    _resolve_files(config, Path(path))
    if mode is not None:
        _set(config, "mode", mode)
    if connect is not None:
        _set(config, "connect/endpoints", list(connect))
    if listen is not None:
        _set(config, "listen/endpoints", list(listen))
    if lease_ms is not None:
        _set(config, "transport/link/tx/lease", int(lease_ms))
    return config


_TLS_FILES = ("root_ca_certificate", "listen_certificate", "listen_private_key", "connect_certificate",
              "connect_private_key")


def _resolve_files(config: zenoh.Config, path: Path) -> None:
    """Make the TLS files `path` names absolute, relative to its folder; ConfigError naming the first one that
    cannot be read."""
    for name in _TLS_FILES:
        key = f"transport/link/tls/{name}"
        given = json.loads(config.get_json(key))
        if given is None:
            continue
        file = (path.parent / str(given)).resolve()
        try:
            file.read_bytes()
        except OSError as err:
            what = "CA certificate" if name.startswith("root") else name.split("_", 1)[1].replace("_", " ")
            raise ConfigError(f"{file}: cannot read the {what} named in {path.name} ({err.strerror})") from None
        _set(config, key, str(file))


def keyed_bus(
    keydir: str | Path,
    pid: str,
    *,
    connect: list[str] | None = None,
    listen: list[str] | None = None,
    mode: Mode | None = None,
    lease_ms: int | None = None,
    wait: float = 0.0,
) -> ZenohBus:
    """A bus for participant `pid` from the key directory `keydir` (e.g. a proposal source's client), optionally
    connecting to (or listening on) another endpoint than the config's. TrustError when `keydir` holds no
    identity for `pid`; ConfigError or BusUnavailable in one line otherwise."""
    from ledger.trust import KeyDir

    path = KeyDir(keydir).require(pid)
    config = keyed_config(path, mode=mode, connect=connect, listen=listen, lease_ms=lease_ms)
    return ZenohBus(config, wait=wait)


class _Handle:
    """What subscribe/serve/declare_alive/watch_alive return: `close()` undeclares once."""

    def __init__(self, entity: Any, owner: ZenohBus) -> None:
        self._entity = entity
        self._owner = owner
        self._lock = threading.Lock()
        self.closed = False

    def close(self) -> None:
        with self._lock:
            if self.closed:
                return
            self.closed = True
        self._owner._forget(self)
        try:
            self._entity.undeclare()
        except Exception:  # session already closed: undeclaring is then a no-op
            pass


class _Nothing:
    """The entity behind a hub's connection watch: nothing to undeclare."""

    def undeclare(self) -> None:
        return None


class ZenohBus:
    """One participant: one Zenoh session. Implements `peers.bus.Bus`."""

    def __init__(self, config: zenoh.Config, *, wait: float = 0.0) -> None:
        """Open the session; on failure retry with backoff for up to `wait` seconds, then raise `BusUnavailable`."""
        deadline = time.monotonic() + max(0.0, wait)
        delay = 0.05
        self._hub = (json.loads(config.get_json("mode")) == "router"
                     or not json.loads(config.get_json("connect/endpoints")))
        while True:
            try:
                self._session: zenoh.Session = zenoh.open(config)
                break
            except zenoh.ZError as err:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise _open_error(config, err) from None
                time.sleep(min(delay, left))
                delay = min(delay * 2, 1.0)
        self._lock = threading.Lock()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._handles: list[_Handle] = []
        self._closed = False

    # -- pub/sub ---------------------------------------------------------------------------------------------

    def publish(self, key: str, payload: bytes) -> None:
        with self._lock:
            if self._closed:
                raise RuntimeError("bus is closed")
            pub = self._publishers.get(key)
            if pub is None:
                pub = self._session.declare_publisher(
                    key,
                    congestion_control=zenoh.CongestionControl.BLOCK,
                    reliability=zenoh.Reliability.RELIABLE,
                )
                self._publishers[key] = pub
        pub.put(payload)

    def subscribe(self, key_expr: str, callback: Callable[[str, bytes], None]) -> _Handle:
        def on_sample(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), bytes(sample.payload))

        return self._keep(self._session.declare_subscriber(key_expr, on_sample))

    # -- query/reply -----------------------------------------------------------------------------------------

    def serve(self, key: str, handler: Callable[[bytes], bytes]) -> _Handle:
        def on_query(query: zenoh.Query) -> None:
            request = bytes(query.payload) if query.payload is not None else b""
            # reply on a concrete key intersecting the query: ours if concrete, else the query's own
            reply_key = key if "*" not in key else str(query.key_expr)
            query.reply(reply_key, handler(request))

        return self._keep(self._session.declare_queryable(key, on_query))

    def query(self, key: str, payload: bytes, timeout: float) -> list[bytes]:
        replies = self._session.get(
            key,
            payload=payload,
            timeout=timeout,
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
        )
        out: list[bytes] = []
        for reply in replies:
            if reply.ok is not None:
                out.append(bytes(reply.ok.payload))
        return out

    # -- liveliness ------------------------------------------------------------------------------------------

    def declare_alive(self, key: str) -> _Handle:
        return self._keep(self._session.liveliness().declare_token(key))

    def watch_alive(self, key_expr: str, callback: Callable[[str, bool], None]) -> _Handle:
        def on_change(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        return self._keep(self._session.liveliness().declare_subscriber(key_expr, on_change, history=True))

    def watch_connected(self, callback: Callable[[bool], None]) -> _Handle:
        if self._hub:
            callback(True)
            return self._keep(_Nothing())
        lock = threading.Lock()
        open_: set[str] = set()
        said: list[bool] = []

        def tell() -> None:  # with `lock` held
            now = bool(open_)
            if not said or said[-1] != now:
                said.append(now)
                callback(now)

        def on_event(event: zenoh.TransportEvent) -> None:
            with lock:
                zid = str(event.transport.zid)
                if event.kind == zenoh.SampleKind.PUT:
                    open_.add(zid)
                else:
                    open_.discard(zid)
                tell()

        handle = self._keep(self._session.info.declare_transport_events_listener(on_event, history=True))
        if not self._session.info.transports():  # else the history (on Zenoh's thread) says so
            with lock:
                if not said:
                    tell()
        return handle

    # -- lifetime --------------------------------------------------------------------------------------------

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            handles, self._handles = self._handles, []
            publishers, self._publishers = list(self._publishers.values()), {}
        for h in reversed(handles):
            h.close()
        for p in publishers:
            try:
                p.undeclare()
            except Exception:
                pass
        try:
            self._session.close()
        except Exception:
            pass

    def __enter__(self) -> ZenohBus:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def _keep(self, entity: Any) -> _Handle:
        h = _Handle(entity, self)
        with self._lock:
            if self._closed:
                closed = True
            else:
                closed = False
                self._handles.append(h)
        if closed:
            h.close()
            raise RuntimeError("bus is closed")
        return h

    def _forget(self, h: _Handle) -> None:
        with self._lock:
            if h in self._handles:
                self._handles.remove(h)


def run_router(listen: list[str], *, lease_ms: int | None = None) -> ZenohBus:
    """A Zenoh router as a Python session (no server to install); clients `connect` to `listen`."""
    return ZenohBus(zenoh_config(mode="router", listen=listen, lease_ms=lease_ms))
