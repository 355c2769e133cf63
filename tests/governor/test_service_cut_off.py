"""The governor cut off from the bus is not every robot lost (in-process, over the in-memory bus, Small seed 42).

The governor's bus is wrapped so that, when epoch `AT` opens, its link goes: it is told it is disconnected, every
token vanishes from its view, that EpochStarted reaches nobody, and what robots send meanwhile never arrives. The
cut lasts several grace periods, then the link comes back with the tokens alive behind it. The governor must hold
the epoch, re-announce it, and end with the head of an uncut run. The control: a robot whose token really goes
during the cut is lost, one grace after the reconnection."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from forestboard.app.methods import method
from governor.events import MissionEnded, RobotLost, decode_event
from governor.service.journal import Journal
from governor.service.service import GovernorService
from ledger import MemoryStore
from peers.bus import key_matches
from peers.bus.memory import MemoryBus, MemoryNetwork
from peers.convert import declare
from peers.robot.runner import PeerRunner
from sim2d import generate

AT, GRACE, CUT_S = 5, 0.2, 1.5


class CutOffBus:
    """The governor's MemoryBus, whose link goes when epoch AT opens and comes back CUT_S seconds later."""

    def __init__(self, inner: MemoryBus, during: Callable[[], None]) -> None:
        self.inner, self.during = inner, during
        self.cut = False
        self.published = 0
        self._connected: list[Callable[[bool], None]] = []
        self._watches: list[tuple[str, Callable[[str, bool], None]]] = []

    def publish(self, key: str, payload: bytes) -> None:
        self.published += 1
        if self.published == 2 * AT - 1:  # the open of epoch AT: lost with the link
            self._go()
        if not self.cut:
            self.inner.publish(key, payload)

    def subscribe(self, key_expr: str, callback: Callable[[str, bytes], None]) -> Any:
        return self.inner.subscribe(key_expr, lambda k, p: None if self.cut else callback(k, p))

    def watch_alive(self, key_expr: str, callback: Callable[[str, bool], None]) -> Any:
        self._watches.append((key_expr, callback))
        return self.inner.watch_alive(key_expr, lambda k, a: None if self.cut else callback(k, a))

    def watch_connected(self, callback: Callable[[bool], None]) -> Any:
        self._connected.append(callback)
        return self.inner.watch_connected(callback)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def _go(self) -> None:
        self.cut = True
        for cb in self._connected:
            cb(False)
        for expr, cb in self._watches:
            for key in sorted(self.inner.net.tokens):
                if key_matches(expr, key):
                    cb(key, False)
        self.during()
        threading.Timer(CUT_S, self._back).start()

    def _back(self) -> None:
        with self.inner.net.lock:
            self.cut = False
            alive = sorted(self.inner.net.tokens)
        for cb in self._connected:
            cb(True)
        for expr, cb in self._watches:
            for key in alive:
                if key_matches(expr, key):
                    cb(key, True)


def _mission(cut: bool, victim: str | None = None) -> list[Any]:
    """Small 42 in lockstep, robots in threads; the governor's link cut (and `victim` gone during it) if `cut`."""
    scn = generate("small", 42)
    meth = method("ours")
    decl = declare(scn, "ours", beta=meth.beta)
    store = MemoryStore()
    journal = Journal(store, snapshot_every=1000)
    journal.append([decl], 0)
    net = MemoryNetwork()
    runners = {r.id: PeerRunner(net.bus(), decl.mission, r.id) for r in decl.robots}
    bus: Any = net.bus()
    if cut:
        bus = CutOffBus(bus, during=runners[victim].close if victim else lambda: None)
    service = GovernorService(bus, journal, meth.cycle(42), answer_timeout=60.0, grace=GRACE, join_timeout=30.0)
    service.start()
    for r in runners.values():
        threading.Thread(target=r.run, kwargs={"timeout": 60}, daemon=True).start()
    try:
        service.run()
    finally:
        service.close()
    return list(store.read(0, store.head().count))


def test_a_governor_cut_off_past_the_grace_holds_the_epoch_and_ends_as_an_uncut_run() -> None:
    uncut = _mission(cut=False)
    envs = _mission(cut=True)
    evs = [decode_event(bytes(e.payload)) for e in envs]
    assert not [e for e in evs if isinstance(e, RobotLost)]
    assert isinstance(evs[-1], MissionEnded)
    assert envs[-1].hash == uncut[-1].hash


def test_a_robot_gone_while_the_governor_is_cut_off_is_lost_after_the_reconnection() -> None:
    envs = _mission(cut=True, victim="r01")
    lost = [e for e in (decode_event(bytes(x.payload)) for x in envs) if isinstance(e, RobotLost)]
    assert [(e.robot, e.epoch) for e in lost] == [("r01", AT)]
