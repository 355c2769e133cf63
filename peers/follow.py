"""Following the ledger: the verified replica every participant other than the governor keeps (a robot peer, a
declared proposal source), kept current from the governor's publications and its range queryable.

Catch-up: on start, and whenever a publication skips ahead of the replica's head, the follower asks the
governor's range queryable for the missing envelopes, asking again with backoff while no governor answers (it may
be restarting). Every envelope must extend the replica's hash chain and decode into the event it names
(governor.fold.ledger_fold, the loop replay reads with too); one that does not is refused (the replica never holds a
broken chain) and the range is asked again — the next answer (a bus may deliver several) or, when none
extends the replica, a new query with backoff until `catch_up_timeout`. An EpochStarted that arrives again (a
restarted governor re-announcing its open epoch) is answered again only when it is byte for byte the envelope the
replica verified at that seq (`Replica.identical`): its claimed hash alone proves nothing. The participant answers
idempotently.

Authorship: a follower given the governor's public key (`verifier`, from `--keys`) takes a frame (a publication
or a range reply) only when a seal signed by that key covers exactly the frame's last envelope (its seq and its
hash: the governor seals the last envelope of everything it sends) and the chain from the replica's head reaches
that sealed (seq, hash); any other frame is refused whole — before it is applied, before a re-announced epoch in
it is answered, before it can even trigger a catch-up — logged, and counted in `refused`. Without a verifier
(in-process runs, `--insecure`) only the chain is checked, which proves integrity but not who wrote it.

What to do with the events is the participant's: the follower calls its `Participant` — `on_event` for every
verified event in order (`live` False while catching up: the participant steps through old epochs without
answering them), and `answer` for the epoch it should answer on the bus now (a live EpochStarted, the epoch
still open when a catch-up ends, or a re-announced one)."""

from __future__ import annotations

import queue
import time
from collections.abc import Callable
from typing import Protocol

import msgspec

from governor import keyspace as keys, messages
from governor.service.bus import Closeable
from governor.events import EpochEnded, EpochStarted, Event, MissionDeclared, MissionEnded, decode_event
from governor.fold.ledger_fold import EnvelopeReader
from ledger import Envelope
from ledger.trust import Seal, SealVerifier
from peers.bus import Bus
from peers.errors import PeerError
from peers.replica import DecodedFrames, Replica


class Participant(Protocol):
    def on_event(self, event: Event, seq: int, live: bool) -> None: ...

    def answer(self, event: EpochStarted, seq: int) -> None: ...


