"""A userspace TCP proxy with toxics, after Toxiproxy's: every participant of a chaos mission connects to the bus
only through its own proxy, so its link can be slowed, stalled, cut and reset while its process runs untouched.

Why userspace: `tc netem` is not available here (no kernel module) and network namespaces need root; a proxy on
loopback works everywhere and touches nothing outside the test. Why these toxics, and what each does to a TCP
stream (Zenoh frames its messages inside the stream, so a toxic never drops or reorders bytes of a connection
that stays open — that would corrupt the stream, not model a network):

- latency: every chunk is delivered `latency_s` after it was read, in order; throughput is kept (a reader task
  stamps chunks, a writer task waits until each is due), like a long link.
- bandwidth: a chunk is delivered `len(chunk) / bandwidth` later than it would be: a slow link (bytes per second).
- stall (Toxiproxy's timeout toxic with no timeout): nothing is read or written while stalled; TCP's own buffers
  fill and push back, as on a link whose packets go nowhere; when it ends the bytes flow on, none lost.
- down: every connection is closed and new ones are accepted and closed at once (a partition the peer sees as
  a refused link); up: connections are proxied again.
- reset_peer: every open connection is aborted with a TCP RST (SO_LINGER 0), new ones are proxied.

The proxy runs its own asyncio loop on a daemon thread (`ToxicProxy`), so the campaign drives it from plain code;
every control call takes effect on the loop thread and returns when it has."""

from __future__ import annotations

import asyncio
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

CHUNK = 65536


@dataclass
class Toxics:
    """What the proxy does to the bytes it forwards (both directions)."""

    latency_s: float = 0.0
    bandwidth: float | None = None  # bytes per second, None: unlimited
    stalled: bool = False
    down: bool = False


class _Link:
    """One proxied connection: two directions, each a reader task and a writer task joined by a queue."""

    def __init__(self, proxy: ToxicProxy, client: tuple[asyncio.StreamReader, asyncio.StreamWriter],
                 upstream: tuple[asyncio.StreamReader, asyncio.StreamWriter]) -> None:
        self.proxy = proxy
        self.writers = (client[1], upstream[1])
        self.tasks = [*self._pipe(client[0], upstream[1]), *self._pipe(upstream[0], client[1])]

    def _pipe(self, src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> list[asyncio.Task[None]]:
        q: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue(maxsize=64)
        return [asyncio.ensure_future(self._read(src, q)), asyncio.ensure_future(self._write(q, dst))]

    async def _read(self, src: asyncio.StreamReader, q: asyncio.Queue[tuple[float, bytes]]) -> None:
        try:
            while True:
                await self.proxy.flowing.wait()
                data = await src.read(CHUNK)
                await q.put((time.monotonic() + self.proxy.toxics.latency_s, data))
                if not data:
                    return
        except (ConnectionError, OSError):
            await q.put((0.0, b""))

    async def _write(self, q: asyncio.Queue[tuple[float, bytes]], dst: asyncio.StreamWriter) -> None:
        try:
            while True:
                due, data = await q.get()
                if not data:
                    break
                if self.proxy.toxics.bandwidth:
                    due += len(data) / self.proxy.toxics.bandwidth
                await asyncio.sleep(max(0.0, due - time.monotonic()))
                await self.proxy.flowing.wait()
                dst.write(data)
                await dst.drain()
        except (ConnectionError, OSError):
            pass
        self.close(reset=False)

    def close(self, *, reset: bool) -> None:
        """End both directions; with `reset`, abort each socket with an RST."""
        for w in self.writers:
            sock = w.get_extra_info("socket")
            if reset and sock is not None:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            w.transport.abort()
        for t in self.tasks:
            t.cancel()
        self.proxy.links.discard(self)


class ToxicProxy:
    """A TCP proxy from a free loopback port to `upstream` (host, port), with toxics set while it runs."""

    def __init__(self, upstream: tuple[str, int], host: str = "127.0.0.1") -> None:
        self.upstream, self.host = upstream, host
        self.toxics = Toxics()
        self.links: set[_Link] = set()
        self.accepted = 0
        self.flowing = asyncio.Event()  # clear while stalled
        self.flowing.set()
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._server: asyncio.Server | None = None
        self.port = 0
        self._thread.start()
        self._ready.wait(10)
        if not self.port:
            raise OSError("the proxy could not listen")

    @property
    def endpoint(self) -> str:
        """The Zenoh endpoint a participant connects to instead of the upstream's (`tcp/` or `tls/` prefix
        added by the caller)."""
        return f"{self.host}:{self.port}"

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_until_complete(self._listen())
        self._ready.set()
        self._loop.run_forever()

    async def _listen(self) -> None:
        self._server = await asyncio.start_server(self._accept, self.host, 0)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.accepted += 1
        if self.toxics.down:
            writer.transport.abort()
            return
        try:
            upstream = await asyncio.open_connection(*self.upstream)
        except OSError:
            writer.transport.abort()
            return
        self.links.add(_Link(self, (reader, writer), upstream))

    def _call(self, fn: Callable[[], object]) -> None:
        """Run `fn()` on the loop thread and wait until it has run."""
        done = threading.Event()

        def run() -> None:
            try:
                fn()
            finally:
                done.set()

        self._loop.call_soon_threadsafe(run)
        done.wait(10)

    def set(self, *, latency_s: float | None = None, bandwidth: float | None = None, stalled: bool | None = None,
            unlimited: bool = False) -> None:
        """Change the toxics (`unlimited` lifts a bandwidth limit)."""
        def change() -> None:
            if latency_s is not None:
                self.toxics.latency_s = latency_s
            if bandwidth is not None or unlimited:
                self.toxics.bandwidth = None if unlimited else bandwidth
            if stalled is not None:
                self.toxics.stalled = stalled
                (self.flowing.clear if stalled else self.flowing.set)()
        self._call(change)

    def down(self) -> None:
        """Cut the link: close every connection, refuse new ones until `up`."""
        def cut() -> None:
            self.toxics.down = True
            for link in list(self.links):
                link.close(reset=False)
        self._call(cut)

    def up(self) -> None:
        """Give the link back."""
        self._call(lambda: setattr(self.toxics, "down", False))

    def reset_peer(self) -> None:
        """Abort every open connection with a TCP RST."""
        def reset() -> None:
            for link in list(self.links):
                link.close(reset=True)
        self._call(reset)

    def close(self) -> None:
        """Stop proxying, close every connection and the loop's thread."""
        asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop).result(10)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(10)
        self._loop.close()

    async def _shutdown(self) -> None:
        tasks = [t for link in self.links for t in link.tasks]
        for link in list(self.links):
            link.close(reset=False)
        if self._server is not None:
            self._server.close()
        await asyncio.gather(*tasks, return_exceptions=True)
