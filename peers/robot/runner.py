"""A robot peer as a participant on the bus: it keeps its own verified replica of the ledger (peers/follow.py:
chain-checked, caught up through the governor's range queryable, and — given the governor's public key — taking
only what a valid governor seal covers), feeds the events to its sans-I/O `RobotPeer`,
answers each epoch on its feedback key, and announces itself with a liveliness token. The same runner drives a
peer in a thread (in-process runs, in-memory bus) or in its own OS process (Zenoh). An EpochStarted that arrives
again (a restarted governor re-announcing its open epoch) is answered again with the stored answer.

The replica is stored compactly (peers/replica.py: the frames received plus one hash per seq), which keeps each
robot's own verified copy while an in-process XL mission's 24 copies share the frame bytes.

Own projection, not an `evolve` fold of the replica. The robot needs a narrow view (its jobs, the others' poses
and work, known obstacles, hard keepouts, node attributes), which `RobotPeer.on_event` keeps in place. Measured on
the XL seed-42 ledger (32,868 events, one core, `bench/bench_peers.py --fold`): chain check and decoding alone
0.12 s; the projection adds 0.05 s (1.1–1.3 s of CPU for 24 peers per mission); an `evolve` fold instead adds
0.17–0.26 s (4–6 s of CPU for 24 peers, four to five times the projection, and a ~4 MB State per robot) — and the
robot would still have to derive its view from that State every epoch. So each peer folds only what it reads;
the governor and replay fold with `evolve`."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import msgspec

from governor import keyspace as keys, messages
from governor.events import (
    EpochStarted, Event, MissionDeclared, MissionEnded, decode_event, robot_count_of, stress_of,
)
from ledger import Envelope
from ledger.chain import verify_chain
from ledger.trust import Seal, SealVerifier
from peers.bus import Bus
from peers.errors import PeerError
from peers.follow import LedgerFollower
from peers.replica import DecodedFrames
from peers.robot.robot import RobotPeer
from sim2d import generate
from sim2d.planner import GridCache


def discover_mission(bus: Bus, timeout: float = 30.0, key_expr: str = "fb/*/ledger/range",
                     verifier: SealVerifier | None = None) -> str:
    """The id of the one mission whose governor answers on the bus at `key_expr` (under access control, a range
    key expression the participant may query, e.g. `fb/<scenario>-<seed>-$*/ledger/range`). With the governor's
    public key (`verifier`), only a reply whose first envelope opens the chain and is sealed by that key counts:
    an unsealed or forged reply names no mission."""
    deadline = time.monotonic() + timeout
    req = messages.encode(messages.RangeRequest(start=0, stop=1))
    while time.monotonic() < deadline:
        for raw in bus.query(key_expr, req, timeout=1.0):
            try:
                reply = messages.RANGE_REPLY.decode(raw)
                first = reply.events[0]
                event = decode_event(bytes(first.payload))
            except (msgspec.DecodeError, msgspec.ValidationError, IndexError):
                continue
            if verifier is not None and not _sealed_first(first, reply.seal, verifier):
                continue
            if isinstance(event, MissionDeclared):
                return event.mission
        time.sleep(0.2)
    raise PeerError(f"no governor answered on the bus within {timeout:.0f} s")


def _sealed_first(first: Envelope, seal: Seal | None, verifier: SealVerifier) -> bool:
    """Whether `first` is the ledger's seq 0, chain-valid from genesis, and exactly what `seal` (valid) covers."""
    return (seal is not None and verifier.check(seal) is None and (seal.seq, seal.hash) == (0, first.hash)
            and verify_chain([first]).ok)


class PeerRunner:
    """One robot on the bus, until the mission ends."""

    def __init__(self, bus: Bus, mission: str, robot_id: str, *, log: Callable[[str], None] | None = None,
                 catch_up_timeout: float = 120.0, grids: GridCache | None = None,
                 frames: DecodedFrames | None = None, verifier: SealVerifier | None = None) -> None:
        if not keys.valid_id(robot_id):
            raise PeerError(f"invalid robot id {robot_id!r}")
        self.bus, self.mission, self.robot_id = bus, mission, robot_id
        self.log = log or (lambda _msg: None)
        self.grids = grids
        self.follower = LedgerFollower(bus, mission, self, log=self.log, catch_up_timeout=catch_up_timeout,
                                       frames=frames, verifier=verifier)
        self.peer: RobotPeer | None = None
        self._handles: list[Any] = []
        self.answered = 0

    @property
    def head(self) -> tuple[int, str]:
        return self.follower.head

    @property
    def replica(self) -> Any:
        return self.follower.replica

    @property
    def reader(self) -> Any:
        return self.follower.reader

    @property
    def verifier(self) -> SealVerifier | None:
        return self.follower.verifier

    @property
    def refused(self) -> int:
        """Envelopes refused because no valid governor seal covered them."""
        return self.follower.refused

    def run(self, timeout: float | None = None) -> int:
        """Take part until MissionEnded (0), or until `timeout` seconds pass (1)."""
        self._handles.append(self.follower.subscribe())
        deadline = None if timeout is None else time.monotonic() + timeout
        self.follower.catch_up(None)
        if self.peer is None:
            raise PeerError(f"mission {self.mission!r}: no mission declaration received")
        if self.robot_id not in self.peer.specs:
            raise PeerError(f"robot {self.robot_id!r} is not part of mission {self.mission!r}")
        self._handles.append(self.bus.declare_alive(keys.alive_key(self.mission, self.robot_id)))
        try:
            return self.follower.take_part(lambda: self.peer.ended, deadline)
        finally:
            self.close()

    def close(self) -> None:
        for h in reversed(self._handles):
            h.close()
        self._handles.clear()

    def _on_batch(self, raw: bytes) -> None:
        self.follower.on_batch(raw)

    def _catch_up(self, stop: int | None) -> None:
        self.follower.catch_up(stop)

    def on_event(self, event: Event, seq: int, live: bool) -> None:
        """The follower's verified events: the declaration makes the robot, the rest feed its projection; while
        catching up, old epochs are stepped (the world re-runs from t0) but not answered."""
        if isinstance(event, MissionDeclared):
            self.peer = RobotPeer(self.robot_id, event, generate(event.scenario, event.seed, stress_of(event),
                                                                 robot_count_of(event)),
                                  grids=self.grids)
            return
        if self.peer is None:
            return
        self.peer.on_event(event, seq)
        if isinstance(event, EpochStarted) and not live:
            self.peer.answer(event.epoch, event.tick, event.frontier)
        elif isinstance(event, MissionEnded):
            self.peer.ended = True

    def answer(self, event: EpochStarted, seq: int) -> None:
        assert self.peer is not None
        if self.peer.lost or self.peer.ended:
            return
        report = self.peer.answer(event.epoch, event.tick, event.frontier)
        self.bus.publish(keys.inbound_key(self.mission, self.robot_id, "feedback"), messages.encode(report))
        self.answered += 1
