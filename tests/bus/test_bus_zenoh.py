"""What only the Zenoh bus has to prove: its config really holds the keys we set, a killed or frozen process's
token disappears, BLOCK congestion control loses nothing to a slow subscriber, and clients talk through a Python
router."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh  # allowed here: tests are not project source (docs/design.md rule 10 governs the packages)
from bus_support import Collector, free_endpoint, sync_routes, wait_for

from peers.bus.zenoh import BusUnavailable, ConfigError, ZenohBus, _set, run_router, zenoh_config

ROOT = Path(__file__).resolve().parents[2]
PYTHON = str(ROOT / ".venv" / "bin" / "python") if (ROOT / ".venv" / "bin" / "python").exists() else sys.executable
NET = [pytest.mark.network, pytest.mark.timeout(30)]


def _read(config: zenoh.Config, key: str) -> object:
    return json.loads(config.get_json(key))


@pytest.mark.parametrize("mode", ["peer", "client", "router"])
def test_config_keys_read_back(mode: str) -> None:
    listen = [] if mode == "client" else ["tcp/127.0.0.1:7447"]
    connect = ["tcp/127.0.0.1:7448"] if mode != "router" else []
    c = zenoh_config(mode=mode, listen=listen, connect=connect, lease_ms=1000)  # type: ignore[arg-type]
    assert _read(c, "mode") == mode
    assert _read(c, "scouting/multicast/enabled") is False
    assert _read(c, "scouting/gossip/enabled") is False
    assert _read(c, "listen/endpoints") == listen
    assert _read(c, "connect/endpoints") == connect
    assert _read(c, "transport/link/tx/lease") == 1000


def test_default_lease_is_left_alone_and_bad_mode_is_refused() -> None:
    assert _read(zenoh_config(), "transport/link/tx/lease") == 10000
    with pytest.raises(ConfigError):
        zenoh_config(mode="server")  # type: ignore[arg-type]


def test_a_silently_ignored_key_is_caught_by_read_back() -> None:
    # zenoh accepts {"bogus": 1} under connect/retry and drops it without a word
    c = zenoh_config()
    c.insert_json5("connect/retry", json.dumps({"bogus": 1}))
    assert "bogus" not in _read(c, "connect/retry")  # type: ignore[operator]
    with pytest.raises(ConfigError):
        _set(c, "connect/retry", {"bogus": 1})


@pytest.mark.network
@pytest.mark.timeout(30)
def test_nothing_listening_is_one_line_naming_the_endpoint() -> None:
    ep = free_endpoint()
    with pytest.raises(BusUnavailable) as info:
        ZenohBus(zenoh_config(mode="client", connect=[ep]))
    msg = str(info.value)
    assert ep in msg and "\n" not in msg and ".rs:" not in msg


@pytest.mark.network
@pytest.mark.timeout(30)
def test_a_taken_listen_port_is_one_line() -> None:
    ep = free_endpoint()
    first = ZenohBus(zenoh_config(mode="peer", listen=[ep]))
    try:
        with pytest.raises(BusUnavailable, match="listen " + ep):
            ZenohBus(zenoh_config(mode="peer", listen=[ep]))
    finally:
        first.close()


@pytest.mark.network
@pytest.mark.timeout(30)
def test_wait_connects_once_the_listener_appears() -> None:
    ep = free_endpoint()
    opened: list[ZenohBus] = []
    late = threading.Timer(0.5, lambda: opened.append(ZenohBus(zenoh_config(mode="peer", listen=[ep]))))
    late.start()
    try:
        client = ZenohBus(zenoh_config(mode="client", connect=[ep]), wait=20)
        client.close()
    finally:
        late.join()
        for b in opened:
            b.close()
    assert opened


@pytest.fixture
def governor() -> Iterator[tuple[ZenohBus, str]]:
    ep = free_endpoint()
    bus = ZenohBus(zenoh_config(mode="peer", listen=[ep], lease_ms=1000))
    yield bus, ep
    bus.close()


def _spawn_token_holder(ep: str, key: str, mode: str) -> subprocess.Popen[str]:
    script = textwrap.dedent(f"""
        import sys, time
        from peers.bus.zenoh import ZenohBus, zenoh_config
        bus = ZenohBus(zenoh_config(mode={mode!r}, connect=[{ep!r}], lease_ms=1000))
        bus.declare_alive({key!r})
        print("ready", flush=True)
        time.sleep(60)
    """)
    return subprocess.Popen([PYTHON, "-c", script], cwd=ROOT, stdout=subprocess.PIPE, text=True)


def _await_ready(proc: subprocess.Popen[str], timeout: float = 10.0) -> None:
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    assert ready, "token holder never became ready"
    assert proc.stdout.readline().strip() == "ready"


def _reap(proc: subprocess.Popen[str]) -> None:
    """Kill (only) the process we spawned and close its pipe."""
    proc.kill()
    proc.wait(timeout=5)
    if proc.stdout is not None:
        proc.stdout.close()


def _watch(bus: ZenohBus, expr: str) -> list[tuple[str, bool]]:
    seen: list[tuple[str, bool]] = []
    lock = threading.Lock()

    def cb(k: str, alive: bool) -> None:
        with lock:
            seen.append((k, alive))

    bus.watch_alive(expr, cb)
    return seen


@pytest.mark.network
@pytest.mark.timeout(30)
def test_token_of_a_sigkilled_process_disappears(governor: tuple[ZenohBus, str]) -> None:
    bus, ep = governor
    seen = _watch(bus, "fb/m1/alive/*")
    proc = _spawn_token_holder(ep, "fb/m1/alive/r7", "peer")
    try:
        _await_ready(proc)
        assert wait_for(lambda: ("fb/m1/alive/r7", True) in seen, timeout=5)
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
        assert wait_for(lambda: ("fb/m1/alive/r7", False) in seen, timeout=5)
        assert time.monotonic() - t0 < 1.0  # socket close, not lease expiry
    finally:
        _reap(proc)


@pytest.mark.network
@pytest.mark.timeout(30)
def test_token_of_a_frozen_process_disappears_after_the_lease(governor: tuple[ZenohBus, str]) -> None:
    bus, ep = governor
    seen = _watch(bus, "fb/m1/alive/*")
    proc = _spawn_token_holder(ep, "fb/m1/alive/r8", "peer")
    try:
        _await_ready(proc)
        assert wait_for(lambda: ("fb/m1/alive/r8", True) in seen, timeout=5)
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGSTOP)
        assert wait_for(lambda: ("fb/m1/alive/r8", False) in seen, timeout=5)
        gone_after = time.monotonic() - t0
        assert 0.5 < gone_after < 2.5, gone_after  # ≈ lease (1000 ms), far below the 10 s default
    finally:
        _reap(proc)


@pytest.mark.network
@pytest.mark.timeout(30)
def test_block_congestion_control_loses_nothing_to_a_slow_subscriber(governor: tuple[ZenohBus, str]) -> None:
    bus, ep = governor
    peer = ZenohBus(zenoh_config(mode="peer", connect=[ep]))
    try:
        got = Collector()
        count = [0]

        def slow(key: str, payload: bytes) -> None:
            count[0] += 1
            if count[0] <= 200:
                time.sleep(0.001)
            got(key, payload)

        peer.subscribe("fb/m1/ledger", slow)
        sync_routes(bus, peer)
        n = 2000
        for i in range(n):
            bus.publish("fb/m1/ledger", i.to_bytes(4, "big") + b"e" * 2000)
        assert wait_for(lambda: len(got) >= n, timeout=15)
        assert [int.from_bytes(p[:4], "big") for _, p in got.snapshot()] == list(range(n))
        pub = bus._publishers["fb/m1/ledger"]
        assert pub.congestion_control == zenoh.CongestionControl.BLOCK
        assert pub.reliability == zenoh.Reliability.RELIABLE
    finally:
        peer.close()


@pytest.mark.network
@pytest.mark.timeout(30)
def test_a_client_is_told_when_its_router_goes_and_when_it_is_back() -> None:
    ep = free_endpoint()
    router = run_router([ep])
    client = ZenohBus(zenoh_config(mode="client", connect=[ep]))
    seen: list[bool] = []
    try:
        client.watch_connected(seen.append)
        assert wait_for(lambda: seen == [True])
        router.close()
        assert wait_for(lambda: seen == [True, False], timeout=5)
        router = run_router([ep])
        assert wait_for(lambda: seen == [True, False, True], timeout=15)
    finally:
        client.close()
        router.close()


@pytest.mark.network
@pytest.mark.timeout(30)
def test_clients_talk_through_a_python_router_and_a_killed_client_token_vanishes() -> None:
    ep = free_endpoint()
    router = run_router([ep])
    gov = ZenohBus(zenoh_config(mode="client", connect=[ep]))
    robot = ZenohBus(zenoh_config(mode="client", connect=[ep]))
    try:
        got = Collector()
        robot.subscribe("fb/m1/ledger", got)
        sync_routes(gov, robot)
        for i in range(100):
            gov.publish("fb/m1/ledger", b"%d" % i)
        assert wait_for(lambda: len(got) == 100)
        assert [p for _, p in got.snapshot()] == [b"%d" % i for i in range(100)]
        gov.serve("fb/m1/ledger/range", lambda req: b"range " + req)
        assert wait_for(lambda: robot.query("fb/m1/ledger/range", b"0..9", 1.0) == [b"range 0..9"])

        seen = _watch(gov, "fb/m1/alive/*")
        proc = _spawn_token_holder(ep, "fb/m1/alive/r3", "client")
        try:
            _await_ready(proc)
            assert wait_for(lambda: ("fb/m1/alive/r3", True) in seen, timeout=5)
            os.kill(proc.pid, signal.SIGKILL)
            assert wait_for(lambda: ("fb/m1/alive/r3", False) in seen, timeout=5)
        finally:
            _reap(proc)
    finally:
        robot.close()
        gov.close()
        router.close()
