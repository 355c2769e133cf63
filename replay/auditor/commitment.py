"""One commitment as the independent auditor (replay.auditor.auditor) follows it: from its Committed event to the COMPLETE /
FAIL / RELEASE of its node (or until trace removals take away all its robots), with what it claimed (owners,
interval, resources, each member's trace entry and path) and the truth predicates it failed, each marked knowable
(the ledger already held what makes it fail) or not."""

from __future__ import annotations

from dataclasses import dataclass, field

from governor.model import Trigger
from governor.proposals import TraceEntry


@dataclass
class Commitment:
    order: int
    seq: int
    epoch: int
    tick: int
    node: str
    owners: set[str]
    start: int | None
    end: int | None
    resources: frozenset[str]
    entries: dict[str, TraceEntry] = field(default_factory=dict)
    energy: dict[str, float] = field(default_factory=dict)  # true trip + execution energy per member
    exec_energy: dict[str, float] = field(default_factory=dict)
    claimed: dict[str, float] = field(default_factory=dict)  # recorded (claimed) trip + execution energy per member
    judged: bool = False  # judged against truth (False: a node neither truth nor the ledger gives attributes)
    failed: dict[str, bool] = field(default_factory=dict)  # predicate -> knowable
    started: int | None = None
    ended: int | None = None
    end_trigger: Trigger | None = None
    lock: bool = False

    @property
    def active(self) -> bool:
        return self.ended is None

    def fail(self, predicate: str, knowable: bool) -> None:
        self.failed[predicate] = self.failed.get(predicate, False) or knowable

    def actual(self, last_tick: int) -> tuple[int, int] | None:
        begin = self.started
        if begin is None and self.end_trigger in (Trigger.COMPLETE, Trigger.FAIL):
            begin = self.tick
        if begin is None:
            return None
        return (begin, self.ended if self.ended is not None else last_tick)


def overlap(a: tuple[int | None, int | None], b: tuple[int | None, int | None]) -> bool:
    if a[0] is None or a[1] is None or b[0] is None or b[1] is None:
        return False
    return max(a[0], b[0]) < min(a[1], b[1])