class LedgerFollower:
    """A verified replica of one mission's ledger, fed to a participant."""

    def __init__(self, bus: Bus, mission: str, participant: Participant, *,
                 log: Callable[[str], None] | None = None, catch_up_timeout: float = 120.0,
                 frames: DecodedFrames | None = None, verifier: SealVerifier | None = None) -> None:
        self.bus, self.mission, self.participant = bus, mission, participant
        self.log = log or (lambda _msg: None)
        self.catch_up_timeout = catch_up_timeout
        self.frames = frames if frames is not None else DecodedFrames(size=1)
        self.reader = EnvelopeReader()
        self.replica = Replica()
        self.declaration: MissionDeclared | None = None
        self.open_epoch: tuple[EpochStarted, int] | None = None
        self.ended = False
        self.verifier = verifier
        self.refused = 0  # envelopes refused because no valid governor seal covered them
        self._q: queue.Queue[bytes] = queue.Queue()

    @property
    def head(self) -> tuple[int, str]:
        return self.reader.count, self.reader.head

    def subscribe(self) -> Closeable:
        """Listen to the ledger's publications (the caller closes the handle)."""
        return self.bus.subscribe(keys.ledger_key(self.mission), lambda _k, p: self._q.put(p))

    def take_part(self, done: Callable[[], bool], deadline: float | None) -> int:
        """Apply publications until `done()` (0) or the monotonic `deadline` passes (1)."""
        while not done():
            if deadline is not None and time.monotonic() > deadline:
                return 1
            self.step(0.2)
        return 0

    def step(self, timeout: float = 0.2) -> None:
        """Take in the next publication, if one comes within `timeout`."""
        try:
            raw = self._q.get(timeout=timeout)
        except queue.Empty:
            return
        self.on_batch(raw)

    def on_batch(self, raw: bytes) -> None:
        try:
            batch, seal = self.frames.batch(raw)
        except (msgspec.DecodeError, msgspec.ValidationError):
            self.log("ignored an undecodable ledger publication")
            return
        if not batch.events or not self._sealed(batch.events, seal):
            return
        first = batch.events[0].seq
        if first > self.reader.count:
            self.catch_up(first)
        reannounced = [e for e in batch.events if e.seq < self.reader.count]
        fresh = [e for e in batch.events if e.seq >= self.reader.count]
        for env in reannounced:
            if env.kind == "epoch-started" and self.replica.identical(env):
                event = decode_event(bytes(env.payload))
                assert isinstance(event, EpochStarted)  # the replica verified this very envelope as one
                self.participant.answer(event, env.seq)
        self._apply(fresh, raw, True, seal)

    def catch_up(self, stop: int | None) -> None:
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
                    self.log("ignored an undecodable range reply")
                    continue
                before = self.reader.count
                self.apply(list(reply.events), raw, live=False, seal=reply.seal)
                if reply.events and reply.events[-1].seq >= before and self.reader.count == before:
                    continue  # refused (unsealed, forged, broken): try the next answer, then ask again
                if self.declaration is None:
                    break  # a governor whose ledger does not hold the declaration yet: ask again
                if self.open_epoch is not None:
                    self.participant.answer(*self.open_epoch)
                return
            if time.monotonic() + pause > deadline:
                raise PeerError(f"mission {self.mission!r}: the governor's range queryable did not answer within "
                                f"{self.catch_up_timeout:.0f} s")
            time.sleep(pause)
            pause = min(1.0, pause * 2)

    def _sealed(self, envelopes: list[Envelope], seal: Seal | None) -> bool:
        """Whether a validly signed seal covering exactly the last of `envelopes` comes with them (always true for a
        follower that checks no seals). Checked before a publication may even trigger a catch-up, so an outsider
        cannot make peers query (a genuine old seal attached to a forged frame covers another envelope)."""
        if self.verifier is None:
            return True
        last = envelopes[-1]
        why = "unsigned (no governor seal)" if seal is None else self.verifier.check(seal)
        if why is None and seal is not None and (seal.seq, seal.hash) != (last.seq, last.hash):
            why = f"the seal covers seq {seal.seq}, not the frame's last envelope (seq {last.seq})"
        if why is not None:
            self._refuse(envelopes, why)
            return False
        return True

    def _refuse(self, envelopes: list[Envelope], why: str) -> None:
        self.refused += len(envelopes)
        self.log(f"refused {len(envelopes)} envelope(s) from seq {envelopes[0].seq}: {why}")

    def _verified_run(self, envelopes: list[Envelope], seal: Seal | None, frame: bytes) -> list[tuple[Envelope, Event]]:
        """The (envelope, event) pairs that continue the replica, chain-checked and decoded — and, for a follower
        that checks seals, taken only if the chain reaches exactly the sealed (seq, hash), which `_sealed` has
        checked is the frame's last envelope; otherwise nothing is taken (the reader is rolled back)."""
        reader, frames = self.reader, self.frames
        run = _next_run(envelopes, reader.count)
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

    def apply(self, envelopes: list[Envelope], frame: bytes, live: bool = True, seal: Seal | None = None) -> None:
        """Extend the replica from a frame's envelopes; while catching up (`live` False) only the epoch still open
        at the end is answered."""
        if envelopes and self._sealed(envelopes, seal):
            self._apply(envelopes, frame, live, seal)

    def _apply(self, envelopes: list[Envelope], frame: bytes, live: bool, seal: Seal | None) -> None:
        """`apply` for a frame whose seal `_sealed` has accepted."""
        for env, event in self._verified_run(envelopes, seal, frame):
            self.replica.append(env, frame)
            if isinstance(event, MissionDeclared):
                self.declaration = event
            elif self.declaration is None:
                continue
            self.participant.on_event(event, env.seq, live)
            if isinstance(event, EpochStarted):
                self.open_epoch = (event, env.seq)
                if live:
                    self.participant.answer(event, env.seq)
            elif isinstance(event, EpochEnded):
                self.open_epoch = None
            elif isinstance(event, MissionEnded):
                self.ended = True
        if self.reader.failure is not None:
            self.log(f"refused envelope {self.reader.failure[0]}: {self.reader.failure[1]}")


def _next_run(envelopes: list[Envelope], head: int) -> list[Envelope]:
    """The envelopes that continue the replica from `head`, one seq after another (the chain is then checked as
    one run); any other is one the replica already holds or cannot place yet."""
    run: list[Envelope] = []
    for env in envelopes:
        if env.seq == head + len(run):
            run.append(env)
    return run
