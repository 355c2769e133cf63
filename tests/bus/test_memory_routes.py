"""The in-memory bus caches which subscriptions a key reaches; a subscription added or closed later must still be
honoured at once, in subscription order, and key matching keeps its Zenoh-style wildcards."""

from __future__ import annotations

import pytest

from peers.bus import key_matches
from peers.bus.memory import MemoryNetwork


def test_routes_follow_subscriptions_added_and_closed_after_publishing() -> None:
    net = MemoryNetwork()
    pub, a, b = net.bus(), net.bus(), net.bus()
    got: list[tuple[str, str]] = []
    ha = a.subscribe("m/*/fb", lambda k, p: got.append(("a", p.decode())))
    pub.publish("m/r1/fb", b"1")
    pub.publish("m/r1/other", b"x")
    hb = b.subscribe("m/**", lambda k, p: got.append(("b", p.decode())))
    pub.publish("m/r1/fb", b"2")
    pub.publish("m/r1/other", b"y")
    ha.close()
    pub.publish("m/r1/fb", b"3")
    hb.close()
    pub.publish("m/r1/fb", b"4")
    c = net.bus()
    c.subscribe("m/r1/fb", lambda k, p: got.append(("c", p.decode())))
    pub.publish("m/r1/fb", b"5")
    assert got == [("a", "1"), ("a", "2"), ("b", "2"), ("b", "y"), ("b", "3"), ("c", "5")]


@pytest.mark.parametrize(("expr", "key", "want"), [
    ("a/b", "a/b", True), ("a/b", "a/c", False), ("a/b", "a/b/c", False), ("a/*", "a/b", True),
    ("a/*", "a/b/c", False), ("a/**", "a", True), ("a/**", "a/b/c", True), ("**/c", "a/b/c", True),
    ("a/**/c", "a/c", True), ("a/**/c", "a/b/d", False), ("*", "", True), ("a*", "ab", False), ("a*", "a*", True),
])
def test_key_matching_keeps_its_wildcards(expr: str, key: str, want: bool) -> None:
    assert key_matches(expr, key) is want
