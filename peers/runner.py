"""A robot peer as a participant on the bus: it keeps its own verified replica of the ledger, feeds the events
to its sans-I/O `RobotPeer`, answers each epoch on its feedback key, and announces itself with a liveliness
token. The same runner drives a peer in a thread (in-process runs, in-memory bus) or in its own OS process
(Zenoh).

Catch-up: on start, and whenever a publication skips ahead of the replica's head, it asks the governor's range
queryable for the missing envelopes. Every envelope must extend the replica's hash chain and decode into the event
it names (governor.ledger_fold, the loop replay reads with too); one that does not is refused (the replica never
holds a broken chain) and the range is asked again. An EpochStarted that arrives
again (a restarted governor re-announcing its open epoch) is answered again with the stored answer.

Authorship: a peer given the governor's public key (`verifier`, from `--keys`) takes an envelope only when a seal
signed by that key comes with it and the chain from the replica's head reaches exactly the sealed (seq, hash); an
unsigned or badly signed publication or range reply is refused whole — before it is applied, before it can even
trigger a catch-up — logged, and counted in `refused`. Without a verifier (in-process runs, `--insecure`) only
the chain is checked, which proves integrity but not who wrote it.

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

import queue
import time
from collections.abc import Callable
from typing import Any

import msgspec

from governor import keys, messages
from governor.events import EpochEnded, EpochStarted, MissionDeclared, MissionEnded, decode_event
from governor.ledger_fold import EnvelopeReader
from ledger import Envelope
from ledger.trust import Seal, SealVerifier
from peers.bus import Bus
from peers.errors import PeerError
from peers.replica import DecodedFrames, Replica
from peers.robot import RobotPeer
from sim2d import generate
from sim2d.planner import GridCache


def discover_mission(bus: Bus, timeout: float = 30.0, key_expr: str = "fb/*/ledger/range") -> str:
    """The id of the one mission whose governor answers on the bus at `key_expr` (under access control, a range
    key expression the participant may query, e.g. `fb/<scenario>-<seed>-$*/ledger/range`)."""
    deadline = time.monotonic() + timeout
    req = messages.encode(messages.RangeRequest(start=0, stop=1))
    while time.monotonic() < deadline:
        for raw in bus.query(key_expr, req, timeout=1.0):
            try:
                reply = messages.RANGE_REPLY.decode(raw)
                event = decode_event(bytes(reply.events[0].payload))
            except (msgspec.DecodeError, msgspec.ValidationError, IndexError):
                continue
            if isinstance(event, MissionDeclared):
                return event.mission
        time.sleep(0.2)
    raise PeerError(f"no governor answered on the bus within {timeout:.0f} s")


class PeerRunner:
    """One robot on the bus, until the mission ends."""

    def __init__(self, bus: Bus, mission: str, robot_id: str, *, log: Callable[[str], None] | None = None,
                 catch_up_timeout: float = 120.0, grids: GridCache | None = None,
                 frames: DecodedFrames | None = None, verifier: SealVerifier | None = None) -> None:
        if not keys.valid_id(robot_id):
            raise PeerError(f"invalid robot id {robot_id!r}")
        self.bus, self.mission, self.robot_id = bus, mission, robot_id
        self.log = log or (lambda _msg: None)
        self.catch_up_timeout = catch_up_timeout
        self.grids = grids
        self.frames = frames if frames is not None else DecodedFrames(size=1)
        self._q: queue.Queue[bytes] = queue.Queue()
        self.reader = EnvelopeReader()
        self.peer: RobotPeer | None = None
        self.replica = Replica()
        self._handles: list[Any] = []
        self.answered = 0
        self.verifier = verifier
        self.refused = 0  # envelopes refused because no valid governor seal covered them
        self._open_epoch: tuple[EpochStarted, int] | None = None

    @property
    def head(self) -> tuple[int, str]:
        return self.reader.count, self.reader.head

    def run(self, timeout: float | None = None) -> int:
        """Take part until MissionEnded (0), or until `timeout` seconds pass (1)."""
        self._handles.append(self.bus.subscribe(keys.ledger_key(self.mission), lambda _k, p: self._q.put(p)))
        deadline = None if timeout is None else time.monotonic() + timeout
        self._catch_up(None)
        if self.peer is None:
            raise PeerError(f"mission {self.mission!r}: no mission declaration received")
        if self.robot_id not in self.peer.specs:
            raise PeerError(f"robot {self.robot_id!r} is not part of mission {self.mission!r}")
        self._handles.append(self.bus.declare_alive(keys.alive_key(self.mission, self.robot_id)))
        try:
            while not self.peer.ended:
                if deadline is not None and time.monotonic() > deadline:
                    return 1
                try:
                    raw = self._q.get(timeout=0.2)
                except queue.Empty:
                    continue
                self._on_batch(raw)
            return 0
        finally:
            self.close()

    def close(self) -> None:
        for h in reversed(self._handles):
            h.close()
        self._handles.clear()

    def _on_batch(self, raw: bytes) -> None:
        try:
            batch, seal = self.frames.batch(raw)
        except (msgspec.DecodeError, msgspec.ValidationError):
            self.log("ignored an undecodable ledger publication")
            return
        if not batch.events:
            return
        first = batch.events[0].seq
        if first > self.reader.count and self._sealed(batch.events, seal):
            self._catch_up(first)
        reannounced = [e for e in batch.events if e.seq < self.reader.count]
        fresh = [e for e in batch.events if e.seq >= self.reader.count]
        for env in reannounced:
            if env.kind == "epoch-started" and self.replica.holds(env):
                self._answer(decode_event(bytes(env.payload)), env.seq)
        self._apply(fresh, raw, seal=seal)

    def _catch_up(self, stop: int | None) -> None:
        """Fetch [head, stop) (stop None: to the governor's head) from the range queryable, asking again (with
        backoff) while no governor answers — it may be restarting — for up to `catch_up_timeout` seconds."""
        deadline = time.monotonic() + self.catch_up_timeout
        pause = 0.05
        while True:
            req = messages.encode(messages.RangeRequest(start=self.reader.count, stop=stop))
            replies = self.bus.query(keys.range_key(self.mission), req, timeout=5.0)
            for raw in replies:
                try:
                    reply = messages.RANGE_REPLY.decode(raw)
                except (msgspec.DecodeError, msgspec.ValidationError):
                    continue
                self._apply(list(reply.events), raw, publish=False, seal=reply.seal)
                if self.peer is None:
                    break  # a governor whose ledger does not hold the declaration yet: ask again
                if self._open_epoch is not None:
                    self._answer(*self._open_epoch)
                return
            if time.monotonic() + pause > deadline:
                raise PeerError(f"mission {self.mission!r}: the governor's range queryable did not answer within "
                                f"{self.catch_up_timeout:.0f} s")
            time.sleep(pause)
            pause = min(1.0, pause * 2)

    def _sealed(self, envelopes: list[Envelope], seal: Seal | None) -> bool:
        """Whether a validly signed seal comes with `envelopes` (always true for a peer that checks no seals).
        Checked before a publication may even trigger a catch-up, so an outsider cannot make peers query."""
        if self.verifier is None:
            return True
        why = "unsigned (no governor seal)" if seal is None else self.verifier.check(seal)
        if why is not None:
            self._refuse(envelopes, why)
            return False
        return True

    def _refuse(self, envelopes: list[Envelope], why: str) -> None:
        self.refused += len(envelopes)
        self.log(f"refused {len(envelopes)} envelope(s) from seq {envelopes[0].seq}: {why}")

    def _verified_run(self, envelopes: list[Envelope], seal: Seal | None,
                      frame: bytes) -> list[tuple[Envelope, Any]]:
        """The (envelope, event) pairs that continue the replica, chain-checked and decoded — and, for a peer that
        checks seals, all of them covered by the seal: the run is cut at the sealed seq and taken only if the chain
        reaches exactly the sealed hash there; otherwise nothing is taken (the reader is rolled back)."""
        reader, frames = self.reader, self.frames
        run = _next_run(envelopes, reader.count)
        if not run:
            return []
        if self.verifier is not None:
            if not self._sealed(run, seal):
                return []
            assert seal is not None
            run = [e for e in run if e.seq <= seal.seq]
            if not run:
                return []
        start = (reader.head, reader.count)
        pairs = list(reader.events(run, decode=lambda e: frames.event(frame, e)))
        if self.verifier is not None and seal is not None and (reader.count, reader.head) != (seal.seq + 1, seal.hash):
            failure = reader.failure
            self.reader = EnvelopeReader(start[0], start[1])
            self._refuse(run, failure[1] if failure else f"the chain does not reach the sealed hash at seq {seal.seq}")
            return []
        return pairs

    def _apply(self, envelopes: list[Envelope], frame: bytes, publish: bool = True, seal: Seal | None = None) -> None:
        """Extend the replica; while catching up, epochs are stepped (the world re-runs from t0) but only the
        epoch still open at the end is answered on the bus."""
        for env, event in self._verified_run(envelopes, seal, frame):
            self.replica.append(env, frame)
            if isinstance(event, MissionDeclared):
                self.peer = RobotPeer(self.robot_id, event, generate(event.scenario, event.seed), grids=self.grids)
            elif self.peer is not None:
                self.peer.on_event(event, env.seq)
                if isinstance(event, EpochStarted):
                    self._open_epoch = (event, env.seq)
                    if publish:
                        self._answer(event, env.seq)
                    else:
                        self.peer.answer(event.epoch, event.tick, event.frontier)
                elif isinstance(event, EpochEnded):
                    self._open_epoch = None
                elif isinstance(event, MissionEnded):
                    self.peer.ended = True
        if self.reader.failure is not None:
            self.log(f"refused envelope {self.reader.failure[0]}: {self.reader.failure[1]}")

    def _answer(self, event: Any, seq: int) -> None:
        assert self.peer is not None
        if self.peer.lost or self.peer.ended:
            return
        report = self.peer.answer(event.epoch, event.tick, event.frontier)
        self.bus.publish(keys.inbound_key(self.mission, self.robot_id, "feedback"), messages.encode(report))
        self.answered += 1


def _next_run(envelopes: list[Envelope], head: int) -> list[Envelope]:
    """The envelopes that continue the replica from `head`, one seq after another (the chain is then checked as
    one run); any other is one the replica already holds or cannot place yet."""
    run: list[Envelope] = []
    for env in envelopes:
        if env.seq == head + len(run):
            run.append(env)
    return run
