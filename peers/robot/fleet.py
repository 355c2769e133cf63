"""Robots of one fleet on one bus: one OS process (or thread) hosting many robot peers, the way fleet managers
run one adapter per fleet rather than one per robot.

What the robots share: one session (the bus), one verified replica of the ledger (one `LedgerFollower`: the
chain is checked, and seals verified, once per frame for the whole fleet, not once per robot) and one cost-grid
cache. What each robot keeps for itself: its own `RobotPeer` (its body in its own one-robot world, its view of
the mission, its jobs, its answers per epoch), its own feedback key `fb/<m>/in/<robot>/feedback`, and its own
liveliness token `fb/<m>/alive/<robot>`, so on the ledger each robot is still its own participant, found lost
alone: a robot whose token goes is lost, the others of its fleet carry on. Under access control a fleet holds
one certificate (its own id) whose rules let it write exactly its robots' keys (peers.bus.acl).

Each epoch the fleet answers for its robots one after another, in sorted id order, each report on that
robot's key; the governor's lockstep barrier orders inputs canonically, so the ledger does not depend on how
the robots are grouped into processes.

A fault drill (`faults`, `forestboard peer --fault ROBOT:SEQ`): robot ROBOT dies once the replica holds SEQ
envelopes — its token is withdrawn and it answers no more, as a killed one-robot process would — while the rest
of the fleet carries on. A point in the ledger, not a time, so the drill hits the same moment of a lockstep
mission however loaded the machine is."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

from governor import keyspace as keys, messages
from governor.events import EpochStarted, Event, MissionDeclared, MissionEnded, robot_count_of, stress_of
from ledger.trust import SealVerifier
from peers.bus import Bus, Closeable
from peers.errors import PeerError
from peers.follow import LedgerFollower
from peers.replica import DecodedFrames
from peers.robot.robot import RobotPeer
from sim2d import generate
from sim2d.planner import GridCache


class FleetRunner:
    """Robots `robot_ids` of one mission on one bus, until the mission ends."""

    def __init__(self, bus: Bus, mission: str, robot_ids: Iterable[str], *, name: str | None = None,
                 log: Callable[[str], None] | None = None, catch_up_timeout: float = 120.0,
                 grids: GridCache | None = None, frames: DecodedFrames | None = None,
                 verifier: SealVerifier | None = None, faults: dict[str, int] | None = None) -> None:
        ids = sorted(set(robot_ids))
        if not ids:
            raise PeerError("a fleet needs at least one robot")
        bad = [r for r in ids if not keys.valid_id(r)]
        if bad:
            raise PeerError(f"invalid robot id {bad[0]!r}")
        unknown = sorted(set(faults or {}) - set(ids))
        if unknown:
            raise PeerError(f"fault drill for {unknown[0]!r}, which this fleet does not run")
        self.bus, self.mission, self.robot_ids = bus, mission, ids
        self.name = name or (ids[0] if len(ids) == 1 else f"{ids[0]}..{ids[-1]}")
        self.log = log or (lambda _msg: None)
        self.grids = grids if grids is not None else (GridCache(size=4) if len(ids) > 1 else None)
        self.follower = LedgerFollower(bus, mission, self, log=self.log, catch_up_timeout=catch_up_timeout,
                                       frames=frames, verifier=verifier)
        self.peers: dict[str, RobotPeer] = {}
        self.faults = dict(faults or {})
        self.dead: set[str] = set()  # robots a fault drill ended
        self._tokens: dict[str, Closeable] = {}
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

    def t_bids(self) -> float:
        """CPU seconds the fleet's robots spent planning bids, summed."""
        return sum(p.t_bids for p in self.peers.values())

    def run(self, timeout: float | None = None) -> int:
        """Take part until MissionEnded (0), or until `timeout` seconds pass (1)."""
        self._handles.append(self.follower.subscribe())
        deadline = None if timeout is None else time.monotonic() + timeout
        self.follower.catch_up(None)
        if not self.peers:
            raise PeerError(f"mission {self.mission!r}: no mission declaration received")
        for rid in self.robot_ids:
            if rid not in self.dead:
                self._tokens[rid] = self.bus.declare_alive(keys.alive_key(self.mission, rid))
        try:
            return self.follower.take_part(self._done, deadline)
        finally:
            self.close()

    def _done(self) -> bool:
        return all(p.ended or rid in self.dead for rid, p in self.peers.items())

    def close(self) -> None:
        for rid in sorted(self._tokens, reverse=True):
            self._tokens.pop(rid).close()
        for h in reversed(self._handles):
            h.close()
        self._handles.clear()

    def _on_batch(self, raw: bytes) -> None:
        self.follower.on_batch(raw)

    def _catch_up(self, stop: int | None) -> None:
        self.follower.catch_up(stop)

    def on_event(self, event: Event, seq: int, live: bool) -> None:
        """The follower's verified events: the declaration makes the robots, the rest feed each one's
        projection; while catching up, old epochs are stepped (the world re-runs from t0) but not answered."""
        if isinstance(event, MissionDeclared):
            self._declare(event)
            return
        if not self.peers:
            return
        self._drills(seq)
        for rid, peer in self.peers.items():
            if rid in self.dead:
                continue
            peer.on_event(event, seq)
            if isinstance(event, EpochStarted) and not live:
                peer.answer(event.epoch, event.tick, event.frontier)
            elif isinstance(event, MissionEnded):
                peer.ended = True

    def _declare(self, event: MissionDeclared) -> None:
        missing = [rid for rid in self.robot_ids if rid not in {r.id for r in event.robots}]
        if missing:
            raise PeerError(f"robot {missing[0]!r} is not part of mission {self.mission!r}")
        scn = generate(event.scenario, event.seed, stress_of(event), robot_count_of(event))
        self.peers = {rid: RobotPeer(rid, event, scn, grids=self.grids) for rid in self.robot_ids}

    def _drills(self, seq: int) -> None:
        """End every robot whose fault drill is due once envelope `seq` is in the replica."""
        for rid, at in sorted(self.faults.items()):
            if seq + 1 >= at and rid not in self.dead:
                self.dead.add(rid)
                token = self._tokens.pop(rid, None)
                if token is not None:
                    token.close()
                self.log(f"fault drill: robot {rid} stopped at seq {seq} (its token withdrawn)")

    def answer(self, event: EpochStarted, seq: int) -> None:
        for rid, peer in self.peers.items():
            if rid in self.dead or peer.lost or peer.ended:
                continue
            report = peer.answer(event.epoch, event.tick, event.frontier)
            self.bus.publish(keys.inbound_key(self.mission, rid, "feedback"), messages.encode(report))
            self.answered += 1
