"""A declared proposal source as a participant on the bus (an optimiser, an agent, any program that proposes).

The mission declares the source (MissionDeclared.sources), so in lockstep the governor waits for its answer to
every epoch. The runner keeps a verified replica of the ledger (peers/follow.py, the same chain-checked follower
a robot peer uses), announces the source's liveliness token `fb/<m>/alive/<source>`, and answers each EpochStarted
with exactly one SourceAnswer on `fb/<m>/in/<source>/proposal`: the proposals its `propose` callable returns for
the epoch's view, possibly none. Answers are kept per epoch, so an epoch re-announced by a restarted governor gets
the very same answer, never a second call to `propose`; epochs passed while catching up are not asked about.

`propose` is the author's: it is handed a `SourceView` (the declaration, the epoch, its tick and frontier, the
ledger version the epoch opened at, and the events since the previous epoch opened) and returns the proposals;
each must name this source as its `source` (the governor refuses any other as spoofed). It may instead return
an `Answer`, the proposals with what a model said for them (an agent: peers/sources/agent.py), which the governor
records on the ledger. An exception raised by `propose` is logged and answered as "nothing", so the epoch goes
on."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import msgspec

from governor import keyspace as keys, messages
from governor.events import EpochStarted, Event, MissionDeclared
from governor.proposals import Proposal
from ledger.trust import SealVerifier
from peers.bus import Bus
from peers.errors import PeerError
from peers.follow import LedgerFollower


@dataclass(frozen=True)
class SourceView:
    """What a source is asked to propose against, one epoch."""

    declaration: MissionDeclared
    epoch: int
    tick: int
    frontier: tuple[str, ...]
    version: int  # the ledger version the epoch opened at (its EpochStarted included): propose against it
    recent: tuple[Event, ...]  # the events after the previous EpochStarted, up to and including this one


@dataclass(frozen=True)
class Answer:
    """Proposals with the record of what the source's model said for them (messages.AgentSaid)."""

    proposals: tuple[Proposal, ...]
    said: messages.AgentSaid | None = None


Propose = Callable[[SourceView], "list[Proposal] | Answer"]


class SourceRunner:
    """One declared proposal source on the bus, until the mission ends."""

    def __init__(self, bus: Bus, mission: str, source_id: str, propose: Propose, *,
                 verifier: SealVerifier | None = None,
                 log: Callable[[str], None] | None = None, catch_up_timeout: float = 120.0,
                 keep_answers: int = 64) -> None:
        if not keys.valid_id(source_id):
            raise PeerError(f"invalid source id {source_id!r}")
        self.bus, self.mission, self.source_id, self.propose = bus, mission, source_id, propose
        self.log = log or (lambda _msg: None)
        # with the governor's key (a mission with keys), only what a valid governor seal covers is taken in
        self.follower = LedgerFollower(bus, mission, self, log=self.log, catch_up_timeout=catch_up_timeout,
                                       verifier=verifier)
        self.keep_answers = keep_answers
        self.answers: dict[int, bytes] = {}  # epoch -> the answer given (the last `keep_answers` epochs)
        self.answered = 0
        self._recent: list[Event] = []  # events since the last EpochStarted
        self._view_events: dict[int, tuple[Event, ...]] = {}  # seq of an EpochStarted -> its view's `recent`
        self._handles: list[Any] = []

    def run(self, timeout: float | None = None) -> int:
        """Take part until MissionEnded (0), or until `timeout` seconds pass (1)."""
        self._handles.append(self.follower.subscribe())
        deadline = None if timeout is None else time.monotonic() + timeout
        try:
            self.follower.catch_up(None)
            decl = self.follower.declaration
            if decl is None:
                raise PeerError(f"mission {self.mission!r}: no mission declaration received")
            if self.source_id not in (decl.sources or ()):
                raise PeerError(f"source {self.source_id!r} is not declared in mission {self.mission!r}")
            self._handles.append(self.bus.declare_alive(keys.alive_key(self.mission, self.source_id)))
            return self.follower.take_part(lambda: self.follower.ended, deadline)
        finally:
            self.close()

    def close(self) -> None:
        for h in reversed(self._handles):
            h.close()
        self._handles.clear()

    def on_event(self, event: Event, seq: int, live: bool) -> None:
        if isinstance(event, EpochStarted):
            self._view_events = {seq: (*self._recent, event)}
            self._recent = []
        else:
            self._recent.append(event)

    def answer(self, event: EpochStarted, seq: int) -> None:
        """Publish the answer to `event` (the stored one when the epoch was answered before)."""
        decl = self.follower.declaration
        if decl is None or self.follower.ended or self.source_id not in (decl.sources or ()):
            return
        payload = self.answers.get(event.epoch)
        if payload is None:
            got = self._proposals(decl, event, seq)
            said = got.said if got.said is not None else msgspec.UNSET
            payload = messages.encode(messages.SourceAnswer(epoch=event.epoch, proposals=got.proposals, said=said))
            self.answers[event.epoch] = payload
            for old in [e for e in self.answers if e <= event.epoch - self.keep_answers]:
                del self.answers[old]
        self.bus.publish(keys.inbound_key(self.mission, self.source_id, "proposal"), payload)
        self.answered += 1

    def _proposals(self, decl: MissionDeclared, event: EpochStarted, seq: int) -> Answer:
        recent = self._view_events.get(seq, (event,))
        view = SourceView(declaration=decl, epoch=event.epoch, tick=event.tick, frontier=event.frontier,
                          version=seq + 1, recent=recent)
        try:
            got = self.propose(view)
            return got if isinstance(got, Answer) else Answer(proposals=tuple(got))
        except Exception as err:  # the author's code: its failure is "nothing this epoch", never a dead source
            self.log(f"propose failed for epoch {event.epoch}: {type(err).__name__}: {err}")
            return Answer(proposals=())
