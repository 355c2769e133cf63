"""One contract, two buses: MemoryBus over a MemoryNetwork and ZenohBus as two loopback sessions must behave the
same for everything the governor and the peers rely on (peers/bus.py)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from bus_support import Collector, free_endpoint, sync_routes, wait_for

from peers.bus import Bus
from peers.bus.memory import MemoryNetwork

ZENOH = pytest.param("zenoh", marks=[pytest.mark.network, pytest.mark.timeout(30)])


@pytest.fixture(params=["memory", ZENOH])
def pair(request: pytest.FixtureRequest) -> Iterator[tuple[Bus, Bus]]:
    """(a, b): two participants of one bus; for Zenoh a listens (the governor's role) and b connects."""
    if request.param == "memory":
        net = MemoryNetwork()
        a, b = net.bus(), net.bus()
    else:
        from peers.bus.zenoh import ZenohBus, zenoh_config

        ep = free_endpoint()
        a = ZenohBus(zenoh_config(mode="peer", listen=[ep]))
        b = ZenohBus(zenoh_config(mode="peer", connect=[ep]))
    yield a, b
    b.close()
    a.close()


def test_publish_reaches_wildcard_subscribers_only_on_matching_keys(pair: tuple[Bus, Bus]) -> None:
    a, b = pair
    one, many = Collector(), Collector()
    b.subscribe("fb/m1/in/*/feedback", one)
    b.subscribe("fb/m1/**", many)
    sync_routes(a, b)
    a.publish("fb/m1/in/r1/feedback", b"f1")
    a.publish("fb/m1/in/r2/proposal", b"p2")
    a.publish("fb/m1/in/r2/x/feedback", b"deep")
    a.publish("fb/m2/in/r3/feedback", b"other mission")
    a.publish("fb/m1/in/r3/feedback", b"f3")
    assert wait_for(lambda: len(one) == 2 and len(many) == 4)
    assert one.snapshot() == [("fb/m1/in/r1/feedback", b"f1"), ("fb/m1/in/r3/feedback", b"f3")]
    assert [k for k, _ in many.snapshot()] == [
        "fb/m1/in/r1/feedback", "fb/m1/in/r2/proposal", "fb/m1/in/r2/x/feedback", "fb/m1/in/r3/feedback"]


def test_two_thousand_publications_arrive_in_order_none_lost(pair: tuple[Bus, Bus]) -> None:
    a, b = pair
    got = Collector()
    b.subscribe("fb/m1/ledger", got)
    sync_routes(a, b)
    n = 2000
    for i in range(n):
        a.publish("fb/m1/ledger", i.to_bytes(4, "big") + b"x" * 200)
    assert wait_for(lambda: len(got) >= n, timeout=10)
    seqs = [int.from_bytes(p[:4], "big") for _, p in got.snapshot()]
    assert seqs == list(range(n))


def test_a_closed_subscription_receives_nothing_more(pair: tuple[Bus, Bus]) -> None:
    a, b = pair
    got, witness = Collector(), Collector()
    h = b.subscribe("k/one", got)
    sync_routes(a, b)
    a.publish("k/one", b"1")
    assert wait_for(lambda: len(got) == 1)
    h.close()
    h.close()
    b.subscribe("k/one", witness)
    sync_routes(a, b)
    a.publish("k/one", b"2")
    assert wait_for(lambda: len(witness) == 1)
    assert got.snapshot() == [("k/one", b"1")]


def test_query_round_trip_and_empty_without_queryable(pair: tuple[Bus, Bus]) -> None:
    a, b = pair
    h = a.serve("fb/m1/ledger/range", lambda req: b"events " + req)
    assert wait_for(lambda: b.query("fb/m1/ledger/range", b"3..7", 1.0) == [b"events 3..7"])
    assert b.query("fb/m1/ledger/range", b"", 1.0) == [b"events "]
    t0 = time.monotonic()
    assert b.query("fb/m1/nobody/home", b"?", 0.5) == []
    assert time.monotonic() - t0 < 2.0
    h.close()
    assert wait_for(lambda: b.query("fb/m1/ledger/range", b"x", 0.5) == [])


def test_liveliness_reports_existing_new_and_closed_tokens(pair: tuple[Bus, Bus]) -> None:
    a, b = pair
    seen: list[tuple[str, bool]] = []
    early = a.declare_alive("fb/m1/alive/r1")
    b.watch_alive("fb/m1/alive/*", lambda k, alive: seen.append((k, alive)))
    assert wait_for(lambda: ("fb/m1/alive/r1", True) in seen)
    late = a.declare_alive("fb/m1/alive/r2")
    assert wait_for(lambda: ("fb/m1/alive/r2", True) in seen)
    late.close()
    assert wait_for(lambda: ("fb/m1/alive/r2", False) in seen)
    assert ("fb/m1/alive/r1", False) not in seen
    early.close()
    assert wait_for(lambda: ("fb/m1/alive/r1", False) in seen)
    assert seen == [("fb/m1/alive/r1", True), ("fb/m1/alive/r2", True), ("fb/m1/alive/r2", False),
                    ("fb/m1/alive/r1", False)]


def test_close_is_idempotent_and_makes_tokens_vanish(pair: tuple[Bus, Bus]) -> None:
    a, b = pair
    seen: list[tuple[str, bool]] = []
    token = a.declare_alive("fb/m1/alive/r9")
    a.subscribe("fb/m1/ledger", Collector())
    b.watch_alive("fb/m1/alive/**", lambda k, alive: seen.append((k, alive)))
    assert wait_for(lambda: ("fb/m1/alive/r9", True) in seen)
    t0 = time.monotonic()
    a.close()
    a.close()
    token.close()
    assert time.monotonic() - t0 < 5.0
    assert wait_for(lambda: ("fb/m1/alive/r9", False) in seen)
    b.close()
    b.close()


def test_the_hub_is_connected_and_so_is_a_participant_that_reached_it(pair: tuple[Bus, Bus]) -> None:
    a, b = pair
    seen_a: list[bool] = []
    seen_b: list[bool] = []
    a.watch_connected(seen_a.append)
    b.watch_connected(seen_b.append)
    assert wait_for(lambda: seen_a == [True] and seen_b == [True])
