"""Shared by the agent tests: one lockstep mission over the in-memory bus with robot peers and declared sources
in threads (the governor on the test's thread), its ledger as envelopes."""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable
from typing import Any

from forestboard.app.methods import method
from governor.events import decode_event
from governor.service.journal import Journal
from governor.service.service import GovernorService
from ledger import MemoryStore
from peers.bus.memory import MemoryNetwork
from peers.convert import declare
from peers.errors import PeerError
from peers.robot.runner import PeerRunner
from sim2d import generate

MakeSource = Callable[[Any, str], Any]


def run_mission(sources: dict[str, MakeSource], *, scenario: str = "factory", seed: int = 42,
                answer_timeout: float = 60.0, max_epochs: int | None = None, store: Any = None) -> list[Any]:
    """One lockstep mission; `sources` make each declared source's runner from (bus, mission); the ledger goes
    to `store` (default: a memory store)."""
    scn = generate(scenario, seed)
    meth = method("ours")
    decl = declare(scn, "ours", beta=meth.beta, sources=tuple(sources))
    if max_epochs is not None:
        import msgspec

        decl = msgspec.structs.replace(decl, params=msgspec.structs.replace(decl.params, max_epochs=max_epochs))
    store = MemoryStore() if store is None else store
    journal = Journal(store, snapshot_every=1000)
    journal.append([decl], 0)
    net = MemoryNetwork()
    service = GovernorService(net.bus(), journal, meth.cycle(seed), answer_timeout=answer_timeout, grace=2.0,
                              join_timeout=30.0)
    service.start()
    targets = [PeerRunner(net.bus(), decl.mission, r.id).run for r in decl.robots]
    targets += [make(net.bus(), decl.mission).run for make in sources.values()]

    def guarded(run: Callable[..., int]) -> None:
        try:
            run(timeout=300)
        except PeerError:
            pass

    threads = [threading.Thread(target=guarded, args=(t,), daemon=True) for t in targets]
    for t in threads:
        t.start()
    try:
        service.run()
    finally:
        for t in threads:
            t.join(timeout=30)
        service.close()
    return list(store.read(0, store.head().count))


def events(envs: list[Any]) -> list[Any]:
    return [decode_event(bytes(e.payload)) for e in envs]


def free_endpoint() -> str:
    """`tcp/127.0.0.1:PORT` with a port the kernel just handed out."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def read_ledger(path: Any) -> list[Any]:
    """Every envelope of a finished ledger file."""
    from ledger import MCAPStore

    with MCAPStore.open(path, "r") as store:
        return list(store.read(0, store.head().count))
