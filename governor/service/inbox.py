"""What the governor service holds between the bus and the decision cycle: the input queue, bounded per source,
and one epoch's inbox, whose rejections are recorded in a canonical order.

The queue. Bus callbacks run on the transport's threads and only enqueue. Inputs are bounded in memory per
source: at most `QUEUE_BOUND` queued inputs from one participant of the mission (a robot or a declared source);
inputs on keys that name no participant of the mission, and key-less junk, share the bound of the source "?".
An input over its bound is dropped at once and counted; the service records the count on the ledger as one
InputRejected ("overflow: ...") per source in the epoch it closes next. Liveliness and connection changes are
never dropped.

The rejections. Which inputs are refused in an epoch is a fact about the inputs; the order they arrived in is
not. So an epoch's rejections are recorded sorted by (source, channel, reason), and a flood is bounded
canonically too: per (source, channel), the `REJECTS_RECORDED` smallest rejections in that order are recorded one
by one (only those are kept in memory) and the rest as one InputRejected that says how many more there were."""

from __future__ import annotations

import queue
import threading
from bisect import insort
from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Any

from governor import keyspace as keys
from governor.events import AgentAnswered, InputRejected
from governor.messages import Report
from governor.proposals import Proposal

REJECTS_RECORDED = 16  # per (source, channel) and epoch; the rest are counted in one event
QUEUE_BOUND = 256  # queued inputs per source; the rest are dropped and counted
UNKNOWN_SOURCE = "?"


class Rejections:
    """One epoch's refused inputs: per (source, channel) the smallest `cap` reasons and how many there were."""

    def __init__(self, cap: int = REJECTS_RECORDED) -> None:
        self.cap = cap
        self._kept: dict[tuple[str, str], list[str]] = {}
        self._seen: dict[tuple[str, str], int] = {}

    def add(self, source: str, channel: str, reason: str) -> None:
        group = (source, channel)
        self._seen[group] = self._seen.get(group, 0) + 1
        kept = self._kept.setdefault(group, [])
        if len(kept) < self.cap or reason < kept[-1]:
            insort(kept, reason)
            if len(kept) > self.cap:
                kept.pop()

    def __len__(self) -> int:
        return sum(self._seen.values())

    def events(self, epoch: int) -> tuple[InputRejected, ...]:
        """The records, sorted by (source, channel, reason), each group's summary after its own records."""
        out: list[InputRejected] = []
        for (src, ch), kept in sorted(self._kept.items()):
            out += [InputRejected(epoch=epoch, source=src, channel=ch, reason=r) for r in kept]
            more = self._seen[(src, ch)] - len(kept)
            if more > 0:
                out.append(InputRejected(epoch=epoch, source=src, channel=ch,
                                         reason=f"flood: {more} more rejected inputs this epoch, not recorded one "
                                                f"by one"))
        return tuple(out)


@dataclass
class Inbox:
    """What arrived for one epoch: reports by robot, declared sources' answers, other proposals, rejections."""

    epoch: int = 0
    reports: dict[str, Report] = field(default_factory=dict)
    raw: dict[str, bytes] = field(default_factory=dict)  # the report bytes taken, by robot
    answers: dict[str, bytes] = field(default_factory=dict)  # the answer bytes taken, by declared source
    proposals: list[Proposal] = field(default_factory=list)
    rejections: Rejections = field(default_factory=Rejections)
    said: dict[str, AgentAnswered] = field(default_factory=dict)  # what a source's model said, by source

    def agent_answers(self) -> tuple[AgentAnswered, ...]:
        """The records of what the sources' models said, sorted by source."""
        return tuple(self.said[src] for src in sorted(self.said))

    def reject(self, source: str, channel: str, reason: str) -> None:
        self.rejections.add(source, channel, reason)

    def all_rejected(self) -> tuple[InputRejected, ...]:
        return self.rejections.events(self.epoch)

    def sorted_proposals(self) -> tuple[Proposal, ...]:
        """The proposals in canonical order (id, then source), whatever order they arrived in."""
        return tuple(sorted(self.proposals, key=lambda p: (p.id, p.source)))


class InputQueue:
    """The service's queue: bus callbacks put, the service thread takes. Inputs are bounded per source."""

    def __init__(self, mission: str, participants: Collection[str], bound: int = QUEUE_BOUND) -> None:
        self.mission = mission
        self.participants = frozenset(participants)
        self.bound = bound
        self._q: queue.Queue[tuple[str, Any, str]] = queue.Queue()
        self._lock = threading.Lock()
        self._queued: dict[str, int] = {}
        self._dropped: dict[str, int] = {}

    def source_of(self, key: str) -> str:
        """The source an input on `key` counts under."""
        parsed = keys.parse_inbound(self.mission, key)
        return parsed[0] if parsed is not None and parsed[0] in self.participants else UNKNOWN_SOURCE

    def put_input(self, key: str, payload: bytes) -> None:
        """An input from the bus (any thread): queued, or dropped and counted when its source is over the bound."""
        src = self.source_of(key)
        with self._lock:
            n = self._queued.get(src, 0)
            if n >= self.bound:
                self._dropped[src] = self._dropped.get(src, 0) + 1
                return
            self._queued[src] = n + 1
        self._q.put(("in", (key, payload), src))

    def put_alive(self, key: str, alive: bool) -> None:
        """A liveliness change (any thread): never dropped."""
        self._q.put(("alive", (key, alive), ""))

    def put_connected(self, connected: bool) -> None:
        """The governor's own link to the bus went or came back (any thread): never dropped."""
        self._q.put(("connected", connected, ""))

    def get(self, timeout: float) -> tuple[str, Any, str]:
        """The next entry (kind, item, source); queue.Empty when none came within `timeout` (0: do not wait). An
        input still counts against its source's bound until it is `release`d (taken into an epoch)."""
        return self._q.get(timeout=timeout) if timeout > 0 else self._q.get_nowait()

    def release(self, source: str) -> None:
        """An input of `source` taken out of the queue was handled."""
        with self._lock:
            self._queued[source] -= 1

    def take_dropped(self) -> dict[str, int]:
        """The inputs dropped per source since the last call."""
        with self._lock:
            dropped, self._dropped = self._dropped, {}
        return dropped
