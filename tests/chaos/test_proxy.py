"""The toxic proxy on loopback, against an echo server: bytes pass both ways unchanged, and each toxic does what
it says — latency delays without losing throughput, bandwidth slows, a stall holds every byte and loses none,
down refuses and up gives back, reset_peer aborts with an RST."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import pytest

from forestboard.app.chaos.proxy import ToxicProxy

pytestmark = pytest.mark.timeout(30)


@pytest.fixture
def proxy() -> Iterator[ToxicProxy]:
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()

    def echo(conn: socket.socket) -> None:
        with conn:
            try:
                while data := conn.recv(65536):
                    conn.sendall(data)
            except ConnectionResetError:
                pass  # the proxy's reset_peer

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            threading.Thread(target=echo, args=(conn,), daemon=True).start()

    threading.Thread(target=serve, daemon=True).start()
    p = ToxicProxy(server.getsockname())
    yield p
    p.close()
    server.close()


def _connect(p: ToxicProxy) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", p.port), timeout=10)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def _recv(s: socket.socket, n: int) -> bytes:
    out = b""
    while len(out) < n:
        data = s.recv(n - len(out))
        if not data:
            break
        out += data
    return out


def test_bytes_pass_both_ways_unchanged(proxy: ToxicProxy) -> None:
    payload = bytes(range(256)) * 2000
    with _connect(proxy) as s:
        threading.Thread(target=s.sendall, args=(payload,), daemon=True).start()
        assert _recv(s, len(payload)) == payload


def test_latency_delays_each_direction(proxy: ToxicProxy) -> None:
    proxy.set(latency_s=0.2)
    with _connect(proxy) as s:
        t0 = time.monotonic()
        s.sendall(b"ping")
        assert _recv(s, 4) == b"ping"
        assert time.monotonic() - t0 >= 0.4


def test_bandwidth_slows_the_link(proxy: ToxicProxy) -> None:
    proxy.set(bandwidth=200_000)
    payload = b"x" * 100_000
    with _connect(proxy) as s:
        t0 = time.monotonic()
        threading.Thread(target=s.sendall, args=(payload,), daemon=True).start()
        assert _recv(s, len(payload)) == payload
        assert time.monotonic() - t0 >= 0.5  # 100 kB at 200 kB/s
    proxy.set(unlimited=True)
    assert proxy.toxics.bandwidth is None


def test_a_stall_holds_every_byte_and_loses_none(proxy: ToxicProxy) -> None:
    with _connect(proxy) as s:
        s.sendall(b"before")
        assert _recv(s, 6) == b"before"
        proxy.set(stalled=True)
        s.sendall(b"during")
        s.settimeout(0.5)
        with pytest.raises(TimeoutError):
            s.recv(16)
        s.settimeout(10)
        proxy.set(stalled=False)
        assert _recv(s, 6) == b"during"


def test_down_cuts_and_refuses_and_up_gives_back(proxy: ToxicProxy) -> None:
    with _connect(proxy) as s:
        s.sendall(b"a")
        assert _recv(s, 1) == b"a"
        proxy.down()
        assert _recv(s, 1) == b""
    with _connect(proxy) as s:
        assert _recv(s, 1) == b""
    proxy.up()
    with _connect(proxy) as s:
        s.sendall(b"b")
        assert _recv(s, 1) == b"b"


def test_reset_peer_aborts_open_connections_with_an_rst(proxy: ToxicProxy) -> None:
    with _connect(proxy) as s:
        s.sendall(b"a")
        assert _recv(s, 1) == b"a"
        proxy.reset_peer()
        with pytest.raises(ConnectionResetError):
            for _ in range(50):
                s.sendall(b"more")
                if not s.recv(16):
                    break
                time.sleep(0.01)
    with _connect(proxy) as s:
        s.sendall(b"b")
        assert _recv(s, 1) == b"b"
